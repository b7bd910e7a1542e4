//! The soak test (issue 30): a 300-frame animation at 64² while a slave is killed and
//! restarted every 30 frames and the master is killed and restarted once, halfway.
//! Every frame ends up written, byte-identical to `brewster render`, and rendered by
//! exactly one of the two masters (the first one's manifest and the second one's
//! `--stats-json` split the frames between them). Kills follow the frames written (each
//! waits for a file), never a clock; the whole run is bounded by `LIMIT`.

use super::*;

/// The longest the soak may take, start to end.
const LIMIT: Duration = Duration::from_secs(600);

const FRAMES: usize = 300;

/// A small head orbiting 1.2° a frame with a shadow-casting light, 64².
const SCENE: &str = r#"
material("skin", #{ color: [0.93, 0.62, 0.48], opacity: 0.16 });
material("bone", #{ color: [0.92, 0.88, 0.78], opacity: 0.7, specular: 0.3 });
let head = phantom_head(#{ dims: [40, 48, 52], spacing: 4.5 });
classify(head, [
    #{ from: 40, to: 120, material: "skin" },
    #{ from: 120, to: 256, material: "bone" },
]);
light(#{ dir: [0.5, 0.8, -0.6], shadows: true });
image(#{ width: 64, height: 64 });
for i in 0..300 {
    camera(#{ from: orbit([0, -10, 5], 560, 1.2 * i, 100 + i / 10), at: [0, -10, 5], up: [0, 0, 1], fov: 32 });
    render(`soak-${i}`);
}
"#;

/// A slave that outlives a master restart (it reconnects), slowed so that the run lasts
/// long enough for the kills.
fn soak_slave(addr: SocketAddr) -> Proc {
    slave(addr, &["--slowdown", "3", "--max-attempts", "1000"])
}

#[test]
fn three_hundred_frames_survive_killed_slaves_and_a_killed_master() {
    let started = Instant::now();
    let t = tempfile::tempdir().unwrap();
    let scene = t.path().join("soak.rhai");
    std::fs::write(&scene, SCENE).unwrap();
    let sc = scene.to_string_lossy().into_owned();
    let reference = render_reference(t.path(), &sc, &[]);
    let names: Vec<String> = (0..FRAMES).map(|i| format!("soak-{i}.png")).collect();

    let out = t.path().join("farm");
    let od = out.to_string_lossy().into_owned();
    let first: [&str; 5] = [&sc, "--out-dir", &od, "--heartbeat-timeout", "3"];
    let (mut m, addr) = master(&first);
    let mut slaves = [soak_slave(addr), soak_slave(addr)];
    let left = || LIMIT.saturating_sub(started.elapsed());

    // Every 30 frames written, one slave killed and started again; at frame 150 the
    // master instead, started again on the same address with the same command.
    let a = addr.to_string();
    let stats = t.path().join("second.json");
    let st = stats.to_string_lossy().into_owned();
    let mut done_by_first: Option<Vec<String>> = None;
    let mut slave_kills = 0;
    for (k, at) in (30..FRAMES).step_by(30).enumerate() {
        wait_file(&out.join(format!("soak-{at}.png")), left());
        if at == 150 {
            m.child.kill().unwrap();
            let _ = m.child.wait();
            let manifest = read_json(out.join(".brewster-manifest.json"));
            done_by_first = Some(manifest.as_object().unwrap().keys().cloned().collect());
            let mut again = vec!["master", "--listen", &a, "--stats-json", &st];
            again.extend_from_slice(&first);
            m = spawn(&again);
            m.line("master listening on", left());
        } else {
            let victim = &mut slaves[k % 2];
            victim.child.kill().unwrap();
            let _ = victim.child.wait();
            *victim = soak_slave(addr);
            slave_kills += 1;
        }
    }
    let (status, log) = m.exit(left());
    assert!(status.success(), "second master failed:\n{log}");
    same_files(&reference, &out, &names);

    // Exactly once: what the first master finished and what the second rendered are
    // disjoint and together every frame.
    let first_done = done_by_first.expect("the master was restarted");
    let doc = read_json(&stats);
    let second: Vec<String> = doc["frames"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["name"].as_str().unwrap().to_owned())
        .collect();
    let mut all: Vec<&String> = first_done.iter().chain(&second).collect();
    all.sort();
    let before = all.len();
    all.dedup();
    assert_eq!(before, all.len(), "a frame was rendered twice");
    assert_eq!(all.len(), FRAMES, "frames missing");
    assert!(first_done.len() >= 150 && !second.is_empty());
    // The second master saw slaves go (those killed after its start).
    let lost = slaves_lost(&doc);
    assert!(
        lost >= 1 && slave_kills >= 8,
        "lost {lost}, kills {slave_kills}"
    );
}
