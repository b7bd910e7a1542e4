//! NIfTI-1 (plain and gzip): a grid or an error naming the file.
#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let gz = data.starts_with(&[0x1f, 0x8b]);
    let p = common::file(if gz { "in.nii.gz" } else { "in.nii" }, data);
    if let Err(e) = brewster_volume::load::load_nifti(&p) {
        assert!(e.to_string().contains("in.nii"), "error does not name the file: {e}");
    }
});
