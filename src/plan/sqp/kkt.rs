//! The KKT stopping test of the NLP at an iterate with given multipliers. It reads the QP's
//! data (cost, constraint rows) and changes nothing.

use super::super::qp::{Layout, Pattern};
use super::super::settings::MpcSettings;
use super::assemble::Rows;
use super::iterate::KktResidual;

/// IPOPT's `s_max` (Wachter and Biegler 2006, eq. 5): complementarity is divided by
/// [`multiplier_scale`], which exceeds 1 only when the mean inequality multiplier exceeds it.
pub(super) const COMPLEMENTARITY_SCALE_MAX: f64 = 100.0;

/// The divisor of the complementarity residual and the scale of the Newton phase's
/// multiplier-sign thresholds: `max(s_max, |y|_1 / m) / s_max` over the `m` inequality rows
/// that are not slack signs (IPOPT's `s_c`, with `s_max` = [`COMPLEMENTARITY_SCALE_MAX`]).
/// At least 1; for ordinary multipliers exactly 1, so the tolerance is absolute. The slack
/// signs (`-s_k <= 0`, `-w_k <= 0`, the last rows) are left out: their multiplier is the
/// penalty weight less the multipliers of the rows the slack serves (about 1e4, or 1e6 for
/// walls, whenever the slack is zero), a price the penalty sets, not a scale of the problem.
/// Before, the divisor was `1 + |y|_inf`, always about 1e4, so the tolerance 1e-5 was 0.1
/// absolute.
pub(super) fn multiplier_scale(l: &Layout, y: &[f64]) -> f64 {
    let rows = l.num_dyn_rows()..l.slack_row(1).min(y.len());
    let m = rows.len().max(1) as f64;
    let y1: f64 = y[rows].iter().map(|v| v.abs()).sum();
    COMPLEMENTARITY_SCALE_MAX.max(y1 / m) / COMPLEMENTARITY_SCALE_MAX
}

/// KKT residuals at `z` with multipliers `y`, for the cost `0.5 z' P z + q' z` (`cost_p` the
/// upper triangle of `P`) and the constraint rows `rows` linearised at `z`. `floor` is the
/// least divisor of the stationarity residual (otherwise `1 +` the largest cost gradient of
/// the inputs and states) and of the complementarity residual (otherwise
/// [`multiplier_scale`]). The NLP passes 1, which changes neither divisor (both are
/// at least 1). The phase-1 problem passes its slack penalty: its objective is the penalised
/// violation, so its gradient and its multipliers are of the order of the penalty (the cost
/// is scaled down to a regulariser), and the tolerances then read relative to it as the
/// NLP's read relative to its cost.
pub(super) fn residual(
    l: &Layout,
    cost_p: &Pattern,
    q: &[f64],
    rows: &Rows,
    z: &[f64],
    y: &[f64],
    floor: f64,
) -> KktResidual {
    let nv = l.num_vars();
    let mut grad = vec![0.0; nv];
    cost_p.mul_sym_upper(z, &mut grad);
    for i in 0..nv {
        grad[i] += q[i];
    }
    let mut aty = vec![0.0; nv];
    rows.a.mul_t(y, &mut aty);
    // every column, slacks included; scaled by the gradient of the (u, x) part only (a
    // slack's gradient is its penalty weight)
    let mut stat: f64 = 0.0;
    let mut gnorm: f64 = 0.0;
    for i in 0..nv {
        stat = stat.max((grad[i] + aty[i]).abs());
        if i < 9 * l.n {
            gnorm = gnorm.max(grad[i].abs());
        }
    }
    let az = rows.a_times(z);
    let mut primal: f64 = 0.0;
    let mut compl: f64 = 0.0;
    for r in 0..l.num_rows() {
        let sl = rows.b[r] - az[r];
        if r < l.num_dyn_rows() {
            primal = primal.max(sl.abs());
        } else {
            primal = primal.max((-sl).max(0.0));
            compl = compl.max(y[r].max(0.0) * sl.max(0.0));
        }
    }
    KktResidual {
        stationarity: stat / (1.0 + gnorm).max(floor),
        primal,
        complementarity: compl / multiplier_scale(l, y).max(floor),
    }
}

/// Whether the residuals meet the settings' tolerances.
pub(super) fn accepts(s: &MpcSettings, r: &KktResidual) -> bool {
    r.stationarity <= s.kkt_stationarity_tol
        && r.primal <= s.kkt_primal_tol
        && r.complementarity <= s.kkt_complementarity_tol
}

/// Whether stationarity and primal feasibility meet their tolerances and complementarity
/// does not.
pub(super) fn only_complementarity_fails(s: &MpcSettings, r: &KktResidual) -> bool {
    r.stationarity <= s.kkt_stationarity_tol
        && r.primal <= s.kkt_primal_tol
        && r.complementarity > s.kkt_complementarity_tol
}
