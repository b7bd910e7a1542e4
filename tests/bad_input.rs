//! Bad input through the binary (DESIGN §3): every case exits non-zero with one error
//! line naming the file (and line, for scripts) and the cause, never panics, and leaves
//! nothing under the output's name nor any temporary file behind. Non-finite voxels are
//! not an error: they are read as empty (0), and the picture stays finite.

use std::path::Path;
use std::process::{Command, Output};

fn brewster(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_brewster"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run brewster")
}

/// A NIfTI-1 file: header fields as given, then `data`.
fn nifti(
    dims: [i16; 3],
    datatype: i16,
    bitpix: i16,
    sizeof_hdr: i32,
    pixdim: [f32; 3],
    data: &[u8],
) -> Vec<u8> {
    let mut h = vec![0u8; 348];
    h[0..4].copy_from_slice(&sizeof_hdr.to_le_bytes());
    let d = [3i16, dims[0], dims[1], dims[2], 1, 1, 1, 1];
    for (i, v) in d.iter().enumerate() {
        h[40 + 2 * i..42 + 2 * i].copy_from_slice(&v.to_le_bytes());
    }
    h[70..72].copy_from_slice(&datatype.to_le_bytes());
    h[72..74].copy_from_slice(&bitpix.to_le_bytes());
    let p = [1.0f32, pixdim[0], pixdim[1], pixdim[2], 1.0, 1.0, 1.0, 1.0];
    for (i, v) in p.iter().enumerate() {
        h[76 + 4 * i..80 + 4 * i].copy_from_slice(&v.to_le_bytes());
    }
    h[108..112].copy_from_slice(&352f32.to_le_bytes());
    h[112..116].copy_from_slice(&1f32.to_le_bytes());
    h[344..348].copy_from_slice(b"n+1\0");
    h.extend_from_slice(&[0; 4]);
    h.extend_from_slice(data);
    h
}

fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".tmp") || n == "out.png")
        .collect()
}

