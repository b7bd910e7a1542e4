//! Shading models: unlit emission and Phong, for volume samples (two-sided, normals from
//! gradients) and surfaces (normals facing the viewer). A light's direct part is scaled
//! by its visibility (shadows, from Shadow_Calculation's maps or exact rays).

use crate::prepare::{LightDir, MaterialInfo, PreparedLight};
pub(crate) use crate::simd::Vec3x4;
use brewster_math::{BVec4A, Vec3, Vec3A, Vec4};

/// Gradient magnitudes below this (per world unit) give no usable normal.
const MIN_GRADIENT: f32 = 1e-6;

/// The colour a material of albedo `base` emits at world point `p` with unit normal `n`
/// (if any), seen along `-view_dir`. `two_sided` lights both faces (volume samples).
/// `visibility(light, towards_light)` is the fraction of the light reaching `p`; it is
/// asked only where the light would contribute.
#[inline]
#[allow(clippy::too_many_arguments)]
pub(crate) fn shade(
    m: &MaterialInfo,
    base: Vec3,
    n: Option<Vec3>,
    view_dir: Vec3,
    p: Vec3,
    lights: &[PreparedLight],
    two_sided: bool,
    visibility: impl Fn(&PreparedLight, Vec3) -> f32,
) -> Vec3 {
    let [c] = shade_lanes(
        m,
        [base.into()],
        [n.unwrap_or(Vec3::ZERO).into()],
        [n.is_some()],
        view_dir,
        |_| p,
        lights,
        two_sided,
        |_, l, d| visibility(l, d),
    );
    c.into()
}

/// [`shade`] for `L` samples at once (the trace's lean loop shades four consecutive
/// volume samples together): each lane goes through exactly the operations the
/// one-sample case does (glam's `Vec3A` computes lane by lane what `Vec3` does, dot
/// products in the same order), so every lane has the bits [`shade`] gives it, and the
/// lanes' independent work sits side by side for the processor to overlap. Lane `i`
/// has albedo `base[i]` and, where `has_n[i]`, unit normal `n[i]`; `p(i)` is its
/// position (asked only for point lights and shadows), `visibility(i, light,
/// towards_light)` as in [`shade`].
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn shade_lanes<const L: usize>(
    m: &MaterialInfo,
    base: [Vec3A; L],
    n: [Vec3A; L],
    has_n: [bool; L],
    view_dir: Vec3,
    p: impl Fn(usize) -> Vec3,
    lights: &[PreparedLight],
    two_sided: bool,
    visibility: impl Fn(usize, &PreparedLight, Vec3) -> f32,
) -> [Vec3A; L] {
    if !m.phong {
        return base;
    }
    let to_eye = -view_dir;
    let to_eye_a = Vec3A::from(to_eye);
    let mut c = base;
    for c in &mut c {
        *c *= m.ambient;
    }
    for l in lights {
        let color = Vec3A::from(l.color);
        let mut ldir = [to_eye_a; L];
        if let LightDir::Point(_) = l.dir {
            for (i, d) in ldir.iter_mut().enumerate() {
                *d = l.towards(p(i), to_eye).into();
            }
        } else {
            ldir = [l.towards(Vec3::ZERO, to_eye).into(); L];
        }
        let mut direct = [Vec3A::ZERO; L];
        // A lane the light does not reach (facing away) takes nothing from it.
        let mut on = [true; L];
        let mut ndh = [0.0f32; L];
        for i in 0..L {
            if has_n[i] {
                let ndl = n[i].dot(ldir[i]);
                let ndl = if two_sided { ndl.abs() } else { ndl.max(0.0) };
                if ndl <= 0.0 {
                    on[i] = false;
                    continue;
                }
                direct[i] += base[i] * color * (m.diffuse * ndl);
                ndh[i] = match l.dir {
                    // The half vector of a headlight is the view direction itself, which
                    // is also its direction: n · h is n · l, already at hand.
                    LightDir::Head => ndl,
                    _ => {
                        let d = n[i].dot((ldir[i] + to_eye_a).normalize_or_zero());
                        if two_sided {
                            d.abs()
                        } else {
                            d.max(0.0)
                        }
                    }
                };
            } else {
                direct[i] += base[i] * color * m.diffuse;
            }
        }
        if m.specular > 0.0 {
            let hl = m.highlight(ndh);
            for i in 0..L {
                if on[i] && has_n[i] {
                    direct[i] += color * (m.specular * hl[i]);
                }
            }
        }
        for i in 0..L {
            if on[i] {
                if l.casts_shadows() {
                    direct[i] *= visibility(i, l, ldir[i].into());
                }
                c[i] += direct[i];
            }
        }
    }
    c
}

