//! Splitting a frame among slaves (DESIGN §5): each slave gets one rectangle whose
//! predicted cost, from the previous frame's per-pixel cost map, matches its measured
//! throughput. Regions come from recursive bisection (Equalizer's load equaliser): the
//! slaves are halved, the region is cut at the cost fraction of the first half's speed,
//! preferably across the direction the volume's slices stack on screen, so that each
//! slave's region sees few blocks. Pure functions; the simulation in [`simulate`] uses
//! the same partitioner.

use brewster_render::Region;

/// Cost per pixel of a field, in work units.
#[derive(Clone, Debug, PartialEq)]
pub struct CostMap {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major cost per pixel.
    pub cost: Vec<f32>,
}

/// Every pixel costs at least this (the ray set-up of a pixel that misses everything).
pub const BASE_COST: f32 = 1.0;

impl CostMap {
    /// A map where every pixel costs the same (nothing known yet).
    pub fn uniform(width: u32, height: u32) -> CostMap {
        CostMap {
            width,
            height,
            cost: vec![BASE_COST; width as usize * height as usize],
        }
    }

    /// Total predicted cost of a region.
    pub fn sum(&self, r: &Region) -> f64 {
        let mut s = 0.0f64;
        for y in r.y0..r.y1 {
            let row = &self.cost[(y * self.width) as usize..((y + 1) * self.width) as usize];
            s += row[r.x0 as usize..r.x1 as usize]
                .iter()
                .map(|&c| c as f64)
                .sum::<f64>();
        }
        s
    }

    /// Write measured costs of a region (row-major within it), plus the base cost.
    pub fn paste(&mut self, r: &Region, cost: &[u32]) {
        let w = r.width() as usize;
        for y in r.y0..r.y1 {
            for x in r.x0..r.x1 {
                let i = (y - r.y0) as usize * w + (x - r.x0) as usize;
                self.cost[(y * self.width + x) as usize] = cost[i] as f32 + BASE_COST;
            }
        }
    }

    /// The map of a `scale`× smaller calibration render, stretched to `width × height`.
    pub fn upsample(&self, width: u32, height: u32) -> CostMap {
        let mut cost = Vec::with_capacity(width as usize * height as usize);
        for y in 0..height {
            let ly = ((y as u64 * self.height as u64) / height as u64) as u32;
            for x in 0..width {
                let lx = ((x as u64 * self.width as u64) / width as u64) as u32;
                cost.push(self.cost[(ly * self.width + lx) as usize]);
            }
        }
        CostMap {
            width,
            height,
            cost,
        }
    }
}

/// Which way regions are preferably cut.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// Horizontal cuts: regions are bands of rows.
    Rows,
    /// Vertical cuts: regions are bands of columns.
    Columns,
}

/// One region per slave (`speeds[i]` > 0: work units per second), in slave order; a
/// slave gets an empty region only when there are fewer pixels than slaves.
pub fn partition(map: &CostMap, speeds: &[f64], axis: Axis) -> Vec<Region> {
    let mut out = vec![
        Region {
            x0: 0,
            y0: 0,
            x1: 0,
            y1: 0
        };
        speeds.len()
    ];
    let ids: Vec<usize> = (0..speeds.len()).collect();
    bisect(
        map,
        speeds,
        Region::full(map.width, map.height),
        &ids,
        axis,
        &mut out,
    );
    out
}

fn bisect(map: &CostMap, speeds: &[f64], r: Region, ids: &[usize], axis: Axis, out: &mut [Region]) {
    match ids {
        [] => return,
        [i] => {
            out[*i] = r;
            return;
        }
        _ => {}
    }
    let (a, b) = ids.split_at(ids.len() / 2);
    let speed = |s: &[usize]| s.iter().map(|&i| speeds[i].max(1e-12)).sum::<f64>();
    let share = speed(a) / (speed(a) + speed(b));
    let along = |ax: Axis| match ax {
        Axis::Rows => r.height(),
        Axis::Columns => r.width(),
    };
    let other = match axis {
        Axis::Rows => Axis::Columns,
        Axis::Columns => Axis::Rows,
    };
    let ax = if along(axis) as usize >= ids.len() || along(other) < along(axis) {
        axis
    } else {
        other
    };
    let n = along(ax);
    if n < 2 {
        // Too small to cut: the first slave takes it, the rest get nothing.
        out[a[0]] = r;
        return;
    }
    // Cost per line across the cut direction.
    let lines: Vec<f64> = (0..n).map(|k| map.sum(&band(&r, ax, k, k + 1))).collect();
    let total: f64 = lines.iter().sum();
    let target = share * total;
    let mut acc = 0.0;
    let mut cut = n;
    for (k, &c) in lines.iter().enumerate() {
        if acc + 0.5 * c >= target {
            cut = k as u32;
            break;
        }
        acc += c;
    }
    // Each side keeps at least one line per slave when it can.
    let lo = (a.len() as u32).min(n - 1).max(1);
    let hi = n.saturating_sub(b.len() as u32).max(lo);
    let cut = cut.clamp(lo, hi);
    let (ra, rb) = (band(&r, ax, 0, cut), band(&r, ax, cut, n));
    bisect(map, speeds, ra, a, axis, out);
    bisect(map, speeds, rb, b, axis, out);
}

