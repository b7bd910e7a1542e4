//! Loaders against the real files of DESIGN §7 (installed by scripts/fetch-sample-data.sh
//! into data/), and against malformed files. Expected voxel values were read with an
//! independent tool: Python's gzip/zlib + struct (see scripts/reference-voxels.py).

use brewster_math::Vec3;
use brewster_volume::load::{
    load, load_metaimage, load_nifti, load_raw, FileType, LoadOptions, RawSpec,
};
use brewster_volume::{ScalarType, VolumeError};
use std::io::Write;
use std::path::{Path, PathBuf};

fn data(rel: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(rel);
    assert!(
        p.exists(),
        "{} is missing: run scripts/fetch-sample-data.sh (CI does, in .ci/run)",
        p.display()
    );
    p
}

#[test]
fn kmeans_t1_nifti_has_itk_dims_spacing_and_values() {
    let g = load_nifti(&data("itk/KmeansTest_T1UCharRaw.nii.gz")).unwrap();
    assert_eq!(g.dims, [128, 128, 62]);
    assert_eq!(g.spacing, Vec3::new(2.0, 2.0, 3.0));
    assert_eq!(g.data.scalar_type(), ScalarType::I16);
    for ((i, j, k), v) in [
        ((0, 0, 0), 0.0),
        ((64, 64, 31), 97.0),
        ((42, 64, 31), 70.0),
        ((127, 127, 61), 0.0),
        ((40, 70, 30), 107.0),
    ] {
        assert_eq!(g.value(i, j, k), v, "voxel ({i},{j},{k})");
    }
}

#[test]
fn kmeans_label_volume_reads_as_u8_labels() {
    let g = load_nifti(&data("itk/KmeansTest_T1KmeansPrelimSegmentation.nii.gz")).unwrap();
    assert_eq!(g.dims, [128, 128, 62]);
    assert_eq!(g.data.scalar_type(), ScalarType::U8);
    for ((i, j, k), v) in [
        ((0, 0, 0), 1.0),
        ((64, 64, 31), 6.0),
        ((42, 64, 31), 5.0),
        ((40, 70, 30), 6.0),
    ] {
        assert_eq!(g.value(i, j, k), v);
    }
}

#[test]
fn colin27_nifti_matches_python_reference() {
    let g = load(&data("mricron/ch2.nii.gz"), &LoadOptions::default()).unwrap();
    assert_eq!(g.dims, [181, 217, 181]);
    assert_eq!(g.spacing, Vec3::ONE);
    for ((i, j, k), v) in [
        ((90, 108, 90), 33.0),
        ((60, 108, 90), 110.0),
        ((40, 70, 30), 81.0),
        ((180, 216, 180), 0.0),
    ] {
        assert_eq!(g.value(i, j, k), v);
    }
}

#[test]
fn metaimage_with_external_raw() {
    let g = load_metaimage(&data("itk/BrainProtonDensity3Slices.mha")).unwrap();
    assert_eq!(g.dims, [181, 217, 3]);
    assert_eq!(g.value(90, 108, 1), 228.0);
    assert_eq!(g.value(50, 60, 0), 173.0);
    assert_eq!(g.value(120, 150, 2), 166.0);
}

#[test]
fn metaimage_local_compressed_float() {
    let g = load_metaimage(&data("itk/CorpusCallosumMeanShape.mha")).unwrap();
    assert_eq!(g.dims, [58, 31, 1]);
    assert_eq!(g.spacing, Vec3::new(2.0, 2.0, 1.0));
    assert_eq!(g.origin, Vec3::new(-57.5, -30.5, 0.0));
    assert!((g.value(0, 0, 0) - 38.650_21).abs() < 1e-4);
    assert!((g.value(29, 15, 0) - 3.258_277).abs() < 1e-5);
    assert!((g.value(10, 20, 0) - 0.908_683).abs() < 1e-5);
}

