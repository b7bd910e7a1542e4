//! Shadow_Calculation's products (paper §3.1: "in the precalculation stage we create
//! shadow maps"): per shadow-casting light a *deep shadow map* (Lokovic & Veach 2000) —
//! the transmittance towards the light through volume and geometry, per texel of the
//! light's view, at evenly spaced depths — and, for comparison, exact shadow rays.
//!
//! A map is rendered by the ordinary pipeline from the light's point of view in probe
//! mode (the same blocks, buckets, cuts and compositing; each ray records its
//! transmittance at the depth bins instead of a colour), so a map can be split among
//! slaves like a frame and its texels are bit-identical however it was split.

use brewster_math::{Aabb, CameraDesc, Vec3, View};
use brewster_scene::LightKind;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

/// How far (in bounding radii of the data) a directional light's map is rendered from:
/// far enough that its rays are parallel to within 0.2°, near enough for f32 positions.
const DIRECTIONAL_DISTANCE: f32 = 256.0;

/// The depths at which a probe ray records its transmittance: `t0 + b·dt`, `b = 0..=n`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeepBins {
    /// Ray distance of the first bin.
    pub t0: f32,
    /// Distance between bins.
    pub dt: f32,
    /// Number of intervals (`n + 1` values per texel).
    pub n: u32,
}

impl DeepBins {
    /// Append to `deep` the transmittance at every bin up to a composite over `[t0, t1]`
    /// of extinction `sigma` that starts with transmittance `before` (a surface has
    /// `t0 = t1`): bins before `t0` see `before`, bins inside the segment its
    /// Beer–Lambert fall-off.
    #[inline]
    pub(crate) fn record(&self, deep: &mut Vec<f32>, before: f32, t0: f32, t1: f32, sigma: f32) {
        let n = self.n as usize;
        while deep.len() <= n {
            let tb = self.t0 + self.dt * deep.len() as f32;
            if tb <= t0 {
                deep.push(before);
            } else if tb < t1 {
                deep.push(before * brewster_math::exp(-sigma * (tb - t0)));
            } else {
                break;
            }
        }
    }

    /// Fill the bins after the ray's last composite with its final transmittance.
    pub(crate) fn finish(&self, deep: &mut Vec<f32>, last: f32) {
        deep.resize(self.n as usize + 1, last);
    }
}

/// Largest error the compression of a texel's transmittance function may add.
pub const COMPRESSION_TOLERANCE: f32 = 1.0 / 1024.0;

/// A knot of a compressed transmittance function: depth bin and transmittance × 65535.
pub type Knot = (u16, u16);

/// Compress one texel's transmittance at bins `0..values.len()` into the fewest knots
/// whose piecewise-linear interpolation stays within `eps` of every value (the "cone"
/// of Lokovic & Veach's deep shadow maps, in one pass).
pub fn compress(values: &[f32], eps: f32, out: &mut Vec<Knot>) {
    let n = values.len();
    if n == 0 {
        return;
    }
    let push = |out: &mut Vec<Knot>, bin: usize, t: f32| out.push((bin as u16, quantise(t)));
    let (mut a, mut va) = (0usize, values[0]);
    push(out, 0, va);
    let (mut lo, mut hi) = (f32::NEG_INFINITY, f32::INFINITY);
    // A leading run of the first value (a texel's transmittance is exactly 1 until its ray
    // meets something, often for most of its bins) never ends the first segment, and its
    // bounds are those of its last value: `(v − eps − va) / d` rises with `d` and
    // `(v + eps − va) / d` falls (division rounds monotonically), one below zero and one
    // above. So the run costs two divisions, not two per bin — the same knots.
    let run = values[1..].iter().take_while(|&&v| v == va).count();
    if run > 0 {
        let (v, d) = (values[run], run as f32);
        (lo, hi) = ((v - eps - va) / d, (v + eps - va) / d);
    }
    for (i, &v) in values.iter().enumerate().skip(1 + run) {
        let d = (i - a) as f32;
        let (l, h) = ((v - eps - va) / d, (v + eps - va) / d);
        if lo.max(l) > hi.min(h) {
            // The segment cannot reach `i`: end it at `i − 1` and start the next there.
            let end = i - 1;
            let ve = va + 0.5 * (lo + hi) * (end - a) as f32;
            push(out, end, ve);
            (a, va) = (end, ve);
            let d = (i - a) as f32;
            (lo, hi) = ((v - eps - va) / d, (v + eps - va) / d);
        } else {
            (lo, hi) = (lo.max(l), hi.min(h));
        }
    }
    if a + 1 < n {
        push(out, n - 1, va + 0.5 * (lo + hi) * (n - 1 - a) as f32);
    }
}

