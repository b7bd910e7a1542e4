//! Transfer functions as the trace reads them, Global_Update products: the table of
//! extinction and colour ([`TfTable`]) and its pre-integration.
//!
//! Pre-integrated classification (Engel, Kraus & Ertl 2001):
//! what the slab between two samples of a transfer-function volume contributes, as a
//! function of its front and back values, with the value taken to run linearly between
//! them. Sampling the transfer function only at the samples misses what lies between
//! them — the "wood grain" of equidistant sampling wherever a steep part of the transfer
//! function is crossed; the slab's integral does not.
//!
//! The (front, back) table is held in two parts, so that neither is quantised in value:
//! - the **integral functions** `Σ(v) = ∫σ dv` and `K(v) = ∫σ·c dv` over the transfer
//!   function's own table (its 4096 entries, piecewise linear, integrated exactly): a
//!   slab's mean extinction is `ΔΣ / Δv`, so its opacity `1 − exp(−len · ΔΣ/Δv)` is the
//!   exact integral, and `ΔK / ΔΣ` is its extinction-weighted mean colour;
//! - a **self-attenuation table** over (front, back) for the current step: how much the
//!   slab's front, which hides its back, shifts that mean colour (zero where the colour
//!   is constant or the slab thin). It is smooth, so a coarse grid read bilinearly holds it.
//!
//! A slab that stays within a plateau of the transfer function (one extinction, one
//! colour) needs neither: it is that plateau's entry.
//!
//! Both are built with the transfer function's table and kept with the prepared volume
//! while the transfer function and the step stay the same ([`crate::prepare::VolumeKey`]).

use crate::lattice::trunc4;
use crate::simd::Vec3x4;
use brewster_math::{BVec4A, Vec3, Vec3A, Vec4};
use rayon::prelude::*;

/// Nodes a side of the self-attenuation table (over the transfer function's range).
const GRID: usize = 128;

/// Sub-slabs each of the table's slabs is integrated in (each one exactly for its own
/// extinction, with its own mean colour).
const SUBSLABS: usize = 32;

/// A correction below this everywhere (a transfer function of one colour) is left out.
const NEGLIGIBLE: f32 = 1e-6;

/// A transfer function sampled into a table (classification by lookup: two reads and a
/// blend per sample instead of a search through the points).
#[derive(Debug)]
pub(crate) struct TfTable {
    lo: f32,
    /// Entries per unit of value.
    scale: f32,
    /// Per entry, extinction per world unit and linear colour as `(σ, r, g, b)`: one
    /// 4-wide blend between two entries gives all four.
    entries: Box<[Vec4; TF_ENTRIES]>,
    /// The largest extinction (what the TF cell's `CellInfo` holds).
    pub max_sigma: f32,
}

/// Entries of a transfer function's table.
const TF_ENTRIES: usize = 4096;

impl TfTable {
    pub(crate) fn new(tf: &brewster_scene::Transfer) -> TfTable {
        let (lo, hi) = tf.range();
        let span = (hi - lo).max(f32::MIN_POSITIVE * 1e3);
        let scale = (TF_ENTRIES - 1) as f32 / span;
        let entries: Vec<Vec4> = (0..TF_ENTRIES)
            .map(|i| {
                let v = lo + i as f32 / scale;
                let [r, g, b] = tf.color_at(v);
                Vec4::new(tf.sigma_at(v), r, g, b)
            })
            .collect();
        let max_sigma = entries.iter().map(|e| e.x).fold(0.0, f32::max);
        let entries: Box<[Vec4; TF_ENTRIES]> = entries
            .into_boxed_slice()
            .try_into()
            .expect("TF_ENTRIES entries");
        TfTable {
            lo,
            scale,
            entries,
            max_sigma,
        }
    }

    /// The first entry's value, entries per unit of value and the entries (what
    /// pre-integration integrates).
    pub fn raw(&self) -> (f32, f32, &[Vec4]) {
        (self.lo, self.scale, &self.entries[..])
    }

