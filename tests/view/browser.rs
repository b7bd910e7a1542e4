//! The page in headless Chromium (Debian's), driven over the DevTools protocol: a drag
//! pans and orbits, the wheel zooms, raising an opacity point brightens the picture, and
//! the saved scene renders the last frame shown to the byte.

use crate::cdp::Browser;
use crate::support::*;
use serde_json::Value;

/// The picture on the page: mean brightness, the centroid of the pixels brighter than
/// the background, and how many there are (image pixels of the viewport).
const MEASURE: &str = r#"(() => {
  const img = document.getElementById("view");
  const c = document.createElement("canvas");
  c.width = img.naturalWidth; c.height = img.naturalHeight;
  const g = c.getContext("2d"); g.drawImage(img, 0, 0);
  const d = g.getImageData(0, 0, c.width, c.height).data;
  let sum = 0, n = 0, sx = 0, sy = 0;
  for (let i = 0; i < d.length; i += 4) {
    const v = (d[i] + d[i + 1] + d[i + 2]) / 3;
    sum += v;
    if (v > 24) { n++; const p = i / 4; sx += p % c.width; sy += Math.floor(p / c.width); }
  }
  return { mean: sum / (d.length / 4), n, cx: sx / Math.max(n, 1), cy: sy / Math.max(n, 1), w: c.width,
           pixels: Array.from(d.filter((_, i) => i % 4 === 0 && i % 64 === 0)) };
})()"#;

fn measure(b: &mut Browser) -> Value {
    b.eval(MEASURE)
}

/// Wait for the first full frame after the one shown now (bounded by the DevTools read
/// timeout), then measure it.
fn after_full(b: &mut Browser, last: &mut i64) -> Value {
    let seq = b.eval(&format!("window.viewer.waitFull({last})"));
    *last = seq.as_i64().expect("a frame number");
    measure(b)
}

fn differs(a: &Value, b: &Value) -> f64 {
    let (a, b) = (
        a["pixels"].as_array().unwrap(),
        b["pixels"].as_array().unwrap(),
    );
    a.iter()
        .zip(b)
        .map(|(x, y)| (x.as_f64().unwrap() - y.as_f64().unwrap()).abs())
        .sum::<f64>()
        / a.len() as f64
}

#[test]
fn the_page_orbits_pans_zooms_edits_the_transfer_function_and_saves_the_view() {
    let dir = tempfile::tempdir().unwrap();
    let vol = crate::test_volume(dir.path());
    let v = Viewer::start(&[vol.to_str().unwrap(), "--threads", "2"], dir.path());
    let mut b = Browser::open(
        &format!("http://{}/", v.addr),
        &dir.path().join("profile"),
        1000,
        640,
    );
    let mut last = 0;
    // A 384² viewport (the first frame is 512²).
    after_full(&mut b, &mut last);
    b.eval(r#"(() => { const s = document.getElementById("size"); s.value = "384"; s.dispatchEvent(new Event("change")); })()"#);
    let start = after_full(&mut b, &mut last);
    assert_eq!(start["w"], 384);
    assert!(
        start["n"].as_f64().unwrap() > 1000.0,
        "nothing to see: {start}"
    );
    let rect = b.eval(r#"(() => { const r = document.getElementById("frame").getBoundingClientRect(); return [r.left, r.top, r.width]; })()"#);
    let (left, top, css) = (
        rect[0].as_f64().unwrap(),
        rect[1].as_f64().unwrap(),
        rect[2].as_f64().unwrap(),
    );
    let centre = (left + css / 2.0, top + css / 2.0);
    let px = 384.0 / css; // image pixels per CSS pixel

    // Shift-drag 60 px to the left: the object follows the pointer.
    b.drag(centre, (centre.0 - 60.0, centre.1), 12, 8);
    let panned = after_full(&mut b, &mut last);
    let moved = panned["cx"].as_f64().unwrap() - start["cx"].as_f64().unwrap();
    assert!(
        (moved + 60.0 * px).abs() < 8.0,
        "a 60 px pan to the left moved the centroid by {moved:.1} image pixels"
    );

    // A plain drag orbits: another side of the data.
    b.drag(centre, (centre.0 + 80.0, centre.1 + 30.0), 16, 0);
    let orbited = after_full(&mut b, &mut last);
    assert!(differs(&orbited, &panned) > 2.0, "an orbit changed little");

    // The wheel towards the screen zooms in: the object covers more pixels.
    b.wheel(centre.0, centre.1, -300.0);
    let zoomed = after_full(&mut b, &mut last);
    let (n0, n1) = (
        orbited["n"].as_f64().unwrap(),
        zoomed["n"].as_f64().unwrap(),
    );
    assert!(n1 > n0 * 1.2, "zooming in covered {n1} pixels, before {n0}");

    // An opacity point raised to the top of the editor brightens the picture. (The
    // automatic classification is by ranges: a click on the editor starts a transfer
    // function, whose top point is then dragged up.)
    let before = measure(&mut b);
    let spot = b.eval(r#"(() => {
        const c = document.getElementById("tf"), r = c.getBoundingClientRect();
        return [r.left + r.width * 0.5, r.top + r.height * 0.9, r.left + r.width * 0.999, r.top + 2];
    })()"#);
    let s: Vec<f64> = spot
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    b.drag((s[0], s[1]), (s[0], s[1]), 1, 0);
    let low = after_full(&mut b, &mut last);
    let point = b.eval(r#"(() => {
        const c = document.getElementById("tf"), r = c.getBoundingClientRect();
        const [v, a] = tf.opacity[tf.opacity.length - 1];
        // (Inside the canvas: its right edge belongs to what is beside it.)
        return [r.left + Math.min(toX(v), W - 2) * r.width / W, r.top + (H - a * (H - 8) - 4) * r.height / H];
    })()"#);
    let p: Vec<f64> = point
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    b.drag((p[0], p[1]), (p[0], s[3]), 8, 0);
    let high = after_full(&mut b, &mut last);
    assert!(
        high["mean"].as_f64().unwrap() > low["mean"].as_f64().unwrap() + 1.0,
        "raising the opacity point: brightness {} → {} (before the edit {})",
        low["mean"],
        high["mean"],
        before["mean"]
    );

    // Save the scene, render it: the bytes of the last frame shown.
    let text = b.eval(r#"fetch("api/scene").then(r => r.text())"#);
    let saved = dir.path().join("saved.rhai");
    std::fs::write(&saved, text.as_str().unwrap()).unwrap();
    let shown = b.eval(
        r#"new Promise(r => { const f = new FileReader(); f.onload = () => r(f.result.split(",")[1]); f.readAsDataURL(window.viewer.lastFullBlob); })"#,
    );
    use base64::Engine;
    let shown = base64::engine::general_purpose::STANDARD
        .decode(shown.as_str().unwrap())
        .unwrap();
    assert_eq!(
        render_script(dir.path(), &saved, "view"),
        shown,
        "the saved scene renders other bytes"
    );

    let latencies = b.eval("window.viewer.latencies");
    eprintln!("input → first changed picture (ms): {latencies}");
    if let Ok(path) = std::env::var("BREWSTER_VIEW_SCREENSHOT") {
        std::fs::write(&path, b.screenshot()).unwrap();
    }
}
