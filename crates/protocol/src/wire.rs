//! A scene as it crosses the wire: everything but voxels and shapes, which are shipped
//! apart (once per slave, and only where a region needs them) and referred to by id.

use brewster_math::{Aabb, CameraDesc};
use brewster_scene::{
    Classification, Interpolation, Light, MaterialDb, MaterialId, Role, Settings, VolumeInfo,
};
use serde::{Deserialize, Serialize};

/// The classified volume without its voxels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VolumeWire {
    /// Id of the shipped voxels ([`crate::Message::Volume`]).
    pub id: u64,
    /// Dimensions, spacing, origin.
    pub info: VolumeInfo,
    /// Whether layer 1 (labels) exists.
    pub labels: bool,
    /// Values (or labels) → materials.
    pub classification: Classification,
    /// Reconstruction.
    pub interpolation: Interpolation,
}

/// An object by reference.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ObjectWire {
    /// Content hash of its [`brewster_geometry::Shape`].
    pub shape: u64,
    /// Its bounds (a slave without the shape uses them for a stand-in).
    pub bounds: Aabb,
    /// Whether it is a closed solid.
    pub solid: bool,
    /// Surface material.
    pub material: MaterialId,
    /// Visible or cutting.
    pub role: Role,
}

/// A frame's scene without voxels and shapes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneWire {
    /// Materials.
    pub materials: MaterialDb,
    /// The volume, if any.
    pub volume: Option<VolumeWire>,
    /// Objects in scene order.
    pub objects: Vec<ObjectWire>,
    /// Lights.
    pub lights: Vec<Light>,
    /// Camera.
    pub camera: CameraDesc,
    /// Settings.
    pub settings: Settings,
}
