//! The scheduler as a state machine, without sockets: a master fed events by hand and
//! slaves scripted in threads. A scripted slave keeps the real store and renders with the
//! real slave code (`slave::take`, `prepare`, `render_job`), so the pixels it sends are a
//! slave's; what it does with each job (render, fail, vanish, hold) is its script. Each
//! test checks what the scheduler decided and that every frame is still the stand-alone
//! render bit for bit. Every wait is bounded (`WAIT`).

use super::*;
use crate::shipped::Store;
use crate::slave::{prepare, render_job, take, Order};
use std::collections::VecDeque;
use std::sync::Mutex;

/// The longest any scripted slave waits for a message.
const WAIT: Duration = Duration::from_secs(20);

/// What a scripted slave does with a job.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Act {
    /// Render it with the slave's code and send the result.
    Render,
    /// Send `Failed`.
    Fail,
    /// Drop the connection without an answer.
    Vanish,
    /// Send nothing until the master cancels it (then `Failed`, as a slave does).
    HoldUntilCancelled,
    /// Wait until the next job has arrived too, then render this one.
    HoldUntilNextJob,
}

/// What a scripted slave saw and did, in order.
#[derive(Clone, Debug, PartialEq)]
enum Seen {
    /// A job: its id, frame name, region, whether it is rendered in core and whether it
    /// is a share of a shadow map.
    Job(u64, String, Region, bool, bool),
    /// A job's next job arrived before its result was sent (or did not, within `WAIT`).
    Pipelined(u64, bool),
    Cancel(u64),
    Sent(u64),
}

type Log = Arc<Mutex<Vec<Seen>>>;

fn note(log: &Log, s: Seen) {
    log.lock().unwrap().push(s);
}

/// A master with no socket: the returned sender stands for the network side.
fn scripted(cfg: MasterConfig) -> (Master, mpsc::Sender<Event>) {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_time()
        .build()
        .unwrap();
    let (tx, rx) = mpsc::channel();
    let addr = SocketAddr::from(([127, 0, 0, 1], 0));
    (Master::assemble(rt, addr, rx, cfg), tx)
}

/// Join a scripted slave `id`; `act(n, job)` says what to do with the `n`th job (from 0).
fn join(
    events: &mpsc::Sender<Event>,
    id: u32,
    act: impl Fn(usize, &Job) -> Act + Send + 'static,
) -> (Log, std::thread::JoinHandle<()>) {
    let log: Log = Arc::default();
    let (tx, mut rx) = tmpsc::channel::<bytes::Bytes>(SEND_QUEUE);
    let info = SlaveInfo {
        host: format!("scripted-{id}"),
        threads: 1,
        memory_bytes: 1 << 30,
    };
    let peer = SocketAddr::from(([127, 0, 0, 1], 0));
    events.send(Event::Joined { id, info, tx, peer }).unwrap();
    let (events, seen) = (events.clone(), log.clone());
    let thread = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_time()
            .build()
            .unwrap();
        let mut store = Store::default();
        let cancelled: Arc<Mutex<HashSet<u64>>> = Arc::default();
        let mut renderer = brewster_render::Renderer::new(1).unwrap();
        let mut installed = false;
        // Results go through a queue as a slave's do; this thread forwards them.
        let (out, mut results) = tmpsc::channel::<bytes::Bytes>(1024);
        let mut pending: VecDeque<Job> = VecDeque::new();
        // The next job or cancel (`Some(None)`), taking what the master ships on the
        // way; None: shut down, gone or silent for `WAIT`.
        let mut next = |store: &mut Store| -> Option<Option<Job>> {
            loop {
                let got = rt.block_on(async { tokio::time::timeout(WAIT, rx.recv()).await });
                let b = got.ok()??;
                let msg = brewster_protocol::decode(&b).unwrap();
                match take(store, msg).unwrap() {
                    Order::Nothing => {}
                    Order::Job(j) => {
                        let shadow = j.shadow.is_some();
                        note(
                            &seen,
                            Seen::Job(j.id, j.name.clone(), j.region, j.whole, shadow),
                        );
                        return Some(Some(*j));
                    }
                    Order::Cancel(job) => {
                        note(&seen, Seen::Cancel(job));
                        cancelled.lock().unwrap().insert(job);
                        return Some(None);
                    }
                    Order::Shutdown => return None,
                }
            }
        };
        let send = |msg: Message| {
            let _ = events.send(Event::Msg { id, msg });
        };
        let mut n = 0;
        loop {
            let job = match pending.pop_front() {
                Some(j) => j,
                None => match next(&mut store) {
                    Some(Some(j)) => j,
                    Some(None) => continue,
                    None => break,
                },
            };
            let what = act(n, &job);
            n += 1;
            match what {
                Act::Vanish => break,
                Act::Fail => {
                    send(Message::Failed {
                        job: job.id,
                        message: "scripted failure".into(),
                    });
                    continue;
                }
                Act::HoldUntilCancelled => {
                    while !cancelled.lock().unwrap().contains(&job.id) {
                        match next(&mut store) {
                            Some(j) => pending.extend(j),
                            None => break,
                        }
                    }
                    send(Message::Failed {
                        job: job.id,
                        message: "cancelled".into(),
                    });
                    continue;
                }
                Act::HoldUntilNextJob => {
                    let mut got = None;
                    while got.is_none() {
                        match next(&mut store) {
                            Some(j) => got = j,
                            None => break,
                        }
                    }
                    note(&seen, Seen::Pipelined(job.id, got.is_some()));
                    pending.extend(got);
                }
                Act::Render => {}
            }
            let id = job.id;
            match prepare(&store, job, &out, &cancelled) {
                Ok(w) => render_job(&mut renderer, &mut installed, &w, 1.0),
                Err(failed) => send(*failed),
            }
            while let Ok(b) = results.try_recv() {
                send(brewster_protocol::decode(&b).unwrap());
            }
            note(&seen, Seen::Sent(id));
        }
        let _ = events.send(Event::Lost {
            id,
            reason: "scripted slave ended".into(),
        });
    });
    (log, thread)
}

