//! The master (DESIGN §5): accepts and authenticates slaves, and renders fields by
//! cutting them into regions, shipping what each region needs, dispatching, collecting
//! and reassembling. Network I/O runs on a small tokio runtime (one reader and one writer
//! task per slave); the scheduler is a plain loop on the caller's thread that consumes
//! their events, so its decisions are easy to follow and to test.

use crate::partition::{partition, Axis, CostMap, BASE_COST};
use crate::registry::Registry;
use crate::FarmError;
use brewster_math::{Vec3, View};
use brewster_protocol::{
    handshake, tls, Conn, Io, Job, JobOptions, Message, SlaveInfo, TileStats, CHUNK_BYTES,
};
use brewster_render::{
    region_needs, shadow_layouts, shadow_region_needs, shadow_tiles, Frame, FrameStats, Region,
    RegionNeeds, ShadowInputs, ShadowLayout, ShadowMap, ShadowPart, StageState,
};
use brewster_scene::Scene;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap, HashSet};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU32, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};
use tokio::sync::mpsc as tmpsc;

/// How the master listens and schedules.
#[derive(Clone, Debug)]
pub struct MasterConfig {
    /// Address to listen on.
    pub listen: SocketAddr,
    /// Shared secret slaves must prove they hold (empty: none, loopback only).
    pub token: Vec<u8>,
    /// TLS certificate and key (PEM).
    pub tls: Option<(PathBuf, PathBuf)>,
    /// Allow plain TCP off loopback.
    pub insecure: bool,
    /// Slaves to wait for before the first frame.
    pub min_slaves: usize,
    /// A slave silent this long is lost and its work re-issued.
    pub heartbeat_timeout: Duration,
    /// How long to wait for a slave when none is available.
    pub slave_wait: Duration,
    /// Blocking options every slave renders with.
    pub options: JobOptions,
}

impl Default for MasterConfig {
    fn default() -> Self {
        MasterConfig {
            listen: SocketAddr::from(([127, 0, 0, 1], 7878)),
            token: Vec::new(),
            tls: None,
            insecure: false,
            min_slaves: 1,
            heartbeat_timeout: Duration::from_secs(10),
            slave_wait: Duration::from_secs(600),
            options: JobOptions::default(),
        }
    }
}

/// Per-slave figures for `--stats-json`.
#[derive(Clone, Debug, Default, Serialize)]
pub struct SlaveReport {
    /// Slave id.
    pub id: u32,
    /// Its host name.
    pub host: String,
    /// Bytes the master sent it (voxels, shapes, jobs).
    pub bytes_received: u64,
    /// Of which voxel data.
    pub volume_bytes: u64,
    /// Regions it rendered whose result was used.
    pub tiles: u64,
    /// Seconds it spent on jobs (as it measured them).
    pub busy_s: f64,
    /// Jobs it failed or sent invalid results for.
    pub failures: u64,
    /// Whether it is still connected.
    pub connected: bool,
    /// Distinct (volume, slice) pairs it was sent, and how many slice sends in all.
    pub distinct_slices: u64,
    /// Slice sends in all (a slice sent again after eviction counts again).
    pub slice_sends: u64,
    /// Shadow-map tiles it was sent, and their bytes.
    pub shadow_tiles: u64,
    /// Bytes of those tiles.
    pub shadow_bytes: u64,
}

/// One distributed Shadow_Calculation: a light's map split among the slaves.
#[derive(Clone, Debug, Serialize)]
pub struct ShadowReport {
    /// Map name (`shadow_map_<light>`).
    pub name: String,
    /// Texels per side.
    pub resolution: u32,
    /// (slave id, texel region) pairs.
    pub regions: Vec<(u32, Region)>,
    /// Seconds from dispatch to the assembled map.
    pub wall_s: f64,
    /// Bytes of the assembled map (compressed texels).
    pub bytes: u64,
}

/// The region each slave got for one field.
#[derive(Clone, Debug, Serialize)]
pub struct FieldReport {
    /// Field name.
    pub name: String,
    /// Whether this was a calibration render.
    pub calibration: bool,
    /// (slave id, region) pairs.
    pub regions: Vec<(u32, Region)>,
    /// Seconds from dispatch to the last result.
    pub wall_s: f64,
    /// Voxel bytes shipped for this field.
    pub volume_bytes: u64,
    /// Work units of the field (its cost map's total).
    pub units: f64,
    /// Total work ÷ the summed throughput the slaves showed on this field: the frame
    /// time of a perfect split (a field's share of it when several are rendered at once).
    pub ideal_s: f64,
}

/// Everything `--stats-json` reports about the farm.
#[derive(Clone, Debug, Default, Serialize)]
pub struct FarmReport {
    /// Per slave.
    pub slaves: Vec<SlaveReport>,
    /// Per field rendered.
    pub fields: Vec<FieldReport>,
    /// Jobs re-issued after a loss, failure or invalid result.
    pub reissued: u64,
    /// Jobs duplicated near the end of a field.
    pub duplicated: u64,
    /// Shadow maps built by the farm (once per change of lights or data).
    pub shadow_maps: Vec<ShadowReport>,
}

enum Event {
    Joined {
        id: u32,
        info: SlaveInfo,
        tx: tmpsc::UnboundedSender<bytes::Bytes>,
        peer: SocketAddr,
    },
    Msg {
        id: u32,
        msg: Message,
    },
    Lost {
        id: u32,
        reason: String,
    },
}

struct SlaveState {
    info: SlaveInfo,
    tx: tmpsc::UnboundedSender<bytes::Bytes>,
    last_seen: Instant,
    /// Work units per second, damped.
    speed: Option<f64>,
    /// Volume id → slice → last use stamp (the mirror of the slave's store).
    held: HashMap<(u64, u32), u64>,
    held_bytes: u64,
    slice_bytes: HashMap<(u64, u32), u64>,
    ever: HashSet<(u64, u32)>,
    volumes: HashSet<u64>,
    shapes: HashSet<u64>,
    /// The attempt it is working on.
    busy: Option<u64>,
    report: SlaveReport,
    /// The shadow maps it was told of, and the (light, tile) pairs it holds of them.
    maps: Option<u64>,
    map_tiles: HashSet<(u32, u32)>,
}

/// A region of a field to be rendered.
struct Task {
    field: usize,
    region: Region,
    needs: RegionNeeds,
    planned: Option<u32>,
    predicted: f64,
    /// Predicted work units.
    units: f64,
    done: bool,
    failures: HashMap<u32, u32>,
    excluded: HashSet<u32>,
    last_error: String,
    /// Per shadow-casting light: the map tiles the region looks up.
    tiles: Vec<(u32, Vec<u32>)>,
}

impl Task {
    /// A task planned for `slave` (of planned speed `speed`) with `units` of predicted work.
    fn planned(
        field: usize,
        region: Region,
        needs: RegionNeeds,
        slave: u32,
        units: f64,
        speed: f64,
        tiles: Vec<(u32, Vec<u32>)>,
    ) -> Task {
        Task {
            field,
            region,
            needs,
            planned: Some(slave),
            predicted: units / speed.max(1e-9),
            units,
            done: false,
            failures: HashMap::new(),
            excluded: HashSet::new(),
            last_error: String::new(),
            tiles,
        }
    }
}

