//! Pre-integrated classification: against a closed-form integral (a value rising
//! linearly along the ray through a transfer function with a linear opacity ramp), exact
//! at coarse steps where sampling the transfer function at the samples is not; on a real
//! scan it moves the picture towards the fine-step reference; the determinism rule holds
//! (threads, blocks, streaming, tiles).

mod common;

use brewster_math::{CameraDesc, Projection, Vec3};
use brewster_render::{Frame, Renderer};
use brewster_scene::{
    Classification, Grid, Interpolation, Material, Scene, Shading, Transfer, VolumeLayer,
};
use brewster_volume::ScalarData;
use std::sync::Arc;

/// Voxels along x valued by their x index (`n` of them), 8 × 8 across.
fn ramp_volume(n: usize) -> Grid {
    let mut v = Vec::with_capacity(n * 64);
    for _k in 0..8 {
        for _j in 0..8 {
            for i in 0..n {
                v.push(i as f32);
            }
        }
    }
    Grid {
        dims: [n, 8, 8],
        spacing: Vec3::ONE,
        origin: Vec3::ZERO,
        direction: brewster_math::Mat3::IDENTITY,
        data: ScalarData::F32(v),
    }
}

/// The opacity ramp of the closed form: none below `A`, rising linearly to `PEAK` at `B`,
/// `PEAK` beyond; white, unlit.
const A: f32 = 10.0;
const B: f32 = 14.0;
const PEAK: f32 = 0.05;

/// The ramp volume seen along +x by an orthographic camera from x = −10.3 (so that
/// samples fall at −10.3 + k·step), through the ramp transfer function, at `step` voxels.
fn ramp_scene(step: f32, pre: bool) -> Scene {
    let mut s = Scene::default();
    let mut m = Material::new("ramp", Vec3::ONE, 1.0);
    m.shading = Shading::None;
    let m = s.materials.add(m);
    let tf = Transfer::new(vec![(A, 0.0), (B, PEAK)], vec![(0.0, [1.0, 1.0, 1.0])], 1.0).unwrap();
    s.volume = Some(VolumeLayer {
        source: Arc::new(ramp_volume(64)),
        labels: None,
        classification: Classification::transfer(tf, m),
        interpolation: Interpolation::Trilinear,
    });
    s.camera = CameraDesc {
        from: Vec3::new(-10.3, 3.5, 3.5),
        at: Vec3::new(30.0, 3.5, 3.5),
        up: Vec3::Z,
        projection: Projection::Orthographic { height: 4.0 },
        ..CameraDesc::default()
    };
    s.settings.width = 8;
    s.settings.height = 8;
    s.settings.step = step;
    s.settings.min_transmittance = 0.0;
    s.settings.jitter = false;
    s.settings.preintegration = pre;
    s
}

/// The closed form: `∫ σ(v) dv` from value `v0` to `v1` (σ = −ln(1 − a(v)), `a` the
/// ramp), the value running one unit per unit length.
fn optical_depth(v0: f64, v1: f64) -> f64 {
    let (a, b, peak) = (A as f64, B as f64, PEAK as f64);
    let k = peak / (b - a);
    // ∫ −ln(1 − k (v − a)) dv = ((w ln w − w) / k) with w = 1 − k (v − a).
    let f = |v: f64| {
        let v = v.clamp(a, b);
        let w = 1.0 - k * (v - a);
        (w * w.ln() - w) / k
    };
    let ramp = f(v1) - f(v0);
    let flat = (v1.max(b) - v0.max(b)) * -(1.0 - peak).ln();
    ramp + flat
}

/// The centre pixel's transmittance and the closed form's, for samples from the first
/// inside the volume box (x ≥ −0.5) to the last (x ≤ 63.5).
fn ramp_case(step: f32, pre: bool) -> (f64, f64) {
    let f = Renderer::new(1)
        .unwrap()
        .render(&ramp_scene(step, pre), "ramp")
        .unwrap();
    let p = (4 * f.width + 4) as usize;
    let t = 1.0 - f.alpha[p] as f64;
    // Unlit white over black: colour = 1 − T.
    assert!((f.color[p].x as f64 - (1.0 - t)).abs() < 1e-5);
    let first = (0..)
        .map(|k| -10.3 + k as f64 * step as f64)
        .find(|&x| x >= -0.5)
        .unwrap();
    let last = (0..)
        .map(|k| -10.3 + k as f64 * step as f64)
        .take_while(|&x| x <= 63.5)
        .last()
        .unwrap();
    // (Values clamp to the first and last voxel's beyond their centres.)
    let expect = (-optical_depth(first.clamp(0.0, 63.0), last.clamp(0.0, 63.0))).exp();
    (t, expect)
}

#[test]
fn a_linear_ramp_through_a_linear_opacity_ramp_is_the_closed_form_integral() {
    for step in [2.0, 4.0, 8.0] {
        let (t, expect) = ramp_case(step, true);
        assert!(
            (t - expect).abs() < 1e-4,
            "step {step}: pre-integrated T = {t}, closed form {expect}"
        );
    }
    // Sampling the transfer function at the samples alone misses the ramp's corners.
    let (t, expect) = ramp_case(8.0, false);
    assert!(
        (t - expect).abs() > 1e-3,
        "plain sampling at step 8: T = {t}, closed form {expect}"
    );
}

/// Unlit, the error of equidistant sampling on the scan is the transfer function's
/// ("wood grain"); pre-integration removes most of it.
#[test]
fn pre_integration_moves_a_real_scan_towards_the_fine_step_reference() {
    let mut base = common::bench_head(128);
    let tissue = base.materials.id("tissue").unwrap();
    let mut m = base.materials.get(tissue).clone();
    m.shading = Shading::None;
    base.materials.add(m);
    let with = |pre: bool, step: f32| {
        let mut s = base.clone();
        (s.settings.preintegration, s.settings.jitter) = (pre, false);
        s.settings.step = step;
        Renderer::new(2).unwrap().render(&s, "b").unwrap()
    };
    let step = base.settings.step;
    let reference = with(false, step / 16.0);
    let rmse = |f: &Frame| common::rmse(&f.color, &reference.color);
    let (plain, pre) = (rmse(&with(false, step)), rmse(&with(true, step)));
    assert!(
        pre < 0.7 * plain,
        "pre-integrated {pre:.5} against plain {plain:.5}"
    );
}

/// The demo (its phantom head through a transfer function, a cutting sphere, a
/// shadow-casting light), pre-integrated and jittered.
#[test]
fn pre_integration_is_the_same_bits_for_threads_blocks_streaming_and_tiles() {
    let mut s = brewster_scene::demo();
    common::demo_transfer(&mut s);
    (s.settings.preintegration, s.settings.jitter) = (true, true);
    s.settings.width = 72;
    s.settings.height = 60;
    common::same_bits_for_threads_blocks_and_streaming(&s);
    common::same_bits_in_tiles(&s, 3, 2);
}
