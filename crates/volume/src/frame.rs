//! World frames: patient coordinates in millimetres, LPS (x towards the patient's left,
//! y posterior, z superior: the DICOM and ITK convention) or RAS (NIfTI's, 3D Slicer's
//! and FreeSurfer's). Loaders place every volume in LPS from its header; [`Placement`]
//! says which frame the scene wants it in, or that it opts out (`index`: world =
//! index × spacing).

use crate::{VolumeError, VolumeInfo};
use brewster_math::{Isometry, Mat3, Vec3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A patient coordinate frame.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum WorldFrame {
    /// x left, y posterior, z superior (DICOM, ITK).
    #[default]
    Lps,
    /// x right, y anterior, z superior (NIfTI, Slicer, FreeSurfer).
    Ras,
}

brewster_math::names!(WorldFrame, "world frame", [WorldFrame::Lps => "lps", WorldFrame::Ras => "ras"]);

impl WorldFrame {
    /// The matrix taking LPS coordinates into this frame (its own inverse).
    pub fn from_lps(self) -> Mat3 {
        match self {
            WorldFrame::Lps => Mat3::IDENTITY,
            WorldFrame::Ras => Mat3::from_diagonal(Vec3::new(-1.0, -1.0, 1.0)),
        }
    }

    /// The motion taking coordinates of frame `from` into this frame.
    pub fn from_frame(self, from: WorldFrame) -> Isometry {
        Isometry {
            rotation: self.from_lps() * from.from_lps(),
            translation: Vec3::ZERO,
        }
    }

    /// The anatomical letters of this frame's +x, +y, +z and −x, −y, −z.
    fn letters(self) -> ([char; 3], [char; 3]) {
        match self {
            WorldFrame::Lps => (['L', 'P', 'S'], ['R', 'A', 'I']),
            WorldFrame::Ras => (['R', 'A', 'S'], ['L', 'P', 'I']),
        }
    }
}

/// Where a loaded volume goes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Placement {
    /// Where its header puts it, in this world frame.
    Header(WorldFrame),
    /// Its index frame: world = index × spacing, no rotation (what the scene relied on
    /// before volumes had a place).
    Index,
}

impl Default for Placement {
    fn default() -> Self {
        Placement::Header(WorldFrame::Lps)
    }
}

impl Placement {
    /// Move a volume's LPS geometry (as loaders report it) to this placement.
    pub fn apply(self, lps: VolumeInfo) -> VolumeInfo {
        match self {
            Placement::Index => VolumeInfo::aligned(lps.dims, lps.spacing, Vec3::ZERO),
            Placement::Header(frame) => {
                let f = frame.from_lps();
                VolumeInfo {
                    origin: f * lps.origin,
                    direction: f * lps.direction,
                    ..lps
                }
            }
        }
    }
}

/// Largest departure from orthonormal directions that is read as rounding in a header.
pub const ORTHONORMAL_TOLERANCE: f32 = 1e-3;

/// `direction` if its columns are orthonormal (within [`ORTHONORMAL_TOLERANCE`]), else
/// an error naming the file: a sheared grid cannot be traced in its own frame (ITK
/// refuses such files too).
pub fn check_direction(direction: Mat3, path: &Path) -> Result<Mat3, VolumeError> {
    let e = Isometry::orthonormality_error(direction);
    if !e.is_finite() || e > ORTHONORMAL_TOLERANCE {
        return Err(VolumeError::Unsupported {
            path: path.to_owned(),
            what: format!(
                "voxel axes that are not orthonormal (sheared by {e:.3}: direction columns {:?}, {:?}, {:?}); \
                 load it with frame: \"index\" to ignore its orientation",
                direction.x_axis.to_array(),
                direction.y_axis.to_array(),
                direction.z_axis.to_array()
            ),
        });
    }
    Ok(direction)
}

/// Split a voxel-to-world matrix's linear part into spacing (column lengths) and unit
/// directions.
pub fn split_axes(columns: [[f64; 3]; 3], path: &Path) -> Result<(Vec3, Mat3), VolumeError> {
    let mut spacing = [0f32; 3];
    let mut dir = [[0f32; 3]; 3];
    for a in 0..3 {
        let c = columns[a];
        let len = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        if !(len.is_finite() && len > 0.0) {
            return Err(VolumeError::format(
                path,
                format!("voxel axis {a} has length {len} in the voxel-to-world matrix"),
            ));
        }
        spacing[a] = len as f32;
        for r in 0..3 {
            dir[a][r] = (c[r] / len) as f32;
        }
    }
    let direction = Mat3::from_cols_array_2d(&dir);
    Ok((Vec3::from(spacing), check_direction(direction, path)?))
}

/// Axis codes of a volume in `frame`: for each index axis the letter of the direction it
/// points towards (nibabel's `aff2axcodes`), e.g. `LPS`, `RAS`, `LSA`; with "oblique"
/// and the nearest code when an axis is not along a world axis.
pub fn orientation_code(direction: Mat3, frame: WorldFrame) -> String {
    let (pos, neg) = frame.letters();
    let mut code = String::new();
    let mut oblique = false;
    for c in [direction.x_axis, direction.y_axis, direction.z_axis] {
        let a = c.abs();
        let axis = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        oblique |= a[axis] < 1.0 - 1e-4;
        code.push(if c[axis] >= 0.0 { pos[axis] } else { neg[axis] });
    }
    if oblique {
        format!("oblique (nearest {code})")
    } else {
        code
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ras_and_lps_flip_x_and_y_and_name_axes_as_nibabel_does() {
        let info = VolumeInfo {
            dims: [4, 5, 6],
            spacing: Vec3::new(2.0, 2.0, 3.0),
            origin: Vec3::new(10.0, -20.0, 30.0),
            direction: Mat3::IDENTITY,
        };
        let ras = Placement::Header(WorldFrame::Ras).apply(info);
        assert_eq!(ras.origin, Vec3::new(-10.0, 20.0, 30.0));
        assert_eq!(orientation_code(info.direction, WorldFrame::Lps), "LPS");
        assert_eq!(orientation_code(ras.direction, WorldFrame::Ras), "LPS");
        assert_eq!(orientation_code(Mat3::IDENTITY, WorldFrame::Ras), "RAS");
        let idx = Placement::Index.apply(info);
        assert_eq!((idx.origin, idx.direction), (Vec3::ZERO, Mat3::IDENTITY));
        let tilted = Mat3::from_rotation_x(0.3);
        assert!(orientation_code(tilted, WorldFrame::Lps).starts_with("oblique (nearest LPS"));
        assert_eq!("RAS".parse::<WorldFrame>(), Ok(WorldFrame::Ras));
        assert!("xyz"
            .parse::<WorldFrame>()
            .unwrap_err()
            .contains("lps, ras"));
    }

    #[test]
    fn sheared_axes_are_refused_naming_the_file() {
        let sheared = Mat3::from_cols(Vec3::X, Vec3::new(0.3, 1.0, 0.0).normalize(), Vec3::Z);
        let e = check_direction(sheared, Path::new("scan.nii")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("scan.nii: unsupported: voxel axes"),
            "{e}"
        );
        let (s, d) = split_axes(
            [[0.0, 0.0, -2.0], [0.0, 3.0, 0.0], [1.5, 0.0, 0.0]],
            Path::new("x"),
        )
        .unwrap();
        assert_eq!(s, Vec3::new(2.0, 3.0, 1.5));
        assert_eq!(d.x_axis, Vec3::new(0.0, 0.0, -1.0));
    }
}