/// The value at fractional bin `u` of a compressed function.
#[inline]
fn evaluate(knots: &[Knot], u: f32) -> f32 {
    // The knots up to `u` (`k.0 as f32 <= u`), compared as integers: a whole-number bin
    // is at most `u` exactly when it is at most `u`'s whole part (none is, below 0 or NaN).
    // The search's chain of loads and compares is the lookup's latency; a conversion to
    // float in each step had made it a third longer.
    let i = if u >= 0.0 {
        let whole = u as u32;
        knots.partition_point(|k| u32::from(k.0) <= whole)
    } else {
        0
    };
    let v = |k: Knot| k.1 as f32;
    match i {
        0 => v(knots[0]),
        i if i == knots.len() => v(knots[i - 1]),
        i => {
            let (a, b) = (knots[i - 1], knots[i]);
            let f = (u - a.0 as f32) / (b.0 - a.0) as f32;
            v(a) + (v(b) - v(a)) * f
        }
    }
}

/// Texels per side of a map tile: the unit in which a farm ships maps to its slaves.
pub const SHADOW_TILE: u32 = 32;

/// One tile of a map: its texels' compressed transmittance, row-major.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShadowTile {
    /// Where each texel's knots start (one more than texels).
    pub offsets: Vec<u32>,
    /// The texels' knots.
    pub knots: Vec<Knot>,
}

impl ShadowTile {
    /// Texel `i`'s knots (row-major within the tile).
    #[inline]
    fn texel(&self, i: usize) -> &[Knot] {
        &self.knots[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }
}

/// A light's deep shadow map: transmittance towards the light for points seen by its
/// texels, as a function of the distance from the light, compressed per texel, in tiles
/// of [`SHADOW_TILE`]² texels. A slave holds only the tiles its regions look up; a
/// lookup in a tile it lacks is recorded ([`ShadowMap::missed`]) so the job fails
/// instead of returning a wrong pixel.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ShadowMap {
    /// The light's camera (a directional light's sits far away).
    pub view: View,
    /// Depths of the bins.
    pub bins: DeepBins,
    /// Tiles row by row (`None`: not held).
    pub tiles: Vec<Option<Arc<ShadowTile>>>,
    #[serde(skip)]
    missed: Arc<AtomicBool>,
}

impl PartialEq for ShadowMap {
    fn eq(&self, o: &ShadowMap) -> bool {
        self.view == o.view && self.bins == o.bins && self.tiles == o.tiles
    }
}

impl ShadowMap {
    /// A map of `layout` holding no tile yet.
    pub fn empty(layout: &ShadowLayout) -> ShadowMap {
        let n = layout.view.width.div_ceil(SHADOW_TILE);
        ShadowMap {
            view: layout.view,
            bins: layout.bins,
            tiles: vec![None; (n * n) as usize],
            missed: Arc::default(),
        }
    }

    /// Tiles per side.
    pub fn tiles_per_side(&self) -> u32 {
        self.view.width.div_ceil(SHADOW_TILE)
    }

    /// Texels per row of the tiles in tile column `tx` (the last column may be narrower).
    #[inline]
    fn tile_width(&self, tx: u32) -> u32 {
        (self.view.width - tx * SHADOW_TILE).min(SHADOW_TILE)
    }

    /// The texels tile `i` covers.
    pub fn tile_region(&self, i: u32) -> crate::Region {
        let (n, res) = (self.tiles_per_side(), self.view.width);
        let (tx, ty) = (i % n, i / n);
        crate::Region {
            x0: tx * SHADOW_TILE,
            y0: ty * SHADOW_TILE,
            x1: ((tx + 1) * SHADOW_TILE).min(res),
            y1: ((ty + 1) * SHADOW_TILE).min(res),
        }
    }

