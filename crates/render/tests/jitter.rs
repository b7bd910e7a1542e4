//! Jittered sampling: each primary ray's samples start at a hashed fraction of a step, so
//! the rings of equidistant sampling become noise that averages away — on a real scan,
//! over seeds, the picture converges on the fine-step reference, where the unjittered
//! picture's error stays put; the determinism rule holds (threads, blocks, streaming: the
//! same bits); depths keep their meaning.

mod common;

use brewster_render::{Frame, Renderer};
use brewster_scene::Scene;

fn demo(jitter: bool, seed: u64, step: f32) -> Scene {
    let mut s = brewster_scene::demo();
    s.settings.width = 96;
    s.settings.height = 96;
    s.settings.jitter = jitter;
    s.settings.seed = seed;
    s.settings.step = step;
    s
}

fn render(s: &Scene) -> Frame {
    Renderer::new(2).unwrap().render(s, "j").unwrap()
}

#[test]
fn a_jittered_frame_is_the_same_bits_for_threads_blocks_and_streaming_and_keeps_its_depths() {
    let s = demo(true, 3, demo(false, 0, 1.0).settings.step);
    let reference = common::same_bits_for_threads_blocks_and_streaming(&s);
    // Depths are measured from the eye as without jitter: within two steps of them.
    let mut plain = s.clone();
    plain.settings.jitter = false;
    let p = render(&plain);
    let step = s.settings.step;
    let (mut near, mut both) = (0, 0);
    for (a, b) in reference.depth.iter().zip(&p.depth) {
        if a.is_finite() && b.is_finite() {
            both += 1;
            near += usize::from((a - b).abs() <= 2.0 * step);
        }
    }
    assert!(
        both > 1000 && near * 100 >= both * 95,
        "{near} of {both} depths within two steps"
    );
}

/// The reference scene (Colin27 through a transfer function, whose equidistant samples
/// show rings) at 160²: one jittered frame is as far from the fine-step reference as the
/// plain one, but eight seeds average to half its error or better.
#[test]
fn jittered_frames_of_a_real_scan_average_away_the_rings() {
    let base = common::bench_head(160);
    let with = |jitter: bool, seed: u64, step: f32| {
        let mut s = base.clone();
        s.settings.jitter = jitter;
        s.settings.seed = seed;
        s.settings.step = step;
        render(&s)
    };
    let step = base.settings.step;
    let reference = with(false, 0, step / 16.0);
    let plain = with(false, 0, step);
    let seeds: Vec<Frame> = (0..8).map(|k| with(true, k, step)).collect();
    let mean: Vec<brewster_math::Vec3> = (0..reference.color.len())
        .map(|i| {
            seeds
                .iter()
                .map(|f| f.color[i])
                .sum::<brewster_math::Vec3>()
                / 8.0
        })
        .collect();
    let (e_plain, e_one, e_mean) = (
        common::rmse(&plain.color, &reference.color),
        common::rmse(&seeds[0].color, &reference.color),
        common::rmse(&mean, &reference.color),
    );
    assert!(
        e_one < 1.2 * e_plain,
        "one jittered frame {e_one:.5} against {e_plain:.5}"
    );
    assert!(
        e_mean < 0.6 * e_plain,
        "eight seeds {e_mean:.5} against {e_plain:.5}"
    );
    assert!(
        seeds[0].color != seeds[1].color,
        "two seeds gave one picture"
    );
}
