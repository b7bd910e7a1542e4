//! The viewer's page and HTTP API (axum on a small runtime of its own; rendering is on
//! the worker thread). Documented in `docs/viewer.md`.

use super::{lock, Quality, Refused, Viewer};
use anyhow::{Context, Result};
use axum::body::Bytes;
use axum::extract::State;
use axum::http::{header, StatusCode};
use axum::response::{Html, IntoResponse, Response};
use axum::routing::{get, post};
use axum::Router;
use brewster_script::ViewCamera;
use serde::Deserialize;
use serde_json::json;
use std::sync::Arc;

/// The page: plain HTML, CSS and JavaScript, built in (no build step, works offline).
const PAGE: &str = include_str!("page.html");

/// `POST /api/render`'s body.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RenderRequest {
    camera: CameraRequest,
    width: u32,
    height: u32,
    #[serde(default)]
    quality: Option<Quality>,
    /// A preview's size divisor (2 to 8).
    #[serde(default)]
    scale: Option<u32>,
    /// The client's request counter: a request older than one the same client has
    /// already sent is refused.
    #[serde(default)]
    seq: Option<u64>,
    /// Who counts `seq` (the page: a random name per load).
    #[serde(default)]
    client: Option<String>,
}

/// A camera as `camera()` takes it.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraRequest {
    from: [f32; 3],
    at: [f32; 3],
    up: [f32; 3],
    #[serde(default = "default_fov")]
    fov: f32,
    #[serde(default)]
    roll: f32,
    #[serde(default)]
    projection: Option<String>,
    #[serde(default)]
    height: Option<f32>,
}

fn default_fov() -> f32 {
    30.0
}

impl CameraRequest {
    fn camera(&self) -> Result<ViewCamera, String> {
        let height = match (self.projection.as_deref(), self.height) {
            (None | Some("perspective"), None) => None,
            (Some("orthographic"), Some(h)) => Some(h),
            (Some("orthographic"), None) => {
                return Err(
                    "an orthographic camera needs 'height', the world height of the view".into(),
                )
            }
            (None | Some("perspective"), Some(_)) => {
                return Err("'height' is for projection \"orthographic\"".into())
            }
            (Some(p), _) => {
                return Err(format!(
                    "unknown projection {p:?} (known: perspective, orthographic)"
                ))
            }
        };
        let v = |a: [f32; 3]| brewster_math::Vec3::from_array(a);
        Ok(ViewCamera {
            from: v(self.from),
            at: v(self.at),
            up: v(self.up),
            fov: self.fov,
            roll: self.roll,
            height,
        })
    }
}

/// A 400 with the cause.
fn bad(what: &str, e: impl std::fmt::Display) -> Response {
    (StatusCode::BAD_REQUEST, format!("{what}: {e}\n")).into_response()
}

fn json_response(v: serde_json::Value) -> Response {
    (
        [
            (header::CONTENT_TYPE, "application/json"),
            (header::CACHE_CONTROL, "no-store"),
        ],
        v.to_string(),
    )
        .into_response()
}

/// Serve the page and the API on `--listen` until the process is interrupted: HTTPS
/// with `tls`, and with a token every request presents it.
pub(super) fn serve(viewer: Arc<Viewer>, tls: Option<tokio_rustls::TlsAcceptor>) -> Result<()> {
    let rt = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .thread_name("brewster-view-http")
        .enable_all()
        .build()
        .context("cannot start the viewer's server")?;
    let addr = viewer.args.listen;
    rt.block_on(async move {
        let listener = tokio::net::TcpListener::bind(addr)
            .await
            .with_context(|| format!("cannot serve the viewer on {addr}"))?;
        let bound = listener.local_addr()?;
        // The address on stdout, for people and for scripts that listen on port 0.
        let scheme = if tls.is_some() { "https" } else { "http" };
        println!("brewster view: {scheme}://{bound}/");
        if viewer.token.is_some() {
            eprintln!(
                "brewster view: open {scheme}://{bound}/?token=TOKEN once (TOKEN: the --token-file's text); scripts send Authorization: Bearer TOKEN"
            );
        }
        use std::io::Write;
        let _ = std::io::stdout().flush();
        let app = Router::new()
            .route("/", get(|| async { Html(PAGE) }))
            .route("/api/render", post(render))
            .route("/api/scene", get(scene))
            .route("/api/view", get(get_view).post(post_view))
            .route("/api/transfer", post(transfer))
            .route("/api/histogram", get(histogram))
            .route("/api/status", get(status))
            .route("/api/pick", post(pick))
            .route("/api/views", get(views))
            .route("/api/animation", post(animation))
            .layer(axum::middleware::from_fn_with_state(viewer.clone(), authorise))
            .with_state(viewer);
        match tls {
            None => axum::serve(listener, app)
                .with_graceful_shutdown(interrupted())
                .await
                .context("the viewer's server stopped"),
            Some(acceptor) => serve_tls(listener, acceptor, app).await,
        }
    })
}