#[test]
fn metaimage_header_with_zraw_data_file() {
    let g = load_metaimage(&data(
        "itk/BrainProtonDensitySliceBorder20DirectionPlus30.mhd",
    ))
    .unwrap();
    assert_eq!(g.dims, [221, 257, 1]);
    assert_eq!(g.value(110, 128, 0), 203.0);
    assert_eq!(g.value(60, 90, 0), 163.0);
}

fn write(dir: &Path, name: &str, bytes: &[u8]) -> PathBuf {
    let p = dir.join(name);
    std::fs::File::create(&p).unwrap().write_all(bytes).unwrap();
    p
}

fn assert_names_file(e: &VolumeError, p: &Path) {
    let msg = e.to_string();
    assert!(
        msg.contains(&p.display().to_string()),
        "error {msg:?} does not name {}",
        p.display()
    );
}

/// A minimal valid NIfTI-1 header for a `dims` volume of datatype `dt`.
fn nifti_header(dims: [u16; 3], dt: i16, bitpix: i16) -> Vec<u8> {
    let mut h = vec![0u8; 352];
    h[0..4].copy_from_slice(&348i32.to_le_bytes());
    let dim = [3u16, dims[0], dims[1], dims[2], 1, 1, 1, 1];
    for (i, d) in dim.iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&d.to_le_bytes());
    }
    h[70..72].copy_from_slice(&dt.to_le_bytes());
    h[72..74].copy_from_slice(&bitpix.to_le_bytes());
    for (i, s) in [1.0f32, 1.0, 2.0, 3.0].iter().enumerate() {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&s.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[112..116].copy_from_slice(&2f32.to_le_bytes()); // scl_slope
    h[116..120].copy_from_slice(&10f32.to_le_bytes()); // scl_inter
    h[344..348].copy_from_slice(b"n+1\0");
    h
}

#[test]
fn nifti_scaling_and_anisotropic_spacing_are_applied() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = nifti_header([2, 2, 2], 512, 16);
    for v in 0u16..8 {
        b.extend_from_slice(&v.to_le_bytes());
    }
    let p = write(dir.path(), "s.nii", &b);
    let g = load_nifti(&p).unwrap();
    assert_eq!(g.spacing, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(g.value(1, 1, 1), 7.0 * 2.0 + 10.0);
    assert_eq!(g.bounds().size(), Vec3::new(1.0, 2.0, 3.0));
    // Neither sform nor qform: nibabel's base affine, centred, x flipped; in LPS.
    assert_eq!(g.origin, Vec3::new(-0.5, 1.0, -1.5));
}

#[test]
fn truncated_nifti_is_an_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = nifti_header([4, 4, 4], 2, 8);
    b.extend_from_slice(&[1u8; 10]);
    let p = write(dir.path(), "t.nii", &b);
    let e = load_nifti(&p).unwrap_err();
    assert!(
        matches!(
            e,
            VolumeError::Truncated {
                expected: 64,
                found: 10,
                ..
            }
        ),
        "{e}"
    );
    assert_names_file(&e, &p);
    let p = write(dir.path(), "h.nii", &b[..100]);
    assert_names_file(&load_nifti(&p).unwrap_err(), &p);
}

#[test]
fn nifti_with_bad_datatype_or_garbage_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = nifti_header([2, 2, 2], 128, 24); // RGB24
    b.extend_from_slice(&[0u8; 24]);
    let p = write(dir.path(), "rgb.nii", &b);
    assert!(matches!(
        load_nifti(&p).unwrap_err(),
        VolumeError::Unsupported { .. }
    ));
    let p = write(dir.path(), "junk.nii", &[0xAB; 600]);
    assert_names_file(&load_nifti(&p).unwrap_err(), &p);
    let p = write(dir.path(), "junk.nii.gz", &[0x1f, 0x8b, 8, 0, 1, 2, 3]);
    assert_names_file(&load_nifti(&p).unwrap_err(), &p);
    let huge = nifti_header([32767, 32767, 32767], 16, 32);
    let p = write(dir.path(), "huge.nii", &huge);
    assert!(matches!(
        load_nifti(&p).unwrap_err(),
        VolumeError::Truncated { .. }
    ));
}

