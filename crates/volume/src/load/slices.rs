//! A stack of 2-D slice images (PNG or TIFF, 8- or 16-bit grey) in a directory, in file
//! name order, as the z axis.

use crate::{Grid, ScalarData, VolumeError};
use brewster_math::Vec3;
use std::path::{Path, PathBuf};

/// Load every `.png`/`.tif`/`.tiff` in `dir` (sorted by name) as one slice each, `dz`
/// apart; pixels are 1 unit apart (override with `LoadOptions::spacing`).
pub fn load_slices(dir: &Path, dz: f32) -> Result<Grid, VolumeError> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| VolumeError::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.extension().is_some_and(|x| {
                let x = x.to_string_lossy().to_ascii_lowercase();
                x == "png" || x == "tif" || x == "tiff"
            })
        })
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(VolumeError::format(
            dir,
            "no .png/.tif slice images in the directory",
        ));
    }
    let mut dims = [0usize, 0, files.len()];
    let mut wide = false;
    let mut slices = Vec::with_capacity(files.len());
    for f in &files {
        let img = image::open(f)
            .map_err(|e| VolumeError::format(f, format!("cannot read slice: {e}")))?;
        let (w, h) = (img.width() as usize, img.height() as usize);
        if dims[0] == 0 {
            dims[0] = w;
            dims[1] = h;
        } else if (w, h) != (dims[0], dims[1]) {
            return Err(VolumeError::format(
                f,
                format!(
                    "slice is {w}×{h}, the first slice is {}×{}",
                    dims[0], dims[1]
                ),
            ));
        }
        let is16 = matches!(
            img.color(),
            image::ColorType::L16
                | image::ColorType::La16
                | image::ColorType::Rgb16
                | image::ColorType::Rgba16
        );
        wide |= is16;
        slices.push(img.into_luma16().into_raw());
    }
    let data = if wide {
        ScalarData::U16(slices.concat())
    } else {
        ScalarData::U8(
            slices
                .concat()
                .into_iter()
                .map(|v| (v >> 8) as u8)
                .collect(),
        )
    };
    Grid::new(dims, Vec3::new(1.0, 1.0, dz), Vec3::ZERO, data, dir)
}