    /// Extinction and colour at value `v` (linear between entries, constant beyond).
    #[inline]
    pub fn lookup(&self, v: f32) -> (f32, Vec3) {
        let x = ((v - self.lo) * self.scale).clamp(0.0, (TF_ENTRIES - 1) as f32);
        // (NaN converts to 0.)
        let i = (x as i32).clamp(0, TF_ENTRIES as i32 - 2);
        let e = self.blend(i as usize, x - i as f32);
        (e.x, Vec3::new(e.y, e.z, e.w))
    }

    /// [`Self::lookup`] at four values: the same operations lane by lane (so the same
    /// bits), the index arithmetic four lanes at a time; the four extinctions and
    /// colours in registers.
    #[inline(always)]
    pub fn lookup_x4(&self, v: Vec4) -> (Vec4, Vec3x4) {
        let x = (v - Vec4::splat(self.lo)) * self.scale;
        // `f32::clamp`'s comparisons: NaN stays NaN.
        let top = Vec4::splat((TF_ENTRIES - 1) as f32);
        let x = Vec4::select(x.cmplt(Vec4::ZERO), Vec4::ZERO, x);
        let x = Vec4::select(x.cmpgt(top), top, x);
        // `as i32` then the clamp to the last pair: NaN as 0, then at most the last
        // pair's index (`x` is in [0, TF_ENTRIES − 1] otherwise, so this is exact).
        let (i, whole) = trunc4(Vec4::select(x.cmpeq(x), x, Vec4::ZERO).min(top - Vec4::ONE));
        let f = x - whole;
        let e = std::array::from_fn(|l| self.blend(i[l] as usize, f[l]));
        Vec3x4::from_wxyz(e)
    }

    /// The blend of entries `i` and `i + 1` at fraction `f`.
    #[inline(always)]
    fn blend(&self, i: usize, f: f32) -> Vec4 {
        debug_assert!(i + 1 < TF_ENTRIES);
        // SAFETY: both callers clamp `i` to at most `TF_ENTRIES − 2`.
        let (a, b) = unsafe {
            (
                *self.entries.get_unchecked(i),
                *self.entries.get_unchecked(i + 1),
            )
        };
        a + (b - a) * f
    }
}

/// Marks a run whose colour varies (one entry of a colour ramp).
const VARYING: u32 = 1 << 31;

/// No run of one extinction and colour ([`PreIntegral::runs`]).
const NO_RUN: u32 = u32::MAX;

/// The integral functions at one value — `∫σ dv` and `∫σ·(r, g, b) dv` from the table's
/// low end — as the table entry the value falls in and the part of that entry below it
/// (building the attenuation table). The entries' own integrals are held in f64
/// ([`PreIntegral::cum`]): a thin slab's integral is the difference of two of them, and a
/// long run of them summed in f32 would keep too few digits; within one entry f32 holds
/// the part exactly enough.
#[derive(Clone, Copy, Debug, Default)]
struct Integrals {
    entry: u32,
    part: Vec4,
}

/// [`Integrals`] at four values, lane by lane, with the run of one colour each lies in
/// ([`PreIntegral::runs`]).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Integrals4 {
    entry: [u32; 4],
    run: [u32; 4],
    /// `∫σ` and `∫σ·(r, g, b)` within each lane's entry.
    sigma: Vec4,
    color: Vec3x4,
}

/// Where four values lie in the transfer function's table: entry, fraction of the way
/// to the next, below the first entry, and the runs they lie in (of one colour,
/// and of one extinction and colour, [`PreIntegral::runs`]).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Loc4 {
    entry: [u32; 4],
    f: Vec4,
    below: [bool; 4],
    run: [u32; 4],
    flat: [u32; 4],
}

impl Loc4 {
    /// Lane 3 of `before`, then lanes 0–2: the fronts of four consecutive slabs whose
    /// backs are these lanes.
    #[inline(always)]
    pub fn after(&self, before: &Loc4) -> Loc4 {
        let shift_u = |v: [u32; 4], p: [u32; 4]| [p[3], v[0], v[1], v[2]];
        Loc4 {
            entry: shift_u(self.entry, before.entry),
            f: Vec4::new(before.f.w, self.f.x, self.f.y, self.f.z),
            below: [before.below[3], self.below[0], self.below[1], self.below[2]],
            run: shift_u(self.run, before.run),
            flat: shift_u(self.flat, before.flat),
        }
    }
}

