//! `brewster view`: the API's frames are the bytes `brewster render` writes, a burst of
//! camera changes renders one frame at a time and answers the newest, edits change the
//! picture the expected way and survive saving; a headless Chromium drives the page.

mod bench;
mod browser;
mod cdp;
mod support;

use serde_json::{json, Value};
use std::path::Path;
use support::*;

/// A 40³ int16 MetaImage: a shell (200) around a core (800) and an off-centre ball
/// (1200), 2 mm voxels, centred near the origin.
pub fn test_volume(dir: &Path) -> std::path::PathBuf {
    let n = 40i32;
    let mut data = Vec::with_capacity((n * n * n * 2) as usize);
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let d = |cx: f32, cy: f32, cz: f32| {
                    ((x as f32 - cx).powi(2) + (y as f32 - cy).powi(2) + (z as f32 - cz).powi(2))
                        .sqrt()
                };
                let r = d(19.5, 19.5, 19.5);
                let v: i16 = if d(28.0, 14.0, 24.0) < 5.0 {
                    1200
                } else if r < 12.0 {
                    800
                } else if r < 17.0 {
                    200
                } else {
                    0
                };
                data.extend_from_slice(&v.to_le_bytes());
            }
        }
    }
    let p = dir.join("balls.mha");
    let mut bytes = b"ObjectType = Image\nNDims = 3\nBinaryData = True\nBinaryDataByteOrderMSB = False\n\
DimSize = 40 40 40\nElementSpacing = 2 2 2\nOffset = -39 -39 -39\nElementType = MET_SHORT\nElementDataFile = LOCAL\n"
        .to_vec();
    bytes.extend_from_slice(&data);
    std::fs::write(&p, bytes).unwrap();
    p
}

/// Camera `i` of `n` on a circle about the origin (f32, written as JSON and in scripts
/// as the same decimal text).
fn orbit_camera(i: usize, n: usize) -> Value {
    let a = (i as f32) * std::f32::consts::TAU / n as f32;
    let from = [260.0 * a.sin(), -260.0 * a.cos(), 60.0 + 5.0 * i as f32];
    json!({"from": from, "at": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0], "fov": 32.0})
}

fn vec_text(v: &Value) -> String {
    let a: Vec<String> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| format!("{:?}", x.as_f64().unwrap() as f32))
        .collect();
    format!("[{}]", a.join(", "))
}

#[test]
fn full_frames_of_twelve_orbit_cameras_are_the_bytes_brewster_render_writes() {
    let dir = tempfile::tempdir().unwrap();
    let mut script = String::from(
        "let v = phantom_head(#{ dims: [48, 56, 60], spacing: 3.6 });\n\
         transfer(v, #{ opacity: [[40, 0], [90, 0.15], [170, 0.5], [255, 0.9]],\n\
                        color: [[0, [0.9, 0.6, 0.5]], [255, [1, 1, 0.9]]] });\n\
         material(\"metal\", #{ color: [0.3, 0.4, 0.9], specular: 0.6 });\n\
         sphere([90, -40, 0], 25, \"metal\");\n\
         light(#{ dir: [0.5, 0.8, -0.6], shadows: true });\n\
         image(#{ width: 120, height: 96 });\n",
    );
    for i in 0..12 {
        let c = orbit_camera(i, 12);
        script.push_str(&format!(
            "camera(#{{ from: {}, at: [0, 0, 0], up: [0, 0, 1], fov: 32 }}); render(\"orbit_{i:02}\");\n",
            vec_text(&c["from"])
        ));
    }
    let path = dir.path().join("orbit.rhai");
    std::fs::write(&path, &script).unwrap();
    let out = dir.path().join("cli");
    let o = std::process::Command::new(brewster())
        .arg("render")
        .arg("--out-dir")
        .arg(&out)
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let v = Viewer::start(&[path.to_str().unwrap(), "--threads", "2"], dir.path());
    for i in 0..12 {
        let png = v.frame(&orbit_camera(i, 12), 120, 96);
        let expected = std::fs::read(out.join(format!("orbit_{i:02}.png"))).unwrap();
        assert!(
            png == expected,
            "camera {i}: the API's frame differs from brewster render's"
        );
        if i % 4 == 3 {
            // The saved scene renders the same bytes again.
            let saved = save_scene(&v, dir.path(), &format!("saved_{i}"));
            assert_eq!(
                render_script(dir.path(), &saved, "view"),
                png,
                "saved scene {i}"
            );
        }
    }
    // A preview is half the size each way.
    let body =
        json!({"camera": orbit_camera(3, 12), "width": 120, "height": 96, "quality": "preview"});
    let r = v.post("/api/render", &body.to_string());
    assert_eq!(r.status, 200, "{}", r.text());
    let p = decode(&r.body);
    assert_eq!((p.width(), p.height()), (60, 48));
}