/// Shut the master down and wait for the scripted slaves to end.
fn end(m: Master, slaves: impl IntoIterator<Item = std::thread::JoinHandle<()>>) {
    m.shutdown();
    for t in slaves {
        t.join().unwrap();
    }
}

/// A small demo head, 40² pixels, its camera turned `k` × 25° about the head.
fn scene(k: usize) -> Scene {
    let grid = brewster_volume::phantom::head([40, 48, 52], 4.5);
    let mut s = brewster_scene::demo_with(Arc::new(grid));
    s.settings.width = 40;
    s.settings.height = 40;
    let c = &mut s.camera;
    let (d, a) = (c.from - c.at, (k as f32 * 25.0).to_radians());
    let up = c.up.normalize();
    // Rodrigues: d turned by a about up.
    let turned = d * a.cos() + up.cross(d) * a.sin() + up * up.dot(d) * (1.0 - a.cos());
    c.from = c.at + turned;
    s
}

fn views(s: &Scene) -> Result<Vec<View>, String> {
    let v = s.camera.view(s.settings.width, s.settings.height);
    Ok(vec![v.map_err(|e| e.to_string())?])
}

/// The frame's pixels as bits, for exact comparison.
fn bits(f: &Frame) -> Vec<u32> {
    let c = f.color.iter().flat_map(|c| c.to_array());
    c.chain(f.alpha.iter().copied())
        .chain(f.depth.iter().copied())
        .map(f32::to_bits)
        .collect()
}

fn alone(s: &Scene) -> Vec<u32> {
    let mut r = brewster_render::Renderer::new(1).unwrap();
    bits(&r.render_view(s, &views(s).unwrap()[0], "alone").unwrap())
}

/// Render `scenes` as one batch; every frame delivered once, in order.
fn render_batch(m: &mut Master, scenes: &[Scene]) -> Result<Vec<Frame>, FarmError> {
    let names: Vec<Vec<String>> = (0..scenes.len()).map(|i| vec![format!("f{i}")]).collect();
    let items: Vec<FrameItem> = scenes
        .iter()
        .zip(&names)
        .map(|(s, n)| FrameItem {
            scene: s,
            views: &views,
            names: n,
        })
        .collect();
    let mut got: Vec<(usize, Frame)> = Vec::new();
    m.render_frames(&items, &mut |i, mut f| {
        assert_eq!(f.len(), 1);
        got.push((i, f.remove(0)));
    })?;
    let order: Vec<usize> = got.iter().map(|g| g.0).collect();
    assert_eq!(
        order,
        (0..scenes.len()).collect::<Vec<_>>(),
        "delivered in order, once"
    );
    Ok(got.into_iter().map(|g| g.1).collect())
}