/// `items` (each with its size in bytes) batched into messages of about
/// [`CHUNK_BYTES`] each by `make`.
fn chunked<T>(
    items: impl IntoIterator<Item = (T, usize)>,
    make: impl Fn(Vec<T>) -> Message,
) -> Vec<Message> {
    let mut out = Vec::new();
    let (mut batch, mut bytes) = (Vec::new(), 0);
    for (item, n) in items {
        batch.push(item);
        bytes += n;
        if bytes >= CHUNK_BYTES {
            out.push(make(std::mem::take(&mut batch)));
            bytes = 0;
        }
    }
    if !batch.is_empty() {
        out.push(make(batch));
    }
    out
}

/// The non-empty regions of a split, with the slave each is planned for.
fn live_regions(ids: &[u32], regions: &[Region]) -> Vec<(u32, Region)> {
    ids.iter()
        .zip(regions)
        .filter(|(_, r)| r.pixels() > 0)
        .map(|(&i, &r)| (i, r))
        .collect()
}

/// One dispatch of a task to a slave.
struct Attempt {
    task: usize,
    slave: u32,
    started: Instant,
    cancelled: bool,
    rows: Vec<bool>,
    color: Vec<Vec3>,
    alpha: Vec<f32>,
    depth: Vec<f32>,
    cost: Vec<u32>,
    /// A shadow-map job's texels, once they arrived.
    part: Option<ShadowPart>,
    shadow: bool,
}

/// A field being rendered (or a light's shadow map, when `shadow` is set).
struct FieldWork {
    wire: brewster_protocol::SceneWire,
    view: View,
    name: String,
    frame: Frame,
    shadow: Option<ShadowLayout>,
    parts: Vec<ShadowPart>,
}

/// The shadow maps the farm built, with what they were built from.
struct ShadowState {
    id: u64,
    inputs: ShadowInputs,
    maps: Vec<(ShadowLayout, Arc<ShadowMap>)>,
}

/// The master: owns the listening socket's runtime and the scheduler state.
pub struct Master {
    rt: tokio::runtime::Runtime,
    addr: SocketAddr,
    events: mpsc::Receiver<Event>,
    cfg: MasterConfig,
    slaves: BTreeMap<u32, SlaveState>,
    gone: Vec<SlaveReport>,
    registry: Registry,
    next_job: u64,
    stamp: u64,
    costs: HashMap<usize, CostMap>,
    report: FarmReport,
    /// (field, slave, units, seconds) of every tile used in the current run.
    tiles: Vec<(usize, u32, f64, f64)>,
    /// Renders the low-resolution calibration frames.
    calibrator: Option<brewster_render::Renderer>,
    /// Work units per second per thread the calibration render showed: the speed a
    /// slave is assumed to have per thread until it has been measured.
    calib_speed: Option<f64>,
    /// The current shadow maps, and the id the next ones get.
    shadow: Option<ShadowState>,
    next_maps: u64,
    /// The browser preview, if one is open.
    preview: Option<Arc<brewster_preview::Preview>>,
    /// When the master started (for the slaves' busy shares).
    started: Instant,
}

/// Allow plain TCP only where it cannot leave the machine.
fn check_safety(cfg: &MasterConfig) -> Result<(), FarmError> {
    let lo = tls::is_loopback(&cfg.listen);
    if !lo && cfg.token.is_empty() {
        return Err(FarmError::Config(format!(
            "refusing to listen on {} without a token: give --token-file (only loopback \
             addresses may go without one)",
            cfg.listen
        )));
    }
    if !lo && cfg.tls.is_none() && !cfg.insecure {
        return Err(FarmError::Config(format!(
            "refusing plain TCP on {}: scans must not cross a network in clear; give \
             --tls-cert and --tls-key (make a pair with `brewster tls-cert`), or --insecure",
            cfg.listen
        )));
    }
    Ok(())
}

impl Master {
    /// Bind and start accepting slaves.
    pub fn start(cfg: MasterConfig) -> Result<Master, FarmError> {
        check_safety(&cfg)?;
        let acceptor = match &cfg.tls {
            Some((c, k)) => Some(tls::acceptor(c, k)?),
            None => None,
        };
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .thread_name("brewster-net")
            .enable_all()
            .build()
            .map_err(|e| FarmError::Internal(e.to_string()))?;
        let listener = rt
            .block_on(tokio::net::TcpListener::bind(cfg.listen))
            .map_err(|source| FarmError::Listen {
                addr: cfg.listen,
                source,
            })?;
        let addr = listener.local_addr().map_err(|source| FarmError::Listen {
            addr: cfg.listen,
            source,
        })?;
        let (etx, erx) = mpsc::channel();
        let token: Arc<[u8]> = cfg.token.clone().into();
        rt.spawn(accept_loop(
            listener,
            acceptor,
            token,
            etx,
            cfg.heartbeat_timeout,
        ));
        tracing::info!(%addr, tls = cfg.tls.is_some(), "master listening");
        Ok(Master {
            rt,
            addr,
            events: erx,
            cfg,
            slaves: BTreeMap::new(),
            gone: Vec::new(),
            registry: Registry::default(),
            next_job: 1,
            stamp: 0,
            costs: HashMap::new(),
            report: FarmReport::default(),
            tiles: Vec::new(),
            calibrator: None,
            calib_speed: None,
            shadow: None,
            next_maps: 1,
            preview: None,
            started: Instant::now(),
        })
    }

    /// The address slaves connect to (the bound port when listening on port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Slaves connected now.
    pub fn slave_count(&self) -> usize {
        self.slaves.len()
    }

    /// The farm's figures so far.
    pub fn report(&self) -> FarmReport {
        let mut r = self.report.clone();
        r.slaves = self
            .gone
            .iter()
            .cloned()
            .chain(self.slaves.values().map(|s| {
                let mut rep = s.report.clone();
                rep.connected = true;
                rep.distinct_slices = s.ever.len() as u64;
                rep
            }))
            .collect();
        r.slaves.sort_by_key(|s| s.id);
        r
    }

    /// Tell every slave to exit and wait (briefly) until each has closed its connection,
    /// so no slave is left retrying a master that is gone.
    pub fn shutdown(mut self) {
        if let Ok(bye) = encode(&Message::Shutdown) {
            for s in self.slaves.values() {
                let _ = s.tx.send(bye.clone());
            }
        }
        let deadline = Instant::now() + Duration::from_secs(3);
        while !self.slaves.is_empty() {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.events.recv_timeout(left) {
                Ok(Event::Lost { id, .. }) => {
                    self.slaves.remove(&id);
                }
                Ok(_) => {}
                Err(_) => break,
            }
        }
        self.slaves.clear();
        self.rt.shutdown_timeout(Duration::from_secs(1));
    }

    /// Wait until at least `n` slaves are connected.
    pub fn wait_for_slaves(&mut self, n: usize) -> Result<(), FarmError> {
        let start = Instant::now();
        let mut told = Instant::now();
        while self.slaves.len() < n {
            if start.elapsed() > self.cfg.slave_wait {
                return Err(FarmError::NoSlaves(self.cfg.slave_wait));
            }
            if told.elapsed() > Duration::from_secs(5) {
                tracing::info!(have = self.slaves.len(), want = n, "waiting for slaves");
                told = Instant::now();
            }
            if let Ok(ev) = self.events.recv_timeout(Duration::from_millis(100)) {
                self.handle_outside(ev);
            }
        }
        Ok(())
    }