/// HTTPS: each connection's TLS handshake, then HTTP/1.1 on it, until interrupted.
/// (axum serves plain TCP only; hyper serves any stream.)
async fn serve_tls(
    listener: tokio::net::TcpListener,
    acceptor: tokio_rustls::TlsAcceptor,
    app: Router,
) -> Result<()> {
    let stop = interrupted();
    tokio::pin!(stop);
    let mut backoff = std::time::Duration::from_millis(10);
    loop {
        let (stream, peer) = tokio::select! {
            _ = &mut stop => return Ok(()),
            r = listener.accept() => match r {
                Ok(x) => { backoff = std::time::Duration::from_millis(10); x }
                Err(e) => {
                    // Out of descriptors, say: wait a little longer each time.
                    tracing::warn!("accept: {e}");
                    tokio::time::sleep(backoff).await;
                    backoff = (backoff * 2).min(std::time::Duration::from_secs(1));
                    continue;
                }
            },
        };
        let acceptor = acceptor.clone();
        let app = app.clone();
        tokio::spawn(async move {
            let tls = match tokio::time::timeout(
                std::time::Duration::from_secs(10),
                acceptor.accept(stream),
            )
            .await
            {
                Ok(Ok(t)) => t,
                Ok(Err(e)) => {
                    tracing::info!(%peer, "TLS handshake failed: {e}");
                    return;
                }
                Err(_) => return,
            };
            let service = hyper_util::service::TowerToHyperService::new(app);
            if let Err(e) = hyper::server::conn::http1::Builder::new()
                .serve_connection(hyper_util::rt::TokioIo::new(tls), service)
                .await
            {
                tracing::debug!(%peer, "connection: {e}");
            }
        });
    }
}

/// With a token: every request presents it — `Authorization: Bearer TOKEN`, or the
/// cookie `/?token=TOKEN` sets (then a redirect drops it from the address bar).
async fn authorise(
    State(v): State<Arc<Viewer>>,
    req: axum::extract::Request,
    next: axum::middleware::Next,
) -> Response {
    let Some(want) = &v.token else {
        return next.run(req).await;
    };
    use sha2::Digest;
    // Digests compared: how long the comparison takes says nothing of the token.
    let ok = |t: &str| sha2::Sha256::digest(t.as_bytes()).as_slice() == want.as_slice();
    let query = req.uri().query().unwrap_or_default();
    if let Some(t) = query.split('&').find_map(|kv| kv.strip_prefix("token=")) {
        if !ok(t) {
            return (StatusCode::UNAUTHORIZED, "wrong token\n").into_response();
        }
        let secure = if v.args.farm.tls_cert.is_some() {
            "; Secure"
        } else {
            ""
        };
        let cookie = format!("brewster_token={t}; Path=/; HttpOnly; SameSite=Strict{secure}");
        return (
            StatusCode::SEE_OTHER,
            [
                (header::SET_COOKIE, cookie),
                (header::LOCATION, req.uri().path().to_owned()),
            ],
        )
            .into_response();
    }
    let h = req.headers();
    let bearer = h
        .get(header::AUTHORIZATION)
        .and_then(|a| a.to_str().ok())
        .and_then(|a| a.strip_prefix("Bearer "));
    let cookie = h
        .get_all(header::COOKIE)
        .iter()
        .filter_map(|c| c.to_str().ok())
        .flat_map(|c| c.split(';'))
        .find_map(|c| c.trim().strip_prefix("brewster_token="));
    if bearer.or(cookie).is_some_and(ok) {
        next.run(req).await
    } else {
        (
            StatusCode::UNAUTHORIZED,
            "this viewer needs its token: open /?token=TOKEN, or send Authorization: Bearer TOKEN\n",
        )
            .into_response()
    }
}

/// Ctrl-C or SIGTERM.
async fn interrupted() {
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    tokio::select! {
        _ = tokio::signal::ctrl_c() => {}
        _ = term => {}
    }
    eprintln!("brewster view: stopping");
}

