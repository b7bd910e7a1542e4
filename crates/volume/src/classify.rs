//! Classification: scalar values (or labels) → material ids (paper §1, "classification").
//!
//! A [`Classification`] is compiled into *cells*: the value axis is cut at every range
//! edge, and each cell maps to one material. Two samples in the same cell need no
//! boundary search; samples in different cells let the trace place the material boundary
//! between them (by linear interpolation of the value for [`Interpolation::Trilinear`], at
//! the midpoint for [`Interpolation::Nearest`]).

use serde::{Deserialize, Serialize};

/// Index into the scene's material database. `EMPTY` (0) is "no material": invisible.
pub type MaterialId = u16;

/// The material id of empty space.
pub const EMPTY: MaterialId = 0;

/// Values in `[from, to)` are `material`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Range {
    /// Lowest value included.
    pub from: f32,
    /// First value excluded.
    pub to: f32,
    /// The material of these values.
    pub material: MaterialId,
}

/// How the volume is reconstructed between voxels before classifying.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Interpolation {
    /// The nearest voxel's value (or label): blocky, exact labels.
    Nearest,
    /// Trilinear interpolation of the scalar, then classification.
    #[default]
    Trilinear,
    /// Cubic B-spline interpolation (4×4×4 voxels, C² smooth, never outside the range
    /// of its voxels), then classification.
    Cubic,
}

brewster_math::names!(Interpolation, "interpolation", [
    Interpolation::Trilinear => "trilinear",
    Interpolation::Nearest => "nearest",
    Interpolation::Cubic => "cubic",
]);

/// Scalar ranges or a label table, compiled into cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Classification {
    /// Sorted cut points of the value axis (ranges only; empty for labels).
    edges: Vec<f32>,
    /// Material of each cell; for labels, indexed by the label value.
    cells: Vec<MaterialId>,
    /// True for a label table.
    labels: bool,
    /// A transfer function colouring and weighting the non-empty cells per value.
    #[serde(default)]
    transfer: Option<Transfer>,
}

/// A piecewise-linear transfer function as VTK and ParaView users know it: opacity and
/// colour over the scalar value, linear between points and constant beyond the ends.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Transfer {
    /// `(value, opacity)` points, ascending; opacity is reached over `unit_distance`.
    pub opacity: Vec<(f32, f32)>,
    /// `(value, linear RGB)` points, ascending.
    pub color: Vec<(f32, [f32; 3])>,
    /// The ray length over which `opacity` is reached (VTK's scalar opacity unit distance).
    pub unit_distance: f32,
}

/// Piecewise-linear interpolation through `points` at `v`, constant beyond the ends.
fn piecewise<const N: usize>(points: &[(f32, [f32; N])], v: f32) -> [f32; N] {
    let i = points.partition_point(|p| p.0 <= v);
    match i {
        0 => points[0].1,
        i if i == points.len() => points[i - 1].1,
        i => {
            let ((a, pa), (b, pb)) = (points[i - 1], points[i]);
            let f = if b > a { (v - a) / (b - a) } else { 1.0 };
            let mut out = [0.0; N];
            for k in 0..N {
                out[k] = pa[k] + (pb[k] - pa[k]) * f;
            }
            out
        }
    }
}

impl Transfer {
    /// A transfer function, checked: at least one point each, values finite and
    /// ascending, opacities in `[0, 1]`, colours finite, a positive unit distance.
    pub fn new(
        opacity: Vec<(f32, f32)>,
        color: Vec<(f32, [f32; 3])>,
        unit_distance: f32,
    ) -> Result<Transfer, String> {
        if opacity.is_empty() || color.is_empty() {
            return Err(
                "a transfer function needs at least one opacity and one colour point".into(),
            );
        }
        let ascending = |v: &mut dyn Iterator<Item = f32>| {
            let v: Vec<f32> = v.collect();
            v.iter().all(|x| x.is_finite()) && v.windows(2).all(|w| w[0] <= w[1])
        };
        if !ascending(&mut opacity.iter().map(|p| p.0))
            || !ascending(&mut color.iter().map(|p| p.0))
        {
            return Err("transfer function values must be finite and ascending".into());
        }
        if let Some(p) = opacity.iter().find(|p| !(0.0..=1.0).contains(&p.1)) {
            return Err(format!(
                "transfer opacity {} at value {}: must be in [0, 1]",
                p.1, p.0
            ));
        }
        if color
            .iter()
            .any(|p| !p.1.iter().all(|c| c.is_finite() && *c >= 0.0))
        {
            return Err("transfer colours must be finite and not negative".into());
        }
        if !(unit_distance > 0.0 && unit_distance.is_finite()) {
            return Err(format!(
                "transfer unit_distance {unit_distance}: must be positive"
            ));
        }
        Ok(Transfer {
            opacity,
            color,
            unit_distance,
        })
    }

