//! Golden images: small renders of every shipped scene and of each feature (stereo modes,
//! anti-aliasing methods, shadows, cutting, CSG, streaming, the farm) through the
//! `brewster` binary, compared pixel for pixel with the PNGs under `tests/golden/`.
//!
//! A golden image changes only on purpose: `scripts/update-golden.sh` rewrites them
//! (`BREWSTER_UPDATE_GOLDEN=1`), and the commit that changes one names it and says why.
//! On a mismatch the rendered file is kept under `target/golden-mismatch/` to look at.

use std::path::{Path, PathBuf};
use std::process::Command;

/// One render: the arguments after `brewster`, run in an empty directory, and the golden
/// case whose images it must reproduce (its own, or another case's where the program
/// promises the same bits: streaming, no BSP, the farm).
struct Case {
    name: &'static str,
    args: Vec<String>,
    same_as: Option<&'static str>,
    /// Environment of the run (`BREWSTER_ISA=portable` forces the portable sample loop).
    env: Vec<(&'static str, &'static str)>,
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn golden_dir() -> PathBuf {
    repo().join("tests/golden")
}

fn path_arg(rel: &str) -> String {
    repo().join(rel).to_string_lossy().into_owned()
}

fn case(name: &'static str, args: &[&str]) -> Case {
    let args = args
        .iter()
        .map(|a| match a.strip_prefix('@') {
            Some(rel) => path_arg(rel),
            None => a.to_string(),
        })
        .collect();
    Case {
        name,
        args,
        same_as: None,
        env: Vec::new(),
    }
}

fn same(mut c: Case, as_case: &'static str) -> Case {
    c.same_as = Some(as_case);
    c
}

/// `c` on the portable sample loop, held to the images of `as_case` (which the x86-64-v3
/// loop renders where the processor has it): the two loops give the same bits.
fn portable(mut c: Case, as_case: &'static str) -> Case {
    c.env.push(("BREWSTER_ISA", "portable"));
    same(c, as_case)
}

/// The demo at a small size, 16-bit so that a change below 8 bits shows too.
fn demo(name: &'static str, extra: &[&str]) -> Case {
    let mut a = vec![
        "render", "--width", "96", "--height", "72", "--png16", "-o", "out.png",
    ];
    a.extend_from_slice(extra);
    case(name, &a)
}

fn stereo(mode: &'static str) -> Case {
    let name: &'static str = Box::leak(format!("stereo-{mode}").into_boxed_str());
    case(
        name,
        &[
            "render", "--width", "64", "--height", "48", "--stereo", mode, "-o", "out.png",
        ],
    )
}

fn scene(name: &'static str, script: &str, extra: &[&str]) -> Case {
    let script = format!("@{script}");
    let mut a = vec![
        "render",
        script.as_str(),
        "--png16",
        "--out-dir",
        ".",
        "--threads",
        "2",
    ];
    a.extend_from_slice(extra);
    case(name, &a)
}

/// A real scan through `command` (`render` or `cluster`) at 72², 16-bit.
fn scan(name: &'static str, command: &str, file: &str, extra: &[&str]) -> Case {
    let file = format!("@{file}");
    let mut a = vec![
        command,
        file.as_str(),
        "--width",
        "72",
        "--height",
        "72",
        "--png16",
        "-o",
        "out.png",
    ];
    a.extend_from_slice(extra);
    case(name, &a)
}

fn cases() -> Vec<Case> {
    let small = ["--width", "80", "--height", "80"];
    let orbit_frames = ["--frames", "0..2", "--width", "64", "--height", "64"];
    let mut c = vec![
        // The demo and its quality settings.
        demo("demo", &[]),
        demo("demo-shadows-rays", &["--shadows", "rays"]),
        demo("demo-shadows-off", &["--shadows", "off"]),
        demo("demo-shadow-map-64", &["--shadows", "map:64:256"]),
        demo("demo-aa-jittered", &["--antialias", "jittered:4"]),
        demo("demo-aa-adaptive", &["--antialias", "adaptive:0.05:2"]),
        demo("demo-aa-subsample", &["--antialias", "subsample:2"]),
        demo("demo-nearest", &["--interpolation", "nearest"]),
        demo(
            "demo-cubic",
            &["--interpolation", "cubic", "--gradient", "cubic"],
        ),
        demo("demo-sobel", &["--gradient", "sobel"]),
        demo("demo-step-1.5", &["--step", "1.5"]),
        demo("demo-linear", &["--linear"]),
        // Plain equidistant sampling (neither jittered nor pre-integrated), and the
        // projections through the demo (its cutting sphere, its geometry in front).
        demo("demo-plain", &["--no-jitter", "--no-preintegration"]),
        demo("demo-mip", &["--blend", "mip"]),
        demo("demo-minip", &["--blend", "minip"]),
        demo("demo-average", &["--blend", "average"]),
        demo("demo-depth-map", &["--depth-maps"]),
        case(
            "demo-8bit",
            &["render", "--width", "96", "--height", "72", "-o", "out.png"],
        ),
        // Promised identical to the demo: streaming in small blocks and passes, no BSP,
        // one thread.
        same(
            demo(
                "demo-streamed",
                &["--memory-mb", "3", "--block-slices", "2"],
            ),
            "demo",
        ),
        same(demo("demo-no-bsp", &["--no-bsp"]), "demo"),
        same(demo("demo-one-thread", &["--threads", "1"]), "demo"),
        // The portable sample loop gives the x86-64-v3 loop's bits: shadows, half-
        // precision packs blended pairwise, a label volume, streaming.
        portable(demo("demo-portable", &[]), "demo"),
        portable(
            scene(
                "scene-bench-head-portable",
                "scenes/bench-head.rhai",
                &small,
            ),
            "scene-bench-head",
        ),
        portable(
            scene("scene-head-portable", "scenes/head.rhai", &small),
            "scene-head",
        ),
        portable(
            scan(
                "scan-kmeans-streamed-portable",
                "render",
                "data/itk/KmeansTest_T1UCharRaw.nii.gz",
                &["--memory-mb", "1"],
            ),
            "scan-kmeans",
        ),
        // Every shipped scene.
        scene("scene-hybrid", "scenes/hybrid.rhai", &small),
        scene("scene-side", "scenes/side.rhai", &small),
        scene("scene-orbit", "scenes/orbit.rhai", &orbit_frames),
        scene("scene-head", "scenes/head.rhai", &small),
        scene("scene-bench-head", "scenes/bench-head.rhai", &small),
        scene("scene-mni", "scenes/mni.rhai", &small),
        // Feature scenes of this folder.
        scene("geometry", "tests/golden/scenes/geometry.rhai", &[]),
        scene("effects", "tests/golden/scenes/effects.rhai", &[]),
        scene("transfer", "tests/golden/scenes/transfer.rhai", &[]),
        scene("interleave", "tests/golden/scenes/interleave.rhai", &[]),
        scene("ortho", "tests/golden/scenes/ortho.rhai", &[]),
        scene("jitter", "tests/golden/scenes/jitter.rhai", &[]),
        // Real scans with the automatic materials, one of them streamed from its file.
        scan("scan-colin27", "render", "data/mricron/ch2.nii.gz", &[]),
        // A real scan's transfer function read at the samples alone, and its MIP.
        scan(
            "scan-colin27-sampled",
            "render",
            "data/mricron/ch2.nii.gz",
            &["--no-preintegration", "--no-jitter"],
        ),
        scan(
            "scan-colin27-mip",
            "render",
            "data/mricron/ch2.nii.gz",
            &["--blend", "mip"],
        ),
        scan(
            "scan-colin27-mr-brain-left",
            "render",
            "data/mricron/ch2.nii.gz",
            &["--preset", "mr-brain", "--view", "left"],
        ),
        scan(
            "scan-kmeans",
            "render",
            "data/itk/KmeansTest_T1UCharRaw.nii.gz",
            &[],
        ),
        same(
            scan(
                "scan-kmeans-streamed",
                "render",
                "data/itk/KmeansTest_T1UCharRaw.nii.gz",
                &["--memory-mb", "1"],
            ),
            "scan-kmeans",
        ),
        // The farm: two slave processes write the stand-alone frames' bits (an oblique
        // scan too: the slaves trace in its grid frame as the stand-alone render does).
        same(
            scan(
                "farm-scan-kmeans",
                "cluster",
                "data/itk/KmeansTest_T1UCharRaw.nii.gz",
                &["--slaves", "2", "--slave-threads", "1"],
            ),
            "scan-kmeans",
        ),
        // An orthographic view with a shadow map on the farm: the slaves' map tiles for
        // parallel rays.
        same(
            case(
                "farm-ortho",
                &[
                    "cluster",
                    "--slaves",
                    "2",
                    "--slave-threads",
                    "1",
                    "@tests/golden/scenes/ortho.rhai",
                    "--png16",
                    "--out-dir",
                    ".",
                ],
            ),
            "ortho",
        ),
        same(
            case(
                "farm-jitter",
                &[
                    "cluster",
                    "--slaves",
                    "2",
                    "--slave-threads",
                    "1",
                    "@tests/golden/scenes/jitter.rhai",
                    "--png16",
                    "--out-dir",
                    ".",
                ],
            ),
            "jitter",
        ),
        same(
            case(
                "farm-orbit",
                &[
                    "cluster",
                    "--slaves",
                    "2",
                    "--slave-threads",
                    "1",
                    "@scenes/orbit.rhai",
                    "--png16",
                    "--out-dir",
                    ".",
                    "--frames",
                    "0..2",
                    "--width",
                    "64",
                    "--height",
                    "64",
                ],
            ),
            "scene-orbit",
        ),
        same(
            case(
                "farm-demo-stereo",
                &[
                    "cluster",
                    "--slaves",
                    "2",
                    "--slave-threads",
                    "1",
                    "--width",
                    "64",
                    "--height",
                    "48",
                    "--stereo",
                    "separate",
                    "-o",
                    "out.png",
                ],
            ),
            "stereo-separate",
        ),
    ];
    for mode in [
        "separate",
        "frame-sequential",
        "anaglyph-gray",
        "anaglyph-gray-rg",
        "anaglyph-color",
        "anaglyph-dubois",
        "wide-eyed",
        "cross-eyed",
        "side-by-side",
        "top-bottom",
        "autostereogram",
        "autostereogram-texture",
    ] {
        c.push(stereo(mode));
    }
    c
}

/// A decoded picture: its colour type, size and samples as bytes.
#[derive(PartialEq)]
struct Pixels {
    color: image::ColorType,
    width: u32,
    height: u32,
    bytes: Vec<u8>,
}

fn decode(path: &Path) -> Result<Pixels, String> {
    let img = image::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(Pixels {
        color: img.color(),
        width: img.width(),
        height: img.height(),
        bytes: img.as_bytes().to_vec(),
    })
}

/// How two pictures differ, or `None` when every sample is equal.
fn difference(golden: &Pixels, actual: &Pixels) -> Option<String> {
    if golden.color != actual.color
        || (golden.width, golden.height) != (actual.width, actual.height)
    {
        return Some(format!(
            "{:?} {}×{} instead of {:?} {}×{}",
            actual.color, actual.width, actual.height, golden.color, golden.width, golden.height
        ));
    }
    if golden.bytes == actual.bytes {
        return None;
    }
    let per_pixel = golden.bytes.len() / (golden.width * golden.height) as usize;
    let differing: Vec<usize> = (0..(golden.width * golden.height) as usize)
        .filter(|&p| {
            golden.bytes[p * per_pixel..(p + 1) * per_pixel]
                != actual.bytes[p * per_pixel..(p + 1) * per_pixel]
        })
        .collect();
    let first = differing[0];
    Some(format!(
        "{} of {} pixels differ, the first at ({}, {})",
        differing.len(),
        golden.width * golden.height,
        first as u32 % golden.width,
        first as u32 / golden.width
    ))
}

/// The PNG files a run wrote, sorted by name.
fn written(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("read the output directory")
        .filter_map(|e| {
            let name = e.ok()?.file_name().to_string_lossy().into_owned();
            name.ends_with(".png").then_some(name)
        })
        .collect();
    names.sort();
    names
}

/// The golden file of one output of a case: `CASE.png` for a lone `out.png`, else
/// `CASE--FILE`.
fn golden_name(case: &str, file: &str, lone: bool) -> String {
    if lone && file == "out.png" {
        format!("{case}.png")
    } else {
        format!("{case}--{file}")
    }
}

fn run(case: &Case, dir: &Path) -> Result<(), String> {
    let out = Command::new(env!("CARGO_BIN_EXE_brewster"))
        .args(&case.args)
        .envs(case.env.iter().copied())
        .current_dir(dir)
        .output()
        .map_err(|e| format!("cannot start brewster: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "brewster {} failed: {}",
            case.args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    Ok(())
}

/// Renders a case and compares (or, when updating, stores) its pictures.
fn check(case: &Case, update: bool) -> Result<(), String> {
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    run(case, dir.path())?;
    let files = written(dir.path());
    if files.is_empty() {
        return Err("wrote no PNG".into());
    }
    let lone = files.len() == 1;
    let target = case.same_as.unwrap_or(case.name);
    if update && case.same_as.is_none() {
        for f in &files {
            std::fs::copy(
                dir.path().join(f),
                golden_dir().join(golden_name(target, f, lone)),
            )
            .map_err(|e| format!("store {f}: {e}"))?;
        }
        return Ok(());
    }
    let mut expected: Vec<String> = std::fs::read_dir(golden_dir())
        .map_err(|e| e.to_string())?
        .filter_map(|e| {
            let name = e.ok()?.file_name().to_string_lossy().into_owned();
            (name == format!("{target}.png") || name.starts_with(&format!("{target}--")))
                .then_some(name)
        })
        .collect();
    expected.sort();
    let mut got: Vec<String> = files.iter().map(|f| golden_name(target, f, lone)).collect();
    got.sort();
    if expected != got {
        return Err(format!(
            "wrote {got:?}, the golden images are {expected:?} (scripts/update-golden.sh stores new ones)"
        ));
    }
    let mut problems = Vec::new();
    for f in &files {
        let name = golden_name(target, f, lone);
        let golden = decode(&golden_dir().join(&name))?;
        let actual = decode(&dir.path().join(f))?;
        if let Some(why) = difference(&golden, &actual) {
            let keep = repo().join("target/golden-mismatch");
            let _ = std::fs::create_dir_all(&keep);
            let kept = keep.join(format!("{}--{name}", case.name));
            let _ = std::fs::copy(dir.path().join(f), &kept);
            problems.push(format!("{name}: {why} (rendered: {})", kept.display()));
        }
    }
    if problems.is_empty() {
        Ok(())
    } else {
        Err(problems.join("; "))
    }
}

#[test]
fn every_golden_image_is_reproduced_pixel_for_pixel() {
    let update = std::env::var_os("BREWSTER_UPDATE_GOLDEN").is_some_and(|v| v == "1");
    let cases = cases();
    assert!(cases.len() >= 30, "only {} golden cases", cases.len());
    // Cases that store their own images first, so an update is complete before the
    // cases that are held to another case's images are checked.
    let (own, shared): (Vec<&Case>, Vec<&Case>) = cases.iter().partition(|c| c.same_as.is_none());
    let failures: Vec<String> = own
        .into_iter()
        .chain(shared)
        .filter_map(|c| check(c, update).err().map(|e| format!("{}: {e}", c.name)))
        .collect();
    assert!(
        failures.is_empty(),
        "{} golden case(s) failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn no_golden_image_is_left_without_its_case() {
    let cases = cases();
    let names: Vec<&str> = cases.iter().map(|c| c.name).collect();
    let orphans: Vec<String> = std::fs::read_dir(golden_dir())
        .expect("tests/golden")
        .filter_map(|e| {
            let name = e.ok()?.file_name().to_string_lossy().into_owned();
            let stem = name.strip_suffix(".png")?;
            let case = stem.split("--").next().unwrap_or(stem);
            (!names.contains(&case)).then_some(name)
        })
        .collect();
    assert!(orphans.is_empty(), "golden images of no case: {orphans:?}");
}

#[test]
fn a_single_changed_sample_fails_the_comparison() {
    // The comparison itself must be able to fail: a copy of a golden picture with one
    // sample of one pixel raised by one is reported as one differing pixel there.
    let golden = decode(&golden_dir().join("demo.png")).expect("tests/golden/demo.png");
    assert!(difference(&golden, &golden).is_none());
    let mut changed = Pixels {
        bytes: golden.bytes.clone(),
        ..golden
    };
    let per_pixel = changed.bytes.len() / (changed.width * changed.height) as usize;
    let (x, y) = (changed.width / 2, changed.height / 3);
    let at = ((y * changed.width + x) as usize) * per_pixel + per_pixel - 1;
    changed.bytes[at] = changed.bytes[at].wrapping_add(1);
    let golden = decode(&golden_dir().join("demo.png")).unwrap();
    let why = difference(&golden, &changed).expect("a changed sample is a difference");
    assert!(
        why.starts_with("1 of ") && why.ends_with(&format!("at ({x}, {y})")),
        "{why}"
    );
}
