//! The OCP cost and the weighted L1 merit function of the SQP, and the backtracking line
//! search along a QP step with its second-order correction.

use super::super::dynamics;
use super::super::problem::Problem;
use super::super::qp::{Layout, Pattern};
use super::super::settings::MpcSettings;
use super::super::{Input, State};
use super::assemble::{Rows, nonlinear_rows, tighten_slack_against};
use super::iterate::{Iterate, pos};

/// Halvings of the step length before a line search gives up.
const LINE_SEARCH_STEPS: usize = 12;
/// Armijo constant of the sufficient-decrease test (line search and Newton steps).
const ARMIJO: f64 = 1e-4;
/// Relative rounding allowance of the Newton steps' sufficient-decrease test (at a KKT point
/// the step and the decrease are at rounding level).
const NEWTON_ROUNDING: f64 = 1e-12;

/// The OCP cost of an iterate (stage 0 included, slack penalty excluded).
pub(super) fn cost(s: &MpcSettings, prob: &Problem, xs: &[State], us: &[Input]) -> f64 {
    let w = &s.weights;
    let n = prob.n;
    let mut c = 0.0;
    for (k, x) in xs.iter().enumerate().take(n + 1) {
        let scale = if k == n { w.terminal_scale } else { 1.0 };
        let e = x - prob.xref;
        for i in 0..7 {
            c += scale * w.q[i] * e[i] * e[i];
        }
    }
    let mut prev = prob.u_prev;
    for u in us.iter().take(n) {
        for i in 0..2 {
            let du = u[i] - prev[i];
            c += w.r[i] * u[i] * u[i] + w.s[i] * du * du;
        }
        prev = *u;
    }
    c
}

/// Raise the merit's per-row weights (one per dynamics, collision and wall row) to exceed
/// each row's multiplier in `y` (the weighted L1 merit of Han and Powell): exact while each
/// exceeds its row's multiplier, and a defect in a row with a small multiplier is not priced
/// at the largest multiplier of the problem.
pub(super) fn raise_weights(w: &mut [f64], y: &[f64]) {
    for (w, yr) in w.iter_mut().zip(y) {
        *w = w.max(1.5 * yr.abs() + 1.0);
    }
}

/// The merit function's data: the problem, the QP's pedestrians and its cost.
pub(super) struct Merit<'a> {
    pub s: &'a MpcSettings,
    pub l: &'a Layout,
    pub prob: &'a Problem,
    pub slots: &'a [usize],
    /// Upper triangle of the cost's Hessian `P` and the linear cost `q` in the QP's variables.
    pub cost_p: &'a Pattern,
    pub q: &'a [f64],
}

impl Merit<'_> {
    /// `0.5 z' P z + q' z`; leaves `P z` in `pz`.
    pub fn objective(&self, z: &[f64], pz: &mut [f64]) -> f64 {
        self.cost_p.mul_sym_upper(z, pz);
        let mut v = 0.0;
        for i in 0..z.len() {
            v += 0.5 * z[i] * pz[i] + self.q[i] * z[i];
        }
        v
    }

    /// Weighted L1 norm of dynamics defects and constraint violations (with slack) of an
    /// iterate: row `r` of the QP (dynamics, collision or wall row) counts `w[r]` times its
    /// violation.
    pub fn infeasibility(&self, it: &Iterate, w: &[f64]) -> f64 {
        let (s, l, prob) = (self.s, self.l, self.prob);
        let n = prob.n;
        let mut v = 0.0;
        for k in 0..n {
            let f = dynamics::rk4_step(&it.xs[k], &it.us[k], prob.dt_s, &s.bicycle);
            for i in 0..7 {
                v += w[7 * k + i] * (f[i] - it.xs[k + 1][i]).abs();
            }
        }
        for k in 1..=n {
            let pk = pos(&it.xs[k]);
            let pkm1 = pos(&it.xs[k - 1]);
            for (j, &t) in self.slots.iter().enumerate() {
                let r = prob.collision_row(s, &prob.tracks[t], k, &pk, &pkm1);
                v += w[l.coll_row(k, j)] * (-(r.value + it.slack[k - 1])).max(0.0);
            }
            for h in 0..l.h {
                let wall = prob.wall_row(s, h, k, &pk, &pkm1);
                v += w[l.wall_row(k, h)] * (wall.value(&pk, &pkm1) - it.wall_slack[k - 1]).max(0.0);
            }
        }
        v
    }

    /// The merit of `z` (the iterate `it`): objective plus weighted infeasibility.
    pub fn value(&self, z: &[f64], it: &Iterate, w: &[f64], pz: &mut [f64]) -> f64 {
        self.objective(z, pz) + self.infeasibility(it, w)
    }

    /// The merit at `z` (the iterate `it`) with weights `w`, and what a sufficient-decrease
    /// test of a step from there needs.
    pub fn base(&self, z: &[f64], it: &Iterate, w: &[f64]) -> MeritBase {
        let mut grad = vec![0.0; z.len()];
        let objective = self.objective(z, &mut grad);
        for (g, qi) in grad.iter_mut().zip(self.q) {
            *g += qi;
        }
        let infeasibility = self.infeasibility(it, w);
        MeritBase {
            value: objective + infeasibility,
            grad,
            infeasibility,
        }
    }

    /// Whether an active-set Newton candidate `zn` (the iterate `trial`) may replace the
    /// iterate `z` whose merit is `base`: the Armijo test of the line search along
    /// `d = zn - z` at full length, with the merit's directional derivative
    /// `grad f' d - infeasibility` (the step meets its working rows' linearisation, and
    /// violates none of the others'), plus rounding. Before, any candidate that did not
    /// raise the merit beyond rounding was taken.
    pub fn accepts_newton(
        &self,
        base: &MeritBase,
        z: &[f64],
        zn: &[f64],
        trial: &Iterate,
        w: &[f64],
    ) -> bool {
        if !trial.all_finite() {
            return false;
        }
        let slope: f64 = (0..z.len())
            .map(|j| base.grad[j] * (zn[j] - z[j]))
            .sum::<f64>()
            - base.infeasibility;
        let mut pz = vec![0.0; zn.len()];
        let mt = self.value(zn, trial, w, &mut pz);
        let m0 = base.value;
        mt <= m0 + ARMIJO * slope.min(0.0) + NEWTON_ROUNDING * (1.0 + m0.abs())
    }
}

