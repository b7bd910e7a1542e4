//! A minimal Chrome DevTools Protocol client: headless Chromium started with a remote
//! debugging port, one page, and the few methods the tests use (`Runtime.evaluate`,
//! `Input.dispatchMouseEvent`, `Page.captureScreenshot`). Written here over a plain
//! WebSocket because the CDP crates generate the whole protocol (hundreds of thousands
//! of lines, minutes of compiling on CI) for these three calls.

use serde_json::{json, Value};
use std::io::{BufRead, BufReader};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;
use tungstenite::{Message, WebSocket};

pub fn chromium() -> PathBuf {
    ["/usr/bin/chromium", "/usr/bin/chromium-browser"]
        .iter()
        .map(PathBuf::from)
        .find(|p| p.exists())
        .expect("chromium is missing: run scripts/fetch-sample-data.sh (it installs it)")
}

/// Headless Chromium showing one page; killed when dropped.
pub struct Browser {
    child: Child,
    ws: WebSocket<TcpStream>,
    next: u64,
}

impl Browser {
    /// Open `url` in a fresh headless Chromium of `w × h` CSS pixels (profile in
    /// `profile`).
    pub fn open(url: &str, profile: &Path, w: u32, h: u32) -> Browser {
        let mut child = Command::new(chromium())
            .args([
                "--headless",
                "--no-sandbox",
                "--disable-gpu",
                "--no-first-run",
                "--hide-scrollbars",
                "--remote-debugging-address=127.0.0.1",
                "--remote-debugging-port=0",
                &format!("--window-size={w},{h}"),
            ])
            .arg(format!("--user-data-dir={}", profile.display()))
            .arg("about:blank")
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("start chromium");
        // "DevTools listening on ws://127.0.0.1:PORT/devtools/browser/…" on stderr.
        let err = child.stderr.take().expect("stderr");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(err).lines().map_while(Result::ok) {
                if let Some(u) = line.strip_prefix("DevTools listening on ") {
                    let _ = tx.send(u.to_owned());
                }
            }
        });
        let browser_url = rx
            .recv_timeout(Duration::from_secs(60))
            .expect("chromium names its DevTools address");
        let port = browser_url
            .trim_start_matches("ws://")
            .split(['/', ':'])
            .nth(1)
            .expect("a port")
            .to_owned();
        // The page's own endpoint, from the target list.
        let list = crate::support::request(&format!("127.0.0.1:{port}"), "GET", "/json/list", b"");
        let targets: Value = serde_json::from_slice(&list.body).expect("targets");
        let page = targets
            .as_array()
            .and_then(|t| t.iter().find(|t| t["type"] == "page"))
            .and_then(|t| t["webSocketDebuggerUrl"].as_str())
            .expect("a page target")
            .to_owned();
        let stream = TcpStream::connect(format!("127.0.0.1:{port}")).expect("DevTools");
        stream
            .set_read_timeout(Some(Duration::from_secs(120)))
            .unwrap();
        let (ws, _) = tungstenite::client(page.as_str(), stream).expect("DevTools WebSocket");
        let mut b = Browser { child, ws, next: 1 };
        // Navigate, then wait for the page's load event (a promise in the new document).
        b.call("Page.navigate", json!({"url": url}));
        b.eval(
            r#"new Promise(r => document.readyState === "complete" ? r(true) : addEventListener("load", () => r(true)))"#,
        );
        b
    }

    /// Call `method` and wait for its answer (events in between are skipped).
    pub fn call(&mut self, method: &str, params: Value) -> Value {
        let id = self.next;
        self.next += 1;
        self.ws
            .send(Message::text(
                json!({"id": id, "method": method, "params": params}).to_string(),
            ))
            .expect("send to DevTools");
        loop {
            let m = self
                .ws
                .read()
                .expect("an answer from DevTools (within 120 s)");
            let Message::Text(t) = m else { continue };
            let v: Value = serde_json::from_str(&t).expect("JSON");
            if v["id"] == id {
                assert!(v.get("error").is_none(), "{method}: {v}");
                return v["result"].clone();
            }
        }
    }

    /// Evaluate `js` in the page (awaiting a promise) and return its value.
    pub fn eval(&mut self, js: &str) -> Value {
        let r = self.call(
            "Runtime.evaluate",
            json!({"expression": js, "awaitPromise": true, "returnByValue": true}),
        );
        assert!(r.get("exceptionDetails").is_none(), "{js}: {r}");
        r["result"]["value"].clone()
    }

    /// A mouse event at CSS pixel (x, y); `modifiers` 8 is shift.
    pub fn mouse(&mut self, kind: &str, x: f64, y: f64, button: &str, modifiers: u32) {
        let buttons = if kind == "mouseReleased" || button == "none" {
            0
        } else {
            1
        };
        self.call(
            "Input.dispatchMouseEvent",
            json!({"type": kind, "x": x, "y": y, "button": button, "buttons": buttons,
                   "clickCount": 1, "modifiers": modifiers}),
        );
    }

    /// A press, moves in `steps` and a release, from `a` to `b`.
    pub fn drag(&mut self, a: (f64, f64), b: (f64, f64), steps: u32, modifiers: u32) {
        self.mouse("mousePressed", a.0, a.1, "left", modifiers);
        for i in 1..=steps {
            let f = i as f64 / steps as f64;
            let (x, y) = (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f);
            self.mouse("mouseMoved", x, y, "left", modifiers);
        }
        self.mouse("mouseReleased", b.0, b.1, "left", modifiers);
    }

    /// A wheel turn at (x, y).
    pub fn wheel(&mut self, x: f64, y: f64, dy: f64) {
        self.call(
            "Input.dispatchMouseEvent",
            json!({"type": "mouseWheel", "x": x, "y": y, "deltaX": 0, "deltaY": dy}),
        );
    }

    /// A PNG of the whole window.
    pub fn screenshot(&mut self) -> Vec<u8> {
        let r = self.call("Page.captureScreenshot", json!({"format": "png"}));
        let b64 = r["data"].as_str().expect("screenshot data");
        use base64::Engine;
        base64::engine::general_purpose::STANDARD
            .decode(b64)
            .expect("base64")
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
