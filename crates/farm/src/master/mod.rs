//! The master (DESIGN §5): accepts and authenticates slaves, and renders fields by
//! cutting them into regions, shipping what each region needs, dispatching, collecting
//! and reassembling. Network I/O runs on a small tokio runtime (one reader and one writer
//! task per slave); the scheduler is a plain loop on the caller's thread that consumes
//! their events, so its decisions are easy to follow and to test.
//!
//! The master's API and its run loop are here; the reports it returns are `reports`, the
//! scheduler's state (tasks, attempts, slaves) `state`, choosing and sending work
//! `schedule`, handling what slaves send and lose `events`, the distributed shadow pass
//! `shadow`, the listening socket and per-slave connections `net`.

mod events;
mod frames;
mod net;
mod reports;
mod schedule;
mod shadow;
mod state;
#[cfg(test)]
mod tests;

pub use frames::{Deliver, FrameItem, ViewsFn};

use net::*;
pub use reports::{FarmReport, FieldReport, ShadowReport, SlaveReport};
use state::*;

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
    /// How frames are shared among the slaves.
    pub split: Split,
}

/// How the master shares an animation's frames among its slaves.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Split {
    /// Where the data fits, an animation's frames shared among slave groups chosen by
    /// predicted makespan ([`crate::groups`]); a lone frame cut into regions.
    #[default]
    Auto,
    /// Every frame cut into regions, one per slave.
    Regions,
    /// Whole frames wherever the data fits (a lone frame goes to one slave).
    Frames,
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
            split: Split::Auto,
        }
    }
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
    /// Predicted units and seconds (dispatch to result) of the tasks finished in the
    /// current schedule: the pace a straggler is measured against.
    pace: (f64, f64),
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
    /// Ship the whole volume to every slave it fits and have each render its region in
    /// core, with shadow maps of its own (`set_whole_data_regions`).
    whole_data: bool,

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
        Ok(Master::assemble(rt, addr, erx, cfg))
    }

    /// A master over its runtime and the receiving end of its slaves' events.
    fn assemble(
        rt: tokio::runtime::Runtime,
        addr: SocketAddr,
        events: mpsc::Receiver<Event>,
        cfg: MasterConfig,
    ) -> Master {
        Master {
            rt,
            addr,
            events,
            cfg,
            slaves: BTreeMap::new(),
            gone: Vec::new(),
            registry: Registry::default(),
            next_job: 1,
            stamp: 0,
            costs: HashMap::new(),
            report: FarmReport::default(),
            pace: (0.0, 0.0),
            tiles: Vec::new(),
            calibrator: None,
            calib_speed: None,
            shadow: None,
            next_maps: 1,
            preview: None,
            whole_data: false,
            started: Instant::now(),
        }
    }

    /// The address slaves connect to (the bound port when listening on port 0).
    pub fn local_addr(&self) -> SocketAddr {
        self.addr
    }

    /// Slaves connected now.
    pub fn slave_count(&self) -> usize {
        self.slaves.len()
    }

    /// The slaves frames are planned for: those connected, or as many as the first frame
    /// waits for.
    pub fn planned_slaves(&self) -> usize {
        self.slaves.len().max(self.cfg.min_slaves).max(1)
    }

    /// Keep only the last `keep` frames' reports (a viewer renders frames without end).
    pub fn forget_fields(&mut self, keep: usize) {
        let n = self.report.fields.len().saturating_sub(keep);
        self.report.fields.drain(..n);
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
                let _ = s.tx.try_send(bye.clone());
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
        let full_views = views(scene).map_err(FarmError::Views)?;
        self.calibrate(scene, views, names)?;
        // With the whole volume on every slave, each builds its maps itself (the run
        // records whether it did), and no distributed shadow pass runs.
        let all_data = self.whole_data && self.fits_every_slave(scene);
        let shadows = if all_data {
            self.shadow = None;
            None
        } else {
            Some(self.shadow_pass(scene, &names[0])?)
        };
        let specs: Vec<FieldSpec> = full_views
            .iter()
            .zip(names)
            .enumerate()
            .map(|(key, (view, name))| FieldSpec {
                scene,
                view: *view,
                name: name.clone(),
                key,
                whole: None,
                group: None,
                all_data,
            })
            .collect();
        let mut frames = self.run(&specs, false, &mut |_, _| {}, false)?;
        if let Some(shadows) = shadows {
            for f in &mut frames {
                f.stats.stage("shadow_calculation", shadows);
            }
        }
        Ok(frames)
    }

    /// Calibration: fields with no cost map of this size are first rendered at a quarter
    /// of the resolution on the master (from its own copy of the data: nothing crosses the
    /// network for it), stretched to full size; that gives the cost map the first real
    /// split follows, and the speed per thread slaves are assumed to have until measured.
    fn calibrate(
        &mut self,
        scene: &Scene,
        views: &dyn Fn(&Scene) -> Result<Vec<View>, String>,
        names: &[String],
    ) -> Result<(), FarmError> {
        let (w, h) = (scene.settings.width, scene.settings.height);
        let fields = names.len();
        let need_cal: Vec<usize> = (0..fields)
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
                    split: "regions",
                    regions: Vec::new(),
                    wall_s: t.elapsed().as_secs_f64(),
                    volume_bytes: 0,
                    units,
                    ideal_s: 0.0,
                });
            }
        }
        Ok(())
    }

    /// Where the volume fits every slave, ship all of it once and have each slave render
    /// its region of a frame in core (thick blocks, its own shadow maps) instead of from
    /// the slices its region needs: more data shipped once, each frame after it faster —
    /// what an interactive viewer, frame after frame of the same data, wants. The
    /// pixels are the same either way.
    pub fn set_whole_data_regions(&mut self, on: bool) {
        self.whole_data = on;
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

    /// Render the fields `specs` describe: each cut into regions for the slaves, or
    /// (where a spec names a slave) rendered whole by that slave; `finished(k, frame)`
    /// hears of each field as soon as it is whole.
    /// With `release`, a field's pixels are dropped once `finished` has had them (its
    /// returned frame keeps only its statistics): a long batch then holds only the frames
    /// in flight.
    fn run(
        &mut self,
        specs: &[FieldSpec<'_>],
        calibration: bool,
        finished: &mut dyn FnMut(usize, &Frame),
        release: bool,
    ) -> Result<Vec<Frame>, FarmError> {
        let start = Instant::now();
        let mut work: Vec<FieldWork> = Vec::with_capacity(specs.len());
        for sp in specs {
            let (w, h) = (sp.scene.settings.width, sp.scene.settings.height);
            work.push(FieldWork {
                wire: self.registry.wire(sp.scene)?,
                view: sp.view,
                name: sp.name.clone(),
                key: sp.key,
                frame: {
                    let mut f = empty_frame(&sp.name, w, h);
                    f.stats.describe(sp.scene);
                    f
                },
                shadow: None,
                parts: Vec::new(),
                shadow_inputs: sp
                    .scene
                    .lights
                    .iter()
                    .any(|l| l.casts_shadows())
                    .then(|| ShadowInputs::of(sp.scene)),
                shadow_told: false,
                group: sp.group.clone().filter(|_| !calibration),
                axis: cut_axis(sp.scene, &sp.view),
            });
        }
        let (ids, speeds) = self.planned_speeds(calibration);
        let all_data = |sp: &FieldSpec| sp.all_data && !calibration;
        let mut tasks = Vec::new();
        let mut field_reports = Vec::new();
        for (k, (fw, sp)) in work.iter().zip(specs).enumerate() {
            let scene = sp.scene;
            let (w, h) = (scene.settings.width, scene.settings.height);
            let map = match (calibration, self.costs.get(&sp.key)) {
                (false, Some(m)) if (m.width, m.height) == (w, h) => m.clone(),
                _ => CostMap::uniform(w, h),
            };
            let live = match (sp.whole, &sp.group) {
                (Some(slave), _) => vec![(slave, Region::full(w, h))],
                (None, Some(group)) => {
                    let v: Vec<f64> = group
                        .iter()
                        .map(|g| speeds[ids.iter().position(|i| i == g).unwrap_or(0)])
                        .collect();
                    live_regions(group, &partition(&map, &v, cut_axis(scene, &fw.view)))
                }
                (None, None) => {
                    live_regions(&ids, &partition(&map, &speeds, cut_axis(scene, &fw.view)))
                }
            };
            let rs: Vec<Region> = live.iter().map(|x| x.1).collect();
            let whole = sp.whole.is_some();
            let grouped = sp.group.is_some() && !calibration;
            let in_core = all_data(sp) || grouped;
            let needs = if whole || in_core {
                // In core, the slave reads every slice of the volume, and its shadow maps
                // may see every object: no footprints to work out.
                let nz = scene.volume.as_ref().map_or(0, |v| v.source.info().dims[2]);
                let all = RegionNeeds {
                    slices: (0..nz).collect(),
                    objects: (0..scene.objects.len()).collect(),
                };
                vec![all; live.len()]
            } else {
                region_needs(scene, &fw.view, &rs, &self.cfg.options.into())?
            };
            for ((slave, region), needs) in live.iter().zip(needs) {
                let sp = speeds[ids.iter().position(|i| i == slave).unwrap_or(0)];
                let tiles = match (&self.shadow, calibration || in_core) {
                    (Some(st), false) => st
                        .maps
                        .iter()
                        .map(|(l, _)| (l.light as u32, shadow_tiles(scene, &fw.view, *region, l)))
                        .collect(),
                    _ => Vec::new(),
                };
                let mut task = Task::planned(k, *region, needs, *slave, map.sum(region), sp, tiles);
                task.whole = whole;
                task.in_core = in_core && !whole;
                task.queueable = whole || grouped;
                tasks.push(task);
            }
            field_reports.push(FieldReport {
                name: fw.name.clone(),
                calibration,
                split: match (whole, grouped) {
                    (true, _) => "frame",
                    (false, true) => "group",
                    (false, false) => "regions",
                },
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
        self.schedule(&mut work, &mut tasks, finished, release)?;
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
            // The regions as rendered (a group's frame may have been cut again).
            let final_regions: Vec<Region> = tasks
                .iter()
                .filter(|t| t.field == k)
                .map(|t| t.region)
                .collect();
            if final_regions.len() == r.regions.len() {
                for (planned, region) in r.regions.iter_mut().zip(final_regions) {
                    planned.1 = region;
                }
            }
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
            for (fw, sp) in work.iter().zip(specs) {
                if fw.frame.cost.is_empty() {
                    continue; // released: its costs were kept when it was handed over
                }
                let (w, h) = (fw.frame.width, fw.frame.height);
                let mut m = CostMap::uniform(w, h);
                m.paste(&Region::full(w, h), &fw.frame.cost);
                self.costs.insert(sp.key, m);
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

/// A field's frame before any region arrived: its statistics, no pixels yet
/// ([`ensure_pixels`] makes them when the first region is pasted).
fn empty_frame(name: &str, w: u32, h: u32) -> Frame {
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
        color: Vec::new(),
        alpha: Vec::new(),
        depth: Vec::new(),
        cost: Vec::new(),
        stats,
    }
}

/// Give a field's frame its pixels (nothing covered yet: no colour, no coverage, no depth).
fn ensure_pixels(f: &mut Frame) {
    let n = f.width as usize * f.height as usize;
    if f.color.len() != n {
        f.color = vec![Vec3::ZERO; n];
        f.alpha = vec![0.0; n];
        f.depth = vec![f32::INFINITY; n];
        f.cost = vec![0; n];
    }
}

/// Drop a delivered field's pixels, keeping its statistics.
fn release_pixels(f: &mut Frame) {
    f.color = Vec::new();
    f.alpha = Vec::new();
    f.depth = Vec::new();
    f.cost = Vec::new();
}
