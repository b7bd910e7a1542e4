//! End-to-end tests through the `brewster` binary: the demo, determinism across thread
//! counts, real scans with the automatic transfer function, stats and user errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn brewster(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_brewster"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("run brewster")
}

fn data(rel: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(rel);
    assert!(
        p.exists(),
        "{} missing: run scripts/fetch-sample-data.sh",
        p.display()
    );
    p
}

fn ok(o: &Output) {
    assert!(
        o.status.success(),
        "brewster failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn render_without_arguments_writes_the_demo() {
    let dir = tempfile::tempdir().unwrap();
    let o = brewster(dir.path(), &["render", "--width", "160", "--height", "120"]);
    ok(&o);
    let img = image::open(dir.path().join("brewster.png"))
        .unwrap()
        .to_rgb8();
    assert_eq!(img.dimensions(), (160, 120));
    // The head covers a good part of the picture and the background stays dark.
    let lit = img
        .pixels()
        .filter(|p| p.0.iter().map(|&c| c as u32).sum::<u32>() > 200)
        .count();
    assert!(lit > 160 * 120 / 10, "only {lit} bright pixels");
    assert!(img.get_pixel(0, 0).0.iter().all(|&c| c < 60));
}

#[test]
fn threads_one_and_two_write_identical_files() {
    let dir = tempfile::tempdir().unwrap();
    for t in ["1", "2"] {
        let out = format!("t{t}.png");
        ok(&brewster(
            dir.path(),
            &[
                "render",
                "--threads",
                t,
                "--width",
                "128",
                "--height",
                "96",
                "-o",
                &out,
                "--png16",
            ],
        ));
    }
    let a = std::fs::read(dir.path().join("t1.png")).unwrap();
    let b = std::fs::read(dir.path().join("t2.png")).unwrap();
    assert!(a == b, "--threads 1 and --threads 2 differ");
}

#[test]
fn stats_json_lists_every_stage_and_counters() {
    let dir = tempfile::tempdir().unwrap();
    ok(&brewster(
        dir.path(),
        &[
            "render",
            "--width",
            "64",
            "--height",
            "64",
            "--stats-json",
            "s.json",
        ],
    ));
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("s.json")).unwrap()).unwrap();
    let f = &v["frames"][0];
    assert_eq!(f["width"], 64);
    assert_eq!(f["name"], "brewster");
    assert!(f["rays"].as_u64().unwrap() > 0);
    assert!(f["volume_samples"].as_u64().unwrap() > 0);
    assert!(f["geometry_tests"].as_u64().unwrap() > 0);
    assert!(f["wall_s"].as_f64().unwrap() > 0.0);
    for stage in [
        "global_update",
        "scan_data",
        "hybrid_scanning",
        "z_buffer_terminated",
        "write_image",
        "global_cleanup",
    ] {
        assert_eq!(f["stages"][stage], "ran", "{stage}");
    }
    // The demo's light casts shadows: one deep shadow map, built this frame.
    assert_eq!(f["stages"]["shadow_calculation"], "ran");
    assert_eq!(f["shadow_maps_built"], 1);
    assert!(f["shadow_texel_rays"].as_u64().unwrap() > 0);
    assert_eq!(f["stages"]["global_relocate"], "skipped");
}

/// The binary runs on a processor without AVX (qemu's baseline `qemu64` model, which
/// `scripts/fetch-sample-data.sh` installs as qemu-user): it chooses the portable
/// kernels there and writes the bytes it writes natively.
#[test]
#[cfg(target_arch = "x86_64")]
fn the_binary_runs_without_avx_and_writes_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let scan = data("itk/KmeansTest_T1UCharRaw.nii.gz");
    let scan = scan.to_str().unwrap();
    let args = |out: &str, stats: &str| {
        [
            "render",
            scan,
            "--width",
            "40",
            "--height",
            "32",
            "-o",
            out,
            "--stats-json",
            stats,
        ]
        .map(String::from)
    };
    ok(&brewster(
        dir.path(),
        &args("native.png", "native.json")
            .each_ref()
            .map(|s| s.as_str()),
    ));
    let o = Command::new("qemu-x86_64")
        .args(["-cpu", "qemu64", env!("CARGO_BIN_EXE_brewster")])
        .args(args("old.png", "old.json"))
        .current_dir(dir.path())
        .env_remove("BREWSTER_ISA")
        .output()
        .expect("qemu-x86_64 missing: run scripts/fetch-sample-data.sh");
    ok(&o);
    let kernels = |f: &str| -> String {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join(f)).unwrap()).unwrap();
        v["kernels"].as_str().unwrap().to_string()
    };
    assert_eq!(kernels("old.json"), "portable");
    let read = |f: &str| std::fs::read(dir.path().join(f)).unwrap();
    assert!(
        read("native.png") == read("old.png"),
        "the emulated processor's picture differs"
    );
}

