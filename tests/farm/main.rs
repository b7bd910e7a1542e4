//! The farm end to end, with real processes on loopback (DESIGN §5): farm renders are
//! byte-identical to `brewster render`; a slave killed mid-animation and a master killed
//! and restarted lose no frame and change no byte; a slave without the token is refused;
//! hostile frames close only their own connection. Every wait is for an event (a line,
//! a file, an exit) with a deadline.
//!
//! Helpers and the rendering tests are here; the security tests (tokens, hostile frames,
//! TLS, floods) are in `security.rs`, the preview in a headless browser in `preview.rs`,
//! the 300-frame soak with killed slaves and a killed master in `soak.rs`.

mod preview;
mod security;
mod soak;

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

/// The slaves a run's `--stats-json` shows as gone (lost or stopped before the end).
fn slaves_lost(doc: &serde_json::Value) -> usize {
    doc["farm"]["slaves"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|s| s["connected"] == false)
        .count()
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
            // Three frames shared by slave groups as the predicted makespan says: one
            // slave or three render whole frames (both fields of a stereo frame on one
            // slave); two would take two frames against one, so both cut every frame
            // between them, in core. Never regions from the needed slices.
            let fields = doc["farm"]["fields"].as_array().unwrap();
            let real: Vec<_> = fields
                .iter()
                .filter(|f| f["calibration"] == false)
                .collect();
            let per_frame = if tag == "mono" { 1 } else { 2 };
            assert_eq!(real.len(), 3 * per_frame, "{doc}");
            let (split, parts) = if n == 2 { ("group", 2) } else { ("frame", 1) };
            assert!(
                real.iter()
                    .all(|f| f["split"] == split && f["regions"].as_array().unwrap().len() == parts),
                "{doc}"
            );
            // Only cuts need a cost map: the first frame's calibration.
            let calibrated = fields.iter().filter(|f| f["calibration"] == true).count();
            assert_eq!(calibrated, if n == 2 { per_frame } else { 0 }, "{doc}");

            // The orbit's light casts shadows. In core: each slave builds the map itself
            // with its first job and reuses it for the next (the light and data stay);
            // no distributed pass, no tiles shipped.
            assert!(
                doc["farm"]["shadow_maps"].as_array().unwrap().is_empty(),
                "{doc}"
            );
            let states: Vec<&str> = doc["frames"]
                .as_array()
                .unwrap()
                .iter()
                .map(|f| f["stages"]["shadow_calculation"].as_str().unwrap())
                .collect();
            assert_eq!(states[0], "ran", "{states:?}");
            let built = states.iter().filter(|&&s| s == "ran").count();
            assert!(
                built <= n && states.iter().all(|&s| s == "ran" || s == "reused"),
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
    assert_eq!(slaves_lost(&doc), 1, "{doc}");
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
    // One frame for four slaves: split into regions, one per slave.
    let real: Vec<_> = doc["farm"]["fields"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|f| f["calibration"] == false)
        .collect();
    assert!(
        real.iter()
            .all(|f| f["split"] == "regions" && f["regions"].as_array().unwrap().len() == 4),
        "{doc}"
    );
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
    // Each frame split into regions (as a lone frame, or data too large for a slave,
    // would be), its map by the farm.
    let mut args = vec![
        "cluster",
        "--slaves",
        "4",
        "--slave-threads",
        "1",
        "--split",
        "regions",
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
    // Two slaves: whole frames, each slave building every frame's map itself.
    let whole = t.path().join("whole");
    let wd = whole.to_string_lossy().into_owned();
    let mut args = vec![
        "cluster",
        "--slaves",
        "2",
        "--slave-threads",
        "1",
        s.as_str(),
        "--out-dir",
        wd.as_str(),
        "--stats-json",
        st.as_str(),
    ];
    args.extend_from_slice(&size);
    run(&args);
    same_files(&reference, &whole, &names);
    let doc = read_json(&stats);
    assert!(
        doc["farm"]["shadow_maps"].as_array().unwrap().is_empty(),
        "{doc}"
    );
    for f in doc["frames"].as_array().unwrap() {
        assert_eq!(f["stages"]["shadow_calculation"], "ran", "{doc}");
    }
}

/// A job every slave fails three times stops the run: a non-zero exit, one line naming
/// the frame, the region and each slave's failures; the frames written before it are
/// kept, whole and byte-identical.
#[test]
fn a_job_every_slave_fails_stops_the_run_and_keeps_the_frames_written() {
    let t = tempfile::tempdir().unwrap();
    let o = orbit();
    let size = ["--width", "32", "--height", "24", "--frames", "0..7"];
    let reference = render_reference(t.path(), &o, &size);
    let out = t.path().join("farm");
    let od = out.to_string_lossy().into_owned();
    // Each slave renders its first three jobs (its share of the shadow map, two whole
    // frames), then fails every one.
    let mut args = vec![
        "cluster",
        "--slaves",
        "2",
        "--slave-threads",
        "1",
        "--slave-fail-after",
        "3",
        o.as_str(),
        "--out-dir",
        od.as_str(),
    ];
    args.extend_from_slice(&size);
    let started = Instant::now();
    let r = Command::new(EXE)
        .args(&args)
        .output()
        .expect("run brewster");
    assert!(
        started.elapsed() < Duration::from_secs(120),
        "the run did not stop"
    );
    assert!(!r.status.success(), "the run succeeded");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("failed on every slave") && err.contains("frame orbit-"),
        "{err}"
    );
    assert!(
        err.contains("slave 1: 3") && err.contains("injected failure"),
        "{err}"
    );
    // What was written is whole and right; something was written, not everything.
    let written: Vec<String> = frames(0, 7)
        .into_iter()
        .filter(|n| out.join(n).exists())
        .collect();
    assert!(!written.is_empty() && written.len() < 8, "{written:?}");
    same_files(&reference, &out, &written);
}