#[test]
fn the_demo_at_its_own_camera_is_brewster_render_of_the_demo() {
    let dir = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(brewster())
        .arg("render")
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let expected = std::fs::read(dir.path().join("brewster.png")).unwrap();
    let v = Viewer::start(&[], dir.path());
    let view = v.json("/api/view");
    let camera = &view["view"]["camera"];
    let png = v.frame(camera, 512, 512);
    assert!(
        png == expected,
        "the viewer's demo differs from brewster render's"
    );
}

/// A burst of requests, each sent once the one before it has been written to its
/// socket; returns (seq, status, body) of each.
fn burst(v: &Viewer, n: usize, camera: impl Fn(usize) -> Value) -> Vec<(usize, u16, Vec<u8>)> {
    let (sent_tx, sent_rx) = std::sync::mpsc::channel::<()>();
    let mut handles = Vec::new();
    for i in 0..n {
        let addr = v.addr.clone();
        let body =
            json!({"camera": camera(i), "width": 200, "height": 160, "seq": i, "client": "burst"})
                .to_string();
        let tx = sent_tx.clone();
        handles.push(std::thread::spawn(move || {
            use std::io::{Read, Write};
            let mut s = std::net::TcpStream::connect(&addr).unwrap();
            s.set_read_timeout(Some(std::time::Duration::from_secs(120))).unwrap();
            write!(
                s,
                "POST /api/render HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Length: {}\r\n\r\n{body}",
                body.len()
            )
            .unwrap();
            let _ = tx.send(());
            let mut raw = Vec::new();
            s.read_to_end(&mut raw).unwrap();
            let status: u16 = String::from_utf8_lossy(&raw[9..12]).parse().unwrap();
            let at = raw.windows(4).position(|w| w == b"\r\n\r\n").unwrap();
            (i, status, raw[at + 4..].to_vec())
        }));
        sent_rx
            .recv_timeout(std::time::Duration::from_secs(30))
            .expect("the request was sent");
    }
    handles.into_iter().map(|h| h.join().unwrap()).collect()
}

#[test]
fn a_burst_of_camera_changes_renders_one_frame_at_a_time_and_answers_the_newest() {
    let dir = tempfile::tempdir().unwrap();
    let v = Viewer::start(&["--threads", "2"], dir.path());
    let camera = |i: usize| {
        let a = i as f32 * 0.05;
        json!({"from": [-500.0 * a.sin(), -500.0 * a.cos(), 150.0], "at": [0.0, -10.0, 5.0], "up": [0.0, 0.0, 1.0], "fov": 34.0})
    };
    // Warm up: Global_Update and the shadow map are made once.
    v.frame(&camera(0), 200, 160);
    let first = burst(&v, 50, camera);
    let after_first = rss(v.pid());
    for (i, status, _) in &first {
        assert!(*status == 200 || *status == 409, "request {i}: {status}");
    }
    let (_, last_status, last_png) = first.last().unwrap();
    assert_eq!(*last_status, 200, "the newest camera's frame arrives");
    assert_eq!(
        *last_png,
        v.frame(&camera(49), 200, 160),
        "the newest answer is the newest camera's frame"
    );
    let status = v.json("/api/status");
    assert_eq!(status["max_rendering"], 1, "{status}");
    let refused = status["cancelled"].as_u64().unwrap() + status["superseded"].as_u64().unwrap();
    assert!(
        refused >= 1,
        "a burst of 50 supersedes some requests: {status}"
    );
    eprintln!(
        "burst: {} rendered, {} cancelled in flight, {} replaced while waiting; a newer request to the cancelled frame's end: last {} ms, longest {} ms",
        status["rendered"], status["cancelled"], status["superseded"], status["cancel_ms"]["last"], status["cancel_ms"]["max"]
    );
    let rendered_in_burst: usize = first.iter().filter(|r| r.1 == 200).count();
    assert!(rendered_in_burst < 50, "{status}");
    // Memory stays bounded over more bursts.
    for _ in 0..3 {
        burst(&v, 50, camera);
    }
    let grown = rss(v.pid()).saturating_sub(after_first);
    assert!(
        grown < 64 << 20,
        "resident memory grew by {grown} bytes over 150 requests"
    );
}

