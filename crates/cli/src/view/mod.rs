//! `brewster view`: the interactive viewer (paper §3.1 Open_Window, with the
//! classification made interactive). One page and an HTTP API (`http.rs`) over one
//! render worker: a request for a newer camera cancels the frame in flight (the
//! renderer's cancellation flag, checked per row) and replaces any request still
//! waiting, so there is never a queue. Frames go through the same stages, field plans
//! and picture code as `brewster render` (`run.rs`'s `Plan` and `Fields`, `write.rs`'s
//! `write_frame`), locally or on a farm of slave processes, so a full-quality frame is
//! the bytes `brewster render` writes for the same view; the view is a
//! `brewster_script::SavedView`, and the scene the page saves is its `render_view`
//! script.

mod http;

use super::*;
use brewster_script::{FrameDesc, SavedView, ViewInput};
use serde::Serialize;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Condvar, Mutex, OnceLock};
use std::time::Instant;

/// `brewster view`.
#[derive(Args, Clone, Debug)]
pub(crate) struct ViewArgs {
    /// A scene script (.rhai) or a volume file, as for `render`; without it, the
    /// embedded demo.
    pub(crate) input: Option<PathBuf>,
    /// Address of the page and its API (loopback only: the page shows the scan
    /// unencrypted; reach a remote viewer through an SSH tunnel).
    #[arg(long, default_value = "127.0.0.1:8765")]
    pub(crate) listen: SocketAddr,
    /// Of a script's frames, the one to start from (counted from 0).
    #[arg(long, default_value_t = 0)]
    pub(crate) frame: usize,
    /// For a volume file: the side the camera first looks from.
    #[arg(long = "view", value_name = "SIDE")]
    pub(crate) side: Option<brewster_scene::AnatomicalView>,
    /// For a volume file: the first transfer function (as `render --preset`).
    #[arg(long)]
    pub(crate) preset: Option<brewster_scene::Preset>,
    /// Render threads (default: one per core). The picture does not depend on it.
    #[arg(long, default_value_t = 0)]
    pub(crate) threads: usize,
    /// Render every frame on a farm of N slave processes on this machine (as
    /// `cluster`): regions sized to each slave's measured speed, data shipped once.
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u32).range(0..=64))]
    pub(crate) slaves: u32,
    /// Render threads per slave (default: one per core).
    #[arg(long, default_value_t = 0)]
    pub(crate) slave_threads: usize,
    /// Render every frame on slaves that connect to this address (`brewster slave
    /// --connect`), as `master` does; off loopback it needs --token-file, and TLS or
    /// --insecure.
    #[arg(long, value_name = "ADDR", conflicts_with = "slaves")]
    pub(crate) listen_farm: Option<SocketAddr>,
    #[command(flatten)]
    pub(crate) farm: farm::FarmArgs,
    /// Where "Render animation" writes its frames.
    #[arg(long, value_name = "DIR", default_value = "brewster-view-frames")]
    pub(crate) out_dir: PathBuf,
}

/// How much of a frame a request wants.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub(crate) enum Quality {
    /// The view exactly as saved: the bytes `brewster render` writes.
    Full,
    /// Full resolution without anti-aliasing (shown before an anti-aliased full frame).
    Fast,
    /// A reduced resolution (`scale`: 2 to 8, default 2, the size divided by it each
    /// way), no anti-aliasing: for a pointer in motion. (The sample distance stays: what
    /// Global_Update and the shadow maps made for it is reused, and the full frame after
    /// it needs them again.)
    Preview,
}

impl Quality {
    /// The frame a request of this quality renders of `frame` (the view's); `scale`
    /// divides a preview's size.
    fn frame(self, mut frame: FrameDesc, scale: u32) -> FrameDesc {
        let s = &mut frame.scene.settings;
        match self {
            Quality::Full => {}
            Quality::Fast => s.antialias = brewster_scene::Antialias::None,
            Quality::Preview => {
                s.antialias = brewster_scene::Antialias::None;
                s.width = s.width.div_ceil(scale);
                s.height = s.height.div_ceil(scale);
            }
        }
        frame
    }
}

