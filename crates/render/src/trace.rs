//! Trace (DESIGN §2): per pixel, merge the equidistant volume samples, the sorted
//! geometry intersections and the cutting objects' boundaries into one ordered list of
//! events; read the material between consecutive events; shade; composite front to back
//! into the pixel's z-buffer entry.
//!
//! Samples sit at `t = k · step` along the ray (global indices, so any block or tile
//! split reproduces the same samples). Between two samples the classification is
//! piecewise constant: where the two samples fall into different cells the boundary is
//! placed by linear interpolation of the value (trilinear) or at the midpoint (nearest,
//! labels), so a material boundary is located to well below one step.

use crate::prepare::{PreparedScene, PreparedVolume};
use crate::shade::{normal_from_gradient, shade};
use crate::stats::Counters;
use crate::zbuffer::Entry;
use brewster_geometry::SurfaceHit;
use brewster_math::{Ray, Vec2, Vec3};
use brewster_scene::MaterialId;

/// A surface crossing with what the trace needs to composite it.
#[derive(Clone, Copy, Debug)]
struct Hit {
    t: f32,
    normal: Vec3,
    #[allow(dead_code)] // textures (issue 5) read it
    uv: Vec2,
    material: MaterialId,
    /// The cut bit of the object, if it is a visible cutting object.
    own: u64,
}

/// Per-thread buffers reused from ray to ray (no allocation per ray or sample).
#[derive(Default)]
pub(crate) struct Scratch {
    hits: Vec<Hit>,
    tmp: Vec<SurfaceHit>,
    intervals: Vec<(f32, f32)>,
    events: Vec<(f32, u64, bool)>,
    spans: Vec<(f32, u64)>,
    crossings: Vec<(f32, u32)>,
}

/// One volume sample.
#[derive(Clone, Copy, Debug)]
struct Sample {
    t: f32,
    value: f32,
    cell: u32,
    /// Shaded colour for the sample's own cell, once computed.
    color: Option<Vec3>,
    /// Unit normal from the gradient (only for visible, lit materials; `None` where the
    /// field is flat).
    normal: Option<Vec3>,
}

/// The cutting-object state along the ray: spans of constant active-cut mask.
struct CutCursor<'a> {
    spans: &'a [(f32, u64)],
    i: usize,
}

impl CutCursor<'_> {
    #[inline]
    fn mask(&self) -> u64 {
        self.spans[self.i].1
    }
    #[inline]
    fn next_change(&self) -> f32 {
        self.spans.get(self.i + 1).map_or(f32::INFINITY, |s| s.0)
    }
    #[inline]
    fn advance_to(&mut self, t: f32) {
        while self.next_change() <= t {
            self.i += 1;
        }
    }
}

/// Everything one ray's trace reads and writes.
struct Tracer<'a> {
    ps: &'a PreparedScene,
    vol: Option<&'a PreparedVolume>,
    ray: &'a Ray,
    hits: &'a [Hit],
    hi: usize,
    cut: CutCursor<'a>,
    entry: &'a mut Entry,
    counters: &'a mut Counters,
    /// Index-space ray origin and direction.
    q0: Vec3,
    dq: Vec3,
}

/// Trace `ray` to the end and leave its state in `entry`.
pub(crate) fn trace_ray(
    ps: &PreparedScene,
    vol: Option<&PreparedVolume>,
    ray: &Ray,
    entry: &mut Entry,
    scratch: &mut Scratch,
    counters: &mut Counters,
) {
    counters.rays += 1;
    collect_hits(ps, ray, scratch, counters);
    collect_cuts(ps, ray, scratch, counters);
    let Scratch {
        hits,
        spans,
        crossings,
        ..
    } = scratch;
    let (q0, dq) = match vol {
        Some(v) => (
            (ray.origin - v.origin) * v.inv_spacing,
            ray.dir * v.inv_spacing,
        ),
        None => (Vec3::ZERO, Vec3::ZERO),
    };
    let mut tr = Tracer {
        ps,
        vol,
        ray,
        hits,
        hi: 0,
        cut: CutCursor { spans, i: 0 },
        entry,
        counters,
        q0,
        dq,
    };
    tr.run(crossings);
    tr.entry.done = true;
}