/// Lines `from..to` of `r` across `ax` (rows for `Rows`, columns for `Columns`),
/// counted from the region's start.
fn band(r: &Region, ax: Axis, from: u32, to: u32) -> Region {
    match ax {
        Axis::Rows => Region {
            y0: r.y0 + from,
            y1: r.y0 + to,
            ..*r
        },
        Axis::Columns => Region {
            x0: r.x0 + from,
            x1: r.x0 + to,
            ..*r
        },
    }
}

/// What a partition costs in wall time, given per-slave speeds and per-job latencies.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Makespan {
    /// Time of the slowest slave (latency + its region's cost ÷ its speed), seconds.
    pub makespan: f64,
    /// Total cost ÷ summed speed: the frame time of a perfect split with no latency.
    pub ideal: f64,
}

/// The makespan of [`partition`] for these slaves (a pure function: the scheduler
/// simulation of `docs/farm.md`).
pub fn simulate(map: &CostMap, speeds: &[f64], latencies: &[f64], axis: Axis) -> Makespan {
    let regions = partition(map, speeds, axis);
    let total: f64 = map.cost.iter().map(|&c| c as f64).sum();
    let makespan = regions
        .iter()
        .zip(speeds.iter().zip(latencies))
        .map(|(r, (&v, &l))| {
            if r.pixels() == 0 {
                0.0
            } else {
                l + map.sum(r) / v
            }
        })
        .fold(0.0, f64::max);
    Makespan {
        makespan,
        ideal: total / speeds.iter().sum::<f64>(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn covers_once(regions: &[Region], w: u32, h: u32) -> bool {
        let mut n = vec![0u8; (w * h) as usize];
        for r in regions {
            for y in r.y0..r.y1 {
                for x in r.x0..r.x1 {
                    n[(y * w + x) as usize] += 1;
                }
            }
        }
        n.iter().all(|&c| c == 1)
    }

    #[test]
    fn equal_slaves_on_a_uniform_map_get_equal_bands() {
        let m = CostMap::uniform(64, 60);
        let r = partition(&m, &[1.0, 1.0, 1.0], Axis::Rows);
        assert!(covers_once(&r, 64, 60));
        let heights: Vec<u32> = r.iter().map(|r| r.height()).collect();
        assert!(
            heights.iter().all(|&h| (19..=21).contains(&h)),
            "{heights:?}"
        );
        assert!(r.iter().all(|r| r.width() == 64));
    }

    #[test]
    fn a_twice_as_fast_slave_gets_twice_the_cost() {
        let mut m = CostMap::uniform(100, 100);
        // All the cost in the top half.
        for y in 0..50 {
            for x in 0..100 {
                m.cost[y * 100 + x] = 50.0;
            }
        }
        let r = partition(&m, &[2.0, 1.0], Axis::Rows);
        let (a, b) = (m.sum(&r[0]), m.sum(&r[1]));
        assert!((a / b - 2.0).abs() < 0.1, "{a} vs {b}");
        let s = simulate(&m, &[2.0, 1.0], &[0.0, 0.0], Axis::Rows);
        assert!(s.makespan <= s.ideal * 1.03, "{s:?}");
    }

    proptest! {
        #[test]
        fn every_pixel_belongs_to_exactly_one_region(
            w in 1u32..40, h in 1u32..40,
            speeds in prop::collection::vec(0.1f64..10.0, 1..12),
            cols in any::<bool>(),
            seed in any::<u64>(),
        ) {
            let mut m = CostMap::uniform(w, h);
            let mut s = seed;
            for c in &mut m.cost {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                *c += (s >> 40) as f32 % 100.0;
            }
            let axis = if cols { Axis::Columns } else { Axis::Rows };
            let r = partition(&m, &speeds, axis);
            prop_assert_eq!(r.len(), speeds.len());
            let nonempty: Vec<Region> = r.iter().copied().filter(|r| r.pixels() > 0).collect();
            prop_assert!(covers_once(&nonempty, w, h));
            if (w * h) as usize >= speeds.len() {
                prop_assert!(r.iter().filter(|r| r.pixels() > 0).count() >= speeds.len().min(w.max(h) as usize));
            }
        }
    }
}