/// A picture the worker made.
pub(crate) struct Rendered {
    pub(crate) png: Vec<u8>,
    pub(crate) width: u32,
    pub(crate) height: u32,
    /// The whole job: rendering, the picture, its PNG.
    pub(crate) seconds: f64,
    /// The renderer's part (the frames' stages).
    pub(crate) render_seconds: f64,
}

/// Why a request got no picture.
pub(crate) enum Refused {
    /// A newer request took its place (cancelled in flight or replaced while waiting).
    Superseded,
    /// The frame could not be made.
    Failed(String),
}

/// A frame to render for a request, and where its answer goes.
struct Job {
    seq: u64,
    frame: FrameDesc,
    quality: Quality,
    scale: u32,
    reply: tokio::sync::oneshot::Sender<Result<Rendered, Refused>>,
}

/// The one waiting request (never more: a newer one replaces it).
#[derive(Default)]
struct Slot {
    pending: Option<Job>,
    /// Each client's newest sequence number: its older requests are refused on arrival
    /// (a page counts its own; clients, and a reloaded page, do not share a count).
    latest: std::collections::HashMap<String, u64>,
    /// Requests so far (the sequence of those that carry none).
    arrived: u64,
}

/// What a full frame left for picking: its camera and depths.
struct Shown {
    view: View,
    depth: Vec<f32>,
}

/// Counters `/api/status` reports.
#[derive(Default)]
struct Counters {
    requests: AtomicU64,
    rendered: AtomicU64,
    cancelled: AtomicU64,
    superseded: AtomicU64,
    failed: AtomicU64,
    rendering: AtomicU64,
    max_rendering: AtomicU64,
}

/// Progress of "Render animation".
#[derive(Clone, Debug, Default, Serialize)]
pub(crate) struct Animation {
    pub(crate) running: bool,
    pub(crate) frames: usize,
    pub(crate) done: usize,
    pub(crate) dir: Option<PathBuf>,
    pub(crate) error: Option<String>,
    pub(crate) seconds: f64,
}

/// The volume's value histogram, for the transfer-function editor.
#[derive(Clone, Debug, Serialize)]
pub(crate) struct Histogram {
    pub(crate) min: f32,
    pub(crate) max: f32,
    pub(crate) counts: Vec<u64>,
}

/// Everything the server and the worker share.
pub(crate) struct Viewer {
    args: ViewArgs,
    /// The frame views start from, and how it was named.
    base: FrameDesc,
    input: ViewInput,
    /// The current view.
    view: Mutex<SavedView>,
    slot: Mutex<Slot>,
    ready: Condvar,
    cancel: Arc<AtomicBool>,
    counters: Counters,
    last: Mutex<Option<(u32, u32, f64, Quality)>>,
    shown: Mutex<Option<Shown>>,
    histogram: OnceLock<Result<Histogram, String>>,
    animation: Mutex<Animation>,
    /// "local" or "farm (N slaves)".
    mode: String,
    /// Set when the server has stopped: the worker ends.
    stop: AtomicBool,
    /// The SHA-256 of the token a request must present (`--token-file`), if any.
    pub(crate) token: Option<Vec<u8>>,
    started: Instant,
}