/// `--stats-json` names the sample loop's kernels: the processor's choice, or the
/// portable copy when `BREWSTER_ISA=portable` asks for it (the same image either way).
#[test]
fn stats_json_names_the_kernels_and_portable_gives_the_same_image() {
    let dir = tempfile::tempdir().unwrap();
    let run = |isa: Option<&str>, out: &str, stats: &str| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_brewster"));
        c.args(["render", "--width", "48", "--height", "40", "-o", out])
            .args(["--stats-json", stats])
            .current_dir(dir.path())
            .env_remove("BREWSTER_ISA");
        if let Some(isa) = isa {
            c.env("BREWSTER_ISA", isa);
        }
        ok(&c.output().expect("run brewster"));
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join(stats)).unwrap()).unwrap();
        v["kernels"].as_str().unwrap().to_string()
    };
    let chosen = run(None, "a.png", "a.json");
    assert!(
        ["x86-64-v3", "portable"].contains(&chosen.as_str()),
        "{chosen}"
    );
    assert_eq!(run(Some("portable"), "b.png", "b.json"), "portable");
    let (a, b) = (
        std::fs::read(dir.path().join("a.png")).unwrap(),
        std::fs::read(dir.path().join("b.png")).unwrap(),
    );
    assert!(a == b, "the {chosen} and portable kernels differ");
}

#[test]
fn a_real_scan_renders_with_the_automatic_transfer_function() {
    let dir = tempfile::tempdir().unwrap();
    let scan = data("itk/KmeansTest_T1UCharRaw.nii.gz");
    let o = brewster(
        dir.path(),
        &[
            "render",
            scan.to_str().unwrap(),
            "-o",
            "scan.png",
            "--width",
            "96",
            "--height",
            "96",
            "--stats-json",
            "s.json",
        ],
    );
    ok(&o);
    let img = image::open(dir.path().join("scan.png")).unwrap().to_rgb8();
    let lit = img.pixels().filter(|p| p.0[0] > 40).count();
    assert!(
        lit > 96 * 96 / 8,
        "the scan is barely visible: {lit} lit pixels"
    );
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("s.json")).unwrap()).unwrap();
    assert_eq!(
        v["frames"][0]["geometry_tests"], 0,
        "a volume-only render tests no geometry"
    );
}