    /// Hold tile `i` (a well-formed tile of the right size; `false` otherwise).
    pub fn insert(&mut self, i: u32, tile: Arc<ShadowTile>) -> bool {
        let r = self.tile_region(i);
        let ok = (i as usize) < self.tiles.len()
            && tile.offsets.len() == r.pixels() as usize + 1
            && tile.offsets[0] == 0
            && tile.offsets.windows(2).all(|w| w[0] < w[1])
            && tile.offsets.last().copied() == Some(tile.knots.len() as u32)
            && tile.knots.iter().all(|k| k.0 as u32 <= self.bins.n);
        if ok {
            self.tiles[i as usize] = Some(tile);
        }
        ok
    }

    /// True when a lookup since the last call fell in a tile this map does not hold.
    pub fn missed(&self) -> bool {
        self.missed.swap(false, Ordering::Relaxed)
    }

    /// The light's view and depth bins for data inside `hybrid`, or `None` when the
    /// light sits inside the data's bounding sphere (no single view sees it all).
    pub fn layout(
        kind: &LightKind,
        hybrid: &Aabb,
        resolution: u32,
        bins: u32,
    ) -> Option<(View, DeepBins)> {
        if hybrid.is_empty() {
            return None;
        }
        let c = hybrid.center();
        let r = (hybrid.size().length() * 0.5).max(f32::MIN_POSITIVE);
        let from = match *kind {
            LightKind::Directional { dir } => c - dir.try_normalize()? * (r * DIRECTIONAL_DISTANCE),
            LightKind::Point { position } => position,
            LightKind::Headlight => return None,
        };
        let d = (from - c).length();
        if d.is_nan() || d <= r * 1.001 || !d.is_finite() {
            return None;
        }
        // A cone around the bounding sphere, a texel wider on each side.
        let half = (r / d).asin() * (1.0 + 2.0 / resolution as f32);
        let cam = CameraDesc {
            from,
            at: c,
            up: Vec3::Z,
            right: None,
            fov_deg: (2.0 * half).to_degrees().min(179.0),
            roll_deg: 0.0,
            projection: brewster_math::Projection::Perspective,
        };
        let view = cam.view(resolution, resolution).ok()?;
        let near = (hybrid.min.max(from.min(hybrid.max)) - from).length();
        let far = hybrid
            .corners()
            .iter()
            .map(|p| (*p - from).length())
            .fold(0.0f32, f32::max);
        let near = near.min(far);
        let n = bins.max(1);
        let dt = ((far - near) / n as f32).max(f32::MIN_POSITIVE * 1e6);
        Some((view, DeepBins { t0: near, dt, n }))
    }

    /// Bytes the map holds.
    pub fn bytes(&self) -> usize {
        self.tiles
            .iter()
            .flatten()
            .map(|t| t.offsets.len() * 4 + t.knots.len() * 4)
            .sum()
    }