#[test]
fn malformed_metaimage_headers_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cases: &[(&str, &[u8])] = &[
        ("nodata.mha", b"NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\n"),
        ("dims.mha", b"NDims = 3\nDimSize = 2 -2 2\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n"),
        ("type.mha", b"NDims = 3\nDimSize = 2 2 2\nElementType = MET_STRING\nElementDataFile = LOCAL\n"),
        ("short.mha", b"NDims = 3\nDimSize = 2 2 2\nElementType = MET_SHORT\nElementDataFile = LOCAL\nabc"),
        ("missing.mhd", b"NDims = 3\nDimSize = 2 2 2\nElementType = MET_UCHAR\nElementDataFile = nothere.raw\n"),
        ("zlib.mha", b"NDims = 2\nDimSize = 4 4\nCompressedData = True\nElementType = MET_UCHAR\nElementDataFile = LOCAL\nnot zlib at all"),
        ("noeq.mha", b"NDims 3\n"),
        ("binary.mha", &[0xff, 0xfe, 0x00, 0x10, b'\n', 0x80]),
    ];
    for (name, bytes) in cases {
        let p = write(dir.path(), name, bytes);
        let e = load_metaimage(&p).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains(name.trim_end_matches(".mhd")) || msg.contains("nothere.raw"),
            "{name}: {msg}"
        );
    }
}

#[test]
fn raw_volume_with_explicit_layout() {
    let dir = tempfile::tempdir().unwrap();
    let mut b = vec![9u8; 4];
    for v in 0i16..24 {
        b.extend_from_slice(&(v - 5).to_be_bytes());
    }
    let p = write(dir.path(), "v.raw", &b);
    let spec = RawSpec {
        dims: [2, 3, 4],
        ty: FileType::I16,
        big_endian: true,
        spacing: Vec3::new(0.5, 0.5, 2.0),
        header_bytes: 4,
    };
    let g = load_raw(&p, &spec).unwrap();
    assert_eq!(g.value(1, 2, 3), 23.0 - 5.0);
    assert_eq!(g.value(0, 0, 0), -5.0);
    let short = RawSpec {
        dims: [4, 4, 4],
        ..spec
    };
    assert!(matches!(
        load_raw(&p, &short).unwrap_err(),
        VolumeError::Truncated { .. }
    ));
}

#[test]
fn slice_stack_directory_becomes_z() {
    let dir = tempfile::tempdir().unwrap();
    for k in 0..3u8 {
        let img = image::GrayImage::from_fn(5, 4, |x, y| image::Luma([k * 50 + (x + y) as u8]));
        img.save(dir.path().join(format!("slice{k:03}.png")))
            .unwrap();
    }
    let opts = LoadOptions {
        slice_spacing: Some(2.5),
        ..LoadOptions::default()
    };
    let g = load(dir.path(), &opts).unwrap();
    assert_eq!(g.dims, [5, 4, 3]);
    assert_eq!(g.spacing.z, 2.5);
    assert_eq!(g.value(2, 1, 2), 103.0);
    let empty = tempfile::tempdir().unwrap();
    assert!(load(empty.path(), &opts).is_err());
}

#[test]
fn unknown_extension_is_unsupported() {
    let e = load(Path::new("/tmp/volume.xyz"), &LoadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("volume.xyz"));
}

fn slices_of(src: &dyn brewster_volume::SliceSource) -> Vec<f32> {
    let mut out = Vec::new();
    for k in 0..src.info().dims[2] {
        src.read_slice(k, &mut out).unwrap();
    }
    out
}