#[test]
fn user_errors_exit_non_zero_with_one_line_naming_the_cause() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("broken.nii"), [0u8; 100]).unwrap();
    for (args, needle) in [
        (vec!["render", "missing.nii.gz"], "missing.nii.gz"),
        (vec!["render", "broken.nii"], "broken.nii"),
        (
            vec!["render", "--step", "0", "--width", "8", "--height", "8"],
            "step",
        ),
        (vec!["render", "--width", "0"], "image"),
        (
            vec![
                "render",
                "-o",
                "no/such/dir/x.png",
                "--width",
                "8",
                "--height",
                "8",
            ],
            "no/such/dir/x.png",
        ),
    ] {
        let o = brewster(dir.path(), &args);
        assert!(!o.status.success(), "{args:?} should fail");
        let err = String::from_utf8_lossy(&o.stderr);
        let lines: Vec<&str> = err.lines().filter(|l| l.contains("error")).collect();
        assert_eq!(lines.len(), 1, "{args:?}: {err}");
        assert!(lines[0].contains(needle), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    assert!(
        !dir.path().join("brewster.png").exists(),
        "a failed render leaves no image"
    );
}

#[test]
fn stereo_separate_writes_both_fields_and_unfusable_settings_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    ok(&brewster(
        dir.path(),
        &[
            "render",
            "--stereo",
            "separate",
            "--width",
            "64",
            "--height",
            "48",
            "-o",
            "head.png",
            "--stats-json",
            "s.json",
        ],
    ));
    let l = image::open(dir.path().join("head_left.png"))
        .unwrap()
        .to_rgb8();
    let r = image::open(dir.path().join("head_right.png"))
        .unwrap()
        .to_rgb8();
    assert_eq!(l.dimensions(), (64, 48));
    assert!(l != r, "the two fields must differ");
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("s.json")).unwrap()).unwrap();
    assert_eq!(v["frames"].as_array().unwrap().len(), 2);
    assert_eq!(v["frames"][0]["name"], "head_left");
    ok(&brewster(
        dir.path(),
        &[
            "render",
            "--stereo",
            "anaglyph-dubois",
            "--width",
            "32",
            "--height",
            "32",
            "-o",
            "a.png",
        ],
    ));
    assert_eq!(image::open(dir.path().join("a.png")).unwrap().width(), 32);
    let o = brewster(
        dir.path(),
        &[
            "render",
            "--stereo",
            "wide-eyed",
            "--object-distance",
            "-80",
            "-o",
            "w.png",
        ],
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("diverge"));
    assert!(!dir.path().join("w.png").exists());
}

fn scene(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenes")
        .join(name)
        .display()
        .to_string()
}

#[test]
fn a_frame_range_writes_exactly_those_frames_identical_to_the_full_run() {
    let dir = tempfile::tempdir().unwrap();
    let orbit = scene("orbit.rhai");
    ok(&brewster(
        dir.path(),
        &[
            "render",
            &orbit,
            "--out-dir",
            "full",
            "--width",
            "40",
            "--height",
            "40",
            "--stats-json",
            "s.json",
        ],
    ));
    ok(&brewster(
        dir.path(),
        &[
            "render",
            &orbit,
            "--out-dir",
            "part",
            "--frames",
            "10..12",
            "--width",
            "40",
            "--height",
            "40",
        ],
    ));
    let full: Vec<_> = std::fs::read_dir(dir.path().join("full"))
        .unwrap()
        .collect();
    assert_eq!(full.len(), 36);
    let mut part: Vec<String> = std::fs::read_dir(dir.path().join("part"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    part.sort();
    assert_eq!(part, vec!["orbit-10.png", "orbit-11.png", "orbit-12.png"]);
    for f in &part {
        let a = std::fs::read(dir.path().join("full").join(f)).unwrap();
        let b = std::fs::read(dir.path().join("part").join(f)).unwrap();
        assert!(a == b, "{f} differs between the full run and the sub-range");
    }
    let v: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("s.json")).unwrap()).unwrap();
    let frames = v["frames"].as_array().unwrap();
    assert_eq!(frames.len(), 36);
    assert_eq!(
        frames[1]["stages"]["global_update"], "reused",
        "a camera-only animation reuses Global_Update"
    );
    let o = brewster(dir.path(), &["render", &orbit, "--frames", "30..40"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("0..35"));
}

#[test]
fn example_scenes_render() {
    let dir = tempfile::tempdir().unwrap();
    for s in ["head.rhai", "hybrid.rhai"] {
        ok(&brewster(
            dir.path(),
            &[
                "render",
                &scene(s),
                "--out-dir",
                ".",
                "--width",
                "64",
                "--height",
                "64",
            ],
        ));
        let name = s.replace(".rhai", ".png");
        let img = image::open(dir.path().join(&name)).unwrap().to_rgb8();
        let lit = img
            .pixels()
            .filter(|p| p.0.iter().map(|&c| c as u32).sum::<u32>() > 150)
            .count();
        assert!(lit > 64 * 64 / 10, "{name}: only {lit} lit pixels");
    }
}

#[test]
fn script_errors_name_file_line_and_column() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(
        dir.path().join("bad.rhai"),
        "material(\"m\", #{});\nlet s = sphere([0, 0, 0], 1, \"nope\");\n",
    )
    .unwrap();
    let o = brewster(dir.path(), &["render", "bad.rhai"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("bad.rhai:2:9: "), "{err}");
    assert!(err.contains("unknown material 'nope'"), "{err}");
    assert_eq!(err.lines().count(), 1, "{err}");
    std::fs::write(
        dir.path().join("forever.rhai"),
        "let i = 0;\nwhile true { i += 1; }\n",
    )
    .unwrap();
    let o = brewster(dir.path(), &["render", "forever.rhai"]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("operation limit"));
}

#[test]
fn video_collects_the_frames_of_the_run() {
    use image::AnimationDecoder;
    let dir = tempfile::tempdir().unwrap();
    let orbit = scene("orbit.rhai");
    ok(&brewster(
        dir.path(),
        &[
            "render",
            &orbit,
            "--out-dir",
            "f",
            "--frames",
            "3..6",
            "--width",
            "24",
            "--height",
            "24",
            "--video",
            "o.gif",
        ],
    ));
    let f = std::fs::File::open(dir.path().join("o.gif")).unwrap();
    let frames = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(f))
        .unwrap()
        .into_frames()
        .count();
    assert_eq!(frames, 4);
    // A format that needs ffmpeg: refused up front when ffmpeg is missing (a PATH
    // without it), before any work.
    let empty = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_brewster"))
        .args(["render", &orbit, "--out-dir", "g", "--video", "o.mp4"])
        .current_dir(dir.path())
        .env("PATH", empty.path())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("ffmpeg"));
    assert!(!dir.path().join("g").exists());
}

