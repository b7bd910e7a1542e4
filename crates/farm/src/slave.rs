//! The slave (DESIGN §5): connects, authenticates, keeps what the master ships (volume
//! slices and shapes, within the budget the master mirrors), renders the regions it is
//! given with the whole pipeline (Global_Relocate … Scan_Data) and sends the pixels,
//! depth and cost back (Send_Image). If the master goes away it reconnects with
//! back-off.

use crate::shipped::Store;
use crate::FarmError;
use brewster_protocol::{
    handshake, tls, Conn, Io, Job, Message, SlaveInfo, TileStats, WireError, CHUNK_BYTES,
};
use brewster_render::{Region, Renderer};
use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};
use tokio::sync::mpsc as tmpsc;

/// How a slave connects and works.
#[derive(Clone, Debug)]
pub struct SlaveConfig {
    /// `HOST:PORT` of the master.
    pub connect: String,
    /// Shared secret.
    pub token: Vec<u8>,
    /// Render threads (0: one per core).
    pub threads: usize,
    /// Bytes of shipped voxels it may hold (also its renderer's budget).
    pub memory_bytes: u64,
    /// Trust this CA (PEM) and talk TLS.
    pub tls_ca: Option<PathBuf>,
    /// Allow plain TCP to a master off loopback.
    pub insecure: bool,
    /// Test option: sleep (F − 1)× each job's compute time, to make a slow slave.
    pub slowdown: f64,
    /// Test option: fail every job after the first N (None: never), to make a broken
    /// slave.
    pub fail_after: Option<u64>,
    /// Give up after this many failed connection attempts in a row (None: never).
    pub max_attempts: Option<u32>,
    /// A master silent this long is gone.
    pub heartbeat_timeout: Duration,
}

impl Default for SlaveConfig {
    fn default() -> Self {
        SlaveConfig {
            connect: "127.0.0.1:7878".into(),
            token: Vec::new(),
            threads: 0,
            memory_bytes: 1 << 30,
            tls_ca: None,
            insecure: false,
            slowdown: 1.0,
            fail_after: None,
            max_attempts: None,
            heartbeat_timeout: Duration::from_secs(10),
        }
    }
}

/// How a session ended.
enum End {
    /// The master said so.
    Shutdown,
    /// The connection broke; try again.
    Lost(String),
}

/// What the render thread is asked to do.
pub(crate) struct Work {
    job: Job,
    scene: brewster_scene::Scene,
    absent: Vec<Arc<brewster_geometry::Absent>>,
    out: tmpsc::Sender<bytes::Bytes>,
    cancelled: Arc<Mutex<HashSet<u64>>>,
    /// The shadow maps the region is lit with (light index, map).
    maps: Vec<(usize, Arc<brewster_render::ShadowMap>)>,
}

/// Run a slave until the master shuts it down (or, with `max_attempts`, until the master
/// cannot be reached).
pub fn run_slave(cfg: SlaveConfig) -> Result<(), FarmError> {
    let host = cfg
        .connect
        .rsplit_once(':')
        .map(|(h, _)| h.trim_matches(['[', ']']).to_owned())
        .ok_or_else(|| {
            FarmError::Config(format!("--connect {:?}: expected HOST:PORT", cfg.connect))
        })?;
    let connector = match &cfg.tls_ca {
        Some(ca) => Some(tls::connector(ca)?),
        None => None,
    };
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("brewster-net")
        .enable_all()
        .build()
        .map_err(|e| FarmError::Internal(e.to_string()))?;
    let renderer = Renderer::new(cfg.threads)?.with_options(brewster_render::ScanOptions {
        memory_budget: Some(cfg.memory_bytes),
        ..Default::default()
    });
    let threads = renderer.threads() as u32;
    let (wtx, wrx) = mpsc::channel::<Work>();
    let (slowdown, fail_after) = (cfg.slowdown.max(1.0), cfg.fail_after);
    let worker = std::thread::Builder::new()
        .name("brewster-slave-render".into())
        .spawn(move || render_loop(renderer, wrx, slowdown, fail_after))
        .map_err(|e| FarmError::Internal(e.to_string()))?;
    let info = SlaveInfo {
        host: hostname(),
        threads,
        memory_bytes: cfg.memory_bytes,
    };
    let mut failures = 0u32;
    let mut backoff = Duration::from_millis(100);
    let result = loop {
        let started = Instant::now();
        match rt.block_on(session(&cfg, &host, connector.clone(), info.clone(), &wtx)) {
            Ok(End::Shutdown) => break Ok(()),
            Err(e @ WireError::Refused(_)) | Err(e @ WireError::Version { .. }) => {
                break Err(FarmError::Wire(e))
            }
            Err(e) => {
                let why = e.to_string();
                if let Some(f) = on_lost(&cfg, &mut failures, &mut backoff, started, &why) {
                    break Err(f);
                }
            }
            Ok(End::Lost(why)) => {
                if let Some(f) = on_lost(&cfg, &mut failures, &mut backoff, started, &why) {
                    break Err(f);
                }
            }
        }
        std::thread::sleep(backoff); // back-off between reconnection attempts
    };
    drop(wtx);
    let _ = worker.join();
    result
}

