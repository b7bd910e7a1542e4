//! Shadow_Calculation: deep shadow maps built or taken from the cache (kept while light,
//! volume and classification are unchanged), exact shadow rays, and the distributed
//! shadow pass the farm runs (layouts, tiles, their region needs).

use super::*;

/// Deep shadow maps kept across frames, per light, with what they were built from.
#[derive(Default)]
pub(crate) struct ShadowCache {
    pub(super) maps: Vec<(ShadowKey, usize, Arc<ShadowMap>)>,
}

/// Everything a light's shadow map depends on.
#[derive(Clone, Debug)]
pub(super) struct ShadowKey {
    pub(super) light: brewster_scene::LightKind,
    pub(super) settings: brewster_scene::ShadowSettings,
    pub(super) volume: Option<crate::prepare::VolumeKey>,
    /// Step, transparency limit, boundary emphasis (and the gradient it reads).
    pub(super) integration: (u32, u32, Option<(u32, u32)>, brewster_scene::Gradient),
    /// Per object: pointer, a fingerprint of its shape (not for meshes), material, role.
    pub(super) objects: Vec<(
        usize,
        Option<String>,
        brewster_scene::MaterialId,
        brewster_scene::Role,
    )>,
    /// Per material: what makes it absorb.
    pub(super) materials: Vec<(u32, u32)>,
}

impl ShadowKey {
    pub(super) fn new(scene: &Scene, light: brewster_scene::LightKind) -> ShadowKey {
        let s = &scene.settings;
        ShadowKey {
            light,
            settings: s.shadows,
            volume: volume_key(scene, world_step(scene)),
            integration: (
                s.step.to_bits(),
                s.min_transmittance.to_bits(),
                s.boundary
                    .map(|b| (b.strength.to_bits(), b.reference.to_bits())),
                if s.boundary.is_some() {
                    s.gradient
                } else {
                    brewster_scene::Gradient::Central
                },
            ),
            objects: scene
                .objects
                .iter()
                .map(|o| {
                    let shape = o
                        .object
                        .describe()
                        .filter(|d| !matches!(d, brewster_geometry::Shape::Mesh(_)))
                        .map(|d| format!("{d:?}"));
                    (
                        Arc::as_ptr(&o.object) as *const () as usize,
                        shape,
                        o.material,
                        o.role.clone(),
                    )
                })
                .collect(),
            materials: scene
                .materials
                .iter()
                .map(|m| (m.opacity.to_bits(), m.unit_distance.to_bits()))
                .collect(),
        }
    }

    /// The same inputs: equal settings, and each object the same one or an equal shape.
    pub(super) fn same(&self, o: &ShadowKey) -> bool {
        self.light == o.light
            && self.settings == o.settings
            && self.volume == o.volume
            && self.integration == o.integration
            && self.materials == o.materials
            && self.objects.len() == o.objects.len()
            && self.objects.iter().zip(&o.objects).all(|(a, b)| {
                (a.0 == b.0 || (a.1.is_some() && a.1 == b.1)) && a.2 == b.2 && a.3 == b.3
            })
    }
}

