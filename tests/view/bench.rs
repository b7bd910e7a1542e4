//! `scripts/bench-view.sh`'s measurements (ignored by `cargo test`: they take a minute
//! and need the sample data): API full and preview frames against `brewster render`'s
//! further frames, the same with two local slaves, and in headless Chromium the time
//! from a pointer event to the first changed picture and the previews per second while
//! dragging. Figures go to stdout; nothing here asserts a time.

use crate::cdp::Browser;
use crate::support::*;
use serde_json::{json, Value};
use std::time::{Duration, Instant};

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Camera `i` of a small orbit about the bench scene's head.
fn camera(base: &Value, i: usize) -> Value {
    let at: Vec<f64> = base["at"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let from: Vec<f64> = base["from"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let a = i as f64 * 0.06;
    let (dx, dy) = (from[0] - at[0], from[1] - at[1]);
    let f = [
        at[0] + dx * a.cos() - dy * a.sin(),
        at[1] + dx * a.sin() + dy * a.cos(),
        from[2],
    ];
    let mut c = base.clone();
    c["from"] = json!([f[0] as f32, f[1] as f32, f[2] as f32]);
    c
}

#[test]
#[ignore = "a benchmark: scripts/bench-view.sh"]
fn measure_the_viewer() {
    let scene = std::env::var("BREWSTER_VIEW_BENCH_SCENE").unwrap_or_else(|_| {
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/bench-head.rhai").into()
    });
    let scene =
        std::fs::canonicalize(&scene).expect("the bench scene (scripts/fetch-sample-data.sh)");
    let dir = tempfile::tempdir().unwrap();
    let size = 512;
    let frames = 6;

    let v = Viewer::start(&[scene.to_str().unwrap()], dir.path());
    let base = v.json("/api/view")["view"]["camera"].clone();
    // brewster render of the same cameras: per-frame times from --stats-json.
    let mut views = String::new();
    let saved: Value = v.json("/api/view")["view"].clone();
    for i in 0..frames {
        let mut s = saved.clone();
        s["camera"] = camera(&base, i);
        s["width"] = json!(size);
        s["height"] = json!(size);
        s["name"] = json!(format!("f{i}"));
        let r = v.post(
            "/api/view",
            &json!({"camera": s["camera"], "width": size, "height": size}).to_string(),
        );
        assert_eq!(r.status, 200);
        let text = v
            .get("/api/scene")
            .text()
            .replace("name: \"view\"", &format!("name: \"f{i}\""));
        views.push_str(&text);
    }
    let script = dir.path().join("views.rhai");
    std::fs::write(&script, views).unwrap();
    let stats = dir.path().join("stats.json");
    let mut render_further = Vec::new();
    for _ in 0..3 {
        let o = std::process::Command::new(brewster())
            .args(["render", "--out-dir"])
            .arg(dir.path().join("cli"))
            .arg("--stats-json")
            .arg(&stats)
            .arg(&script)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s: Value = serde_json::from_slice(&std::fs::read(&stats).unwrap()).unwrap();
        for f in &s["frames"].as_array().unwrap()[1..] {
            render_further.push(f["wall_s"].as_f64().unwrap());
        }
    }

    let time = |v: &Viewer, i: usize, quality: &str| {
        let body =
            json!({"camera": camera(&base, i), "width": size, "height": size, "quality": quality});
        let t = Instant::now();
        let r = v.post("/api/render", &body.to_string());
        assert_eq!(r.status, 200, "{}", r.text());
        let header = |h: &str| {
            r.header(h)
                .and_then(|x| x.parse::<f64>().ok())
                .unwrap_or(0.0)
        };
        (
            t.elapsed().as_secs_f64(),
            header("x-render-seconds"),
            header("x-frame-seconds"),
        )
    };
    let farm = Viewer::start(
        &[
            scene.to_str().unwrap(),
            "--slaves",
            "2",
            "--slave-threads",
            "1",
        ],
        dir.path(),
    );
    let farm2 = Viewer::start(&[scene.to_str().unwrap(), "--slaves", "2"], dir.path());
    time(&farm2, 0, "full");
    time(&farm2, 1, "full");
    time(&v, 0, "full");
    time(&farm, 0, "full");
    time(&farm, 1, "full");
    let (mut full, mut preview, mut farmed) = (Vec::new(), Vec::new(), Vec::new());
    let mut farmed2 = Vec::new();
    let (mut full_render, mut full_job) = (Vec::new(), Vec::new());
    for round in 0..3 {
        for i in 1..frames {
            let i = if round % 2 == 0 { i } else { frames - i };
            let (t, render, job) = time(&v, i, "full");
            full.push(t);
            full_render.push(render);
            full_job.push(job);
            preview.push(time(&v, i, "preview").0);
            farmed.push(time(&farm, i, "full").0);
            farmed2.push(time(&farm2, i, "full").0);
        }
    }
    drop(farm);
    drop(farm2);
    let m2 = median(farmed2);
    let (r, f, p, m) = (
        median(render_further),
        median(full),
        median(preview),
        median(farmed),
    );
    let (fr, fj) = (median(full_render), median(full_job));
    println!("| measure | median (s) | vs render's further frame |");
    println!("|---|---:|---:|");
    println!("| `brewster render`, further frame (renderer only) | {r:.4} | 1.00 |");
    println!(
        "| API full frame {size}² (request to PNG received) | {f:.4} | {:.2} |",
        f / r
    );
    println!("| … of which the renderer | {fr:.4} | {:.2} |", fr / r);
    println!(
        "| … of which the picture and its PNG | {:.4} | {:.2} |",
        fj - fr,
        (fj - fr) / r
    );
    println!(
        "| API preview frame (scale 2: 256²) | {p:.4} | {:.2} |",
        p / r
    );
    println!(
        "| API full frame, 2 local slaves × 1 thread | {m:.4} | {:.2} |",
        m / r
    );
    println!(
        "| API full frame, 2 local slaves × 2 threads | {m2:.4} | {:.2} |",
        m2 / r
    );

    // The page at a 512² viewport: a 3 s drag at 60 events a second.
    let mut b = Browser::open(
        &format!("http://{}/", v.addr),
        &dir.path().join("profile"),
        1100,
        700,
    );
    b.eval("window.viewer.waitFull(0)");
    let rect = b.eval(r#"(() => { const r = document.getElementById("frame").getBoundingClientRect(); return [r.left, r.top, r.width]; })()"#);
    let (left, top, css) = (
        rect[0].as_f64().unwrap(),
        rect[1].as_f64().unwrap(),
        rect[2].as_f64().unwrap(),
    );
    let (cx, cy) = (left + css / 2.0, top + css / 2.0);
    b.eval("window.viewer.latencies = []; window.viewer.shown = []; 0");
    b.mouse("mousePressed", cx, cy, "left", 0);
    let start = Instant::now();
    let moves = 180;
    for k in 1..=moves {
        // Input pacing of a 60 Hz pointer (a benchmark's input, not a synchronisation).
        let due = start + Duration::from_micros(16_667 * k);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        let x = cx + 120.0 * (k as f64 / moves as f64 * std::f64::consts::TAU).sin();
        b.mouse(
            "mouseMoved",
            x,
            cy + 20.0 * (k as f64 / 30.0).sin(),
            "left",
            0,
        );
    }
    let dragged = start.elapsed().as_secs_f64();
    b.mouse("mouseReleased", cx, cy, "left", 0);
    if let Ok(path) = std::env::var("BREWSTER_VIEW_SCREENSHOT") {
        // The full frame after the drag, on the page as the user sees it.
        let after = b.eval("window.viewer.lastFull").as_i64().unwrap_or(0);
        b.eval(&format!("window.viewer.waitFull({after})"));
        std::fs::write(&path, b.screenshot()).unwrap();
    }
    let previews = b
        .eval("window.viewer.shown.filter(s => s.quality === 'preview').length")
        .as_f64()
        .unwrap();
    let lat: Vec<f64> = b
        .eval("window.viewer.latencies")
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let mut sorted = lat.clone();
    sorted.sort_by(f64::total_cmp);
    println!();
    println!(
        "In Chromium, {size}² viewport, a {dragged:.1} s drag: {previews} previews shown ({:.1} per second); pointer event → first changed picture: median {:.0} ms, 90th percentile {:.0} ms, worst {:.0} ms ({} inputs)",
        previews / dragged,
        median(lat.clone()),
        sorted[(sorted.len() * 9 / 10).min(sorted.len() - 1)],
        sorted.last().unwrap(),
        lat.len()
    );
}
