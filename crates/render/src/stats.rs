//! Per-frame statistics, the `frames[]` entries of `--stats-json` (DESIGN §6).

use serde::Serialize;
use std::collections::BTreeMap;

/// What a pipeline stage did this frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum StageState {
    /// The stage did its work this frame.
    Ran,
    /// The stage's result from an earlier frame was still valid and was used.
    Reused,
    /// The scene did not call for the stage.
    Skipped,
}

/// Every stage name of DESIGN §2, in pipeline order (snake_case, as in the stats).
pub const STAGES: [&str; 14] = [
    "global_update",
    "global_relocate",
    "global_startup",
    "z_buffer_irrelevant",
    "shadow_calculation",
    "scan_data",
    "hybrid_box",
    "loading_direction",
    "block_and_bucket_management",
    "hybrid_scanning",
    "z_buffer_terminated",
    "send_image",
    "write_image",
    "global_cleanup",
];

/// Counters and stage states of one rendered frame.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FrameStats {
    /// Frame name.
    pub name: String,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Wall-clock seconds for the frame.
    pub wall_s: f64,
    /// Primary rays traced (those that enter the data's bounds).
    pub rays: u64,
    /// Primary rays cast, including those that miss the data (anti-aliasing casts
    /// several per pixel; interleaving and logo inserts skip pixels).
    pub rays_cast: u64,
    /// Volume samples taken (interpolated positions along rays).
    pub volume_samples: u64,
    /// Ray–object intersection tests.
    pub geometry_tests: u64,
    /// Each stage of DESIGN §2 → ran / reused / skipped.
    pub stages: BTreeMap<&'static str, StageState>,
    /// Block visits (a block scanned in one pass counts once).
    pub blocks_loaded: u64,
    /// Block visits that read packed voxels (value and differences together).
    pub blocks_packed: u64,
    /// Of those, blocks packed in half precision (8 bytes a voxel: where that is exact).
    pub blocks_packed_half: u64,
    /// Slices per block (0 without a volume).
    pub block_slices: usize,
    /// Z-buffer passes over the image.
    pub passes: u32,
    /// Most slices of voxel data resident at once.
    pub peak_resident_slices: usize,
    /// Slices read from the volume source while streaming.
    pub slices_read: u64,
    /// Samples whose voxels were never read because their BSP region is empty.
    pub samples_skipped: u64,
    /// Nodes of the blocks' BSP trees (0 with the BSP off).
    pub bsp_nodes: u64,
    /// Object bounds checked to find which objects each ray enters in each block.
    pub object_checks: u64,
    /// Pixel visits per block by Hybrid_Scanning region: V (volume only), G (geometry
    /// only), H (hybrid); pixels of region E are never visited.
    pub region_pixels: [u64; 3],
    /// Pixels inside the footprints of the blocks scanned (summed over blocks and passes).
    pub footprint_pixels: u64,
    /// Loading_Direction's choice: ascending, descending or centre-outwards.
    pub loading_direction: String,
    /// Adaptive oversampling: pixels subdivided at least once.
    pub refined_pixels: u64,
    /// Interleaved scanning: pixels interpolated instead of traced.
    pub pixels_interpolated: u64,
    /// Pixels under the logo's opaque texels (never traced).
    pub logo_pixels: u64,
    /// Deep shadow maps built this frame (0 when reused or skipped).
    pub shadow_maps_built: u64,
    /// Rays cast to build them (one per texel).
    pub shadow_texel_rays: u64,
    /// Volume samples taken to build them.
    pub shadow_samples: u64,
    /// Exact shadow rays traced.
    pub shadow_rays: u64,
    /// How the volume's samples were classified: `"pre-integrated"` (a transfer
    /// function's slabs), `"sampled"` (read at the samples), `"cells"` (a range or label
    /// classification, whose cells' boundaries are placed exactly), `""` without a volume.
    pub classification: String,
    /// How samples made the pixel: `"composite"`, `"mip"`, `"minip"` or `"average"`.
    pub blend: String,
    /// Whether the primary rays' samples were jittered.
    pub jittered: bool,
}

impl FrameStats {
    /// Record how `scene` classifies, blends and samples (`classification`, `blend`,
    /// `jittered`).
    pub fn describe(&mut self, scene: &brewster_scene::Scene) {
        self.classification = match &scene.volume {
            Some(v) => match v.classification.transfer_function() {
                Some(_) if scene.settings.preintegration => "pre-integrated",
                Some(_) => "sampled",
                None => "cells",
            },
            None => "",
        }
        .into();
        self.blend = scene.settings.blend.name().into();
        self.jittered = scene.settings.jitter;
    }

    /// Fresh stats with every stage `skipped`.
    pub fn new(name: &str, width: u32, height: u32) -> FrameStats {
        FrameStats {
            name: name.to_owned(),
            width,
            height,
            wall_s: 0.0,
            rays: 0,
            rays_cast: 0,
            volume_samples: 0,
            geometry_tests: 0,
            stages: STAGES.iter().map(|&s| (s, StageState::Skipped)).collect(),
            blocks_loaded: 0,
            blocks_packed: 0,
            blocks_packed_half: 0,
            block_slices: 0,
            passes: 0,
            peak_resident_slices: 0,
            slices_read: 0,
            footprint_pixels: 0,
            samples_skipped: 0,
            bsp_nodes: 0,
            object_checks: 0,
            region_pixels: [0; 3],
            loading_direction: String::new(),
            refined_pixels: 0,
            pixels_interpolated: 0,
            logo_pixels: 0,
            shadow_maps_built: 0,
            classification: String::new(),
            blend: String::new(),
            jittered: false,
            shadow_texel_rays: 0,
            shadow_samples: 0,
            shadow_rays: 0,
        }
    }

    /// Record a stage's state.
    pub fn stage(&mut self, name: &'static str, state: StageState) {
        debug_assert!(STAGES.contains(&name), "unknown stage {name}");
        self.stages.insert(name, state);
    }
}

/// Work counters summed over tiles.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Counters {
    pub rays: u64,
    pub volume_samples: u64,
    pub samples_skipped: u64,
    pub geometry_tests: u64,
    /// Pixels whose rays ended (terminated or finished).
    pub ended: u64,
    /// Object bounds checked while looking for the objects a ray enters in a block.
    pub object_checks: u64,
    /// Pixel visits in regions V (volume only), G (geometry only), H (hybrid).
    pub region_v: u64,
    pub region_g: u64,
    pub region_h: u64,
}

impl std::ops::Add for Counters {
    type Output = Counters;
    fn add(self, o: Counters) -> Counters {
        Counters {
            rays: self.rays + o.rays,
            volume_samples: self.volume_samples + o.volume_samples,
            samples_skipped: self.samples_skipped + o.samples_skipped,
            ended: self.ended + o.ended,
            object_checks: self.object_checks + o.object_checks,
            region_v: self.region_v + o.region_v,
            region_g: self.region_g + o.region_g,
            region_h: self.region_h + o.region_h,
            geometry_tests: self.geometry_tests + o.geometry_tests,
        }
    }
}
