//! Whole frames: for an animation with at least as many frames as slaves, each slave
//! renders whole frames — consecutive ones, so the data it was shipped for one serves
//! the next — instead of every frame waiting for its slowest region. Region splitting
//! stays for single frames, for the tail of an animation, and where a frame's data would
//! not fit in a slave's memory.

use super::*;

/// The field cameras of a frame for a scene (the calibration render asks for a smaller
/// image's).
pub type ViewsFn<'a> = &'a dyn Fn(&Scene) -> Result<Vec<View>, String>;

/// One frame of a batch: its scene, its field cameras and their names.
pub struct FrameItem<'a> {
    /// The frame's scene.
    pub scene: &'a Scene,
    /// Its fields' cameras (two for a stereo pair).
    pub views: ViewsFn<'a>,
    /// The fields' names.
    pub names: &'a [String],
}

/// Where a batch's frames go, in order, each as soon as it and those before it are
/// finished: its index in the batch and its fields.
pub type Deliver<'a> = &'a mut dyn FnMut(usize, Vec<Frame>);

/// Seconds a frame costs beyond its work (a round trip, its assembly): what the group
/// plan weighs against the tail a slow group makes.
const FRAME_OVERHEAD_S: f64 = 0.005;

impl Master {
    /// Render a batch of frames, each field bit-identical to a stand-alone render, and
    /// hand each frame to `deliver` in order as soon as it and those before it are done
    /// (so a run that stops keeps them). Frames whose voxels fit every slave's memory are
    /// shared among slave groups ([`crate::groups`]): a group of one renders whole
    /// frames, a larger group cuts each of its frames among its members, every region in
    /// core. A lone frame, or one whose data does not fit, is cut into regions among all
    /// slaves from the slices each region needs.
    pub fn render_frames(
        &mut self,
        items: &[FrameItem<'_>],
        deliver: Deliver<'_>,
    ) -> Result<(), FarmError> {
        let mut at = 0;
        while at < items.len() {
            let want = if self.report.fields.is_empty() {
                self.cfg.min_slaves.max(1)
            } else {
                1
            };
            self.wait_for_slaves(want)?;
            let rest = &items[at..];
            let n = self.shared_run(rest);
            if n == 0 {
                let it = &rest[0];
                deliver(at, self.render_fields(it.scene, it.views, it.names)?);
                at += 1;
                continue;
            }
            let base = at;
            self.render_grouped(&rest[..n], &mut |i, f| deliver(base + i, f))?;
            at += n;
        }
        Ok(())
    }

    /// How many of `items`, from the first, to share among slave groups: the run whose
    /// voxels fit every slave's memory, if it holds more than one frame (or `--split
    /// frames` says so); none with `--split regions`.
    fn shared_run(&self, items: &[FrameItem<'_>]) -> usize {
        if self.slaves.is_empty() || self.cfg.split == Split::Regions {
            return 0;
        }
        let n = items
            .iter()
            .take_while(|it| self.fits_every_slave(it.scene))
            .count();
        if n >= 2 || self.cfg.split == Split::Frames {
            n
        } else {
            0
        }
    }

    /// Whether all of `scene`'s voxels, as floats, fit in every slave's memory budget
    /// (a whole frame may look at all of them).
    pub(super) fn fits_every_slave(&self, scene: &Scene) -> bool {
        let Some(v) = &scene.volume else {
            return true;
        };
        let d = v.source.info().dims;
        let layers = if v.labels.is_some() { 2 } else { 1 };
        let bytes = (d[0] * d[1] * d[2] * 4 * layers) as u64;
        self.slaves.values().all(|s| bytes <= s.info.memory_bytes)
    }

    /// Each slave's speed for planning: measured, else its threads at the measured (or
    /// calibrated) speed per thread, else its threads.
    fn planning_speeds(&self, ids: &[u32]) -> Vec<f64> {
        let (units, threads) = self
            .slaves
            .values()
            .filter_map(|s| s.speed.map(|v| (v, s.info.threads.max(1) as f64)))
            .fold((0.0, 0.0), |(u, t), (v, n)| (u + v, t + n));
        let per_thread = if threads > 0.0 {
            units / threads
        } else {
            self.calib_speed.unwrap_or(1.0)
        };
        ids.iter()
            .map(|i| {
                let s = &self.slaves[i];
                s.speed.unwrap_or(per_thread * s.info.threads.max(1) as f64)
            })
            .collect()
    }

    /// The predicted work of a frame: the last measured cost maps of its fields, else a
    /// uniform map of its size.
    fn predicted_units(&self, it: &FrameItem<'_>) -> f64 {
        let (w, h) = (it.scene.settings.width, it.scene.settings.height);
        (0..it.names.len())
            .map(|k| match self.costs.get(&k) {
                Some(m) if (m.width, m.height) == (w, h) => m.sum(&Region::full(w, h)),
                _ => (w as f64) * (h as f64) * BASE_COST as f64,
            })
            .sum()
    }

    /// Render `items` shared among slave groups: the plan with the least predicted
    /// makespan (`--split frames`: every slave alone), each group given a consecutive run
    /// of frames in proportion to what the plan has it do (the data and shadow maps it
    /// holds serve the next), an idle slave taking work planned for a busy one; each
    /// frame delivered in order. In core, each slave builds the shadow maps its frames
    /// need itself and keeps them while lights and data stay, so no shadow pass waits
    /// between frames.
    fn render_grouped(
        &mut self,
        items: &[FrameItem<'_>],
        deliver: Deliver<'_>,
    ) -> Result<(), FarmError> {
        let start = Instant::now();
        self.shadow = None;
        let ids: Vec<u32> = self.slaves.keys().copied().collect();
        let plan = |m: &Self| {
            let speeds = m.planning_speeds(&ids);
            let costs: Vec<f64> = items.iter().map(|it| m.predicted_units(it)).collect();
            let groups: Vec<Vec<u32>> = if m.cfg.split == Split::Frames {
                ids.iter().map(|&i| vec![i]).collect()
            } else {
                let plan = crate::groups::plan_groups(&costs, &speeds, FRAME_OVERHEAD_S);
                plan.groups
                    .iter()
                    .map(|g| g.iter().map(|&k| ids[k]).collect())
                    .collect()
            };
            (speeds, costs, groups)
        };
        let (mut speeds, mut costs, mut groups) = plan(self);
        // Frames cut among a group follow a cost map: without one of this size, the first
        // frame's calibration gives it (and the plan is made again with it).
        let first = &items[0];
        let (w, h) = (first.scene.settings.width, first.scene.settings.height);
        let known = self
            .costs
            .get(&0)
            .is_some_and(|m| (m.width, m.height) == (w, h));
        if groups.iter().any(|g| g.len() > 1) && !known {
            self.calibrate(first.scene, first.views, first.names)?;
            (speeds, costs, groups) = plan(self);
        }
        let owner = frame_owners(&costs, &groups, &ids, &speeds);
        tracing::info!(
            frames = items.len(),
            groups = groups.len(),
            largest = groups.iter().map(Vec::len).max().unwrap_or(0),
            "frames shared among slave groups"
        );
        let mut specs = Vec::new();
        // Per spec, its frame; per frame, its fields as they finish.
        let mut of_spec = Vec::new();
        let mut fields: Vec<Vec<Option<Frame>>> = Vec::with_capacity(items.len());
        for (i, it) in items.iter().enumerate() {
            let group = &groups[owner[i]];
            let views = (it.views)(it.scene).map_err(FarmError::Views)?;
            fields.push(vec![None; views.len()]);
            for (key, (view, name)) in views.iter().zip(it.names).enumerate() {
                of_spec.push((i, key));
                let (whole, group) = match group.as_slice() {
                    [one] => (Some(*one), None),
                    _ => (None, Some(group.clone())),
                };
                specs.push(FieldSpec {
                    scene: it.scene,
                    view: *view,
                    name: name.clone(),
                    key,
                    whole,
                    group,
                    all_data: false,
                });
            }
        }
        let mut next = 0;
        let mut finished = |k: usize, frame: &Frame| {
            let (i, key) = of_spec[k];
            let mut f = frame.clone();
            f.stats.wall_s = start.elapsed().as_secs_f64();
            fields[i][key] = Some(f);
            while next < fields.len() && fields[next].iter().all(Option::is_some) {
                deliver(next, fields[next].drain(..).flatten().collect());
                next += 1;
            }
        };
        self.run(&specs, false, &mut finished, true)?;
        Ok(())
    }
}

/// Which group each frame is planned for: consecutive runs, each group's run as long as
/// the number of frames it takes when every group, as it comes free, takes the next.
fn frame_owners(costs: &[f64], groups: &[Vec<u32>], ids: &[u32], speeds: &[f64]) -> Vec<usize> {
    let speed: Vec<f64> = groups
        .iter()
        .map(|g| {
            g.iter()
                .map(|s| speeds[ids.iter().position(|i| i == s).unwrap_or(0)])
                .sum::<f64>()
                .max(1e-12)
        })
        .collect();
    let mut free = vec![0.0f64; groups.len()];
    let mut count = vec![0usize; groups.len()];
    for &c in costs {
        let k = (0..groups.len())
            .min_by(|&a, &b| free[a].total_cmp(&free[b]))
            .unwrap_or(0);
        free[k] += FRAME_OVERHEAD_S + c / speed[k];
        count[k] += 1;
    }
    count
        .iter()
        .enumerate()
        .flat_map(|(k, &n)| std::iter::repeat_n(k, n))
        .collect()
}