/// Each lane's square root, correctly rounded as `f32::sqrt` (glam has no `Vec4::sqrt`).
#[inline(always)]
fn sqrt4(v: Vec4) -> Vec4 {
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: SSE2, which every x86-64 processor has.
        Vec4::from(unsafe { std::arch::x86_64::_mm_sqrt_ps(v.into()) })
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        Vec4::from_array(v.to_array().map(f32::sqrt))
    }
}

/// True when [`shade_x4`] can light with `lights`: none of them is a point light (each
/// shines from one direction along a ray) and none casts shadows.
pub(crate) fn directional(lights: &[PreparedLight]) -> bool {
    lights
        .iter()
        .all(|l| !matches!(l.dir, LightDir::Point(_)) && !l.casts_shadows())
}

/// [`shade_lanes`] for four volume samples (two-sided) in [`Vec3x4`]s, where the lights
/// are [`directional`]: the same operations lane by lane, so the same bits, in a quarter
/// of the instructions for everything but the per-component products.
#[inline(always)]
pub(crate) fn shade_x4(
    m: &MaterialInfo,
    base: Vec3x4,
    n: Vec3x4,
    has_n: BVec4A,
    view_dir: Vec3,
    lights: &[PreparedLight],
) -> Vec3x4 {
    if !m.phong {
        return base;
    }
    debug_assert!(directional(lights));
    let to_eye = -view_dir;
    let mut c = base.scale(Vec4::splat(m.ambient));
    for l in lights {
        let ldir = l.towards(Vec3::ZERO, to_eye);
        // Where there is a normal: its lighting, and whether the light reaches it.
        let ndl = n.dot(ldir).abs();
        let on = !has_n | !ndl.cmple(Vec4::ZERO);
        let factor = Vec4::select(has_n, m.diffuse * ndl, Vec4::splat(m.diffuse));
        let bc = base.mul(l.color);
        let mut direct = Vec3x4::ZERO.add(bc.scale(factor));
        if m.specular > 0.0 {
            let ndh = match l.dir {
                // A headlight's half vector is its direction (see `shade_lanes`).
                LightDir::Head => ndl,
                _ => {
                    let h = (Vec3A::from(ldir) + Vec3A::from(to_eye)).normalize_or_zero();
                    n.dot(h.into()).abs()
                }
            };
            let hl = Vec4::from_array(m.highlight(ndh.to_array()));
            let spec = Vec3x4::splat(l.color).scale(m.specular * hl);
            direct = Vec3x4::select(on & has_n, direct.add(spec), direct);
        }
        c = Vec3x4::select(on, c.add(direct), c);
    }
    c
}

/// What the lights make of an albedo at one point: Phong is affine in the albedo,
/// `shade(base) = base ⊙ diffuse + specular` (ambient in `diffuse`). A pre-integrated
/// slab lights the albedo it integrates with a weighted mean of the lighting at its ends
/// and its middle, which needs the lighting apart from the albedo.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Lighting {
    /// What multiplies the albedo: ambient and each light's diffuse part.
    pub diffuse: Vec3A,
    /// What is added: each light's highlight.
    pub specular: Vec3A,
}

impl Lighting {
    /// No lighting: the albedo as it is.
    pub const UNLIT: Lighting = Lighting {
        diffuse: Vec3A::ONE,
        specular: Vec3A::ZERO,
    };

    /// The mean of two points' lighting.
    #[inline(always)]
    pub fn mean(self, o: Lighting) -> Lighting {
        Lighting {
            diffuse: (self.diffuse + o.diffuse) * 0.5,
            specular: (self.specular + o.specular) * 0.5,
        }
    }

    /// Albedo `base` lit.
    #[inline(always)]
    pub fn apply(self, base: Vec3A) -> Vec3A {
        base * self.diffuse + self.specular
    }

    /// Everything times `f` (depth cueing).
    #[inline(always)]
    pub fn scaled(self, f: f32) -> Lighting {
        Lighting {
            diffuse: self.diffuse * f,
            specular: self.specular * f,
        }
    }
}