#[test]
fn bad_requests_are_refused_with_their_cause_and_change_nothing() {
    let (_dir, v) = volume_viewer();
    let cam = json!({"from": [0.0, -300.0, 0.0], "at": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0], "fov": 30.0});
    let before = v.get("/api/scene").text();
    for (path, body, cause) in [
        ("/api/render", "{not json".to_owned(), "render request"),
        ("/api/render", json!({"camra": cam, "width": 64, "height": 64}).to_string(), "camra"),
        ("/api/render", json!({"camera": {"from": [0, -300, 0], "at": [0, 0, 0], "up": [0, 0, 1], "projection": "orthographic"}, "width": 64, "height": 64}).to_string(), "height"),
        ("/api/render", json!({"camera": cam, "width": 0, "height": 64}).to_string(), "image"),
        ("/api/render", json!({"camera": {"from": [0, 0, 0], "at": [0, 0, 0], "up": [0, 0, 1]}, "width": 64, "height": 64}).to_string(), "camera"),
        ("/api/view", json!({"input": {"frame": 3}}).to_string(), "input is fixed"),
        ("/api/view", json!({"step": -1.0}).to_string(), "step"),
        ("/api/view", json!({"blend": "brightest"}).to_string(), "blend"),
        ("/api/view", json!({"materials": [{"name": "marble", "visible": false}]}).to_string(), "marble"),
        ("/api/transfer", json!({"opacity": [[500, 0.5], [100, 0.2]], "color": [[0, [1, 1, 1]]], "unit_distance": 1}).to_string(), "transfer"),
        ("/api/transfer", json!({"preset": "ct-marble"}).to_string(), "ct-marble"),
        ("/api/pick", json!({"x": "left"}).to_string(), "pick"),
        ("/api/animation", json!({"frames": 0}).to_string(), "frames 0"),
    ] {
        let r = v.post(path, &body);
        assert_eq!(r.status, 400, "{path} {body}: {}", r.text());
        assert!(r.text().contains(cause), "{path} {body}: {:?} lacks {cause:?}", r.text());
    }
    assert_eq!(
        v.get("/api/scene").text(),
        before,
        "refused edits changed the view"
    );
    v.frame(&cam, 64, 64);
}

/// Mean of all channels of a PNG.
fn brightness(png: &[u8]) -> f64 {
    let p = decode(png);
    p.as_raw().iter().map(|&c| c as f64).sum::<f64>() / p.as_raw().len() as f64
}