/// `--video` through ffmpeg (which `scripts/fetch-sample-data.sh` installs): the video has
/// the run's frames, at the frames' size (odd sizes padded to even), and decodes to the
/// pictures written beside it within the chroma subsampling's error.
#[test]
fn video_through_ffmpeg_holds_the_frames_of_the_run() {
    let has = |tool: &str| {
        Command::new(tool)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    };
    assert!(
        has("ffmpeg") && has("ffprobe"),
        "ffmpeg missing: run scripts/fetch-sample-data.sh"
    );
    let dir = tempfile::tempdir().unwrap();
    let orbit = scene("orbit.rhai");
    let render = |size: [&str; 2], video: &str, out: &str| {
        ok(&brewster(
            dir.path(),
            &[
                "render",
                &orbit,
                "--out-dir",
                out,
                "--frames",
                "0..4",
                "--width",
                size[0],
                "--height",
                size[1],
                "--video",
                video,
            ],
        ))
    };
    let probe = |video: &str| -> (u32, u32, u32) {
        let o = Command::new("ffprobe")
            .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
            .args([
                "-show_entries",
                "stream=width,height,nb_read_frames",
                "-of",
                "csv=p=0",
            ])
            .arg(dir.path().join(video))
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        let v: Vec<u32> = text.trim().split(',').map(|x| x.parse().unwrap()).collect();
        (v[0], v[1], v[2])
    };
    render(["32", "24"], "o.mp4", "f");
    assert_eq!(probe("o.mp4"), (32, 24, 5));
    render(["25", "23"], "odd.mkv", "g");
    assert_eq!(probe("odd.mkv"), (26, 24, 5));
    // Decoded back to RGB, each frame is its PNG within what 4:2:0 loses.
    let o = Command::new("ffmpeg")
        .args(["-v", "error", "-i"])
        .arg(dir.path().join("o.mp4"))
        .args(["-f", "rawvideo", "-pix_fmt", "rgb24", "-"])
        .output()
        .unwrap();
    assert!(o.status.success());
    assert_eq!(o.stdout.len(), 5 * 32 * 24 * 3);
    let mut pngs: Vec<_> = std::fs::read_dir(dir.path().join("f"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "png"))
        .collect();
    pngs.sort();
    assert_eq!(pngs.len(), 5);
    for (i, p) in pngs.iter().enumerate() {
        let png = image::open(p).unwrap().to_rgb8();
        let frame = &o.stdout[i * 32 * 24 * 3..(i + 1) * 32 * 24 * 3];
        let err: f64 = png
            .as_raw()
            .iter()
            .zip(frame)
            .map(|(&a, &b)| (a as f64 - b as f64).abs())
            .sum::<f64>()
            / frame.len() as f64;
        assert!(err < 6.0, "{}: mean error {err:.2} of 255", p.display());
    }
}