    /// Render the fields of one frame: `views` gives the field cameras for a scene (the
    /// calibration render asks it for a smaller image). Returns one full frame per field,
    /// bit-identical to a stand-alone render of the same views.
    pub fn render_fields(
        &mut self,
        scene: &Scene,
        views: &dyn Fn(&Scene) -> Result<Vec<View>, String>,
        names: &[String],
    ) -> Result<Vec<Frame>, FarmError> {
        // --min-slaves holds the first frame only; later frames go on with whoever is left.
        let want = if self.report.fields.is_empty() {
            self.cfg.min_slaves.max(1)
        } else {
            1
        };
        self.wait_for_slaves(want)?;
        let (w, h) = (scene.settings.width, scene.settings.height);
        let full_views = views(scene).map_err(FarmError::Views)?;
        // Calibration: fields with no cost map of this size are first rendered at a
        // quarter of the resolution, split evenly; that measures the slaves' speeds and
        // the cost map the real split uses.
        let need_cal: Vec<usize> = (0..full_views.len())
            .filter(|f| {
                self.costs
                    .get(f)
                    .is_none_or(|m| (m.width, m.height) != (w, h))
            })
            .collect();
        if !need_cal.is_empty() {
            self.publish(&[], &HashMap::new(), true);
            // Rendered here, from the master's own copy of the data: no voxel crosses the
            // network for it, and the first real split already follows the cost.
            let t = Instant::now();
            let mut small = scene.clone();
            small.settings.width = w.div_ceil(4).max(1);
            small.settings.height = h.div_ceil(4).max(1);
            // Costs only: shadows would cost the master a whole map for a guess.
            small.lights.iter_mut().for_each(|l| l.shadows = false);
            let small_views = views(&small).map_err(FarmError::Views)?;
            let calibrator = match &mut self.calibrator {
                Some(c) => c,
                None => self.calibrator.insert(brewster_render::Renderer::new(0)?),
            };
            for &f in &need_cal {
                let name = format!("{}_calibration", names[f]);
                let fr = calibrator.render_view(&small, &small_views[f], &name)?;
                let units: f64 = fr.cost.iter().map(|&c| c as f64 + BASE_COST as f64).sum();
                if fr.stats.wall_s > 0.0 {
                    let per_thread = units / fr.stats.wall_s / calibrator.threads().max(1) as f64;
                    self.calib_speed.get_or_insert(per_thread);
                }
                let mut m = CostMap::uniform(fr.width, fr.height);
                m.paste(&Region::full(fr.width, fr.height), &fr.cost);
                self.costs.insert(f, m.upsample(w, h));
                self.report.fields.push(FieldReport {
                    name,
                    calibration: true,
                    regions: Vec::new(),
                    wall_s: t.elapsed().as_secs_f64(),
                    volume_bytes: 0,
                    units,
                    ideal_s: 0.0,
                });
            }
        }
        let shadows = self.shadow_pass(scene)?;
        let fields: Vec<usize> = (0..full_views.len()).collect();
        let mut frames = self.run(scene, &full_views, names, &fields, false)?;
        for f in &mut frames {
            f.stats.stage("shadow_calculation", shadows);
        }
        Ok(frames)
    }

    /// Show progress in a browser preview: regions as they arrive, the slaves' table.
    pub fn set_preview(&mut self, p: Arc<brewster_preview::Preview>) {
        self.preview = Some(p);
    }

    /// Send the slaves' table to the preview (coalesced there; cheap here).
    fn publish(&self, tasks: &[Task], attempts: &HashMap<u64, Attempt>, calibrating: bool) {
        let Some(p) = &self.preview else {
            return;
        };
        let elapsed = self.started.elapsed().as_secs_f64().max(1e-9);
        let rect = |r: Region| brewster_preview::Rect {
            x0: r.x0,
            y0: r.y0,
            x1: r.x1,
            y1: r.y1,
        };
        let mut views: Vec<brewster_preview::SlaveView> = self
            .slaves
            .iter()
            .map(|(&id, s)| {
                let current = s
                    .busy
                    .and_then(|j| attempts.get(&j))
                    .map(|a| tasks[a.task].region)
                    .or_else(|| {
                        tasks
                            .iter()
                            .find(|t| t.planned == Some(id))
                            .map(|t| t.region)
                    });
                let excluded = tasks.iter().any(|t| !t.done && t.excluded.contains(&id));
                let state = match (calibrating, excluded, s.busy.is_some()) {
                    (true, _, _) => "calibrating",
                    (false, true, _) => "excluded",
                    (false, false, true) => "rendering",
                    (false, false, false) => "idle",
                };
                brewster_preview::SlaveView {
                    id,
                    host: s.info.host.clone(),
                    state: state.into(),
                    region: current.map(rect),
                    throughput: s.speed.unwrap_or(0.0),
                    busy_share: (s.report.busy_s / elapsed).min(1.0),
                    bytes_received: s.report.bytes_received,
                    tiles: s.report.tiles,
                }
            })
            .collect();
        views.extend(self.gone.iter().map(|g| brewster_preview::SlaveView {
            id: g.id,
            host: g.host.clone(),
            state: "lost".into(),
            busy_share: (g.busy_s / elapsed).min(1.0),
            bytes_received: g.bytes_received,
            tiles: g.tiles,
            ..Default::default()
        }));
        p.update(|st| {
            st.slaves = views;
            if calibrating {
                st.phase = "calibrating".into();
            }
        });
    }

    /// The distributed Shadow_Calculation: when the scene's lights or data changed since
    /// the maps were built (or there are none), split each shadow-casting light's map
    /// among the slaves like a frame — each renders its texels from the blocks its part
    /// of the light's view needs — and assemble the maps here. Frames then ship each
    /// slave the tiles its regions look up.
    fn shadow_pass(&mut self, scene: &Scene) -> Result<StageState, FarmError> {
        let casting = scene.lights.iter().filter(|l| l.casts_shadows()).count();
        if casting == 0 {
            self.shadow = None;
            return Ok(StageState::Skipped);
        }
        if scene.settings.shadows.method == brewster_scene::ShadowMethod::Rays {
            return Err(FarmError::Config(
                "exact shadow rays need the whole volume on every slave; a farm renders shadows from maps (set shadows method \"map\")".into(),
            ));
        }
        let layouts = shadow_layouts(scene);
        if layouts.len() != casting {
            return Err(FarmError::Config(
                "a shadow-casting point light sits inside the data: no single shadow map sees it all, and a farm cannot trace exact shadow rays; move the light out of the data's bounds".into(),
            ));
        }
        let inputs = ShadowInputs::of(scene);
        if let Some(st) = &self.shadow {
            let same_layouts = st.maps.len() == layouts.len()
                && st.maps.iter().zip(&layouts).all(|((l, _), m)| l == m);
            if same_layouts && st.inputs.same(&inputs) {
                return Ok(StageState::Reused);
            }
        }
        let _s = tracing::info_span!("shadow_calculation").entered();
        let start = Instant::now();
        let wire = self.registry.wire(scene)?;
        let mut work: Vec<FieldWork> = layouts
            .iter()
            .map(|l| {
                let name = format!("shadow_map_{}", l.light);
                FieldWork {
                    wire: wire.clone(),
                    view: l.view,
                    frame: empty_frame(&name, 0, 0),
                    name,
                    shadow: Some(l.clone()),
                    parts: Vec::new(),
                }
            })
            .collect();
        let (ids, speeds) = self.planned_speeds(false);
        let mut tasks = Vec::new();
        let mut reports = Vec::new();
        for (k, l) in layouts.iter().enumerate() {
            let res = l.view.width;
            let map = CostMap::uniform(res, res);
            let live = live_regions(&ids, &partition(&map, &speeds, cut_axis(scene, &l.view)));
            let rs: Vec<Region> = live.iter().map(|x| x.1).collect();
            let needs = shadow_region_needs(scene, l, &rs, &self.cfg.options.into())?;
            for ((slave, region), needs) in live.iter().zip(needs) {
                let sp = speeds[ids.iter().position(|i| i == slave).unwrap_or(0)];
                tasks.push(Task::planned(
                    k,
                    *region,
                    needs,
                    *slave,
                    map.sum(region),
                    sp,
                    Vec::new(),
                ));
            }
            reports.push((l.light, res, live));
        }
        self.schedule(&mut work, &mut tasks)?;
        let mut maps = Vec::new();
        for ((l, fw), (light, res, regions)) in layouts.iter().zip(work).zip(reports) {
            let map = ShadowMap::assemble(l, &fw.parts)
                .map_err(|e| FarmError::Internal(format!("shadow map of light {light}: {e}")))?;
            self.report.shadow_maps.push(ShadowReport {
                name: fw.name,
                resolution: res,
                regions,
                wall_s: start.elapsed().as_secs_f64(),
                bytes: map.bytes() as u64,
            });
            maps.push((l.clone(), Arc::new(map)));
        }
        tracing::info!(
            maps = maps.len(),
            seconds = start.elapsed().as_secs_f64(),
            "shadow maps built by the farm"
        );
        self.shadow = Some(ShadowState {
            id: self.next_maps,
            inputs,
            maps,
        });
        self.next_maps += 1;
        Ok(StageState::Ran)
    }

