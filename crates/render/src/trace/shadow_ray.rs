//! Exact shadow rays (the reference for shadow maps): the transmittance from a shaded
//! point to a light, traced through the whole resident volume and every object.

use super::*;
use crate::prepare::{ExactShadows, LightDir};
use std::sync::atomic::Ordering;

/// Transmittance from `p` to light `l` along `ldir`, traced through the whole
/// volume (`w` must hold every slice) and every object.
pub(crate) fn exact_transmittance(
    ex: &ExactShadows,
    vol: Option<&PreparedVolume>,
    w: Option<&Window>,
    l: &PreparedLight,
    p: Vec3,
    ldir: Vec3,
) -> f32 {
    // Start a hair towards the light so a surface does not hit itself.
    let eps = ex.ps.step * 1e-2;
    let t_max = match l.dir {
        LightDir::Point(pos) => (pos - p).length() - eps,
        LightDir::Fixed(_) => f32::INFINITY,
        LightDir::Head => return 1.0,
    };
    if t_max <= 0.0 {
        return 1.0;
    }
    ex.rays.fetch_add(1, Ordering::Relaxed);
    let ray = Ray::new(p + ldir * eps, ldir);
    let blk = BlockCtx {
        ps: &ex.ps,
        vol,
        j: 0,
        plan: &ex.plan,
        slab: ex.plan.slab(0),
        window: w,
        packed: None,
        bsp: None,
        lists: None,
        surfaces: &ex.surfaces,
        cuts: &ex.cuts,
        lean: false,
        directional: false,
    };
    let mut cur = Cursor::default();
    let mut scratch = Scratch::default();
    let mut c = Counters::default();
    advance_to(&blk, &ray, t_max, &mut cur, true, &mut scratch, &mut c);
    cur.entry.transmittance
}