#[test]
fn streamed_sources_read_the_same_voxels_as_whole_loads() {
    use brewster_volume::load::open;
    let cache = tempfile::tempdir().unwrap();
    for rel in [
        "itk/KmeansTest_T1UCharRaw.nii.gz",
        "itk/BrainProtonDensity3Slices.mha",
        "itk/CorpusCallosumMeanShape.mha",
        "itk/BrainProtonDensitySliceBorder20DirectionPlus30.mhd",
    ] {
        let p = data(rel);
        let whole = load(&p, &LoadOptions::default()).unwrap();
        let streamed = open(&p, &LoadOptions::default(), &unbounded(cache.path())).unwrap();
        assert!(!streamed.in_memory(), "{rel} is streamed from a file");
        assert_eq!(streamed.info().dims, whole.dims);
        assert_eq!(streamed.info().spacing, whole.spacing);
        assert_eq!(slices_of(streamed.as_ref()), whole.to_f32(), "{rel}");
    }
    // Three compressed inputs (gzip, zlib inline, .zraw), each inflated once; opening
    // again reuses the cache file.
    let n = std::fs::read_dir(cache.path()).unwrap().count();
    assert_eq!(n, 3);
    let again = open(
        &data("itk/KmeansTest_T1UCharRaw.nii.gz"),
        &LoadOptions::default(),
        &unbounded(cache.path()),
    )
    .unwrap();
    assert_eq!(again.info().dims, [128, 128, 62]);
    assert_eq!(std::fs::read_dir(cache.path()).unwrap().count(), n);
}

#[test]
fn uncompressed_nifti_and_raw_stream_in_place_and_truncation_is_caught_at_open() {
    use brewster_volume::load::open;
    let dir = tempfile::tempdir().unwrap();
    let mut b = nifti_header([3, 2, 4], 4, 16);
    for v in 0i16..24 {
        b.extend_from_slice(&(v * 3).to_le_bytes());
    }
    let p = write(dir.path(), "s.nii", &b);
    let s = open(&p, &LoadOptions::default(), &unbounded(dir.path())).unwrap();
    let mut slice = Vec::new();
    s.read_slice(2, &mut slice).unwrap();
    assert_eq!(
        slice,
        (12..18)
            .map(|v| (v * 3) as f32 * 2.0 + 10.0)
            .collect::<Vec<_>>()
    );
    let t = write(dir.path(), "t.nii", &b[..b.len() - 5]);
    let e = open(&t, &LoadOptions::default(), &unbounded(dir.path())).unwrap_err();
    assert!(matches!(e, VolumeError::Truncated { .. }), "{e}");
    assert_names_file(&e, &t);
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        2,
        "plain files are not copied to the cache"
    );
}