/// The merit at an iterate: its value, the objective's gradient and the weighted
/// infeasibility.
pub(super) struct MeritBase {
    pub value: f64,
    pub grad: Vec<f64>,
    pub infeasibility: f64,
}

/// A second-order-correction solve: the QP with its rows' right-hand side replaced, giving
/// `(z, y)` when it solved.
pub(super) type SocSolve<'a> = &'a mut dyn FnMut(&[f64]) -> Option<(Vec<f64>, Vec<f64>)>;

/// The outcome of a line search.
pub(super) struct Search {
    /// The accepted iterate, none when no trial decreased the merit enough.
    pub accepted: Option<Iterate>,
    /// The last step length tried.
    pub alpha: f64,
    /// The multipliers of an accepted second-order correction.
    pub soc_multipliers: Option<Vec<f64>>,
}

/// Backtracking along `zq - z` from the iterate `it` (`z`) on the merit with weights `w`. When
/// the full step is rejected, `soc(b_shift)` may re-solve the QP with its rows' right-hand side
/// replaced (the nonlinear rows shifted by their error at the full step: a second-order
/// correction against the Maratos effect) and return `(z, y)`.
#[allow(clippy::too_many_arguments)]
pub(super) fn line_search(
    m: &Merit<'_>,
    it: &Iterate,
    z: &[f64],
    zq: &[f64],
    rows: &Rows,
    w: &[f64],
    soc: Option<SocSolve<'_>>,
) -> Search {
    let nv = z.len();
    let x0 = it.xs[0];
    let d: Vec<f64> = zq.iter().zip(z).map(|(a, b)| a - b).collect();
    let mut pz = vec![0.0; nv];
    let f0 = m.objective(z, &mut pz);
    // pz now holds P z; grad f = P z + q
    let gd: f64 = (0..nv).map(|j| (pz[j] + m.q[j]) * d[j]).sum();
    let inf0 = m.infeasibility(it, w);
    let m0 = f0 + inf0;
    let dm = gd - inf0;
    let mut alpha = 1.0;
    let mut zt = vec![0.0; nv];
    let mut soc = soc;
    for _ in 0..LINE_SEARCH_STEPS {
        for j in 0..nv {
            zt[j] = z[j] + alpha * d[j];
        }
        let trial = Iterate::from_z(m.l, &zt, &x0);
        let mt = m.value(&zt, &trial, w, &mut pz);
        if mt <= m0 + ARMIJO * alpha * dm.min(0.0) || dm >= 0.0 && mt <= m0 {
            return Search {
                accepted: Some(trial),
                alpha,
                soc_multipliers: None,
            };
        }
        let solve = if alpha == 1.0 { soc.take() } else { None };
        if let Some(solve) = solve {
            let az_q = rows.a_times(zq);
            let mut bsoc = rows.b.clone();
            for (r, v) in nonlinear_rows(m.s, m.l, m.prob, m.slots, &trial) {
                bsoc[r] = az_q[r] - v;
            }
            if let Some((mut zs, ys)) = solve(&bsoc) {
                // tightened like every QP solution, against the correction's rows
                tighten_slack_against(m.l, &rows.a, &bsoc, &mut zs);
                let trial_s = Iterate::from_z(m.l, &zs, &x0);
                if m.value(&zs, &trial_s, w, &mut pz) <= m0 + ARMIJO * dm.min(0.0) {
                    return Search {
                        accepted: Some(trial_s),
                        alpha,
                        soc_multipliers: Some(ys),
                    };
                }
            }
        }
        alpha *= 0.5;
    }
    Search {
        accepted: None,
        alpha,
        soc_multipliers: None,
    }
}
