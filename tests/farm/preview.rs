//! The preview page of a farm render, read over HTTP and shown in a headless browser.

use super::*;

/// The body of an HTTP/1.1 GET on loopback (the preview's JSON answers carry a length).
fn http_get(addr: &str, path: &str) -> String {
    let mut s = TcpStream::connect(addr).expect("preview answers");
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    write!(
        s,
        "GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n"
    )
    .unwrap();
    let mut text = String::new();
    s.read_to_string(&mut text).unwrap();
    let (head, body) = text.split_once("\r\n\r\n").expect("an HTTP answer");
    assert!(head.starts_with("HTTP/1.1 200"), "{head}");
    body.to_owned()
}

/// Follow the preview's server-sent events until `done(status)` holds.
fn wait_status(
    addr: &str,
    limit: Duration,
    done: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let mut s = TcpStream::connect(addr).expect("preview answers");
    s.set_read_timeout(Some(limit)).unwrap();
    write!(
        s,
        "GET /events HTTP/1.1\r\nHost: {addr}\r\nAccept: text/event-stream\r\n\r\n"
    )
    .unwrap();
    let deadline = Instant::now() + limit;
    for line in BufReader::new(s).lines() {
        let line = line.expect("events until the deadline");
        if let Some(data) = line.strip_prefix("data: ") {
            let v: serde_json::Value = serde_json::from_str(data).expect("status JSON");
            if done(&v) {
                return v;
            }
        }
        assert!(
            Instant::now() < deadline,
            "no matching status within {limit:?}"
        );
    }
    panic!("the event stream ended before a matching status");
}

/// Debian's headless browser, installed by scripts/fetch-sample-data.sh.
fn chromium() -> PathBuf {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists())
        .expect("chromium is missing: run scripts/fetch-sample-data.sh (it installs it)")
}

/// Load `url` in headless Chromium; `what` is `--dump-dom` or `--screenshot=PATH`.
fn browse(url: &str, what: &str, profile: &Path) -> String {
    let o = Command::new(chromium())
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            "--window-size=1100,640",
            "--timeout=10000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(what)
        .arg(url)
        .output()
        .expect("run chromium");
    assert!(
        o.status.success(),
        "chromium failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn the_preview_shows_the_frame_and_both_slaves_in_a_headless_browser() {
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let size = ["--width", "96", "--height", "72", "--frames", "0..7"];
    let out = t.path().join("out");
    let od = out.to_string_lossy().into_owned();
    let mut args = vec![
        "cluster",
        "--slaves",
        "2",
        "--slave-threads",
        "1",
        o.as_str(),
        "--out-dir",
        od.as_str(),
        "--preview",
        "127.0.0.1:0",
        "--preview-linger",
        "600",
    ];
    args.extend_from_slice(&size);
    let c = spawn(&args);
    let line = c.line("preview: http://", Duration::from_secs(60));
    let url = line[line.find("http://").unwrap()..].trim().to_owned();
    let addr = url
        .trim_start_matches("http://")
        .trim_end_matches('/')
        .to_owned();
    // The first frame complete: the page must show it with both slaves.
    let first = wait_status(&addr, Duration::from_secs(120), |s| {
        s["frames_done"].as_u64() >= Some(1)
    });
    assert_eq!(first["mode"], "farm");
    assert_eq!(first["frames_total"], 8);
    // Every frame written (the page stays up after the render for the browser).
    c.line("the page stays up", Duration::from_secs(180));
    let shot = t.path().join("preview.png");
    browse(
        &url,
        &format!("--screenshot={}", shot.display()),
        &t.path().join("profile-a"),
    );
    let png = std::fs::read(&shot).expect("a screenshot");
    assert!(
        png.starts_with(b"\x89PNG") && png.len() > 10_000,
        "{} bytes",
        png.len()
    );
    let dom = browse(&url, "--dump-dom", &t.path().join("profile-b"));
    assert_eq!(
        dom.matches("<tr class=\"slave ").count(),
        2,
        "two slaves on the page:\n{dom}"
    );
    let done: u64 = dom
        .split("id=\"frames-done\">")
        .nth(1)
        .and_then(|s| s.split('<').next())
        .and_then(|n| n.parse().ok())
        .expect("a frame counter on the page");
    assert!(done >= 1, "frame counter {done}");
    assert!(dom.contains("id=\"frames-total\">8<"), "{dom}");
    // The JSON endpoint says the same.
    let status: serde_json::Value = serde_json::from_str(&http_get(&addr, "/api/status")).unwrap();
    assert_eq!(status["slaves"].as_array().unwrap().len(), 2, "{status}");
    assert_eq!(status["frames_total"], 8);
    assert!(status["frames_done"].as_u64().unwrap() >= done);
    assert!(status["slaves"]
        .as_array()
        .unwrap()
        .iter()
        .all(|s| s["bytes_received"].as_u64() > Some(0)));
    drop(c);
    // Watching changes no byte.
    let reference = render_reference(t.path(), &o, &size);
    same_files(&reference, &out, &frames(0, 7));
    if let Ok(dir) = std::env::var("BREWSTER_PREVIEW_SHOT") {
        std::fs::copy(&shot, Path::new(&dir).join("preview.png")).unwrap();
    }
}