impl Integrals4 {
    /// Lane 3 of `before`, then lanes 0–2: the fronts' integrals of four consecutive
    /// slabs whose backs are these lanes (as [`Loc4::after`]).
    #[inline(always)]
    pub fn after(&self, before: &Integrals4) -> Integrals4 {
        let shift_u = |v: [u32; 4], p: [u32; 4]| [p[3], v[0], v[1], v[2]];
        let shift = |v: Vec4, p: Vec4| Vec4::new(p.w, v.x, v.y, v.z);
        Integrals4 {
            entry: shift_u(self.entry, before.entry),
            run: shift_u(self.run, before.run),
            sigma: shift(self.sigma, before.sigma),
            color: Vec3x4 {
                x: shift(self.color.x, before.color.x),
                y: shift(self.color.y, before.color.y),
                z: shift(self.color.z, before.color.z),
            },
        }
    }

    /// Lane `l` on its own.
    #[inline(always)]
    fn lane(&self, l: usize) -> Integrals {
        Integrals {
            entry: self.entry[l],
            part: Vec4::new(
                self.sigma[l],
                self.color.x[l],
                self.color.y[l],
                self.color.z[l],
            ),
        }
    }
}

/// A slab as pre-integration sees it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Slab {
    /// Mean extinction per world unit.
    pub tau: f32,
    /// The albedo it shows.
    pub albedo: Vec3,
}

/// A transfer function's pre-integration for one sample step.
#[derive(Debug)]
pub(crate) struct PreIntegral {
    /// The transfer function table's first value, entries per unit of value and entry
    /// width.
    lo: f32,
    scale: f32,
    width: f32,
    /// The table's entries, `(σ, r, g, b)`.
    entries: Box<[Vec4]>,
    /// Per entry, the integral functions up to it, `(∫σ, ∫σr, ∫σg, ∫σb)`.
    cum: Box<[[f64; 4]]>,
    /// The largest colour of the table: a slab's mean colour lies below it (a guard for
    /// slabs whose extinction is all but zero).
    top: Vec3,
    /// Per entry, two runs it lies in (side by side: one read gives both):
    /// - `[0]`, the run of entries of one colour it starts (its value up to the next
    ///   entry; the last, its value and beyond): a slab within one run has one colour and
    ///   needs no self-attenuation shift. Entries whose colour changes to the next are
    ///   runs of their own, marked [`VARYING`].
    /// - `[1]`, the run of entries of one extinction and one colour ([`NO_RUN`] where
    ///   either changes to the next entry): a slab within one such run integrates to
    ///   that entry exactly, with nothing to integrate. Transfer functions are mostly
    ///   plateaus, so most slabs take this way.
    runs: Box<[[u32; 2]]>,
    /// The self-attenuation table, `GRID × GRID` (front-major), xyz the colour shift;
    /// `None` when it is negligible everywhere.
    shift: Option<Box<[Vec4]>>,
    /// The table's first value and nodes per unit of value.
    grid_lo: f32,
    grid_scale: f32,
}