/// Write one 16-bit signed CT slice as a DICOM file.
fn write_dicom_slice(path: &Path, rows: u16, cols: u16, z: f64, values: &[i16]) {
    use dicom_core::{dicom_value, DataElement, PrimitiveValue, VR};
    use dicom_dictionary_std::{tags, uids};
    use dicom_object::{meta::FileMetaTableBuilder, InMemDicomObject};
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    let obj = InMemDicomObject::from_element_iter([
        DataElement::new(tags::SOP_CLASS_UID, VR::UI, uids::CT_IMAGE_STORAGE),
        DataElement::new(
            tags::SOP_INSTANCE_UID,
            VR::UI,
            format!("2.25.1{}", (z * 10.0) as i64 + 1000),
        ),
        DataElement::new(tags::ROWS, VR::US, PrimitiveValue::from(rows)),
        DataElement::new(tags::COLUMNS, VR::US, PrimitiveValue::from(cols)),
        DataElement::new(tags::BITS_ALLOCATED, VR::US, PrimitiveValue::from(16u16)),
        DataElement::new(tags::BITS_STORED, VR::US, PrimitiveValue::from(16u16)),
        DataElement::new(tags::HIGH_BIT, VR::US, PrimitiveValue::from(15u16)),
        DataElement::new(
            tags::PIXEL_REPRESENTATION,
            VR::US,
            PrimitiveValue::from(1u16),
        ),
        DataElement::new(tags::SAMPLES_PER_PIXEL, VR::US, PrimitiveValue::from(1u16)),
        DataElement::new(tags::PHOTOMETRIC_INTERPRETATION, VR::CS, "MONOCHROME2"),
        DataElement::new(
            tags::IMAGE_POSITION_PATIENT,
            VR::DS,
            dicom_value!(Strs, ["-10".to_string(), "-20".to_string(), format!("{z}")]),
        ),
        DataElement::new(
            tags::IMAGE_ORIENTATION_PATIENT,
            VR::DS,
            dicom_value!(Strs, ["1", "0", "0", "0", "1", "0"]),
        ),
        DataElement::new(
            tags::PIXEL_SPACING,
            VR::DS,
            dicom_value!(Strs, ["0.5", "0.75"]),
        ),
        DataElement::new(tags::SLICE_THICKNESS, VR::DS, "2.5"),
        DataElement::new(tags::RESCALE_SLOPE, VR::DS, "1"),
        DataElement::new(tags::RESCALE_INTERCEPT, VR::DS, "-1024"),
        DataElement::new(tags::PIXEL_DATA, VR::OW, PrimitiveValue::from(bytes)),
    ]);
    let file = obj
        .with_meta(FileMetaTableBuilder::new().transfer_syntax(uids::EXPLICIT_VR_LITTLE_ENDIAN))
        .unwrap();
    file.write_to_file(path).unwrap();
}

#[test]
fn dicom_series_is_sorted_by_position_with_rescale_applied() {
    let dir = tempfile::tempdir().unwrap();
    // Four 3×2 slices at z = 0, 2.5, 5, 7.5, written under names in a shuffled order.
    for (name, k) in [("b.dcm", 2), ("d.dcm", 0), ("a.dcm", 3), ("c", 1)] {
        let vals: Vec<i16> = (0..6).map(|i| 1024 + 100 * k as i16 + i).collect();
        write_dicom_slice(&dir.path().join(name), 2, 3, 2.5 * k as f64, &vals);
    }
    std::fs::write(dir.path().join("notes.txt"), "not DICOM").unwrap();
    let g = load(dir.path(), &LoadOptions::default()).unwrap();
    assert_eq!(g.dims, [3, 2, 4]);
    assert_eq!(g.spacing, Vec3::new(0.75, 0.5, 2.5));
    assert_eq!(g.data.scalar_type(), ScalarType::I16);
    for k in 0..4 {
        for i in 0..6usize {
            assert_eq!(
                g.value(i % 3, i / 3, k),
                (100 * k + i) as f32,
                "slice {k} voxel {i}"
            );
        }
    }
    // A broken DICOM file names itself.
    let mut bytes = std::fs::read(dir.path().join("a.dcm")).unwrap();
    bytes.truncate(200);
    std::fs::write(dir.path().join("e.dcm"), &bytes).unwrap();
    let e = load(dir.path(), &LoadOptions::default()).unwrap_err();
    assert!(e.to_string().contains("e.dcm"), "{e}");
}

