//! A DICOM series of one file: a grid or an error.
#![no_main]
use libfuzzer_sys::fuzz_target;
#[path = "common.rs"]
mod common;

fuzz_target!(|data: &[u8]| {
    let p = common::file("series/slice.dcm", &[]);
    std::fs::write(&p, data).expect("write input");
    let _ = brewster_volume::load::load_dicom_series(p.parent().expect("dir"));
});
