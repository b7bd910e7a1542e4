//! The animation side of the scheduler simulation (`docs/farm.md`): the makespan of a
//! 300-frame orbit on farms of 16 to 1000 slaves, as a model — no sockets, no threads,
//! an event loop over predicted and true costs — of two policies and an experiment:
//!
//! - before slave groups (`makespan`): frames handed over in batches of eight per slave
//!   within 256 MiB of pictures at 48 bytes a pixel, each batch finished before the next;
//!   a batch with at least a frame per slave as whole frames (consecutive frames planned
//!   per slave, each slave's next frame queued behind the one it renders, an idle slave
//!   taking the last unstarted frame planned for a busy one); otherwise frame by frame,
//!   each cut into one region per slave by the speed-aware partition of the previous
//!   frame's cost map (the first frame by its own), each region paying its latency;
//! - the master's now (`grouped`): the groups of `brewster_farm::groups::plan_groups`,
//!   the same planner the master runs;
//! - `spans`, an experiment: the frames end to end by predicted cost, one span of that
//!   line per slave, sized by its speed and latency.
//!
//! (Copies of stragglers are left out: with speeds known, a copy started at 1.5× a
//! region's due time never finishes first.) Costs are real: the orbit's frames rendered
//! here at 128², every pixel standing for (W / 128)² pixels of a W² frame.
//!
//! `cargo run --release -p brewster-farm --example simulate_animation`

use brewster_farm::partition::{partition, Axis, CostMap};
use brewster_math::{CameraDesc, Vec3};
use brewster_render::Region;
use std::sync::Arc;

mod common;
use common::u;

const FRAMES: usize = 300;
const MAP: u32 = 128;

/// The master's batch size for `slaves` slaves and W² frames.
fn batch(slaves: usize, width: u64) -> usize {
    let fit = (256u64 << 20) / (width * width * 48);
    (8 * slaves).min(fit.max(1) as usize)
}

/// Seconds to render `frames` (each `scale` × its map's cost) under the policy above.
fn makespan(maps: &[CostMap], scale: f64, speeds: &[f64], lat: &[f64], batch: usize) -> f64 {
    let n = speeds.len();
    let mut t = 0.0;
    for (b0, group) in maps.chunks(batch).enumerate().map(|(k, g)| (k * batch, g)) {
        if group.len() >= n {
            t += whole_frames(group, scale, speeds, lat);
        } else {
            for (i, m) in group.iter().enumerate() {
                let f = b0 + i;
                let predicted = if f == 0 { m } else { &maps[f - 1] };
                let regions = partition(predicted, speeds, Axis::Rows);
                t += regions
                    .iter()
                    .zip(speeds.iter().zip(lat))
                    .filter(|(r, _)| r.pixels() > 0)
                    .map(|(r, (&v, &l))| l + scale * m.sum(r) / v)
                    .fold(0.0, f64::max);
            }
        }
    }
    t
}

/// Whole frames: planned in runs, queued behind each other, the idle stealing the last
/// unstarted frame planned for a busy slave.
fn whole_frames(group: &[CostMap], scale: f64, speeds: &[f64], lat: &[f64]) -> f64 {
    let (n, len) = (speeds.len(), group.len());
    let cost: Vec<f64> = group
        .iter()
        .map(|m| scale * m.sum(&Region::full(m.width, m.height)))
        .collect();
    // Each slave's planned frames, in order, front first.
    let mut plan: Vec<std::collections::VecDeque<usize>> = vec![Default::default(); n];
    for i in 0..len {
        plan[i * n / len].push_back(i);
    }
    // Free at: the first job pays the latency, the queued ones do not.
    let mut free: Vec<f64> = lat.to_vec();
    let mut end: f64 = 0.0;
    loop {
        // The slave free first takes its next frame, else steals.
        let s = (0..n)
            .min_by(|&a, &b| free[a].total_cmp(&free[b]))
            .expect("slaves");
        let frame = match plan[s].pop_front() {
            Some(f) => Some(f),
            None => {
                let victim = (0..n)
                    .filter(|&v| !plan[v].is_empty())
                    .max_by(|&a, &b| plan[a].len().cmp(&plan[b].len()));
                victim.and_then(|v| plan[v].pop_back()).inspect(|_| {
                    free[s] += lat[s]; // a stolen frame is a new round trip
                })
            }
        };
        let Some(f) = frame else {
            break;
        };
        free[s] += cost[f] / speeds[s];
        end = end.max(free[s]);
    }
    end
}