/// Shadow_Calculation: a deep shadow map per shadow-casting light, built from the
/// light's view by the same scan in probe mode, or kept from an earlier frame when
/// nothing it depends on changed (`reused`); exact shadow rays when asked for. Without a
/// shadow-casting light the stage is skipped and costs nothing.
pub(super) fn shadow_calculation(
    cache: &mut ShadowCache,
    ctx: &mut ScanCtx,
    ps: &mut PreparedScene,
    stats: &mut FrameStats,
) -> Result<(), RenderError> {
    let _s = info_span!("shadow_calculation").entered();
    let scene = ctx.scene;
    let wanted: Vec<usize> = (0..ps.lights.len())
        .filter(|&i| ps.lights[i].wants_shadows)
        .collect();
    if wanted.is_empty() {
        cache.maps.clear();
        stats.stage("shadow_calculation", StageState::Skipped);
        return Ok(());
    }
    let settings = scene.settings.shadows;
    let exact_ok = ctx.vol.is_none() || ctx.full.is_some();
    let vol = ctx.vol;
    let rays = |ps: &mut PreparedScene, i: usize| -> Result<(), RenderError> {
        if !exact_ok {
            return Err(RenderError::ShadowRays);
        }
        if ps.exact.is_none() {
            ps.exact = Some(Arc::new(ExactShadows::new(ps, vol)));
        }
        ps.lights[i].shadow = LightShadow::Rays;
        Ok(())
    };
    if settings.method == ShadowMethod::Rays {
        for &i in &wanted {
            rays(ps, i)?;
        }
        stats.stage("shadow_calculation", StageState::Ran);
        return Ok(());
    }
    let hybrid = shadow_hybrid(scene);
    let mut kept = Vec::new();
    let mut built = 0;
    let shadow_lights: Vec<&brewster_scene::Light> =
        scene.lights.iter().filter(|l| l.casts_shadows()).collect();
    for (n, &i) in wanted.iter().enumerate() {
        let light = shadow_lights[n];
        let key = ShadowKey::new(scene, light.kind);
        let old = cache
            .maps
            .iter()
            .position(|(k, _, _)| k.same(&key))
            .map(|p| cache.maps.swap_remove(p).2);
        let map = match old {
            Some(m) => Some(m),
            None if ctx.part => return Err(RenderError::ShadowMapMissing(i)),
            None => {
                let _b = info_span!("build_shadow_map", light = i).entered();
                let m = build_shadow_map(ctx, ps, i, &light.kind, &hybrid, settings, stats)?;
                built += usize::from(m.is_some());
                m.map(Arc::new)
            }
        };
        match map {
            Some(m) => {
                ps.lights[i].shadow = LightShadow::Map(m.clone());
                kept.push((key, i, m));
            }
            None if exact_ok => {
                tracing::warn!("light {i} sits inside the data: no single shadow map sees it all, using exact shadow rays");
                rays(ps, i)?;
            }
            None => {
                tracing::warn!("light {i} sits inside the data and the volume is streamed: it casts no shadows");
            }
        }
    }
    cache.maps = kept;
    stats.shadow_maps_built += built as u64;
    let state = if built > 0 || ps.exact.is_some() {
        StageState::Ran
    } else {
        StageState::Reused
    };
    stats.stage("shadow_calculation", state);
    Ok(())
}

/// Render a light's deep shadow map: the scan in probe mode from the light's view.
fn build_shadow_map(
    ctx: &mut ScanCtx,
    ps: &PreparedScene,
    light: usize,
    kind: &brewster_scene::LightKind,
    hybrid: &Aabb,
    settings: brewster_scene::ShadowSettings,
    stats: &mut FrameStats,
) -> Result<Option<ShadowMap>, RenderError> {
    let res = settings.resolution;
    let Some((view, bins)) = ShadowMap::layout(kind, hybrid, res, settings.depth_bins) else {
        return Ok(None);
    };
    let layout = ShadowLayout { light, view, bins };
    let part = shadow_probe(ctx, ps, &layout, Region::full(res, res), stats)?;
    Ok(Some(
        ShadowMap::assemble(&layout, &[part]).expect("one part covers the map"),
    ))
}

/// The scan in probe mode over `region` of a light's map: every texel's compressed
/// transmittance.
pub(super) fn shadow_probe(
    ctx: &mut ScanCtx,
    ps: &PreparedScene,
    layout: &ShadowLayout,
    region: Region,
    stats: &mut FrameStats,
) -> Result<ShadowPart, RenderError> {
    let bins = layout.bins;
    let probe = ps.probe(Some(bins));
    let mut st = FrameStats::new("shadow_map", region.width(), region.height());
    // The map's z-buffer (cursors and their depth bins) gets the memory the image's has.
    let budget = ctx.sp.rows_per_pass as u64 * ctx.scene.settings.width as u64 * CURSOR_BYTES;
    let per_row = region.width() as u64 * (CURSOR_BYTES + 4 * (bins.n as u64 + 1));
    let sp = ScanPlan {
        plan: ctx.sp.plan.clone(),
        in_core: ctx.sp.in_core,
        rows_per_pass: (budget / per_row).clamp(1, region.height() as u64) as u32,
        bsp: ctx.sp.bsp,
        lean: ctx.sp.lean,
        pack: ctx.sp.pack,
    };
    let s = scan_data(
        ctx.scene,
        &probe,
        ctx.vol,
        &sp,
        Target { view: &layout.view },
        Cached {
            full: ctx.full,
            blocks: ctx.blocks,
            cancel: ctx.cancel,
        },
        &Scan {
            region,
            pattern: Pattern::Centre,
            mask: None,
        },
        &mut st,
    )?;
    let mut offsets = Vec::with_capacity(region.pixels() as usize + 1);
    let mut knots = Vec::with_capacity(s.deep_knots.len());
    offsets.push(0);
    for y in region.y0..region.y1 {
        for x in region.x0..region.x1 {
            let i = s.index(x, y).expect("every texel is traced");
            knots.extend_from_slice(s.deep_of(i));
            offsets.push(knots.len() as u32);
        }
    }
    stats.shadow_texel_rays += st.rays;
    stats.shadow_samples += st.volume_samples;
    stats.slices_read += st.slices_read;
    Ok(ShadowPart {
        light: layout.light,
        region,
        offsets,
        knots,
    })
}

