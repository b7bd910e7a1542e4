//! What the viewer's tests share: the viewer process, a small HTTP/1.1 client, and a
//! minimal Chrome DevTools Protocol client.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

pub fn brewster() -> &'static str {
    env!("CARGO_BIN_EXE_brewster")
}

/// A `brewster view` process, killed when dropped.
pub struct Viewer {
    child: Child,
    pub addr: String,
}

impl Viewer {
    /// Start `brewster view ARGS --listen 127.0.0.1:0` and wait (bounded) for the line
    /// naming its address.
    pub fn start(args: &[&str], dir: &Path) -> Viewer {
        let mut child = Command::new(brewster())
            .arg("view")
            .args(args)
            .args(["--listen", "127.0.0.1:0", "--out-dir"])
            .arg(dir.join("frames"))
            .current_dir(dir)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start brewster view");
        let out = child.stdout.take().expect("stdout");
        // The first line is the address; a reader thread hands it over with a timeout.
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let mut lines = BufReader::new(out).lines();
            if let Some(Ok(l)) = lines.next() {
                let _ = tx.send(l);
            }
            for _ in lines {}
        });
        let line = rx
            .recv_timeout(Duration::from_secs(120))
            .expect("brewster view prints its address");
        let addr = line
            .trim()
            .strip_prefix("brewster view: http://")
            .and_then(|s| s.strip_suffix('/'))
            .unwrap_or_else(|| panic!("unexpected first line {line:?}"))
            .to_owned();
        Viewer { child, addr }
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Wait (bounded) for the process to end by itself.
    pub fn wait_exit(&mut self, limit: Duration) -> std::process::ExitStatus {
        let end = std::time::Instant::now() + limit;
        loop {
            if let Some(s) = self.child.try_wait().expect("the viewer's status") {
                return s;
            }
            assert!(std::time::Instant::now() < end, "the viewer did not stop");
            // Polling another process's exit.
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    pub fn get(&self, path: &str) -> Reply {
        request(&self.addr, "GET", path, b"")
    }

    pub fn post(&self, path: &str, body: &str) -> Reply {
        request(&self.addr, "POST", path, body.as_bytes())
    }

    pub fn json(&self, path: &str) -> serde_json::Value {
        let r = self.get(path);
        assert_eq!(r.status, 200, "{path}: {}", r.text());
        serde_json::from_slice(&r.body).expect("JSON")
    }

    /// A full frame of `camera` at `w × h`: the PNG bytes.
    pub fn frame(&self, camera: &serde_json::Value, w: u32, h: u32) -> Vec<u8> {
        let body = serde_json::json!({"camera": camera, "width": w, "height": h});
        let r = self.post("/api/render", &body.to_string());
        assert_eq!(r.status, 200, "{}", r.text());
        assert_eq!(r.header("content-type").as_deref(), Some("image/png"));
        r.body
    }
}

impl Drop for Viewer {
    /// SIGTERM (the viewer stops its slaves), then, if it is still there after 10 s,
    /// SIGKILL.
    fn drop(&mut self) {
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .output();
        let end = std::time::Instant::now() + Duration::from_secs(10);
        while std::time::Instant::now() < end {
            if let Ok(Some(_)) = self.child.try_wait() {
                return;
            }
            // Polling another process's exit.
            std::thread::sleep(Duration::from_millis(20));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// An HTTP answer.
pub struct Reply {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn text(&self) -> String {
        String::from_utf8_lossy(&self.body).into_owned()
    }
    pub fn header(&self, name: &str) -> Option<String> {
        self.headers
            .iter()
            .find(|(k, _)| k.eq_ignore_ascii_case(name))
            .map(|(_, v)| v.clone())
    }
}

/// One HTTP/1.1 request on its own connection (`Connection: close`; the answer is read
/// to the end), bounded by a 120 s timeout.
pub fn request(addr: &str, method: &str, path: &str, body: &[u8]) -> Reply {
    let mut s = TcpStream::connect(addr).expect("the viewer answers");
    s.set_read_timeout(Some(Duration::from_secs(120))).unwrap();
    write!(
        s,
        "{method} {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    )
    .unwrap();
    s.write_all(body).unwrap();
    // To the end of the head, then as much body as its length says (a server may keep
    // the connection open), or to the end.
    let mut raw = Vec::new();
    let mut buf = [0u8; 65536];
    let split = loop {
        if let Some(p) = raw.windows(4).position(|w| w == b"\r\n\r\n") {
            break p;
        }
        let n = s.read(&mut buf).expect("an answer");
        assert!(
            n > 0,
            "the connection closed before the answer's head ended"
        );
        raw.extend_from_slice(&buf[..n]);
    };
    let length = String::from_utf8_lossy(&raw[..split])
        .lines()
        .find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.trim()
                .eq_ignore_ascii_case("content-length")
                .then(|| v.trim().parse::<usize>().ok())?
        });
    match length {
        Some(n) => {
            while raw.len() < split + 4 + n {
                let got = s.read(&mut buf).expect("the answer's body");
                assert!(got > 0, "the connection closed inside the body");
                raw.extend_from_slice(&buf[..got]);
            }
        }
        None => {
            s.read_to_end(&mut raw).expect("the answer's body");
        }
    }
    let head = String::from_utf8_lossy(&raw[..split]).into_owned();
    let mut lines = head.lines();
    let status: u16 = lines
        .next()
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|c| c.parse().ok())
        .expect("a status line");
    let headers: Vec<(String, String)> = lines
        .filter_map(|l| l.split_once(':'))
        .map(|(k, v)| (k.trim().to_owned(), v.trim().to_owned()))
        .collect();
    let mut body = raw[split + 4..].to_vec();
    if headers
        .iter()
        .any(|(k, v)| k.eq_ignore_ascii_case("transfer-encoding") && v.contains("chunked"))
    {
        body = unchunk(&body);
    }
    Reply {
        status,
        headers,
        body,
    }
}

fn unchunk(mut b: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    loop {
        let Some(end) = b.windows(2).position(|w| w == b"\r\n") else {
            return out;
        };
        let n = usize::from_str_radix(String::from_utf8_lossy(&b[..end]).trim(), 16).unwrap_or(0);
        if n == 0 {
            return out;
        }
        out.extend_from_slice(&b[end + 2..end + 2 + n]);
        b = &b[end + 2 + n + 2..];
    }
}

/// `brewster render SCRIPT` in `dir`: the PNG written for frame `name`.
pub fn render_script(dir: &Path, script: &Path, name: &str) -> Vec<u8> {
    let out = dir.join("rendered");
    std::fs::create_dir_all(&out).unwrap();
    let o = Command::new(brewster())
        .arg("render")
        .arg("--out-dir")
        .arg(&out)
        .arg(script)
        .output()
        .expect("run brewster render");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read(out.join(format!("{name}.png"))).expect("the frame was written")
}

/// Decode a PNG to RGB8.
pub fn decode(png: &[u8]) -> image::RgbImage {
    image::load_from_memory(png).expect("a PNG").to_rgb8()
}

/// The viewer's saved scene, written to `dir/NAME.rhai`.
pub fn save_scene(v: &Viewer, dir: &Path, name: &str) -> PathBuf {
    let r = v.get("/api/scene");
    assert_eq!(r.status, 200);
    assert!(r
        .header("content-disposition")
        .is_some_and(|d| d.contains("view.rhai")));
    let p = dir.join(format!("{name}.rhai"));
    std::fs::write(&p, &r.body).unwrap();
    p
}

/// Resident memory of process `pid`, bytes.
pub fn rss(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|k| k.parse::<u64>().ok())
        .map_or(0, |k| k * 1024)
}