    /// Render `views` of `scene` (field indices `fields`, for the cost maps).
    fn run(
        &mut self,
        scene: &Scene,
        views: &[View],
        names: &[String],
        fields: &[usize],
        calibration: bool,
    ) -> Result<Vec<Frame>, FarmError> {
        let start = Instant::now();
        let wire = self.registry.wire(scene)?;
        let (w, h) = (scene.settings.width, scene.settings.height);
        let mut work: Vec<FieldWork> = views
            .iter()
            .zip(names)
            .map(|(v, n)| FieldWork {
                wire: wire.clone(),
                view: *v,
                name: n.clone(),
                frame: empty_frame(n, w, h),
                shadow: None,
                parts: Vec::new(),
            })
            .collect();
        let (ids, speeds) = self.planned_speeds(calibration);
        let mut tasks = Vec::new();
        let mut field_reports = Vec::new();
        for (k, fw) in work.iter().enumerate() {
            let map = match (calibration, self.costs.get(&fields[k])) {
                (false, Some(m)) if (m.width, m.height) == (w, h) => m.clone(),
                _ => CostMap::uniform(w, h),
            };
            let axis = cut_axis(scene, &fw.view);
            let live = live_regions(&ids, &partition(&map, &speeds, axis));
            let rs: Vec<Region> = live.iter().map(|x| x.1).collect();
            let needs = region_needs(scene, &fw.view, &rs, &self.cfg.options.into())?;
            for ((slave, region), needs) in live.iter().zip(needs) {
                let sp = speeds[ids.iter().position(|i| i == slave).unwrap_or(0)];
                let tiles = match (&self.shadow, calibration) {
                    (Some(st), false) => st
                        .maps
                        .iter()
                        .map(|(l, _)| (l.light as u32, shadow_tiles(scene, &fw.view, *region, l)))
                        .collect(),
                    _ => Vec::new(),
                };
                tasks.push(Task::planned(
                    k,
                    *region,
                    needs,
                    *slave,
                    map.sum(region),
                    sp,
                    tiles,
                ));
            }
            field_reports.push(FieldReport {
                name: fw.name.clone(),
                calibration,
                regions: live,
                wall_s: 0.0,
                volume_bytes: 0,
                units: 0.0,
                ideal_s: 0.0,
            });
        }
        let shipped_before: u64 = self
            .slaves
            .values()
            .map(|s| s.report.volume_bytes)
            .sum::<u64>()
            + self.gone.iter().map(|s| s.volume_bytes).sum::<u64>();
        self.tiles.clear();
        self.schedule(&mut work, &mut tasks)?;
        // Each slave's throughput on this run, and each field's ideal time from it.
        let mut per_slave: HashMap<u32, (f64, f64)> = HashMap::new();
        for &(_, s, u, t) in &self.tiles {
            let e = per_slave.entry(s).or_default();
            e.0 += u;
            e.1 += t;
        }
        let throughput: f64 = per_slave
            .values()
            .filter(|(_, t)| *t > 0.0)
            .map(|(u, t)| u / t)
            .sum();
        let shipped: u64 = self
            .slaves
            .values()
            .map(|s| s.report.volume_bytes)
            .sum::<u64>()
            + self.gone.iter().map(|s| s.volume_bytes).sum::<u64>();
        let wall = start.elapsed().as_secs_f64();
        let per_field = shipped.saturating_sub(shipped_before) / field_reports.len().max(1) as u64;
        for (k, mut r) in field_reports.into_iter().enumerate() {
            r.wall_s = wall;
            r.volume_bytes = per_field;
            r.units = self.tiles.iter().filter(|t| t.0 == k).map(|t| t.2).sum();
            r.ideal_s = if throughput > 0.0 {
                r.units / throughput
            } else {
                0.0
            };
            self.report.fields.push(r);
        }
        // The measured costs become the next frame's prediction.
        if !calibration {
            for (k, fw) in work.iter().enumerate() {
                let mut m = CostMap::uniform(w, h);
                m.paste(&Region::full(w, h), &fw.frame.cost);
                self.costs.insert(fields[k], m);
            }
        }
        Ok(work
            .into_iter()
            .map(|mut fw| {
                fw.frame.stats.wall_s = wall;
                fw.frame
            })
            .collect())
    }

    /// The connected slaves and the speed each is planned with: its measured (damped)
    /// speed, else the mean of those measured, else 1; all equal for a calibration.
    fn planned_speeds(&self, calibration: bool) -> (Vec<u32>, Vec<f64>) {
        let ids: Vec<u32> = self.slaves.keys().copied().collect();
        let known: Vec<f64> = ids.iter().filter_map(|i| self.slaves[i].speed).collect();
        let mean = if known.is_empty() {
            1.0
        } else {
            known.iter().sum::<f64>() / known.len() as f64
        };
        let speeds = ids
            .iter()
            .map(|i| match calibration {
                true => 1.0,
                false => self.slaves[i].speed.unwrap_or(mean),
            })
            .collect();
        (ids, speeds)
    }

    /// Cancel the other copies of a task whose result was taken.
    fn cancel_copies(&self, task: usize, attempts: &mut HashMap<u64, Attempt>) {
        let others: Vec<(u64, u32)> = attempts
            .iter_mut()
            .filter(|(_, x)| x.task == task && !x.cancelled)
            .map(|(&id, x)| {
                x.cancelled = true;
                (id, x.slave)
            })
            .collect();
        for (id, slave) in others {
            self.cancel(slave, id);
        }
    }