/// `brewster view`: load the input, start the worker and the server, serve until
/// interrupted.
pub(crate) fn view(args: ViewArgs) -> Result<()> {
    let token = farm::token(args.farm.token_file.as_deref())?;
    let tls = match (&args.farm.tls_cert, &args.farm.tls_key) {
        (Some(c), Some(k)) => Some(brewster_protocol::tls::acceptor(c, k)?),
        _ => None,
    };
    if !brewster_protocol::tls::is_loopback(&args.listen) {
        if token.is_empty() {
            bail!(
                "--listen {}: off loopback the viewer takes commands only with a token: give --token-file (or bind 127.0.0.1 and reach it through an SSH tunnel, ssh -L 8765:127.0.0.1:8765 host)",
                args.listen
            );
        }
        if tls.is_none() && !args.farm.insecure {
            bail!(
                "--listen {}: the page shows the scan; off loopback it must not cross a network in clear: give --tls-cert and --tls-key (brewster tls-cert makes them), or --insecure",
                args.listen
            );
        }
    }
    let input = ViewInput {
        path: match &args.input {
            Some(p) => Some(
                std::fs::canonicalize(p)
                    .with_context(|| format!("{}: cannot open the input", p.display()))?,
            ),
            None => None,
        },
        frame: args.frame,
        preset: args.preset.map(|p| p.name().to_owned()),
        side: args.side.map(|s| s.name().to_owned()),
    };
    let base = SavedView::base(&input, &brewster_script::Limits::default())?;
    let view = SavedView::of(input.clone(), &base);
    // The view must be renderable before the page opens.
    view.apply(&base).map_err(anyhow::Error::msg)?;
    use sha2::Digest;
    let token = (!token.is_empty()).then(|| sha2::Sha256::digest(&token).to_vec());
    let viewer = Arc::new(Viewer {
        token,
        mode: if args.slaves > 0 {
            format!("farm ({} slaves)", args.slaves)
        } else if let Some(a) = args.listen_farm {
            format!("farm (slaves connecting to {a})")
        } else {
            "local".to_owned()
        },
        args,
        base,
        input,
        view: Mutex::new(view),
        slot: Mutex::default(),
        ready: Condvar::new(),
        cancel: Arc::new(AtomicBool::new(false)),
        counters: Counters::default(),
        last: Mutex::new(None),
        shown: Mutex::new(None),
        histogram: OnceLock::new(),
        animation: Mutex::default(),
        stop: AtomicBool::new(false),
        started: Instant::now(),
    });
    let (started_tx, started_rx) = std::sync::mpsc::channel();
    let worker = viewer.clone();
    let handle = std::thread::Builder::new()
        .name("brewster-view".into())
        .spawn(move || worker.work(started_tx))
        .context("cannot start the render worker")?;
    // The worker reports whether its renderer (or farm) started.
    started_rx
        .recv()
        .map_err(|_| anyhow::anyhow!("the render worker stopped"))??;
    let served = http::serve(viewer.clone(), tls);
    // Interrupted (or the server failed): the worker ends its frame, stops its farm's
    // slaves, and the process ends.
    viewer.stop.store(true, Ordering::SeqCst);
    viewer.cancel.store(true, Ordering::SeqCst);
    viewer.ready.notify_all();
    let _ = handle.join();
    served
}

/// Lock `m`, even if a panicking thread poisoned it (the data is plain values).
fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