    /// Transmittance from `p` towards the light. Bilinear across texels, linear across
    /// depth bins; 1 outside the map (nothing lies between). A surface point is looked up
    /// a bin and two texel widths towards the light so that it does not shadow itself
    /// (its own crossing lies between bins); a volume sample's transmittance is
    /// continuous and needs no such bias.
    #[inline]
    pub fn transmittance(&self, p: Vec3, surface: bool) -> f32 {
        let Some((x, y, depth)) = self.view.project(p) else {
            return 1.0;
        };
        let res = self.view.width as f32;
        let (fx, fy) = (x - 0.5, y - 0.5);
        if !(fx > -1.0 && fy > -1.0 && fx < res && fy < res) {
            return 1.0;
        }
        let t = (p - self.view.eye).length();
        let b = &self.bins;
        let bias = if surface {
            2.0 * self.view.pixel_size * depth / self.view.focal + b.dt
        } else {
            0.0
        };
        let u = ((t - bias - b.t0) / b.dt).clamp(0.0, b.n as f32);
        let n = self.view.width as i64;
        let per = self.tiles_per_side() as usize;
        let at = |ix: i64, iy: i64| -> f32 {
            let (ix, iy) = (ix.clamp(0, n - 1) as u32, iy.clamp(0, n - 1) as u32);
            let (tx, ty) = (ix / SHADOW_TILE, iy / SHADOW_TILE);
            let Some(tile) = &self.tiles[ty as usize * per + tx as usize] else {
                self.missed.store(true, Ordering::Relaxed);
                return 65535.0;
            };
            let tw = self.tile_width(tx);
            let i = ((iy % SHADOW_TILE) * tw + ix % SHADOW_TILE) as usize;
            evaluate(tile.texel(i), u)
        };
        let (x0, y0) = (fx.floor(), fy.floor());
        let (ax, ay) = (fx - x0, fy - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        // Each of the four texels evaluated once (the blend uses the left two twice).
        // Where all four lie inside one held tile (nearly always), that tile is found once.
        let tile = SHADOW_TILE as i64;
        let one_tile = (0..n - 1).contains(&x0)
            && (0..n - 1).contains(&y0)
            && x0 % tile + 1 < tile
            && y0 % tile + 1 < tile;
        let held = one_tile
            .then(|| {
                let (tx, ty) = ((x0 / tile) as usize, (y0 / tile) as usize);
                self.tiles[ty * per + tx].as_deref().map(|t| (t, tx as u32))
            })
            .flatten();
        let (a00, a10, a01, a11) = match held {
            Some((t, tx)) => {
                let tw = self.tile_width(tx) as usize;
                let i = (y0 % tile) as usize * tw + (x0 % tile) as usize;
                let ev = |i: usize| evaluate(t.texel(i), u);
                (ev(i), ev(i + 1), ev(i + tw), ev(i + tw + 1))
            }
            None => (
                at(x0, y0),
                at(x0 + 1, y0),
                at(x0, y0 + 1),
                at(x0 + 1, y0 + 1),
            ),
        };
        let top = a00 + (a10 - a00) * ax;
        let bot = a01 + (a11 - a01) * ax;
        (top + (bot - top) * ay) * (1.0 / 65535.0)
    }
}

/// A light whose shadow map a frame needs: the map's camera and depth bins.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShadowLayout {
    /// Index of the light in the scene.
    pub light: usize,
    /// The light's camera.
    pub view: View,
    /// Depths of the bins.
    pub bins: DeepBins,
}

/// The texels of one region of a light's map, as a slave renders them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ShadowPart {
    /// Index of the light in the scene.
    pub light: usize,
    /// Texels covered (row-major inside it).
    pub region: crate::Region,
    /// Where each texel's knots start (one more than texels).
    pub offsets: Vec<u32>,
    /// The texels' knots.
    pub knots: Vec<Knot>,
}

/// Why parts do not make a map.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum AssembleError {
    /// A part is malformed or lies outside the map.
    #[error("shadow map part {0:?} is malformed or outside the map")]
    BadPart(crate::Region),
    /// Some texel is covered by no part or by two.
    #[error("shadow map parts leave texel ({0}, {1}) uncovered or cover it twice")]
    Coverage(u32, u32),
}

