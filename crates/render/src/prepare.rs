//! Global_Update's products: the scene turned into what the trace reads directly —
//! float voxels, cell and material tables, lights and objects with their roles.

use crate::preint::TfTable;
use crate::shadow::{DeepBins, ShadowMap};
use crate::slabs::BlockPlan;
use brewster_geometry::Object;
use brewster_math::{Aabb, Vec3};
use brewster_scene::{
    BoundaryEmphasis, Classification, DepthCue, Gradient, Interpolation, LightKind, MaterialId,
    Role, Scene, Shading, Texture, VolumeInfo,
};
use std::sync::atomic::AtomicU64;
use std::sync::Arc;

/// A material as the trace needs it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct MaterialInfo {
    pub color: Vec3,
    /// Volume extinction per world unit.
    pub sigma: f32,
    /// Surface opacity per crossing.
    pub surface_alpha: f32,
    pub phong: bool,
    pub ambient: f32,
    pub diffuse: f32,
    pub specular: f32,
    pub shininess: f32,
    /// The shininess when it is a whole number up to 4096 (highlights by `powi`).
    pub whole_shininess: Option<i32>,
}

/// A classification cell as the trace needs it.
#[derive(Clone, Copy, Debug)]
pub(crate) struct CellInfo {
    pub material: MaterialId,
    /// Extinction of the cell's material (0 for empty).
    pub sigma: f32,
    /// Opacity of one full sample step.
    pub alpha_step: f32,
}

/// The classified volume's geometry and tables (index space: voxel centres at
/// integers). The voxels themselves live in a [`crate::window::Window`] of resident
/// slices.
#[derive(Debug)]
pub(crate) struct PreparedVolume {
    pub info: VolumeInfo,
    pub inv_spacing: Vec3,
    /// What turns an index-space gradient's direction into a world-space one without
    /// over- or underflow: `inv_spacing` over its largest component.
    pub normal_scale: Vec3,
    /// The grid's axes, for interpolation.
    pub axes: [crate::lattice::Axis; 3],
    /// The same axes side by side (the packed voxels' corner lookup).
    pub lattice: crate::lattice::Lattice,
    pub bounds: Aabb,
    pub class: Classification,
    pub interp: Interpolation,
    pub cells: Vec<CellInfo>,
    pub has_labels: bool,
    /// Where the prepared data came from, to decide reuse across frames.
    pub key: VolumeKey,
    /// A transfer function's lookup table, when the classification is one.
    pub tf: Option<TfTable>,
    /// Its pre-integration for the scene's step, when the scene asks for it.
    pub pre: Option<crate::preint::PreIntegral>,
    /// Per cell, the colour and opacity a projection (MIP, MinIP, average) shows for a
    /// value in it: its material's colour and opacity (a transfer function's come from
    /// its table, [`Self::projected`]).
    pub shown: Vec<(Vec3, f32)>,
    /// A transfer function's unit distance (its opacities are over it).
    pub unit: f32,
}

/// Identity of a volume layer's inputs: same sources (by pointer), same classification.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct VolumeKey {
    source: usize,
    labels: usize,
    class: Classification,
    interp: Interpolation,
    step: f32,
    preintegration: bool,
    projection: bool,
    materials: Vec<(u32, u32)>,
}

pub(crate) fn volume_key(scene: &Scene, step: f32) -> Option<VolumeKey> {
    let v = scene.volume.as_ref()?;
    Some(VolumeKey {
        source: Arc::as_ptr(&v.source) as *const () as usize,
        labels: v
            .labels
            .as_ref()
            .map_or(0, |l| Arc::as_ptr(l) as *const () as usize),
        class: v.classification.clone(),
        interp: v.interpolation,
        step,
        preintegration: scene.settings.preintegration,
        projection: scene.settings.blend != brewster_scene::Blend::Composite,
        materials: scene
            .materials
            .iter()
            .map(|m| (m.opacity.to_bits(), m.unit_distance.to_bits()))
            .collect(),
    })
}