/// Every drawn surface crossing along the ray, sorted by distance.
fn collect_hits(ps: &PreparedScene, ray: &Ray, s: &mut Scratch, c: &mut Counters) {
    s.hits.clear();
    for o in &ps.surfaces {
        match o.bounds.clip(ray) {
            Some((_, t1)) if t1 >= 0.0 => {}
            _ => continue,
        }
        c.geometry_tests += 1;
        s.tmp.clear();
        o.object.intersect(ray, 0.0, f32::INFINITY, &mut s.tmp);
        s.hits.extend(s.tmp.iter().map(|h| Hit {
            t: h.t,
            normal: h.normal,
            uv: h.uv,
            material: o.material,
            own: o.cut_bit,
        }));
    }
    s.hits.sort_by(|a, b| a.t.total_cmp(&b.t));
}

/// The spans of constant active-cut mask along the ray.
fn collect_cuts(ps: &PreparedScene, ray: &Ray, s: &mut Scratch, c: &mut Counters) {
    s.spans.clear();
    s.spans.push((f32::NEG_INFINITY, 0));
    if ps.cuts.is_empty() {
        return;
    }
    s.events.clear();
    for (i, cut) in ps.cuts.iter().enumerate() {
        match cut.bounds.clip(ray) {
            Some((_, t1)) if t1 >= 0.0 => {}
            _ => continue,
        }
        c.geometry_tests += 1;
        s.intervals.clear();
        cut.object.intervals(ray, &mut s.intervals);
        let bit = 1u64 << i;
        for &(a, b) in &s.intervals {
            if a < b {
                s.events.push((a, bit, true));
                s.events.push((b, bit, false));
            }
        }
    }
    s.events.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut mask = 0u64;
    let mut k = 0;
    while k < s.events.len() {
        let t = s.events[k].0;
        while k < s.events.len() && s.events[k].0 == t {
            let (_, bit, enter) = s.events[k];
            if enter {
                mask |= bit;
            } else {
                mask &= !bit;
            }
            k += 1;
        }
        s.spans.push((t, mask));
    }
}