    /// Opacity over `unit_distance` at value `v`.
    pub fn opacity_at(&self, v: f32) -> f32 {
        let pts: Vec<(f32, [f32; 1])> = self.opacity.iter().map(|&(x, a)| (x, [a])).collect();
        piecewise(&pts, v)[0]
    }

    /// Linear RGB at value `v`.
    pub fn color_at(&self, v: f32) -> [f32; 3] {
        piecewise(&self.color, v)
    }

    /// Extinction per unit length at value `v`: `1 − exp(−σ·unit) = opacity`.
    pub fn sigma_at(&self, v: f32) -> f32 {
        let a = self.opacity_at(v).clamp(0.0, 1.0);
        if a <= 0.0 {
            0.0
        } else {
            -(1.0 - a).max(1e-7).ln() / self.unit_distance
        }
    }

    /// The value range the points span.
    pub fn range(&self) -> (f32, f32) {
        let lo = self.opacity[0].0.min(self.color[0].0);
        let hi = self.opacity[self.opacity.len() - 1]
            .0
            .max(self.color[self.color.len() - 1].0);
        (lo, hi)
    }

    /// Cut points between value intervals of zero opacity and the rest: the cells of the
    /// classification (empty ones can be skipped as empty space).
    fn edges(&self) -> Vec<f32> {
        let o = &self.opacity;
        let mut edges = Vec::new();
        for w in o.windows(2) {
            let (za, zb) = (w[0].1 <= 0.0, w[1].1 <= 0.0);
            // Where opacity leaves or reaches zero.
            if za && !zb {
                edges.push(w[0].0);
            }
            if !za && zb {
                edges.push(w[1].0);
            }
        }
        edges.dedup();
        edges
    }
}

/// A value inside cell `c` of the cut points `edges` (cell `c` spans
/// `[edges[c − 1], edges[c])`), to find the cell's material.
fn inside_cell(edges: &[f32], c: usize) -> f32 {
    match (c.checked_sub(1).map(|i| edges[i]), edges.get(c).copied()) {
        (Some(lo), Some(hi)) => lo + (hi - lo) * 0.5,
        (Some(lo), None) => lo + 1.0 + lo.abs(),
        (None, Some(hi)) => hi - 1.0 - hi.abs(),
        (None, None) => 0.0,
    }
}

impl Classification {
    /// Classify by value ranges. Where ranges overlap, the one listed first wins; values
    /// outside every range are [`EMPTY`].
    pub fn ranges(ranges: &[Range]) -> Classification {
        let mut edges: Vec<f32> = ranges
            .iter()
            .flat_map(|r| [r.from, r.to])
            .filter(|v| v.is_finite())
            .collect();
        edges.sort_by(f32::total_cmp);
        edges.dedup();
        // Cell c spans [edges[c-1], edges[c]); pick each cell's material at a point inside.
        let cells = (0..=edges.len())
            .map(|c| {
                let probe = inside_cell(&edges, c);
                ranges
                    .iter()
                    .find(|r| probe >= r.from && probe < r.to)
                    .map_or(EMPTY, |r| r.material)
            })
            .collect();
        Classification {
            edges,
            cells,
            labels: false,
            transfer: None,
        }
    }

