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

/// The phase-1 problem's settings: `s` with the cost weights scaled by [`COST_SCALE`] (the
/// slack penalties stay, so the KKT test's stationarity, which is scaled by the cost's
/// gradient and not by the multipliers, is strict: about `1e-7` of the penalty), and no
/// further rescue inside it.
pub(super) fn settings(s: &MpcSettings) -> MpcSettings {
    let mut p = s.clone();
    let w = &mut p.weights;
    w.q.iter_mut().for_each(|v| *v *= COST_SCALE);
    w.r.iter_mut().for_each(|v| *v *= COST_SCALE);
    w.s.iter_mut().for_each(|v| *v *= COST_SCALE);
    p.multi_start_max = 0;
    p.rescue_samples = 0;
    p.phase1_check = false;
    p
}
