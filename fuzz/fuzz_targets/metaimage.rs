//! MetaImage (.mha, inline data, raw or zlib): a grid or an error naming the file.
#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let p = common::file("in.mha", data);
    // The error names the header, or the data file the header points to (beside it).
    if let Err(e) = brewster_volume::load::load_metaimage(&p) {
        let dir = p.parent().expect("dir").to_string_lossy().into_owned();
        assert!(e.to_string().contains(&dir), "error does not name the file: {e}");
    }
});
