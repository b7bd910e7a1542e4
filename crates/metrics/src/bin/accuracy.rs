//! The accuracy-versus-time report (issue 5): renders fixed scenes under each setting of
//! each quality knob, compares every picture with a converged reference of the same
//! scene, and writes `accuracy.json` plus the tables of `docs/accuracy.md`.
//! `scripts/accuracy-report.sh` runs it and plots the figure.

use anyhow::{Context, Result};
use brewster_math::Vec3;
use brewster_metrics::{compare, Errors, Rgb};
use brewster_render::Renderer;
use brewster_scene::{Antialias, Gradient, Interleave, Interpolation, Scene, ShadowMethod};
use clap::Parser;
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Parser)]
#[command(about = "Render each quality setting against a converged reference; write the tables")]
struct Args {
    /// Where accuracy.json, accuracy.md and the pictures go.
    #[arg(long, default_value = "target/accuracy")]
    out: PathBuf,
    /// Timed runs per setting (the median is reported).
    #[arg(long, default_value_t = 3)]
    runs: usize,
    /// Image width and height.
    #[arg(long, default_value_t = 128)]
    size: u32,
    /// Scenes: demo, head (scenes/head.rhai, needs the sample data), hybrid.
    #[arg(long, value_delimiter = ',', default_value = "demo,head,hybrid")]
    scenes: Vec<String>,
    /// Render threads.
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// The repository root (for scenes/).
    #[arg(long, default_value = ".")]
    root: PathBuf,
}

/// One knob's setting: a name and how it changes the base scene.
struct Setting {
    knob: &'static str,
    name: String,
    apply: Box<dyn Fn(&mut Scene)>,
}

#[derive(Serialize)]
struct Row {
    scene: String,
    knob: &'static str,
    setting: String,
    median_s: f64,
    times_s: Vec<f64>,
    rays_cast: u64,
    volume_samples: u64,
    #[serde(flatten)]
    errors: Errors,
}

fn set(knob: &'static str, name: impl Into<String>, f: impl Fn(&mut Scene) + 'static) -> Setting {
    Setting {
        knob,
        name: name.into(),
        apply: Box::new(f),
    }
}

/// The base every row starts from: the renderer's defaults with every light casting
/// shadows (from a 256² map).
fn base(mut s: Scene, size: u32) -> Scene {
    s.settings.width = size;
    s.settings.height = size;
    for l in &mut s.lights {
        l.shadows = true;
    }
    s
}

/// The converged reference: fine step, cubic reconstruction and gradient, 4 × 4 rays
/// per pixel, exact shadow rays; plain equidistant sampling (what the fine step makes
/// converge, neither pre-integration nor jitter needed).
fn reference(s: &mut Scene) {
    s.settings.step = 0.125;
    s.settings.preintegration = false;
    s.settings.jitter = false;
    if let Some(v) = &mut s.volume {
        v.interpolation = Interpolation::Cubic;
    }
    s.settings.gradient = Gradient::Cubic;
    s.settings.antialias = Antialias::Subsample { n: 4 };
    s.settings.shadows.method = ShadowMethod::Rays;
}