impl PreparedVolume {
    pub fn new(
        scene: &Scene,
        materials: &[MaterialInfo],
        step: f32,
        key: VolumeKey,
    ) -> Option<Self> {
        let v = scene.volume.as_ref()?;
        let info = v.source.info();
        let class = v.classification.clone();
        let tf = class.transfer_function().map(TfTable::new);
        let pre = tf
            .as_ref()
            .filter(|_| scene.settings.preintegration)
            .map(|t| crate::preint::PreIntegral::new(t, step));
        let cells = (0..class.cell_count() as u32)
            .map(|c| {
                let m = class.cell_material(c);
                let sigma = match &tf {
                    // A transfer function's cells are its zero and non-zero stretches.
                    Some(t) if m != brewster_scene::EMPTY => t.max_sigma,
                    Some(_) => 0.0,
                    None => materials.get(m as usize).map_or(0.0, |i| i.sigma),
                };
                CellInfo {
                    material: m,
                    sigma,
                    alpha_step: 1.0 - brewster_math::exp(-sigma * step),
                }
            })
            .collect();
        let shown = (0..class.cell_count() as u32)
            .map(|c| match class.cell_material(c) {
                brewster_scene::EMPTY => (Vec3::ZERO, 0.0),
                m => scene
                    .materials
                    .iter()
                    .nth(m as usize)
                    .map_or((Vec3::ZERO, 0.0), |m| (m.color, m.opacity)),
            })
            .collect();
        let unit = class.transfer_function().map_or(1.0, |t| t.unit_distance);
        let inv_spacing = Vec3::ONE / info.spacing;
        Some(PreparedVolume {
            info,
            inv_spacing,
            normal_scale: inv_spacing / inv_spacing.max_element(),
            axes: info.dims.map(crate::lattice::Axis::new),
            lattice: crate::lattice::Lattice::new(info.dims),
            bounds: info.bounds(),
            class,
            interp: v.interpolation,
            cells,
            has_labels: v.labels.is_some(),
            key,
            tf,
            pre,
            shown,
            unit,
        })
    }

    /// The colour and opacity a projection shows for `value`: a transfer function's at
    /// that value (its opacity over its unit distance), else its cell's material's.
    pub fn projected(&self, value: f32) -> (Vec3, f32) {
        match &self.tf {
            Some(t) => {
                let (sigma, c) = t.lookup(value);
                (c, 1.0 - (-sigma * self.unit).exp())
            }
            None => self
                .shown
                .get(self.class.cell(value) as usize)
                .copied()
                .unwrap_or((Vec3::ZERO, 0.0)),
        }
    }

    /// Whether the scene projects its volume (MIP, MinIP, average): its blocks' BSP
    /// trees then keep value ranges, whichever pass builds them first.
    pub fn projected_scene(&self) -> bool {
        self.key.projection
    }

    /// The cell info of cell `c` (empty for unknown cells).
    #[inline]
    pub fn cell(&self, c: u32) -> CellInfo {
        self.cells.get(c as usize).copied().unwrap_or(CellInfo {
            material: 0,
            sigma: 0.0,
            alpha_step: 0.0,
        })
    }
}

/// How a light reaches a point.
#[derive(Clone, Copy, Debug)]
pub(crate) enum LightDir {
    /// Towards the light, fixed.
    Fixed(Vec3),
    /// A point light's position.
    Point(Vec3),
    /// Towards the eye.
    Head,
}

/// Where a light's shadows come from (set by Shadow_Calculation).
#[derive(Clone, Debug)]
pub(crate) enum LightShadow {
    /// The light casts none.
    None,
    /// Its deep shadow map.
    Map(Arc<ShadowMap>),
    /// Exact shadow rays through the resident volume.
    Rays,
}

/// A light with its colour scaled by intensity.
#[derive(Clone, Debug)]
pub(crate) struct PreparedLight {
    pub dir: LightDir,
    pub color: Vec3,
    /// The scene asked for its shadows.
    pub wants_shadows: bool,
    pub shadow: LightShadow,
}

impl PreparedLight {
    /// True when the light's contribution is scaled by a visibility.
    #[inline]
    pub fn casts_shadows(&self) -> bool {
        !matches!(self.shadow, LightShadow::None)
    }
}

/// An object as the trace needs it.
#[derive(Clone, Debug)]
pub(crate) struct PreparedObject {
    pub object: Arc<dyn Object>,
    pub bounds: Aabb,
    pub material: MaterialId,
    /// Bit of this object in the cut masks, if it is a cutting object.
    pub cut_bit: u64,
}

/// A cutting object: the materials it allows inside it.
#[derive(Clone, Debug)]
pub(crate) struct PreparedCut {
    pub object: Arc<dyn Object>,
    pub bounds: Aabb,
    pub allow: Vec<bool>,
}

