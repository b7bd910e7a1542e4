//! The scheduler's state: events from the network, each slave's mirror (what it holds,
//! its speed, its work), tasks and their attempts, the regions of a field.

use super::*;

pub(super) enum Event {
    Joined {
        id: u32,
        info: SlaveInfo,
        tx: tmpsc::Sender<bytes::Bytes>,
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

pub(super) struct SlaveState {
    pub(super) info: SlaveInfo,
    /// Its writer's queue (bounded: [`SEND_QUEUE`]).
    pub(super) tx: tmpsc::Sender<bytes::Bytes>,
    pub(super) last_seen: Instant,
    /// Work units per second, damped.
    pub(super) speed: Option<f64>,
    /// Volume id → slice → last use stamp (the mirror of the slave's store).
    pub(super) held: HashMap<(u64, u32), u64>,
    pub(super) held_bytes: u64,
    pub(super) slice_bytes: HashMap<(u64, u32), u64>,
    pub(super) ever: HashSet<(u64, u32)>,
    pub(super) volumes: HashSet<u64>,
    pub(super) shapes: HashSet<u64>,
    /// The attempt it is working on.
    pub(super) busy: Option<u64>,
    /// A whole frame sent while it works on another, so that it starts at once when that
    /// one is done (no round trip between frames).
    pub(super) queued: Option<u64>,
    pub(super) report: SlaveReport,
    /// The shadow maps it was told of, and the (light, tile) pairs it holds of them.
    pub(super) maps: Option<u64>,
    pub(super) map_tiles: HashSet<(u32, u32)>,
    /// The shadow inputs of the last whole frame it was sent: its renderer keeps those
    /// maps (forgotten when it is lit with the master's tiles again).
    pub(super) own_maps: Option<ShadowInputs>,
}

impl SlaveState {
    /// Whether `job` is the one it works on or the one queued behind it.
    pub(super) fn has(&self, job: u64) -> bool {
        self.busy == Some(job) || self.queued == Some(job)
    }

    /// It reported `job` done or failed: the job queued behind it, if any, is now the
    /// one it works on, and is returned (its clock starts now).
    pub(super) fn finished(&mut self, job: u64) -> Option<u64> {
        if self.busy == Some(job) {
            self.busy = self.queued.take();
            return self.busy;
        } else if self.queued == Some(job) {
            self.queued = None;
        }
        None
    }
}

/// A region of a field to be rendered.
pub(super) struct Task {
    pub(super) field: usize,
    pub(super) region: Region,
    pub(super) needs: RegionNeeds,
    pub(super) planned: Option<u32>,
    pub(super) predicted: f64,
    /// Predicted work units.
    pub(super) units: f64,
    pub(super) done: bool,
    pub(super) failures: HashMap<u32, u32>,
    pub(super) excluded: HashSet<u32>,
    pub(super) last_error: String,
    /// Per shadow-casting light: the map tiles the region looks up.
    pub(super) tiles: Vec<(u32, Vec<u32>)>,
    /// A whole frame ([`brewster_protocol::Job::whole`]): its needs are every slice.
    pub(super) whole: bool,
    /// A region rendered in core from every slice (also `Job::whole` on the wire), not
    /// a whole frame to the scheduler.
    pub(super) in_core: bool,
    /// Part of an animation's plan (a whole frame, or a region of a group's frame): the
    /// next one may be queued behind it on its slave, and they are taken in order.
    pub(super) queueable: bool,
}

impl Task {
    /// A task planned for `slave` (of planned speed `speed`) with `units` of predicted work.
    pub(super) fn planned(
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
            whole: false,
            in_core: false,
            queueable: false,
        }
    }
}

/// `items` (each with its size in bytes) batched into messages of about
/// [`CHUNK_BYTES`] each by `make`.
pub(super) fn chunked<T>(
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
pub(super) fn live_regions(ids: &[u32], regions: &[Region]) -> Vec<(u32, Region)> {
    ids.iter()
        .zip(regions)
        .filter(|(_, r)| r.pixels() > 0)
        .map(|(&i, &r)| (i, r))
        .collect()
}

/// One dispatch of a task to a slave.
pub(super) struct Attempt {
    pub(super) task: usize,
    pub(super) slave: u32,
    pub(super) started: Instant,
    pub(super) cancelled: bool,
    pub(super) rows: Vec<bool>,
    pub(super) color: Vec<Vec3>,
    pub(super) alpha: Vec<f32>,
    pub(super) depth: Vec<f32>,
    pub(super) cost: Vec<u32>,
    /// A shadow-map job's texels, once they arrived.
    pub(super) part: Option<ShadowPart>,
    pub(super) shadow: bool,
}

/// A field to render: its scene and camera, its name, the key of its cost map (its
/// index among its frame's fields), and the slave rendering it whole, if one does.
pub(super) struct FieldSpec<'a> {
    pub(super) scene: &'a Scene,
    pub(super) view: View,
    pub(super) name: String,
    pub(super) key: usize,
    pub(super) whole: Option<u32>,
    /// The slave group it is cut among, each region rendered in core (an animation's
    /// frame shared by a group, [`crate::groups`]).
    pub(super) group: Option<Vec<u32>>,
    /// Its regions rendered in core from the whole volume (`set_whole_data_regions`).
    pub(super) all_data: bool,
}

/// A field being rendered (or a light's shadow map, when `shadow` is set).
pub(super) struct FieldWork {
    pub(super) wire: brewster_protocol::SceneWire,
    pub(super) view: View,
    pub(super) name: String,
    /// Its cost map's key (its index among its frame's fields).
    pub(super) key: usize,
    pub(super) frame: Frame,
    pub(super) shadow: Option<ShadowLayout>,
    pub(super) parts: Vec<ShadowPart>,
    /// What its shadow maps are built from, when a light casts shadows (a whole frame's
    /// slave builds them, or reuses those of its previous frame).
    pub(super) shadow_inputs: Option<ShadowInputs>,
    /// Its `shadow_calculation` stage was recorded (at its first dispatch).
    pub(super) shadow_told: bool,
    /// The slave group it is cut among, if it is a group's frame (its cuts are made
    /// again from the latest measured costs until its first region starts).
    pub(super) group: Option<Vec<u32>>,
    /// The direction its regions are cut across.
    pub(super) axis: Axis,
}

/// The shadow maps the farm built, with what they were built from.
pub(super) struct ShadowState {
    pub(super) id: u64,
    pub(super) inputs: ShadowInputs,
    pub(super) maps: Vec<(ShadowLayout, Arc<ShadowMap>)>,
}

/// Cut across the direction in which the volume's slices stack on screen, so each
/// region sees a few blocks; without a volume, bands of rows.
pub(super) fn cut_axis(scene: &Scene, view: &View) -> Axis {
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Items are batched in order, each batch closed once it reaches `CHUNK_BYTES`,
    /// the remainder in a last batch; nothing is lost or repeated.
    #[test]
    fn chunks_close_at_the_chunk_size_and_keep_every_item_in_order() {
        let sizes = [CHUNK_BYTES / 2, CHUNK_BYTES / 2, 10, CHUNK_BYTES, 1, 2];
        let batches = chunked(sizes.iter().enumerate().map(|(i, &n)| (i as u32, n)), |v| {
            Message::Drop {
                volume: 0,
                slices: v,
            }
        });
        let got: Vec<Vec<u32>> = batches
            .into_iter()
            .map(|m| match m {
                Message::Drop { slices, .. } => slices,
                other => panic!("unexpected message {other:?}"),
            })
            .collect();
        assert_eq!(got, vec![vec![0, 1], vec![2, 3], vec![4, 5]]);
        assert!(chunked(Vec::<(u32, usize)>::new(), |v| Message::Drop {
            volume: 0,
            slices: v
        })
        .is_empty());
    }

    /// A split's empty regions are dropped with their slaves; the others keep theirs.
    #[test]
    fn live_regions_drop_the_empty_ones() {
        let r = |x0, x1| Region {
            x0,
            y0: 0,
            x1,
            y1: 4,
        };
        let live = live_regions(&[7, 8, 9], &[r(0, 5), r(5, 5), r(5, 9)]);
        assert_eq!(live, vec![(7, r(0, 5)), (9, r(5, 9))]);
    }

    /// Regions are cut across the way the slices stack on screen: the demo head seen
    /// upright stacks them vertically (bands of rows), rolled a quarter turn
    /// horizontally (columns); without a volume, rows.
    #[test]
    fn regions_are_cut_across_the_stacking_of_the_slices() {
        let mut scene = brewster_scene::demo();
        let view = |s: &Scene| s.camera.view(64, 64).unwrap();
        assert_eq!(cut_axis(&scene, &view(&scene)), Axis::Rows);
        scene.camera.roll_deg = 90.0;
        assert_eq!(cut_axis(&scene, &view(&scene)), Axis::Columns);
        scene.volume = None;
        assert_eq!(cut_axis(&scene, &view(&scene)), Axis::Rows);
    }
}
