//! Which objects a ray tests in a block, and when: each object once per ray, in the
//! block where the ray enters its bounds; the surfaces' crossings and the cutting
//! objects' boundaries it finds, sorted into the cursor's event lists.

use super::*;

/// What a block does with an object for a ray.
enum Due {
    /// Already tested, or known never to be met.
    Settled,
    /// The ray enters its bounds in a later block.
    Later,
    /// The ray never meets its bounds.
    Never,
    /// The ray enters its bounds here: test it now.
    Now,
}

/// The bit of object `i` in a settled mask (objects past 64 are never marked).
#[inline]
fn bit(i: u32) -> u64 {
    if i < 64 {
        1u64 << i
    } else {
        0
    }
}

impl Tracer<'_> {
    /// Test the bucket's objects that this ray enters in this block (each object is
    /// tested once per ray: in the block where the ray first enters its bounds).
    pub(super) fn discover(&mut self, s: &mut Scratch) {
        if !self.ps.many_objects
            && self.cur.settled_surfaces & self.ps.all_surfaces == self.ps.all_surfaces
            && self.cur.settled_cuts & self.ps.all_cuts == self.ps.all_cuts
        {
            // Every object has been tested along this ray (in an earlier block) or never
            // will be: nothing is left to find, and the lists need not be walked.
            return;
        }
        match (self.blk.bsp, self.blk.lists) {
            (Some(bsp), Some(lists)) => {
                // The BSP's object lists: only objects attached to the leaves this ray's
                // stretch of the block crosses (plus those reaching outside the volume).
                s.candidates.clear();
                if let Some((t0, t1)) = self.block_span() {
                    let (q0, dq) = ([self.q0.x, self.q0.y], [self.dq.x, self.dq.y]);
                    bsp.objects_along(lists, q0, dq, t0, t1, &mut s.candidates);
                } else {
                    s.candidates.extend_from_slice(&lists.outside);
                }
                s.candidates.sort_unstable();
                s.candidates.dedup();
                let ids = std::mem::take(&mut s.candidates);
                let split = ids.partition_point(|&i| i & CUT_ID == 0);
                self.discover_surfaces(&ids[..split], s);
                let mut cuts = std::mem::take(&mut s.cuts);
                cuts.clear();
                cuts.extend(ids[split..].iter().map(|&i| i & !CUT_ID));
                self.discover_cuts(&cuts, s);
                (s.candidates, s.cuts) = (ids, cuts);
            }
            _ => {
                self.discover_surfaces(self.blk.surfaces, s);
                self.discover_cuts(self.blk.cuts, s);
            }
        }
    }

    /// The ray's parameter range inside the volume box within this block's slab (padded
    /// a little), or `None` when it has none.
    fn block_span(&self) -> Option<(f32, f32)> {
        let vol = self.vol?;
        let (ta, tb) = vol.bounds.clip(self.ray)?;
        let (mut lo, mut hi) = (ta.max(0.0), tb);
        let planes = &self.blk.plan.planes;
        let j = self.blk.j;
        if self.dq.z != 0.0 {
            let t = |p: usize| (p as f32 - self.q0.z) / self.dq.z;
            let (a, b) = (
                if j == 0 {
                    f32::NEG_INFINITY
                } else {
                    t(planes[j])
                },
                if j + 1 == self.blk.plan.len() {
                    f32::INFINITY
                } else {
                    t(planes[j + 1])
                },
            );
            let (a, b) = if a <= b { (a, b) } else { (b, a) };
            lo = lo.max(a - 1e-4 * (a.abs() + 1.0));
            hi = hi.min(b + 1e-4 * (b.abs() + 1.0));
        }
        (lo <= hi).then_some((lo, hi))
    }

    /// Whether object `i` with `bounds` is to be tested by this ray in this block: each
    /// object is tested once per ray, in the block where the ray enters its bounds.
    fn due(&mut self, bounds: &Aabb, settled: u64, i: u32) -> Due {
        if settled & bit(i) != 0 {
            return Due::Settled;
        }
        self.counters.object_checks += 1;
        match bounds.clip(self.ray) {
            Some((t0, t1)) if t1 >= 0.0 => {
                let t = t0.max(0.0);
                if self.blk.slab.owns(self.q0.z + self.dq.z * t) {
                    Due::Now
                } else {
                    Due::Later
                }
            }
            _ => Due::Never,
        }
    }

    fn discover_surfaces(&mut self, ids: &[u32], s: &mut Scratch) {
        let mut found = false;
        for &i in ids {
            let o = &self.ps.surfaces[i as usize];
            match self.due(&o.bounds, self.cur.settled_surfaces, i) {
                Due::Settled | Due::Later => continue,
                Due::Never => {
                    self.cur.settled_surfaces |= bit(i);
                    continue;
                }
                Due::Now => self.cur.settled_surfaces |= bit(i),
            }
            self.counters.geometry_tests += 1;
            s.tmp.clear();
            o.object
                .intersect(self.ray, self.cur.t_min, self.t_max, &mut s.tmp);
            for (sub, h) in s.tmp.iter().enumerate() {
                self.cur.hits.push(Hit {
                    t: h.t,
                    normal: h.normal,
                    uv: h.uv,
                    material: o.material,
                    own: o.cut_bit,
                    obj: i,
                    sub: sub as u32,
                });
                found = true;
            }
        }
        if found {
            let hi = self.cur.hi;
            self.cur.hits[hi..].sort_by(|a, b| {
                a.t.total_cmp(&b.t)
                    .then(a.obj.cmp(&b.obj))
                    .then(a.sub.cmp(&b.sub))
            });
        }
    }

    fn discover_cuts(&mut self, ids: &[u32], s: &mut Scratch) {
        let mut found = false;
        for &i in ids {
            let c = &self.ps.cuts[i as usize];
            match self.due(&c.bounds, self.cur.settled_cuts, i) {
                Due::Settled | Due::Later => continue,
                Due::Never => {
                    self.cur.settled_cuts |= bit(i);
                    continue;
                }
                Due::Now => self.cur.settled_cuts |= bit(i),
            }
            self.counters.geometry_tests += 1;
            s.intervals.clear();
            c.object.intervals(self.ray, &mut s.intervals);
            let bit = 1u64 << i;
            for &(a, b) in &s.intervals {
                if a < b {
                    self.cur.cuts.push(CutEvent {
                        t: a,
                        bit,
                        enter: true,
                    });
                    self.cur.cuts.push(CutEvent {
                        t: b,
                        bit,
                        enter: false,
                    });
                    found = true;
                }
            }
        }
        if found {
            let ci = self.cur.ci;
            self.cur.cuts[ci..].sort_by(|a, b| {
                a.t.total_cmp(&b.t)
                    .then(a.enter.cmp(&b.enter))
                    .then(a.bit.cmp(&b.bit))
            });
        }
    }
}