    /// Dispatch, collect and re-issue until every task is done.
    fn schedule(&mut self, work: &mut [FieldWork], tasks: &mut [Task]) -> Result<(), FarmError> {
        let mut attempts: HashMap<u64, Attempt> = HashMap::new();
        let mut waiting_since: Option<Instant> = None;
        let deadline_check = Duration::from_millis(50);
        loop {
            if tasks.iter().all(|t| t.done) {
                self.publish(tasks, &attempts, false);
                // Copies still running were cancelled when their task completed; each
                // slave stays busy until it reports them, and then gets new work.
                return Ok(());
            }
            self.dispatch_idle(work, tasks, &mut attempts)?;
            if self.slaves.is_empty() {
                let since = *waiting_since.get_or_insert_with(Instant::now);
                if since.elapsed() > self.cfg.slave_wait {
                    return Err(FarmError::NoSlaves(self.cfg.slave_wait));
                }
            } else {
                waiting_since = None;
            }
            self.publish(tasks, &attempts, false);
            match self.events.recv_timeout(deadline_check) {
                Ok(ev) => self.handle(ev, work, tasks, &mut attempts)?,
                Err(mpsc::RecvTimeoutError::Timeout) => {}
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    return Err(FarmError::Internal("network runtime stopped".into()))
                }
            }
            self.check_heartbeats(tasks, &mut attempts);
        }
    }

    /// Give every idle slave work: its planned region, else an unstarted one, else a
    /// copy of the straggler expected to finish last.
    fn dispatch_idle(
        &mut self,
        work: &mut [FieldWork],
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) -> Result<(), FarmError> {
        let idle: Vec<u32> = self
            .slaves
            .iter()
            .filter(|(_, s)| s.busy.is_none())
            .map(|(&i, _)| i)
            .collect();
        for slave in idle {
            let running = |t: usize, a: &HashMap<u64, Attempt>| {
                a.values().filter(|x| x.task == t && !x.cancelled).count()
            };
            let open: Vec<usize> = (0..tasks.len())
                .filter(|&t| !tasks[t].done && running(t, attempts) == 0)
                .filter(|&t| !tasks[t].excluded.contains(&slave))
                .collect();
            let largest = |f: &dyn Fn(&Task) -> bool| {
                open.iter()
                    .copied()
                    .filter(|&t| f(&tasks[t]))
                    .max_by(|&a, &b| tasks[a].predicted.total_cmp(&tasks[b].predicted))
            };
            let slaves = &self.slaves;
            // Its own region first; then one nobody is planned for (its slave was lost
            // or failed it); then one planned for a slave still busy with other work.
            let own = largest(&|t| t.planned == Some(slave));
            let orphan = || largest(&|t| t.planned.is_none_or(|p| !slaves.contains_key(&p)));
            let steal = || {
                largest(&|t| {
                    t.planned
                        .is_some_and(|p| slaves.get(&p).is_some_and(|s| s.busy.is_some()))
                })
            };
            // What a region should take on a slave, from what is known now: its own
            // measured speed, else the mean of those measured (the plan's guess for an
            // unmeasured slave can be far off), else the plan's prediction.
            let measured: Vec<f64> = slaves.values().filter_map(|s| s.speed).collect();
            let mean = (!measured.is_empty())
                .then(|| measured.iter().sum::<f64>() / measured.len() as f64);
            let expected = |t: usize, on: u32| match slaves.get(&on).and_then(|s| s.speed).or(mean)
            {
                Some(v) if v > 0.0 => tasks[t].units / v,
                _ => tasks[t].predicted,
            };
            let duplicate = || {
                // Near the end of the field: copy the running region whose expected
                // finish is latest, once it runs well past what it should take; the
                // first result wins.
                attempts
                    .values()
                    .filter(|a| !a.cancelled && !tasks[a.task].done && a.slave != slave)
                    .filter(|a| !tasks[a.task].excluded.contains(&slave))
                    .filter(|a| running(a.task, attempts) < 2)
                    .map(|a| {
                        let el = a.started.elapsed().as_secs_f64();
                        let due = expected(a.task, a.slave);
                        (a.task, due - el, el, due)
                    })
                    .filter(|&(_, _, el, due)| el > 1.5 * due + 0.05)
                    .max_by(|a, b| a.1.total_cmp(&b.1))
                    .map(|(t, _, _, _)| t)
            };
            let (pick, dup) = match own.or_else(orphan).or_else(steal) {
                Some(t) => (Some(t), false),
                None => (duplicate(), true),
            };
            if dup && pick.is_some() {
                self.report.duplicated += 1;
            }
            if let Some(t) = pick {
                self.dispatch(slave, t, work, tasks, attempts)?;
            }
        }
        Ok(())
    }

    /// Ship what task `t` needs to `slave` and send the job.
    fn dispatch(
        &mut self,
        slave: u32,
        t: usize,
        work: &mut [FieldWork],
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) -> Result<(), FarmError> {
        let task = &tasks[t];
        let fw = &work[task.field];
        let id = self.next_job;
        self.next_job += 1;
        self.stamp += 1;
        let stamp = self.stamp;
        let mut out: Vec<(Message, bool)> = Vec::new();
        // Volume: announce, evict to stay in budget, ship missing slices.
        if let Some(v) = &fw.wire.volume {
            let s = self
                .slaves
                .get_mut(&slave)
                .ok_or(FarmError::Internal("slave gone".into()))?;
            if s.volumes.insert(v.id) {
                out.push((
                    Message::Volume {
                        id: v.id,
                        info: v.info,
                    },
                    false,
                ));
            }
            let need: HashSet<u32> = task.needs.slices.iter().map(|&z| z as u32).collect();
            let missing: Vec<u32> = task
                .needs
                .slices
                .iter()
                .map(|&z| z as u32)
                .filter(|z| !s.held.contains_key(&(v.id, *z)))
                .collect();
            for z in &need {
                if let Some(u) = s.held.get_mut(&(v.id, *z)) {
                    *u = stamp;
                }
            }
            let layers: Vec<u8> = if v.labels { vec![0, 1] } else { vec![0] };
            let mut packed = Vec::new();
            let mut add = 0u64;
            for &z in &missing {
                let mut bytes = 0;
                for &l in &layers {
                    let p = self.registry.slice(v.id, l, z)?;
                    bytes += p.held;
                    packed.push((l, z, p));
                }
                add += bytes;
                s.slice_bytes.insert((v.id, z), bytes);
            }
            // Evict least recently used slices not needed now.
            let budget = s.info.memory_bytes.max(1);
            if s.held_bytes + add > budget {
                let mut old: Vec<((u64, u32), u64)> = s
                    .held
                    .iter()
                    .filter(|((vid, z), _)| !(*vid == v.id && need.contains(z)))
                    .map(|(k, &u)| (*k, u))
                    .collect();
                old.sort_by_key(|&(k, u)| (u, k));
                let mut drop: HashMap<u64, Vec<u32>> = HashMap::new();
                for (k, _) in old {
                    if s.held_bytes + add <= budget {
                        break;
                    }
                    s.held.remove(&k);
                    s.held_bytes -= s.slice_bytes.get(&k).copied().unwrap_or(0);
                    drop.entry(k.0).or_default().push(k.1);
                }
                for (volume, slices) in drop {
                    out.push((Message::Drop { volume, slices }, false));
                }
                if s.held_bytes + add > budget {
                    tracing::warn!(
                        slave,
                        need_mib = (s.held_bytes + add) >> 20,
                        budget_mib = budget >> 20,
                        "a region needs more voxels than the slave's memory budget"
                    );
                }
            }
            for &z in &missing {
                s.held.insert((v.id, z), stamp);
                s.ever.insert((v.id, z));
            }
            s.held_bytes += add;
            s.report.slice_sends += missing.len() as u64;
            // Chunks of about CHUNK_BYTES per layer.
            for &l in &layers {
                let items = packed
                    .iter()
                    .filter(|(pl, _, _)| *pl == l)
                    .map(|(_, z, p)| ((*z, p.wire.clone()), p.wire.data.len()));
                for m in chunked(items, |slices| Message::Slices {
                    volume: v.id,
                    layer: l,
                    slices,
                }) {
                    out.push((m, true));
                }
            }
        }
        // Shapes the region sees and the slave lacks.
        {
            let s = self
                .slaves
                .get_mut(&slave)
                .ok_or(FarmError::Internal("slave gone".into()))?;
            for &i in &task.needs.objects {
                let sid = fw.wire.objects[i].shape;
                if s.shapes.insert(sid) {
                    if let Some(shape) = self.registry.shapes.get(&sid) {
                        out.push((
                            Message::Shape {
                                id: sid,
                                shape: (**shape).clone(),
                            },
                            false,
                        ));
                    }
                }
            }
        }
        // Shadow maps: announce them once per change, then the tiles the region looks
        // up and the slave lacks.
        let maps = match (&self.shadow, &fw.shadow) {
            (Some(st), None) => {
                let s = self
                    .slaves
                    .get_mut(&slave)
                    .ok_or(FarmError::Internal("slave gone".into()))?;
                if s.maps != Some(st.id) {
                    s.maps = Some(st.id);
                    s.map_tiles.clear();
                    out.push((
                        Message::ShadowMaps {
                            id: st.id,
                            layouts: st.maps.iter().map(|(l, _)| l.clone()).collect(),
                        },
                        false,
                    ));
                }
                for (light, tiles) in &task.tiles {
                    let Some((_, map)) = st.maps.iter().find(|(l, _)| l.light as u32 == *light)
                    else {
                        continue;
                    };
                    let mut items = Vec::new();
                    for &t in tiles {
                        if !s.map_tiles.insert((*light, t)) {
                            continue;
                        }
                        let Some(tile) = map.tiles.get(t as usize).and_then(|x| x.as_ref()) else {
                            continue;
                        };
                        let data = brewster_protocol::shadows::pack(&tile.offsets, &tile.knots);
                        s.report.shadow_tiles += 1;
                        s.report.shadow_bytes += data.len() as u64;
                        let n = data.len();
                        items.push(((t, data), n));
                    }
                    for m in chunked(items, |tiles| Message::ShadowTiles {
                        id: st.id,
                        light: *light,
                        tiles,
                    }) {
                        out.push((m, false));
                    }
                }
                Some(st.id)
            }
            _ => None,
        };
        out.push((
            Message::Job(Box::new(Job {
                id,
                name: fw.name.clone(),
                scene: fw.wire.clone(),
                view: fw.view,
                region: task.region,
                options: self.cfg.options,
                shadow: fw.shadow.clone(),
                maps,
            })),
            false,
        ));
        let s = self
            .slaves
            .get_mut(&slave)
            .ok_or(FarmError::Internal("slave gone".into()))?;
        for (m, voxels) in out {
            let b = encode(&m)?;
            s.report.bytes_received += b.len() as u64 + 4;
            if voxels {
                s.report.volume_bytes += b.len() as u64 + 4;
            }
            let _ = s.tx.send(b);
        }
        s.busy = Some(id);
        let n = task.region.pixels() as usize;
        let shadow = fw.shadow.is_some();
        attempts.insert(
            id,
            Attempt {
                task: t,
                slave,
                started: Instant::now(),
                cancelled: false,
                rows: vec![
                    false;
                    if shadow {
                        0
                    } else {
                        task.region.height() as usize
                    }
                ],
                color: vec![Vec3::ZERO; if shadow { 0 } else { n }],
                alpha: vec![0.0; if shadow { 0 } else { n }],
                depth: vec![0.0; if shadow { 0 } else { n }],
                cost: vec![0; if shadow { 0 } else { n }],
                part: None,
                shadow,
            },
        );
        tracing::debug!(slave, job = id, region = ?task.region, field = %fw.name, "dispatched");
        Ok(())
    }

    fn cancel(&self, slave: u32, job: u64) {
        if let (Some(s), Ok(b)) = (self.slaves.get(&slave), encode(&Message::Cancel { job })) {
            let _ = s.tx.send(b);
        }
    }

    /// Events between frames: joins, losses, heartbeats, reports of cancelled jobs.
    fn handle_outside(&mut self, ev: Event) {
        match ev {
            Event::Joined { id, info, tx, peer } => self.join(id, info, tx, peer),
            Event::Lost { id, reason } => self.lose(id, &reason),
            Event::Msg { id, msg } => {
                let Some(s) = self.slaves.get_mut(&id) else {
                    return;
                };
                s.last_seen = Instant::now();
                match msg {
                    Message::Heartbeat => {}
                    // The report of a copy cancelled when its region finished elsewhere.
                    Message::Done { job, .. } | Message::Failed { job, .. }
                        if s.busy == Some(job) =>
                    {
                        s.busy = None
                    }
                    Message::Rows { job, .. } if s.busy == Some(job) => {}
                    Message::Rows { job, .. }
                    | Message::Done { job, .. }
                    | Message::Failed { job, .. } => {
                        self.violation(id, &format!("results for job {job}, which it is not doing"))
                    }
                    m => self.violation(id, &format!("unexpected {} between frames", m.kind())),
                }
            }
        }
    }

    fn join(
        &mut self,
        id: u32,
        info: SlaveInfo,
        tx: tmpsc::UnboundedSender<bytes::Bytes>,
        peer: SocketAddr,
    ) {
        tracing::info!(slave = id, %peer, host = %info.host, threads = info.threads, memory_mib = info.memory_bytes >> 20, "slave joined");
        self.slaves.insert(
            id,
            SlaveState {
                report: SlaveReport {
                    id,
                    host: info.host.clone(),
                    connected: true,
                    ..SlaveReport::default()
                },
                info,
                tx,
                last_seen: Instant::now(),
                speed: None,
                held: HashMap::new(),
                held_bytes: 0,
                slice_bytes: HashMap::new(),
                ever: HashSet::new(),
                volumes: HashSet::new(),
                shapes: HashSet::new(),
                busy: None,
                maps: None,
                map_tiles: HashSet::new(),
            },
        );
    }

    fn lose(&mut self, id: u32, reason: &str) {
        if let Some(s) = self.slaves.remove(&id) {
            tracing::warn!(slave = id, reason, "slave lost");
            let mut r = s.report;
            r.connected = false;
            r.distinct_slices = s.ever.len() as u64;
            self.gone.push(r);
        }
    }

    /// A slave broke the protocol: log why and drop it (its work is re-issued).
    fn violation(&mut self, id: u32, why: &str) {
        tracing::warn!(slave = id, why, "protocol violation; dropping the slave");
        self.lose(id, why);
    }

    fn handle(
        &mut self,
        ev: Event,
        work: &mut [FieldWork],
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) -> Result<(), FarmError> {
        let (id, msg) = match ev {
            Event::Msg { id, msg } => (id, msg),
            Event::Lost { id, reason } => {
                self.lose(id, &reason);
                self.orphan(id, tasks, attempts);
                return Ok(());
            }
            other => {
                self.handle_outside(other);
                return Ok(());
            }
        };
        let Some(s) = self.slaves.get_mut(&id) else {
            return Ok(());
        };
        s.last_seen = Instant::now();
        match msg {
            Message::Heartbeat => {}
            Message::Rows {
                job,
                y0,
                rows,
                data,
            } => {
                let Some(a) = attempts.get_mut(&job).filter(|a| a.slave == id) else {
                    if s.busy == Some(job) {
                        return Ok(()); // a cancelled copy still reporting
                    }
                    self.violation(id, &format!("rows for job {job}, which it was never given"));
                    self.orphan(id, tasks, attempts);
                    return Ok(());
                };
                if a.cancelled {
                    return Ok(());
                }
                let r = tasks[a.task].region;
                let wpx = r.width() as usize;
                let (y0, rows) = (y0 as usize, rows as usize);
                let fits = rows > 0
                    && y0 + rows <= r.height() as usize
                    && a.rows[y0..y0 + rows].iter().all(|x| !x);
                let n = rows * wpx;
                let unpacked = if fits {
                    brewster_protocol::rows::unpack_rows(&data, n).ok()
                } else {
                    None
                };
                let Some(brewster_protocol::rows::Rows {
                    color,
                    alpha,
                    depth,
                    cost,
                }) = unpacked
                else {
                    self.fail(job, "malformed rows", tasks, attempts);
                    return Ok(());
                };
                let at = y0 * wpx;
                for (i, c) in color.iter().enumerate() {
                    a.color[at + i] = Vec3::from_array(*c);
                }
                a.alpha[at..at + n].copy_from_slice(&alpha);
                a.depth[at..at + n].copy_from_slice(&depth);
                a.cost[at..at + n].copy_from_slice(&cost);
                a.rows[y0..y0 + rows].iter_mut().for_each(|x| *x = true);
            }
            Message::ShadowPart { job, data } => {
                let Some(a) = attempts.get_mut(&job).filter(|a| a.slave == id) else {
                    if s.busy == Some(job) {
                        return Ok(());
                    }
                    self.violation(
                        id,
                        &format!("shadow texels for job {job}, which it was never given"),
                    );
                    self.orphan(id, tasks, attempts);
                    return Ok(());
                };
                if a.cancelled {
                    return Ok(());
                }
                let task = &tasks[a.task];
                let layout = work[task.field].shadow.as_ref();
                let parsed = match (layout, &a.part) {
                    (Some(l), None) => brewster_protocol::shadows::unpack(
                        &data,
                        task.region.pixels() as usize,
                        l.bins.n,
                    )
                    .ok()
                    .map(|(offsets, knots)| ShadowPart {
                        light: l.light,
                        region: task.region,
                        offsets,
                        knots,
                    }),
                    _ => None,
                };
                match parsed {
                    Some(p) => a.part = Some(p),
                    None => self.fail(job, "malformed shadow texels", tasks, attempts),
                }
            }
            Message::Done { job, stats } => {
                let was_busy = s.busy == Some(job);
                if was_busy {
                    s.busy = None;
                }
                let Some(a) = attempts.get(&job).filter(|a| a.slave == id) else {
                    if was_busy {
                        return Ok(()); // a copy cancelled in an earlier field
                    }
                    self.violation(
                        id,
                        &format!("result for job {job}, which it was never given"),
                    );
                    self.orphan(id, tasks, attempts);
                    return Ok(());
                };
                if a.cancelled {
                    attempts.remove(&job);
                    return Ok(());
                }
                if let Err(why) = validate(a) {
                    self.fail(job, &why, tasks, attempts);
                    return Ok(());
                }
                let Some(a) = attempts.remove(&job) else {
                    return Ok(());
                };
                self.complete(a, stats, work, tasks, attempts);
            }
            Message::Failed { job, message } => {
                let was_busy = s.busy == Some(job);
                if was_busy {
                    s.busy = None;
                }
                match attempts.get(&job) {
                    Some(a) if a.slave == id && a.cancelled => {
                        attempts.remove(&job);
                    }
                    Some(a) if a.slave == id => self.fail(job, &message, tasks, attempts),
                    _ if was_busy => {}
                    _ => {
                        self.violation(
                            id,
                            &format!("a failure of job {job}, which it was never given"),
                        );
                        self.orphan(id, tasks, attempts);
                    }
                }
            }
            m => {
                self.violation(id, &format!("unexpected {} from a slave", m.kind()));
                self.orphan(id, tasks, attempts);
            }
        }
        Ok(())
    }

    /// A valid result: paste it, learn from it, cancel other copies.
    fn complete(
        &mut self,
        a: Attempt,
        stats: TileStats,
        work: &mut [FieldWork],
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) {
        let task = &mut tasks[a.task];
        if task.done {
            return;
        }
        task.done = true;
        let fw = &mut work[task.field];
        if fw.shadow.is_some() {
            if let Some(p) = a.part {
                fw.parts.push(p);
            }
            if let Some(s) = self.slaves.get_mut(&a.slave) {
                s.report.busy_s += stats.wall_s;
            }
            self.cancel_copies(a.task, attempts);
            return;
        }
        let r = task.region;
        if let (Some(p), 0) = (&self.preview, task.field) {
            let rgb = brewster_output::rgb8(&a.color, fw.wire.settings.encoding);
            p.paste(
                brewster_preview::Rect {
                    x0: r.x0,
                    y0: r.y0,
                    x1: r.x1,
                    y1: r.y1,
                },
                &rgb,
            );
        }
        let f = &mut fw.frame;
        let w = r.width() as usize;
        for y in 0..r.height() as usize {
            let src = y * w;
            let dst = (r.y0 as usize + y) * f.width as usize + r.x0 as usize;
            f.color[dst..dst + w].copy_from_slice(&a.color[src..src + w]);
            f.alpha[dst..dst + w].copy_from_slice(&a.alpha[src..src + w]);
            f.depth[dst..dst + w].copy_from_slice(&a.depth[src..src + w]);
            f.cost[dst..dst + w].copy_from_slice(&a.cost[src..src + w]);
        }
        f.stats.rays += stats.rays;
        f.stats.volume_samples += stats.volume_samples;
        f.stats.samples_skipped += stats.samples_skipped;
        f.stats.geometry_tests += stats.geometry_tests;
        f.stats.blocks_loaded += stats.blocks_loaded;
        f.stats.slices_read += stats.slices_read;
        let units: f64 = a.cost.iter().map(|&c| c as f64 + BASE_COST as f64).sum();
        self.tiles.push((task.field, a.slave, units, stats.wall_s));
        if let Some(s) = self.slaves.get_mut(&a.slave) {
            s.report.tiles += 1;
            s.report.busy_s += stats.wall_s;
            if stats.wall_s > 1e-4 {
                let v = units / stats.wall_s;
                s.speed = Some(match s.speed {
                    Some(old) => 0.5 * old + 0.5 * v,
                    None => v,
                });
            }
        }
        self.cancel_copies(a.task, attempts);
    }

    /// An attempt failed: count it against the slave, re-issue the task.
    fn fail(
        &mut self,
        job: u64,
        why: &str,
        tasks: &mut [Task],
        attempts: &mut HashMap<u64, Attempt>,
    ) {
        let Some(a) = attempts.remove(&job) else {
            return;
        };
        let t = &mut tasks[a.task];
        let n = t.failures.entry(a.slave).or_default();
        *n += 1;
        t.last_error = why.to_owned();
        self.report.reissued += 1;
        tracing::warn!(slave = a.slave, job, region = ?t.region, why, failures = *n, "job failed; re-issuing");
        if *n >= 3 {
            t.excluded.insert(a.slave);
            tracing::warn!(slave = a.slave, region = ?t.region, "slave excluded from the job after three failures");
        }
        if let Some(s) = self.slaves.get_mut(&a.slave) {
            s.report.failures += 1;
            if s.busy == Some(job) {
                s.busy = None;
            }
        }
        t.planned = None;
    }

    /// A slave is gone: its attempts are re-issued (a loss is not a failure).
    fn orphan(&mut self, slave: u32, tasks: &mut [Task], attempts: &mut HashMap<u64, Attempt>) {
        let ids: Vec<u64> = attempts
            .iter()
            .filter(|(_, a)| a.slave == slave)
            .map(|(&i, _)| i)
            .collect();
        for id in ids {
            if let Some(a) = attempts.remove(&id) {
                if !a.cancelled && !tasks[a.task].done {
                    self.report.reissued += 1;
                }
            }
        }
        for t in tasks.iter_mut() {
            if t.planned == Some(slave) {
                t.planned = None;
            }
        }
    }

    fn check_heartbeats(&mut self, tasks: &mut [Task], attempts: &mut HashMap<u64, Attempt>) {
        let limit = self.cfg.heartbeat_timeout;
        let silent: Vec<u32> = self
            .slaves
            .iter()
            .filter(|(_, s)| s.last_seen.elapsed() > limit)
            .map(|(&i, _)| i)
            .collect();
        for id in silent {
            self.lose(id, &format!("no heartbeat for {limit:?}"));
            self.orphan(id, tasks, attempts);
        }
        // Every slave excluded from a task that is not done: give up on it.
        for t in tasks.iter() {
            if !t.done
                && !self.slaves.is_empty()
                && self.slaves.keys().all(|k| t.excluded.contains(k))
            {
                tracing::error!(region = ?t.region, "every slave failed the job");
            }
        }
    }
}