#[test]
fn edits_change_the_picture_as_asked_and_the_saved_scene_keeps_them() {
    let (dir, v) = volume_viewer();
    let cam = json!({"from": [40.0, -300.0, 80.0], "at": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0], "fov": 30.0});
    let base = v.frame(&cam, 96, 96);

    // The histogram covers the volume's values.
    let h = v.json("/api/histogram");
    assert_eq!(h["min"], 0.0);
    assert_eq!(h["max"], 1200.0);
    assert_eq!(h["counts"].as_array().unwrap().len(), 256);
    let total: u64 = h["counts"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_u64().unwrap())
        .sum();
    assert_eq!(total, 40 * 40 * 40);

    // A transfer function, then the same with an opacity point raised: brighter.
    let tf = |top: f64| {
        json!({"opacity": [[100, 0.0], [400, 0.05], [1200, top]],
                               "color": [[0, [1.0, 0.9, 0.8]], [1200, [1.0, 1.0, 1.0]]], "unit_distance": 60.0})
    };
    assert_eq!(v.post("/api/transfer", &tf(0.05).to_string()).status, 200);
    let dim = v.frame(&cam, 96, 96);
    assert_eq!(v.post("/api/transfer", &tf(0.9).to_string()).status, 200);
    let bright = v.frame(&cam, 96, 96);
    assert!(
        brightness(&bright) > brightness(&dim) + 1.0,
        "{} vs {}",
        brightness(&bright),
        brightness(&dim)
    );
    // A preset gives its own transfer function back.
    let r = v.post("/api/transfer", &json!({"preset": "ct-bone"}).to_string());
    assert_eq!(r.status, 200, "{}", r.text());
    let preset: Value = serde_json::from_slice(&r.body).unwrap();
    assert!(preset["transfer"]["opacity"]
        .as_array()
        .is_some_and(|a| a.len() >= 2));
    assert_eq!(v.post("/api/transfer", &tf(0.9).to_string()).status, 200);

    // MIP, a clip plane through the middle, stereo: each changes the picture.
    for edit in [
        json!({"blend": "mip"}),
        json!({"blend": "composite", "clip": {"point": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0]}}),
        json!({"stereo": true, "clip": null}),
    ] {
        let r = v.post("/api/view", &edit.to_string());
        assert_eq!(r.status, 200, "{edit}: {}", r.text());
        assert_ne!(v.frame(&cam, 96, 96), bright, "{edit} changed nothing");
    }
    // The anaglyph's red comes from another eye than its green and blue: at the
    // object's edges they part.
    let split = |p: &image::RgbImage| p.pixels().filter(|q| q[0].abs_diff(q[1]) > 25).count();
    let anaglyph = decode(&v.frame(&cam, 96, 96));
    let r = v.post("/api/view", &json!({"stereo": false}).to_string());
    assert_eq!(r.status, 200);
    let mono = decode(&v.frame(&cam, 96, 96));
    assert!(
        split(&anaglyph) >= split(&mono) + 10,
        "not an anaglyph: {} vs {}",
        split(&anaglyph),
        split(&mono)
    );
    // Hiding the volume's material leaves the background.
    let info = v.json("/api/view");
    let name = info["scene"]["materials"][0]["name"]
        .as_str()
        .unwrap()
        .to_owned();
    let r = v.post(
        "/api/view",
        &json!({"stereo": false, "clip": null, "materials": [{"name": name, "visible": false}]})
            .to_string(),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let hidden = decode(&v.frame(&cam, 96, 96));
    let bg = *hidden.get_pixel(0, 0);
    assert!(
        hidden.pixels().all(|q| *q == bg),
        "a hidden volume still shows"
    );
    let r = v.post("/api/view", &json!({"materials": [], "clip": {"point": [0.0, 0.0, 0.0], "normal": [0.0, 1.0, 0.0]}, "light": [0.0, 1.0, -0.5], "shadows": true, "step": 0.25}).to_string());
    assert_eq!(r.status, 200, "{}", r.text());
    let last = v.frame(&cam, 96, 96);
    assert_ne!(last, base);
    // The saved scene renders the last frame's bytes.
    let saved = save_scene(&v, dir.path(), "edited");
    let text = std::fs::read_to_string(&saved).unwrap();
    assert!(
        text.contains("render_view(") && text.contains("balls.mha"),
        "{text}"
    );
    assert_eq!(render_script(dir.path(), &saved, "view"), last);

    // The point picked under the centre pixel of an opaque view lies on the data, and on
    // the centre ray.
    let opaque = json!({"opacity": [[100, 0.0], [150, 1.0]], "color": [[0, [1.0, 1.0, 1.0]]], "unit_distance": 1.0});
    assert_eq!(v.post("/api/transfer", &opaque.to_string()).status, 200);
    v.frame(&cam, 96, 96);
    let r = v.post("/api/pick", &json!({"x": 48, "y": 48}).to_string());
    let p: Value = serde_json::from_slice(&r.body).unwrap();
    let p: Vec<f64> = p["point"]
        .as_array()
        .expect("a surface under the centre")
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    assert!(p.iter().all(|c| c.abs() <= 40.0), "{p:?} is off the volume");
    let (f, d) = (
        [40.0, -300.0, 80.0],
        p.iter()
            .zip([40.0, -300.0, 80.0])
            .map(|(a, b)| a - b)
            .collect::<Vec<_>>(),
    );
    let along = d
        .iter()
        .zip([-40.0, 300.0, -80.0])
        .map(|(a, b)| a * b)
        .sum::<f64>()
        / (d.iter().map(|a| a * a).sum::<f64>().sqrt()
            * (40.0f64 * 40.0 + 300.0 * 300.0 + 80.0 * 80.0).sqrt());
    assert!(along > 0.9999, "{p:?} is not on the centre ray from {f:?}");
    // Far off the data there is nothing to pick.
    let r = v.post("/api/pick", &json!({"x": 0.5, "y": 0.5}).to_string());
    assert_eq!(
        serde_json::from_slice::<Value>(&r.body).unwrap()["point"],
        Value::Null
    );
}

