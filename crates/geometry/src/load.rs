//! Mesh files: OBJ (via `tobj`) and STL (via `stl_io`), as triangle meshes.

use crate::{Mesh, MeshError};
use brewster_math::Vec3;
use std::path::{Path, PathBuf};

/// Why a mesh file cannot be loaded. Names the file.
#[derive(Debug)]
pub struct MeshFileError {
    /// The file.
    pub path: PathBuf,
    /// What went wrong.
    pub message: String,
}

impl std::fmt::Display for MeshFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.path.display(), self.message)
    }
}

impl std::error::Error for MeshFileError {}

fn err(path: &Path, message: impl std::fmt::Display) -> MeshFileError {
    MeshFileError {
        path: path.to_owned(),
        message: message.to_string(),
    }
}

/// Load an `.obj` or `.stl` file (all of its parts, one mesh).
pub fn load_mesh(path: &Path) -> Result<Mesh, MeshFileError> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let (positions, triangles, normals) = match ext.as_str() {
        "obj" => {
            let opts = tobj::LoadOptions {
                triangulate: true,
                single_index: true,
                ..Default::default()
            };
            let (models, _) = tobj::load_obj(path, &opts)
                .map_err(|e| err(path, format!("cannot read OBJ: {e}")))?;
            let mut p = Vec::new();
            let mut n = Vec::new();
            let mut t = Vec::new();
            let mut all_normals = true;
            for m in &models {
                let base = (p.len()) as u32;
                let mesh = &m.mesh;
                p.extend(
                    mesh.positions
                        .chunks_exact(3)
                        .map(|c| Vec3::new(c[0], c[1], c[2])),
                );
                if mesh.normals.len() == mesh.positions.len() {
                    n.extend(
                        mesh.normals
                            .chunks_exact(3)
                            .map(|c| Vec3::new(c[0], c[1], c[2])),
                    );
                } else {
                    all_normals = false;
                }
                t.extend(
                    mesh.indices
                        .chunks_exact(3)
                        .map(|c| [c[0] + base, c[1] + base, c[2] + base]),
                );
            }
            (p, t, all_normals.then_some(n).filter(|n| !n.is_empty()))
        }
        "stl" => {
            let mut f = std::fs::File::open(path).map_err(|e| err(path, e))?;
            let m =
                stl_io::read_stl(&mut f).map_err(|e| err(path, format!("cannot read STL: {e}")))?;
            let p = m
                .vertices
                .iter()
                .map(|v| Vec3::new(v[0], v[1], v[2]))
                .collect();
            let t = m
                .faces
                .iter()
                .map(|f| {
                    [
                        f.vertices[0] as u32,
                        f.vertices[1] as u32,
                        f.vertices[2] as u32,
                    ]
                })
                .collect();
            (p, t, None)
        }
        _ => return Err(err(path, "unknown mesh format (expected .obj or .stl)")),
    };
    Mesh::new(positions, triangles, normals, None).map_err(|e: MeshError| err(path, e))
}