/// Count a lost connection; after `max_attempts` in a row, give up.
fn on_lost(
    cfg: &SlaveConfig,
    failures: &mut u32,
    backoff: &mut Duration,
    started: Instant,
    why: &str,
) -> Option<FarmError> {
    // A session that ran for a while resets the count: the master was there.
    if started.elapsed() > Duration::from_secs(5) {
        *failures = 0;
        *backoff = Duration::from_millis(100);
    }
    *failures += 1;
    tracing::warn!(master = %cfg.connect, why, attempt = *failures, "master unreachable; retrying");
    if cfg.max_attempts.is_some_and(|m| *failures >= m) {
        return Some(FarmError::Config(format!(
            "{}: master unreachable after {} attempts: {why}",
            cfg.connect, failures
        )));
    }
    *backoff = (*backoff * 2).min(Duration::from_secs(5));
    None
}

fn hostname() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_owned())
        .unwrap_or_else(|_| "slave".into())
}

async fn session(
    cfg: &SlaveConfig,
    host: &str,
    connector: Option<tls::TlsConnector>,
    info: SlaveInfo,
    work: &mpsc::Sender<Work>,
) -> Result<End, WireError> {
    let limit = handshake::HANDSHAKE_TIMEOUT;
    let sock = tokio::time::timeout(limit, tokio::net::TcpStream::connect(&cfg.connect))
        .await
        .map_err(|_| WireError::Timeout(limit))??;
    let _ = sock.set_nodelay(true);
    let peer = sock.peer_addr()?;
    let io: Box<dyn Io> = match connector {
        Some(c) => {
            let s = c
                .connect(tls::server_name(host)?, sock)
                .await
                .map_err(|e| WireError::Tls(e.to_string()))?;
            Box::new(s)
        }
        None if tls::is_loopback(&peer) || cfg.insecure => Box::new(sock),
        None => {
            return Err(WireError::Refused(format!(
                "refusing plain TCP to {peer}: scans must not cross a network in clear; give \
                 --tls-ca (or --insecure)"
            )))
        }
    };
    let mut conn = Conn::new(io);
    let id = handshake::join(&mut conn, &cfg.token, info).await?;
    tracing::info!(slave = id, master = %cfg.connect, "joined the farm");
    let (mut send, mut recv) = conn.split();
    // Bounded: the render thread waits while the link is slower than its results.
    let (tx, mut rx) = tmpsc::channel::<bytes::Bytes>(RESULT_QUEUE);
    let beat = (cfg.heartbeat_timeout / 4).max(Duration::from_millis(50));
    let writer = tokio::spawn(async move {
        let Ok(hb) = brewster_protocol::encode(&Message::Heartbeat) else {
            return;
        };
        let mut tick = tokio::time::interval(beat);
        tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                m = rx.recv() => match m {
                    Some(b) => if send.send_encoded(b).await.is_err() { return },
                    None => return,
                },
                _ = tick.tick() => if send.send_encoded(hb.clone()).await.is_err() { return },
            }
        }
    });
    let mut store = Store::default();
    let cancelled: Arc<Mutex<HashSet<u64>>> = Arc::default();
    let end = loop {
        let msg = match tokio::time::timeout(cfg.heartbeat_timeout, recv.recv()).await {
            Err(_) => break End::Lost(format!("master silent for {:?}", cfg.heartbeat_timeout)),
            Ok(Err(e)) => break End::Lost(e.to_string()),
            Ok(Ok((m, _))) => m,
        };
        match take(&mut store, msg) {
            Err(why) => break End::Lost(why),
            Ok(Order::Nothing) => {}
            Ok(Order::Job(job)) => match prepare(&store, *job, &tx, &cancelled) {
                Ok(w) => {
                    if work.send(w).is_err() {
                        break End::Lost("render thread stopped".into());
                    }
                }
                Err(failed) => {
                    if let Ok(b) = brewster_protocol::encode(&failed) {
                        let _ = tx.send(b).await;
                    }
                }
            },
            Ok(Order::Cancel(job)) => {
                if let Ok(mut c) = cancelled.lock() {
                    c.insert(job);
                }
            }
            Ok(Order::Shutdown) => break End::Shutdown,
        }
    };
    // Let queued results drain before the writer goes (bounded: the writer ends when
    // every sender is gone or the socket fails).
    drop(tx);
    if matches!(end, End::Shutdown) {
        let _ = tokio::time::timeout(Duration::from_secs(2), writer).await;
    } else {
        writer.abort();
    }
    Ok(end)
}

