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

impl Master {
    /// Render a batch of frames, each field bit-identical to a stand-alone render, and
    /// hand each frame to `deliver` in order as soon as it and those before it are done
    /// (so a run that stops keeps them): whole frames spread over the slaves where the
    /// batch has at least a frame per slave, its frames share their shadow maps, and
    /// each frame's voxels fit in every slave's memory; otherwise frame by frame, each
    /// split into regions.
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
            let group = self.whole_frame_group(rest);
            if group == 0 {
                let it = &rest[0];
                deliver(at, self.render_fields(it.scene, it.views, it.names)?);
                at += 1;
                continue;
            }
            let base = at;
            self.render_whole(&rest[..group], &mut |i, f| deliver(base + i, f))?;
            at += group;
        }
        Ok(())
    }
    /// How many of `items`, from the first, to render as whole frames: the run whose
    /// voxels fit every slave's memory, if it holds at least a frame per slave (or
    /// `--split frames` says so); none with `--split regions`.
    fn whole_frame_group(&self, items: &[FrameItem<'_>]) -> usize {
        let slaves = self.slaves.len();
        if slaves == 0 {
            return 0;
        }
        if self.cfg.split == Split::Regions {
            return 0;
        }
        let n = items
            .iter()
            .take_while(|it| self.fits_every_slave(it.scene))
            .count();
        if n >= slaves || self.cfg.split == Split::Frames {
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

    /// Render `items` as whole frames: consecutive frames planned for the same slave,
    /// an idle slave taking frames planned for a busy one; each frame delivered in order.
    /// Each slave builds the shadow maps its frames need itself, from the data it holds
    /// (kept while lights and data stay, as a stand-alone render keeps them), so no
    /// shadow pass waits between frames.
    fn render_whole(
        &mut self,
        items: &[FrameItem<'_>],
        deliver: Deliver<'_>,
    ) -> Result<(), FarmError> {
        let start = Instant::now();
        self.shadow = None;
        let ids: Vec<u32> = self.slaves.keys().copied().collect();
        let mut specs = Vec::new();
        // Per spec, its frame; per frame, its fields as they finish.
        let mut owner = Vec::new();
        let mut fields: Vec<Vec<Option<Frame>>> = Vec::with_capacity(items.len());
        for (i, it) in items.iter().enumerate() {
            let slave = ids[i * ids.len() / items.len()];
            let views = (it.views)(it.scene).map_err(FarmError::Views)?;
            fields.push(vec![None; views.len()]);
            for (key, (view, name)) in views.iter().zip(it.names).enumerate() {
                owner.push((i, key));
                specs.push(FieldSpec {
                    scene: it.scene,
                    view: *view,
                    name: name.clone(),
                    key,
                    whole: Some(slave),
                    all_data: false,
                });
            }
        }
        let mut next = 0;
        let mut finished = |k: usize, frame: &Frame| {
            let (i, key) = owner[k];
            let mut f = frame.clone();
            f.stats.wall_s = start.elapsed().as_secs_f64();
            fields[i][key] = Some(f);
            while next < fields.len() && fields[next].iter().all(Option::is_some) {
                deliver(next, fields[next].drain(..).flatten().collect());
                next += 1;
            }
        };
        self.run(&specs, false, &mut finished)?;
        Ok(())
    }
}