/// The status once the animation's process has ended (it runs in a process of its own;
/// its progress is in the status), bounded by 120 s.
fn animation_ended(v: &Viewer) -> Value {
    let end = std::time::Instant::now() + std::time::Duration::from_secs(120);
    loop {
        let s = v.json("/api/status");
        if s["animation"]["running"] == false {
            return s;
        }
        assert!(
            std::time::Instant::now() < end,
            "the animation did not end: {s}"
        );
        // Polling another process's progress.
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
}

/// A viewer of the test volume in a fresh directory (kept alive with it).
fn volume_viewer() -> (tempfile::TempDir, Viewer) {
    let dir = tempfile::tempdir().unwrap();
    let vol = test_volume(dir.path());
    let v = Viewer::start(&[vol.to_str().unwrap(), "--threads", "2"], dir.path());
    (dir, v)
}

#[test]
fn render_animation_writes_a_turntable_whose_first_frame_is_the_view() {
    let (dir, v) = volume_viewer();
    let cam = json!({"from": [0.0, -300.0, 60.0], "at": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0], "fov": 30.0});
    let shown = v.frame(&cam, 80, 64);
    let r = v.post("/api/animation", &json!({"frames": 4}).to_string());
    assert_eq!(r.status, 200, "{}", r.text());
    let status = animation_ended(&v);
    assert_eq!(status["animation"]["error"], Value::Null, "{status}");
    assert_eq!(status["animation"]["done"], 4, "{status}");
    let frames = dir.path().join("frames");
    assert_eq!(std::fs::read(frames.join("turn_0000.png")).unwrap(), shown);
    let other = std::fs::read(frames.join("turn_0002.png")).unwrap();
    assert_ne!(other, shown);

    // A camera path: its ends are the key cameras' frames.
    let key = json!({"from": [200.0, -200.0, 0.0], "at": [0.0, 0.0, 0.0], "up": [0.0, 0.0, 1.0], "fov": 40.0});
    let r = v.post(
        "/api/animation",
        &json!({"frames": 3, "path": [cam]}).to_string(),
    );
    assert_eq!(r.status, 400, "one key is no path");
    assert!(r.text().contains("at least two"), "{}", r.text());
    let r = v.post(
        "/api/animation",
        &json!({"frames": 3, "path": [cam, key]}).to_string(),
    );
    assert_eq!(r.status, 200, "{}", r.text());
    let status = animation_ended(&v);
    assert_eq!(status["animation"]["error"], Value::Null, "{status}");
    assert_eq!(std::fs::read(frames.join("turn_0000.png")).unwrap(), shown);
    let last = std::fs::read(frames.join("turn_0002.png")).unwrap();
    assert_eq!(
        last,
        v.frame(&key, 80, 64),
        "the path's last frame is the last key's"
    );
    let middle = std::fs::read(frames.join("turn_0001.png")).unwrap();
    assert!(middle != shown && middle != last);
}

#[test]
fn frames_on_two_local_slaves_are_the_bytes_of_frames_rendered_alone() {
    let dir = tempfile::tempdir().unwrap();
    let alone = Viewer::start(&["--threads", "2"], dir.path());
    let farm = Viewer::start(&["--slaves", "2", "--slave-threads", "1"], dir.path());
    assert_eq!(farm.json("/api/status")["mode"], "farm (2 slaves)");
    for i in [0usize, 7] {
        let a = i as f32 * 0.1;
        let cam = json!({"from": [-500.0 * a.sin(), -500.0 * a.cos(), 150.0], "at": [0.0, -10.0, 5.0], "up": [0.0, 0.0, 1.0], "fov": 34.0});
        assert!(
            farm.frame(&cam, 160, 128) == alone.frame(&cam, 160, 128),
            "camera {i}: the farm's frame differs"
        );
    }
    // The status shows the farm: two slaves, the last frame split in two regions.
    let status = farm.json("/api/status");
    assert_eq!(
        status["farm"]["slaves"].as_array().map(Vec::len),
        Some(2),
        "{status}"
    );
    assert_eq!(
        status["farm"]["last"]["regions"].as_array().map(Vec::len),
        Some(2),
        "{status}"
    );
}

