//! `brewster info FILE`: what a volume's header says and where it puts the voxels.

use anyhow::Result;
use brewster_volume::frame::orientation_code;
use brewster_volume::load::{self, LoadOptions};
use brewster_volume::{Placement, ScalarType, SliceSource, WorldFrame};
use clap::Args;
use std::path::PathBuf;

/// `brewster info`.
#[derive(Args, Clone, Debug)]
pub(crate) struct InfoArgs {
    /// A volume file (.nii, .nii.gz, .mha, .mhd, .nrrd, .nhdr) or a DICOM directory.
    input: PathBuf,
    /// The patient frame to report world coordinates in: lps (DICOM, ITK) or ras
    /// (NIfTI, Slicer).
    #[arg(long, default_value = "lps")]
    world: WorldFrame,
}

pub(crate) fn info(args: InfoArgs) -> Result<()> {
    let opts = LoadOptions {
        frame: Placement::Header(args.world),
        ..LoadOptions::default()
    };
    let grid = load::load(&args.input, &opts)?;
    let v = grid.info();
    let (lo, hi) = grid.value_range();
    let ty = match grid.data.scalar_type() {
        ScalarType::U8 => "u8",
        ScalarType::I16 => "i16",
        ScalarType::U16 => "u16",
        ScalarType::F32 => "f32",
    };
    let frame = args.world.to_string().to_ascii_uppercase();
    let m = v.grid_to_world().matrix()
        * brewster_math::Mat4::from_translation(v.origin)
        * brewster_math::Mat4::from_scale(v.spacing);
    println!("file          {}", args.input.display());
    println!(
        "dimensions    {} × {} × {}",
        v.dims[0], v.dims[1], v.dims[2]
    );
    println!("voxel type    {ty}");
    println!("value range   {lo} .. {hi}");
    println!(
        "spacing       {} × {} × {} mm",
        v.spacing.x, v.spacing.y, v.spacing.z
    );
    println!(
        "origin        {} {} {} ({frame}, voxel 0 0 0)",
        v.origin.x, v.origin.y, v.origin.z
    );
    println!("voxel → world ({frame}, mm; index i j k 1 → x y z)");
    for r in 0..3 {
        let row = m.row(r);
        println!(
            "              {:>10.4} {:>10.4} {:>10.4} {:>10.4}",
            row.x, row.y, row.z, row.w
        );
    }
    println!(
        "orientation   {} (the {frame} direction each index axis points to)",
        orientation_code(v.direction, args.world)
    );
    let b = v.world_bounds();
    println!(
        "world box     {:.2} {:.2} {:.2} .. {:.2} {:.2} {:.2} ({frame})",
        b.min.x, b.min.y, b.min.z, b.max.x, b.max.y, b.max.z
    );
    Ok(())
}