/// [`shade_lanes`]'s lighting without an albedo ([`Lighting`]), for `L` volume or
/// surface points: the same lights, normals, visibility and highlights.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn light_lanes<const L: usize>(
    m: &MaterialInfo,
    n: [Vec3A; L],
    has_n: [bool; L],
    view_dir: Vec3,
    p: impl Fn(usize) -> Vec3,
    lights: &[PreparedLight],
    two_sided: bool,
    visibility: impl Fn(usize, &PreparedLight, Vec3) -> f32,
) -> [Lighting; L] {
    if !m.phong {
        return [Lighting::UNLIT; L];
    }
    let to_eye = -view_dir;
    let to_eye_a = Vec3A::from(to_eye);
    let mut out = [Lighting {
        diffuse: Vec3A::splat(m.ambient),
        specular: Vec3A::ZERO,
    }; L];
    for l in lights {
        let color = Vec3A::from(l.color);
        let ldir: [Vec3A; L] = match l.dir {
            LightDir::Point(_) => std::array::from_fn(|i| l.towards(p(i), to_eye).into()),
            _ => [l.towards(Vec3::ZERO, to_eye).into(); L],
        };
        let (mut d, mut s) = ([Vec3A::ZERO; L], [Vec3A::ZERO; L]);
        let (mut on, mut ndh) = ([true; L], [0.0f32; L]);
        for i in 0..L {
            if !has_n[i] {
                d[i] = color * m.diffuse;
                continue;
            }
            let ndl = n[i].dot(ldir[i]);
            let ndl = if two_sided { ndl.abs() } else { ndl.max(0.0) };
            if ndl <= 0.0 {
                on[i] = false;
                continue;
            }
            d[i] = color * (m.diffuse * ndl);
            ndh[i] = match l.dir {
                LightDir::Head => ndl,
                _ => {
                    let x = n[i].dot((ldir[i] + to_eye_a).normalize_or_zero());
                    if two_sided {
                        x.abs()
                    } else {
                        x.max(0.0)
                    }
                }
            };
        }
        if m.specular > 0.0 {
            let hl = m.highlight(ndh);
            for i in 0..L {
                if on[i] && has_n[i] {
                    s[i] = color * (m.specular * hl[i]);
                }
            }
        }
        for i in 0..L {
            if on[i] {
                if l.casts_shadows() {
                    let v = visibility(i, l, ldir[i].into());
                    (d[i], s[i]) = (d[i] * v, s[i] * v);
                }
                out[i].diffuse += d[i];
                out[i].specular += s[i];
            }
        }
    }
    out
}

/// [`light_lanes`] for four two-sided volume samples in [`Vec3x4`]s under
/// [`directional`] lights: lane by lane the same operations, so the same bits; the
/// diffuse and the specular factors.
#[inline(always)]
pub(crate) fn light_x4(
    m: &MaterialInfo,
    n: Vec3x4,
    has_n: BVec4A,
    view_dir: Vec3,
    lights: &[PreparedLight],
) -> (Vec3x4, Vec3x4) {
    if !m.phong {
        return (Vec3x4::splat(Vec3::ONE), Vec3x4::ZERO);
    }
    debug_assert!(directional(lights));
    let to_eye = -view_dir;
    let (mut d, mut s) = (Vec3x4::splat(Vec3::splat(m.ambient)), Vec3x4::ZERO);
    for l in lights {
        let ldir = l.towards(Vec3::ZERO, to_eye);
        let ndl = n.dot(ldir).abs();
        let on = !has_n | !ndl.cmple(Vec4::ZERO);
        let factor = Vec4::select(has_n, m.diffuse * ndl, Vec4::splat(m.diffuse));
        d = Vec3x4::select(on, d.add(Vec3x4::splat(l.color).scale(factor)), d);
        if m.specular > 0.0 {
            let ndh = match l.dir {
                LightDir::Head => ndl,
                _ => {
                    let h = (Vec3A::from(ldir) + Vec3A::from(to_eye)).normalize_or_zero();
                    n.dot(h.into()).abs()
                }
            };
            let hl = Vec4::from_array(m.highlight(ndh.to_array()));
            let spec = Vec3x4::splat(l.color).scale(m.specular * hl);
            s = Vec3x4::select(on & has_n, s.add(spec), s);
        }
    }
    (d, s)
}

