//! Compressed DICOM against its uncompressed twin: pydicom's test files (from its wheel
//! on PyPI, installed into data/pydicom by scripts/fetch-sample-data.sh) hold MR_small.dcm
//! and RLE, JPEG 2000 lossless and JPEG-LS lossless copies of it. A lossless copy's
//! voxels equal the original's exactly.

use brewster_volume::load::{load, LoadOptions};
use brewster_volume::{Grid, SliceSource};
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/pydicom")
        .join(name);
    assert!(
        p.exists(),
        "{} is missing: run scripts/fetch-sample-data.sh (CI does, in .ci/run)",
        p.display()
    );
    p
}

fn read(name: &str) -> Grid {
    load(&data(name), &LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn lossless_copies_of_mr_small_have_its_voxels_exactly() {
    let original = read("MR_small.dcm");
    assert_eq!(original.dims, [64, 64, 1]);
    let (lo, hi) = original.value_range();
    assert!(hi > lo, "a flat picture proves nothing");
    for twin in [
        "MR_small_RLE.dcm",
        "MR_small_jp2klossless.dcm",
        "MR_small_jpeg_ls_lossless.dcm",
        "MR_small_bigendian.dcm",
        "MR_small_implicit.dcm",
    ] {
        let g = read(twin);
        assert_eq!(g.dims, original.dims, "{twin}");
        assert_eq!(g.to_f32(), original.to_f32(), "{twin}: voxels differ");
        assert_eq!(g.info(), original.info(), "{twin}: placement differs");
    }
}

#[test]
fn a_lossy_jpeg_stays_within_the_error_its_encoder_states() {
    // Written by scripts/make-dicom-lossy.py: Pillow's JPEG (quality 85) of an 8-bit
    // MR_small and the uncompressed original; expected.json holds the error of Pillow's
    // own decode, which a conforming decoder matches to within a grey level.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/dicom-lossy");
    let stated: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("expected.json")).unwrap()).unwrap();
    let max = stated["max_abs_error"].as_f64().unwrap() as f32;
    let mean = stated["mean_abs_error"].as_f64().unwrap() as f32;
    let original = load(&dir.join("original.dcm"), &LoadOptions::default()).unwrap();
    let lossy = load(&dir.join("jpeg-baseline-q85.dcm"), &LoadOptions::default()).unwrap();
    let (a, b) = (original.to_f32(), lossy.to_f32());
    assert_eq!(a.len(), b.len());
    let errors: Vec<f32> = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).collect();
    let got_max = errors.iter().fold(0.0f32, |m, &e| m.max(e));
    let got_mean = errors.iter().sum::<f32>() / errors.len() as f32;
    assert!(
        got_max > 0.0,
        "a lossy file decoded without loss is not lossy"
    );
    assert!(
        got_max <= max + 1.0,
        "maximum error {got_max}, stated {max}"
    );
    assert!(
        got_mean <= mean + 0.1,
        "mean error {got_mean}, stated {mean}"
    );
}