/// The master's policy now: batches of `min(8 × slaves, max(1 GiB / (48 B × W²), 4 ×
/// slaves))` frames; in each, the slave groups `brewster_farm::groups::plan_groups`
/// chooses from the predicted frame costs and the speeds, each group taking the next
/// frame when free and cutting it among its members by the latest frame finished when it
/// was queued, at the start of the group's frame before (else the map the batch is planned from: the frame before the batch, or the
/// first batch's calibration of its first frame); the first frame a group takes pays its
/// latency, the next ones are queued behind.
fn grouped(maps: &[CostMap], scale: f64, speeds: &[f64], lat: &[f64], width: u64) -> (f64, usize) {
    let n = speeds.len();
    let fit = ((1u64 << 30) / (width * width * 48)) as usize;
    let batch = (8 * n).min(fit.max(4 * n));
    let full = Region::full(MAP, MAP);
    let mut t = 0.0;
    let mut most = 0;
    for (b0, group) in maps.chunks(batch).enumerate().map(|(k, g)| (k * batch, g)) {
        // The master plans a batch from one map: the last frame before it, or for the
        // first batch the calibration render of its first frame.
        let predicted = |_: usize| if b0 == 0 { &maps[0] } else { &maps[b0 - 1] };
        let costs: Vec<f64> = (0..group.len())
            .map(|i| scale * predicted(b0 + i).sum(&full))
            .collect();
        let plan = brewster_farm::groups::plan_groups(&costs, speeds, 0.005);
        most = most.max(plan.groups.len());
        let mut free: Vec<f64> = plan
            .groups
            .iter()
            .map(|m| m.iter().map(|&s| lat[s]).fold(0.0, f64::max))
            .collect();
        // (finish time, frame) of the batch's frames done so far; when each group queued
        // its next frame (behind the one it starts, so at that one's start).
        let mut done: Vec<(f64, usize)> = Vec::new();
        let mut queued = vec![0.0f64; free.len()];
        for (i, m) in group.iter().enumerate() {
            let k = (0..free.len())
                .min_by(|&a, &b| free[a].total_cmp(&free[b]))
                .expect("groups");
            let members = &plan.groups[k];
            let v: Vec<f64> = members.iter().map(|&s| speeds[s]).collect();
            // Cut by the latest frame finished when it was queued (`recut_unstarted`),
            // else by the map the batch was planned from.
            let latest = done
                .iter()
                .filter(|d| d.0 <= queued[k])
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .map(|d| &maps[d.1]);
            let cut = latest.unwrap_or_else(|| predicted(b0 + i));
            let took = partition(cut, &v, Axis::Rows)
                .iter()
                .zip(&v)
                .filter(|(r, _)| r.pixels() > 0)
                .map(|(r, &v)| scale * m.sum(r) / v)
                .fold(0.0, f64::max);
            queued[k] = free[k];
            free[k] += took;
            done.push((free[k], b0 + i));
        }
        t += free.iter().copied().fold(0.0, f64::max);
    }
    (t, most)
}