#[test]
fn slaves_that_connect_to_the_viewers_farm_render_its_frames() {
    use std::io::BufRead;
    let dir = tempfile::tempdir().unwrap();
    let alone = Viewer::start(&["--threads", "2"], dir.path());
    let mut child = std::process::Command::new(brewster())
        .args([
            "view",
            "--listen",
            "127.0.0.1:0",
            "--listen-farm",
            "127.0.0.1:0",
        ])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The master's address on stderr, the page's on stdout.
    let (tx, rx) = std::sync::mpsc::channel();
    let err = child.stderr.take().unwrap();
    let tx2 = tx.clone();
    std::thread::spawn(move || {
        for l in std::io::BufReader::new(err).lines().map_while(Result::ok) {
            if let Some(a) = l.strip_prefix("brewster: view's master listening on ") {
                let _ = tx2.send(("farm", a.to_owned()));
            }
        }
    });
    let out = child.stdout.take().unwrap();
    std::thread::spawn(move || {
        for l in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            if let Some(a) = l.strip_prefix("brewster view: http://") {
                let _ = tx.send(("page", a.trim_end_matches('/').to_owned()));
            }
        }
    });
    let (mut farm, mut page) = (None, None);
    while farm.is_none() || page.is_none() {
        let (what, addr) = rx
            .recv_timeout(std::time::Duration::from_secs(60))
            .expect("the viewer names its addresses");
        if what == "farm" {
            farm = Some(addr)
        } else {
            page = Some(addr)
        }
    }
    let mut slave = std::process::Command::new(brewster())
        .args([
            "slave",
            "--connect",
            farm.as_deref().unwrap(),
            "--threads",
            "1",
        ])
        .stdin(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let cam = json!({"from": [-230.0, -500.0, 170.0], "at": [0.0, -10.0, 5.0], "up": [0.0, 0.0, 1.0], "fov": 34.0});
    let body = json!({"camera": cam, "width": 128, "height": 96}).to_string();
    let r = request(
        page.as_deref().unwrap(),
        "POST",
        "/api/render",
        body.as_bytes(),
    );
    let status = request(page.as_deref().unwrap(), "GET", "/api/status", b"");
    let _ = child.kill();
    let _ = child.wait();
    let _ = slave.kill();
    let _ = slave.wait();
    assert_eq!(r.status, 200, "{}", r.text());
    assert!(
        status.text().contains("slaves connecting to"),
        "{}",
        status.text()
    );
    assert!(
        r.body == alone.frame(&cam, 128, 96),
        "the connected slave's frame differs"
    );
}

/// The processes whose parent is `pid`.
fn children_of(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(p) = e.file_name().to_string_lossy().parse::<u32>() else {
            continue;
        };
        let stat = std::fs::read_to_string(format!("/proc/{p}/stat")).unwrap_or_default();
        // pid (comm) state ppid …: the fields after the command's closing parenthesis.
        let ppid = stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.split_whitespace().nth(1))
            .and_then(|x| x.parse::<u32>().ok());
        if ppid == Some(pid) {
            out.push(p);
        }
    }
    out
}

#[test]
fn sigterm_stops_the_viewer_and_its_slaves() {
    let dir = tempfile::tempdir().unwrap();
    let mut v = Viewer::start(&["--slaves", "2", "--slave-threads", "1"], dir.path());
    let cam = json!({"from": [-230.0, -500.0, 170.0], "at": [0.0, -10.0, 5.0], "up": [0.0, 0.0, 1.0], "fov": 34.0});
    v.frame(&cam, 64, 48);
    let slaves = children_of(v.pid());
    assert_eq!(slaves.len(), 2, "{slaves:?}");
    let o = std::process::Command::new("kill")
        .args(["-TERM", &v.pid().to_string()])
        .output()
        .unwrap();
    assert!(o.status.success());
    let status = v.wait_exit(std::time::Duration::from_secs(30));
    assert!(status.success(), "{status}");
    for s in slaves {
        let state = std::fs::read_to_string(format!("/proc/{s}/stat")).unwrap_or_default();
        assert!(state.is_empty(), "slave {s} outlived the viewer: {state}");
    }
}

