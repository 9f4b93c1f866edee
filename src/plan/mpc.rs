//! The SQP / RTI nonlinear MPC on clarabel QPs.
//!
//! Each control step: resample the forecast onto the grid ([`Problem`]), shift the previous
//! solution as the warm start, pick the K most relevant pedestrians, then iterate
//! linearise -> QP -> weighted L1-merit line search until the KKT conditions of the NLP hold
//! (stationarity, primal feasibility, complementarity, with the QP's multipliers), or take one
//! full QP step (RTI). The Hessian is the cost's (exact: the cost is quadratic) plus the
//! curvature of the dynamics and collision rows weighted by the last multipliers, projected per
//! stage block onto the positive semi-definite cone so that the QP stays convex (see
//! `book/src/planner.md`). After each QP an active-set Newton step may take over: the exact
//! Hessian, equality-constrained on the rows the QP made active, solved by a sparse LDL'
//! factorisation and kept only with the right inertia and a merit decrease
//! ([`MpcSettings::active_set_newton`]); it converges fast where the convexified QPs crawl.

use std::time::Instant;

use nalgebra::{SMatrix, SymmetricEigen, Vector2};

use super::dynamics::{self, InputJacobian, StateJacobian};
use super::problem::Problem;
use super::qp::{Layout, Pattern, QpOutcome, QpSolver};
use super::settings::{MpcSettings, PlanError};
use super::{Input, PlanRequest, Planner, SolveStatus, State, StepOutcome, Violation};
use crate::scenario::{ConstraintSpec, SolverMode};

/// The SQP iterate: `x_0 .. x_N` (`x_0` fixed), `u_0 .. u_{N-1}`, slacks `s_1 .. s_N`.
#[derive(Debug, Clone, PartialEq)]
pub struct Iterate {
    pub xs: Vec<State>,
    pub us: Vec<Input>,
    pub slack: Vec<f64>,
}

/// KKT residuals of the NLP at an iterate with the last QP's multipliers.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct KktResidual {
    /// `|grad_(u,x) L|_inf / (1 + |grad_(u,x) f|_inf)`.
    pub stationarity: f64,
    /// Largest dynamics defect or constraint violation.
    pub primal: f64,
    /// `max_i y_i g_i / (1 + |y|_inf)` over the inequality rows.
    pub complementarity: f64,
}

/// Details of the last control step, beyond [`StepOutcome`].
#[derive(Debug, Clone, PartialEq)]
pub struct SolveReport {
    /// The problem's cost at the returned iterate (without the slack penalty).
    pub cost: f64,
    /// Largest slack of the returned iterate (m).
    pub max_slack_m: f64,
    /// KKT residuals at the returned iterate (zeros when never checked, e.g. in RTI).
    pub kkt: KktResidual,
    /// Whether the KKT test passed (SQP) or the QP solved (RTI).
    pub converged: bool,
    /// Forecast indices of the pedestrians in the QP.
    pub selected: Vec<usize>,
    /// The iterate (multiple-shooting states and inputs, slacks).
    pub iterate: Iterate,
    /// Per SQP iteration: the KKT residual before the QP and the accepted step length.
    pub trace: Vec<(KktResidual, f64)>,
    /// Accepted active-set Newton steps (not counted as QPs in `StepOutcome::sqp_iterations`).
    pub newton_steps: u32,
}

/// Nonlinear MPC. One instance per episode: it keeps the warm start and the clarabel solver.
pub struct Mpc {
    s: MpcSettings,
    qp: Option<QpSolver>,
    warm: Option<(Vec<State>, Vec<Input>)>,
    u_prev: Input,
    last: Option<SolveReport>,
    record: Option<Vec<super::export::OcpInstance>>,
    step_index: usize,
    trip: Vec<(usize, usize, f64)>,
    cost_p: Option<(Layout, Pattern)>,
    /// Final multipliers of the previous step: dynamics rows, and collision rows keyed by
    /// (forecast index, step).
    prev_y: Option<PrevMultipliers>,
    /// All final multipliers of the previous SQP step with its layout and the forecast indices
    /// of its pedestrian slots (for the KKT test at the warm start).
    prev_full_y: Option<(Layout, Vec<usize>, Vec<f64>)>,
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("settings", &self.s)
            .finish_non_exhaustive()
    }
}

/// Dynamics multipliers (`7N`) and collision multipliers keyed by (forecast index, step).
type PrevMultipliers = (Vec<f64>, Vec<(usize, usize, f64)>);

struct Lin {
    next: Vec<State>,
    ax: Vec<StateJacobian>,
    bu: Vec<InputJacobian>,
    rows: Vec<super::constraints::LinearRow>,
}

/// Adds `weight` times the Hessian of `|p - mu|` in `p`, `(I - kappa kappa^T) / rho` (rho
/// floored at 1 cm), to the position block of a stage Hessian block.
fn add_distance_curvature(
    blk: &mut SMatrix<f64, 9, 9>,
    p: &Vector2<f64>,
    mu: &Vector2<f64>,
    weight: f64,
) {
    let (rho, kap) = super::constraints::distance_and_direction(p, mu);
    let hess = (nalgebra::Matrix2::identity() - kap * kap.transpose()) / rho.max(1e-2);
    for a in 0..2 {
        for b in 0..2 {
            blk[(a, b)] += weight * hess[(a, b)];
        }
    }
}

fn pos(x: &State) -> Vector2<f64> {
    Vector2::new(x[0], x[1])
}

/// Initial-guess symmetry breaking: a warm-start position inside a pedestrian's inflated disc
/// with the pedestrian (almost) straight ahead on the way to the goal is moved to the disc's
/// boundary on the right-hand side (the initial guess only; the NLP is unchanged). Without it a
/// pedestrian exactly on the straight line is a symmetric saddle at which SQP stops the robot.
fn nudge_warm_start(s: &MpcSettings, prob: &Problem, slots: &[usize], it: &mut Iterate) {
    let p0 = pos(&prob.x0);
    let to_goal = prob.goal - p0;
    let dist = to_goal.norm();
    if !(dist.is_finite() && dist > 1e-9) {
        return;
    }
    let d = to_goal / dist;
    let right = Vector2::new(d[1], -d[0]);
    for k in 1..=prob.n {
        for &t in slots {
            let track = &prob.tracks[t];
            let mu = track.mean_at(k);
            let r = super::constraints::hard_radius(
                s.robot_radius_m,
                track.radius_m,
                &track.cov_at(k),
                1.0,
            );
            let p = pos(&it.xs[k]);
            let rel = p - mu;
            if rel.norm() >= r {
                continue;
            }
            // pedestrian ahead of the robot and (almost) on the line: |lateral offset| small
            let lateral = rel.dot(&right);
            if lateral.abs() < 0.05 * r && (mu - p0).dot(&d) > 0.0 {
                let np = mu + right * (r + 1e-3) + d * rel.dot(&d);
                it.xs[k][0] = np[0];
                it.xs[k][1] = np[1];
            }
        }
    }
}

/// Nonlinear values, in the QP's `A z - b` form, of the dynamics rows
/// (`x_{k+1} - F(x_k, u_k)`) and collision rows (`-(g + s_k)`) at an iterate.
fn nonlinear_rows(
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
    }
    out
}