/// An experiment, not (yet) the master's policy: the batch's frames laid end to end by
/// predicted cost, and that line cut among the slaves by what each can do by a common
/// end `T` — its speed times `T` less its latency — so each slave renders one span of
/// it: the rows of one to a few consecutive frames, cut by the speed-aware partition of
/// the predicted map with the spans' overlaps as weights, queued one behind the other
/// (the first pays the latency). With `pieces` > 1 each slave's share of a frame is that
/// many regions, and a slave out of work takes the last region of the slave with the
/// most left, where it would finish it before that slave gets to it (a new round trip).
fn spans(
    maps: &[CostMap],
    scale: f64,
    speeds: &[f64],
    lat: &[f64],
    width: u64,
    pieces: usize,
) -> f64 {
    let n = speeds.len();
    let fit = ((1u64 << 30) / (width * width * 48)) as usize;
    let batch = (8 * n).min(fit.max(4 * n));
    let full = Region::full(MAP, MAP);
    let mut t = 0.0;
    for (b0, group) in maps.chunks(batch).enumerate().map(|(k, g)| (k * batch, g)) {
        let predicted = if b0 == 0 { &maps[0] } else { &maps[b0 - 1] };
        let per_frame = scale * predicted.sum(&full);
        let total = per_frame * group.len() as f64;
        // The common end: Σ (T − latᵢ)·sᵢ = total over the slaves whose latency is below it.
        let mut live: Vec<usize> = (0..n).collect();
        let end = loop {
            let s: f64 = live.iter().map(|&i| speeds[i]).sum();
            let t_end = (total + live.iter().map(|&i| lat[i] * speeds[i]).sum::<f64>()) / s;
            let before = live.len();
            live.retain(|&i| lat[i] < t_end);
            if live.len() == before {
                break t_end;
            }
        };
        // Each live slave's span of the line, in predicted work.
        let mut at = 0.0;
        let spans: Vec<(usize, f64, f64)> = live
            .iter()
            .map(|&i| {
                let w = (end - lat[i]) * speeds[i];
                let s = (i, at, at + w);
                at += w;
                s
            })
            .collect();
        // Per slave, its regions in order, as their true work (units).
        let mut queue: Vec<std::collections::VecDeque<f64>> = vec![Default::default(); n];
        for (f, m) in group.iter().enumerate() {
            let (a, b) = (f as f64 * per_frame, (f + 1) as f64 * per_frame);
            let on: Vec<(usize, f64)> = spans
                .iter()
                .filter_map(|&(i, x0, x1)| {
                    let w = x1.min(b) - x0.max(a);
                    (w > 0.0).then_some((i, w))
                })
                .collect();
            // Each slave's share of the frame in `pieces` regions (stealing moves them).
            let weights: Vec<f64> = on
                .iter()
                .flat_map(|x| std::iter::repeat_n(x.1 / pieces as f64, pieces))
                .collect();
            let regions = partition(predicted, &weights, Axis::Rows);
            for (k, r) in regions.iter().enumerate() {
                if r.pixels() > 0 {
                    queue[on[k / pieces].0].push_back(scale * m.sum(r));
                }
            }
        }
        // Each slave takes its next region when free; an idle one takes the last region
        // of the slave with the most work left (a new round trip).
        let mut free: Vec<f64> = lat.to_vec();
        let mut end: f64 = 0.0;
        let mut left: Vec<f64> = queue.iter().map(|q| q.iter().sum()).collect();
        // (Without stealing, a slave with nothing planned has nothing to do.)
        let mut active: Vec<usize> = (0..n)
            .filter(|&i| pieces > 1 || !queue[i].is_empty())
            .collect();
        while let Some(&s) = active.iter().min_by(|&&a, &&b| free[a].total_cmp(&free[b])) {
            let job = match queue[s].pop_front() {
                Some(c) => Some(c),
                None if pieces > 1 => {
                    let victim = (0..n)
                        .filter(|&v| queue[v].len() > 1)
                        .max_by(|&a, &b| (left[a] / speeds[a]).total_cmp(&(left[b] / speeds[b])));
                    // Only where the thief would finish it before its owner gets to it.
                    victim.and_then(|v| {
                        let c = *queue[v].back()?;
                        let owner_done = free[v] + left[v] / speeds[v];
                        if free[s] + lat[s] + c / speeds[s] >= owner_done {
                            return None;
                        }
                        queue[v].pop_back();
                        left[v] -= c;
                        free[s] += lat[s];
                        Some(c)
                    })
                }
                None => None,
            };
            let Some(c) = job else {
                active.retain(|&a| a != s);
                continue;
            };
            left[s] = (left[s] - c).max(0.0);
            free[s] += c / speeds[s];
            end = end.max(free[s]);
        }
        t += end;
    }
    t
}

