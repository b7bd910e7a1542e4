//! Sharing an animation's frames among slave groups: the slaves are put in groups of
//! about equal summed speed; a group, when it comes free, takes the next frame and cuts it
//! among its members (a group of one renders whole frames). How many groups is chosen by
//! the predicted makespan: more groups mean fewer cuts and round trips per frame, fewer
//! mean a shorter tail (the last frame on a slow group) and a farm with more slaves than
//! frames kept busy. Pure functions: the master plans with them and
//! `examples/simulate_animation.rs` runs the same plan at 100 and 1000 slaves.

/// A frame cut in two takes this much longer than its work at the two slaves' summed
/// speed: the cuts follow a predicted cost map, not the true one; each halving of the
/// regions adds as much again ([`cut_waste`]). (A few per cent a halving in the
/// simulation's orbit; rounded up.)
pub const CUT_WASTE: f64 = 0.05;

/// How much longer than its work a frame cut among `k` slaves takes: [`CUT_WASTE`] per
/// halving of the regions (the recursive bisection's depth).
pub fn cut_waste(k: usize) -> f64 {
    1.0 + CUT_WASTE * (k.max(1) as f64).log2()
}

/// The groups chosen for a run of frames, and what they are predicted to take.
#[derive(Clone, Debug, PartialEq)]
pub struct GroupPlan {
    /// Each group's slaves (indices into the speeds planned with), fastest first.
    pub groups: Vec<Vec<usize>>,
    /// Predicted seconds for the whole run.
    pub makespan: f64,
}

/// `speeds` in `g` groups of about equal summed speed: fastest first, each to the group
/// with the least speed so far (ties to the lower index).
pub fn form_groups(speeds: &[f64], g: usize) -> Vec<Vec<usize>> {
    let g = g.clamp(1, speeds.len().max(1));
    let mut order: Vec<usize> = (0..speeds.len()).collect();
    order.sort_by(|&a, &b| speeds[b].total_cmp(&speeds[a]).then(a.cmp(&b)));
    let mut groups: Vec<(f64, Vec<usize>)> = vec![(0.0, Vec::new()); g];
    for s in order {
        let k = (0..g)
            .min_by(|&a, &b| groups[a].0.total_cmp(&groups[b].0))
            .unwrap_or(0);
        groups[k].0 += speeds[s];
        groups[k].1.push(s);
    }
    groups.into_iter().map(|(_, m)| m).collect()
}

/// Predicted seconds for frames of `costs` work units (in order) when each group, as it
/// comes free, takes the next frame: `overhead` seconds a frame (a round trip, the
/// frame's assembly) plus its work at the group's summed speed, more when it is cut
/// ([`cut_waste`]).
pub fn predict(costs: &[f64], groups: &[Vec<usize>], speeds: &[f64], overhead: f64) -> f64 {
    let speed: Vec<f64> = groups
        .iter()
        .map(|m| m.iter().map(|&s| speeds[s]).sum::<f64>().max(1e-12))
        .collect();
    let mut free = vec![0.0f64; groups.len()];
    for &c in costs {
        let k = (0..groups.len())
            .min_by(|&a, &b| free[a].total_cmp(&free[b]))
            .unwrap_or(0);
        free[k] += overhead + cut_waste(groups[k].len()) * c / speed[k];
    }
    free.into_iter().fold(0.0, f64::max)
}

/// The plan with the least predicted makespan, over group counts from one per slave
/// (at most one per frame) down to a single group of every slave; a tie goes to more
/// groups (fewer cuts).
pub fn plan_groups(costs: &[f64], speeds: &[f64], overhead: f64) -> GroupPlan {
    let most = speeds.len().min(costs.len()).max(1);
    // Counts tried, most first: every count up to 16; above, steps of a tenth, and the
    // counts that give every group the same number of frames (frames ÷ k, rounded up).
    let mut counts: Vec<usize> = Vec::new();
    let mut g = most;
    loop {
        counts.push(g);
        if g == 1 {
            break;
        }
        g = if g <= 16 { g - 1 } else { g * 9 / 10 };
    }
    counts.extend(
        (1..=costs.len())
            .map(|k| costs.len().div_ceil(k))
            .filter(|&g| g <= most),
    );
    counts.sort_unstable_by(|a, b| b.cmp(a));
    counts.dedup();
    let mut best: Option<GroupPlan> = None;
    for g in counts {
        let groups = form_groups(speeds, g);
        let makespan = predict(costs, &groups, speeds, overhead);
        if best
            .as_ref()
            .is_none_or(|b| makespan < b.makespan * (1.0 - 1e-9))
        {
            best = Some(GroupPlan { groups, makespan });
        }
    }
    best.unwrap_or(GroupPlan {
        groups: vec![(0..speeds.len()).collect()],
        makespan: 0.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Equal slaves and at least a frame each: one group per slave (whole frames), as
    /// long as each has the same number of frames.
    #[test]
    fn equal_slaves_with_a_frame_each_render_whole_frames() {
        let plan = plan_groups(&[10.0; 48], &[1.0, 1.0], 0.01);
        assert_eq!(plan.groups, vec![vec![0], vec![1]]);
        assert!((plan.makespan - 24.0 * 10.01).abs() < 1e-9);
        let plan = plan_groups(&[10.0; 8], &[1.0; 8], 0.01);
        assert_eq!(plan.groups.len(), 8);
    }

    /// Fewer frames than slaves: groups, so every slave works on some frame.
    #[test]
    fn fewer_frames_than_slaves_cut_each_frame_among_a_group() {
        let plan = plan_groups(&[10.0; 3], &[1.0; 12], 0.01);
        assert_eq!(plan.groups.len(), 3);
        assert!(plan.groups.iter().all(|g| g.len() == 4));
        // A lone frame: every slave on it.
        let plan = plan_groups(&[10.0], &[1.0; 5], 0.01);
        assert_eq!(plan.groups, vec![vec![0, 1, 2, 3, 4]]);
    }

    /// A slave a quarter as fast as the others would hold up the end with a whole frame:
    /// it is paired with fast ones instead, and the plan beats one group per slave.
    #[test]
    fn a_slow_slave_is_not_left_with_a_whole_frame_at_the_end() {
        let speeds = [4.0, 4.0, 4.0, 1.0];
        let costs = [40.0; 6];
        let plan = plan_groups(&costs, &speeds, 0.01);
        let singles = predict(&costs, &form_groups(&speeds, 4), &speeds, 0.01);
        assert!(plan.makespan < singles, "{plan:?} vs {singles}");
        assert!(plan.groups.iter().all(|g| g != &vec![3]), "{plan:?}");
    }

    /// Groups have about equal summed speeds, every slave in exactly one.
    #[test]
    fn groups_balance_their_summed_speeds_and_hold_every_slave_once() {
        let speeds: Vec<f64> = (0..37).map(|i| 0.25 + (i * 7 % 13) as f64 * 0.3).collect();
        let groups = form_groups(&speeds, 5);
        let mut all: Vec<usize> = groups.iter().flatten().copied().collect();
        all.sort();
        assert_eq!(all, (0..37).collect::<Vec<_>>());
        let sums: Vec<f64> = groups
            .iter()
            .map(|g| g.iter().map(|&s| speeds[s]).sum())
            .collect();
        let (lo, hi) = sums
            .iter()
            .fold((f64::MAX, 0.0f64), |(l, h), &s| (l.min(s), h.max(s)));
        assert!(hi - lo <= 3.9 + 1e-9, "{sums:?}"); // at most the fastest slave's speed
    }
}