macro_rules! psd_projection_fn {
    ($name:ident, $d:literal) => {
        /// Projection of a symmetric matrix onto the PSD cone (negative eigenvalues set to 0).
        fn $name(m: &SMatrix<f64, $d, $d>) -> SMatrix<f64, $d, $d> {
            let mut e = SymmetricEigen::new(*m);
            for v in e.eigenvalues.iter_mut() {
                *v = v.max(0.0);
            }
            let r = e.recompose();
            if r.iter().all(|v| v.is_finite()) {
                r
            } else {
                SMatrix::<f64, $d, $d>::zeros()
            }
        }
    };
}
psd_projection_fn!(psd_projection2, 2);
psd_projection_fn!(psd_projection7, 7);

/// `[A B]^T y` by the RK4 reverse sweep, as one 9-vector.
fn vjp9(
    x: &State,
    u: &Input,
    dt_s: f64,
    p: &super::dynamics::BicycleParams,
    y: &nalgebra::SVector<f64, 7>,
) -> nalgebra::SVector<f64, 9> {
    let (xb, ub) = dynamics::rk4_vjp(x, u, dt_s, p, y);
    nalgebra::SVector::<f64, 9>::from_fn(|i, _| if i < 7 { xb[i] } else { ub[i - 7] })
}

/// Replace each step's slack in a QP solution by the least value its collision and wall rows
/// need at the solution's positions, `s_k = max(0, max_rows (A_row z - b_row) + s_k)`: the exact
/// minimiser over `s_k` of the QP with the other variables fixed (the penalty is increasing in
/// `s_k`). An interior-point solution keeps every slack strictly positive, of the order of its
/// tolerance even where no row needs it; this removes that artefact.
fn tighten_slack(l: &Layout, a: &Pattern, b: &[f64], z: &mut [f64]) {
    if z.len() != l.num_vars() || b.len() != l.num_rows() {
        return;
    }
    let mut az = vec![0.0; l.num_rows()];
    a.mul(z, &mut az);
    for k in 1..=l.n {
        let sk = z[l.s(k)];
        let mut need = 0.0f64;
        let rows = (0..l.k)
            .map(|j| l.coll_row(k, j))
            .chain((0..l.h).map(|h| l.wall_row(k, h)));
        for row in rows {
            need = need.max(az[row] + sk - b[row]);
        }
        if need.is_finite() {
            z[l.s(k)] = need;
        }
    }
}

/// The multipliers `py` of the previous step (layout `l`, slot `j` holding forecast index
/// `ids[j]`) moved onto this step's rows, stage-indexed rows unshifted (a finite-horizon
/// costate is not shift-invariant: for a stationary plan, e.g. a robot parked at its goal, the
/// previous multipliers are the KKT multipliers of the warm start), collision rows following
/// their pedestrian (zero for a pedestrian that was not in the QP).
fn carry_multipliers(
    l: &Layout,
    ids: &[usize],
    py: &[f64],
    prob: &Problem,
    slots: &[usize],
) -> Vec<f64> {
    let n = l.n;
    let mut y = vec![0.0; l.num_rows()];
    for k in 0..n {
        let src = k;
        for i in 0..7 {
            y[7 * k + i] = py[7 * src + i];
        }
        for i in 0..4 {
            y[l.ubound_row(k, i)] = py[l.ubound_row(src, i)];
        }
    }
    for k in 1..=n {
        let src = k;
        for (j, &t) in slots.iter().enumerate() {
            let id = prob.tracks[t].index;
            if let Some(jp) = ids.iter().position(|&v| v == id) {
                y[l.coll_row(k, j)] = py[l.coll_row(src, jp)];
            }
        }
        for h in 0..l.h {
            y[l.wall_row(k, h)] = py[l.wall_row(src, h)];
        }
        for i in 0..4 {
            y[l.xbound_row(k, i)] = py[l.xbound_row(src, i)];
        }
        y[l.slack_row(k)] = py[l.slack_row(src)];
    }
    y
}

/// Active-set Newton attempts per control step, and rejected attempts after which a control
/// step goes on with QPs only.
const MAX_NEWTON_TRIES: u32 = 10;
const MAX_NEWTON_REJECTS: u32 = 2;
/// Working-set corrections within one active-set Newton attempt.
const NEWTON_WORKING_SET_ROUNDS: usize = 4;

fn all_finite(it: &Iterate) -> bool {
    it.xs.iter().all(|x| x.iter().all(|v| v.is_finite()))
        && it.us.iter().all(|u| u.iter().all(|v| v.is_finite()))
        && it.slack.iter().all(|v| v.is_finite())
}

impl Mpc {
    pub fn new(settings: MpcSettings) -> Result<Self, PlanError> {
        settings.validate()?;
        Ok(Mpc {
            s: settings,
            qp: None,
            warm: None,
            u_prev: Input::zeros(),
            last: None,
            record: None,
            step_index: 0,
            trip: Vec::new(),
            cost_p: None,
            prev_y: None,
            prev_full_y: None,
        })
    }

    pub fn settings(&self) -> &MpcSettings {
        &self.s
    }

    /// Forget the warm start and the previous input (a new episode); keeps the solver.
    pub fn reset(&mut self) {
        self.warm = None;
        self.u_prev = Input::zeros();
        self.last = None;
        self.step_index = 0;
        self.prev_y = None;
        self.prev_full_y = None;
    }

    /// `(QP solves, interior-point iterations)` of this instance's current clarabel solver.
    pub fn qp_counters(&self) -> (u64, u64) {
        self.qp
            .as_ref()
            .map(|q| (q.solves, q.ipm_iterations))
            .unwrap_or((0, 0))
    }

    /// Details of the last step.
    pub fn last_report(&self) -> Option<&SolveReport> {
        self.last.as_ref()
    }

    /// Record every OCP instance from now on (for `--export`).
    pub fn set_recording(&mut self, on: bool) {
        self.record = if on { Some(Vec::new()) } else { None };
    }

    /// The instances recorded so far (emptied).
    pub fn take_instances(&mut self) -> Vec<super::export::OcpInstance> {
        self.record.as_mut().map(std::mem::take).unwrap_or_default()
    }

    fn layout_for(&self, prob: &Problem, k: usize) -> Layout {
        Layout {
            n: prob.n,
            k,
            h: prob.walls.len(),
            cbf: matches!(self.s.constraint, ConstraintSpec::Cbf { .. }),
        }
    }

    fn to_z(&self, l: &Layout, it: &Iterate) -> Vec<f64> {
        let mut z = vec![0.0; l.num_vars()];
        for k in 0..l.n {
            z[l.u(k, 0)] = it.us[k][0];
            z[l.u(k, 1)] = it.us[k][1];
            for i in 0..7 {
                z[l.x(k + 1, i)] = it.xs[k + 1][i];
            }
            z[l.s(k + 1)] = it.slack[k];
        }
        z
    }