fn assert_alone(frames: &[Frame], scenes: &[Scene]) {
    for (i, (f, s)) in frames.iter().zip(scenes).enumerate() {
        assert!(
            bits(f) == alone(s),
            "frame {i} differs from its stand-alone render"
        );
    }
}

/// The image jobs a slave was given (not shadow-map shares).
fn jobs(log: &Log) -> Vec<(u64, String, Region, bool)> {
    let l = log.lock().unwrap();
    l.iter()
        .filter_map(|s| match s {
            Seen::Job(id, n, r, w, false) => Some((*id, n.clone(), *r, *w)),
            _ => None,
        })
        .collect()
}

fn config(slaves: usize) -> MasterConfig {
    MasterConfig {
        min_slaves: slaves,
        slave_wait: WAIT,
        ..MasterConfig::default()
    }
}

/// Six frames, two slaves: whole frames, three consecutive ones per slave, each slave
/// sent its next frame while it still renders the one before (no round trip between
/// frames); every frame the stand-alone render.
#[test]
fn an_animation_goes_out_as_whole_frames_queued_behind_each_other() {
    let (mut m, ev) = scripted(config(2));
    let hold_first = |n: usize, _: &Job| match n {
        0 => Act::HoldUntilNextJob,
        _ => Act::Render,
    };
    let (a, b) = (join(&ev, 1, hold_first), join(&ev, 2, hold_first));
    let logs = [a.0.clone(), b.0.clone()];
    let scenes: Vec<Scene> = (0..6).map(scene).collect();
    let frames = render_batch(&mut m, &scenes).unwrap();
    assert_alone(&frames, &scenes);
    let report = m.report();
    assert!(report.fields.iter().all(|f| f.split == "frame"));
    for (slave, log) in logs.iter().enumerate() {
        let names: Vec<String> = jobs(log).into_iter().map(|j| j.1).collect();
        let first = 3 * slave;
        assert_eq!(names[0], format!("f{first}"), "slave {slave}: {names:?}");
        assert_eq!(
            names[1],
            format!("f{}", first + 1),
            "slave {slave}: {names:?}"
        );
        let pipelined = log
            .lock()
            .unwrap()
            .iter()
            .any(|s| matches!(s, Seen::Pipelined(_, true)));
        assert!(pipelined, "slave {slave} waited for its next frame in vain");
    }
    end(m, [a.1, b.1]);
}

/// Three frames, six slaves: three groups of two, each frame cut between its group's
/// slaves and rendered in core, the next region queued behind the one a slave renders;
/// every frame the stand-alone render.
#[test]
fn fewer_frames_than_slaves_are_each_cut_among_a_group_in_core() {
    let (mut m, ev) = scripted(config(6));
    let (logs, threads): (Vec<Log>, Vec<_>) =
        (1..=6).map(|i| join(&ev, i, |_, _| Act::Render)).unzip();
    let scenes: Vec<Scene> = (0..3).map(scene).collect();
    let frames = render_batch(&mut m, &scenes).unwrap();
    assert_alone(&frames, &scenes);
    let report = m.report();
    // The cuts follow a cost map: the first frame's calibration gave it.
    let (cal, fields): (Vec<&FieldReport>, Vec<&FieldReport>) =
        report.fields.iter().partition(|f| f.calibration);
    assert_eq!(cal.len(), 1, "{:?}", report.fields);
    assert!(fields.iter().all(|f| f.split == "group"), "{fields:?}");
    for f in &fields {
        assert_eq!(f.regions.len(), 2, "{f:?}");
        let pixels: u64 = f.regions.iter().map(|r| r.1.pixels()).sum();
        assert_eq!(pixels, 40 * 40);
    }
    let given: Vec<(u64, String, Region, bool)> = logs.iter().flat_map(jobs).collect();
    assert!(given.iter().all(|j| j.3), "in core: {given:?}");
    end(m, threads);
}

