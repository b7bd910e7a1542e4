//! The preview window (paper §3.1: "a preview window can be opened, if desired, to
//! monitor the progress of visualization"), as a page in the browser, because a farm's
//! master often runs on a headless host.
//!
//! [`Preview::start`] serves, from its own thread and runtime:
//! - `/` — one page of plain HTML, CSS and JavaScript built into the binary (works
//!   offline): the current frame as its regions arrive, the slaves' region outlines, the
//!   frame counter and ETA, a table of slaves;
//! - `/events` — server-sent events: the status after every change, pushed;
//! - `/api/status` — the same status as JSON, for scripts;
//! - `/frame.png` — the current picture.
//!
//! The renderer only copies pixels into a buffer under a short lock and bumps a version
//! in a `watch` channel; encoding PNGs and JSON happens on the server's thread when a
//! browser asks, and a browser that is slow (or gone) only ever sees the latest version:
//! updates are coalesced, never queued.

#![forbid(unsafe_code)]

use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde::Serialize;
use std::convert::Infallible;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex};
use std::time::Instant;
use tokio::sync::watch;

/// The address `--preview` uses when none is given.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Why the preview cannot start.
#[derive(Debug, thiserror::Error)]
pub enum PreviewError {
    /// The address is off loopback: the page shows patients' scans.
    #[error("preview address {0}: the page shows the scan unencrypted; bind it to loopback (127.0.0.1) and reach it through an SSH tunnel")]
    NotLoopback(SocketAddr),
    /// Binding failed.
    #[error("cannot serve the preview on {addr}: {source}")]
    Bind {
        /// The address.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The server thread could not start.
    #[error("cannot start the preview server: {0}")]
    Start(String),
}

/// A rectangle of pixels `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Rect {
    /// First column.
    pub x0: u32,
    /// First row.
    pub y0: u32,
    /// One past the last column.
    pub x1: u32,
    /// One past the last row.
    pub y1: u32,
}

/// One slave as the page shows it.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct SlaveView {
    /// Slave id.
    pub id: u32,
    /// Its host name.
    pub host: String,
    /// `calibrating`, `rendering`, `idle`, `lost` or `excluded`.
    pub state: String,
    /// The region it renders now (or last rendered) of the current frame.
    pub region: Option<Rect>,
    /// Measured throughput, work units per second.
    pub throughput: f64,
    /// Share of the elapsed time it spent on jobs.
    pub busy_share: f64,
    /// Bytes the master sent it.
    pub bytes_received: u64,
    /// Regions it rendered whose result was used.
    pub tiles: u64,
}

/// What the page and `/api/status` show.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Status {
    /// Bumped on every change.
    pub version: u64,
    /// `render` (one process) or `farm`.
    pub mode: String,
    /// `starting`, `calibrating`, `rendering` or `finished`.
    pub phase: String,
    /// Name of the frame being rendered (or the last one).
    pub frame: String,
    /// Frames written.
    pub frames_done: u64,
    /// Frames to render in all.
    pub frames_total: u64,
    /// Seconds since the preview started.
    pub elapsed_s: f64,
    /// Estimated seconds left, from the measured frame rate.
    pub eta_s: Option<f64>,
    /// Size of the current picture.
    pub width: u32,
    /// Size of the current picture.
    pub height: u32,
    /// Regions of the current frame already in the picture.
    pub regions_done: Vec<Rect>,
    /// The farm's slaves (empty for a stand-alone render).
    pub slaves: Vec<SlaveView>,
}

/// The picture being built.
#[derive(Default)]
struct Picture {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
    /// The PNG of `version`, encoded on a browser's request.
    png: Option<(u64, Arc<Vec<u8>>)>,
}

struct Inner {
    status: Status,
    picture: Picture,
}

struct Shared {
    inner: Mutex<Inner>,
    tx: watch::Sender<u64>,
    start: Instant,
}

/// A running preview server (stops with the process).
pub struct Preview {
    shared: Arc<Shared>,
    addr: SocketAddr,
}