    fn iterate_of(&self, l: &Layout, z: &[f64], x0: &State) -> Iterate {
        let mut xs = Vec::with_capacity(l.n + 1);
        xs.push(*x0);
        let mut us = Vec::with_capacity(l.n);
        let mut slack = Vec::with_capacity(l.n);
        for k in 0..l.n {
            us.push(Input::new(z[l.u(k, 0)], z[l.u(k, 1)]));
            xs.push(State::from_fn(|i, _| z[l.x(k + 1, i)]));
            slack.push(z[l.s(k + 1)]);
        }
        Iterate { xs, us, slack }
    }

    fn linearize(&self, prob: &Problem, slots: &[usize], it: &Iterate) -> Lin {
        let n = prob.n;
        let mut next = Vec::with_capacity(n);
        let mut ax = Vec::with_capacity(n);
        let mut bu = Vec::with_capacity(n);
        for k in 0..n {
            let (f, a, b) =
                dynamics::rk4_step_with_jacobians(&it.xs[k], &it.us[k], prob.dt_s, &self.s.bicycle);
            next.push(f);
            ax.push(a);
            bu.push(b);
        }
        let mut rows = Vec::with_capacity(n * slots.len());
        for k in 1..=n {
            for &t in slots {
                rows.push(prob.collision_row(
                    &self.s,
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
    fn assemble(&mut self, l: &Layout, prob: &Problem, lin: &Lin, it: &Iterate, b: &mut Vec<f64>) {
        let trip = &mut self.trip;
        trip.clear();
        b.clear();
        b.resize(l.num_rows(), 0.0);
        let n = l.n;
        // dynamics: x_{k+1} - A x_k - B u_k = f(xbar, ubar) - A xbar - B ubar
        for k in 0..n {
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
        // collision rows: -g_now.p_k - g_prev.p_{k-1} - s_k <= g - g_now.pbar_k - g_prev.pbar_{k-1}
        for k in 1..=n {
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
        // walls: n.p_k - s_k <= offset
        for k in 1..=n {
            for (h, w) in prob.walls.iter().enumerate() {
                let row = l.wall_row(k, h);
                trip.push((row, l.x(k, 0), w.normal[0]));
                trip.push((row, l.x(k, 1), w.normal[1]));
                trip.push((row, l.s(k), -1.0));
                b[row] = w.offset;
            }
        }
        let bp = &self.s.bicycle;
        for k in 0..n {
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
        for k in 1..=n {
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
        for k in 1..=n {
            let row = l.slack_row(k);
            trip.push((row, l.s(k), -1.0));
            b[row] = 0.0;
        }
    }

    /// The exact per-stage blocks of the Lagrangian's Hessian before the input-rate term: the
    /// cost's Hessian (exact, the cost is quadratic) plus the curvature of the constraints
    /// weighted by the multipliers `ydyn` (dynamics rows, `7N`) and `ycoll` (collision rows,
    /// `K N`); the dynamics curvature is a forward difference of `J(w)^T y`. Block `k` is on
    /// `(x_k, u_k)` (rows and columns of variables that do not exist, `x_0` and `u_N`, are
    /// zero), symmetrised, each with whether it carries constraint curvature (only those are
    /// projected onto the PSD cone by [`Self::project_blocks`]; [`Self::block_triplets`] adds
    /// the input-rate term, PSD by itself, and gives the upper triangle of the QP's `P`).
    fn hessian_blocks(
        &self,
        l: &Layout,
        prob: &Problem,
        it: &Iterate,
        slots: &[usize],
        ydyn: Option<&[f64]>,
        ycoll: Option<&[f64]>,
    ) -> Vec<(SMatrix<f64, 9, 9>, bool)> {
        let w = &self.s.weights;
        let n = l.n;
        let mut out = Vec::with_capacity(n + 1);
        let bp = &self.s.bicycle;
        for k in 0..=n {
            // block variables: k = 0: u_0; 1 <= k < N: (x_k, u_k); k = N: x_N
            let mut blk = SMatrix::<f64, 9, 9>::zeros();
            let mut curved = false;
            if k >= 1 {
                let scale = if k == n { w.terminal_scale } else { 1.0 };
                for i in 0..7 {
                    blk[(i, i)] = 2.0 * scale * w.q[i];
                }
            }
            if k < n {
                for i in 0..2 {
                    blk[(7 + i, 7 + i)] = 2.0 * w.r[i];
                }
            }
            if let (Some(yd), true) = (ydyn, k < n) {
                let y = nalgebra::SVector::<f64, 7>::from_fn(|i, _| yd[7 * k + i]);
                if y.iter().any(|v| *v != 0.0) {
                    let g0 = vjp9(&it.xs[k], &it.us[k], prob.dt_s, bp, &y);
                    // F is linear in px, py: skip those directions.
                    for j in 2..9 {
                        if k == 0 && j < 7 {
                            continue;
                        }
                        let mut x = it.xs[k];
                        let mut u = it.us[k];
                        let base = if j < 7 { x[j] } else { u[j - 7] };
                        let h = 1e-7 * (1.0 + base.abs());
                        if j < 7 {
                            x[j] += h;
                        } else {
                            u[j - 7] += h;
                        }
                        let g1 = vjp9(&x, &u, prob.dt_s, bp, &y);
                        for i in 0..9 {
                            let v = -(g1[i] - g0[i]) / h;
                            blk[(i, j)] += 0.5 * v;
                            blk[(j, i)] += 0.5 * v;
                        }
                    }
                    curved = true;
                }
            }
            if let (Some(yc), true) = (ycoll, k >= 1) {
                for (j, &tr) in slots.iter().enumerate() {
                    let yv = yc[(k - 1) * l.k + j];
                    if yv <= 0.0 {
                        continue;
                    }
                    // g = |p_k - mu_k| - ... : Lagrangian term -y g, curvature -y H
                    add_distance_curvature(
                        &mut blk,
                        &pos(&it.xs[k]),
                        &prob.tracks[tr].mean_at(k),
                        -yv,
                    );
                    curved = true;
                }
                // CBF: row k+1 holds -(1 - gamma) h_k(p_k), whose curvature on p_k is positive
                if l.cbf && k < n {
                    let gamma = match self.s.constraint {
                        ConstraintSpec::Cbf { gamma } => gamma,
                        _ => 1.0,
                    };
                    for (j, &tr) in slots.iter().enumerate() {
                        let yv = yc[k * l.k + j];
                        if yv <= 0.0 {
                            continue;
                        }
                        add_distance_curvature(
                            &mut blk,
                            &pos(&it.xs[k]),
                            &prob.tracks[tr].mean_at(k),
                            (1.0 - gamma) * yv,
                        );
                    }
                }
            }
            if k == 0 {
                for a in 0..9 {
                    for b in 0..9 {
                        if a < 7 || b < 7 {
                            blk[(a, b)] = 0.0;
                        }
                    }
                }
            }
            if curved {
                blk = (blk + blk.transpose()) * 0.5;
            }
            out.push((blk, curved));
        }
        out
    }

    /// The QP's convexification of [`Self::hessian_blocks`]: per curved block, the position
    /// part and the rest are projected onto the PSD cone (they are decoupled); a block with a
    /// non-finite entry falls back to the cost's curvature.
    fn project_blocks(
        &self,
        l: &Layout,
        raw: &[(SMatrix<f64, 9, 9>, bool)],
    ) -> Vec<SMatrix<f64, 9, 9>> {
        let w = &self.s.weights;
        let n = l.n;
        raw.iter()
            .enumerate()
            .map(|(k, &(sym, curved))| {
                if !curved {
                    return sym;
                }
                if sym.iter().all(|v| v.is_finite()) {
                    let pos_blk = psd_projection2(&sym.fixed_view::<2, 2>(0, 0).into_owned());
                    let rest = psd_projection7(&sym.fixed_view::<7, 7>(2, 2).into_owned());
                    let mut blk = SMatrix::<f64, 9, 9>::zeros();
                    blk.fixed_view_mut::<2, 2>(0, 0).copy_from(&pos_blk);
                    blk.fixed_view_mut::<7, 7>(2, 2).copy_from(&rest);
                    blk
                } else {
                    let mut blk = SMatrix::<f64, 9, 9>::zeros();
                    let scale = if k == n { w.terminal_scale } else { 1.0 };
                    for i in 0..7 {
                        blk[(i, i)] = if k >= 1 { 2.0 * scale * w.q[i] } else { 0.0 };
                    }
                    for i in 0..2 {
                        blk[(7 + i, 7 + i)] = if k < n { 2.0 * w.r[i] } else { 0.0 };
                    }
                    blk
                }
            })
            .collect()
    }

    /// Upper-triangle triplets (fixed order) of the QP Hessian from per-stage blocks, with
    /// the input-rate term (PSD by itself) added.
    fn block_triplets(
        &self,
        l: &Layout,
        blocks: &[SMatrix<f64, 9, 9>],
    ) -> Vec<(usize, usize, f64)> {
        let w = &self.s.weights;
        let n = l.n;
        let mut t = Vec::with_capacity(3 + 45 * n + 28 + 2 * n);
        for (k, b) in blocks.iter().enumerate().take(n + 1) {
            let mut blk = *b;
            if k < n {
                for i in 0..2 {
                    let rate_terms = if k + 1 < n { 2.0 } else { 1.0 };
                    blk[(7 + i, 7 + i)] += 2.0 * w.s[i] * rate_terms;
                }
            }
            // emit the upper triangle in a fixed order
            let col = |i: usize| if i < 7 { l.x(k, i) } else { l.u(k, i - 7) };
            let lo = if k == 0 { 7 } else { 0 };
            let hi = if k == n { 7 } else { 9 };
            for c in lo..hi {
                for r in lo..=c {
                    // positions couple only with each other (their curvature comes from the
                    // collision rows; the dynamics are linear in px, py)
                    if (r < 2) != (c < 2) {
                        continue;
                    }
                    t.push((col(r), col(c), blk[(r, c)]));
                }
            }
            if k + 1 < n {
                for i in 0..2 {
                    t.push((l.u(k, i), l.u(k + 1, i), -2.0 * w.s[i]));
                }
            }
        }
        t
    }

    fn linear_cost(&self, l: &Layout, prob: &Problem) -> Vec<f64> {
        let w = &self.s.weights;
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
            q[l.s(k)] = self.s.slack_penalty;
        }
        q
    }

    /// The OCP cost of an iterate (stage 0 included, slack penalty excluded).
    pub fn cost(&self, prob: &Problem, xs: &[State], us: &[Input]) -> f64 {
        let w = &self.s.weights;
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

    /// Weighted L1 norm of dynamics defects and constraint violations (with slack) of an
    /// iterate: row `r` of the QP (dynamics, collision or wall row) counts `w[r]` times its
    /// violation.
    fn infeasibility(
        &self,
        l: &Layout,
        prob: &Problem,
        slots: &[usize],
        it: &Iterate,
        w: &[f64],
    ) -> f64 {
        let n = prob.n;
        let mut v = 0.0;
        for k in 0..n {
            let f = dynamics::rk4_step(&it.xs[k], &it.us[k], prob.dt_s, &self.s.bicycle);
            for i in 0..7 {
                v += w[7 * k + i] * (f[i] - it.xs[k + 1][i]).abs();
            }
        }
        for k in 1..=n {
            let pk = pos(&it.xs[k]);
            let pkm1 = pos(&it.xs[k - 1]);
            for (j, &t) in slots.iter().enumerate() {
                let r = prob.collision_row(&self.s, &prob.tracks[t], k, &pk, &pkm1);
                v += w[l.coll_row(k, j)] * (-(r.value + it.slack[k - 1])).max(0.0);
            }
            for (h, wall) in prob.walls.iter().enumerate() {
                v += w[l.wall_row(k, h)]
                    * (wall.normal.dot(&pk) - wall.offset - it.slack[k - 1]).max(0.0);
            }
        }
        v
    }

    fn quad_value(&self, cost_p: &Pattern, q: &[f64], z: &[f64], pz: &mut [f64]) -> f64 {
        cost_p.mul_sym_upper(z, pz);
        let mut v = 0.0;
        for i in 0..z.len() {
            v += 0.5 * z[i] * pz[i] + q[i] * z[i];
        }
        v
    }

    #[allow(clippy::too_many_arguments)]
    fn kkt(
        &self,
        qp: &mut QpSolver,
        cost_p: &Pattern,
        q: &[f64],
        b: &[f64],
        z: &[f64],
        y: &[f64],
    ) -> KktResidual {
        let l = qp.layout;
        let nv = l.num_vars();
        qp.a.set_values(&self.trip);
        let mut grad = vec![0.0; nv];
        cost_p.mul_sym_upper(z, &mut grad);
        for i in 0..nv {
            grad[i] += q[i];
        }
        let mut aty = vec![0.0; nv];
        qp.a.mul_t(y, &mut aty);
        let mut stat: f64 = 0.0;
        let mut gnorm: f64 = 0.0;
        for i in 0..(9 * l.n) {
            stat = stat.max((grad[i] + aty[i]).abs());
            gnorm = gnorm.max(grad[i].abs());
        }
        let mut az = vec![0.0; l.num_rows()];
        qp.a.mul(z, &mut az);
        let mut primal: f64 = 0.0;
        let mut compl: f64 = 0.0;
        let mut ynorm: f64 = 0.0;
        for r in 0..l.num_rows() {
            let sl = b[r] - az[r];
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

    /// Active-set Newton step: an equality-constrained QP with the exact, unprojected Hessian
    /// of the Lagrangian on a working set `W` of rows,
    /// `[H A_W'; A_W 0] [d; y_W] = [-grad f; b_W - A_W z]`, solved by a sparse LDL'
    /// factorisation (clarabel's QDLDL, static regularisation 1e-8, iterative refinement
    /// against the unregularised matrix). `W` starts as the rows the last QP made active (all
    /// dynamics rows, and the inequality rows with a positive multiplier and a residual below
    /// 1e-4); for up to [`NEWTON_WORKING_SET_ROUNDS`] rounds, rows whose new multiplier is
    /// negative leave it and rows the step would violate (at the linearisation) enter it.
    /// Returns no candidate unless the factorisation's inertia shows the reduced Hessian
    /// positive definite and the working set settles; then the candidates `(z + d, y)`: the
    /// Newton step, and the same step with a second-order correction (the working rows
    /// shifted by their nonlinear error at `z + d`). Needs `self.trip` assembled at `z`.
    #[allow(clippy::too_many_arguments)]
    fn active_set_newton(
        &self,
        l: &Layout,
        prob: &Problem,
        it: &Iterate,
        slots: &[usize],
        cost_p: &Pattern,
        q: &[f64],
        b: &[f64],
        z: &[f64],
        y: &[f64],
        raw: &[(SMatrix<f64, 9, 9>, bool)],
    ) -> Vec<(Vec<f64>, Vec<f64>)> {
        use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};
        let mut out = Vec::new();
        let nv = l.num_vars();
        let nr = l.num_rows();
        let nd = l.num_dyn_rows();
        if y.len() != nr || b.len() != nr || z.len() != nv {
            return out;
        }
        let a_mul = |v: &[f64]| {
            let mut av = vec![0.0; nr];
            for &(r, c, x) in &self.trip {
                av[r] += x * v[c];
            }
            av
        };
        let az = a_mul(z);
        let ymax = y[nd..].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut in_w: Vec<bool> = (0..nr)
            .map(|r| r < nd || (y[r] > 1e-6 * (1.0 + ymax) && b[r] - az[r] < 1e-4))
            .collect();
        let blocks: Vec<SMatrix<f64, 9, 9>> = raw.iter().map(|b| b.0).collect();
        let hess: Vec<(usize, usize, f64)> = self
            .block_triplets(l, &blocks)
            .into_iter()
            .map(|(r, c, v)| (r.min(c), r.max(c), v))
            .collect();
        if hess.iter().any(|e| !e.2.is_finite()) {
            return out;
        }
        let mut grad = vec![0.0; nv];
        cost_p.mul_sym_upper(z, &mut grad);
        for (g, qi) in grad.iter_mut().zip(q) {
            *g += qi;
        }
        for _ in 0..NEWTON_WORKING_SET_ROUNDS {
            let mut widx = vec![usize::MAX; nr];
            let mut rows = Vec::new();
            for r in (0..nr).filter(|&r| in_w[r]) {
                widx[r] = rows.len();
                rows.push(r);
            }
            let dim = nv + rows.len();
            // upper triangle of the unregularised KKT matrix
            let mut exact = hess.clone();
            for &(r, c, v) in &self.trip {
                if widx[r] != usize::MAX {
                    exact.push((c, nv + widx[r], v));
                }
            }
            let mut ii: Vec<usize> = exact.iter().map(|e| e.0).collect();
            let mut jj: Vec<usize> = exact.iter().map(|e| e.1).collect();
            let mut vv: Vec<f64> = exact.iter().map(|e| e.2).collect();
            for d in 0..dim {
                ii.push(d);
                jj.push(d);
                vv.push(if d < nv { 1e-8 } else { -1e-8 });
            }
            let kmat = clarabel::algebra::CscMatrix::new_from_triplets(dim, dim, ii, jj, vv);
            let Ok(opts) = QDLDLSettingsBuilder::default()
                .regularize_enable(false)
                .build()
            else {
                return out;
            };
            let Ok(mut fact) = QDLDLFactorisation::new(&kmat, Some(opts)) else {
                return out;
            };
            if fact.positive_inertia() != nv {
                return out;
            }
            let mut solve = |rhs0: &[f64]| -> Option<Vec<f64>> {
                let mut x = rhs0.to_vec();
                fact.solve(&mut x);
                // refine until the residual stops shrinking (it reaches rounding level within
                // a few sweeps, the regularisation being tiny)
                let scale = 1.0 + rhs0.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let mut last = f64::INFINITY;
                let mut now = f64::INFINITY;
                for _ in 0..10 {
                    let mut res = rhs0.to_vec();
                    for &(r, c, v) in &exact {
                        res[r] -= v * x[c];
                        if r != c {
                            res[c] -= v * x[r];
                        }
                    }
                    let rn = res.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                    if !rn.is_finite() {
                        return None;
                    }
                    now = rn;
                    if rn > 0.5 * last || rn <= 1e-15 * scale {
                        break;
                    }
                    last = rn;
                    fact.solve(&mut res);
                    for (a, r) in x.iter_mut().zip(&res) {
                        *a += r;
                    }
                }
                (now <= 1e-9 * scale).then_some(x)
            };
            let mut rhs = vec![0.0; dim];
            for j in 0..nv {
                rhs[j] = -grad[j];
            }
            for (w, &r) in rows.iter().enumerate() {
                rhs[nv + w] = b[r] - az[r];
            }
            let Some(sol) = solve(&rhs) else {
                return out;
            };
            // an inequality row is misplaced when it is in W with a negative multiplier, or out
            // of W and violated at the linearisation by the solution `sol` (with `A z_new`)
            let misplaced = |in_w: &[bool], r: usize, sol: &[f64], az_new: &[f64]| {
                if in_w[r] {
                    sol[nv + widx[r]] < -1e-8 * (1.0 + ymax)
                } else {
                    az_new[r] - b[r] > self.s.kkt_primal_tol
                }
            };
            // working-set changes: misplaced rows switch sides
            let zn: Vec<f64> = (0..nv).map(|j| z[j] + sol[j]).collect();
            let azn = a_mul(&zn);
            let flip: Vec<usize> = (nd..nr)
                .filter(|&r| misplaced(&in_w, r, &sol, &azn))
                .collect();
            if !flip.is_empty() {
                for r in flip {
                    in_w[r] = !in_w[r];
                }
                continue;
            }
            let multipliers = |sol: &[f64]| {
                let mut yn = vec![0.0; nr];
                for (w, &r) in rows.iter().enumerate() {
                    yn[r] = if r >= nd {
                        sol[nv + w].max(0.0)
                    } else {
                        sol[nv + w]
                    };
                }
                yn
            };
            // second-order correction: shift each working nonlinear row by its error at z + d
            let trial = self.iterate_of(l, &zn, &it.xs[0]);
            let mut rhs2 = rhs;
            for (r, v) in nonlinear_rows(&self.s, l, prob, slots, &trial) {
                if widx[r] != usize::MAX {
                    rhs2[nv + widx[r]] -= v - (azn[r] - b[r]);
                }
            }
            out.push((zn, multipliers(&sol)));
            if let Some(s2) = solve(&rhs2) {
                let zs: Vec<f64> = (0..nv).map(|j| z[j] + s2[j]).collect();
                let azs = a_mul(&zs);
                if (nd..nr).all(|r| !misplaced(&in_w, r, &s2, &azs)) {
                    out.push((zs, multipliers(&s2)));
                }
            }
            return out;
        }
        out
    }

    fn kkt_ok(&self, r: &KktResidual) -> bool {
        r.stationarity <= self.s.kkt_stationarity_tol
            && r.primal <= self.s.kkt_primal_tol
            && r.complementarity <= self.s.kkt_complementarity_tol
    }

    fn brake_input(&self, x: &State) -> Input {
        let b = &self.s.bicycle;
        let vx = if x[3].is_finite() { x[3] } else { 0.0 };
        let f = (-b.mass_kg * vx / self.s.dt_s).clamp(-b.max_force_n, b.max_force_n);
        b.clamp_input(&Input::new(f, 0.0))
    }

    fn brake_plan(&self, x0: &State) -> (Vec<State>, Vec<Input>) {
        let mut xs = vec![*x0];
        let mut us = Vec::new();
        let mut x = *x0;
        for _ in 0..self.s.horizon_steps {
            let u = self.brake_input(&x);
            x = dynamics::rk4_step(&x, &u, self.s.dt_s, &self.s.bicycle);
            us.push(u);
            xs.push(x);
        }
        (xs, us)
    }

    /// The previous solution shifted by one step (inputs), rolled out from `x0`.
    fn shifted_previous(&self, x0: &State) -> Option<(Vec<State>, Vec<Input>)> {
        let (_, us) = self.warm.as_ref()?;
        let n = self.s.horizon_steps;
        let mut shifted: Vec<Input> = us.iter().skip(1).copied().collect();
        let last = us.last().copied().unwrap_or_else(Input::zeros);
        while shifted.len() < n {
            shifted.push(last);
        }
        let shifted: Vec<Input> = shifted
            .iter()
            .map(|u| self.s.bicycle.clamp_input(u))
            .collect();
        let xs = dynamics::rollout(x0, &shifted, self.s.dt_s, &self.s.bicycle);
        Some((xs, shifted))
    }

    /// The warm start: the previous multiple-shooting iterate shifted by one step.
    fn warm_start(&self, x0: &State) -> Iterate {
        let n = self.s.horizon_steps;
        let bp = &self.s.bicycle;
        match &self.warm {
            Some((xs, us)) if xs.len() == n + 1 && us.len() == n => {
                let mut nxs = Vec::with_capacity(n + 1);
                nxs.push(*x0);
                nxs.extend(xs.iter().skip(2).copied());
                let last_u = bp.clamp_input(&us[n - 1]);
                nxs.push(dynamics::rk4_step(&xs[n], &last_u, self.s.dt_s, bp));
                let mut nus: Vec<Input> = us.iter().skip(1).map(|u| bp.clamp_input(u)).collect();
                nus.push(last_u);
                let it = Iterate {
                    xs: nxs,
                    us: nus,
                    slack: vec![0.0; n],
                };
                if all_finite(&it) {
                    return it;
                }
                self.cold_start(x0)
            }
            _ => self.cold_start(x0),
        }
    }

    fn cold_start(&self, x0: &State) -> Iterate {
        let n = self.s.horizon_steps;
        let us = vec![Input::zeros(); n];
        let xs = dynamics::rollout(x0, &us, self.s.dt_s, &self.s.bicycle);
        Iterate {
            xs,
            us,
            slack: vec![0.0; n],
        }
    }

    /// Violated constraints of a rolled-out plan, over every pedestrian and step.
    fn violations(&self, prob: &Problem, xs: &[State]) -> (Vec<Violation>, f64) {
        let mut out = Vec::new();
        let mut wall_violation: f64 = 0.0;
        for k in 1..=prob.n {
            let pk = pos(&xs[k]);
            let pkm1 = pos(&xs[k - 1]);
            for t in &prob.tracks {
                let r = prob.collision_row(&self.s, t, k, &pk, &pkm1);
                if r.value < -self.s.violation_tol_m {
                    out.push(Violation {
                        pedestrian: t.index,
                        step: k,
                        amount_m: -r.value,
                    });
                }
            }
            for w in &prob.walls {
                wall_violation = wall_violation.max(w.normal.dot(&pk) - w.offset);
            }
        }
        (out, wall_violation)
    }

    fn feasible(&self, prob: &Problem, xs: &[State]) -> bool {
        let (v, w) = self.violations(prob, xs);
        v.is_empty() && w <= self.s.violation_tol_m
    }

    fn brake_outcome(&mut self, x0: &State, t0: Instant) -> StepOutcome {
        let u = self.brake_input(x0);
        let plan = if x0.iter().all(|v| v.is_finite()) {
            self.brake_plan(x0).0
        } else {
            Vec::new()
        };
        self.warm = None;
        self.u_prev = u;
        StepOutcome {
            input: u,
            status: SolveStatus::NumericalError,
            sqp_iterations: 0,
            solve_time_s: t0.elapsed().as_secs_f64(),
            qp_time_s: 0.0,
            plan,
            violations: Vec::new(),
        }
    }

    fn step_impl(&mut self, req: &PlanRequest<'_>) -> StepOutcome {
        let t0 = Instant::now();
        let x0 = req.x0;
        if !x0.iter().all(|v| v.is_finite()) {
            return self.brake_outcome(&x0, t0);
        }
        let prob = Problem::new(req, self.u_prev, &self.s);
        let n = prob.n;
        let mut it = self.warm_start(&x0);
        // keep the warm start inside the (linear) state bounds: the merit function only
        // measures the nonlinear rows
        for k in 1..=n {
            let x = &mut it.xs[k];
            x[3] = x[3].clamp(prob.vx_lo[k - 1], prob.vx_hi[k - 1]);
            x[6] = x[6].clamp(prob.delta_lo[k - 1], prob.delta_hi[k - 1]);
        }
        let kslots = self.s.max_pedestrians.min(prob.tracks.len());
        let slots = prob.select(&self.s, &it.xs, kslots);
        nudge_warm_start(&self.s, &prob, &slots, &mut it);
        let layout = self.layout_for(&prob, kslots);
        let q = self.linear_cost(&layout, &prob);
        let mut b = Vec::new();
        let mut zq = Vec::new();
        let mut yq = Vec::new();
        let mut y: Vec<f64> = Vec::new();
        let mut have_y = false;
        // the L1 merit's penalty weights, one per dynamics, collision and wall row
        let nw = layout.num_dyn_rows() + layout.n * (layout.k + layout.h);
        let mut wts = vec![1.0; nw];
        let mut qp_time = 0.0;
        let mut iterations = 0u32;
        let mut converged = false;
        let mut failed = false;
        let mut kkt = KktResidual::default();
        let rti = self.s.mode == SolverMode::Rti;
        let max_it = if rti { 1 } else { self.s.max_sqp_iterations };
        if self.qp.as_ref().is_some_and(|qp| qp.layout != layout) {
            self.qp = None;
        }
        let nv = layout.num_vars();
        if self.cost_p.as_ref().is_none_or(|(l, _)| *l != layout) {
            // the cost's Hessian alone (no multipliers yet): the sparsity pattern of every QP
            let raw = self.hessian_blocks(&layout, &prob, &it, &slots, None, None);
            let t = self.block_triplets(&layout, &self.project_blocks(&layout, &raw));
            self.cost_p = Some((layout, Pattern::from_triplets(nv, nv, &t)));
        }
        let Some((_, cost_p)) = self.cost_p.take() else {
            return self.brake_outcome(&x0, t0);
        };
        // multipliers for the first Hessian: the previous step's, shifted by one step
        let (mut ydyn, mut ycoll) = (None::<Vec<f64>>, None::<Vec<f64>>);
        if let Some((pd, pc)) = &self.prev_y {
            if pd.len() == 7 * n {
                let mut v = vec![0.0; 7 * n];
                for k in 0..n {
                    let src = (k + 1).min(n - 1);
                    v[7 * k..7 * k + 7].copy_from_slice(&pd[7 * src..7 * src + 7]);
                }
                ydyn = Some(v);
            }
            let mut c = vec![0.0; n * kslots];
            for k in 1..=n {
                for (j, &t) in slots.iter().enumerate() {
                    let id = prob.tracks[t].index;
                    let kk = (k + 1).min(n);
                    if let Some(&(_, _, yv)) = pc.iter().find(|e| e.0 == id && e.1 == kk) {
                        c[(k - 1) * kslots + j] = yv;
                    }
                }
            }
            ycoll = Some(c);
        }
        let mut pz = vec![0.0; nv];
        let mut hess_p = cost_p.clone();
        let mut i = 0u32;
        let mut trace = Vec::new();
        let mut strict_qp = false;
        let newton = self.s.active_set_newton && !rti;
        let (mut newton_tries, mut newton_rejected, mut newton_steps) = (0u32, 0u32, 0u32);
        let nd_rows = layout.num_dyn_rows();
        // the previous step's multipliers, for a KKT test at the warm start
        let mut y_carried = match &self.prev_full_y {
            Some((pl, ids, py)) if !rti && *pl == layout && py.len() == layout.num_rows() => {
                Some(carry_multipliers(&layout, ids, py, &prob, &slots))
            }
            _ => None,
        };
        loop {
            let lin = self.linearize(&prob, &slots, &it);
            self.assemble(&layout, &prob, &lin, &it, &mut b);
            let z = self.to_z(&layout, &it);
            if let Some(y0) = y_carried.take() {
                // The warm start may already be a KKT point (e.g. a robot parked at its goal):
                // then no QP is solved.
                let mut qp = self.qp.take();
                if let Some(qp_ref) = qp.as_mut() {
                    let r = self.kkt(qp_ref, &cost_p, &q, &b, &z, &y0);
                    if self.kkt_ok(&r) {
                        kkt = r;
                        y = y0;
                        have_y = true;
                        converged = true;
                    }
                }
                self.qp = qp;
                if converged {
                    break;
                }
            }
            if have_y && !rti {
                let mut qp = self.qp.take();
                if let Some(qp_ref) = qp.as_mut() {
                    kkt = self.kkt(qp_ref, &cost_p, &q, &b, &z, &y);
                }
                self.qp = qp;
                if self.kkt_ok(&kkt) {
                    converged = true;
                    break;
                }
            }
            // After a QP, an active-set Newton step may finish the job (a fast local phase):
            // accepted when it decreases the merit function, as a QP step must.
            let attempt = newton
                && have_y
                && i >= 1
                && newton_tries < MAX_NEWTON_TRIES
                && newton_rejected < MAX_NEWTON_REJECTS;
            if !attempt && i >= max_it {
                break;
            }
            // the exact stage blocks at this iterate: the Newton attempt's Hessian, and convexified
            // the next QP's
            let raw = self.hessian_blocks(
                &layout,
                &prob,
                &it,
                &slots,
                ydyn.as_deref(),
                ycoll.as_deref(),
            );
            if attempt {
                newton_tries += 1;
                let cands = self
                    .active_set_newton(&layout, &prob, &it, &slots, &cost_p, &q, &b, &z, &y, &raw);
                let m0 = (!cands.is_empty()).then(|| {
                    self.quad_value(&cost_p, &q, &z, &mut pz)
                        + self.infeasibility(&layout, &prob, &slots, &it, &wts)
                });
                let accepted = m0.and_then(|m0| {
                    cands.into_iter().find_map(|(zn, yn)| {
                        let trial = self.iterate_of(&layout, &zn, &x0);
                        let ft = self.quad_value(&cost_p, &q, &zn, &mut pz);
                        let mt = ft + self.infeasibility(&layout, &prob, &slots, &trial, &wts);
                        (mt <= m0 + 1e-12 * (1.0 + m0.abs()) && all_finite(&trial))
                            .then_some((trial, yn))
                    })
                });
                match accepted {
                    Some((trial, yn)) => {
                        newton_steps += 1;
                        it = trial;
                        y = yn;
                        ydyn = Some(y[..nd_rows].to_vec());
                        ycoll = Some(y[nd_rows..nd_rows + layout.n * layout.k].to_vec());
                        continue;
                    }
                    None => newton_rejected += 1,
                }
            }
            if i >= max_it {
                break;
            }
            i += 1;
            let p_trip = self.block_triplets(&layout, &self.project_blocks(&layout, &raw));
            // The QP is in absolute variables: centre the curvature term at the iterate,
            // q_qp = q - (P_qp - P_cost) z.
            hess_p.set_values(&p_trip);
            hess_p.mul_sym_upper(&z, &mut pz);
            let mut q_qp = q.clone();
            for j in 0..nv {
                q_qp[j] -= pz[j];
            }
            cost_p.mul_sym_upper(&z, &mut pz);
            for j in 0..nv {
                q_qp[j] += pz[j];
            }
            let qp_tol = match (rti, strict_qp) {
                (true, _) => self.s.rti_qp_tol,
                (false, false) => self.s.qp_tol,
                (false, true) => self.s.qp_tol_strict,
            };
            if let Some(qp) = self.qp.as_mut() {
                qp.set_tolerance(qp_tol);
            }
            let tq = Instant::now();
            let outcome = match self.qp.as_mut() {
                Some(qp) => qp.solve(&self.trip, &p_trip, &q_qp, &b, &mut zq, &mut yq),
                None => match QpSolver::new(layout, &self.s, &self.trip, &p_trip, &q_qp, &b) {
                    Ok(mut qp) => {
                        qp.set_tolerance(qp_tol);
                        let o = qp.solve_current(&mut zq, &mut yq);
                        self.qp = Some(qp);
                        o
                    }
                    Err(_) => QpOutcome::Failed(clarabel::solver::SolverStatus::NumericalError),
                },
            };
            qp_time += tq.elapsed().as_secs_f64();
            iterations += 1;
            if outcome != QpOutcome::Solved {
                failed = true;
                break;
            }
            if let Some(qp) = self.qp.as_ref() {
                tighten_slack(&layout, &qp.a, &b, &mut zq);
            }
            if rti {
                it = self.iterate_of(&layout, &zq, &x0);
                let nd = layout.num_dyn_rows();
                ydyn = Some(yq[..nd].to_vec());
                ycoll = Some(yq[nd..nd + layout.n * layout.k].to_vec());
                converged = true;
                break;
            }
            // L1 merit line search.
            let d: Vec<f64> = zq.iter().zip(&z).map(|(a, b)| a - b).collect();
            // one weight per row (the weighted L1 merit of Han and Powell): exact while each
            // exceeds its row's multiplier, and a defect in a row with a small multiplier is not
            // priced at the largest multiplier of the problem
            for (w, yr) in wts.iter_mut().zip(&yq[..nw]) {
                *w = w.max(1.5 * yr.abs() + 1.0);
            }
            let f0 = self.quad_value(&cost_p, &q, &z, &mut pz);
            // pz now holds P z; grad f = P z + q
            let gd: f64 = (0..nv).map(|j| (pz[j] + q[j]) * d[j]).sum();
            let inf0 = self.infeasibility(&layout, &prob, &slots, &it, &wts);
            let m0 = f0 + inf0;
            let dm = gd - inf0;
            let mut alpha = 1.0;
            let mut accepted = None;
            let mut zt = vec![0.0; nv];
            let mut tried_soc = false;
            let mut soc_qp_time = 0.0;
            for _ in 0..12 {
                for j in 0..nv {
                    zt[j] = z[j] + alpha * d[j];
                }
                let trial = self.iterate_of(&layout, &zt, &x0);
                let ft = self.quad_value(&cost_p, &q, &zt, &mut pz);
                let inft = self.infeasibility(&layout, &prob, &slots, &trial, &wts);
                let mt = ft + inft;
                if mt <= m0 + 1e-4 * alpha * dm.min(0.0) || dm >= 0.0 && mt <= m0 {
                    accepted = Some(trial);
                    break;
                }
                if alpha == 1.0 && !tried_soc && self.s.second_order_correction {
                    // Second-order correction (against the Maratos effect): re-solve the QP with
                    // the constraints shifted by their nonlinear error at the full step.
                    tried_soc = true;
                    if let Some(qp) = self.qp.as_mut() {
                        let mut azq = vec![0.0; layout.num_rows()];
                        qp.a.mul(&zq, &mut azq);
                        let mut bsoc = b.clone();
                        let nl = nonlinear_rows(&self.s, &layout, &prob, &slots, &trial);
                        for (r, v) in nl {
                            bsoc[r] = azq[r] - v;
                        }
                        let tq = Instant::now();
                        let mut zs = Vec::new();
                        let mut ys = Vec::new();
                        let o = qp.solve(&self.trip, &p_trip, &q_qp, &bsoc, &mut zs, &mut ys);
                        soc_qp_time += tq.elapsed().as_secs_f64();
                        if o == QpOutcome::Solved {
                            let trial_s = self.iterate_of(&layout, &zs, &x0);
                            let fs = self.quad_value(&cost_p, &q, &zs, &mut pz);
                            let ms =
                                fs + self.infeasibility(&layout, &prob, &slots, &trial_s, &wts);
                            if ms <= m0 + 1e-4 * dm.min(0.0) {
                                accepted = Some(trial_s);
                                yq = ys;
                                break;
                            }
                        }
                    }
                }
                alpha *= 0.5;
            }
            qp_time += soc_qp_time;
            trace.push((kkt, alpha));
            let ls_ok = accepted.is_some();
            // no merit decrease along this QP's step: solve the next QPs of this control step
            // more accurately
            strict_qp |= !ls_ok;
            it = match accepted {
                Some(t) => t,
                None => self.iterate_of(&layout, &zt, &x0),
            };
            // multipliers follow the step; after a failed line search (no progress in z) the QP's
            // multipliers are the best estimate at the unchanged iterate
            if have_y && y.len() == yq.len() && alpha < 1.0 && ls_ok {
                for (a, b) in y.iter_mut().zip(&yq) {
                    *a += alpha * (b - *a);
                }
            } else {
                y.clone_from(&yq);
            }
            have_y = true;
            let nd = layout.num_dyn_rows();
            ydyn = Some(y[..nd].to_vec());
            ycoll = Some(y[nd..nd + layout.n * layout.k].to_vec());
            if !all_finite(&it) {
                failed = true;
                break;
            }
        }

        // Decide what to apply.
        let mut status;
        let xs_plan;
        let us_plan;
        let max_slack = it.slack.iter().fold(0.0f64, |m, v| m.max(*v));
        if failed || !all_finite(&it) {
            match self.shifted_previous(&x0) {
                Some((xs, us)) if xs.iter().all(|x| x.iter().all(|v| v.is_finite())) => {
                    status = SolveStatus::Fallback;
                    xs_plan = xs;
                    us_plan = us;
                }
                _ => {
                    let (xs, us) = self.brake_plan(&x0);
                    status = SolveStatus::NumericalError;
                    xs_plan = xs;
                    us_plan = us;
                }
            }
            it = Iterate {
                xs: xs_plan.clone(),
                us: us_plan.clone(),
                slack: vec![0.0; n],
            };
        } else {
            let us: Vec<Input> = it
                .us
                .iter()
                .map(|u| self.s.bicycle.clamp_input(u))
                .collect();
            let xs = dynamics::rollout(&x0, &us, self.s.dt_s, &self.s.bicycle);
            status = if !converged {
                SolveStatus::IterationLimit
            } else if max_slack > self.s.slack_tol_m {
                SolveStatus::SolvedWithSlack
            } else {
                SolveStatus::Solved
            };
            let needs_fallback = status == SolveStatus::SolvedWithSlack
                || (status == SolveStatus::IterationLimit && !self.feasible(&prob, &xs));
            let fallback = if needs_fallback {
                self.shifted_previous(&x0)
                    .filter(|(pxs, _)| self.feasible(&prob, pxs))
            } else {
                None
            };
            match fallback {
                Some((pxs, pus)) => {
                    status = SolveStatus::Fallback;
                    it = Iterate {
                        xs: pxs.clone(),
                        us: pus.clone(),
                        slack: vec![0.0; n],
                    };
                    xs_plan = pxs;
                    us_plan = pus;
                }
                None => {
                    xs_plan = xs;
                    us_plan = us;
                }
            }
        }
        let (violations, _) = self.violations(&prob, &xs_plan);
        let input = self.s.bicycle.clamp_input(&us_plan[0]);
        let cost = self.cost(&prob, &xs_plan, &us_plan);
        let selected: Vec<usize> = slots.iter().map(|&t| prob.tracks[t].index).collect();
        if let Some(rec) = self.record.as_mut() {
            rec.push(super::export::OcpInstance::new(
                self.step_index,
                &self.s,
                &prob,
                &selected,
                &it,
                cost,
                status,
                iterations,
                &kkt,
            ));
        }
        self.last = Some(SolveReport {
            cost,
            max_slack_m: it.slack.iter().fold(0.0f64, |m, v| m.max(*v)),
            kkt,
            converged,
            selected,
            iterate: it.clone(),
            trace,
            newton_steps,
        });
        self.cost_p = Some((layout, cost_p));
        let ids: Vec<usize> = slots.iter().map(|&t| prob.tracks[t].index).collect();
        self.prev_full_y =
            (have_y && !failed && y.len() == layout.num_rows()).then(|| (layout, ids, y.clone()));
        self.prev_y = match (&ydyn, &ycoll) {
            (Some(d), Some(c)) if !failed => {
                let mut m = Vec::with_capacity(c.len());
                for k in 1..=n {
                    for (j, &t) in slots.iter().enumerate() {
                        m.push((prob.tracks[t].index, k, c[(k - 1) * kslots + j]));
                    }
                }
                Some((d.clone(), m))
            }
            _ => None,
        };
        self.warm = Some((it.xs, it.us));
        self.u_prev = input;
        self.step_index += 1;
        StepOutcome {
            input,
            status,
            sqp_iterations: iterations,
            solve_time_s: t0.elapsed().as_secs_f64(),
            qp_time_s: qp_time,
            plan: xs_plan,
            violations,
        }
    }
}

impl Planner for Mpc {
    fn step(&mut self, req: &PlanRequest<'_>) -> StepOutcome {
        self.step_impl(req)
    }
}