impl PreIntegral {
    /// The pre-integration of table `tf` for slabs of length `step` (world units).
    pub fn new(tf: &TfTable, step: f32) -> PreIntegral {
        let (lo, scale, table) = tf.raw();
        let entries: Box<[Vec4]> = table.into();
        let width = 1.0 / scale;
        let mut cum = Vec::with_capacity(entries.len());
        let mut acc = [0.0f64; 4];
        cum.push(acc);
        for w in entries.windows(2) {
            let wide = |e: Vec4| e.to_array().map(f64::from);
            let (a, b) = (wide(w[0]), wide(w[1]));
            let (s0, ds) = (a[0], b[0] - a[0]);
            // ∫₀¹ σ·c over the entry, σ and c linear in it (c = 1 for the first).
            for k in 0..4 {
                let (c0, dc) = if k == 0 {
                    (1.0, 0.0)
                } else {
                    (a[k], b[k] - a[k])
                };
                acc[k] += width as f64 * (s0 * c0 + (s0 * dc + ds * c0) * 0.5 + ds * dc / 3.0);
            }
            cum.push(acc);
        }
        let top = entries
            .iter()
            .fold(Vec3::ZERO, |m, e| m.max(Vec3::new(e.y, e.z, e.w)));
        let rgb = |e: &Vec4| Vec3::new(e.y, e.z, e.w);
        let mut runs = Vec::with_capacity(entries.len());
        let mut id = 0u32;
        for (i, e) in entries.iter().enumerate() {
            let flat = entries.get(i + 1).is_none_or(|n| rgb(n) == rgb(e));
            let before_flat = i > 0 && rgb(&entries[i - 1]) == rgb(e);
            if !(flat && before_flat) {
                id += 1;
            }
            runs.push(if flat { id } else { id | VARYING });
        }
        let mut flat = Vec::with_capacity(entries.len());
        let mut id = 0u32;
        for (i, e) in entries.iter().enumerate() {
            let same_next = entries.get(i + 1).is_none_or(|n| n == e);
            let same_before = i > 0 && entries[i - 1] == *e;
            if !same_before {
                id += 1;
            }
            flat.push(if same_next { id } else { NO_RUN });
        }
        let span = (entries.len() - 1) as f32 / scale;
        let mut pre = PreIntegral {
            lo,
            scale,
            width,
            entries,
            cum: cum.into_boxed_slice(),
            top,
            runs: runs.into_iter().zip(flat).map(|(r, f)| [r, f]).collect(),
            shift: None,
            grid_lo: lo,
            grid_scale: (GRID - 1) as f32 / span.max(f32::MIN_POSITIVE * 1e3),
        };
        let shift = pre.attenuation_table(step as f64);
        if shift.iter().any(|s| s.abs().max_element() > NEGLIGIBLE) {
            pre.shift = Some(shift);
        }
        pre
    }

    /// The integral functions at value `v` (the table is constant beyond its ends, so
    /// they continue linearly there): lane 0 of [`Self::at4`].
    fn at(&self, v: f32) -> Integrals {
        self.at4(Vec4::splat(v)).lane(0)
    }

    /// Where four values lie in the table, lane by lane. A value that is not a number
    /// lies at the first entry, in no run (its slab is not integrated, [`Self::slab4`]).
    #[inline(always)]
    pub fn locate4(&self, v: Vec4) -> Loc4 {
        let last = self.entries.len() - 1;
        let x = (v - Vec4::splat(self.lo)) * self.scale;
        let below = x.cmplt(Vec4::ZERO);
        // (NaN fails `x ≥ 0` and reads entry 0.)
        let xi = Vec4::select(
            x.cmpge(Vec4::ZERO),
            x.min(Vec4::splat(last as f32)),
            Vec4::ZERO,
        );
        let (i, whole) = trunc4(xi);
        let number = x.cmpeq(x);
        let entry = i.map(|i| (i as usize).min(last) as u32);
        // SAFETY: entries are at most `last`.
        let runs = entry.map(|i| unsafe { *self.runs.get_unchecked(i as usize) });
        let run = runs.map(|r| r[0]);
        let flat = std::array::from_fn(|l| if number.test(l) { runs[l][1] } else { NO_RUN });
        Loc4 {
            entry,
            f: x - whole,
            below: std::array::from_fn(|l| below.test(l)),
            run,
            flat,
        }
    }

    /// The integral functions at four values, lane by lane.
    #[inline(always)]
    fn at4(&self, v: Vec4) -> Integrals4 {
        self.integrals4(&self.locate4(v))
    }