/// [`normals_from_gradients`] for four gradients in a [`Vec3x4`]: the same operations
/// lane by lane; the normals, and the lanes that have one.
#[inline(always)]
pub(crate) fn normals_x4(g: Vec3x4, normal_scale: Vec3) -> (Vec3x4, BVec4A) {
    let world = g.mul(normal_scale);
    let inv = sqrt4(world.length_squared()).recip();
    let g2 = g.length_squared();
    // (`|x| < ∞` is `f32::is_finite`; glam's `is_finite_mask` is the same but is not
    // inlined.)
    let finite = |v: Vec4| v.abs().cmplt(Vec4::INFINITY);
    let ok = g2.cmpgt(Vec4::splat(MIN_GRADIENT * MIN_GRADIENT))
        & finite(g2)
        & finite(inv)
        & inv.cmpgt(Vec4::ZERO);
    (world.scale(-inv), ok)
}

impl MaterialInfo {
    /// The specular highlight `x^shininess` for each `x` in [0, 1]: by repeated
    /// multiplication when the exponent is a whole number (the usual case, and several
    /// times cheaper than `powf`).
    #[inline(always)]
    pub fn highlight<const L: usize>(&self, x: [f32; L]) -> [f32; L] {
        match self.whole_shininess {
            Some(n) => powi(x, n),
            None => x.map(|x| x.powf(self.shininess)),
        }
    }
}

/// `x^n` for each lane by binary powers: the multiplications of `f32::powi` (which
/// compiles to a call of compiler-builtins' `__powisf2`) in the same order, so the same
/// bits, but inlined and run on all lanes at once.
#[inline(always)]
pub(crate) fn powi<const L: usize>(x: [f32; L], n: i32) -> [f32; L] {
    let (mut a, mut r) = (x, [1.0f32; L]);
    let mut b = n.unsigned_abs();
    loop {
        if b & 1 != 0 {
            for i in 0..L {
                r[i] *= a[i];
            }
        }
        b >>= 1;
        if b == 0 {
            break;
        }
        for v in &mut a {
            *v *= *v;
        }
    }
    if n < 0 {
        r.map(|r| 1.0 / r)
    } else {
        r
    }
}

impl PreparedLight {
    /// The unit direction from `p` towards the light (`to_eye` for a headlight).
    #[inline]
    pub fn towards(&self, p: Vec3, to_eye: Vec3) -> Vec3 {
        match self.dir {
            LightDir::Fixed(d) => d,
            LightDir::Point(pos) => (pos - p).try_normalize().unwrap_or(to_eye),
            LightDir::Head => to_eye,
        }
    }
}

/// A unit normal from an index-space gradient (value change per voxel step) and the
/// volume's `normal_scale` (inverse spacing over its largest component), or `None`
/// where the field is flat. Flatness is judged per voxel, so the same data is lit the
/// same at every world scale; the scale is at most 1, so nothing overflows.
#[inline]
pub(crate) fn normal_from_gradient(g: Vec3, normal_scale: Vec3) -> Option<Vec3> {
    let ([n], [ok]) = normals_from_gradients([g.into()], normal_scale);
    ok.then(|| n.into())
}

