//! Block_and_Bucket_Management (paper §3.3): the volume cut along z into blocks of
//! neighbouring slices, the geometry sorted into buckets with the same slab boundaries,
//! the loading order the camera implies (Loading_Direction, §3.2), the window of
//! resident slices, and each block's screen footprint (Hybrid_Scanning, §3.4).

use crate::prepare::{padded, PreparedScene, PreparedVolume};
use crate::slabs::BlockPlan;
use brewster_math::{Aabb, Vec2, Vec3, View};

impl BlockPlan {
    /// World-z extent of block `j`'s slab (infinite at the ends).
    pub fn world_slab(&self, j: usize, vol: Option<&PreparedVolume>) -> (f32, f32) {
        let Some(v) = vol else {
            return (f32::NEG_INFINITY, f32::INFINITY);
        };
        let z = |p: usize| v.info.origin.z + p as f32 * v.info.spacing.z;
        let lo = if j == 0 {
            f32::NEG_INFINITY
        } else {
            z(self.planes[j])
        };
        let hi = if j + 1 == self.len() {
            f32::INFINITY
        } else {
            z(self.planes[j + 1])
        };
        (lo, hi)
    }
}

/// Loading_Direction: the order in which blocks are visited, from the camera outwards:
/// ascending when the eye is below the slices, descending above, and from the eye's
/// block up and then down when it is inside the slice range. Every ray meets its blocks
/// in the order it travels.
pub(crate) fn loading_order(
    plan: &BlockPlan,
    eye_qz: f32,
    nz: usize,
) -> (Vec<usize>, &'static str) {
    let n = plan.len();
    if eye_qz < 0.0 || n == 1 {
        ((0..n).collect(), "ascending")
    } else if eye_qz > nz.saturating_sub(1) as f32 {
        ((0..n).rev().collect(), "descending")
    } else {
        let e = plan.owner(eye_qz);
        let mut order: Vec<usize> = (e..n).collect();
        order.extend((0..e).rev());
        (order, "centre-outwards")
    }
}

/// The objects (indices into `PreparedScene::surfaces` / `cuts`) whose bounds overlap
/// each block's slab, nearest to the eye first.
#[derive(Debug, Default)]
pub(crate) struct Buckets {
    pub surfaces: Vec<Vec<u32>>,
    pub cuts: Vec<Vec<u32>>,
}

impl Buckets {
    /// Sort the scene's objects into the plan's slabs.
    pub fn new(
        ps: &PreparedScene,
        plan: &BlockPlan,
        vol: Option<&PreparedVolume>,
        eye: Vec3,
    ) -> Buckets {
        let n = plan.len();
        let mut b = Buckets {
            surfaces: vec![Vec::new(); n],
            cuts: vec![Vec::new(); n],
        };
        let overlaps = |bounds: &Aabb, j: usize| {
            let (lo, hi) = plan.world_slab(j, vol);
            let p = padded(bounds);
            !p.is_empty() && p.max.z >= lo && p.min.z <= hi
        };
        let dist = |bounds: &Aabb| {
            let c = bounds.min.max(eye.min(bounds.max));
            let d = (c - eye).length_squared();
            if d.is_finite() {
                d
            } else {
                0.0
            }
        };
        for j in 0..n {
            for (i, o) in ps.surfaces.iter().enumerate() {
                if overlaps(&o.bounds, j) {
                    b.surfaces[j].push(i as u32);
                }
            }
            for (i, c) in ps.cuts.iter().enumerate() {
                if overlaps(&c.bounds, j) {
                    b.cuts[j].push(i as u32);
                }
            }
            // Sort_Geometry: nearest first (the order does not change any pixel; hits are
            // sorted along each ray).
            b.surfaces[j].sort_by(|&x, &y| {
                dist(&ps.surfaces[x as usize].bounds)
                    .total_cmp(&dist(&ps.surfaces[y as usize].bounds))
                    .then(x.cmp(&y))
            });
        }
        b
    }
}

/// Per image row, the half-open pixel span `[x0, x1)` a block's data may cover.
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct Footprint {
    pub spans: Vec<(u32, u32)>,
}

impl Footprint {
    /// Nothing.
    pub fn empty(height: u32) -> Footprint {
        Footprint {
            spans: vec![(0, 0); height as usize],
        }
    }

    /// Every pixel.
    pub fn full(width: u32, height: u32) -> Footprint {
        Footprint {
            spans: vec![(0, width); height as usize],
        }
    }

    /// True when some pixel of `r` is inside the footprint.
    pub fn meets(&self, r: &crate::Region) -> bool {
        self.spans[r.y0 as usize..r.y1 as usize]
            .iter()
            .any(|&(a, b)| a.max(r.x0) < b.min(r.x1))
    }