/// The data of the scene as Shadow_Calculation bounds it: the volume and every visible
/// object.
fn shadow_hybrid(scene: &Scene) -> Aabb {
    let mut b = scene
        .volume
        .as_ref()
        .map_or(Aabb::EMPTY, |v| v.source.info().bounds());
    for o in &scene.objects {
        let visible = match &o.role {
            brewster_scene::Role::Visible => true,
            brewster_scene::Role::Cutting { visible, .. } => *visible,
        };
        if visible {
            b = b.union(&o.object.bounds());
        }
    }
    b
}

/// The shadow maps a frame of `scene` needs (one per shadow-casting light that a map can
/// serve), with their cameras and depth bins: what a farm splits among its slaves.
pub fn shadow_layouts(scene: &Scene) -> Vec<ShadowLayout> {
    let scene = &*in_grid_frame(scene, &mut Moved::default());
    let s = &scene.settings.shadows;
    if s.method != ShadowMethod::Map {
        return Vec::new();
    }
    let hybrid = shadow_hybrid(scene);
    scene
        .lights
        .iter()
        .enumerate()
        .filter(|(_, l)| l.casts_shadows())
        .filter_map(|(i, l)| {
            ShadowMap::layout(&l.kind, &hybrid, s.resolution, s.depth_bins).map(|(view, bins)| {
                ShadowLayout {
                    light: i,
                    view,
                    bins,
                }
            })
        })
        .collect()
}

/// The tiles of light map `layout` that a render of `region` through `view` may look
/// up: the light-space bounds of the part of the data the region's rays cross (the
/// region's view frustum, a pixel wider, clipped to the data's box), two texels wider
/// for filtering. What a farm ships a slave of a map.
pub fn shadow_tiles(scene: &Scene, view: &View, region: Region, layout: &ShadowLayout) -> Vec<u32> {
    let view = &view_in_grid_frame(scene, view);
    let scene = &*in_grid_frame(scene, &mut Moved::default());
    let map = ShadowMap::empty(layout);
    let all = || (0..map.tiles.len() as u32).collect::<Vec<u32>>();
    let b = shadow_hybrid(scene);
    if b.is_empty() {
        return Vec::new();
    }
    let r = traced_region(&scene.settings, region);
    let (x0, y0, x1, y1) = (
        r.x0 as f32 - 1.0,
        r.y0 as f32 - 1.0,
        r.x1 as f32 + 1.0,
        r.y1 as f32 + 1.0,
    );
    let corners = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)];
    let dirs = corners.map(|(x, y)| view.ray(x, y).dir);
    // Where the corner rays start: the eye, or four points of the eye's plane.
    let origins = corners.map(|(x, y)| view.origin(x, y));
    let centre = (dirs[0] + dirs[1] + dirs[2] + dirs[3]).normalize_or_zero();
    // The frustum's (or, for parallel rays, the box's) four side planes, each through two
    // neighbouring corner rays, normals pointing inwards.
    let planes: Vec<(brewster_math::Vec3, brewster_math::Vec3)> = (0..4)
        .map(|i| {
            let j = (i + 1) % 4;
            let n = if view.orthographic {
                (origins[j] - origins[i]).cross(dirs[i])
            } else {
                dirs[i].cross(dirs[j])
            };
            // (Parallel rays: the opposite corner's origin is inside; a frustum: the axis.)
            let inwards = if view.orthographic {
                n.dot(origins[(i + 2) % 4] - origins[i])
            } else {
                n.dot(centre)
            };
            (origins[i], if inwards < 0.0 { -n } else { n })
        })
        .collect();
    // For parallel rays the eye's plane bounds the box too, as the eye bounds a frustum.
    let cuts: Vec<(brewster_math::Vec3, brewster_math::Vec3)> = if view.orthographic {
        planes
            .iter()
            .copied()
            .chain([(origins[0], centre)])
            .collect()
    } else {
        planes.clone()
    };
    let scale = b.size().length().max(f32::MIN_POSITIVE);
    let inside = |p: brewster_math::Vec3| {
        (p - origins[0]).dot(centre) >= -1e-4 * scale
            && planes
                .iter()
                .all(|(o, n)| n.dot(p - *o) >= -1e-4 * scale * n.length())
    };
    let mut pts = Vec::new();
    // Corner rays clipped to the box.
    for (o, d) in origins.into_iter().zip(dirs) {
        let ray = brewster_math::Ray::new(o, d);
        if let Some((t0, t1)) = b.clip(&ray) {
            if t1 >= 0.0 {
                pts.push(ray.at(t0.max(0.0)));
                pts.push(ray.at(t1));
            }
        }
    }
    // Box corners inside the frustum, and box edges crossing its side planes.
    let c = b.corners();
    for &p in &c {
        if inside(p) {
            pts.push(p);
        }
    }
    for i in 0..8 {
        for j in i + 1..8 {
            let (p, q) = (c[i], c[j]);
            // An edge differs from its corners in exactly one axis.
            let diff = (p - q).abs();
            if [diff.x > 0.0, diff.y > 0.0, diff.z > 0.0]
                .iter()
                .filter(|&&x| x)
                .count()
                != 1
            {
                continue;
            }
            for (o, n) in &cuts {
                let (a, e) = (n.dot(p - *o), n.dot(q - *o));
                if (a < 0.0) != (e < 0.0) && a != e {
                    let x = p + (q - p) * (a / (a - e));
                    if inside(x) {
                        pts.push(x);
                    }
                }
            }
        }
    }
    // Where the rays start, inside the box: the eye, or the eye's plane's corners.
    let starts: &[brewster_math::Vec3] = if view.orthographic {
        &origins
    } else {
        &origins[..1]
    };
    for &o in starts {
        if b.min.cmple(o).all() && b.max.cmpge(o).all() {
            pts.push(o);
        }
    }
    // And where the eye's plane's edges cross the box.
    if view.orthographic {
        for i in 0..4 {
            let (o, e) = (origins[i], origins[(i + 1) % 4]);
            let len = (e - o).length();
            let edge = brewster_math::Ray::new(o, e - o);
            if let Some((t0, t1)) = b.clip(&edge) {
                let (t0, t1) = (t0.max(0.0), t1.min(len));
                if t0 <= t1 {
                    pts.push(edge.at(t0));
                    pts.push(edge.at(t1));
                }
            }
        }
    }
    if pts.is_empty() {
        return Vec::new();
    }
    let (mut lo, mut hi) = (
        brewster_math::Vec2::splat(f32::INFINITY),
        brewster_math::Vec2::splat(f32::NEG_INFINITY),
    );
    for p in pts {
        match layout.view.project(p) {
            Some((x, y, _)) if x.is_finite() && y.is_finite() => {
                lo = lo.min(brewster_math::Vec2::new(x, y));
                hi = hi.max(brewster_math::Vec2::new(x, y));
            }
            _ => return all(),
        }
    }
    let res = layout.view.width as f32;
    let t = SHADOW_TILE as f32;
    let cell = |v: f32| ((v / t).floor().clamp(0.0, (res / t).ceil() - 1.0)) as u32;
    let (tx0, ty0) = (cell(lo.x - 2.5), cell(lo.y - 2.5));
    let (tx1, ty1) = (cell(hi.x + 2.5), cell(hi.y + 2.5));
    let per = map.tiles_per_side();
    let mut out = Vec::new();
    for ty in ty0..=ty1 {
        for tx in tx0..=tx1 {
            out.push(ty * per + tx);
        }
    }
    out
}