impl Tracer<'_> {
    #[inline]
    fn done(&self) -> bool {
        self.entry.transmittance < self.ps.min_transmittance
    }

    fn run(&mut self, crossings: &mut Vec<(f32, u32)>) {
        if let Some(vol) = self.vol {
            if let Some((ta, tb)) = vol.bounds.clip(self.ray) {
                let step = self.ps.step;
                let k0 = (ta.max(0.0) / step).ceil();
                let k1 = (tb / step).floor();
                if tb >= 0.0 && k1 >= k0 {
                    let t_first = k0 * step;
                    self.hits_before(t_first);
                    let mut prev = self.sample(t_first);
                    let mut k = k0 + 1.0;
                    while k <= k1 && !self.done() {
                        let mut cur = self.sample(k * step);
                        self.integrate(&mut prev, &mut cur, crossings);
                        prev = cur;
                        k += 1.0;
                    }
                }
            }
        }
        self.hits_before(f32::INFINITY);
    }

    /// Take the volume sample at `t`. Its normal is computed here, while the data around
    /// it is resident, whenever its material is visible and lit; everything later (the
    /// interval to the next sample) uses only sample quantities, so a ray can be split
    /// between blocks at any sample without changing a bit.
    #[inline]
    fn sample(&mut self, t: f32) -> Sample {
        let vol = self.vol.expect("sampling needs a volume");
        let q = self.q0 + self.dq * t;
        let (value, cell) = vol.value_and_cell(q);
        self.counters.volume_samples += 1;
        let ci = vol.cell(cell);
        let lit = ci.sigma > 0.0
            && self.ps.materials[ci.material as usize].phong
            && !self.ps.lights.is_empty();
        let normal = if lit {
            normal_from_gradient(vol.gradient(q))
        } else {
            None
        };
        Sample {
            t,
            value,
            cell,
            color: None,
            normal,
        }
    }

    /// Composite every surface crossing before `t_lim` (in order).
    fn hits_before(&mut self, t_lim: f32) {
        while self.hi < self.hits.len() && self.hits[self.hi].t < t_lim && !self.done() {
            self.surface(self.hi);
            self.hi += 1;
        }
    }

    fn surface(&mut self, i: usize) {
        let h = self.hits[i];
        self.cut.advance_to(h.t);
        if !self.ps.allowed(h.material, self.cut.mask(), h.own) {
            return;
        }
        let m = &self.ps.materials[h.material as usize];
        if m.surface_alpha <= 0.0 {
            return;
        }
        let n = if h.normal.dot(self.ray.dir) > 0.0 {
            -h.normal
        } else {
            h.normal
        };
        let col = shade(
            m,
            Some(n),
            self.ray.dir,
            self.ray.at(h.t),
            &self.ps.lights,
            false,
        );
        self.entry.surface(col, m.surface_alpha, h.t);
    }

    /// The colour of material `cell` shaded with sample `s`'s normal.
    fn color(&self, s: &mut Sample, cell: u32) -> Vec3 {
        let vol = self.vol.expect("volume");
        let own = cell == s.cell;
        if own {
            if let Some(c) = s.color {
                return c;
            }
        }
        let m = &self.ps.materials[vol.cell(cell).material as usize];
        let c = shade(
            m,
            s.normal,
            self.ray.dir,
            self.ray.at(s.t),
            &self.ps.lights,
            true,
        );
        if own {
            s.color = Some(c);
        }
        c
    }

    /// Integrate the ray between samples `a` and `b`.
    fn integrate(&mut self, a: &mut Sample, b: &mut Sample, xs: &mut Vec<(f32, u32)>) {
        let vol = self.vol.expect("volume");
        let (ta, tb) = (a.t, b.t);
        self.cut.advance_to(ta);
        let next_hit = self.hits.get(self.hi).map_or(f32::INFINITY, |h| h.t);
        if a.cell == b.cell && next_hit >= tb && self.cut.next_change() >= tb {
            // The common case: one material, nothing in between.
            let ci = vol.cell(a.cell);
            if ci.sigma > 0.0 && self.ps.allowed(ci.material, self.cut.mask(), 0) {
                let c = (self.color(a, a.cell) + self.color(b, b.cell)) * 0.5;
                self.entry.absorb(c, ci.sigma, ci.alpha_step, ta, tb);
            }
            return;
        }
        self.crossings(a, b, xs);
        let mut t = ta;
        let mut cell = a.cell;
        let mut xi = 0;
        loop {
            let t_mat = xs.get(xi).map_or(f32::INFINITY, |x| x.0);
            let t_hit = self.hits.get(self.hi).map_or(f32::INFINITY, |h| h.t);
            let t_next = t_mat.min(t_hit).min(self.cut.next_change()).min(tb).max(t);
            if t_next > t {
                self.segment(t, t_next, cell, a, b);
                if self.done() {
                    return;
                }
            }
            t = t_next;
            self.cut.advance_to(t);
            while xi < xs.len() && xs[xi].0 <= t {
                cell = xs[xi].1;
                xi += 1;
            }
            while self.hi < self.hits.len()
                && self.hits[self.hi].t <= t
                && self.hits[self.hi].t < tb
            {
                self.surface(self.hi);
                self.hi += 1;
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
    fn segment(&mut self, t0: f32, t1: f32, cell: u32, a: &mut Sample, b: &mut Sample) {
        let vol = self.vol.expect("volume");
        let ci = vol.cell(cell);
        if ci.sigma <= 0.0 || !self.ps.allowed(ci.material, self.cut.mask(), 0) {
            return;
        }
        let len = t1 - t0;
        let (c, alpha) = if len == b.t - a.t {
            (
                (self.color(a, cell) + self.color(b, cell)) * 0.5,
                ci.alpha_step,
            )
        } else {
            let mid = 0.5 * (t0 + t1);
            let u = (mid - a.t) / (b.t - a.t);
            let n = match (a.normal, b.normal) {
                (Some(na), Some(nb)) => (na + (nb - na) * u).try_normalize().or(Some(nb)),
                (na, nb) => na.or(nb),
            };
            let m = &self.ps.materials[ci.material as usize];
            let c = shade(m, n, self.ray.dir, self.ray.at(mid), &self.ps.lights, true);
            (c, 1.0 - (-ci.sigma * len).exp())
        };
        self.entry.absorb(c, ci.sigma, alpha, t0, t1);
    }
}