impl Preview {
    /// Serve the preview on `addr` (loopback only); returns once the socket listens.
    pub fn start(addr: SocketAddr, mode: &str) -> Result<Preview, PreviewError> {
        let _s = tracing::info_span!("open_window").entered();
        if !addr.ip().is_loopback() {
            return Err(PreviewError::NotLoopback(addr));
        }
        let (tx, _) = watch::channel(0u64);
        let shared = Arc::new(Shared {
            inner: Mutex::new(Inner {
                status: Status {
                    mode: mode.to_owned(),
                    phase: "starting".into(),
                    ..Status::default()
                },
                picture: Picture::default(),
            }),
            tx,
            start: Instant::now(),
        });
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let s = shared.clone();
        std::thread::Builder::new()
            .name("brewster-preview".into())
            .spawn(move || {
                let rt = match tokio::runtime::Builder::new_current_thread()
                    .enable_all()
                    .build()
                {
                    Ok(rt) => rt,
                    Err(e) => {
                        let _ = ready_tx.send(Err(PreviewError::Start(e.to_string())));
                        return;
                    }
                };
                rt.block_on(async move {
                    let listener = match tokio::net::TcpListener::bind(addr).await {
                        Ok(l) => l,
                        Err(source) => {
                            let _ = ready_tx.send(Err(PreviewError::Bind { addr, source }));
                            return;
                        }
                    };
                    let local = listener.local_addr().unwrap_or(addr);
                    let _ = ready_tx.send(Ok(local));
                    if let Err(e) = axum::serve(listener, router(s)).await {
                        tracing::warn!(error = %e, "preview server stopped");
                    }
                });
            })
            .map_err(|e| PreviewError::Start(e.to_string()))?;
        let addr = ready_rx
            .recv()
            .map_err(|_| PreviewError::Start("the server thread ended".into()))??;
        tracing::info!(url = %format!("http://{addr}/"), "preview");
        Ok(Preview { shared, addr })
    }

    /// Where the page is served.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Change the status (and the version), then wake every watching page.
    pub fn update(&self, f: impl FnOnce(&mut Status)) {
        let v = {
            let Ok(mut g) = self.shared.inner.lock() else {
                return;
            };
            f(&mut g.status);
            let st = &mut g.status;
            st.elapsed_s = self.shared.start.elapsed().as_secs_f64();
            st.eta_s = (st.frames_done > 0 && st.frames_total >= st.frames_done).then(|| {
                st.elapsed_s / st.frames_done as f64 * (st.frames_total - st.frames_done) as f64
            });
            st.version += 1;
            st.version
        };
        self.shared.tx.send_replace(v);
    }

    /// A new frame starts: an empty picture of its size.
    pub fn begin_frame(&self, name: &str, total: u64, width: u32, height: u32) {
        if let Ok(mut g) = self.shared.inner.lock() {
            let p = &mut g.picture;
            if (p.width, p.height) != (width, height) {
                *p = Picture {
                    width,
                    height,
                    rgb: vec![0; (width * height * 3) as usize],
                    png: None,
                };
            }
        }
        self.update(|s| {
            s.frame = name.to_owned();
            s.frames_total = total;
            s.phase = "rendering".into();
            s.width = width;
            s.height = height;
            s.regions_done.clear();
        });
    }

    /// Pixels of region `r` arrived (display-encoded RGB, row by row).
    pub fn paste(&self, r: Rect, rgb: &[u8]) {
        {
            let Ok(mut g) = self.shared.inner.lock() else {
                return;
            };
            let p = &mut g.picture;
            let w = r.x1.saturating_sub(r.x0) as usize;
            if r.x1 > p.width || r.y1 > p.height || rgb.len() != w * 3 * (r.y1 - r.y0) as usize {
                return;
            }
            for (row, y) in (r.y0..r.y1).enumerate() {
                let dst = (y as usize * p.width as usize + r.x0 as usize) * 3;
                p.rgb[dst..dst + w * 3].copy_from_slice(&rgb[row * w * 3..(row + 1) * w * 3]);
            }
        }
        self.update(|s| s.regions_done.push(r));
    }

    /// A frame was written.
    pub fn frame_done(&self) {
        self.update(|s| s.frames_done += 1);
    }

    /// Everything is written.
    pub fn finish(&self) {
        self.update(|s| s.phase = "finished".into());
    }

    /// The current status.
    pub fn status(&self) -> Status {
        self.shared
            .inner
            .lock()
            .map(|g| g.status.clone())
            .unwrap_or_default()
    }
}

fn router(s: Arc<Shared>) -> Router {
    Router::new()
        .route("/", get(page))
        .route("/api/status", get(status))
        .route("/events", get(events))
        .route("/frame.png", get(frame))
        .with_state(s)
}