/// Six frames, four slaves: whole frames would leave two slaves a second frame each
/// while the others wait, so two groups of two take three frames each, the later ones
/// cut again by the costs measured on the first (`recut_unstarted`); every frame still
/// the stand-alone render.
#[test]
fn a_group_s_later_frames_are_cut_again_and_stay_identical() {
    let (mut m, ev) = scripted(config(4));
    let threads: Vec<_> = (1..=4)
        .map(|i| join(&ev, i, |_, _| Act::Render).1)
        .collect();
    let scenes: Vec<Scene> = (0..6).map(scene).collect();
    let frames = render_batch(&mut m, &scenes).unwrap();
    assert_alone(&frames, &scenes);
    let report = m.report();
    for f in report.fields.iter().filter(|f| !f.calibration) {
        assert_eq!((f.split, f.regions.len()), ("group", 2), "{f:?}");
        let pixels: u64 = f.regions.iter().map(|r| r.1.pixels()).sum();
        assert_eq!(pixels, 40 * 40, "{f:?}");
    }
    end(m, threads);
}

/// A lone frame with three slaves is cut into three regions, one planned per slave, that
/// cover it once; the frame is the stand-alone render.
#[test]
fn a_single_frame_is_cut_into_one_region_per_slave() {
    let (mut m, ev) = scripted(config(3));
    let (logs, threads): (Vec<Log>, Vec<_>) =
        (1..=3).map(|i| join(&ev, i, |_, _| Act::Render)).unzip();
    let scenes = [scene(1)];
    let frames = render_batch(&mut m, &scenes).unwrap();
    assert_alone(&frames, &scenes);
    let report = m.report();
    let field = report.fields.iter().find(|f| !f.calibration).unwrap();
    assert_eq!(field.split, "regions");
    let planned: HashSet<u32> = field.regions.iter().map(|r| r.0).collect();
    assert_eq!(planned.len(), 3, "{:?}", field.regions);
    let pixels: u64 = field.regions.iter().map(|r| r.1.pixels()).sum();
    assert_eq!(pixels, 40 * 40);
    // Each region was rendered (by its slave, or by one that took it over), from the
    // slices it needs, not in core.
    let given: Vec<(Region, bool)> = logs.iter().flat_map(jobs).map(|j| (j.2, j.3)).collect();
    for (_, r) in &field.regions {
        assert!(
            given.iter().any(|g| g.0 == *r),
            "{r:?} never given: {given:?}"
        );
    }
    assert!(given.iter().all(|g| !g.1));
    end(m, threads);
}

/// A slave that vanishes with its first frame: the frame is re-issued to the other,
/// every frame still arrives once and right.
#[test]
fn a_lost_slave_s_frames_are_reissued() {
    let (mut m, ev) = scripted(config(2));
    let a = join(&ev, 1, |_, _| Act::Vanish);
    let b = join(&ev, 2, |_, _| Act::Render);
    let scenes: Vec<Scene> = (0..4).map(scene).collect();
    let frames = render_batch(&mut m, &scenes).unwrap();
    assert_alone(&frames, &scenes);
    let report = m.report();
    assert!(report.reissued >= 1);
    let one = report.slaves.iter().find(|s| s.id == 1).unwrap();
    assert!(!one.connected);
    end(m, [a.1, b.1]);
}

/// A slave that fails every job is excluded from a region after three failures; the
/// other slave renders the whole frame.
#[test]
fn a_failing_slave_is_excluded_and_the_frame_still_finishes() {
    let (mut m, ev) = scripted(config(2));
    let (bad, bad_thread) = join(&ev, 1, |_, _| Act::Fail);
    let good = join(&ev, 2, |_, _| Act::Render);
    let scenes = [scene(2)];
    let frames = render_batch(&mut m, &scenes).unwrap();
    assert_alone(&frames, &scenes);
    let report = m.report();
    let one = report.slaves.iter().find(|s| s.id == 1).unwrap();
    assert!(one.failures >= 1 && one.tiles == 0, "{one:?}");
    assert!(report.reissued >= one.failures);
    // No region is given to it more than three times.
    let mut per_region: HashMap<Region, usize> = HashMap::new();
    for j in jobs(&bad) {
        *per_region.entry(j.2).or_default() += 1;
    }
    assert!(per_region.values().all(|&n| n <= 3), "{per_region:?}");
    end(m, [bad_thread, good.1]);
}

