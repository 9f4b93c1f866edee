//! The QP's constraint rows at an iterate: the linearised dynamics, collision and wall rows
//! and the linear bounds as triplets in a fixed order with their right-hand side, the linear
//! cost, the nonlinear row values (for the second-order corrections) and the slack tightening.

use super::super::State;
use super::super::constraints::LinearRow;
use super::super::dynamics::{self, InputJacobian, StateJacobian};
use super::super::problem::Problem;
use super::super::qp::{Layout, Pattern};
use super::super::settings::MpcSettings;
use super::iterate::{Iterate, pos};

/// The linearisation of the nonlinear rows at an iterate.
pub(super) struct Lin {
    pub next: Vec<State>,
    pub ax: Vec<StateJacobian>,
    pub bu: Vec<InputJacobian>,
    pub rows: Vec<LinearRow>,
}

/// The constraints `A z (=, <=) b` of the QP at the current iterate: `A` as triplets in a fixed
/// order (the same for every iterate of a layout) and as a sparse matrix with those values.
#[derive(Debug, Clone)]
pub(super) struct Rows {
    pub trip: Vec<(usize, usize, f64)>,
    pub b: Vec<f64>,
    pub a: Pattern,
}

impl Rows {
    /// `A z`.
    pub fn a_times(&self, z: &[f64]) -> Vec<f64> {
        let mut az = vec![0.0; self.b.len()];
        self.a.mul(z, &mut az);
        az
    }
}

/// Dynamics (RK4 with Jacobians) and collision rows of the pedestrians in `slots` at `it`.
pub(super) fn linearize(s: &MpcSettings, prob: &Problem, slots: &[usize], it: &Iterate) -> Lin {
    let n = prob.n;
    let mut next = Vec::with_capacity(n);
    let mut ax = Vec::with_capacity(n);
    let mut bu = Vec::with_capacity(n);
    for k in 0..n {
        let (f, a, b) =
            dynamics::rk4_step_with_jacobians(&it.xs[k], &it.us[k], prob.dt_s, &s.bicycle);
        next.push(f);
        ax.push(a);
        bu.push(b);
    }
    let mut rows = Vec::with_capacity(n * slots.len());
    for k in 1..=n {
        for &t in slots {
            rows.push(prob.collision_row(
                s,
                &prob.tracks[t],
                k,
                &pos(&it.xs[k]),
                &pos(&it.xs[k - 1]),
            ));
        }
    }
    Lin { next, ax, bu, rows }
}

/// Constraint matrix triplets (fixed order) and right-hand side at the iterate.
pub(super) fn assemble(
    s: &MpcSettings,
    l: &Layout,
    prob: &Problem,
    lin: &Lin,
    it: &Iterate,
    trip: &mut Vec<(usize, usize, f64)>,
    b: &mut Vec<f64>,
) {
    trip.clear();
    b.clear();
    b.resize(l.num_rows(), 0.0);
    dynamics_rows(l, lin, it, trip, b);
    collision_rows(l, lin, it, trip, b);
    wall_rows(s, l, prob, it, trip, b);
    bound_rows(s, l, prob, trip, b);
}

/// Walls: `n.((1 - t) p_{k-1} + t p_k) - w_k <= offset` ([`Problem::wall_row`]: half-planes
/// on `p_k`, segments linearised at the iterate's move from `p_{k-1}` to `p_k`), then the wall
/// slacks' signs. A segment row of a step `k >= 2` always has its two `p_{k-1}` entries (zero
/// when `t = 1`) so that the pattern stays fixed; at `k = 1`, `p_0` is data and goes to `b`.
fn wall_rows(
    s: &MpcSettings,
    l: &Layout,
    prob: &Problem,
    it: &Iterate,
    trip: &mut Vec<(usize, usize, f64)>,
    b: &mut [f64],
) {
    if !l.has_walls() {
        return;
    }
    for k in 1..=l.n {
        let (pk, pkm1) = (pos(&it.xs[k]), pos(&it.xs[k - 1]));
        for h in 0..l.h {
            let w = prob.wall_row(s, h, k, &pk, &pkm1);
            let row = l.wall_row(k, h);
            trip.push((row, l.x(k, 0), w.normal[0] * w.t));
            trip.push((row, l.x(k, 1), w.normal[1] * w.t));
            trip.push((row, l.w(k), -1.0));
            b[row] = w.offset;
            let back = w.normal * (1.0 - w.t);
            if h < prob.walls.len() {
                continue;
            }
            if k >= 2 {
                trip.push((row, l.x(k - 1, 0), back[0]));
                trip.push((row, l.x(k - 1, 1), back[1]));
            } else if w.t < 1.0 {
                b[row] -= back.dot(&pkm1);
            }
        }
    }
    for k in 1..=l.n {
        let row = l.wall_slack_row(k);
        trip.push((row, l.w(k), -1.0));
        b[row] = 0.0;
    }
}