#[test]
fn a_sheared_sform_falls_back_to_the_qform_or_is_refused_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let put = |h: &mut Vec<u8>, at: usize, v: f32| h[at..at + 4].copy_from_slice(&v.to_le_bytes());
    let header = |qform: bool| {
        let mut h = nifti_header([2, 2, 2], 512, 16);
        // A sform whose first two axes are not perpendicular (sform_code 1).
        h[254..256].copy_from_slice(&1i16.to_le_bytes());
        for (r, row) in [
            [1.0f32, 0.5, 0.0, 0.0],
            [0.0, 2.0, 0.0, 0.0],
            [0.0, 0.0, 3.0, 0.0],
        ]
        .iter()
        .enumerate()
        {
            for (c, v) in row.iter().enumerate() {
                put(&mut h, 280 + 16 * r + 4 * c, *v);
            }
        }
        if qform {
            // The identity rotation, offset (5, 6, 7) in RAS.
            h[252..254].copy_from_slice(&1i16.to_le_bytes());
            for (i, v) in [5.0f32, 6.0, 7.0].iter().enumerate() {
                put(&mut h, 268 + 4 * i, *v);
            }
        }
        for v in 0u16..8 {
            h.extend_from_slice(&v.to_le_bytes());
        }
        h
    };
    let with = write(dir.path(), "with-qform.nii", &header(true));
    let g = load_nifti(&with).unwrap();
    assert_eq!(g.spacing, Vec3::new(1.0, 2.0, 3.0));
    assert_eq!(g.origin, Vec3::new(-5.0, -6.0, 7.0));
    let without = write(dir.path(), "sform-only.nii", &header(false));
    let e = load_nifti(&without).unwrap_err();
    assert_names_file(&e, &without);
    assert!(e.to_string().contains("not orthonormal"), "{e}");
}

/// An inflate cache in `dir` with no size limit.
fn unbounded(dir: &std::path::Path) -> brewster_volume::load::InflateCache {
    brewster_volume::load::InflateCache {
        dir: dir.to_path_buf(),
        max_bytes: u64::MAX,
    }
}

/// The inflate cache stays within its size: past it, the copy used longest ago goes first
/// (a copy used again counts as new), and a volume read from a removed copy is inflated
/// again with the same voxels.
#[test]
fn the_inflate_cache_keeps_its_size_and_drops_the_copy_used_longest_ago() {
    use brewster_volume::load::{open, InflateCache};
    let src = data("itk/KmeansTest_T1UCharRaw.nii.gz");
    let dir = tempfile::tempdir().unwrap();
    let cache_dir = dir.path().join("cache");
    // Four copies of the file under other names: four cache entries of one size.
    let copies: Vec<_> = (0..4)
        .map(|i| {
            let p = dir.path().join(format!("v{i}.nii.gz"));
            std::fs::copy(&src, &p).unwrap();
            p
        })
        .collect();
    let unbounded = InflateCache {
        dir: cache_dir.clone(),
        max_bytes: u64::MAX,
    };
    let first = open(&copies[0], &LoadOptions::default(), &unbounded).unwrap();
    let entry: u64 = std::fs::read_dir(&cache_dir)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    let mut want = Vec::new();
    first.read_slice(3, &mut want).unwrap();
    // Room for two copies and a bit.
    let cache = InflateCache {
        dir: cache_dir.clone(),
        max_bytes: 2 * entry + entry / 2,
    };
    let entries = || -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&cache_dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    };
    let key_of = |i: usize| -> String {
        let before = entries();
        open(&copies[i], &LoadOptions::default(), &cache).unwrap();
        let after = entries();
        after
            .iter()
            .find(|n| !before.contains(n))
            .cloned()
            .unwrap_or_else(|| panic!("copy {i} made no new entry: {before:?} → {after:?}"))
    };
    let k0 = entries()[0].clone();
    let k1 = key_of(1);
    assert_eq!(entries().len(), 2);
    // Copy 0 used again: now copy 1 is the oldest, and goes when copy 2 comes.
    open(&copies[0], &LoadOptions::default(), &cache).unwrap();
    let k2 = key_of(2);
    let mut expect = vec![k0.clone(), k2.clone()];
    expect.sort();
    assert_eq!(entries(), expect, "copy 1 ({k1}) should have gone");
    let total: u64 = std::fs::read_dir(&cache_dir)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    assert!(total <= cache.max_bytes, "{total} > {}", cache.max_bytes);
    // Copy 1 again: inflated anew, the same voxels.
    let again = open(&copies[1], &LoadOptions::default(), &cache).unwrap();
    let mut got = Vec::new();
    again.read_slice(3, &mut got).unwrap();
    assert_eq!(got, want);
    assert_eq!(entries().len(), 2);
}
