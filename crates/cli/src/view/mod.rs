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

mod animation;
mod http;
mod info;
mod worker;

pub(crate) use animation::Animation;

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
    /// From a newer request's arrival to the cancelled frame's end, microseconds: the
    /// last and the longest.
    cancel_us_last: AtomicU64,
    cancel_us_max: AtomicU64,
    superseded: AtomicU64,
    failed: AtomicU64,
    rendering: AtomicU64,
    max_rendering: AtomicU64,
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
    histogram: OnceLock<Result<brewster_scene::ValueHistogram, String>>,
    animation: Mutex<Animation>,
    /// "local" or "farm (N slaves)".
    mode: String,
    /// Set when the server has stopped: the worker ends.
    stop: AtomicBool,
    /// When the cancellation flag was last set.
    cancelled_at: Mutex<Option<Instant>>,
    /// The farm's report after the last frame (`--slaves`, `--listen-farm`).
    farm_report: Mutex<Option<serde_json::Value>>,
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
        cancelled_at: Mutex::new(None),
        farm_report: Mutex::new(None),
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
}