/// One HTTPS request to `addr`, trusting `cert`; the status line and the rest. (ring,
/// as the product uses: deprecated only for lacking post-quantum key exchange.)
#[allow(deprecated)]
fn https(addr: &str, cert: &Path, request: &str) -> String {
    use std::io::{Read, Write};
    use tokio_rustls::rustls;
    let mut roots = rustls::RootCertStore::empty();
    let pem = std::fs::read(cert).unwrap();
    for c in rustls_pemfile::certs(&mut pem.as_slice()) {
        roots.add(c.unwrap()).unwrap();
    }
    let config = rustls::ClientConfig::builder_with_provider(std::sync::Arc::new(
        rustls::crypto::ring::default_provider(),
    ))
    .with_safe_default_protocol_versions()
    .unwrap()
    .with_root_certificates(roots)
    .with_no_client_auth();
    let name = rustls::pki_types::ServerName::try_from("localhost").unwrap();
    let conn = rustls::ClientConnection::new(std::sync::Arc::new(config), name).unwrap();
    let tcp = std::net::TcpStream::connect(addr).unwrap();
    tcp.set_read_timeout(Some(std::time::Duration::from_secs(60)))
        .unwrap();
    let mut tls = rustls::StreamOwned::new(conn, tcp);
    tls.write_all(request.as_bytes()).unwrap();
    let mut out = Vec::new();
    // The server closes after `Connection: close`; a TLS close may come as an error.
    let _ = tls.read_to_end(&mut out);
    String::from_utf8_lossy(&out).into_owned()
}

#[test]
fn off_loopback_the_viewer_needs_a_token_and_tls_and_the_token_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let token = dir.path().join("token");
    std::fs::write(&token, "s3cret-token\n").unwrap();
    let run = |args: &[&str]| {
        std::process::Command::new(brewster())
            .arg("view")
            .args(args)
            .stdin(std::process::Stdio::null())
            .output()
            .unwrap()
    };
    // Refused before anything binds.
    let o = run(&["--listen", "0.0.0.0:0"]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--token-file"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = run(&[
        "--listen",
        "0.0.0.0:0",
        "--token-file",
        token.to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("--tls-cert"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );

    // On loopback with a token and TLS: HTTPS, and nothing without the token.
    let certs = dir.path().join("certs");
    let o = std::process::Command::new(brewster())
        .args([
            "tls-cert",
            "--out-dir",
            certs.to_str().unwrap(),
            "--name",
            "localhost",
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (cert, key) = (certs.join("cert.pem"), certs.join("key.pem"));
    let mut child = std::process::Command::new(brewster())
        .args([
            "view",
            "--listen",
            "127.0.0.1:0",
            "--token-file",
            token.to_str().unwrap(),
        ])
        .args([
            "--tls-cert",
            cert.to_str().unwrap(),
            "--tls-key",
            key.to_str().unwrap(),
        ])
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufRead::read_line(
        &mut std::io::BufReader::new(child.stdout.take().unwrap()),
        &mut line,
    )
    .unwrap();
    let addr = line
        .trim()
        .strip_prefix("brewster view: https://")
        .unwrap()
        .trim_end_matches('/')
        .to_owned();
    let get = |path: &str, extra: &str| {
        https(
            &addr,
            &cert,
            &format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n{extra}\r\n"),
        )
    };
    let none = get("/api/status", "");
    let wrong = get("/api/status", "Authorization: Bearer guess\r\n");
    let bearer = get("/api/status", "Authorization: Bearer s3cret-token\r\n");
    let login = get("/?token=s3cret-token", "");
    let cookie = get("/", "Cookie: brewster_token=s3cret-token\r\n");
    let _ = child.kill();
    let _ = child.wait();
    assert!(none.starts_with("HTTP/1.1 401"), "{none}");
    assert!(wrong.starts_with("HTTP/1.1 401"), "{wrong}");
    assert!(
        bearer.starts_with("HTTP/1.1 200") && bearer.contains("\"rendered\""),
        "{bearer}"
    );
    assert!(login.starts_with("HTTP/1.1 303"), "{login}");
    assert!(
        login
            .to_ascii_lowercase()
            .contains("set-cookie: brewster_token=s3cret-token"),
        "{login}"
    );
    assert!(
        cookie.starts_with("HTTP/1.1 200") && cookie.contains("brewster view"),
        "{cookie}"
    );
}
