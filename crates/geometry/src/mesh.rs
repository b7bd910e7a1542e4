//! Triangle meshes with a bounding-volume hierarchy over their triangles.

use crate::shapes::intersect_triangle;
use crate::{Object, SurfaceHit};
use brewster_math::{Aabb, Ray, Vec2, Vec3};

/// Why a mesh cannot be built.
#[derive(Clone, Debug, PartialEq)]
pub enum MeshError {
    /// A triangle refers to a vertex that does not exist.
    BadIndex {
        /// The triangle.
        triangle: usize,
        /// The index.
        index: u32,
    },
    /// A vertex or normal is NaN or infinite.
    NonFinite(usize),
    /// The mesh has no triangles.
    Empty,
    /// Normals or UVs do not match the vertex count.
    AttributeCount,
}

impl std::fmt::Display for MeshError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MeshError::BadIndex { triangle, index } => {
                write!(f, "triangle {triangle} refers to missing vertex {index}")
            }
            MeshError::NonFinite(v) => write!(f, "vertex {v} is not finite"),
            MeshError::Empty => write!(f, "mesh has no triangles"),
            MeshError::AttributeCount => write!(f, "normals/UVs do not match the vertex count"),
        }
    }
}

impl std::error::Error for MeshError {}

#[derive(Clone, Copy, Debug, serde::Serialize, serde::Deserialize)]
struct Node {
    aabb: Aabb,
    /// Leaf: first triangle in `order`; inner: index of the left child (right = left + 1).
    start: u32,
    /// Leaf: triangle count; inner: 0.
    count: u32,
}

/// An indexed triangle mesh, optionally with per-vertex normals (smooth shading) and UVs.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Mesh {
    positions: Vec<Vec3>,
    normals: Option<Vec<Vec3>>,
    uvs: Option<Vec<Vec2>>,
    triangles: Vec<[u32; 3]>,
    nodes: Vec<Node>,
    order: Vec<u32>,
}

const LEAF: usize = 4;

impl Mesh {
    /// Build a mesh and its hierarchy; every index must name a vertex.
    pub fn new(
        positions: Vec<Vec3>,
        triangles: Vec<[u32; 3]>,
        normals: Option<Vec<Vec3>>,
        uvs: Option<Vec<Vec2>>,
    ) -> Result<Mesh, MeshError> {
        if triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(MeshError::NonFinite(i));
        }
        if normals.as_ref().is_some_and(|n| n.len() != positions.len())
            || uvs.as_ref().is_some_and(|u| u.len() != positions.len())
        {
            return Err(MeshError::AttributeCount);
        }
        for (t, tri) in triangles.iter().enumerate() {
            for &i in tri {
                if i as usize >= positions.len() {
                    return Err(MeshError::BadIndex {
                        triangle: t,
                        index: i,
                    });
                }
            }
        }
        let mut m = Mesh {
            positions,
            normals,
            uvs,
            order: (0..triangles.len() as u32).collect(),
            triangles,
            nodes: Vec::new(),
        };
        m.build();
        Ok(m)
    }

    /// A closed tube from `a` to `b` of `radius` with flat caps (a tool, a needle).
    pub fn tube(a: Vec3, b: Vec3, radius: f32, segments: u32) -> Result<Mesh, MeshError> {
        let seg = segments.max(3);
        let axis = (b - a).normalize_or_zero();
        let u = axis.any_orthonormal_vector();
        let v = axis.cross(u);
        let mut p = vec![a, b];
        let mut tris = Vec::new();
        for i in 0..seg {
            let ang = i as f32 / seg as f32 * std::f32::consts::TAU;
            let off = (u * ang.cos() + v * ang.sin()) * radius;
            p.push(a + off);
            p.push(b + off);
        }
        for i in 0..seg {
            let j = (i + 1) % seg;
            let (a0, b0, a1, b1) = (2 + 2 * i, 3 + 2 * i, 2 + 2 * j, 3 + 2 * j);
            tris.push([a0, a1, b1]);
            tris.push([a0, b1, b0]);
            tris.push([0, a1, a0]);
            tris.push([1, b0, b1]);
        }
        Mesh::new(p, tris, None, None)
    }

    /// The mesh with every vertex mapped by `m` (normals by its inverse transpose).
    pub fn transformed(&self, m: brewster_math::Mat4) -> Result<Mesh, MeshError> {
        let nm = m.inverse().transpose();
        let positions = self
            .positions
            .iter()
            .map(|&p| m.transform_point3(p))
            .collect();
        let normals = self.normals.as_ref().map(|n| {
            n.iter()
                .map(|&v| nm.transform_vector3(v).normalize_or_zero())
                .collect()
        });
        Mesh::new(positions, self.triangles.clone(), normals, self.uvs.clone())
    }

    /// Number of triangles.
    pub fn triangle_count(&self) -> usize {
        self.triangles.len()
    }

    fn tri_bounds(&self, t: u32) -> Aabb {
        let [a, b, c] = self.triangles[t as usize];
        Aabb::new(self.positions[a as usize], self.positions[b as usize])
            .grow(self.positions[c as usize])
    }

    fn build(&mut self) {
        self.nodes.clear();
        self.nodes.push(Node {
            aabb: Aabb::EMPTY,
            start: 0,
            count: self.order.len() as u32,
        });
        let mut stack = vec![0usize];
        while let Some(ni) = stack.pop() {
            let (start, count) = (self.nodes[ni].start as usize, self.nodes[ni].count as usize);
            let ids = &self.order[start..start + count];
            let aabb = ids
                .iter()
                .fold(Aabb::EMPTY, |b, &t| b.union(&self.tri_bounds(t)));
            self.nodes[ni].aabb = aabb;
            if count <= LEAF {
                continue;
            }
            let cb = ids
                .iter()
                .fold(Aabb::EMPTY, |b, &t| b.grow(self.tri_bounds(t).center()));
            let ext = cb.size();
            let axis = if ext.x >= ext.y && ext.x >= ext.z {
                0
            } else if ext.y >= ext.z {
                1
            } else {
                2
            };
            if ext[axis] <= 0.0 {
                continue;
            }
            let mid = count / 2;
            let tris = &self.triangles;
            let pos = &self.positions;
            let key = |t: &u32| {
                let [a, b, c] = tris[*t as usize];
                pos[a as usize][axis] + pos[b as usize][axis] + pos[c as usize][axis]
            };
            self.order[start..start + count]
                .select_nth_unstable_by(mid, |x, y| key(x).total_cmp(&key(y)));
            let left = self.nodes.len();
            self.nodes.push(Node {
                aabb: Aabb::EMPTY,
                start: start as u32,
                count: mid as u32,
            });
            self.nodes.push(Node {
                aabb: Aabb::EMPTY,
                start: (start + mid) as u32,
                count: (count - mid) as u32,
            });
            self.nodes[ni].start = left as u32;
            self.nodes[ni].count = 0;
            stack.push(left);
            stack.push(left + 1);
        }
    }

    fn hit(&self, tri: u32, t: f32, b1: f32, b2: f32) -> SurfaceHit {
        let [i0, i1, i2] = self.triangles[tri as usize].map(|i| i as usize);
        let b0 = 1.0 - b1 - b2;
        let (p0, p1, p2) = (self.positions[i0], self.positions[i1], self.positions[i2]);
        let geo = (p1 - p0).cross(p2 - p0).normalize_or_zero();
        let normal = match &self.normals {
            Some(n) => (n[i0] * b0 + n[i1] * b1 + n[i2] * b2)
                .try_normalize()
                .unwrap_or(geo),
            None => geo,
        };
        let uv = match &self.uvs {
            Some(u) => u[i0] * b0 + u[i1] * b1 + u[i2] * b2,
            None => Vec2::new(b1, b2),
        };
        SurfaceHit { t, normal, uv }
    }
}

