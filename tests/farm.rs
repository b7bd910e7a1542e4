//! The farm end to end, with real processes on loopback (DESIGN §5): farm renders are
//! byte-identical to `brewster render`; a slave killed mid-animation and a master killed
//! and restarted lose no frame and change no byte; a slave without the token is refused;
//! hostile frames close only their own connection. Every wait is for an event (a line,
//! a file, an exit) with a deadline.

use std::io::{BufRead, BufReader, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

const EXE: &str = env!("CARGO_BIN_EXE_brewster");

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn orbit() -> String {
    root()
        .join("scenes/orbit.rhai")
        .to_string_lossy()
        .into_owned()
}

fn run(args: &[&str]) -> Output {
    let o = Command::new(EXE).args(args).output().expect("run brewster");
    assert!(
        o.status.success(),
        "brewster {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// A child process killed when the test ends, whatever happens.
struct Proc {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn spawn(args: &[&str]) -> Proc {
    let mut child = Command::new(EXE)
        .args(args)
        .env("BREWSTER_LOG", "info")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start brewster");
    let err = child.stderr.take().expect("stderr");
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(err).lines().map_while(Result::ok) {
            if tx.send(line).is_err() {
                break;
            }
        }
    });
    Proc { child, lines: rx }
}

impl Proc {
    /// Wait for a stderr line containing `pat`; returns it.
    fn line(&self, pat: &str, limit: Duration) -> String {
        let deadline = Instant::now() + limit;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(l) if l.contains(pat) => return l,
                Ok(_) => {}
                Err(_) => panic!("no line with {pat:?} within {limit:?}"),
            }
        }
    }

    /// Wait for the process to exit; returns its status and the rest of its stderr.
    fn exit(&mut self, limit: Duration) -> (std::process::ExitStatus, String) {
        let deadline = Instant::now() + limit;
        let mut text = String::new();
        loop {
            while let Ok(l) = self.lines.try_recv() {
                text.push_str(&l);
                text.push('\n');
            }
            if let Some(s) = self.child.try_wait().expect("wait") {
                // Collect what is left of stderr.
                while let Ok(l) = self.lines.recv_timeout(Duration::from_millis(200)) {
                    text.push_str(&l);
                    text.push('\n');
                }
                return (s, text);
            }
            assert!(
                Instant::now() < deadline,
                "process still running after {limit:?}:\n{text}"
            );
            // Polling a child's exit status: there is no portable blocking wait with a
            // timeout.
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// Start a master on an ephemeral loopback port; returns it and its address.
fn master(args: &[&str]) -> (Proc, SocketAddr) {
    let mut all = vec!["master", "--listen", "127.0.0.1:0"];
    all.extend_from_slice(args);
    let p = spawn(&all);
    let line = p.line("master listening on", Duration::from_secs(30));
    let addr = line.rsplit(' ').next().unwrap().parse().expect("address");
    (p, addr)
}

/// A master on SCENE writing to `DIR/farm`, admitting only holders of the token file.
fn token_master(
    dir: &Path,
    scene: &str,
    token: &str,
    flags: &[&str],
) -> (Proc, SocketAddr, PathBuf) {
    let out = dir.join("farm");
    let od = out.to_string_lossy().into_owned();
    let mut args = vec![scene, "--out-dir", od.as_str(), "--token-file", token];
    args.extend_from_slice(flags);
    let (m, addr) = master(&args);
    (m, addr, out)
}

fn slave(addr: SocketAddr, extra: &[&str]) -> Proc {
    let a = addr.to_string();
    let mut all = vec!["slave", "--connect", a.as_str(), "--threads", "1"];
    all.extend_from_slice(extra);
    spawn(&all)
}

/// Wait for a file to appear.
fn wait_file(p: &Path, limit: Duration) {
    let deadline = Instant::now() + limit;
    while !p.exists() {
        assert!(
            Instant::now() < deadline,
            "{} did not appear within {limit:?}",
            p.display()
        );
        std::thread::sleep(Duration::from_millis(10)); // polling for the file
    }
}

/// `brewster render SCENE FLAGS` into `DIR/ref`: what the farm must reproduce.
fn render_reference(dir: &Path, scene: &str, flags: &[&str]) -> PathBuf {
    let reference = dir.join("ref");
    let r = reference.to_string_lossy().into_owned();
    let mut args = vec!["render", scene, "--out-dir", r.as_str()];
    args.extend_from_slice(flags);
    run(&args);
    reference
}

/// A JSON file the farm wrote (stats, manifest).
fn read_json(path: impl AsRef<Path>) -> serde_json::Value {
    let p = path.as_ref();
    let bytes = std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    serde_json::from_slice(&bytes).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

fn same_files(a: &Path, b: &Path, names: &[String]) {
    for n in names {
        let x = std::fs::read(a.join(n)).unwrap_or_else(|e| panic!("{}: {e}", a.join(n).display()));
        let y = std::fs::read(b.join(n)).unwrap_or_else(|e| panic!("{}: {e}", b.join(n).display()));
        assert!(
            x == y,
            "{n} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

fn frames(a: usize, b: usize) -> Vec<String> {
    (a..=b).map(|i| format!("orbit-{i:02}.png")).collect()
}

fn token_file(dir: &Path, name: &str, text: &str) -> String {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p.to_string_lossy().into_owned()
}

#[test]
fn farm_renders_with_one_two_and_three_slaves_are_byte_identical_mono_and_stereo() {
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let size = ["--width", "96", "--height", "72", "--frames", "0..2"];
    for (tag, extra) in [
        ("mono", vec![]),
        ("stereo", vec!["--stereo", "side-by-side"]),
        ("separate", vec!["--stereo", "separate"]),
    ] {
        let reference = t.path().join(format!("ref-{tag}"));
        let r = reference.to_string_lossy().into_owned();
        let mut args = vec!["render", o.as_str(), "--out-dir", r.as_str()];
        args.extend_from_slice(&size);
        args.extend(extra.iter().copied());
        run(&args);
        let names: Vec<String> = if tag == "separate" {
            (0..=2)
                .flat_map(|i| {
                    [
                        format!("orbit-{i:02}_left.png"),
                        format!("orbit-{i:02}_right.png"),
                    ]
                })
                .collect()
        } else {
            frames(0, 2)
        };
        for n in [1, 2, 3] {
            let out = t.path().join(format!("{tag}-{n}"));
            let ns = n.to_string();
            let od = out.to_string_lossy().into_owned();
            let stats = t.path().join(format!("{tag}-{n}.json"));
            let st = stats.to_string_lossy().into_owned();
            let mut args = vec![
                "cluster",
                "--slaves",
                ns.as_str(),
                "--slave-threads",
                "1",
                o.as_str(),
                "--out-dir",
                od.as_str(),
                "--stats-json",
                st.as_str(),
            ];
            args.extend_from_slice(&size);
            args.extend(extra.iter().copied());
            run(&args);
            same_files(&reference, &out, &names);
            let doc: serde_json::Value = read_json(&stats);
            let slaves = doc["farm"]["slaves"].as_array().unwrap();
            assert_eq!(slaves.len(), n, "{doc}");
            for s in slaves {
                for key in ["bytes_received", "tiles", "busy_s"] {
                    assert!(s[key].is_number(), "{key} missing: {s}");
                }
            }
            // Each field of each frame lists the region every slave got.
            let fields = doc["farm"]["fields"].as_array().unwrap();
            let real: Vec<_> = fields
                .iter()
                .filter(|f| f["calibration"] == false)
                .collect();
            let per_frame = if tag == "mono" { 1 } else { 2 };
            assert_eq!(real.len(), 3 * per_frame, "{doc}");
            assert!(real
                .iter()
                .all(|f| f["regions"].as_array().unwrap().len() == n));
            // The orbit's light casts shadows: its map was split among the slaves once
            // (the camera moves, the light and data stay) and each slave got tiles of it.
            let maps = doc["farm"]["shadow_maps"].as_array().unwrap();
            assert_eq!(maps.len(), 1, "{doc}");
            assert_eq!(maps[0]["regions"].as_array().unwrap().len(), n);
            assert!(slaves
                .iter()
                .all(|s| s["shadow_tiles"].as_u64().unwrap() > 0));
            let states: Vec<&str> = doc["frames"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| f["stages"]["shadow_calculation"].as_str().unwrap())
                .collect();
            // Both fields of the first frame share the map built for it.
            assert!(
                states[..per_frame].iter().all(|&s| s == "ran"),
                "{states:?}"
            );
            assert!(
                states[per_frame..].iter().all(|&s| s == "reused"),
                "{states:?}"
            );
        }
    }
}

#[test]
fn a_slave_killed_mid_animation_loses_no_frame_and_changes_no_byte() {
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let size = ["--width", "128", "--height", "96", "--frames", "0..11"];
    let reference = render_reference(t.path(), &o, &size);

    let out = t.path().join("farm");
    let od = out.to_string_lossy().into_owned();
    let stats = t.path().join("farm.json");
    let st = stats.to_string_lossy().into_owned();
    let mut margs = vec![
        o.as_str(),
        "--out-dir",
        od.as_str(),
        "--min-slaves",
        "2",
        "--heartbeat-timeout",
        "3",
        "--stats-json",
        st.as_str(),
    ];
    margs.extend_from_slice(&size);
    let (mut m, addr) = master(&margs);
    // Slowed down so the animation is still running when one of them dies.
    let mut victim = slave(addr, &["--slowdown", "4"]);
    let _survivor = slave(addr, &["--slowdown", "4"]);
    wait_file(&out.join("orbit-02.png"), Duration::from_secs(120));
    victim.child.kill().unwrap();
    let _ = victim.child.wait();
    let (status, log) = m.exit(Duration::from_secs(300));
    assert!(status.success(), "master failed:\n{log}");
    same_files(&reference, &out, &frames(0, 11));
    assert!(!out
        .join("orbit-11.png")
        .metadata()
        .unwrap()
        .permissions()
        .readonly());
    let doc: serde_json::Value = read_json(&stats);
    let lost = doc["farm"]["slaves"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["connected"] == false)
        .count();
    assert_eq!(lost, 1, "{doc}");
    assert!(log.contains("slave lost"), "{log}");
}

#[test]
fn a_restarted_master_skips_the_frames_it_finished() {
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let size = ["--width", "128", "--height", "96", "--frames", "0..9"];
    let reference = render_reference(t.path(), &o, &size);

    let out = t.path().join("farm");
    let od = out.to_string_lossy().into_owned();
    let mut margs = vec![o.as_str(), "--out-dir", od.as_str()];
    margs.extend_from_slice(&size);
    let (mut m, addr) = master(&margs);
    let _s = slave(addr, &["--slowdown", "4", "--max-attempts", "100"]);
    wait_file(&out.join("orbit-03.png"), Duration::from_secs(120));
    m.child.kill().unwrap();
    let _ = m.child.wait();
    let manifest = read_json(out.join(".brewster-manifest.json"));
    let done: Vec<String> = manifest.as_object().unwrap().keys().cloned().collect();
    assert!(done.len() >= 3 && done.len() < 10, "{done:?}");
    let stamp = |n: &str| {
        out.join(format!("{n}.png"))
            .metadata()
            .unwrap()
            .modified()
            .unwrap()
    };
    let before: Vec<_> = done.iter().map(|n| stamp(n)).collect();

    // The same command again, on the same port: the slave reconnects by itself.
    let stats = t.path().join("second.json");
    let st = stats.to_string_lossy().into_owned();
    let a = addr.to_string();
    let mut again = vec![
        "master",
        "--listen",
        a.as_str(),
        "--stats-json",
        st.as_str(),
    ];
    again.extend_from_slice(&margs);
    let mut m2 = spawn(&again);
    let (status, log) = m2.exit(Duration::from_secs(300));
    assert!(status.success(), "second master failed:\n{log}");
    same_files(&reference, &out, &frames(0, 9));
    let after: Vec<_> = done.iter().map(|n| stamp(n)).collect();
    assert_eq!(before, after, "finished frames were rewritten");
    let doc: serde_json::Value = read_json(&stats);
    let rendered: Vec<&str> = doc["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap())
        .collect();
    assert!(
        rendered.iter().all(|n| !done.iter().any(|d| d == n)),
        "{rendered:?} re-renders {done:?}"
    );
    assert_eq!(rendered.len() + done.len(), 10);
}

#[test]
fn a_slave_without_the_token_is_refused_and_hostile_frames_close_only_their_connection() {
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let good = token_file(t.path(), "good", "correct horse battery staple\n");
    let bad = token_file(t.path(), "bad", "guess");
    let size = ["--width", "64", "--height", "48", "--frames", "0..1"];
    let reference = render_reference(t.path(), &o, &size);

    let (mut m, addr, out) = token_master(t.path(), &o, &good, &size);

    // Wrong token: refused, non-zero exit, and it says why.
    let mut intruder = slave(addr, &["--token-file", bad.as_str(), "--max-attempts", "1"]);
    let (status, log) = intruder.exit(Duration::from_secs(60));
    assert!(!status.success());
    assert!(log.contains("token"), "{log}");
    // No token at all: refused too.
    let mut anon = slave(addr, &["--max-attempts", "1"]);
    let (status, _) = anon.exit(Duration::from_secs(60));
    assert!(!status.success());

    // A huge length, then a garbled body: each connection is closed, the master stays.
    let closed = |bytes: &[u8]| {
        let mut s = TcpStream::connect(addr).unwrap();
        s.set_read_timeout(Some(Duration::from_secs(30))).unwrap();
        s.write_all(bytes).unwrap();
        let mut buf = [0u8; 64];
        loop {
            match s.read(&mut buf) {
                Ok(0) => return true,
                Ok(_) => continue, // e.g. a Refused message first
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionReset => return true,
                Err(e) => panic!("connection not closed: {e}"),
            }
        }
    };
    assert!(closed(&u32::MAX.to_be_bytes()));
    let mut junk = 12u32.to_be_bytes().to_vec();
    junk.extend_from_slice(b"not bincode!");
    assert!(closed(&junk));
    // A connection that sends nothing stays open meanwhile; it does not hold anyone up.
    let _silent = TcpStream::connect(addr).unwrap();

    let _s = slave(addr, &["--token-file", good.as_str()]);
    let (status, log) = m.exit(Duration::from_secs(120));
    assert!(status.success(), "master failed:\n{log}");
    same_files(&reference, &out, &frames(0, 1));
    assert!(
        log.contains("authentication failed") || log.contains("refused"),
        "{log}"
    );
}

#[test]
fn four_slaves_are_shipped_about_one_volume_not_four() {
    let t = tempfile::tempdir().unwrap();
    let scene = root()
        .join("scenes/side.rhai")
        .to_string_lossy()
        .into_owned();
    let out = t.path().join("out");
    let od = out.to_string_lossy().into_owned();
    let stats = t.path().join("s.json");
    let st = stats.to_string_lossy().into_owned();
    run(&[
        "cluster",
        "--slaves",
        "4",
        "--slave-threads",
        "1",
        scene.as_str(),
        "--out-dir",
        od.as_str(),
        "--stats-json",
        st.as_str(),
        "--width",
        "160",
        "--height",
        "160",
    ]);
    let reference = t.path().join("ref.png");
    run(&[
        "render",
        scene.as_str(),
        "-o",
        reference.to_str().unwrap(),
        "--width",
        "160",
        "--height",
        "160",
    ]);
    assert_eq!(
        std::fs::read(&reference).unwrap(),
        std::fs::read(out.join("side.png")).unwrap()
    );
    let doc: serde_json::Value = read_json(&stats);
    let slaves = doc["farm"]["slaves"].as_array().unwrap();
    assert_eq!(slaves.len(), 4);
    // The phantom: 96 × 118 × 124 float voxels.
    let (nz, bytes) = (124.0, 96.0 * 118.0 * 124.0 * 4.0);
    let slices: f64 = slaves
        .iter()
        .map(|s| s["distinct_slices"].as_f64().unwrap())
        .sum();
    let wire: f64 = slaves
        .iter()
        .map(|s| s["volume_bytes"].as_f64().unwrap())
        .sum();
    // A region copied to an idle slave near the field's end, because its first slave
    // ran late (timing: a loaded machine), ships its slices once more.
    let copies = doc["farm"]["duplicated"].as_f64().unwrap();
    let most = 1.5 + copies;
    assert!(
        slices < most * nz,
        "{slices} slices shipped for {nz}: {doc}"
    );
    assert!(
        wire < most * bytes,
        "{wire} bytes shipped for a {bytes}-byte volume ({copies} copies)"
    );
    // Every slave got a part of the volume, none all of it.
    assert!(slaves
        .iter()
        .all(|s| s["distinct_slices"].as_f64().unwrap() < nz));
}

#[test]
fn tls_farm_renders_identically_and_unsafe_binds_are_refused() {
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let certs = t.path().join("certs");
    let cd = certs.to_string_lossy().into_owned();
    run(&[
        "tls-cert",
        "--out-dir",
        cd.as_str(),
        "--name",
        "localhost",
        "--name",
        "127.0.0.1",
    ]);
    let (cert, key) = (certs.join("cert.pem"), certs.join("key.pem"));
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        assert_eq!(key.metadata().unwrap().permissions().mode() & 0o777, 0o600);
    }
    let size = ["--width", "64", "--height", "48", "--frames", "0..1"];
    let reference = render_reference(t.path(), &o, &size);

    let out = t.path().join("tls");
    let od = out.to_string_lossy().into_owned();
    let (c, k) = (
        cert.to_string_lossy().into_owned(),
        key.to_string_lossy().into_owned(),
    );
    let mut margs = vec![
        o.as_str(),
        "--out-dir",
        od.as_str(),
        "--tls-cert",
        c.as_str(),
        "--tls-key",
        k.as_str(),
    ];
    margs.extend_from_slice(&size);
    let (mut m, addr) = master(&margs);
    // A plain-TCP client cannot talk to a TLS master.
    let mut plain = slave(addr, &["--max-attempts", "1", "--heartbeat-timeout", "2"]);
    let (status, _) = plain.exit(Duration::from_secs(60));
    assert!(!status.success());
    let port = addr.port().to_string();
    let host = format!("localhost:{port}");
    let _s = spawn(&[
        "slave",
        "--connect",
        host.as_str(),
        "--tls-ca",
        c.as_str(),
        "--threads",
        "1",
    ]);
    let (status, log) = m.exit(Duration::from_secs(120));
    assert!(status.success(), "TLS master failed:\n{log}");
    same_files(&reference, &out, &frames(0, 1));

    // Off loopback: no token → refused; a token but neither TLS nor --insecure → refused.
    let e = Command::new(EXE)
        .args(["master", "--listen", "0.0.0.0:0", o.as_str()])
        .output()
        .unwrap();
    assert!(!e.status.success());
    assert!(
        String::from_utf8_lossy(&e.stderr).contains("without a token"),
        "{}",
        String::from_utf8_lossy(&e.stderr)
    );
    let tok = token_file(t.path(), "tok", "s3cret");
    let e = Command::new(EXE)
        .args([
            "master",
            "--listen",
            "0.0.0.0:0",
            "--token-file",
            tok.as_str(),
            o.as_str(),
        ])
        .output()
        .unwrap();
    assert!(!e.status.success());
    assert!(
        String::from_utf8_lossy(&e.stderr).contains("plain TCP"),
        "{}",
        String::from_utf8_lossy(&e.stderr)
    );
}

#[test]
fn a_peer_flooding_results_it_was_never_given_is_dropped_and_the_render_goes_on() {
    use brewster_protocol::{handshake, Conn, Message, SlaveInfo};
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let good = token_file(t.path(), "good", "a shared secret");
    let size = ["--width", "64", "--height", "48", "--frames", "0..1"];
    let reference = render_reference(t.path(), &o, &size);
    let (mut m, addr, out) = token_master(t.path(), &o, &good, &size);

    // A peer that knows the token, then floods results for jobs it never got.
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    let closed = rt.block_on(async {
        let sock = tokio::net::TcpStream::connect(addr).await.unwrap();
        let mut c = Conn::new(Box::new(sock));
        let info = SlaveInfo {
            host: "rogue".into(),
            threads: 1,
            memory_bytes: 1 << 20,
        };
        handshake::join(&mut c, b"a shared secret", info)
            .await
            .unwrap();
        for i in 0..200u64 {
            let m = Message::Rows {
                job: 1_000_000 + i,
                y0: 0,
                rows: 1,
                data: vec![0; 16],
            };
            if c.send(&m).await.is_err() {
                return true; // already cut off
            }
        }
        // The master hangs up on it (whatever it sent before, e.g. a job).
        let deadline = std::time::Duration::from_secs(30);
        loop {
            match tokio::time::timeout(deadline, c.recv()).await {
                Ok(Ok(_)) => continue,
                Ok(Err(_)) => return true,
                Err(_) => return false,
            }
        }
    });
    assert!(closed, "the flooding peer was not disconnected");
    let _s = slave(addr, &["--token-file", good.as_str()]);
    let (status, log) = m.exit(Duration::from_secs(120));
    assert!(status.success(), "master failed:\n{log}");
    same_files(&reference, &out, &frames(0, 1));
    assert!(log.contains("protocol violation"), "{log}");
}

#[test]
fn an_idle_slave_duplicates_a_straggler_and_the_first_result_wins() {
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let size = ["--width", "96", "--height", "72", "--frames", "0"];
    let reference = render_reference(t.path(), &o, &size);
    let out = t.path().join("farm");
    let od = out.to_string_lossy().into_owned();
    let stats = t.path().join("s.json");
    let st = stats.to_string_lossy().into_owned();
    // The second slave is 30 times slower than the split assumes.
    let mut args = vec![
        "cluster",
        "--slaves",
        "2",
        "--slave-threads",
        "1",
        "--slowdown",
        "1,30",
        o.as_str(),
        "--out-dir",
        od.as_str(),
        "--stats-json",
        st.as_str(),
    ];
    args.extend_from_slice(&size);
    run(&args);
    same_files(&reference, &out, &frames(0, 0));
    let doc: serde_json::Value = read_json(&stats);
    let farm = &doc["farm"];
    assert!(farm["duplicated"].as_u64().unwrap() >= 1, "{farm}");
    // The fast slave's copy won: it delivered both regions.
    let tiles: Vec<u64> = farm["slaves"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["tiles"].as_u64().unwrap())
        .collect();
    assert!(tiles.contains(&2) && tiles.contains(&0), "{tiles:?}");
}

#[test]
fn a_moving_light_rebuilds_the_distributed_shadow_map_every_frame_and_stays_identical() {
    let t = tempfile::tempdir().unwrap();
    // A sphere casting a shadow into the phantom, the light swinging round: every frame
    // needs a new map; the camera never moves.
    let script = t.path().join("swing.rhai");
    std::fs::write(
        &script,
        r#"
material("skin", #{ color: [0.93, 0.62, 0.48], opacity: 0.3 });
material("ball", #{ color: [0.4, 0.6, 0.9], opacity: 1 });
let head = phantom_head(#{ dims: [48, 59, 62], spacing: 3.8 });
classify(head, [ #{ from: 40, to: 256, material: "skin" } ]);
sphere([-40, -150, 40], 25, "ball");
camera(#{ from: [-200, -420, 160], at: [0, -10, 5], up: [0, 0, 1], fov: 40 });
for i in 0..3 {
    clear_lights();
    light(#{ dir: [0.3 * i - 0.3, 1, -0.4], shadows: true });
    render(`swing-${i}`);
}
"#,
    )
    .unwrap();
    let s = script.to_string_lossy().into_owned();
    let size = ["--width", "80", "--height", "64"];
    let reference = render_reference(t.path(), &s, &size);
    let out = t.path().join("farm");
    let od = out.to_string_lossy().into_owned();
    let stats = t.path().join("s.json");
    let st = stats.to_string_lossy().into_owned();
    let mut args = vec![
        "cluster",
        "--slaves",
        "3",
        "--slave-threads",
        "1",
        s.as_str(),
        "--out-dir",
        od.as_str(),
        "--stats-json",
        st.as_str(),
    ];
    args.extend_from_slice(&size);
    run(&args);
    let names: Vec<String> = (0..3).map(|i| format!("swing-{i}.png")).collect();
    same_files(&reference, &out, &names);
    let doc = read_json(&stats);
    let maps = doc["farm"]["shadow_maps"].as_array().unwrap();
    assert_eq!(maps.len(), 3, "one map per light position: {doc}");
    for f in doc["frames"].as_array().unwrap() {
        assert_eq!(f["stages"]["shadow_calculation"], "ran");
    }
}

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