/// [`normal_from_gradient`] for `L` gradients at once, lane by lane the same operations
/// (square roots and divisions side by side rather than one after another): the
/// normals, and whether each lane has one.
#[inline(always)]
pub(crate) fn normals_from_gradients<const L: usize>(
    g: [Vec3A; L],
    normal_scale: Vec3,
) -> ([Vec3A; L], [bool; L]) {
    let scale = Vec3A::from(normal_scale);
    let (mut n, mut ok) = ([Vec3A::ZERO; L], [false; L]);
    for i in 0..L {
        let world = g[i] * scale;
        let inv = world.length_squared().sqrt().recip();
        let g2 = g[i].length_squared();
        ok[i] = g2 > MIN_GRADIENT * MIN_GRADIENT && g2.is_finite() && inv.is_finite() && inv > 0.0;
        n[i] = world * -inv;
    }
    (n, ok)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::prepare::LightShadow;
    use proptest::array::{uniform2, uniform3, uniform4};
    use proptest::prelude::*;

    /// The one-sample Phong as it was written before the lanes, in `Vec3` and
    /// `f32::powi`: what every lane of [`shade_lanes`] must reproduce bit for bit.
    #[allow(clippy::too_many_arguments)]
    fn reference(
        m: &MaterialInfo,
        base: Vec3,
        n: Option<Vec3>,
        view_dir: Vec3,
        p: Vec3,
        lights: &[PreparedLight],
        two_sided: bool,
    ) -> Vec3 {
        if !m.phong {
            return base;
        }
        let to_eye = -view_dir;
        let mut c = base * m.ambient;
        for l in lights {
            let ldir = l.towards(p, to_eye);
            let mut direct = Vec3::ZERO;
            match n {
                Some(n) => {
                    let ndl = n.dot(ldir);
                    let ndl = if two_sided { ndl.abs() } else { ndl.max(0.0) };
                    if ndl <= 0.0 {
                        continue;
                    }
                    direct += base * l.color * (m.diffuse * ndl);
                    if m.specular > 0.0 {
                        let h = match l.dir {
                            LightDir::Head => to_eye,
                            _ => (ldir + to_eye).normalize_or_zero(),
                        };
                        let ndh = n.dot(h);
                        let ndh = if two_sided { ndh.abs() } else { ndh.max(0.0) };
                        let hl = match m.whole_shininess {
                            Some(k) => ndh.powi(k),
                            None => ndh.powf(m.shininess),
                        };
                        direct += l.color * (m.specular * hl);
                    }
                }
                None => direct += base * l.color * m.diffuse,
            }
            c += direct;
        }
        c
    }

    /// A test material (`shininess` rounded when `whole`).
    fn material(
        phong: bool,
        ambient: f32,
        diffuse: f32,
        specular: f32,
        shininess: f32,
        whole: bool,
    ) -> MaterialInfo {
        let shininess = if whole { shininess.round() } else { shininess };
        MaterialInfo {
            color: Vec3::ONE,
            sigma: 1.0,
            surface_alpha: 1.0,
            phong,
            ambient,
            diffuse,
            specular,
            shininess,
            whole_shininess: whole.then_some(shininess as i32),
        }
    }

    /// An unshadowed test light of a colour made from `c`.
    fn light(dir: LightDir, c: f32) -> PreparedLight {
        PreparedLight {
            dir,
            color: Vec3::new(c, 1.0 - c * 0.5, 0.75),
            wants_shadows: false,
            shadow: LightShadow::None,
        }
    }

    /// A headlight and a fixed light towards `light_dir`: none of them (`which` 0),
    /// either (1, 2), or both.
    fn directional_lights(which: usize, light_dir: [f32; 3]) -> Vec<PreparedLight> {
        let all = [
            light(LightDir::Head, 0.9),
            light(LightDir::Fixed(unit(light_dir)), 0.6),
        ];
        match which {
            0 => vec![],
            1 => vec![all[0].clone()],
            2 => vec![all[1].clone()],
            _ => all.to_vec(),
        }
    }

    fn unit(v: [f32; 3]) -> Vec3 {
        Vec3::from_array(v).try_normalize().unwrap_or(Vec3::Z)
    }

    fn v3() -> impl Strategy<Value = [f32; 3]> {
        uniform3(-1.0f32..1.0)
    }

    proptest! {
        #[test]
        fn powi_is_f32_powi_bit_for_bit(x in -2.0f32..2.0, n in -40i32..4096) {
            prop_assert_eq!(powi([x], n)[0].to_bits(), x.powi(n).to_bits());
        }

        #[test]
        fn every_lane_shades_as_the_one_sample_phong(
            base in uniform4(uniform3(0.0f32..1.0)),
            normals in uniform4(v3()),
            flat in any::<[bool; 4]>(),
            view in v3(),
            light_dirs in uniform2(v3()),
            point in v3(),
            pos in uniform4(v3()),
            (ambient, diffuse, specular) in (0.0f32..1.0, 0.0f32..1.0, 0.0f32..1.0),
            (shininess, whole) in (1.0f32..200.0, any::<bool>()),
            two_sided in any::<bool>(),
        ) {
            let m = material(true, ambient, diffuse, specular, shininess, whole);
            let lights = [
                light(LightDir::Head, 0.9),
                light(LightDir::Fixed(unit(light_dirs[0])), 0.6),
                light(LightDir::Point(Vec3::from_array(point) * 50.0), 0.3),
            ];
            let view = unit(view);
            let n: [Option<Vec3>; 4] =
                std::array::from_fn(|i| (!flat[i]).then(|| unit(normals[i])));
            let p = |i: usize| Vec3::from_array(pos[i]) * 10.0;
            let lanes = shade_lanes(
                &m,
                base.map(Vec3A::from_array),
                n.map(|n| Vec3A::from(n.unwrap_or(Vec3::ZERO))),
                n.map(|n| n.is_some()),
                view,
                p,
                &lights,
                two_sided,
                |_, _, _| 1.0,
            );
            for i in 0..4 {
                let want = reference(&m, Vec3::from_array(base[i]), n[i], view, p(i), &lights, two_sided);
                let got = Vec3::from(lanes[i]);
                prop_assert_eq!(got.to_array().map(f32::to_bits), want.to_array().map(f32::to_bits));
                let one = shade(&m, Vec3::from_array(base[i]), n[i], view, p(i), &lights, two_sided, |_, _| 1.0);
                prop_assert_eq!(one.to_array().map(f32::to_bits), want.to_array().map(f32::to_bits));
            }
        }

        #[test]
        fn four_lanes_in_registers_shade_as_the_lanes(
            base in uniform4(uniform3(0.0f32..1.0)),
            normals in uniform4(v3()),
            flat in any::<[bool; 4]>(),
            view in v3(),
            light_dir in v3(),
            which in 0usize..4,
            (ambient, diffuse, specular) in (0.0f32..1.0, 0.0f32..1.0, 0.0f32..1.0),
            (shininess, whole, phong) in (1.0f32..200.0, any::<bool>(), any::<bool>()),
        ) {
            let m = material(phong, ambient, diffuse, specular, shininess, whole);
            let lights = directional_lights(which, light_dir);
            prop_assert!(directional(&lights));
            let view = unit(view);
            let n: [Vec3A; 4] = std::array::from_fn(|i| unit(normals[i]).into());
            let has_n = flat.map(|f| !f);
            let want = shade_lanes(
                &m, base.map(Vec3A::from_array), n, has_n, view, |_| Vec3::ZERO, &lights,
                true, |_, _, _| 1.0,
            );
            let got = shade_x4(
                &m,
                Vec3x4::from_lanes(base.map(Vec3A::from_array)),
                Vec3x4::from_lanes(n),
                BVec4A::from_array(has_n),
                view,
                &lights,
            )
            .lanes();
            for i in 0..4 {
                prop_assert_eq!(
                    Vec3::from(got[i]).to_array().map(f32::to_bits),
                    Vec3::from(want[i]).to_array().map(f32::to_bits),
                    "lane {}", i
                );
            }
        }

        /// The lighting factors light an albedo as the shading does (to rounding), the
        /// four-wide factors are the lanes' bit for bit, and a shadow scales both parts.
        #[test]
        fn lighting_factors_shade_as_phong_and_four_wide_as_the_lanes(
            base in uniform4(uniform3(0.0f32..1.0)),
            normals in uniform4(v3()),
            flat in any::<[bool; 4]>(),
            view in v3(),
            light_dir in v3(),
            which in 0usize..4,
            (ambient, diffuse, specular) in (0.0f32..1.0, 0.0f32..1.0, 0.0f32..1.0),
            (shininess, whole, phong) in (1.0f32..200.0, any::<bool>(), any::<bool>()),
        ) {
            let m = material(phong, ambient, diffuse, specular, shininess, whole);
            let lights = directional_lights(which, light_dir);
            let view = unit(view);
            let n: [Vec3A; 4] = std::array::from_fn(|i| unit(normals[i]).into());
            let has_n = flat.map(|f| !f);
            let base = base.map(Vec3A::from_array);
            let lit = light_lanes(&m, n, has_n, view, |_| Vec3::ZERO, &lights, true, |_, _, _| 1.0);
            let shaded = shade_lanes(&m, base, n, has_n, view, |_| Vec3::ZERO, &lights, true, |_, _, _| 1.0);
            let (d, s) = light_x4(&m, Vec3x4::from_lanes(n), BVec4A::from_array(has_n), view, &lights);
            let (d, s) = (d.lanes(), s.lanes());
            for i in 0..4 {
                let got = lit[i].apply(base[i]);
                prop_assert!((got - shaded[i]).abs().max_element() <= 1e-5 * (1.0 + shaded[i].max_element()),
                    "lane {}: {:?} vs {:?}", i, got, shaded[i]);
                prop_assert_eq!(Vec3::from(d[i]).to_array().map(f32::to_bits), Vec3::from(lit[i].diffuse).to_array().map(f32::to_bits));
                prop_assert_eq!(Vec3::from(s[i]).to_array().map(f32::to_bits), Vec3::from(lit[i].specular).to_array().map(f32::to_bits));
            }
            let mut shadowed = lights.clone();
            for l in &mut shadowed {
                l.shadow = LightShadow::Rays;
            }
            let half = light_lanes(&m, n, has_n, view, |_| Vec3::ZERO, &shadowed, true, |_, _, _| 0.5);
            for i in 0..4 {
                let want = shade_lanes(&m, base, n, has_n, view, |_| Vec3::ZERO, &shadowed, true, |_, _, _| 0.5);
                prop_assert!((half[i].apply(base[i]) - want[i]).abs().max_element() <= 1e-5 * (1.0 + want[i].max_element()));
            }
        }

        #[test]
        fn four_normals_in_registers_are_the_lane_normals(
            g in uniform4(uniform3(-300.0f32..300.0)),
            tiny in any::<[bool; 4]>(),
            odd in any::<[bool; 4]>(),
            scale in uniform3(0.1f32..1.0),
        ) {
            // Ordinary, tiny (no normal) and non-finite gradients.
            let g: [Vec3A; 4] = std::array::from_fn(|i| {
                let v = Vec3A::from_array(g[i]) * if tiny[i] { 1e-9 } else { 1.0 };
                if odd[i] { v * f32::INFINITY } else { v }
            });
            let scale = Vec3::from_array(scale);
            let (want, want_ok) = normals_from_gradients(g, scale);
            let (got, ok) = normals_x4(Vec3x4::from_lanes(g), scale);
            let got = got.lanes();
            for i in 0..4 {
                prop_assert_eq!(ok.test(i), want_ok[i]);
                if want_ok[i] {
                    prop_assert_eq!(
                        Vec3::from(got[i]).to_array().map(f32::to_bits),
                        Vec3::from(want[i]).to_array().map(f32::to_bits)
                    );
                }
            }
        }

        #[test]
        fn four_lanes_go_into_registers_and_back_unchanged(
            v in uniform4(uniform3(-1e6f32..1e6)),
            w in uniform4(-1e6f32..1e6),
        ) {
            let lanes = v.map(Vec3A::from_array);
            let back = Vec3x4::from_lanes(lanes).lanes();
            prop_assert_eq!(back.map(|l| l.to_array()), v);
            let r: [Vec4; 4] = std::array::from_fn(|i| Vec4::new(w[i], v[i][0], v[i][1], v[i][2]));
            let (first, rest) = Vec3x4::from_wxyz(r);
            prop_assert_eq!(first.to_array(), w);
            prop_assert_eq!(rest.lanes().map(|l| l.to_array()), v);
        }

        #[test]
        fn lane_normals_are_the_one_sample_normals(
            g in uniform4(uniform3(-300.0f32..300.0)),
            tiny in any::<[bool; 4]>(),
            scale in uniform3(0.1f32..1.0),
        ) {
            let g: [Vec3; 4] = std::array::from_fn(|i| {
                Vec3::from_array(g[i]) * if tiny[i] { 1e-9 } else { 1.0 }
            });
            let scale = Vec3::from_array(scale);
            let (n, ok) = normals_from_gradients(g.map(Vec3A::from), scale);
            for i in 0..4 {
                // As written before the lanes.
                let g2 = g[i].length_squared();
                let want = if !(g2 > MIN_GRADIENT * MIN_GRADIENT && g2.is_finite()) {
                    None
                } else {
                    let world = g[i] * scale;
                    let inv = world.length_squared().sqrt().recip();
                    (inv.is_finite() && inv > 0.0).then(|| world * -inv)
                };
                let got = ok[i].then(|| Vec3::from(n[i]));
                prop_assert_eq!(got.map(|v| v.to_array().map(f32::to_bits)), want.map(|v| v.to_array().map(f32::to_bits)));
            }
        }
    }
}