/// What a message from the master asks of the session, once the store has taken
/// what it ships.
pub(crate) enum Order {
    /// Shipped data (or a heartbeat): nothing more to do.
    Nothing,
    /// A job to render.
    Job(Box<Job>),
    /// Drop this job if it has not been sent back yet.
    Cancel(u64),
    /// Exit.
    Shutdown,
}

/// Put what `msg` ships into the store and say what else it asks; `Err` when the
/// master sent something the slave cannot take (the connection is then dropped).
pub(crate) fn take(store: &mut Store, msg: Message) -> Result<Order, String> {
    match msg {
        Message::Heartbeat => {}
        Message::Volume { id, info } => store.volume(id, info),
        Message::Slices {
            volume,
            layer,
            slices,
        } => store
            .slices(volume, layer, slices)
            .map_err(|e| format!("bad slices from the master: {e}"))?,
        Message::Drop { volume, slices } => store.drop_slices(volume, &slices),
        Message::Shape { id, shape } => store.shape(id, shape),
        Message::ShadowMaps { id, layouts } => store.shadow_maps(id, &layouts),
        Message::ShadowTiles { id, light, tiles } => store
            .shadow_tiles(id, light, tiles)
            .map_err(|e| format!("bad shadow tiles from the master: {e}"))?,
        Message::Job(job) => return Ok(Order::Job(job)),
        Message::Cancel { job } => return Ok(Order::Cancel(job)),
        Message::Shutdown => return Ok(Order::Shutdown),
        m => return Err(format!("unexpected {} from the master", m.kind())),
    }
    Ok(Order::Nothing)
}

/// A job made ready for the render thread: its scene rebuilt from the store, its
/// shadow maps found; else the `Failed` message to send back (boxed: it is large).
pub(crate) fn prepare(
    store: &Store,
    job: Job,
    out: &tmpsc::Sender<bytes::Bytes>,
    cancelled: &Arc<Mutex<HashSet<u64>>>,
) -> Result<Work, Box<Message>> {
    let maps = match job.maps {
        Some(id) => store.maps(id),
        None => Ok(Vec::new()),
    };
    match store.scene(&job.scene).and_then(|s| Ok((s, maps?))) {
        Ok(((scene, absent), maps)) => Ok(Work {
            job,
            scene,
            absent,
            out: out.clone(),
            cancelled: cancelled.clone(),
            maps,
        }),
        Err(e) => Err(Box::new(Message::Failed {
            job: job.id,
            message: e.to_string(),
        })),
    }
}

/// Results queued for the writer at most (rows come in messages of about
/// [`CHUNK_BYTES`]).
const RESULT_QUEUE: usize = 16;

/// Queue a result from the render thread, waiting while the writer's queue is full.
fn send(out: &tmpsc::Sender<bytes::Bytes>, m: &Message) {
    match brewster_protocol::encode(m) {
        Ok(b) => {
            let _ = out.blocking_send(b);
        }
        Err(e) => tracing::error!(error = %e, "cannot encode a result"),
    }
}

fn send_failed(out: &tmpsc::Sender<bytes::Bytes>, job: u64, message: String) {
    send(out, &Message::Failed { job, message });
}

/// The render thread: one job at a time, results straight onto the writer's queue.
fn render_loop(
    mut renderer: Renderer,
    jobs: mpsc::Receiver<Work>,
    slowdown: f64,
    fail_after: Option<u64>,
) {
    let mut taken = 0u64;
    // The renderer holds maps assembled from the master's tiles.
    let mut installed = false;
    while let Ok(w) = jobs.recv() {
        let id = w.job.id;
        taken += 1;
        if fail_after.is_some_and(|n| taken > n) {
            send_failed(&w.out, id, "injected failure (--fail-after)".into());
            continue;
        }
        render_job(&mut renderer, &mut installed, &w, slowdown);
    }
}