/// Everything that does not depend on the volume: materials, lights, objects, cuts.
#[derive(Debug)]
pub(crate) struct PreparedScene {
    pub materials: Vec<MaterialInfo>,
    pub lights: Vec<PreparedLight>,
    /// Objects whose surfaces are drawn.
    pub surfaces: Vec<PreparedObject>,
    pub cuts: Vec<PreparedCut>,
    pub background: Vec3,
    pub min_transmittance: f32,
    /// Sample distance in world units.
    pub step: f32,
    /// Masks of all surfaces and cutting objects (the first 64), and whether there are
    /// more: a ray that has settled them all and has no samples left is finished.
    pub all_surfaces: u64,
    pub all_cuts: u64,
    pub many_objects: bool,
    /// Gradient estimator for volume normals.
    pub gradient: Gradient,
    pub depth_cue: Option<DepthCue>,
    pub boundary: Option<BoundaryEmphasis>,
    /// Surface textures by material id.
    pub textures: Vec<Option<Texture>>,
    /// Shadow_Calculation's probe mode: record each ray's transmittance at these depths
    /// instead of producing a picture.
    pub probe: Option<DeepBins>,
    /// What exact shadow rays trace with (set by Shadow_Calculation when a light uses
    /// them).
    pub exact: Option<Arc<ExactShadows>>,
    /// Jittered sampling's seed, where primary rays are jittered (never in probes).
    pub jitter: Option<u64>,
    /// Compositing or a projection (primary rays only: probes and shadow rays composite).
    pub blend: brewster_scene::Blend,
}

impl PreparedScene {
    /// True when a volume sample's colour is its shading under the lights (each scaled by
    /// its shadow map's visibility, for lights that cast shadows) and nothing else — no
    /// depth cueing, boundary emphasis, shadow probe or exact shadow rays: the case the
    /// trace's lean sample loop handles. (It shades a batch before compositing it, so the
    /// samples past a ray's end in its last batch are shaded too: cheap with a map, a
    /// shadow ray each with exact shadows.)
    pub fn lean(&self) -> bool {
        self.blend == brewster_scene::Blend::Composite
            && self.depth_cue.is_none()
            && self.boundary.is_none()
            && self.probe.is_none()
            && self
                .lights
                .iter()
                .all(|l| !matches!(l.shadow, LightShadow::Rays))
    }
}

/// A mask of the lowest `n` bits (all 64 for `n ≥ 64`).
fn low_bits(n: usize) -> u64 {
    if n >= 64 {
        u64::MAX
    } else {
        (1u64 << n) - 1
    }
}

/// World-unit sample distance of a scene.
pub(crate) fn world_step(scene: &Scene) -> f32 {
    let base = scene
        .volume
        .as_ref()
        .map_or(1.0, |v| v.source.info().spacing.min_element());
    scene.settings.step * base
}

impl PreparedScene {
    pub fn new(scene: &Scene) -> PreparedScene {
        let materials: Vec<MaterialInfo> = scene
            .materials
            .iter()
            .map(|m| MaterialInfo {
                color: m.color,
                sigma: m.extinction(),
                surface_alpha: m.opacity.clamp(0.0, 1.0),
                phong: m.shading == Shading::Phong,
                ambient: m.ambient,
                diffuse: m.diffuse,
                specular: m.specular,
                shininess: m.shininess,
                whole_shininess: (m.shininess.fract() == 0.0
                    && (0.0..=4096.0).contains(&m.shininess))
                .then_some(m.shininess as i32),
            })
            .collect();
        let lights = scene
            .lights
            .iter()
            .map(|l| PreparedLight {
                dir: match l.kind {
                    LightKind::Directional { dir } => {
                        LightDir::Fixed(-dir.try_normalize().unwrap_or(Vec3::NEG_Z))
                    }
                    LightKind::Point { position } => LightDir::Point(position),
                    LightKind::Headlight => LightDir::Head,
                },
                color: l.color * l.intensity,
                wants_shadows: l.casts_shadows(),
                shadow: LightShadow::None,
            })
            .collect();
        let nmat = materials.len();
        let mut surfaces = Vec::new();
        let mut cuts = Vec::new();
        for o in &scene.objects {
            let bounds = o.object.bounds();
            match &o.role {
                Role::Visible => surfaces.push(PreparedObject {
                    object: o.object.clone(),
                    bounds,
                    material: o.material,
                    cut_bit: 0,
                }),
                Role::Cutting { allow, visible } => {
                    if cuts.len() == 64 {
                        tracing::warn!("more than 64 cutting objects; the rest are ignored");
                        continue;
                    }
                    let bit = 1u64 << cuts.len();
                    let mut mask = vec![false; nmat];
                    for &m in allow {
                        if let Some(x) = mask.get_mut(m as usize) {
                            *x = true;
                        }
                    }
                    cuts.push(PreparedCut {
                        object: o.object.clone(),
                        bounds,
                        allow: mask,
                    });
                    if *visible {
                        surfaces.push(PreparedObject {
                            object: o.object.clone(),
                            bounds,
                            material: o.material,
                            cut_bit: bit,
                        });
                    }
                }
            }
        }
        // A cutting object changes only what lies inside it: voxels and visible
        // surfaces. Where it reaches beyond them (a clip plane's half-space) it is
        // bounded by them, so that blocks, footprints and rays away from the data never
        // look at it.
        let data = surfaces.iter().fold(
            scene
                .volume
                .as_ref()
                .map_or(Aabb::EMPTY, |v| v.source.info().bounds()),
            |b, o| b.union(&o.bounds),
        );
        let data = padded(&data);
        for c in &mut cuts {
            c.bounds = c.bounds.intersection(&data);
        }
        let (n_surfaces, n_cuts) = (surfaces.len(), cuts.len());
        PreparedScene {
            materials,
            lights,
            surfaces,
            cuts,
            background: scene.settings.background,
            min_transmittance: scene.settings.min_transmittance,
            step: world_step(scene),
            all_surfaces: low_bits(n_surfaces),
            all_cuts: low_bits(n_cuts),
            many_objects: n_surfaces > 64 || n_cuts > 64,
            gradient: scene.settings.gradient,
            depth_cue: scene.settings.depth_cue,
            boundary: scene.settings.boundary,
            textures: scene.materials.iter().map(|m| m.texture.clone()).collect(),
            probe: None,
            exact: None,
            jitter: scene.settings.jitter.then_some(scene.settings.seed),
            blend: scene.settings.blend,
        }
    }