#[test]
fn every_bad_input_is_one_clear_error_and_leaves_nothing_behind() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let w = |name: &str, bytes: &[u8]| std::fs::write(d.join(name), bytes).unwrap();
    let cube = vec![100u8; 64];
    w(
        "truncated.nii",
        &nifti([4, 4, 4], 2, 8, 348, [1.0; 3], &cube[..20]),
    );
    w(
        "oversized-header.nii",
        &nifti([4, 4, 4], 2, 8, 999_999, [1.0; 3], &cube),
    );
    w(
        "wrong-datatype.nii",
        &nifti([4, 4, 4], 1234, 8, 348, [1.0; 3], &cube),
    );
    w(
        "zero-dims.nii",
        &nifti([4, 0, 4], 2, 8, 348, [1.0; 3], &cube),
    );
    w(
        "negative-dims.nii",
        &nifti([4, -4, 4], 2, 8, 348, [1.0; 3], &cube),
    );
    w(
        "huge-dims.nii",
        &nifti([32767, 32767, 32767], 2, 8, 348, [1.0; 3], &cube),
    );
    w(
        "zero-spacing.nii",
        &nifti([4, 4, 4], 2, 8, 348, [0.0, 1.0, 1.0], &cube),
    );
    w(
        "negative-spacing.nii",
        &nifti([4, 4, 4], 2, 8, 348, [1.0, -2.0, 1.0], &cube),
    );
    w(
        "nan-spacing.nii",
        &nifti([4, 4, 4], 2, 8, 348, [f32::NAN, 1.0, 1.0], &cube),
    );
    w("truncated.mha", b"ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n\x01\x02");
    w("bad-type.mha", b"ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_QUATERNION\nElementDataFile = LOCAL\n");
    w("no-data-file.mhd", b"ObjectType = Image\nNDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = absent.raw\n");
    std::fs::create_dir(d.join("dicom")).unwrap();
    w(
        "dicom/slice1.dcm",
        &[&[0u8; 128][..], b"DICM", &[2, 0, 0, 0, b'U', b'L', 4, 0]].concat(),
    );
    w("bad.obj", b"v 0 0 0\nv 1 0 0\nf 1 2 9\n");
    w(
        "bad.stl",
        b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n",
    );
    w(
        "bad.ply",
        b"ply\nformat ascii 1.0\nelement vertex 99999999999999999999\nend_header\n",
    );
    let script = |name: &str, body: &str| w(name, body.as_bytes());
    script("loop.rhai", "let x = 0;\nloop { x += 1; }\n");
    script(
        "grow.rhai",
        "let a = [];\nfor i in 0..100000000 { a.push(i); }\n",
    );
    script(
        "phantoms.rhai",
        "for i in 0..100 {\n  phantom_head(#{ dims: [1024, 1024, 1024] });\n}\n",
    );
    script("recurse.rhai", "fn f(n) { f(n + 1) }\nf(0);\n");
    script("unknown-material.rhai", "let h = phantom_head(#{ dims: [8, 8, 8] });\nclassify(h, [#{ from: 0, to: 10, material: \"nope\" }]);\nrender(\"x\");\n");
    script("zero-image.rhai", "material(\"m\", #{ color: [1, 1, 1], opacity: 1 });\nsphere([0, 0, 0], 1, \"m\");\nimage(#{ width: 0, height: 8 });\nrender(\"x\");\n");
    script("negative-radius.rhai", "material(\"m\", #{ color: [1, 1, 1], opacity: 1 });\nsphere([0, 0, 0], -1, \"m\");\nrender(\"x\");\n");
    script("nan-step.rhai", "material(\"m\", #{ color: [1, 1, 1], opacity: 1 });\nsphere([0, 0, 0], 1, \"m\");\nset(\"step\", -1.0);\nrender(\"x\");\n");
    script("bad-mesh.rhai", "material(\"m\", #{ color: [1, 1, 1], opacity: 1 });\nload_mesh(\"bad.obj\", \"m\");\nrender(\"x\");\n");
    script("syntax.rhai", "let x = ;\n");

    let sized = ["-o", "out.png", "--width", "8", "--height", "8"];
    let cases: Vec<(Vec<&str>, Vec<&str>)> = vec![
        (
            vec!["render", "truncated.nii"],
            vec!["truncated.nii", "truncated"],
        ),
        (
            vec!["render", "oversized-header.nii"],
            vec!["oversized-header.nii"],
        ),
        (
            vec!["render", "wrong-datatype.nii"],
            vec!["wrong-datatype.nii"],
        ),
        (vec!["render", "zero-dims.nii"], vec!["zero-dims.nii"]),
        (
            vec!["render", "negative-dims.nii"],
            vec!["negative-dims.nii", "at least 1"],
        ),
        (vec!["render", "huge-dims.nii"], vec!["huge-dims.nii"]),
        (vec!["render", "truncated.mha"], vec!["truncated.mha"]),
        (vec!["render", "bad-type.mha"], vec!["bad-type.mha"]),
        (
            vec!["render", "no-data-file.mhd"],
            vec!["no-data-file.mhd", "absent.raw"],
        ),
        (vec!["render", "dicom"], vec!["dicom"]),
        (vec!["render", "missing.nii.gz"], vec!["missing.nii.gz"]),
        (
            vec!["render", "--raw-dims", "4,0,4", "truncated.nii"],
            vec!["truncated.nii"],
        ),
        (vec!["render", "--step", "0"], vec!["step"]),
        (vec!["render", "--step", "-1"], vec!["step"]),
        (
            vec!["render", "--spacing", "0,1,1", "truncated.mha"],
            vec!["spacing"],
        ),
        (vec!["render", "--width", "0"], vec!["image"]),
        (
            vec!["render", "--memory-mb", "0", "truncated.nii"],
            vec!["truncated.nii"],
        ),
        (vec!["render", "loop.rhai"], vec!["loop.rhai:2"]),
        (vec!["render", "grow.rhai"], vec!["grow.rhai:2"]),
        (
            vec!["render", "phantoms.rhai"],
            vec!["phantoms.rhai:2", "voxel budget"],
        ),
        (
            vec!["render", "recurse.rhai"],
            vec!["recurse.rhai:2", "nested too deeply"],
        ),
        (
            vec!["render", "unknown-material.rhai"],
            vec!["unknown-material.rhai:2", "nope"],
        ),
        (vec!["render", "zero-image.rhai"], vec!["zero-image.rhai"]),
        (
            vec!["render", "negative-radius.rhai"],
            vec!["negative-radius.rhai:2"],
        ),
        (
            vec!["render", "nan-step.rhai"],
            vec!["nan-step.rhai:3", "step"],
        ),
        (
            vec!["render", "bad-mesh.rhai"],
            vec!["bad-mesh.rhai:2", "bad.obj"],
        ),
        (vec!["render", "syntax.rhai"], vec!["syntax.rhai:1"]),
    ];
    let mut report = Vec::new();
    for (args, needles) in &cases {
        // The case's own flags come last, so they win over the defaults.
        let mut all = vec![args[0]];
        all.extend_from_slice(&sized);
        all.extend_from_slice(&args[1..]);
        let o = brewster(d, &all);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} should fail:\n{err}");
        assert!(!err.contains("panicked"), "{args:?} panicked:\n{err}");
        // Ours start "brewster: error:", the argument parser's "error:".
        let lines: Vec<&str> = err
            .lines()
            .filter(|l| l.starts_with("brewster: error") || l.starts_with("error:"))
            .collect();
        assert_eq!(lines.len(), 1, "{args:?}: not one error line:\n{err}");
        for n in needles {
            assert!(
                lines[0].contains(n),
                "{args:?}: {:?} does not say {n:?}",
                lines[0]
            );
        }
        assert!(leftovers(d).is_empty(), "{args:?} left {:?}", leftovers(d));
        report.push(format!("{:40} {}", args.join(" "), lines[0]));
    }
    println!("{}", report.join("\n"));

    // NIfTI files often carry pixdim 0 for axes nobody measured: a spacing that is not a
    // positive number is replaced by 1, with a warning naming the file and axis; a
    // negative pixdim is a flipped axis, its magnitude is the spacing.
    for (name, warns) in [
        ("zero-spacing.nii", true),
        ("nan-spacing.nii", true),
        ("negative-spacing.nii", false),
    ] {
        let o = brewster(
            d,
            &[
                "render",
                name,
                "-o",
                "warned.png",
                "--width",
                "8",
                "--height",
                "8",
            ],
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "{name}: {err}");
        let warned = err.contains("WARN") && err.contains(name) && err.contains("pixdim");
        assert_eq!(warned, warns, "{name}: {err}");
    }
}