    /// The integral functions at four located values ([`Self::locate4`]).
    #[inline(always)]
    fn integrals4(&self, loc: &Loc4) -> Integrals4 {
        let last = self.entries.len() - 1;
        let mut e0 = [Vec4::ZERO; 4];
        let mut e1 = [Vec4::ZERO; 4];
        for l in 0..4 {
            let i = loc.entry[l] as usize;
            // SAFETY: `i ≤ last`, and `i + 1` is read only below `last`.
            unsafe {
                e0[l] = *self.entries.get_unchecked(i);
                e1[l] = if loc.below[l] || i == last {
                    e0[l]
                } else {
                    *self.entries.get_unchecked(i + 1)
                };
            }
        }
        let f = loc.f;
        let (s0, c0) = Vec3x4::from_wxyz(e0);
        let (s1, c1) = Vec3x4::from_wxyz(e1);
        let ds = s1 - s0;
        let dc = c1.sub(c0);
        let (f2, f3) = (f * f * 0.5, f * f * f * (1.0 / 3.0));
        let w = Vec4::splat(self.width);
        let sigma = (s0 * f + ds * f2) * w;
        // ∫ σ·c with both linear in the entry's fraction (a function, not a closure, so
        // that the lean loop's x86-64-v3 copy inlines it with its features).
        #[inline(always)]
        #[allow(clippy::too_many_arguments)]
        fn channel(
            s0: Vec4,
            ds: Vec4,
            c0: Vec4,
            dc: Vec4,
            f: Vec4,
            f2: Vec4,
            f3: Vec4,
            w: Vec4,
        ) -> Vec4 {
            (s0 * c0 * f + (s0 * dc + ds * c0) * f2 + ds * dc * f3) * w
        }
        Integrals4 {
            entry: loc.entry,
            run: loc.run,
            sigma,
            color: Vec3x4 {
                x: channel(s0, ds, c0.x, dc.x, f, f2, f3, w),
                y: channel(s0, ds, c0.y, dc.y, f, f2, f3, w),
                z: channel(s0, ds, c0.z, dc.z, f, f2, f3, w),
            },
        }
    }

    /// `∫σ` and `∫σ·(r, g, b)` from `a` to `b` (building the attenuation table).
    fn between(&self, a: &Integrals, b: &Integrals) -> Vec4 {
        self.cum_between(a.entry, b.entry) + (b.part - a.part)
    }

    /// The integral functions' whole entries from entry `a` to entry `b`, `(σ, r, g, b)`.
    #[inline(always)]
    fn cum_between(&self, a: u32, b: u32) -> Vec4 {
        if a == b {
            return Vec4::ZERO;
        }
        // SAFETY: entries come from `at4`, which keeps them in the table.
        let (ca, cb) = unsafe {
            (
                self.cum.get_unchecked(a as usize),
                self.cum.get_unchecked(b as usize),
            )
        };
        Vec4::new(
            (cb[0] - ca[0]) as f32,
            (cb[1] - ca[1]) as f32,
            (cb[2] - ca[2]) as f32,
            (cb[3] - ca[3]) as f32,
        )
    }

    /// The slab from value `va` to `vb`: its mean extinction per world unit and the
    /// albedo it shows, the extinction-weighted mean colour shifted by the
    /// self-attenuation of a slab one step long. Lane 0 of [`Self::slabs`].
    #[inline]
    pub fn slab_of(&self, tf: &TfTable, va: f32, vb: f32) -> Slab {
        let (a, b) = (Vec4::splat(va), Vec4::splat(vb));
        let (tau, albedo) = self.slabs(tf, a, b, &self.locate4(a), &self.locate4(b));
        Slab {
            tau: tau.x,
            albedo: albedo.lanes()[0].into(),
        }
    }

    /// Four slabs, lane `l` from value `va[l]` (located at `la`, [`Self::locate4`]) to
    /// `vb[l]` (`lb`): their mean extinctions and albedos. A slab within one run of one
    /// extinction and colour is that entry's; the others are integrated ([`Self::slab4`]).
    #[inline(always)]
    pub fn slabs(&self, tf: &TfTable, va: Vec4, vb: Vec4, la: &Loc4, lb: &Loc4) -> (Vec4, Vec3x4) {
        self.slabs_carried(tf, va, vb, la, lb, &mut None)
    }