impl Viewer {
    /// The render worker: one frame at a time, always the newest request.
    fn work(&self, started: std::sync::mpsc::Sender<Result<()>>) {
        let render_args = match default_render_args() {
            Ok(a) => a,
            Err(e) => {
                let _ = started.send(Err(e));
                return;
            }
        };
        let streamed = self
            .base
            .scene
            .volume
            .as_ref()
            .is_some_and(|v| !v.source.in_memory());
        let mut renderer;
        let mut local;
        // The slave processes and their token live as long as the worker.
        let _farm_parts;
        let mut farm_fields: Option<farm::Farm> = None;
        let fields: &mut dyn Fields = if let Some(addr) = self.args.listen_farm {
            match farm::master_config(addr, &self.args.farm, &render_args)
                .and_then(|cfg| Ok(brewster_farm::Master::start(cfg)?))
            {
                Ok(master) => {
                    eprintln!(
                        "brewster: view's master listening on {}",
                        master.local_addr()
                    );
                    let mut master = master;
                    // Frame after frame of the same data: shipped whole once, each
                    // region rendered in core.
                    master.set_whole_data_regions(true);
                    farm_fields.insert(farm::Farm(master))
                }
                Err(e) => {
                    let _ = started.send(Err(e));
                    return;
                }
            }
        } else if self.args.slaves > 0 {
            match self.start_farm(&render_args) {
                Ok(f) => {
                    let farm::LocalFarm {
                        master,
                        children,
                        token_dir,
                    } = f;
                    _farm_parts = (children, token_dir);
                    let mut master = master;
                    // Frame after frame of the same data: shipped whole once, each
                    // region rendered in core.
                    master.set_whole_data_regions(true);
                    farm_fields.insert(farm::Farm(master))
                }
                Err(e) => {
                    let _ = started.send(Err(e));
                    return;
                }
            }
        } else {
            renderer = match Renderer::new(self.args.threads) {
                Ok(r) => r,
                Err(e) => {
                    let _ = started.send(Err(e.into()));
                    return;
                }
            };
            renderer.set_cancel(Some(self.cancel.clone()));
            local = Local(&mut renderer);
            &mut local
        };
        if let (true, Some(available)) = (streamed, brewster_volume::load::memory_available()) {
            fields.stream_within(available / 2);
        }
        let _ = started.send(Ok(()));
        loop {
            let job = {
                let mut slot = lock(&self.slot);
                loop {
                    if self.stop.load(Ordering::SeqCst) {
                        break None;
                    }
                    if let Some(j) = slot.pending.take() {
                        // Under the lock: a request arriving after this sets it again.
                        self.cancel.store(false, Ordering::SeqCst);
                        break Some(j);
                    }
                    slot = self
                        .ready
                        .wait(slot)
                        .unwrap_or_else(std::sync::PoisonError::into_inner);
                }
            };
            let Some(job) = job else {
                break;
            };
            let c = &self.counters;
            let now = c.rendering.fetch_add(1, Ordering::SeqCst) + 1;
            c.max_rendering.fetch_max(now, Ordering::SeqCst);
            let start = Instant::now();
            let result = self.render(
                fields,
                &render_args,
                job.quality.frame(job.frame, job.scale),
                job.quality,
            );
            c.rendering.fetch_sub(1, Ordering::SeqCst);
            let answer = match result {
                Ok((rendered, shown)) => {
                    c.rendered.fetch_add(1, Ordering::Relaxed);
                    *lock(&self.last) = Some((
                        rendered.width,
                        rendered.height,
                        start.elapsed().as_secs_f64(),
                        job.quality,
                    ));
                    if let Some(s) = shown {
                        *lock(&self.shown) = Some(s);
                    }
                    Ok(Rendered {
                        seconds: start.elapsed().as_secs_f64(),
                        ..rendered
                    })
                }
                Err(e) if is_cancelled(&e) => {
                    c.cancelled.fetch_add(1, Ordering::Relaxed);
                    Err(Refused::Superseded)
                }
                Err(e) => {
                    c.failed.fetch_add(1, Ordering::Relaxed);
                    tracing::warn!(seq = job.seq, "frame failed: {e:#}");
                    Err(Refused::Failed(format!("{e:#}")))
                }
            };
            // The page may have gone; nothing to do then.
            let _ = job.reply.send(answer);
        }
        // The farm's slaves are told to stop (then its children are reaped).
        if let Some(farm::Farm(master)) = farm_fields.take() {
            master.shutdown();
        }
    }

    /// The farm of `--slaves` local processes.
    fn start_farm(&self, render: &RenderArgs) -> Result<farm::LocalFarm> {
        let cli = Cli::try_parse_from(["brewster", "cluster"])?;
        let Command::Cluster(mut cluster) = cli.command else {
            bail!("internal error: not a cluster command");
        };
        cluster.slaves = self.args.slaves;
        cluster.slave_threads = self.args.slave_threads;
        cluster.farm = self.args.farm.clone();
        let farm = farm::LocalFarm::start(&cluster, render)?;
        Ok(farm)
    }

    /// One frame through `fields` and the picture `brewster render` would write of it.
    fn render(
        &self,
        fields: &mut dyn Fields,
        args: &RenderArgs,
        frame: FrameDesc,
        quality: Quality,
    ) -> Result<(Rendered, Option<Shown>)> {
        let scene = &frame.scene;
        let plan = Plan::new(frame.stereo.as_ref())?;
        let names = plan.names(&frame.name);
        let views = plan.views(scene).map_err(anyhow::Error::msg)?;
        let start = Instant::now();
        let frames = fields.render(scene, &|s| plan.views(s), &names)?;
        let render_seconds = start.elapsed().as_secs_f64();
        let shown = (quality != Quality::Preview).then(|| Shown {
            view: views[0],
            depth: frames[0].depth.clone(),
        });
        let images = Arc::new(Mutex::new(Vec::new()));
        let output = PathBuf::from(format!("{}.png", frame.name));
        let written = Written {
            name: frame.name.clone(),
            output: output.clone(),
            encoding: scene.settings.encoding,
            plan,
            frames,
        };
        write_frame(args, &written, Depth::Eight, &Sink::Memory(images.clone()))?;
        let image = lock(&images)
            .drain(..)
            .next()
            .context("the frame made no picture")?;
        let embed::Pixels::U8(rgb) = image.pixels else {
            bail!("internal error: a 16-bit picture");
        };
        let png = brewster_output::png_rgb8(&output, image.width, image.height, rgb)?;
        Ok((
            Rendered {
                png,
                width: image.width,
                height: image.height,
                seconds: 0.0,
                render_seconds,
            },
            shown,
        ))
    }