#[test]
fn meshes_that_cannot_be_read_name_themselves() {
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    for (name, body) in [
        (
            "bad.stl",
            &b"solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0\n"[..],
        ),
        (
            "bad.ply",
            &b"ply\nformat ascii 1000000000000000000000000.0\nend_header\n"[..],
        ),
        ("empty.obj", &b""[..]),
    ] {
        std::fs::write(d.join(name), body).unwrap();
        let s = format!("material(\"m\", #{{ color: [1, 1, 1], opacity: 1 }});\nload_mesh(\"{name}\", \"m\");\nrender(\"x\");\n");
        std::fs::write(d.join("m.rhai"), s).unwrap();
        let o = brewster(d, &["render", "m.rhai", "-o", "out.png"]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && !err.contains("panicked"),
            "{name}:\n{err}"
        );
        assert!(
            err.contains(name) && err.contains("m.rhai:2"),
            "{name}:\n{err}"
        );
        assert!(!d.join("out.png").exists());
    }
}

#[test]
fn non_finite_voxels_read_as_empty_and_the_picture_stays_finite() {
    // NaN and ±∞ voxels must read as 0: the picture is the very picture of a twin volume
    // with zeros in their place (a 16-bit PNG could not show a NaN, so compare twins).
    let t = tempfile::tempdir().unwrap();
    let d = t.path();
    let volume = |non_finite: bool| {
        let mut data = Vec::new();
        for i in 0..64 {
            let v = match (i % 4, non_finite) {
                (0, true) => f32::NAN,
                (1, true) => f32::INFINITY,
                (2, true) => f32::NEG_INFINITY,
                (0..=2, false) => 0.0,
                _ => 100.0 + i as f32,
            };
            data.extend_from_slice(&v.to_le_bytes());
        }
        nifti([4, 4, 4], 16, 32, 348, [1.0; 3], &data)
    };
    std::fs::write(d.join("nan.nii"), volume(true)).unwrap();
    std::fs::write(d.join("zero.nii"), volume(false)).unwrap();
    let mut pictures = Vec::new();
    for (input, out) in [("nan.nii", "nan.png"), ("zero.nii", "zero.png")] {
        let o = brewster(
            d,
            &[
                "render",
                input,
                "-o",
                out,
                "--width",
                "16",
                "--height",
                "16",
                "--png16",
                "--linear",
                "--preset",
                "mr-default",
            ],
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let img = image::open(d.join(out)).unwrap().to_rgb16();
        assert_eq!(img.dimensions(), (16, 16));
        pictures.push(img);
    }
    assert!(
        pictures[1].pixels().any(|p| p.0 != [0, 0, 0]),
        "the twin's picture is empty: nothing was compared"
    );
    assert!(
        pictures[0] == pictures[1],
        "non-finite voxels did not read as 0"
    );
}
