//! What a farm run reports: per slave, per shadow pass, per stereo field, in total
//! (`--stats-json`'s `farm`).

use super::*;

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
    /// How the scheduler split it: `"regions"` (among the slaves) or `"frame"` (one
    /// slave rendered it whole, while the others rendered other frames).
    pub split: &'static str,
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