    /// Queue `frame` as the newest request (cancelling the frame in flight and
    /// replacing any waiting one) and wait for its picture.
    pub(crate) async fn request(
        &self,
        order: Option<(String, u64)>,
        frame: FrameDesc,
        quality: Quality,
        scale: u32,
    ) -> Result<Rendered, Refused> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        {
            let mut slot = lock(&self.slot);
            self.counters.requests.fetch_add(1, Ordering::Relaxed);
            slot.arrived += 1;
            let seq = match order {
                Some((client, seq)) => {
                    let newest = slot.latest.get(&client).copied().unwrap_or(0);
                    if seq < newest {
                        self.counters.superseded.fetch_add(1, Ordering::Relaxed);
                        return Err(Refused::Superseded);
                    }
                    // A bounded memory of clients: the oldest forgotten first.
                    if slot.latest.len() >= 256 && !slot.latest.contains_key(&client) {
                        slot.latest.clear();
                    }
                    slot.latest.insert(client, seq);
                    seq
                }
                None => slot.arrived,
            };
            if let Some(old) = slot.pending.replace(Job {
                seq,
                frame,
                quality,
                scale,
                reply: tx,
            }) {
                self.counters.superseded.fetch_add(1, Ordering::Relaxed);
                let _ = old.reply.send(Err(Refused::Superseded));
            }
            self.cancel.store(true, Ordering::SeqCst);
            self.ready.notify_one();
        }
        rx.await
            .unwrap_or(Err(Refused::Failed("the render worker stopped".into())))
    }

    /// Change the view by `edit` (a JSON object of `SavedView` fields); nothing changes
    /// if the result is not a view that renders.
    pub(crate) fn edit(&self, edit: serde_json::Value) -> Result<(SavedView, FrameDesc), String> {
        let serde_json::Value::Object(edit) = edit else {
            return Err("expected a JSON object of view fields".into());
        };
        let mut view = lock(&self.view);
        let mut value = serde_json::to_value(&*view).map_err(|e| e.to_string())?;
        for (k, v) in edit {
            if k == "input" {
                return Err("the input is fixed when the viewer starts".into());
            }
            value[k] = v;
        }
        let next: SavedView = serde_json::from_value(value).map_err(|e| e.to_string())?;
        let frame = next.apply(&self.base)?;
        *view = next.clone();
        Ok((next, frame))
    }

    /// The saved-scene script of the current view.
    pub(crate) fn script(&self) -> String {
        let what = match &self.input.path {
            None => "the embedded demo".to_owned(),
            Some(p) => format!("{}, frame {}", p.display(), self.input.frame),
        };
        lock(&self.view).to_script(&format!(
            "A view saved by `brewster view` of {what}.\n\
             `brewster render THIS.rhai` writes the picture the viewer showed."
        ))
    }

    /// The world point under pixel (x, y) of the last full frame, if a surface or
    /// opaque tissue is there.
    pub(crate) fn pick(&self, x: f32, y: f32) -> Option<Vec3> {
        let shown = lock(&self.shown);
        let s = shown.as_ref()?;
        let (px, py) = (x.floor(), y.floor());
        if px < 0.0 || py < 0.0 || px >= s.view.width as f32 || py >= s.view.height as f32 {
            return None;
        }
        let d = s.depth[(py as u32 * s.view.width + px as u32) as usize];
        d.is_finite().then(|| s.view.ray(px + 0.5, py + 0.5).at(d))
    }

    /// The volume's histogram (256 bins), computed on first use.
    pub(crate) fn histogram(&self) -> Result<Histogram, String> {
        self.histogram
            .get_or_init(|| {
                let Some(layer) = &self.base.scene.volume else {
                    return Err("the scene has no volume".into());
                };
                histogram(layer.source.as_ref()).map_err(|e| e.to_string())
            })
            .clone()
    }

    /// `/api/status`.
    pub(crate) fn status(&self) -> serde_json::Value {
        let c = &self.counters;
        let last = *lock(&self.last);
        let get = |a: &AtomicU64| a.load(Ordering::Relaxed);
        serde_json::json!({
            "mode": self.mode,
            "input": self.input.path,
            "uptime_s": self.started.elapsed().as_secs_f64(),
            "requests": get(&c.requests),
            "rendered": get(&c.rendered),
            "cancelled": get(&c.cancelled),
            "superseded": get(&c.superseded),
            "failed": get(&c.failed),
            "rendering": get(&c.rendering),
            "max_rendering": get(&c.max_rendering),
            "last": last.map(|(w, h, s, q)| serde_json::json!({
                "width": w, "height": h, "seconds": s, "quality": q,
            })),
            "animation": *lock(&self.animation),
            "kernels": brewster_render::isa::name(),
        })
    }

    /// The six anatomical views of the scene's data, for the page's keys.
    pub(crate) fn anatomical_views(&self) -> serde_json::Value {
        let scene = &self.base.scene;
        let bounds = match &scene.volume {
            Some(v) => v.source.info().world_bounds(),
            None => scene
                .objects
                .iter()
                .map(|o| o.object.bounds())
                .filter(|b| b.size().is_finite())
                .fold(None, |a: Option<brewster_math::Aabb>, b| {
                    Some(a.map_or(b, |a| a.union(&b)))
                })
                .unwrap_or(brewster_math::Aabb::new(
                    Vec3::splat(-100.0),
                    Vec3::splat(100.0),
                )),
        };
        let fov = lock(&self.view).camera.fov;
        let mut out = serde_json::Map::new();
        for side in brewster_scene::AnatomicalView::NAMES {
            if let Ok(v) = side.parse::<brewster_scene::AnatomicalView>() {
                let c = v.camera(&bounds, scene.world, fov);
                out.insert(
                    (*side).to_owned(),
                    serde_json::to_value(brewster_script::ViewCamera::of(&c)).unwrap_or_default(),
                );
            }
        }
        serde_json::Value::Object(out)
    }

    /// What the page needs besides the view: the scene's materials and the presets.
    pub(crate) fn scene_info(&self) -> serde_json::Value {
        // The materials of the view as edited so far, none hidden (a transfer function
        // set in the viewer brings its own).
        let mut unhidden = lock(&self.view).clone();
        unhidden.materials.clear();
        let current = unhidden
            .apply(&self.base)
            .unwrap_or_else(|_| self.base.clone());
        let s = &current.scene;
        // Materials something shows: a visible object, a visible cut's surface, the
        // volume's classes (not the invisible material of a cut).
        let on_objects = |id| {
            s.objects.iter().any(|o| {
                o.material == id
                    && matches!(
                        o.role,
                        brewster_scene::Role::Visible
                            | brewster_scene::Role::Cutting { visible: true, .. }
                    )
            })
        };
        let in_volume: Vec<_> = s
            .volume
            .as_ref()
            .map(|v| v.classification.materials().collect())
            .unwrap_or_default();
        let materials: Vec<_> = s
            .materials
            .iter()
            .enumerate()
            .skip(1)
            .filter(|(id, _)| {
                let id = *id as brewster_scene::MaterialId;
                on_objects(id) || in_volume.contains(&id)
            })
            .map(|(id, m)| {
                // A transfer function's material: its opacity is a factor (1: as is).
                let tf = s.volume.as_ref().is_some_and(|v| {
                    v.classification.transfer_function().is_some()
                        && in_volume.contains(&(id as brewster_scene::MaterialId))
                });
                serde_json::json!({
                    "name": m.name,
                    "opacity": if tf { 1.0 } else { m.opacity },
                    "factor": tf,
                })
            })
            .collect();
        let transfer = self
            .base
            .scene
            .volume
            .as_ref()
            .and_then(|v| v.classification.transfer_function().cloned());
        serde_json::json!({
            "materials": materials,
            "volume": s.volume.as_ref().map(|v| {
                let b = v.source.info().world_bounds();
                serde_json::json!({"min": b.min, "max": b.max})
            }),
            "transfer": transfer,
            "presets": brewster_scene::Preset::NAMES,
            "blends": brewster_scene::Blend::NAMES,
            "mode": self.mode,
        })
    }

    /// The transfer function of `preset` for the scene's volume.
    pub(crate) fn preset(&self, name: &str) -> Result<brewster_scene::Transfer, String> {
        let preset = name.parse::<brewster_scene::Preset>()?;
        let layer = self
            .base
            .scene
            .volume
            .as_ref()
            .ok_or("the scene has no volume")?;
        let mut db = brewster_scene::MaterialDb::default();
        let c = brewster_scene::classify_by_preset(layer.source.as_ref(), preset, &mut db)
            .map_err(|e| e.to_string())?;
        c.transfer_function()
            .cloned()
            .ok_or_else(|| format!("preset {name} makes no transfer function"))
    }

    /// Start "Render animation": `frames` frames — a turntable about the view's look-at
    /// point, or along `path`, the cameras given (at least two), linearly between them —
    /// rendered by a `brewster render` (or `cluster`) process into `--out-dir`.
    pub(crate) fn animate(
        self: &Arc<Self>,
        frames: usize,
        path: Option<Vec<brewster_script::ViewCamera>>,
    ) -> Result<Animation, String> {
        if !(1..=3600).contains(&frames) {
            return Err(format!("frames {frames}: 1 to 3600"));
        }
        if let Some(p) = &path {
            if p.len() < 2 {
                return Err(format!("path: {} camera(s); give at least two", p.len()));
            }
            if p.iter()
                .any(|c| c.height.is_some() != p[0].height.is_some())
            {
                return Err("path: every camera perspective, or every one orthographic".into());
            }
        }
        let mut anim = lock(&self.animation);
        if anim.running {
            return Err("an animation is already rendering".into());
        }
        let view = lock(&self.view).clone();
        let dir = std::path::absolute(&self.args.out_dir).map_err(|e| e.to_string())?;
        std::fs::create_dir_all(&dir)
            .map_err(|e| format!("{}: cannot create it: {e}", dir.display()))?;
        let mut text = String::new();
        let c = view.camera;
        let axis = c.up.normalize_or_zero();
        for i in 0..frames {
            let mut v = view.clone();
            v.name = format!("turn_{i:04}");
            match &path {
                None => {
                    let a = std::f32::consts::TAU * i as f32 / frames as f32;
                    let turn = brewster_math::Mat3::from_axis_angle(axis, a);
                    v.camera.from = c.at + turn * (c.from - c.at);
                }
                Some(p) => {
                    // Evenly over the keys, the first and the last included.
                    let t = if frames > 1 {
                        i as f32 * (p.len() - 1) as f32 / (frames - 1) as f32
                    } else {
                        0.0
                    };
                    let k = (t.floor() as usize).min(p.len() - 2);
                    let f = t - k as f32;
                    let (a, b) = (&p[k], &p[k + 1]);
                    v.camera = brewster_script::ViewCamera {
                        from: a.from.lerp(b.from, f),
                        at: a.at.lerp(b.at, f),
                        up: a.up.lerp(b.up, f).normalize_or(a.up),
                        fov: a.fov + (b.fov - a.fov) * f,
                        roll: a.roll + (b.roll - a.roll) * f,
                        height: a.height.zip(b.height).map(|(x, y)| x + (y - x) * f),
                    };
                }
            }
            v.apply(&self.base).map_err(|e| format!("frame {i}: {e}"))?;
            let note = match (i, &path) {
                (0, None) => "A turntable saved by `brewster view`.",
                (0, Some(_)) => "A camera path saved by `brewster view`.",
                _ => "",
            };
            text.push_str(&v.to_script(note));
        }
        let script = dir.join("turntable.rhai");
        brewster_output::write_atomic(&script, text.as_bytes()).map_err(|e| e.to_string())?;
        for i in 0..frames {
            let _ = std::fs::remove_file(dir.join(format!("turn_{i:04}.png")));
        }
        let exe = std::env::current_exe().map_err(|e| e.to_string())?;
        let mut cmd = std::process::Command::new(exe);
        if self.args.slaves > 0 {
            cmd.arg("cluster")
                .arg("--slaves")
                .arg(self.args.slaves.to_string())
                .arg("--slave-threads")
                .arg(self.args.slave_threads.to_string());
        } else {
            cmd.arg("render")
                .arg("--threads")
                .arg(self.args.threads.to_string());
        }
        cmd.arg("--out-dir")
            .arg(&dir)
            .arg(&script)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped());
        let child = cmd
            .spawn()
            .map_err(|e| format!("cannot start the render: {e}"))?;
        *anim = Animation {
            running: true,
            frames,
            done: 0,
            dir: Some(dir.clone()),
            error: None,
            seconds: 0.0,
        };
        let me = self.clone();
        std::thread::spawn(move || me.watch_animation(child, dir, frames));
        Ok(anim.clone())
    }

    /// Follow the animation's process: frames written so far, then its end.
    fn watch_animation(&self, mut child: std::process::Child, dir: PathBuf, frames: usize) {
        let start = Instant::now();
        let count = || {
            (0..frames)
                .filter(|i| dir.join(format!("turn_{i:04}.png")).exists())
                .count()
        };
        let status = loop {
            match child.try_wait() {
                Ok(Some(s)) => break Ok(s),
                Ok(None) => {}
                Err(e) => break Err(e.to_string()),
            }
            {
                let mut a = lock(&self.animation);
                a.done = count();
                a.seconds = start.elapsed().as_secs_f64();
            }
            // Polling a child process and its files for the progress bar.
            std::thread::sleep(std::time::Duration::from_millis(200));
        };
        let mut err = String::new();
        if let Some(mut e) = child.stderr.take() {
            use std::io::Read;
            let _ = e.read_to_string(&mut err);
        }
        let mut a = lock(&self.animation);
        a.running = false;
        a.done = count();
        a.seconds = start.elapsed().as_secs_f64();
        a.error = match status {
            Ok(s) if s.success() => None,
            Ok(s) => Some(format!("the render ended with {s}: {}", err.trim())),
            Err(e) => Some(e),
        };
    }
}