    /// Pixels of `r` inside the footprint.
    pub fn pixels_in(&self, r: &crate::Region) -> u64 {
        self.spans[r.y0 as usize..r.y1 as usize]
            .iter()
            .map(|&(a, b)| b.min(r.x1).saturating_sub(a.max(r.x0)) as u64)
            .sum()
    }

    /// Merge another footprint into this one (span hull per row).
    pub fn union(&mut self, o: &Footprint) {
        for (s, &t) in self.spans.iter_mut().zip(&o.spans) {
            *s = match (*s, t) {
                ((a, b), t) if a >= b => t,
                (s, (c, d)) if c >= d => s,
                ((a, b), (c, d)) => (a.min(c), b.max(d)),
            };
        }
    }

    /// The conservative footprint of a box: the convex hull of its projected corners,
    /// rasterised by scanlines and padded by a pixel. A box reaching behind the eye covers
    /// the whole image.
    pub fn of_box(view: &View, b: &Aabb) -> Footprint {
        let (w, h) = (view.width, view.height);
        if b.is_empty() {
            return Footprint::empty(h);
        }
        if !(b.min.is_finite() && b.max.is_finite()) {
            return Footprint::full(w, h);
        }
        let mut pts = Vec::with_capacity(8);
        for c in b.corners() {
            match view.project(c) {
                Some((x, y, d)) if d > view.focal * 1e-6 && x.is_finite() && y.is_finite() => {
                    pts.push(Vec2::new(x, y))
                }
                _ => return Footprint::full(w, h),
            }
        }
        let hull = convex_hull(pts);
        let mut spans = vec![(0u32, 0u32); h as usize];
        let (ymin, ymax) = hull
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), p| {
                (a.min(p.y), b.max(p.y))
            });
        let r0 = (ymin - 1.0).floor().max(0.0) as i64;
        let r1 = ((ymax + 1.0).ceil() as i64).min(h as i64 - 1);
        for row in r0..=r1 {
            // The polygon clipped to the band [row − 1, row + 2] (pixel row padded by one).
            let (lo, hi) = (row as f32 - 1.0, row as f32 + 2.0);
            let (mut x0, mut x1) = (f32::INFINITY, f32::NEG_INFINITY);
            let m = hull.len();
            for i in 0..m {
                let (p, q) = (hull[i], hull[(i + 1) % m]);
                if p.y >= lo && p.y <= hi {
                    x0 = x0.min(p.x);
                    x1 = x1.max(p.x);
                }
                for yb in [lo, hi] {
                    if (p.y - yb) * (q.y - yb) < 0.0 {
                        let x = p.x + (q.x - p.x) * (yb - p.y) / (q.y - p.y);
                        x0 = x0.min(x);
                        x1 = x1.max(x);
                    }
                }
            }
            if x0 <= x1 {
                let a = (x0 - 1.5).floor().max(0.0).min(w as f32) as u32;
                let b = (x1 + 1.5).ceil().max(0.0).min(w as f32) as u32;
                spans[row as usize] = (a, b);
            }
        }
        Footprint { spans }
    }
}

