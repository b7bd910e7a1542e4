//! Where loaders put voxels: files written by independent tools (nibabel, SimpleITK,
//! pynrrd, pydicom; `scripts/make-coordinate-data.py`) with oblique, mirrored and
//! anisotropic placements. For each, a voxel's world position (LPS, mm) must equal the
//! writing tool's own index-to-physical mapping within 1e-4 mm, and its value the value
//! the tool reads back.

use brewster_math::Vec3;
use brewster_volume::load::{load, open, LoadOptions};
use brewster_volume::{Placement, SliceSource, WorldFrame};
use std::path::{Path, PathBuf};

fn dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/coords")
}

fn expected() -> serde_json::Value {
    let text = std::fs::read_to_string(dir().join("expected.json")).expect("expected.json");
    serde_json::from_str(&text).expect("expected.json is JSON")
}

fn vec3(v: &serde_json::Value) -> Vec3 {
    let a: Vec<f32> = v
        .as_array()
        .expect("a 3-vector")
        .iter()
        .map(|x| x.as_f64().expect("a number") as f32)
        .collect();
    Vec3::new(a[0], a[1], a[2])
}

fn index(v: &serde_json::Value) -> [usize; 3] {
    let a: Vec<usize> = v
        .as_array()
        .expect("an index")
        .iter()
        .map(|x| x.as_u64().expect("a whole number") as usize)
        .collect();
    [a[0], a[1], a[2]]
}

#[test]
fn every_file_places_its_voxels_where_the_writing_tool_does() {
    let cases = expected();
    let cases = cases.as_object().expect("an object of files");
    assert!(cases.len() >= 11);
    for (name, case) in cases {
        let path = dir().join(name);
        let grid = load(&path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let info = grid.info();
        assert_eq!(info.dims, index(&case["dims"]), "{name}");
        for probe in case["probes"].as_array().expect("probes") {
            let [i, j, k] = index(&probe["index"]);
            let want = vec3(&probe["lps"]);
            let got = info.index_to_world(Vec3::new(i as f32, j as f32, k as f32));
            assert!(
                (got - want).abs().max_element() < 1e-4,
                "{name}: voxel ({i}, {j}, {k}) at {got:?}, the tool says {want:?}"
            );
            let value = probe["value"].as_f64().expect("a value") as f32;
            assert_eq!(grid.value(i, j, k), value, "{name}: voxel ({i}, {j}, {k})");
        }
        // Streaming reads the same placement.
        if case["kind"] != "dicom" {
            let cache = tempfile::tempdir().unwrap();
            let s = open(&path, &LoadOptions::default(), &unbounded(cache.path())).unwrap();
            assert_eq!(s.info(), info, "{name} streamed");
        }
    }
}

#[test]
fn ras_world_and_index_frame_move_the_voxels_as_stated() {
    let path = dir().join("nifti1-qform.nii");
    let lps = load(&path, &LoadOptions::default()).unwrap().info();
    let ras = load(
        &path,
        &LoadOptions {
            frame: Placement::Header(WorldFrame::Ras),
            ..LoadOptions::default()
        },
    )
    .unwrap()
    .info();
    let p = Vec3::new(3.0, 7.0, 2.0);
    let (a, b) = (lps.index_to_world(p), ras.index_to_world(p));
    assert!((a * Vec3::new(-1.0, -1.0, 1.0) - b).length() < 1e-4);
    let index = load(
        &path,
        &LoadOptions {
            frame: Placement::Index,
            origin: Some(Vec3::new(1.0, 2.0, 3.0)),
            ..LoadOptions::default()
        },
    )
    .unwrap()
    .info();
    // The index frame: world = origin + index × spacing, the header's spacing kept.
    assert_eq!(
        index.index_to_world(p),
        Vec3::new(1.0, 2.0, 3.0) + p * lps.spacing
    );
}

/// An inflate cache in `dir` with no size limit.
fn unbounded(dir: &std::path::Path) -> brewster_volume::load::InflateCache {
    brewster_volume::load::InflateCache {
        dir: dir.to_path_buf(),
        max_bytes: u64::MAX,
    }
}