/// Check a finished attempt: every row arrived, every value is in range.
fn validate(a: &Attempt) -> Result<(), String> {
    if a.shadow {
        return match &a.part {
            Some(_) => Ok(()),
            None => Err("shadow-map job finished without its texels".into()),
        };
    }
    if !a.rows.iter().all(|&r| r) {
        return Err("result is missing rows".into());
    }
    if a.color.iter().any(|c| !c.is_finite())
        || a.alpha.iter().any(|&x| !(0.0..=1.0).contains(&x))
        || a.depth.iter().any(|d| d.is_nan())
    {
        return Err("result holds NaN or out-of-range values".into());
    }
    Ok(())
}

fn empty_frame(name: &str, w: u32, h: u32) -> Frame {
    let n = w as usize * h as usize;
    let mut stats = FrameStats::new(name, w, h);
    // Every stage ran on some slave, except those the scene did not call for.
    for s in brewster_render::STAGES {
        if !matches!(s, "shadow_calculation" | "write_image") {
            stats.stage(s, StageState::Ran);
        }
    }
    Frame {
        width: w,
        height: h,
        region: Region::full(w, h),
        color: vec![Vec3::ZERO; n],
        alpha: vec![0.0; n],
        depth: vec![f32::INFINITY; n],
        cost: vec![0; n],
        stats,
    }
}