async fn render(State(v): State<Arc<Viewer>>, body: Bytes) -> Response {
    let req: RenderRequest = match serde_json::from_slice(&body) {
        Ok(r) => r,
        Err(e) => return bad("render request", e),
    };
    let camera = match req.camera.camera() {
        Ok(c) => c,
        Err(e) => return bad("render request: camera", e),
    };
    let edit = json!({
        "camera": camera,
        "width": req.width,
        "height": req.height,
    });
    let frame = match v.edit(edit) {
        Ok((_, frame)) => frame,
        Err(e) => return bad("render request", e),
    };
    let quality = req.quality.unwrap_or(Quality::Full);
    let scale = req.scale.unwrap_or(2);
    if !(2..=8).contains(&scale) || (req.scale.is_some() && quality != Quality::Preview) {
        return bad(
            "render request",
            format!("scale {scale}: a preview's, 2 to 8"),
        );
    }
    let order = req.seq.map(|s| (req.client.unwrap_or_default(), s));
    match v.request(order, frame, quality, scale).await {
        Ok(r) => (
            [
                (header::CONTENT_TYPE, "image/png".to_owned()),
                (header::CACHE_CONTROL, "no-store".to_owned()),
                (
                    header::HeaderName::from_static("x-frame-seconds"),
                    format!("{:.4}", r.seconds),
                ),
                (
                    header::HeaderName::from_static("x-render-seconds"),
                    format!("{:.4}", r.render_seconds),
                ),
                (
                    header::HeaderName::from_static("x-frame-size"),
                    format!("{}x{}", r.width, r.height),
                ),
            ],
            r.png,
        )
            .into_response(),
        Err(Refused::Superseded) => (
            StatusCode::CONFLICT,
            "superseded: a newer request took this one's place\n",
        )
            .into_response(),
        Err(Refused::Failed(e)) => {
            (StatusCode::INTERNAL_SERVER_ERROR, format!("{e}\n")).into_response()
        }
    }
}

async fn scene(State(v): State<Arc<Viewer>>) -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/plain; charset=utf-8"),
            (
                header::CONTENT_DISPOSITION,
                "attachment; filename=\"view.rhai\"",
            ),
            (header::CACHE_CONTROL, "no-store"),
        ],
        v.script(),
    )
        .into_response()
}

async fn get_view(State(v): State<Arc<Viewer>>) -> Response {
    let view = lock(&v.view).clone();
    json_response(json!({ "view": view, "scene": v.scene_info() }))
}

async fn post_view(State(v): State<Arc<Viewer>>, body: Bytes) -> Response {
    let edit: serde_json::Value = match serde_json::from_slice(&body) {
        Ok(e) => e,
        Err(e) => return bad("view", e),
    };
    match v.edit(edit) {
        Ok((view, _)) => json_response(json!({ "view": view })),
        Err(e) => bad("view", e),
    }
}

/// `{"preset": NAME}`, a transfer function (`{"opacity": [[v, a], …], "color": [[v,
/// [r, g, b]], …], "unit_distance": d}`), or `null` for the scene's own.
async fn transfer(State(v): State<Arc<Viewer>>, body: Bytes) -> Response {
    let body: serde_json::Value = match serde_json::from_slice(&body) {
        Ok(b) => b,
        Err(e) => return bad("transfer", e),
    };
    let tf = match body.get("preset").and_then(|p| p.as_str()) {
        Some(name) => {
            let name = name.to_owned();
            let w = v.clone();
            match tokio::task::spawn_blocking(move || w.preset(&name)).await {
                Ok(Ok(tf)) => serde_json::to_value(tf).unwrap_or_default(),
                Ok(Err(e)) => return bad("transfer", e),
                Err(e) => return bad("transfer", e),
            }
        }
        None => body,
    };
    match v.edit(json!({ "transfer": tf })) {
        Ok((view, _)) => json_response(json!({ "transfer": view.transfer })),
        Err(e) => bad("transfer", e),
    }
}

async fn histogram(State(v): State<Arc<Viewer>>) -> Response {
    let w = v.clone();
    match tokio::task::spawn_blocking(move || w.histogram()).await {
        Ok(Ok(h)) => json_response(serde_json::to_value(h).unwrap_or_default()),
        Ok(Err(e)) => (StatusCode::NOT_FOUND, format!("histogram: {e}\n")).into_response(),
        Err(e) => (
            StatusCode::INTERNAL_SERVER_ERROR,
            format!("histogram: {e}\n"),
        )
            .into_response(),
    }
}

async fn status(State(v): State<Arc<Viewer>>) -> Response {
    json_response(v.status())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PickRequest {
    x: f32,
    y: f32,
}

async fn pick(State(v): State<Arc<Viewer>>, body: Bytes) -> Response {
    match serde_json::from_slice::<PickRequest>(&body) {
        Ok(p) => json_response(json!({ "point": v.pick(p.x, p.y) })),
        Err(e) => bad("pick", e),
    }
}

async fn views(State(v): State<Arc<Viewer>>) -> Response {
    json_response(v.anatomical_views())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct AnimationRequest {
    frames: usize,
    /// Key cameras of a path (a turntable without).
    #[serde(default)]
    path: Option<Vec<CameraRequest>>,
}

async fn animation(State(v): State<Arc<Viewer>>, body: Bytes) -> Response {
    match serde_json::from_slice::<AnimationRequest>(&body) {
        Ok(a) => match a
            .path
            .map(|p| {
                p.iter()
                    .map(CameraRequest::camera)
                    .collect::<Result<Vec<_>, _>>()
            })
            .transpose()
            .map_err(|e| format!("path: {e}"))
            .and_then(|path| v.animate(a.frames, path))
        {
            Ok(anim) => json_response(serde_json::to_value(anim).unwrap_or_default()),
            Err(e) => bad("animation", e),
        },
        Err(e) => bad("animation", e),
    }
}
