//! Interval integration between two samples: the cells' boundaries placed by
//! interpolating the value (the root search of `roots`), each piece
//! shaded and composited.

use super::*;

impl Tracer<'_> {
    /// Integrate between samples `a` and `b` of one cell with nothing in between.
    #[inline]
    pub(super) fn interval(&mut self, a: &mut Sample, b: &mut Sample) {
        let vol = self.vol.expect("volume");
        let ci = vol.cell(a.cell);
        if ci.sigma > 0.0 && self.ps.allowed(ci.material, self.mask(), 0) {
            let c = (self.color(a, a.cell) + self.color(b, b.cell)) * 0.5;
            let e = mean(a.emph, b.emph, 0.5);
            let ci = self.tf_cell(ci, a, b, 0.5);
            let (sigma, alpha) = Self::opacity(ci, e, b.t - a.t, !self.has_tf());
            self.absorb(c, sigma, alpha, a.t, b.t);
        }
    }

    /// Integrate the ray between samples `a` and `b`.
    pub(super) fn integrate(&mut self, a: &mut Sample, b: &mut Sample, xs: &mut Vec<(f32, u32)>) {
        let (ta, tb) = (a.t, b.t);
        self.cuts_to(ta);
        if a.cell == b.cell && self.next_hit() >= tb && self.next_cut_change() >= tb {
            // The common case: one material, nothing in between.
            self.interval(a, b);
            return;
        }
        self.crossings(a, b, xs);
        let mut t = ta;
        let mut cell = a.cell;
        let mut xi = 0;
        loop {
            let t_mat = xs.get(xi).map_or(f32::INFINITY, |x| x.0);
            let t_hit = self.next_hit();
            let t_next = t_mat.min(t_hit).min(self.next_cut_change()).min(tb).max(t);
            if t_next > t {
                self.segment(t, t_next, cell, a, b);
                if self.done() {
                    return;
                }
            }
            t = t_next;
            self.cuts_to(t);
            while xi < xs.len() && xs[xi].0 <= t {
                cell = xs[xi].1;
                xi += 1;
            }
            while let Some(h) = self.cur.hits.get(self.cur.hi).copied() {
                if h.t > t || h.t >= tb {
                    break;
                }
                self.surface(h);
                self.cur.hi += 1;
                if self.done() {
                    return;
                }
            }
            if t >= tb {
                return;
            }
        }
    }

    /// Material boundaries between two samples, as (t, cell after).
    fn crossings(&self, a: &Sample, b: &Sample, out: &mut Vec<(f32, u32)>) {
        out.clear();
        if a.cell == b.cell {
            return;
        }
        let vol = self.vol.expect("volume");
        let dt = b.t - a.t;
        if vol.midpoint_boundaries() {
            out.push((a.t + 0.5 * dt, b.cell));
            return;
        }
        let edges = vol.class.edges();
        let (va, vb) = (a.value, b.value);
        if b.cell > a.cell {
            for i in a.cell..b.cell {
                let u = ((edges[i as usize] - va) / (vb - va)).clamp(0.0, 1.0);
                out.push((a.t + u * dt, i + 1));
            }
        } else {
            for i in (b.cell..a.cell).rev() {
                let u = ((va - edges[i as usize]) / (va - vb)).clamp(0.0, 1.0);
                out.push((a.t + u * dt, i));
            }
        }
    }

    /// Composite the volume between `t0` and `t1`, all of material cell `cell`: a piece
    /// of an interval split by a boundary, shaded at its own midpoint with the normal
    /// interpolated between the two samples' normals, so the result does not depend on
    /// where the samples happened to fall (no "wood grain") and needs no voxel access.
    pub(super) fn segment(&mut self, t0: f32, t1: f32, cell: u32, a: &mut Sample, b: &mut Sample) {
        let vol = self.vol.expect("volume");
        let ci = vol.cell(cell);
        if ci.sigma <= 0.0 || !self.ps.allowed(ci.material, self.mask(), 0) {
            return;
        }
        let len = t1 - t0;
        let (c, (sigma, alpha)) = if len == b.t - a.t {
            let ci = self.tf_cell(ci, a, b, 0.5);
            (
                (self.color(a, cell) + self.color(b, cell)) * 0.5,
                Self::opacity(ci, mean(a.emph, b.emph, 0.5), len, !self.has_tf()),
            )
        } else {
            let mid = 0.5 * (t0 + t1);
            let u = (mid - a.t) / (b.t - a.t);
            let n = match (a.normal, b.normal) {
                (Some(na), Some(nb)) => (na + (nb - na) * u).try_normalize().or(Some(nb)),
                (na, nb) => na.or(nb),
            };
            // A transfer function is read at the piece's own value.
            let (ci, albedo) = match &vol.tf {
                Some(t) => {
                    let (sigma, c) = t.lookup(a.value + (b.value - a.value) * u);
                    (
                        crate::prepare::CellInfo {
                            sigma,
                            alpha_step: 0.0,
                            ..ci
                        },
                        Some(c),
                    )
                }
                None => (ci, None),
            };
            let c = self.shade_at(ci.material, albedo, n, mid, None, true);
            (c, Self::opacity(ci, mean(a.emph, b.emph, u), len, false))
        };
        self.absorb(c, sigma, alpha, t0, t1);
    }
}

/// `a + (b − a) · u` where both are known, else whichever is.
#[inline]
fn mean(a: Option<f32>, b: Option<f32>, u: f32) -> Option<f32> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a + (b - a) * u),
        (a, b) => a.or(b),
    }
}