    /// Classify by a transfer function: values of zero opacity are empty, the others
    /// `material` (its shading coefficients), with colour and extinction from `tf`.
    pub fn transfer(tf: Transfer, material: MaterialId) -> Classification {
        let edges = tf.edges();
        let cells = (0..=edges.len())
            .map(|c| {
                let probe = inside_cell(&edges, c);
                if tf.opacity_at(probe) > 0.0 {
                    material
                } else {
                    EMPTY
                }
            })
            .collect();
        Classification {
            edges,
            cells,
            labels: false,
            transfer: Some(tf),
        }
    }

    /// The transfer function, if this classification is one.
    pub fn transfer_function(&self) -> Option<&Transfer> {
        self.transfer.as_ref()
    }

    /// This classification with `material`'s values empty: a material hidden from view
    /// (and skipped as empty space).
    pub fn without(&self, material: MaterialId) -> Classification {
        let mut c = self.clone();
        for m in &mut c.cells {
            if *m == material {
                *m = EMPTY;
            }
        }
        c
    }

    /// This classification with its transfer function's opacities scaled by `f`
    /// (clamped to 1); unchanged without one.
    pub fn opacity_scaled(&self, f: f32) -> Classification {
        let mut c = self.clone();
        if let Some(t) = &mut c.transfer {
            for p in &mut t.opacity {
                p.1 = (p.1 * f).clamp(0.0, 1.0);
            }
        }
        c
    }

    /// Classify a label volume: label value `l` is `table[l]`, other labels are empty.
    pub fn labels(table: Vec<MaterialId>) -> Classification {
        Classification {
            edges: Vec::new(),
            cells: table,
            labels: true,
            transfer: None,
        }
    }

    /// True for a label table.
    pub fn is_labels(&self) -> bool {
        self.labels
    }

    /// Cut points of the value axis, ascending.
    pub fn edges(&self) -> &[f32] {
        &self.edges
    }

    /// The cell of value `v`.
    #[inline]
    pub fn cell(&self, v: f32) -> u32 {
        if self.labels {
            let l = v.round();
            if l >= 0.0 && (l as usize) < self.cells.len() {
                l as u32
            } else {
                u32::MAX
            }
        } else {
            // Number of edges <= v: cells are half-open [lo, hi).
            self.edges.partition_point(|&e| e <= v) as u32
        }
    }

    /// The edges around value cell `c` — the last edge at or below its values and the
    /// first above them (`None`: unbounded) — so that `cell(v) == c` exactly when
    /// `lo <= v` and not `hi <= v`; `None` for a label table, whose cells are not value
    /// intervals, and for a cell past the last. Lets a sample loop test one cell with two
    /// comparisons.
    pub fn bounds(&self, c: u32) -> Option<(Option<f32>, Option<f32>)> {
        let c = c as usize;
        if self.labels || c > self.edges.len() {
            return None;
        }
        Some((
            c.checked_sub(1).and_then(|i| self.edges.get(i).copied()),
            self.edges.get(c).copied(),
        ))
    }

    /// Number of cells (value intervals, or label table entries).
    pub fn cell_count(&self) -> usize {
        self.cells.len()
    }

    /// The material of a cell.
    #[inline]
    pub fn cell_material(&self, c: u32) -> MaterialId {
        self.cells.get(c as usize).copied().unwrap_or(EMPTY)
    }

    /// The material of value `v`.
    #[inline]
    pub fn material(&self, v: f32) -> MaterialId {
        self.cell_material(self.cell(v))
    }

    /// Every material id this classification can produce.
    pub fn materials(&self) -> impl Iterator<Item = MaterialId> + '_ {
        self.cells.iter().copied().filter(|&m| m != EMPTY)
    }
}

