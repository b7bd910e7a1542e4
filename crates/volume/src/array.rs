//! Volumes another program hands over as arrays (the Python package: numpy, nibabel,
//! SimpleITK). The voxels arrive as grid storage (x fastest, converted by
//! [`ScalarData::from_values`], the loaders' own conversion); the geometry is placed by
//! the loaders' rules, so an array lands where the file it came from would.

use crate::{Grid, ScalarData, VolumeError};
use brewster_math::{Mat3, Vec3};
use std::path::Path;

/// Where an array's voxels lie in the world.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ArrayGeometry {
    /// A voxel-to-RAS affine as NIfTI's sform and nibabel's `img.affine` give it (rows of
    /// `[linear | offset]`; the bottom row `0 0 0 1` left out), placed as a NIfTI file.
    RasAffine([[f64; 4]; 3]),
    /// ITK's description (SimpleITK's `GetSpacing`, `GetOrigin`, `GetDirection`) in LPS:
    /// spacing along i, j, k, the origin, and the direction matrix by rows (its columns
    /// are the index axes' directions), placed as a MetaImage file.
    Lps {
        /// Distance between voxel centres along i, j, k.
        spacing: [f64; 3],
        /// World position of voxel (0, 0, 0).
        origin: [f64; 3],
        /// Row-major direction matrix.
        direction: [[f64; 3]; 3],
    },
}

/// A grid of `dims` voxels from `data` placed by `geometry`; `name` stands for a file in
/// errors (e.g. `render_volume: array`).
pub fn array_grid(
    dims: [usize; 3],
    data: ScalarData,
    geometry: &ArrayGeometry,
    name: &Path,
) -> Result<Grid, VolumeError> {
    let (spacing, direction, origin) = match *geometry {
        ArrayGeometry::RasAffine(ras) => crate::load::ras_placement(ras, dims, name)?,
        ArrayGeometry::Lps {
            spacing,
            origin,
            direction,
        } => {
            let f = |v: [f64; 3]| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32);
            let cols: [[f32; 3]; 3] =
                std::array::from_fn(|a| std::array::from_fn(|r| direction[r][a] as f32));
            (f(spacing), Mat3::from_cols_array_2d(&cols), f(origin))
        }
    };
    Grid::new(dims, spacing, origin, data, name)?.with_direction(direction, name)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_affine_and_its_lps_description_place_a_grid_alike() {
        // 2 mm along −x (RAS) = +x in LPS; 3 mm along +y (RAS) = −y in LPS.
        let ras = [
            [-2.0, 0.0, 0.0, 10.0],
            [0.0, 3.0, 0.0, -20.0],
            [0.0, 0.0, 4.0, 30.0],
        ];
        let data = || ScalarData::from_values([1u8; 8].into_iter(), None);
        let a = array_grid(
            [2, 2, 2],
            data(),
            &ArrayGeometry::RasAffine(ras),
            Path::new("a"),
        )
        .unwrap();
        let b = array_grid(
            [2, 2, 2],
            data(),
            &ArrayGeometry::Lps {
                spacing: [2.0, 3.0, 4.0],
                origin: [-10.0, 20.0, 30.0],
                direction: [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]],
            },
            Path::new("b"),
        )
        .unwrap();
        assert_eq!(
            (a.spacing, a.origin, a.direction),
            (b.spacing, b.origin, b.direction)
        );
        assert_eq!(a.origin, Vec3::new(-10.0, 20.0, 30.0));
    }

    #[test]
    fn a_sheared_or_wrongly_sized_array_is_refused_with_its_name() {
        let sheared = [
            [1.0, 0.5, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.0],
            [0.0, 0.0, 1.0, 0.0],
        ];
        let data = || ScalarData::from_values([0i16; 8].into_iter(), None);
        let e = array_grid(
            [2, 2, 2],
            data(),
            &ArrayGeometry::RasAffine(sheared),
            Path::new("my array"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("my array") && e.to_string().contains("orthonormal"));
        let e = array_grid(
            [2, 2, 3],
            data(),
            &ArrayGeometry::RasAffine(sheared),
            Path::new("my array"),
        )
        .unwrap_err();
        assert!(e.to_string().contains("my array"), "{e}");
    }

    #[test]
    fn rescaling_is_applied_in_f32_once() {
        let d = ScalarData::from_values([1u8, 2, 3].into_iter(), Some((0.5, -1.0)));
        assert_eq!(d, ScalarData::F32(vec![-0.5, 0.0, 0.5]));
        let d = ScalarData::from_values([1u8, 2].into_iter(), Some((1.0, 0.0)));
        assert_eq!(d, ScalarData::U8(vec![1, 2]));
        let d = ScalarData::from_values([-3i8, 4].into_iter(), None);
        assert_eq!(d, ScalarData::I16(vec![-3, 4]));
    }
}