/// Render one job and queue its result (rows, then `Done`) or its failure. `installed`
/// says whether the renderer holds maps assembled from the master's tiles; `slowdown`
/// is the hidden `--slowdown` test option.
pub(crate) fn render_job(renderer: &mut Renderer, installed: &mut bool, w: &Work, slowdown: f64) {
    let id = w.job.id;
    let is_cancelled = || w.cancelled.lock().map(|c| c.contains(&id)).unwrap_or(false);
    if is_cancelled() {
        send_failed(&w.out, id, "cancelled".into());
        return;
    }
    let _span = tracing::info_span!("send_image", job = id).entered();
    let t = Instant::now();
    renderer.set_options(w.job.options.into());
    if let Some(layout) = &w.job.shadow {
        shadow_job(renderer, w, layout, t);
        return;
    }
    // A whole frame builds its own maps (it holds all the data), never lit with the
    // tiles a region was sent; a region is lit with the master's tiles.
    if w.job.whole {
        if *installed {
            renderer.clear_shadow_maps();
            *installed = false;
        }
    } else if !w.maps.is_empty() {
        renderer.install_shadow_maps(&w.scene, &w.maps);
        *installed = true;
    }
    // A bug must cost the job, not the slave: a panic becomes a failed job the master
    // re-issues elsewhere.
    let frame = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let full = Region::full(w.job.view.width, w.job.view.height);
        if w.job.whole && w.job.region == full {
            renderer.render_view(&w.scene, &w.job.view, &w.job.name)
        } else if w.job.whole {
            renderer.render_region_whole(&w.scene, &w.job.view, w.job.region, &w.job.name)
        } else {
            renderer.render_region(&w.scene, &w.job.view, w.job.region, &w.job.name)
        }
    }));
    let compute = t.elapsed();
    let frame = match frame {
        Ok(Ok(f)) => f,
        Ok(Err(e)) => {
            send_failed(&w.out, id, e.to_string());
            return;
        }
        Err(_) => {
            send_failed(&w.out, id, "the renderer panicked on this region".into());
            return;
        }
    };
    if let Some(i) = w.absent.iter().position(|a| a.touched()) {
        send_failed(
            &w.out,
            id,
            format!("the region needed object {i}, which was not shipped to this slave"),
        );
        return;
    }
    if slowdown > 1.0 {
        // The hidden --slowdown test option: a slave (F − 1)× slower than it is.
        std::thread::sleep(compute.mul_f64(slowdown - 1.0));
    }
    if is_cancelled() {
        send_failed(&w.out, id, "cancelled".into());
        return;
    }
    let width = frame.width as usize;
    let rows_per = (CHUNK_BYTES / (width * 24).max(1)).max(1);
    let mut y = 0usize;
    while y < frame.height as usize {
        let n = rows_per.min(frame.height as usize - y);
        let (a, b) = (y * width, (y + n) * width);
        let color: Vec<[f32; 3]> = frame.color[a..b].iter().map(|c| c.to_array()).collect();
        send(
            &w.out,
            &Message::Rows {
                job: id,
                y0: y as u32,
                rows: n as u32,
                data: brewster_protocol::rows::pack_rows(
                    &color,
                    &frame.alpha[a..b],
                    &frame.depth[a..b],
                    &frame.cost[a..b],
                ),
            },
        );
        y += n;
    }
    let s = &frame.stats;
    send(
        &w.out,
        &Message::Done {
            job: id,
            stats: TileStats {
                rays: s.rays,
                volume_samples: s.volume_samples,
                samples_skipped: s.samples_skipped,
                geometry_tests: s.geometry_tests,
                blocks_loaded: s.blocks_loaded,
                slices_read: s.slices_read,
                compute_s: compute.as_secs_f64(),
                wall_s: t.elapsed().as_secs_f64(),
            },
        },
    );
}

/// A share of the distributed Shadow_Calculation: the job's texels of a light's map,
/// sent back compressed.
fn shadow_job(
    renderer: &mut Renderer,
    w: &Work,
    layout: &brewster_render::ShadowLayout,
    t: Instant,
) {
    let id = w.job.id;
    let part = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        renderer.render_shadow_region(&w.scene, layout, w.job.region)
    }));
    let part = match part {
        Ok(Ok(p)) => p,
        Ok(Err(e)) => return send_failed(&w.out, id, e.to_string()),
        Err(_) => {
            return send_failed(
                &w.out,
                id,
                "the renderer panicked on this shadow region".into(),
            )
        }
    };
    if let Some(i) = w.absent.iter().position(|a| a.touched()) {
        return send_failed(
            &w.out,
            id,
            format!("the shadow region needed object {i}, which was not shipped to this slave"),
        );
    }
    send(
        &w.out,
        &Message::ShadowPart {
            job: id,
            data: brewster_protocol::shadows::pack(&part.offsets, &part.knots),
        },
    );
    send(
        &w.out,
        &Message::Done {
            job: id,
            stats: TileStats {
                compute_s: t.elapsed().as_secs_f64(),
                wall_s: t.elapsed().as_secs_f64(),
                ..TileStats::default()
            },
        },
    );
}