    /// The same scene as Shadow_Calculation sees it: no lights (transmittance needs no
    /// shading), no depth cue, recording at `probe`'s depths if given.
    pub fn probe(&self, probe: Option<DeepBins>) -> PreparedScene {
        PreparedScene {
            materials: self.materials.clone(),
            lights: Vec::new(),
            surfaces: self.surfaces.clone(),
            cuts: self.cuts.clone(),
            background: Vec3::ZERO,
            min_transmittance: self.min_transmittance,
            step: self.step,
            all_surfaces: self.all_surfaces,
            all_cuts: self.all_cuts,
            many_objects: self.many_objects,
            gradient: self.gradient,
            depth_cue: None,
            boundary: self.boundary,
            textures: vec![None; self.materials.len()],
            probe,
            exact: None,
            jitter: None,
            blend: brewster_scene::Blend::Composite,
        }
    }

    /// Whether material `m` may exist where the cutting objects in `mask` are active
    /// (`except` is a cutting object's own bit, which never cuts its own surface).
    #[inline]
    pub fn allowed(&self, m: MaterialId, mask: u64, except: u64) -> bool {
        let mut bits = mask & !except;
        while bits != 0 {
            let i = bits.trailing_zeros() as usize;
            if !self.cuts[i].allow.get(m as usize).copied().unwrap_or(false) {
                return false;
            }
            bits &= bits - 1;
        }
        true
    }
}

/// Slack added to object bounds for bucketing and footprints, so rounding between world
/// and index coordinates never drops an object from the slab it touches.
fn slack(b: &Aabb) -> f32 {
    1e-4 * (b.size().abs().max_element().min(1e30) + b.min.abs().max_element().min(1e30)) + 1e-6
}

/// Expand finite bounds by the bucketing slack.
pub(crate) fn padded(b: &Aabb) -> Aabb {
    if b.is_empty() {
        *b
    } else {
        b.expand(slack(b))
    }
}

/// What exact shadow rays are traced with: the scene without lights, one block holding
/// the whole resident volume, every object in its bucket.
#[derive(Debug)]
pub(crate) struct ExactShadows {
    pub ps: PreparedScene,
    pub plan: BlockPlan,
    pub surfaces: Vec<u32>,
    pub cuts: Vec<u32>,
    /// Shadow rays traced (for the stats).
    pub rays: AtomicU64,
}

impl ExactShadows {
    pub fn new(ps: &PreparedScene, vol: Option<&PreparedVolume>) -> ExactShadows {
        ExactShadows {
            ps: ps.probe(None),
            plan: BlockPlan::single(vol.map_or(1, |v| v.info.dims[2])),
            surfaces: (0..ps.surfaces.len() as u32).collect(),
            cuts: (0..ps.cuts.len() as u32).collect(),
            rays: AtomicU64::new(0),
        }
    }
}