/// The stereo modes that make one picture of the two fields (every mode but the ones that
/// write files of their own: separate, frame-sequential, mpo).
fn crate_stereo_modes() -> Vec<&'static str> {
    let modes = [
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
    ];
    // Every named mode is either here or writes its own files.
    for name in brewster_scene::StereoMode::NAMES {
        assert!(
            modes.contains(name) || ["separate", "frame-sequential", "mpo"].contains(name),
            "stereo mode {name} is not tested"
        );
    }
    modes.to_vec()
}

#[test]
fn every_stereo_mode_writes_its_files() {
    use image::AnimationDecoder;
    let dir = tempfile::tempdir().unwrap();
    let size = ["--width", "48", "--height", "40"];
    // The two fields alone, then every picture made of them, checked against them.
    let mut a = vec!["render", "--stereo", "separate", "-o", "f.png"];
    a.extend(size);
    ok(&brewster(dir.path(), &a));
    let field = |n: &str| image::open(dir.path().join(n)).unwrap().to_rgb8();
    let (l, r) = (field("f_left.png"), field("f_right.png"));
    assert_eq!(l.dimensions(), (48, 40));
    assert!(l != r, "the two fields are the same picture");
    let gap = 5u32;
    for mode in crate_stereo_modes() {
        let out = format!("{mode}.png");
        let g = gap.to_string();
        let mut a = vec!["render", "--stereo", mode, "-o", &out, "--gap", &g];
        a.extend(size);
        ok(&brewster(dir.path(), &a));
        let img = image::open(dir.path().join(&out)).unwrap().to_rgb8();
        // Pixel (x, y) of the picture from the fields' pixels, where the mode is defined
        // by placement or by channels taken whole.
        let black = image::Rgb([0u8, 0, 0]);
        let expect = |x: u32, y: u32| -> Option<image::Rgb<u8>> {
            let beside = |a: &image::RgbImage, b: &image::RgbImage, gap: u32| {
                if x < 48 {
                    *a.get_pixel(x, y)
                } else if x < 48 + gap {
                    black
                } else {
                    *b.get_pixel(x - 48 - gap, y)
                }
            };
            match mode {
                "side-by-side" => Some(beside(&l, &r, 0)),
                "wide-eyed" => Some(beside(&l, &r, gap)),
                "cross-eyed" => Some(beside(&r, &l, gap)),
                "top-bottom" => Some(if y < 40 {
                    *l.get_pixel(x, y)
                } else {
                    *r.get_pixel(x, y - 40)
                }),
                "anaglyph-color" => {
                    let (a, b) = (l.get_pixel(x, y), r.get_pixel(x, y));
                    Some(image::Rgb([a[0], b[1], b[2]]))
                }
                _ => None,
            }
        };
        let (w, h) = match mode {
            "side-by-side" => (96, 40),
            "wide-eyed" | "cross-eyed" => (96 + gap, 40),
            "top-bottom" => (48, 80),
            _ => (48, 40),
        };
        assert_eq!(img.dimensions(), (w, h), "{mode}");
        let mut checked = false;
        for (x, y, p) in img.enumerate_pixels() {
            if let Some(e) = expect(x, y) {
                assert_eq!(*p, e, "{mode}: pixel ({x}, {y})");
                checked = true;
            }
        }
        match mode {
            // Grey anaglyphs: one grey per eye, so red-cyan's green and blue agree and
            // red-green's blue is dark.
            "anaglyph-gray" => assert!(img.pixels().all(|p| p[1] == p[2]), "{mode}"),
            "anaglyph-gray-rg" => assert!(img.pixels().all(|p| p[2] == 0), "{mode}"),
            // Not one of the fields, nor blank.
            _ if !checked => {
                assert!(img != l && img != r, "{mode}");
                assert!(img.pixels().any(|p| p != &black), "{mode} is black");
            }
            _ => {}
        }
    }
    let mut a = vec![
        "render",
        "--stereo",
        "mpo",
        "-o",
        "pair.png",
        "--depth-maps",
    ];
    a.extend(size);
    ok(&brewster(dir.path(), &a));
    let mpo = std::fs::read(dir.path().join("pair.mpo")).unwrap();
    assert!(mpo.windows(2).filter(|w| w == &[0xFF, 0xD8]).count() >= 2);
    assert!(mpo.windows(4).any(|w| w == b"MPF\0"));
    let d = image::open(dir.path().join("pair_left_depth.png")).unwrap();
    assert_eq!(d.color(), image::ColorType::L16);
    // Frame-sequential: both fields as files, and L, R per frame in a video.
    let orbit = scene("orbit.rhai");
    ok(&brewster(
        dir.path(),
        &[
            "render",
            &orbit,
            "--frames",
            "0..1",
            "--out-dir",
            "fs",
            "--stereo",
            "frame-sequential",
            "--width",
            "24",
            "--height",
            "24",
            "--video",
            "fs.gif",
        ],
    ));
    assert!(
        dir.path().join("fs/orbit-00_left.png").exists()
            && dir.path().join("fs/orbit-01_right.png").exists()
    );
    let f = std::fs::File::open(dir.path().join("fs.gif")).unwrap();
    assert_eq!(
        image::codecs::gif::GifDecoder::new(std::io::BufReader::new(f))
            .unwrap()
            .into_frames()
            .count(),
        4
    );
}