fn settings() -> Vec<Setting> {
    let mut v = vec![set(
        "base",
        "defaults (step 0.5, pre-integrated, jittered, trilinear, central, 1 ray, map 256²)",
        |_| {},
    )];
    // Pre-integration and jittered sampling, on and off, at three steps.
    for step in [1.0f32, 0.5, 0.25] {
        for (pre, jitter, what) in [
            (false, false, "plain"),
            (true, false, "pre-integrated"),
            (false, true, "jittered"),
            (true, true, "both"),
        ] {
            if step == 0.5 && pre && jitter {
                continue;
            }
            v.push(set("sampling", format!("step {step}, {what}"), move |s| {
                s.settings.step = step;
                (s.settings.preintegration, s.settings.jitter) = (pre, jitter);
            }));
        }
    }
    for step in [2.0f32, 1.0, 0.25, 0.125] {
        v.push(set("step", format!("step {step}"), move |s| {
            s.settings.step = step
        }));
    }
    for (name, i) in [
        ("nearest", Interpolation::Nearest),
        ("cubic", Interpolation::Cubic),
    ] {
        v.push(set("interpolation", name, move |s| {
            if let Some(v) = &mut s.volume {
                v.interpolation = i;
            }
        }));
    }
    for (name, g) in [("sobel", Gradient::Sobel), ("cubic", Gradient::Cubic)] {
        v.push(set("gradient", name, move |s| s.settings.gradient = g));
    }
    v.push(set("interpolation+gradient", "cubic + cubic", |s| {
        if let Some(v) = &mut s.volume {
            v.interpolation = Interpolation::Cubic;
        }
        s.settings.gradient = Gradient::Cubic;
    }));
    for n in [4u32, 16, 64] {
        v.push(set("antialias", format!("jittered {n}"), move |s| {
            s.settings.antialias = Antialias::Jittered { samples: n }
        }));
    }
    for (t, l) in [(0.05f32, 1u32), (0.02, 2)] {
        v.push(set("antialias", format!("adaptive {t} ×{l}"), move |s| {
            s.settings.antialias = Antialias::Adaptive {
                threshold: t,
                levels: l,
            }
        }));
    }
    for n in [2u32, 4] {
        v.push(set("antialias", format!("subsample {n}×{n}"), move |s| {
            s.settings.antialias = Antialias::Subsample { n }
        }));
    }
    for r in [64u32, 128, 512, 1024] {
        v.push(set(
            "shadows",
            format!("map {r}², {} bins", r / 2),
            move |s| {
                s.settings.shadows.resolution = r;
                s.settings.shadows.depth_bins = r / 2;
            },
        ));
    }
    v.push(set("shadows", "exact rays", |s| {
        s.settings.shadows.method = ShadowMethod::Rays
    }));
    v.push(set("shadows", "off", |s| {
        for l in &mut s.lights {
            l.shadows = false;
        }
    }));
    for (k, t) in [(2u32, 0.05f32), (4, 0.05), (8, 0.05), (4, f32::INFINITY)] {
        let name = if t.is_finite() {
            format!("interleave {k}, threshold {t}")
        } else {
            format!("interleave {k}, no refinement")
        };
        v.push(set("interleave", name, move |s| {
            s.settings.interleave = Some(Interleave {
                every: k,
                threshold: t,
            })
        }));
    }
    v
}

fn load_scene(name: &str, root: &Path) -> Result<Scene> {
    let script = |f: &str| -> Result<Scene> {
        let path = root.join("scenes").join(f);
        let p = brewster_script::run_file(&path, &brewster_script::Limits::default())
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        p.frames
            .into_iter()
            .next()
            .map(|f| f.scene)
            .with_context(|| format!("{}: renders no frame", path.display()))
    };
    match name {
        "demo" => Ok(brewster_scene::demo()),
        "head" => script("head.rhai"),
        "hybrid" => script("hybrid.rhai"),
        "bench-head" => script("bench-head.rhai"),
        other => anyhow::bail!("unknown scene '{other}' (demo, head, hybrid, bench-head)"),
    }
}

/// Render `s` and return the displayed picture, the wall time and the frame's counters.
fn render(s: &Scene, threads: usize) -> Result<(Rgb, f64, u64, u64)> {
    let mut r = Renderer::new(threads)?;
    let t = Instant::now();
    let f = r.render(s, "accuracy")?;
    let secs = t.elapsed().as_secs_f64();
    let pixels = f
        .color
        .iter()
        .map(|c: &Vec3| c.to_array().map(brewster_output::srgb_encode))
        .collect();
    Ok((
        Rgb {
            width: f.width as usize,
            height: f.height as usize,
            pixels,
        },
        secs,
        f.stats.rays_cast,
        f.stats.volume_samples,
    ))
}