/// Identifies what a scene's shadow maps were built from, so a farm knows when to
/// rebuild them (a camera-only animation keeps its maps).
#[derive(Clone, Debug)]
pub struct ShadowInputs(Vec<ShadowKey>);

impl ShadowInputs {
    /// The inputs of `scene`'s shadow maps.
    pub fn of(scene: &Scene) -> ShadowInputs {
        ShadowInputs(
            scene
                .lights
                .iter()
                .filter(|l| l.casts_shadows())
                .map(|l| ShadowKey::new(scene, l.kind))
                .collect(),
        )
    }

    /// True when maps built for `self` serve `other` unchanged.
    pub fn same(&self, other: &ShadowInputs) -> bool {
        self.0.len() == other.0.len() && self.0.iter().zip(&other.0).all(|(a, b)| a.same(b))
    }
}

/// Slice indices the probe scan of `regions` of light map `layout` reads (what a slave
/// must hold to render those texels), as [`region_needs`] for frames.
pub fn shadow_region_needs(
    scene: &Scene,
    layout: &ShadowLayout,
    regions: &[Region],
    options: &ScanOptions,
) -> Result<Vec<RegionNeeds>, RenderError> {
    // The layout's camera is in the grid frame already: move only the scene.
    let mut light_scene = in_grid_frame(scene, &mut Moved::default()).into_owned();
    let res = layout.view.width;
    light_scene.settings.width = res;
    light_scene.settings.height = res;
    light_scene.settings.antialias = brewster_scene::Antialias::None;
    light_scene.settings.interleave = None;
    light_scene.settings.logo = None;
    check_target(&light_scene, &layout.view, regions)?;
    needs_in_grid_frame(&light_scene, &layout.view, regions, options)
}