fn main() {
    let grid = Arc::new(brewster_volume::phantom::head([96, 118, 124], 1.9));
    let mut s = brewster_scene::demo_with(grid);
    s.settings.width = MAP;
    s.settings.height = MAP;
    let mut r = brewster_render::Renderer::new(0).expect("threads");
    let (mut units, mut secs) = (0.0, 0.0);
    let maps: Vec<CostMap> = (0..FRAMES)
        .map(|i| {
            let a = (1.2 * i as f32).to_radians();
            s.camera = CameraDesc {
                from: Vec3::new(
                    560.0 * a.sin(),
                    -10.0 - 560.0 * a.cos(),
                    5.0 + 0.5 * i as f32,
                ),
                at: Vec3::new(0.0, -10.0, 5.0),
                up: Vec3::Z,
                fov_deg: 32.0,
                ..s.camera
            };
            let f = r.render(&s, "cost").expect("render");
            units += f.cost.iter().map(|&c| c as f64).sum::<f64>();
            secs += f.stats.wall_s;
            let mut m = CostMap::uniform(MAP, MAP);
            m.paste(&Region::full(MAP, MAP), &f.cost);
            m
        })
        .collect();
    // Work units per second of one slave of speed 1: one core of this machine.
    let unit_speed = units / secs / r.threads() as f64;
    let total: f64 = maps.iter().map(|m| m.sum(&Region::full(MAP, MAP))).sum();
    println!(
        "{FRAMES} frames, cost maps {MAP}² ({total:.3e} units); one core ≈ {unit_speed:.3e} units/s"
    );
    println!();
    println!("| frame | slaves | speeds | batch before | ideal (s) | before (s) | efficiency | now: groups | makespan (s) | efficiency | spans (experiment) | efficiency | spans of 4, stealing | efficiency |");
    println!("|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for &w in &[256u64, 1024] {
        let scale = (w * w) as f64 / (MAP * MAP) as f64;
        for &n in &[16usize, 100, 1000] {
            for (label, spread) in [("equal", 0.0), ("0.25–4×", 1.0)] {
                let speeds: Vec<f64> = (0..n)
                    .map(|i| unit_speed * 4f64.powf(spread * (2.0 * u(i as u64, 1) - 1.0)))
                    .collect();
                let lat: Vec<f64> = (0..n).map(|i| 0.001 + 0.019 * u(i as u64, 2)).collect();
                let b = batch(n, w);
                let ideal = scale * total / speeds.iter().sum::<f64>();
                let span = makespan(&maps, scale, &speeds, &lat, b);
                let (gspan, groups) = grouped(&maps, scale, &speeds, &lat, w);
                let sspan = spans(&maps, scale, &speeds, &lat, w, 1);
                let stolen = spans(&maps, scale, &speeds, &lat, w, 4);
                println!(
                    "| {w}² | {n} | {label} | {b} | {ideal:.3} | {span:.3} | {:.0} % | {groups} | {gspan:.3} | {:.0} % | {sspan:.3} | {:.0} % | {stolen:.3} | {:.0} % |",
                    100.0 * ideal / span,
                    100.0 * ideal / gspan,
                    100.0 * ideal / sspan,
                    100.0 * ideal / stolen
                );
            }
        }
    }
}
