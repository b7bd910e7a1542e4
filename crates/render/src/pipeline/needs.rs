//! What a farm region needs: the slices and objects its pixels' rays can meet, for the
//! master to ship only those.

use super::*;

/// What a slave needs to render one region: the volume slices (of the scalar volume and,
/// if there is one, the label volume: the same indices) and the scene's objects.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct RegionNeeds {
    /// Slice indices, ascending.
    pub slices: Vec<usize>,
    /// Indices into `scene.objects` whose bounds are seen from the region.
    pub objects: Vec<usize>,
}

/// For each region, the data [`Renderer::render_region`] with `options` will read: the
/// windows of the blocks whose footprint meets the region, and the objects whose bounds'
/// footprint meets it. The master ships exactly this (minus what a slave holds), so a
/// slave never sees data outside its part of the image.
pub fn region_needs(
    scene: &Scene,
    view: &View,
    regions: &[Region],
    options: &ScanOptions,
) -> Result<Vec<RegionNeeds>, RenderError> {
    check_target(scene, view, regions)?;
    let view = view_in_grid_frame(scene, view);
    needs_in_grid_frame(
        &in_grid_frame(scene, &mut Moved::default()),
        &view,
        regions,
        options,
    )
}

/// [`region_needs`] of a scene and view already in the frame the renderer traces in.
pub(super) fn needs_in_grid_frame(
    scene: &Scene,
    view: &View,
    regions: &[Region],
    options: &ScanOptions,
) -> Result<Vec<RegionNeeds>, RenderError> {
    let (w, h) = (scene.settings.width, scene.settings.height);
    let ps = PreparedScene::new(scene);
    let vol = volume_key(scene, ps.step)
        .and_then(|k| PreparedVolume::new(scene, &ps.materials, ps.step, k));
    let vol = vol.as_ref();
    let sp = scan_plan(options, scene, vol, w, h, true)?;
    let plan = &sp.plan;
    let buckets = Buckets::new(&ps, plan, vol, view.order_eye());
    let footprints: Vec<Regions> = (0..plan.len())
        .map(|j| footprint(&ps, vol, plan, &buckets, j, view))
        .collect();
    let objects: Vec<Footprint> = scene
        .objects
        .iter()
        .map(|o| Footprint::of_box(view, &padded(&o.object.bounds())))
        .collect();
    Ok(regions
        .iter()
        .map(|r| {
            // Adaptive oversampling and interleaving also trace an apron around it.
            let r = &traced_region(&scene.settings, *r);
            let mut slices = Vec::new();
            if let Some(v) = vol {
                let nz = v.info.dims[2];
                let mut seen = vec![false; nz];
                for (j, f) in footprints.iter().enumerate() {
                    if f.vol.meets(r) {
                        let (z0, z1) = plan.window(j, nz);
                        seen[z0..=z1].iter_mut().for_each(|s| *s = true);
                    }
                }
                slices = (0..nz).filter(|&z| seen[z]).collect();
            }
            RegionNeeds {
                slices,
                objects: (0..objects.len())
                    .filter(|&i| objects[i].meets(r))
                    .collect(),
            }
        })
        .collect())
}