/// Andrew's monotone chain; returns the hull counter-clockwise (any orientation works for
/// the scanline clipping above).
fn convex_hull(mut p: Vec<Vec2>) -> Vec<Vec2> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: Vec2, a: Vec2, b: Vec2| (a - o).perp_dot(b - o);
    let mut lower: Vec<Vec2> = Vec::new();
    for &q in &p {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], q) <= 0.0 {
            lower.pop();
        }
        lower.push(q);
    }
    let mut upper: Vec<Vec2> = Vec::new();
    for &q in p.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], q) <= 0.0 {
            upper.pop();
        }
        upper.push(q);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Brewster samples at global indices along each ray instead of stepping a voxel
        /// DDA; what must hold instead is that every sample height, on slice planes,
        /// between them, beyond the ends, for axis-aligned and nearly axis-aligned rays
        /// (dz = 0 or tiny), belongs to exactly one block, the one `owner` names, and
        /// that ownership along a ray is monotone.
        #[test]
        fn every_sample_height_has_exactly_one_owning_block(
            nz in 2usize..200, gaps in 1usize..40,
            z0 in -50.0f32..250.0, dz in prop_oneof![Just(0.0f32), -1e-6f32..1e-6, -3.0f32..3.0],
            k in 0u32..400, on_plane in any::<bool>(),
        ) {
            let plan = BlockPlan::new(nz, gaps);
            let mut qz = z0 + dz * k as f32;
            if on_plane {
                qz = plan.planes[k as usize % plan.planes.len()] as f32;
            }
            let owners: Vec<usize> = (0..plan.len()).filter(|&j| plan.slab(j).owns(qz)).collect();
            prop_assert_eq!(owners.len(), 1, "qz {} owned by {:?}", qz, owners);
            prop_assert_eq!(owners[0], plan.owner(qz));
            let next = qz + dz.abs();
            prop_assert!(plan.owner(next) >= plan.owner(qz));
        }
    }

    #[test]
    fn plan_covers_slices_with_two_slice_blocks_and_owner_is_half_open() {
        let p = BlockPlan::new(6, 1);
        assert_eq!(p.planes, vec![0, 1, 2, 3, 4, 5]);
        assert_eq!(p.len(), 5);
        assert_eq!(p.owner(-3.0), 0);
        assert_eq!(p.owner(0.99), 0);
        assert_eq!(p.owner(1.0), 1);
        assert_eq!(p.owner(4.5), 4);
        assert_eq!(p.owner(99.0), 4);
        assert_eq!(p.window(2, 6), (1, 4), "four slices for a two-slice block");
        assert_eq!(BlockPlan::new(10, 4).planes, vec![0, 4, 8, 9]);
        assert_eq!(BlockPlan::single(10).planes, vec![0, 9]);
        assert_eq!(BlockPlan::single(1).planes, vec![0, 0]);
        assert_eq!(BlockPlan::single(1).owner(0.0), 0);
        for plan in [
            BlockPlan::new(6, 1),
            BlockPlan::new(10, 4),
            BlockPlan::single(7),
        ] {
            for i in -20..200 {
                let qz = i as f32 * 0.07 - 1.0;
                for j in 0..plan.len() {
                    assert_eq!(
                        plan.slab(j).owns(qz),
                        plan.owner(qz) == j,
                        "{:?} j {j} qz {qz}",
                        plan.planes
                    );
                }
            }
        }
    }

    #[test]
    fn loading_order_follows_the_eye() {
        let p = BlockPlan::new(9, 2); // planes 0,2,4,6,8: 4 blocks
        assert_eq!(loading_order(&p, -5.0, 9).0, vec![0, 1, 2, 3]);
        assert_eq!(loading_order(&p, 20.0, 9).0, vec![3, 2, 1, 0]);
        let (o, name) = loading_order(&p, 4.5, 9);
        assert_eq!((o, name), (vec![2, 3, 1, 0], "centre-outwards"));
    }

    #[test]
    fn hull_of_square_with_inner_point() {
        let h = convex_hull(vec![
            Vec2::new(0.0, 0.0),
            Vec2::new(1.0, 0.0),
            Vec2::new(0.5, 0.5),
            Vec2::new(1.0, 1.0),
            Vec2::new(0.0, 1.0),
        ]);
        assert_eq!(h.len(), 4);
    }
}

#[cfg(test)]
mod footprint_tests {
    use super::*;
    use brewster_math::CameraDesc;

    #[test]
    fn footprint_contains_every_pixel_whose_ray_meets_the_box() {
        let views = [
            CameraDesc {
                from: Vec3::new(-230.0, -500.0, 300.0),
                at: Vec3::new(0.0, -10.0, 5.0),
                fov_deg: 40.0,
                ..CameraDesc::default()
            },
            CameraDesc {
                from: Vec3::new(300.0, 200.0, -100.0),
                at: Vec3::ZERO,
                fov_deg: 60.0,
                ..CameraDesc::default()
            },
        ];
        let boxes = [
            Aabb::new(
                Vec3::new(-88.0, -110.0, -40.0),
                Vec3::new(88.0, 104.0, -30.0),
            ),
            Aabb::new(Vec3::new(-10.0, -10.0, -10.0), Vec3::new(10.0, 10.0, 10.0)),
            Aabb::new(Vec3::new(-50.0, -5.0, 20.0), Vec3::new(60.0, 5.0, 21.0)),
        ];
        for c in views {
            let v = c.view(72, 60).unwrap();
            for b in boxes {
                let f = Footprint::of_box(&v, &b);
                for y in 0..60u32 {
                    for x in 0..72u32 {
                        let r = v.ray(x as f32 + 0.5, y as f32 + 0.5);
                        if let Some((_, t1)) = b.clip(&r) {
                            if t1 >= 0.0 {
                                let (a, e) = f.spans[y as usize];
                                assert!(
                                    x >= a && x < e,
                                    "pixel ({x},{y}) meets {b:?} but span is {a}..{e}"
                                );
                            }
                        }
                    }
                }
            }
        }
    }
}
