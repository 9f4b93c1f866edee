//! Escaping bad basins: when the warm-started SQP ends with slack (no plan that respects
//! every constraint found), solve again from a few distinct initial guesses, in
//! order, and keep the first clean solve (in the spirit of topology-driven parallel MPC, de
//! Groot et al., T-MPC, 2024: one guess per way of passing each nearby pedestrian; here they
//! run one after the other on one core).
//!
//! The guesses, up to `MpcSettings::multi_start_max`: the cold roll-out (zero inputs), then
//! for each of the `multi_start_pedestrians` most relevant pedestrians the warm start moved to
//! pass it on the left and on the right. A guess is only an initial iterate: each solve is the
//! same NLP. Measured (`book/src/planner.md`): a guess that brakes to a stop, tried first,
//! found more clean solves but lowered the closed-loop success (the robot stops in front of
//! the pedestrians), and keeping the cheapest of all clean solves instead of the first cost
//! more time for no fewer unsolved steps; neither is used.

use nalgebra::Vector2;

use super::super::constraints::hard_radius;
use super::super::problem::Problem;
use super::super::settings::MpcSettings;
use super::iterate::{Iterate, pos};
use super::step::StepState;
use super::warm;
use crate::scenario::SolverMode;

/// Lateral clearance beyond the inflated disc at which a passing guess puts the robot (m).
const PASS_CLEARANCE_M: f64 = 0.2;

/// Whether the warm-started solve calls for the other guesses: it ended with slack above
/// `slack_tol_m` (no constraint-respecting plan found). A solve that only ran out of
/// iterations does not: measured on the canonical benchmark, retrying those raised the CBF
/// median step time by 30 %.
pub(super) fn wanted(s: &MpcSettings, st: &StepState) -> bool {
    s.multi_start_max > 0 && needs_rescue(s, st)
}

/// Whether a converged-SQP solve ended with slack above `slack_tol_m` (no
/// constraint-respecting plan found), so that other initial guesses may help.
pub(super) fn needs_rescue(s: &MpcSettings, st: &StepState) -> bool {
    s.mode == SolverMode::Sqp
        && !st.failed
        && (st.it.max_slack() > s.slack_tol_m || st.it.max_wall_slack() > s.slack_tol_m)
}

/// Whether a finished solve's iterate needs no slack above `slack_tol_m` (finite, not
/// failed), converged or not.
pub(super) fn respects_rows(s: &MpcSettings, st: &StepState) -> bool {
    !st.failed
        && st.it.all_finite()
        && st.it.max_slack() <= s.slack_tol_m
        && st.it.max_wall_slack() <= s.slack_tol_m
}

/// Whether a finished solve is clean: converged, finite, no slack above `slack_tol_m`.
pub(super) fn clean(s: &MpcSettings, st: &StepState) -> bool {
    st.converged && respects_rows(s, st)
}

/// The initial guesses to try after the warm start `warm_it` (the iterate the first solve
/// started from) gave no clean solution; `slots` are its pedestrians, most relevant first.
pub(super) fn starts(
    s: &MpcSettings,
    prob: &Problem,
    slots: &[usize],
    warm_it: &Iterate,
) -> Vec<Iterate> {
    let mut out = vec![warm::cold_start(s, &prob.x0)];
    for &t in slots.iter().take(s.multi_start_pedestrians) {
        for side in [1.0, -1.0] {
            out.push(passing(s, prob, t, side, warm_it));
        }
    }
    out.truncate(s.multi_start_max as usize);
    out
}

/// `it` with every position that comes within `PASS_CLEARANCE_M` of track `t`'s inflated disc
/// moved to its `side` (+1 left, -1 right of the direction to the goal) at that clearance.
fn passing(s: &MpcSettings, prob: &Problem, t: usize, side: f64, it: &Iterate) -> Iterate {
    let mut out = it.clone();
    let p0 = pos(&prob.x0);
    let to_goal = prob.goal - p0;
    let dist = to_goal.norm();
    let d = if dist.is_finite() && dist > 1e-9 {
        to_goal / dist
    } else {
        Vector2::new(prob.x0[2].cos(), prob.x0[2].sin())
    };
    let left = Vector2::new(-d[1], d[0]);
    let track = &prob.tracks[t];
    for k in 1..=prob.n {
        let mu = track.mean_at(k);
        let r =
            hard_radius(s.robot_radius_m, track.radius_m, &track.cov_at(k), 1.0) + PASS_CLEARANCE_M;
        let rel = pos(&out.xs[k]) - mu;
        let along = rel.dot(&d);
        if along.abs() < r && side * rel.dot(&left) < r {
            let np = mu + d * along + left * (side * r);
            out.xs[k][0] = np[0];
            out.xs[k][1] = np[1];
        }
    }
    out
}