fn save(rgb: &Rgb, path: &Path) -> Result<()> {
    let bytes: Vec<u8> = rgb
        .pixels
        .iter()
        .flat_map(|p| p.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8))
        .collect();
    image::save_buffer(
        path,
        &bytes,
        rgb.width as u32,
        rgb.height as u32,
        image::ColorType::Rgb8,
    )
    .with_context(|| format!("{}: cannot write", path.display()))
}

fn main() -> Result<()> {
    let a = Args::parse();
    std::fs::create_dir_all(&a.out)
        .with_context(|| format!("{}: cannot create", a.out.display()))?;
    let mut rows = Vec::new();
    for name in &a.scenes {
        let scene = base(load_scene(name, &a.root)?, a.size);
        let mut refs = scene.clone();
        reference(&mut refs);
        eprintln!("{name}: reference …");
        let (reference_img, ref_s, _, _) = render(&refs, a.threads)?;
        save(&reference_img, &a.out.join(format!("{name}-reference.png")))?;
        eprintln!("{name}: reference took {ref_s:.1} s");
        for st in settings() {
            let mut s = scene.clone();
            (st.apply)(&mut s);
            let mut times = Vec::new();
            let mut last = None;
            // One untimed run first: caches and clocks settle after the previous setting.
            render(&s, a.threads)?;
            for _ in 0..a.runs.max(1) {
                let (img, secs, rays, samples) = render(&s, a.threads)?;
                times.push(secs);
                last = Some((img, rays, samples));
            }
            let (img, rays, samples) = last.expect("at least one run");
            let mut sorted = times.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            let errors = compare(&img, &reference_img)?;
            eprintln!(
                "{name}: {:<22} {:<40} {median:>7.3} s  PSNR {:>6.2}  SSIM {:.4}  max {:.3}",
                st.knob, st.name, errors.psnr, errors.ssim, errors.max_error
            );
            let file: String = st
                .name
                .chars()
                .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
                .collect();
            save(&img, &a.out.join(format!("{name}-{}-{file}.png", st.knob)))?;
            rows.push(Row {
                scene: name.clone(),
                knob: st.knob,
                setting: st.name.clone(),
                median_s: median,
                times_s: times,
                rays_cast: rays,
                volume_samples: samples,
                errors,
            });
        }
    }
    let json = a.out.join("accuracy.json");
    std::fs::write(&json, serde_json::to_string_pretty(&rows)?)
        .with_context(|| format!("{}: cannot write", json.display()))?;
    let md = a.out.join("accuracy.md");
    std::fs::write(&md, tables(&rows, &a))
        .with_context(|| format!("{}: cannot write", md.display()))?;
    eprintln!("wrote {} and {}", json.display(), md.display());
    Ok(())
}

/// One Markdown table per scene, the Pareto-optimal settings in bold.
fn tables(rows: &[Row], a: &Args) -> String {
    let mut out = String::new();
    let mut scenes: Vec<&str> = rows.iter().map(|r| r.scene.as_str()).collect();
    scenes.dedup();
    for scene in scenes {
        let rs: Vec<&Row> = rows.iter().filter(|r| r.scene == scene).collect();
        out += &format!(
            "\n### {scene}\n\n{}×{} pixels, median of {} runs; **bold**: on the Pareto front (no other setting is both faster and closer).\n\n",
            a.size, a.size, a.runs
        );
        out += "| knob | setting | time (s) | rays | volume samples | PSNR (dB) | SSIM | max error |\n|---|---|---:|---:|---:|---:|---:|---:|\n";
        for r in &rs {
            let pareto = !rs.iter().any(|o| {
                o.median_s <= r.median_s
                    && o.errors.rmse <= r.errors.rmse
                    && (o.median_s < r.median_s || o.errors.rmse < r.errors.rmse)
            });
            let b = if pareto { "**" } else { "" };
            out += &format!(
                "| {} | {b}{}{b} | {:.3} | {} | {} | {:.2} | {:.4} | {:.3} |\n",
                r.knob,
                r.setting,
                r.median_s,
                r.rays_cast,
                r.volume_samples,
                r.errors.psnr,
                r.errors.ssim,
                r.errors.max_error
            );
        }
    }
    out
}
