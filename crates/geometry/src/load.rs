//! Mesh files: OBJ (via `tobj`), PLY (via `ply-rs`) and STL (via `stl_io`), as triangle
//! meshes.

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

/// The parts of a mesh file: positions, triangles, optional per-vertex normals.
type MeshParts = (Vec<Vec3>, Vec<[u32; 3]>, Option<Vec<Vec3>>);

/// Read a PLY file (ASCII or binary): vertices `x y z` (optional `nx ny nz`), faces as
/// index lists (polygons are split into triangle fans).
fn read_ply(path: &Path) -> Result<MeshParts, MeshFileError> {
    use ply_rs::ply::Property;
    let bytes = std::fs::read(path).map_err(|e| err(path, e))?;
    check_ply_numbers(&bytes).map_err(|m| err(path, m))?;
    let mut r = std::io::Cursor::new(bytes);
    let parser = ply_rs::parser::Parser::<ply_rs::ply::DefaultElement>::new();
    // ply-rs panics on some malformed headers (an integer overflow in the version line,
    // found by fuzzing); no other PLY crate is as complete, so its panics become errors.
    let ply = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| parser.read_ply(&mut r)))
        .map_err(|_| err(path, "cannot read PLY: malformed header"))?
        .map_err(|e| err(path, format!("cannot read PLY: {e}")))?;
    let scalar = |p: Option<&Property>| -> Option<f32> {
        Some(match p? {
            Property::Float(v) => *v,
            Property::Double(v) => *v as f32,
            Property::Int(v) => *v as f32,
            Property::UInt(v) => *v as f32,
            Property::Short(v) => *v as f32,
            Property::UShort(v) => *v as f32,
            Property::Char(v) => *v as f32,
            Property::UChar(v) => *v as f32,
            _ => return None,
        })
    };
    let verts = ply
        .payload
        .get("vertex")
        .ok_or_else(|| err(path, "PLY file has no vertex element"))?;
    let mut positions = Vec::with_capacity(verts.len());
    let mut normals = Vec::with_capacity(verts.len());
    for (i, v) in verts.iter().enumerate() {
        let p = (scalar(v.get("x")), scalar(v.get("y")), scalar(v.get("z")));
        let (Some(x), Some(y), Some(z)) = p else {
            return Err(err(path, format!("PLY vertex {i} lacks numeric x, y, z")));
        };
        positions.push(Vec3::new(x, y, z));
        if let (Some(a), Some(b), Some(c)) = (
            scalar(v.get("nx")),
            scalar(v.get("ny")),
            scalar(v.get("nz")),
        ) {
            normals.push(Vec3::new(a, b, c));
        }
    }
    let mut triangles = Vec::new();
    for (i, face) in ply
        .payload
        .get("face")
        .map(Vec::as_slice)
        .unwrap_or_default()
        .iter()
        .enumerate()
    {
        let list = face
            .get("vertex_indices")
            .or_else(|| face.get("vertex_index"));
        let idx: Vec<u32> = match list {
            Some(Property::ListInt(l)) => l.iter().map(|&v| v.max(0) as u32).collect(),
            Some(Property::ListUInt(l)) => l.clone(),
            Some(Property::ListShort(l)) => l.iter().map(|&v| v.max(0) as u32).collect(),
            Some(Property::ListUShort(l)) => l.iter().map(|&v| v as u32).collect(),
            Some(Property::ListChar(l)) => l.iter().map(|&v| v.max(0) as u32).collect(),
            Some(Property::ListUChar(l)) => l.iter().map(|&v| v as u32).collect(),
            _ => return Err(err(path, format!("PLY face {i} has no vertex index list"))),
        };
        for k in 1..idx.len().saturating_sub(1) {
            triangles.push([idx[0], idx[k], idx[k + 1]]);
        }
    }
    let normals = (normals.len() == positions.len() && !normals.is_empty()).then_some(normals);
    Ok((positions, triangles, normals))
}

/// ply-rs parses every number of the header as a u64 with `unwrap` (it panics on
/// longer digit runs); refuse those first, with an error instead.
fn check_ply_numbers(bytes: &[u8]) -> Result<(), String> {
    let end = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .unwrap_or(bytes.len().min(1 << 16));
    for run in bytes[..end].split(|b| !b.is_ascii_digit()) {
        if !run.is_empty()
            && std::str::from_utf8(run)
                .ok()
                .and_then(|s| s.parse::<u64>().ok())
                .is_none()
        {
            return Err("cannot read PLY: a number in the header is too large".into());
        }
    }
    Ok(())
}

/// Load an `.obj`, `.ply` or `.stl` file (all of its parts, one mesh).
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
        "ply" => read_ply(path)?,
        _ => {
            return Err(err(
                path,
                "unknown mesh format (expected .obj, .ply or .stl)",
            ))
        }
    };
    Mesh::new(positions, triangles, normals, None).map_err(|e: MeshError| err(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Object;
    use brewster_math::Ray;

    const TETRA_OBJ: &str =
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 3 2\nf 1 2 4\nf 1 4 3\nf 2 3 4\n";
    const TETRA_PLY: &str = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\n\
        element face 4\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n\
        3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n";

    fn crossings(m: &Mesh) -> usize {
        let mut h = Vec::new();
        m.intersect(
            &Ray::new(Vec3::new(0.2, 0.2, -1.0), Vec3::Z),
            0.0,
            f32::INFINITY,
            &mut h,
        );
        h.len()
    }

    #[test]
    fn obj_ply_and_stl_give_the_same_closed_tetrahedron() {
        let dir = tempfile::tempdir().unwrap();
        let obj = dir.path().join("t.obj");
        std::fs::write(&obj, TETRA_OBJ).unwrap();
        let ply = dir.path().join("t.ply");
        std::fs::write(&ply, TETRA_PLY).unwrap();
        let a = load_mesh(&obj).unwrap();
        let b = load_mesh(&ply).unwrap();
        assert_eq!((a.triangle_count(), b.triangle_count()), (4, 4));
        assert_eq!((crossings(&a), crossings(&b)), (2, 2));
        // STL written by stl_io from the same triangles.
        let v = [Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z];
        let faces =
            [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]].map(|f: [usize; 3]| stl_io::Triangle {
                normal: stl_io::Normal::new([0.0, 0.0, 1.0]),
                vertices: f.map(|i| stl_io::Vertex::new(v[i].to_array())),
            });
        let stl = dir.path().join("t.stl");
        let mut file = std::fs::File::create(&stl).unwrap();
        stl_io::write_stl(&mut file, faces.iter()).unwrap();
        drop(file);
        let c = load_mesh(&stl).unwrap();
        assert_eq!(crossings(&c), 2);
    }

    #[test]
    fn broken_mesh_files_are_errors_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        for (name, text) in [
            ("bad.obj", "v 0 0 0\nf 1 2 3\n"),
            (
                "bad.ply",
                "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
            ),
            ("bad.stl", "solid x\nfacet normal 0 0 1\n"),
            ("bad.xyz", ""),
        ] {
            let p = dir.path().join(name);
            std::fs::write(&p, text).unwrap();
            let e = load_mesh(&p).unwrap_err();
            assert!(e.to_string().contains(name), "{e}");
        }
    }
}