/// The page, with the current status written into it: it is complete when it loads,
/// and events keep it current from then on.
async fn page(State(s): State<Arc<Shared>>) -> Html<String> {
    let json = serde_json::to_string(&snapshot(&s)).unwrap_or_else(|_| "null".into());
    // Inside a <script>: no "</" may close it early.
    let json = json.replace("</", "<\\/");
    Html(include_str!("page.html").replace("/*STATUS*/null", &json))
}

fn snapshot(s: &Shared) -> Status {
    s.inner.lock().map(|g| g.status.clone()).unwrap_or_default()
}

async fn status(State(s): State<Arc<Shared>>) -> Json<Status> {
    Json(snapshot(&s))
}

/// Most status events a page gets per second: a watching browser shares the machine
/// with the renderer, so changes in between are coalesced into the next event.
const EVENTS_PER_SECOND: u64 = 8;

/// Server-sent events: the status now, then after changes, at most
/// [`EVENTS_PER_SECOND`] a second — always the latest, so a slow page skips versions
/// instead of queueing them.
async fn events(
    State(s): State<Arc<Shared>>,
) -> Sse<impl futures_util::Stream<Item = Result<Event, Infallible>>> {
    let mut rx = s.tx.subscribe();
    rx.mark_changed();
    let stream = futures_util::stream::unfold((rx, s, true), |(mut rx, s, first)| async move {
        if !first {
            tokio::time::sleep(std::time::Duration::from_millis(1000 / EVENTS_PER_SECOND)).await;
        }
        rx.changed().await.ok()?;
        let st = snapshot(&s);
        let ev = Event::default()
            .event("status")
            .data(serde_json::to_string(&st).unwrap_or_default());
        Some((Ok(ev), (rx, s, false)))
    });
    Sse::new(stream).keep_alive(KeepAlive::default())
}

/// The current picture as PNG, encoded (once per version) off the render threads.
async fn frame(State(s): State<Arc<Shared>>) -> Response {
    let s2 = s.clone();
    let png = tokio::task::spawn_blocking(move || -> Option<Arc<Vec<u8>>> {
        let mut g = s2.inner.lock().ok()?;
        let v = g.status.version;
        if let Some((pv, png)) = &g.picture.png {
            if *pv == v {
                return Some(png.clone());
            }
        }
        let p = &g.picture;
        if p.width == 0 || p.height == 0 {
            return None;
        }
        let mut out = Vec::new();
        let enc = image::codecs::png::PngEncoder::new_with_quality(
            &mut out,
            image::codecs::png::CompressionType::Fast,
            image::codecs::png::FilterType::Sub,
        );
        image::ImageEncoder::write_image(
            enc,
            &p.rgb,
            p.width,
            p.height,
            image::ExtendedColorType::Rgb8,
        )
        .ok()?;
        let png = Arc::new(out);
        g.picture.png = Some((v, png.clone()));
        Some(png)
    })
    .await
    .ok()
    .flatten();
    match png {
        Some(b) => (
            [
                (header::CONTENT_TYPE, "image/png"),
                (header::CACHE_CONTROL, "no-store"),
            ],
            (*b).clone(),
        )
            .into_response(),
        None => StatusCode::NO_CONTENT.into_response(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_a_public_address_and_counts_frames() {
        let e = Preview::start("0.0.0.0:0".parse().unwrap(), "render");
        assert!(matches!(e, Err(PreviewError::NotLoopback(_))));
        let p = Preview::start("127.0.0.1:0".parse().unwrap(), "render").unwrap();
        assert_ne!(p.addr().port(), 0);
        p.begin_frame("f0", 4, 4, 2);
        p.paste(
            Rect {
                x0: 1,
                y0: 0,
                x1: 3,
                y1: 2,
            },
            &[255; 12],
        );
        p.frame_done();
        let s = p.status();
        assert_eq!(
            (s.frames_done, s.frames_total, s.frame.as_str()),
            (1, 4, "f0")
        );
        assert_eq!(s.regions_done.len(), 1);
        assert!(s.eta_s.is_some());
        // A region that does not fit is ignored, not a panic.
        let v = p.status().version;
        p.paste(
            Rect {
                x0: 3,
                y0: 0,
                x1: 9,
                y1: 2,
            },
            &[0; 36],
        );
        assert_eq!(p.status().version, v);
    }
}