/// Three-class Otsu thresholds `(t1, t2)` of a value histogram: background below `t1`,
/// a middle class up to `t2`, a dense class above. Used for the automatic transfer
/// function of `brewster render FILE`.
pub fn otsu3(hist: &[u64], lo: f32, hi: f32) -> (f32, f32) {
    let n = hist.len();
    if n < 3 {
        return (lo, hi);
    }
    let total: f64 = hist.iter().map(|&h| h as f64).sum();
    let mut p = vec![0.0f64; n + 1];
    let mut s = vec![0.0f64; n + 1];
    for i in 0..n {
        p[i + 1] = p[i] + hist[i] as f64 / total;
        s[i + 1] = s[i] + i as f64 * hist[i] as f64 / total;
    }
    let class = |a: usize, b: usize| {
        let w = p[b] - p[a];
        if w <= 0.0 {
            0.0
        } else {
            let m = s[b] - s[a];
            m * m / w
        }
    };
    let mut best = (f64::MIN, 1, 2);
    for t1 in 1..n - 1 {
        for t2 in t1 + 1..n {
            let v = class(0, t1) + class(t1, t2) + class(t2, n);
            if v > best.0 {
                best = (v, t1, t2);
            }
        }
    }
    let scale = (hi - lo) / n as f32;
    (lo + best.1 as f32 * scale, lo + best.2 as f32 * scale)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cmp::Ordering;

    fn c() -> Classification {
        Classification::ranges(&[
            Range {
                from: 40.0,
                to: 120.0,
                material: 1,
            },
            Range {
                from: 120.0,
                to: 200.0,
                material: 2,
            },
            Range {
                from: 200.0,
                to: 256.0,
                material: 3,
            },
        ])
    }

    #[test]
    fn a_cells_bounds_hold_exactly_its_values() {
        let c = c();
        let values = [
            -1e9, 0.0, 39.99, 40.0, 40.01, 119.99, 120.0, 199.0, 200.0, 256.0, 1e9,
        ];
        let n = c.cell_count() as u32;
        for cell in 0..n {
            let (lo, hi) = c.bounds(cell).expect("value cells");
            for v in values
                .into_iter()
                .chain([f32::NAN, f32::INFINITY, f32::NEG_INFINITY])
            {
                let above = |e: f32| matches!(e.partial_cmp(&v), Some(Ordering::Greater) | None);
                let inside = lo.is_none_or(|e| e <= v) && hi.is_none_or(above);
                assert_eq!(inside, c.cell(v) == cell, "cell {cell}, value {v}");
            }
        }
        assert_eq!(c.bounds(n), None);
        assert_eq!(Classification::labels(vec![EMPTY, 4]).bounds(1), None);
    }

    #[test]
    fn ranges_are_half_open_and_outside_is_empty() {
        let c = c();
        assert_eq!(c.material(0.0), EMPTY);
        assert_eq!(c.material(39.99), EMPTY);
        assert_eq!(c.material(40.0), 1);
        assert_eq!(c.material(119.9), 1);
        assert_eq!(c.material(120.0), 2);
        assert_eq!(c.material(255.0), 3);
        assert_eq!(c.material(256.0), EMPTY);
        assert_eq!(c.materials().collect::<Vec<_>>(), vec![1, 2, 3]);
    }

    #[test]
    fn first_listed_range_wins_on_overlap() {
        let c = Classification::ranges(&[
            Range {
                from: 0.0,
                to: 10.0,
                material: 5,
            },
            Range {
                from: 5.0,
                to: 20.0,
                material: 6,
            },
        ]);
        assert_eq!(c.material(7.0), 5);
        assert_eq!(c.material(12.0), 6);
    }

    #[test]
    fn labels_map_rounded_values_and_reject_others() {
        let c = Classification::labels(vec![EMPTY, 4, 7]);
        assert_eq!(c.material(1.0), 4);
        assert_eq!(c.material(2.2), 7);
        assert_eq!(c.material(3.0), EMPTY);
        assert_eq!(c.material(-1.0), EMPTY);
    }

    #[test]
    fn otsu_separates_three_clusters() {
        let mut h = vec![0u64; 256];
        for (centre, n) in [(10usize, 5000u64), (100, 3000), (200, 1000)] {
            for d in 0..5 {
                h[centre + d] += n;
            }
        }
        let (t1, t2) = otsu3(&h, 0.0, 256.0);
        assert!(t1 > 14.0 && t1 <= 100.0, "t1 = {t1}");
        assert!(t2 > 104.0 && t2 <= 200.0, "t2 = {t2}");
    }
}
