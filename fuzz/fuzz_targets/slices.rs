//! A directory of slice images (the first byte picks PNG or TIFF): a grid or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let Some((&k, rest)) = data.split_first() else { return };
    let name = if k % 2 == 0 { "slices/a.png" } else { "slices/a.tif" };
    let p = common::file(name, rest);
    let _ = brewster_volume::load::load_slices(p.parent().expect("dir"), 1.0);
});
