//! The KKT stopping test of the NLP at an iterate with given multipliers. It reads the QP's
//! data (cost, constraint rows) and changes nothing.

use super::super::qp::{Layout, Pattern};
use super::super::settings::MpcSettings;
use super::assemble::Rows;
use super::iterate::KktResidual;

/// KKT residuals at `z` with multipliers `y`, for the cost `0.5 z' P z + q' z` (`cost_p` the
/// upper triangle of `P`) and the constraint rows `rows` linearised at `z`.
pub(super) fn residual(
    l: &Layout,
    cost_p: &Pattern,
    q: &[f64],
    rows: &Rows,
    z: &[f64],
    y: &[f64],
) -> KktResidual {
    let nv = l.num_vars();
    let mut grad = vec![0.0; nv];
    cost_p.mul_sym_upper(z, &mut grad);
    for i in 0..nv {
        grad[i] += q[i];
    }
    let mut aty = vec![0.0; nv];
    rows.a.mul_t(y, &mut aty);
    let mut stat: f64 = 0.0;
    let mut gnorm: f64 = 0.0;
    for i in 0..(9 * l.n) {
        stat = stat.max((grad[i] + aty[i]).abs());
        gnorm = gnorm.max(grad[i].abs());
    }
    let az = rows.a_times(z);
    let mut primal: f64 = 0.0;
    let mut compl: f64 = 0.0;
    let mut ynorm: f64 = 0.0;
    for r in 0..l.num_rows() {
        let sl = rows.b[r] - az[r];
        if r < l.num_dyn_rows() {
            primal = primal.max(sl.abs());
        } else {
            primal = primal.max((-sl).max(0.0));
            compl = compl.max(y[r].max(0.0) * sl.max(0.0));
            ynorm = ynorm.max(y[r].abs());
        }
    }
    KktResidual {
        stationarity: stat / (1.0 + gnorm),
        primal,
        complementarity: compl / (1.0 + ynorm),
    }
}

/// Whether the residuals meet the settings' tolerances.
pub(super) fn accepts(s: &MpcSettings, r: &KktResidual) -> bool {
    r.stationarity <= s.kkt_stationarity_tol
        && r.primal <= s.kkt_primal_tol
        && r.complementarity <= s.kkt_complementarity_tol
}