/// A volume that would not fit in half the available memory (here said to be 4 MiB by
/// `BREWSTER_MEMORY_AVAILABLE_MB`) is streamed from its file with a one-line notice, in
/// passes within that budget, and gives the in-core picture's bytes; `--memory-mb` still
/// sets the budget (no notice), and where memory is plenty the volume is loaded.
#[test]
fn a_volume_too_big_for_memory_is_streamed_with_a_notice_and_the_same_picture() {
    let dir = tempfile::tempdir().unwrap();
    let scan = data("mricron/ch2.nii.gz");
    let run = |available: &str, extra: &[&str], out: &str| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_brewster"));
        c.args(["render", scan.to_str().unwrap(), "-o", out])
            .args([
                "--width",
                "64",
                "--height",
                "64",
                "--stats-json",
                &format!("{out}.json"),
            ])
            .args(extra)
            .current_dir(dir.path())
            .env("BREWSTER_MEMORY_AVAILABLE_MB", available);
        let o = c.output().expect("run brewster");
        ok(&o);
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.path().join(format!("{out}.json"))).unwrap())
                .unwrap();
        (
            String::from_utf8_lossy(&o.stderr).into_owned(),
            std::fs::read(dir.path().join(out)).unwrap(),
            v["frames"][0]["peak_resident_slices"].as_u64().unwrap(),
        )
    };
    let (quiet, in_core, all) = run("100000", &[], "a.png");
    assert!(!quiet.contains("streamed"), "{quiet}");
    let (notice, streamed, resident) = run("4", &[], "b.png");
    let lines: Vec<&str> = notice
        .lines()
        .filter(|l| l.contains("streamed from the file"))
        .collect();
    assert_eq!(lines.len(), 1, "one notice: {notice}");
    assert!(
        lines[0].contains("ch2.nii.gz") && lines[0].contains("181×217×181"),
        "{}",
        lines[0]
    );
    assert!(
        resident < all,
        "{resident} of {all} slices resident at once"
    );
    assert!(streamed == in_core, "the streamed picture differs");
    let (none, _, _) = run("4", &["--memory-mb", "64"], "c.png");
    assert!(!none.contains("streamed"), "{none}");
}