/// Cut across the direction in which the volume's slices stack on screen, so each
/// region sees a few blocks; without a volume, bands of rows.
fn cut_axis(scene: &Scene, view: &View) -> Axis {
    let Some(v) = &scene.volume else {
        return Axis::Rows;
    };
    let info = v.source.info();
    let b = info.bounds();
    let c = b.center();
    let dz = Vec3::Z * (b.max.z - b.min.z).max(info.spacing.z) * 0.5;
    match (view.project(c - dz), view.project(c + dz)) {
        (Some((x0, y0, _)), Some((x1, y1, _))) if (x1 - x0).abs() > (y1 - y0).abs() => {
            Axis::Columns
        }
        _ => Axis::Rows,
    }
}

fn encode(m: &Message) -> Result<bytes::Bytes, FarmError> {
    Ok(brewster_protocol::encode(m)?)
}

static NEXT_SLAVE: AtomicU32 = AtomicU32::new(1);

async fn accept_loop(
    listener: tokio::net::TcpListener,
    acceptor: Option<tls::TlsAcceptor>,
    token: Arc<[u8]>,
    events: mpsc::Sender<Event>,
    heartbeat: Duration,
) {
    loop {
        let (sock, peer) = match listener.accept().await {
            Ok(x) => x,
            Err(e) => {
                tracing::warn!(error = %e, "accept failed");
                continue;
            }
        };
        let _ = sock.set_nodelay(true);
        let (acceptor, token, events) = (acceptor.clone(), token.clone(), events.clone());
        tokio::spawn(async move {
            if let Err(e) = serve(sock, peer, acceptor, token, events, heartbeat).await {
                tracing::warn!(%peer, error = %e, "connection refused or closed");
            }
        });
    }
}