/// Dynamics: `x_{k+1} - A x_k - B u_k = f(xbar, ubar) - A xbar - B ubar`.
fn dynamics_rows(
    l: &Layout,
    lin: &Lin,
    it: &Iterate,
    trip: &mut Vec<(usize, usize, f64)>,
    b: &mut [f64],
) {
    for k in 0..l.n {
        let a = &lin.ax[k];
        let bm = &lin.bu[k];
        let c = lin.next[k] - bm * it.us[k] - if k > 0 { a * it.xs[k] } else { State::zeros() };
        for i in 0..7 {
            let row = 7 * k + i;
            trip.push((row, l.x(k + 1, i), 1.0));
            if k > 0 {
                for j in 0..7 {
                    if dynamics::JACOBIAN_PATTERN[i][j] {
                        trip.push((row, l.x(k, j), -a[(i, j)]));
                    }
                }
            }
            for j in 0..2 {
                if dynamics::JACOBIAN_PATTERN[i][7 + j] {
                    trip.push((row, l.u(k, j), -bm[(i, j)]));
                }
            }
            b[row] = c[i];
        }
    }
}

/// Collision rows: `-g_now.p_k - g_prev.p_{k-1} - s_k <= g - g_now.pbar_k - g_prev.pbar_{k-1}`.
fn collision_rows(
    l: &Layout,
    lin: &Lin,
    it: &Iterate,
    trip: &mut Vec<(usize, usize, f64)>,
    b: &mut [f64],
) {
    for k in 1..=l.n {
        for j in 0..l.k {
            let row = l.coll_row(k, j);
            let r = &lin.rows[(k - 1) * l.k + j];
            let pk = pos(&it.xs[k]);
            trip.push((row, l.x(k, 0), -r.grad_now[0]));
            trip.push((row, l.x(k, 1), -r.grad_now[1]));
            let mut rhs = r.value - r.grad_now.dot(&pk);
            if l.cbf && k >= 2 {
                trip.push((row, l.x(k - 1, 0), -r.grad_prev[0]));
                trip.push((row, l.x(k - 1, 1), -r.grad_prev[1]));
                rhs -= r.grad_prev.dot(&pos(&it.xs[k - 1]));
            }
            trip.push((row, l.s(k), -1.0));
            b[row] = rhs;
        }
    }
}

/// Input bounds, `vx` and `delta` bounds, and slack signs.
fn bound_rows(
    s: &MpcSettings,
    l: &Layout,
    prob: &Problem,
    trip: &mut Vec<(usize, usize, f64)>,
    b: &mut [f64],
) {
    let bp = &s.bicycle;
    for k in 0..l.n {
        let base = l.ubound_row(k, 0);
        trip.push((base, l.u(k, 0), 1.0));
        trip.push((base + 1, l.u(k, 0), -1.0));
        trip.push((base + 2, l.u(k, 1), 1.0));
        trip.push((base + 3, l.u(k, 1), -1.0));
        b[base] = bp.max_force_n;
        b[base + 1] = bp.max_force_n;
        b[base + 2] = bp.max_steer_rate_rad_s;
        b[base + 3] = bp.max_steer_rate_rad_s;
    }
    for k in 1..=l.n {
        let base = l.xbound_row(k, 0);
        trip.push((base, l.x(k, 3), 1.0));
        trip.push((base + 1, l.x(k, 3), -1.0));
        trip.push((base + 2, l.x(k, 6), 1.0));
        trip.push((base + 3, l.x(k, 6), -1.0));
        b[base] = prob.vx_hi[k - 1];
        b[base + 1] = -prob.vx_lo[k - 1];
        b[base + 2] = prob.delta_hi[k - 1];
        b[base + 3] = -prob.delta_lo[k - 1];
    }
    for k in 1..=l.n {
        let row = l.slack_row(k);
        trip.push((row, l.s(k), -1.0));
        b[row] = 0.0;
    }
}