    /// [`Self::slabs`] for a run of consecutive quads, the backs of one the fronts of the
    /// next: `carried` holds the integral functions of the previous quad's backs, when it
    /// needed them, and is left holding this quad's. A sample's integrals are worked out
    /// once, not for both of its slabs (the same bits: they depend on the sample alone).
    #[inline(always)]
    pub fn slabs_carried(
        &self,
        tf: &TfTable,
        va: Vec4,
        vb: Vec4,
        la: &Loc4,
        lb: &Loc4,
        carried: &mut Option<Integrals4>,
    ) -> (Vec4, Vec3x4) {
        let flat: [bool; 4] =
            std::array::from_fn(|l| la.flat[l] == lb.flat[l] && la.flat[l] != NO_RUN);
        // SAFETY: entries are in the table.
        let own: [Vec4; 4] =
            std::array::from_fn(|l| unsafe { *self.entries.get_unchecked(la.entry[l] as usize) });
        if flat.iter().all(|&f| f) {
            *carried = None;
            return Vec3x4::from_wxyz(own);
        }
        let fb = self.integrals4(lb);
        let fa = match carried {
            Some(before) => fb.after(before),
            None => self.integrals4(la),
        };
        *carried = Some(fb);
        let (tau, albedo) = self.slab4(tf, &fa, &fb, va, vb);
        if !flat.iter().any(|&f| f) {
            return (tau, albedo);
        }
        // The plateau lanes take their entries, four lanes at a time.
        let (own_tau, own_albedo) = Vec3x4::from_wxyz(own);
        let on = BVec4A::from_array(flat);
        (
            Vec4::select(on, own_tau, tau),
            Vec3x4::select(on, own_albedo, albedo),
        )
    }

    /// Four slabs, lane `l` from value `va[l]` (integral functions `fa`, [`Self::at4`])
    /// to `vb[l]` (`fb`): their mean extinctions and albedos.
    #[inline(always)]
    fn slab4(
        &self,
        tf: &TfTable,
        fa: &Integrals4,
        fb: &Integrals4,
        va: Vec4,
        vb: Vec4,
    ) -> (Vec4, Vec3x4) {
        let dv = vb - va;
        let whole: [Vec4; 4] = std::array::from_fn(|l| self.cum_between(fa.entry[l], fb.entry[l]));
        let (ws, wc) = Vec3x4::from_wxyz(whole);
        let ds = ws + (fb.sigma - fa.sigma);
        let dk = wc.add(fb.color.sub(fa.color));
        let tau = (ds / dv).max(Vec4::ZERO);
        let per = Vec4::ONE / ds;
        let mean = dk.scale(per);
        let top = Vec3x4::splat(self.top);
        let mut albedo = Vec3x4 {
            x: mean.x.max(Vec4::ZERO).min(top.x),
            y: mean.y.max(Vec4::ZERO).min(top.y),
            z: mean.z.max(Vec4::ZERO).min(top.z),
        };
        let mut tau = tau;
        // Lanes that need more: one value (or one that is not a number: the table's own
        // entries, as plain sampling reads them), no extinction (the colour halfway), a
        // colour that changes within the slab (the self-attenuation shift).
        let single = dv.cmpeq(Vec4::ZERO) | !dv.abs().cmplt(Vec4::INFINITY);
        let clear = ds.cmpeq(Vec4::ZERO);
        if single.any() || clear.any() {
            let mut lanes = albedo.lanes();
            let mut t = tau.to_array();
            for l in 0..4 {
                let (a, b) = (va[l], vb[l]);
                if single.test(l) {
                    let ((sa, ca), (sb, cb)) = (tf.lookup(a), tf.lookup(b));
                    t[l] = (sa + sb) * 0.5;
                    lanes[l] = ((ca + cb) * 0.5).into();
                } else if clear.test(l) {
                    lanes[l] = tf.lookup(a + (b - a) * 0.5).1.into();
                }
            }
            albedo = Vec3x4::from_lanes(lanes);
            tau = Vec4::from_array(t);
        }
        if let Some(s) = &self.shift {
            let varying = BVec4A::from_array(std::array::from_fn(|l| {
                !(fa.run[l] == fb.run[l] && fa.run[l] & VARYING == 0)
            })) & !single;
            if varying.any() {
                let shifted = albedo.add(self.shift4(s, va, vb));
                let zero = Vec4::ZERO;
                let shifted = Vec3x4 {
                    x: shifted.x.max(zero),
                    y: shifted.y.max(zero),
                    z: shifted.z.max(zero),
                };
                albedo = Vec3x4::select(varying, shifted, albedo);
            }
        }
        (tau, albedo)
    }