/// True when `e` is a frame abandoned for a newer one.
fn is_cancelled(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        matches!(
            c.downcast_ref::<brewster_render::RenderError>(),
            Some(brewster_render::RenderError::Cancelled)
        )
    })
}

/// `brewster render`'s options with nothing given: what a saved view is rendered with.
fn default_render_args() -> Result<RenderArgs> {
    let cli = Cli::try_parse_from(["brewster", "render"])?;
    match cli.command {
        Command::Render(a) => Ok(a),
        _ => bail!("internal error: not a render command"),
    }
}

/// 256 bins of the values of `source` between its smallest and largest.
fn histogram(source: &dyn SliceSource) -> Result<Histogram, brewster_volume::VolumeError> {
    let info = source.info();
    let mut slice = Vec::with_capacity(info.slice_len());
    let (mut lo, mut hi) = (f32::INFINITY, f32::NEG_INFINITY);
    for k in 0..info.dims[2] {
        slice.clear();
        source.read_slice(k, &mut slice)?;
        for &v in slice.iter().filter(|v| v.is_finite()) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
    }
    let mut counts = vec![0u64; 256];
    if lo > hi {
        return Ok(Histogram {
            min: 0.0,
            max: 0.0,
            counts,
        });
    }
    let scale = if hi > lo { 256.0 / (hi - lo) } else { 0.0 };
    for k in 0..info.dims[2] {
        slice.clear();
        source.read_slice(k, &mut slice)?;
        for &v in slice.iter().filter(|v| v.is_finite()) {
            counts[(((v - lo) * scale) as usize).min(255)] += 1;
        }
    }
    Ok(Histogram {
        min: lo,
        max: hi,
        counts,
    })
}