/// The linear part `q` of the OCP cost in the QP's variables (slack penalty included).
pub(super) fn linear_cost(s: &MpcSettings, l: &Layout, prob: &Problem) -> Vec<f64> {
    let w = &s.weights;
    let n = l.n;
    let mut q = vec![0.0; l.num_vars()];
    for i in 0..2 {
        q[l.u(0, i)] = -2.0 * w.s[i] * prob.u_prev[i];
    }
    for k in 1..=n {
        let scale = if k == n { w.terminal_scale } else { 1.0 };
        for i in 0..7 {
            q[l.x(k, i)] = -2.0 * scale * w.q[i] * prob.xref[i];
        }
        q[l.s(k)] = s.slack_penalty;
        if l.has_walls() {
            q[l.w(k)] = s.wall_slack_penalty;
        }
    }
    q
}

/// Nonlinear values, in the QP's `A z - b` form, of the dynamics rows
/// (`x_{k+1} - F(x_k, u_k)`), collision rows (`-(g + s_k)`) and segment wall rows
/// (`n.p_k - offset - w_k` with the segment linearised at `p_k`) at an iterate.
pub(super) fn nonlinear_rows(
    s: &MpcSettings,
    l: &Layout,
    prob: &Problem,
    slots: &[usize],
    it: &Iterate,
) -> Vec<(usize, f64)> {
    let mut out = Vec::with_capacity(l.num_dyn_rows() + l.n * l.k);
    for k in 0..l.n {
        let f = dynamics::rk4_step(&it.xs[k], &it.us[k], prob.dt_s, &s.bicycle);
        for i in 0..7 {
            out.push((7 * k + i, it.xs[k + 1][i] - f[i]));
        }
    }
    for k in 1..=l.n {
        let pk = pos(&it.xs[k]);
        let pkm1 = pos(&it.xs[k - 1]);
        for (j, &t) in slots.iter().enumerate() {
            let r = prob.collision_row(s, &prob.tracks[t], k, &pk, &pkm1);
            out.push((l.coll_row(k, j), -(r.value + it.slack[k - 1])));
        }
        for h in prob.walls.len()..l.h {
            let w = prob.wall_row(s, h, k, &pk, &pkm1);
            let v = w.value(&pk, &pkm1) - it.wall_slack[k - 1];
            out.push((l.wall_row(k, h), v));
        }
    }
    out
}

/// Replace each step's slacks in a QP solution by the least values their rows need at the
/// solution's positions, `s_k = max(0, max_rows (A_row z - b_row) + s_k)` over the collision
/// rows and likewise `w_k` over the wall rows: the exact minimiser over each slack of the QP
/// with the other variables fixed (the penalty is increasing in it). An interior-point
/// solution keeps every slack strictly positive, of the order of its tolerance even where no
/// row needs it; this removes that artefact.
pub(super) fn tighten_slack(l: &Layout, rows: &Rows, z: &mut [f64]) {
    tighten_slack_against(l, &rows.a, &rows.b, z);
}

/// [`tighten_slack`] against the rows `A z <= b` of the matrix `a` with the right-hand side
/// `b` (a second-order correction's shifted one).
pub(super) fn tighten_slack_against(l: &Layout, a: &Pattern, b: &[f64], z: &mut [f64]) {
    if z.len() != l.num_vars() || b.len() != l.num_rows() {
        return;
    }
    let mut az = vec![0.0; b.len()];
    a.mul(z, &mut az);
    let least = |col: usize, idx: &mut dyn Iterator<Item = usize>, z: &mut [f64]| {
        let sk = z[col];
        let need = idx.fold(0.0f64, |m, row| m.max(az[row] + sk - b[row]));
        if need.is_finite() {
            z[col] = need;
        }
    };
    for k in 1..=l.n {
        least(l.s(k), &mut (0..l.k).map(|j| l.coll_row(k, j)), z);
        if l.has_walls() {
            least(l.w(k), &mut (0..l.h).map(|h| l.wall_row(k, h)), z);
        }
    }
}