    /// The self-attenuation table's colour shift at four (front, back) pairs, bilinear.
    /// The grid spans the transfer function's range; a slab reaching beyond it within
    /// one step takes the shift at its edge. The grid places four lanes at a time.
    #[inline(always)]
    fn shift4(&self, s: &[Vec4], va: Vec4, vb: Vec4) -> Vec3x4 {
        let top = Vec4::splat((GRID - 1) as f32);
        let place = |v: Vec4| {
            // `f32::clamp`'s comparisons (NaN stays NaN), then `as usize` (NaN as 0) and
            // the clamp to the last pair of nodes: exact, the lanes being in range.
            let x = (v - Vec4::splat(self.grid_lo)) * self.grid_scale;
            let x = Vec4::select(x.cmplt(Vec4::ZERO), Vec4::ZERO, x);
            let x = Vec4::select(x.cmpgt(top), top, x);
            let (i, whole) = trunc4(Vec4::select(x.cmpeq(x), x, Vec4::ZERO).min(top - Vec4::ONE));
            (i, x - whole)
        };
        let ((i, fx), (j, fy)) = (place(va), place(vb));
        let lanes: [Vec3A; 4] = std::array::from_fn(|l| {
            let (i, j) = (i[l] as usize, j[l] as usize);
            // SAFETY: `i` and `j` are at most `GRID − 2`, so every node is in the table.
            let at = |a: usize, b: usize| unsafe { *s.get_unchecked(a * GRID + b) };
            let near = at(i, j) + (at(i, j + 1) - at(i, j)) * fy[l];
            let far = at(i + 1, j) + (at(i + 1, j + 1) - at(i + 1, j)) * fy[l];
            let v = near + (far - near) * fx[l];
            Vec3A::new(v.x, v.y, v.z)
        });
        Vec3x4::from_lanes(lanes)
    }

    /// For each (front, back) node pair, the shift of a slab `step` long: its colour
    /// composited front to back from `SUBSLABS` sub-slabs (each exact for its own
    /// extinction and mean colour) less its extinction-weighted mean colour.
    fn attenuation_table(&self, step: f64) -> Box<[Vec4]> {
        let node = |i: usize| self.grid_lo + i as f32 / self.grid_scale;
        let mut out = vec![Vec4::ZERO; GRID * GRID];
        out.par_chunks_mut(GRID).enumerate().for_each(|(i, row)| {
            let va = node(i);
            for (j, cell) in row.iter_mut().enumerate() {
                if i != j {
                    *cell = self.shift_of(va, node(j), step);
                }
            }
        });
        out.into_boxed_slice()
    }

    /// The colour shift of one slab from `va` to `vb`, `step` long.
    fn shift_of(&self, va: f32, vb: f32, step: f64) -> Vec4 {
        let per_value = step / (vb as f64 - va as f64);
        let f: Vec<Integrals> = (0..=SUBSLABS)
            .map(|m| self.at(va + (vb - va) * (m as f32 / SUBSLABS as f32)))
            .collect();
        let (mut tr, mut col) = (1.0f64, [0.0f64; 3]);
        for w in f.windows(2) {
            let d = self.between(&w[0], &w[1]);
            if d.x == 0.0 {
                continue;
            }
            let alpha = 1.0 - (-(per_value * d.x as f64)).exp();
            for k in 0..3 {
                col[k] += tr * alpha * (d[k + 1] / d.x) as f64;
            }
            tr *= 1.0 - alpha;
        }
        let d = self.between(&f[0], &f[SUBSLABS]);
        if 1.0 - tr < 1e-9 || d.x == 0.0 {
            return Vec4::ZERO;
        }
        let shift = |k: usize| (col[k] / (1.0 - tr) - (d[k + 1] / d.x) as f64) as f32;
        Vec4::new(shift(0), shift(1), shift(2), 0.0)
    }
}

#[cfg(test)]
mod tests;
