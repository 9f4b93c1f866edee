//! A local infeasibility certificate for a step whose solves all ended with slack: the SQP
//! run again from the kept plan on the phase-1 problem (the same rows, dynamics and bounds,
//! the cost weights scaled by [`COST_SCALE`] so that the slack penalty is all that is
//! minimised). When that solve converges (the KKT test passes) with slack above
//! `slack_tol_m`, the plan is a first-order stationary point of the constraint violation: no
//! plan near it meets every row. This is what IPOPT reports as "converged to a point of local
//! infeasibility" (Wachter and Biegler 2006, sec. 3.3); it is not a proof that no plan exists
//! (a distant one may), so it is reported apart from the proved [`super::super::Unsolved::Infeasible`].

use super::super::settings::MpcSettings;

/// Factor on every cost weight in the phase-1 problem (the slack penalties stay): the cost is
/// kept only as a tiny regulariser of the QPs.
pub const COST_SCALE: f64 = 1e-6;

/// Factor on `max_sqp_iterations` for the phase-1 solve. With 40 QPs it converged on 78 of the
/// 93 proved-infeasible random scenes of the test
/// `the_phase_one_solve_converges_on_proved_infeasible_scenes`, with 80 QPs on 91 (the rest end
/// with dynamics defects of 1e-5 to 1e-2 m). It runs only on steps that end with slack. With the
/// NLP's 80 QPs, a phase 1 of 80 instead of 160 leaves 3.52 / 1.83 / 2.13 % of the corridor
/// scenarios' steps not converged instead of 2.64 / 1.40 / 1.63 % (`book/src/planner.md`).
/// With the NLP's cap at 120 (`MpcSettings::max_sqp_iterations`) phase 1 gets 240.
pub const QP_BUDGET_FACTOR: u32 = 2;

/// The phase-1 problem's settings: `s` with the cost weights scaled by [`COST_SCALE`] (the
/// slack penalties stay), [`QP_BUDGET_FACTOR`] times the QPs, and no further rescue inside it.
pub(super) fn settings(s: &MpcSettings) -> MpcSettings {
    let mut p = s.clone();
    let w = &mut p.weights;
    w.q.iter_mut().for_each(|v| *v *= COST_SCALE);
    w.r.iter_mut().for_each(|v| *v *= COST_SCALE);
    w.s.iter_mut().for_each(|v| *v *= COST_SCALE);
    p.multi_start_max = 0;
    p.rescue_samples = 0;
    p.phase1_check = super::super::settings::Phase1Check::Off;
    p.max_sqp_iterations = s.max_sqp_iterations.saturating_mul(QP_BUDGET_FACTOR);
    p
}

/// The least divisor of the phase-1 solve's KKT residuals: the collision rows' slack penalty,
/// the scale of its objective's gradient and of its multipliers. Without it the test was
/// absolute (the NLP's divisors are set by the cost, here scaled to almost nothing), so
/// stationarity asked for about `1e-7` of the penalty, below what the QPs' tolerances
/// resolve: on 30 runs of `corridor_following`, 53 of the 75 steps left unclassified had run
/// the phase-1 solve to its QP limit (measured in `book/src/planner.md`).
pub(super) fn kkt_floor(s: &MpcSettings) -> f64 {
    s.slack_penalty
}

/// Factor on the collision rows' slack penalty for the restoration solve that follows a phase 1 ending
/// with a plan that meets every row: that plan shows the step feasible, so a solve that
/// ended with slack had a penalty below its rows' multipliers (not exact). Measured in
/// `book/src/planner.md`.
pub const RESTORATION_PENALTY_FACTOR: f64 = 100.0;

/// The restoration solve's settings: `s` with the collision rows' slack penalty raised by
/// [`RESTORATION_PENALTY_FACTOR`] and no further rescue inside it. The wall rows' penalty
/// (`wall_slack_penalty`, 1e6 by default) stays: it is already that high.
pub(super) fn restoration_settings(s: &MpcSettings) -> MpcSettings {
    let mut r = s.clone();
    r.slack_penalty *= RESTORATION_PENALTY_FACTOR;
    r.multi_start_max = 0;
    r.rescue_samples = 0;
    r.phase1_check = super::super::settings::Phase1Check::Off;
    r
}