impl ShadowMap {
    /// Put a map together from parts that cover it exactly once (in any order).
    pub fn assemble(
        layout: &ShadowLayout,
        parts: &[ShadowPart],
    ) -> Result<ShadowMap, AssembleError> {
        let res = layout.view.width;
        let n = (res * res) as usize;
        // Per texel: (part, index inside the part).
        let mut owner = vec![(u32::MAX, 0u32); n];
        for (pi, p) in parts.iter().enumerate() {
            let r = p.region;
            let bad = !r.fits(res, res)
                || p.offsets.len() != r.pixels() as usize + 1
                || p.offsets.windows(2).any(|w| w[0] >= w[1])
                || p.offsets.last().copied() != Some(p.knots.len() as u32)
                || p.offsets[0] != 0
                || p.knots.iter().any(|k| k.0 as u32 > layout.bins.n);
            if bad {
                return Err(AssembleError::BadPart(r));
            }
            for y in r.y0..r.y1 {
                for x in r.x0..r.x1 {
                    let o = &mut owner[(y * res + x) as usize];
                    if o.0 != u32::MAX {
                        return Err(AssembleError::Coverage(x, y));
                    }
                    *o = (pi as u32, (y - r.y0) * r.width() + (x - r.x0));
                }
            }
        }
        if let Some(i) = owner.iter().position(|o| o.0 == u32::MAX) {
            return Err(AssembleError::Coverage(i as u32 % res, i as u32 / res));
        }
        let mut map = ShadowMap::empty(layout);
        for i in 0..map.tiles.len() as u32 {
            let r = map.tile_region(i);
            let mut offsets = Vec::with_capacity(r.pixels() as usize + 1);
            let mut knots = Vec::new();
            offsets.push(0);
            for y in r.y0..r.y1 {
                for x in r.x0..r.x1 {
                    let (pi, k) = owner[(y * res + x) as usize];
                    let p = &parts[pi as usize];
                    let (a, b) = (
                        p.offsets[k as usize] as usize,
                        p.offsets[k as usize + 1] as usize,
                    );
                    knots.extend_from_slice(&p.knots[a..b]);
                    offsets.push(knots.len() as u32);
                }
            }
            map.tiles[i as usize] = Some(Arc::new(ShadowTile { offsets, knots }));
        }
        Ok(map)
    }
}
/// Quantise a transmittance to the map's 16 bits.
#[inline]
pub(crate) fn quantise(t: f32) -> u16 {
    (t.clamp(0.0, 1.0) * 65535.0).round() as u16
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn bins_follow_beer_lambert_and_surfaces() {
        let b = DeepBins {
            t0: 0.0,
            dt: 1.0,
            n: 6,
        };
        let mut d = Vec::new();
        // Volume over [0.5, 2.5] with σ = 1, then a half-opaque surface at 4.
        b.record(&mut d, 1.0, 0.5, 2.5, 1.0);
        let after = (-2.0f32).exp();
        b.record(&mut d, after, 4.0, 4.0, 0.0);
        b.finish(&mut d, after * 0.5);
        let e = |x: f32| (-x).exp();
        let want = [1.0, e(0.5), e(1.5), after, after, after * 0.5, after * 0.5];
        assert_eq!(d.len(), 7);
        for (a, w) in d.iter().zip(want) {
            assert!((a - w).abs() < 1e-6, "{d:?}");
        }
    }

    #[test]
    fn compression_stays_within_its_tolerance_with_few_knots() {
        let eps = COMPRESSION_TOLERANCE;
        let cases: Vec<Vec<f32>> = vec![
            vec![1.0; 129],
            (0..129).map(|i| (-(i as f32) * 0.03).exp()).collect(),
            (0..129)
                .map(|i| {
                    if i < 40 {
                        1.0
                    } else if i < 60 {
                        0.5
                    } else {
                        0.0
                    }
                })
                .collect(),
            (0..129)
                .map(|i| 0.5 + 0.4 * ((i as f32) * 0.7).sin() * (-(i as f32) * 0.01).exp())
                .collect(),
            vec![0.3],
            vec![0.9, 0.1],
        ];
        for v in cases {
            let mut k = Vec::new();
            compress(&v, eps, &mut k);
            assert_eq!(k[0].0, 0);
            assert_eq!(k.last().unwrap().0 as usize, v.len() - 1);
            for (i, &x) in v.iter().enumerate() {
                let y = evaluate(&k, i as f32) / 65535.0;
                assert!(
                    (x - y).abs() <= eps + 2e-5,
                    "bin {i}: {x} vs {y} ({} knots)",
                    k.len()
                );
            }
            if v.len() == 129 && v[0] == v[128] {
                assert_eq!(k.len(), 2);
            }
        }
        // A slab: constant, a steep fall, constant — a handful of knots, not 129.
        let mut k = Vec::new();
        let slab: Vec<f32> = (0..129)
            .map(|i| {
                if i < 50 {
                    1.0
                } else if i < 60 {
                    (-(i - 50) as f32 * 0.05).exp()
                } else {
                    (-0.5f32).exp()
                }
            })
            .collect();
        compress(&slab, eps, &mut k);
        assert!(k.len() <= 8, "{k:?}");
    }

    proptest! {
        /// Compression with a leading run taken in one step writes the knots of the
        /// bin-by-bin cone (the former code, kept here as the reference), for runs of
        /// any length, any tolerance, ±0 and NaN.
        #[test]
        fn a_leading_run_compresses_as_bin_by_bin(
            first in prop_oneof![Just(1.0f32), Just(0.0), Just(-0.0), 0.0f32..1.0],
            run in 0usize..300,
            rest in proptest::collection::vec(
                prop_oneof![0.0f32..1.0, Just(1.0), Just(f32::NAN), Just(-0.0)], 0..60),
            eps in prop_oneof![Just(COMPRESSION_TOLERANCE), 1e-9f32..0.1, Just(0.0)],
        ) {
            let reference = |values: &[f32], eps: f32, out: &mut Vec<Knot>| {
                let n = values.len();
                let push = |out: &mut Vec<Knot>, bin: usize, t: f32| out.push((bin as u16, quantise(t)));
                let (mut a, mut va) = (0usize, values[0]);
                push(out, 0, va);
                let (mut lo, mut hi) = (f32::NEG_INFINITY, f32::INFINITY);
                for (i, &v) in values.iter().enumerate().skip(1) {
                    let d = (i - a) as f32;
                    let (l, h) = ((v - eps - va) / d, (v + eps - va) / d);
                    if lo.max(l) > hi.min(h) {
                        let end = i - 1;
                        let ve = va + 0.5 * (lo + hi) * (end - a) as f32;
                        push(out, end, ve);
                        (a, va) = (end, ve);
                        let d = (i - a) as f32;
                        (lo, hi) = ((v - eps - va) / d, (v + eps - va) / d);
                    } else {
                        (lo, hi) = (lo.max(l), hi.min(h));
                    }
                }
                if a + 1 < n {
                    push(out, n - 1, va + 0.5 * (lo + hi) * (n - 1 - a) as f32);
                }
            };
            let mut values = vec![first; 1 + run];
            // (`rest` may go on with values equal to the first, −0 after 0 among them:
            // the run is then longer than `run`.)
            values.extend(rest);
            let (mut got, mut want) = (Vec::new(), Vec::new());
            compress(&values, eps, &mut got);
            reference(&values, eps, &mut want);
            prop_assert_eq!(got, want);
        }

        /// The search with whole-number compares finds the knot the float compare
        /// `k.0 as f32 <= u` finds, for any increasing bins and any `u` — below 0, −0,
        /// NaN, ±∞, fractions, past the last bin — so the value is the same, bit for bit.
        #[test]
        fn the_whole_number_search_is_the_float_search(
            steps in proptest::collection::vec((1u16..300, proptest::num::u16::ANY), 1..40),
            u in prop_oneof![
                -10.0f32..6000.0,
                (0u16..6000).prop_map(f32::from),
                proptest::sample::select(vec![
                    -0.0, 0.0, f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1e-30, 1e30,
                ]),
            ],
        ) {
            let mut bin = 0u16;
            let mut knots: Vec<Knot> = steps
                .iter()
                .enumerate()
                .map(|(n, &(d, v))| {
                    if n > 0 {
                        bin = bin.saturating_add(d);
                    }
                    (bin, v)
                })
                .collect();
            // (Bins strictly increase, as `compress` writes them.)
            knots.dedup_by_key(|k| k.0);
            let reference = |knots: &[Knot], u: f32| {
                let i = knots.partition_point(|k| k.0 as f32 <= u);
                let v = |k: Knot| k.1 as f32;
                match i {
                    0 => v(knots[0]),
                    i if i == knots.len() => v(knots[i - 1]),
                    i => {
                        let (a, b) = (knots[i - 1], knots[i]);
                        let f = (u - a.0 as f32) / (b.0 - a.0) as f32;
                        v(a) + (v(b) - v(a)) * f
                    }
                }
            };
            let (got, want) = (evaluate(&knots, u), reference(&knots, u));
            prop_assert!(got.to_bits() == want.to_bits() || (got.is_nan() && want.is_nan()),
                "u {u}: {got} vs {want} in {knots:?}");
        }
    }

    #[test]
    fn layout_sees_the_whole_box_and_refuses_a_light_inside() {
        let b = Aabb::new(Vec3::splat(-10.0), Vec3::splat(10.0));
        let (v, bins) = ShadowMap::layout(
            &LightKind::Point {
                position: Vec3::new(0.0, 0.0, 100.0),
            },
            &b,
            64,
            32,
        )
        .unwrap();
        for c in b.corners() {
            let (x, y, _) = v.project(c).unwrap();
            assert!(
                (0.0..=64.0).contains(&x) && (0.0..=64.0).contains(&y),
                "{x} {y}"
            );
            let t = (c - v.eye).length();
            assert!(t >= bins.t0 - 1e-3 && t <= bins.t0 + bins.dt * bins.n as f32 + 1e-3);
        }
        assert!(ShadowMap::layout(
            &LightKind::Point {
                position: Vec3::ZERO
            },
            &b,
            64,
            32
        )
        .is_none());
        assert!(
            ShadowMap::layout(&LightKind::Directional { dir: Vec3::NEG_Z }, &b, 64, 32).is_some()
        );
    }
}