async fn serve(
    sock: tokio::net::TcpStream,
    peer: SocketAddr,
    acceptor: Option<tls::TlsAcceptor>,
    token: Arc<[u8]>,
    events: mpsc::Sender<Event>,
    heartbeat: Duration,
) -> Result<(), brewster_protocol::WireError> {
    let io: Box<dyn Io> = match acceptor {
        Some(a) => {
            let s = tokio::time::timeout(handshake::HANDSHAKE_TIMEOUT, a.accept(sock))
                .await
                .map_err(|_| brewster_protocol::WireError::Timeout(handshake::HANDSHAKE_TIMEOUT))?
                .map_err(|e| brewster_protocol::WireError::Tls(e.to_string()))?;
            Box::new(s)
        }
        None => Box::new(sock),
    };
    let mut conn = Conn::new(io);
    let info = handshake::admit(&mut conn, &token).await?;
    let id = NEXT_SLAVE.fetch_add(1, Ordering::Relaxed);
    conn.send(&Message::Welcome { slave: id }).await?;
    let (mut send, mut recv) = conn.split();
    let (tx, mut rx) = tmpsc::unbounded_channel::<bytes::Bytes>();
    if events.send(Event::Joined { id, info, tx, peer }).is_err() {
        return Ok(());
    }
    // Writer: queued messages, and a heartbeat whenever the line has been quiet.
    let beat = (heartbeat / 4).max(Duration::from_millis(50));
    let writer = tokio::spawn(async move {
        let hb = match brewster_protocol::encode(&Message::Heartbeat) {
            Ok(b) => b,
            Err(_) => return,
        };
        loop {
            tokio::select! {
                m = rx.recv() => match m {
                    Some(b) => if send.send_encoded(b).await.is_err() { return },
                    None => return,
                },
                _ = tokio::time::sleep(beat) => {
                    if send.send_encoded(hb.clone()).await.is_err() { return }
                }
            }
        }
    });
    let reader = async {
        loop {
            match recv.recv().await {
                Ok((msg, _)) => {
                    if events.send(Event::Msg { id, msg }).is_err() {
                        break "master stopped".to_string();
                    }
                }
                Err(e) => break e.to_string(),
            }
        }
    };
    // The writer ends when the scheduler drops the slave (lost, or a protocol
    // violation): then the reader is dropped too, and the socket closes.
    let mut writer = writer;
    let reason = tokio::select! {
        r = reader => {
            writer.abort();
            r
        }
        _ = &mut writer => "dropped by the master".to_string(),
    };
    let _ = events.send(Event::Lost { id, reason });
    Ok(())
}