impl Object for Mesh {
    fn describe(&self) -> Option<crate::Shape> {
        Some(crate::Shape::Mesh(self.clone()))
    }

    fn bounds(&self) -> Aabb {
        self.nodes[0].aabb
    }

    fn intersect(&self, ray: &Ray, t_min: f32, t_max: f32, out: &mut Vec<SurfaceHit>) {
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let node = self.nodes[stack[sp] as usize];
            match node.aabb.clip(ray) {
                Some((a, b)) if b > t_min && a < t_max => {}
                _ => continue,
            }
            if node.count > 0 {
                for &tri in &self.order[node.start as usize..(node.start + node.count) as usize] {
                    let [a, b, c] =
                        self.triangles[tri as usize].map(|i| self.positions[i as usize]);
                    if let Some((t, b1, b2)) = intersect_triangle(ray, a, b, c) {
                        if t > t_min && t < t_max {
                            out.push(self.hit(tri, t, b1, b2));
                        }
                    }
                }
            } else if sp + 2 <= stack.len() {
                stack[sp] = node.start;
                stack[sp + 1] = node.start + 1;
                sp += 2;
            }
        }
    }

    fn is_solid(&self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_tube_has_two_crossings_and_an_inside_interval() {
        let m = Mesh::tube(Vec3::new(0.0, 0.0, -5.0), Vec3::new(0.0, 0.0, 5.0), 1.0, 32).unwrap();
        let r = Ray::new(Vec3::new(-10.0, 0.013, 0.2), Vec3::X);
        let mut hits = Vec::new();
        m.intersect(&r, 0.0, f32::INFINITY, &mut hits);
        assert_eq!(hits.len(), 2);
        let mut iv = Vec::new();
        m.intervals(&r, &mut iv);
        assert_eq!(iv.len(), 1);
        assert!((iv[0].0 - 9.0).abs() < 0.02 && (iv[0].1 - 11.0).abs() < 0.02);
        // Along the axis, through both caps.
        let r = Ray::new(Vec3::new(0.1, 0.1, -20.0), Vec3::Z);
        hits.clear();
        m.intersect(&r, 0.0, f32::INFINITY, &mut hits);
        assert_eq!(hits.len(), 2);
    }

    #[test]
    fn bad_index_is_an_error() {
        let e = Mesh::new(vec![Vec3::ZERO; 3], vec![[0, 1, 3]], None, None).unwrap_err();
        assert_eq!(
            e,
            MeshError::BadIndex {
                triangle: 0,
                index: 3
            }
        );
    }
}