/// Every slave fails every job: the run stops with an error naming the frame, the
/// failures and the last error, instead of trying for ever.
#[test]
fn a_job_every_slave_failed_stops_the_run_with_a_clear_error() {
    let (mut m, ev) = scripted(config(2));
    let a = join(&ev, 1, |_, _| Act::Fail);
    let b = join(&ev, 2, |_, _| Act::Fail);
    let e = render_batch(&mut m, &[scene(0)]).unwrap_err();
    let text = e.to_string();
    assert!(matches!(e, FarmError::JobFailed { .. }), "{text}");
    assert!(text.contains("frame f0"), "{text}");
    assert!(
        text.contains("slave 1: 3") && text.contains("slave 2: 3"),
        "{text}"
    );
    assert!(text.contains("scripted failure"), "{text}");
    end(m, [a.1, b.1]);
}

/// A slave that sits on its region: near the end of the field another slave gets a copy,
/// its result is taken, the straggler is told to cancel. `shadow` holds a share of the
/// distributed shadow map instead (counted in texels, not work units).
fn a_straggler_is_copied(shadow: bool) {
    let (mut m, ev) = scripted(config(2));
    let (slow, slow_thread) = join(&ev, 1, move |_, j| match j.shadow.is_some() == shadow {
        true => Act::HoldUntilCancelled,
        false => Act::Render,
    });
    let fast = join(&ev, 2, |_, _| Act::Render);
    let scenes = [scene(3)];
    let frames = render_batch(&mut m, &scenes).unwrap();
    assert_alone(&frames, &scenes);
    assert!(m.report().duplicated >= 1);
    let held: Vec<u64> = slow
        .lock()
        .unwrap()
        .iter()
        .filter_map(|s| match s {
            Seen::Job(id, _, _, _, sh) if *sh == shadow => Some(*id),
            _ => None,
        })
        .collect();
    assert!(!held.is_empty());
    // Cancels were queued before the shutdown: once the slave has ended, it has seen them.
    end(m, [slow_thread, fast.1]);
    for id in held {
        assert!(
            slow.lock().unwrap().contains(&Seen::Cancel(id)),
            "job {id} not cancelled"
        );
    }
}

#[test]
fn a_straggler_s_region_is_copied_and_the_first_result_wins() {
    a_straggler_is_copied(false);
}

#[test]
fn a_straggler_s_share_of_the_shadow_map_is_copied_too() {
    a_straggler_is_copied(true);
}

/// Back-pressure: with a slave's queue full the master waits, at most the heartbeat
/// timeout, and then gives the slave up rather than queue without end.
#[test]
fn a_full_send_queue_waits_then_gives_the_slave_up() {
    let cfg = MasterConfig {
        heartbeat_timeout: Duration::from_millis(200),
        ..MasterConfig::default()
    };
    let (mut m, ev) = scripted(cfg);
    let (tx, mut rx) = tmpsc::channel::<bytes::Bytes>(SEND_QUEUE);
    let info = SlaveInfo {
        host: "deaf".into(),
        threads: 1,
        memory_bytes: 1 << 20,
    };
    let peer = SocketAddr::from(([127, 0, 0, 1], 0));
    ev.send(Event::Joined {
        id: 9,
        info,
        tx,
        peer,
    })
    .unwrap();
    m.wait_for_slaves(1).unwrap();
    let b = encode(&Message::Heartbeat).unwrap();
    for _ in 0..SEND_QUEUE {
        assert!(m.send_to(9, b.clone()), "room in the queue");
    }
    assert!(!m.send_to(9, b.clone()), "a full queue nobody reads");
    // Read one: there is room again, and the next message is taken at once.
    assert!(rx.try_recv().is_ok());
    assert!(m.send_to(9, b));
}
