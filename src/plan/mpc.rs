//! The SQP / RTI nonlinear MPC on clarabel QPs.
//!
//! Each control step: resample the forecast onto the grid ([`Problem`]), shift the previous
//! solution as the warm start, pick the K most relevant pedestrians, then iterate
//! linearise -> QP -> L1-merit line search until the KKT conditions of the NLP hold
//! (stationarity, primal feasibility, complementarity, with the QP's multipliers), or take one
//! full QP step (RTI). The Hessian is the cost's (exact: the cost is quadratic), i.e.
//! Gauss-Newton; constraint curvature is left out (see `book/src/planner.md`).

use std::time::Instant;

use nalgebra::Vector2;

use super::dynamics::{self, InputJacobian, StateJacobian};
use super::problem::Problem;
use super::qp::{Layout, QpOutcome, QpSolver};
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
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("settings", &self.s)
            .finish_non_exhaustive()
    }
}

struct Lin {
    next: Vec<State>,
    ax: Vec<StateJacobian>,
    bu: Vec<InputJacobian>,
    rows: Vec<super::constraints::LinearRow>,
}

fn pos(x: &State) -> Vector2<f64> {
    Vector2::new(x[0], x[1])
}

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

    fn from_z(&self, l: &Layout, z: &[f64], x0: &State) -> Iterate {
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
                        trip.push((row, l.x(k, j), -a[(i, j)]));
                    }
                }
                for j in 0..2 {
                    trip.push((row, l.u(k, j), -bm[(i, j)]));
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

    /// Upper triangle of the cost Hessian `P` (clarabel's `1/2 z'Pz + q'z`).
    fn hessian_triplets(&self, l: &Layout) -> Vec<(usize, usize, f64)> {
        let w = &self.s.weights;
        let n = l.n;
        let mut t = Vec::new();
        for k in 0..n {
            for i in 0..2 {
                let rate_terms = if k + 1 < n { 2.0 } else { 1.0 };
                t.push((
                    l.u(k, i),
                    l.u(k, i),
                    2.0 * w.r[i] + 2.0 * w.s[i] * rate_terms,
                ));
                if k + 1 < n {
                    t.push((l.u(k, i), l.u(k + 1, i), -2.0 * w.s[i]));
                }
            }
            let scale = if k + 1 == n { w.terminal_scale } else { 1.0 };
            for i in 0..7 {
                t.push((l.x(k + 1, i), l.x(k + 1, i), 2.0 * scale * w.q[i]));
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

    /// L1 norm of dynamics defects and constraint violations (with slack) of an iterate.
    fn infeasibility(&self, prob: &Problem, slots: &[usize], it: &Iterate) -> f64 {
        let n = prob.n;
        let mut v = 0.0;
        for k in 0..n {
            let f = dynamics::rk4_step(&it.xs[k], &it.us[k], prob.dt_s, &self.s.bicycle);
            v += (f - it.xs[k + 1]).abs().sum();
        }
        for k in 1..=n {
            let pk = pos(&it.xs[k]);
            let pkm1 = pos(&it.xs[k - 1]);
            for &t in slots {
                let r = prob.collision_row(&self.s, &prob.tracks[t], k, &pk, &pkm1);
                v += (-(r.value + it.slack[k - 1])).max(0.0);
            }
            for w in &prob.walls {
                v += (w.normal.dot(&pk) - w.offset - it.slack[k - 1]).max(0.0);
            }
        }
        v
    }

    fn quad_value(&self, qp: &QpSolver, q: &[f64], z: &[f64], pz: &mut [f64]) -> f64 {
        qp.p.mul_sym_upper(z, pz);
        let mut v = 0.0;
        for i in 0..z.len() {
            v += 0.5 * z[i] * pz[i] + q[i] * z[i];
        }
        v
    }

    fn kkt(&self, qp: &mut QpSolver, q: &[f64], b: &[f64], z: &[f64], y: &[f64]) -> KktResidual {
        let l = qp.layout;
        let nv = l.num_vars();
        qp.a.set_values(&self.trip);
        let mut grad = vec![0.0; nv];
        qp.p.mul_sym_upper(z, &mut grad);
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
        let kslots = self.s.max_pedestrians.min(prob.tracks.len());
        let slots = prob.select(&self.s, &it.xs, kslots);
        let layout = self.layout_for(&prob, kslots);
        let q = self.linear_cost(&layout, &prob);
        let mut b = Vec::new();
        let mut zq = Vec::new();
        let mut yq = Vec::new();
        let mut y: Vec<f64> = Vec::new();
        let mut have_y = false;
        let mut mu = 1.0;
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
        let mut pz = vec![0.0; nv];
        let mut i = 0u32;
        let mut trace = Vec::new();
        loop {
            let lin = self.linearize(&prob, &slots, &it);
            self.assemble(&layout, &prob, &lin, &it, &mut b);
            let z = self.to_z(&layout, &it);
            if have_y && !rti {
                let mut qp = self.qp.take();
                if let Some(qp_ref) = qp.as_mut() {
                    kkt = self.kkt(qp_ref, &q, &b, &z, &y);
                }
                self.qp = qp;
                if self.kkt_ok(&kkt) {
                    converged = true;
                    break;
                }
            }
            if i >= max_it {
                break;
            }
            i += 1;
            let tq = Instant::now();
            let outcome = match self.qp.as_mut() {
                Some(qp) => qp.solve(&self.trip, &q, &b, &mut zq, &mut yq),
                None => {
                    let p_trip = self.hessian_triplets(&layout);
                    match QpSolver::new(layout, &self.s, &self.trip, &p_trip, &q, &b) {
                        Ok(mut qp) => {
                            let o = qp.solve_current(&mut zq, &mut yq);
                            self.qp = Some(qp);
                            o
                        }
                        Err(_) => QpOutcome::Failed(clarabel::solver::SolverStatus::NumericalError),
                    }
                }
            };
            qp_time += tq.elapsed().as_secs_f64();
            iterations += 1;
            if outcome != QpOutcome::Solved {
                failed = true;
                break;
            }
            if rti {
                it = self.from_z(&layout, &zq, &x0);
                converged = true;
                break;
            }
            // L1 merit line search.
            let d: Vec<f64> = zq.iter().zip(&z).map(|(a, b)| a - b).collect();
            let ymax = yq[..layout.num_dyn_rows() + layout.n * (layout.k + layout.h)]
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            mu = f64::max(mu, 1.5 * ymax + 1.0);
            let Some(qp) = self.qp.as_ref() else {
                failed = true;
                break;
            };
            let f0 = self.quad_value(qp, &q, &z, &mut pz);
            // pz now holds P z; grad f = P z + q
            let gd: f64 = (0..nv).map(|j| (pz[j] + q[j]) * d[j]).sum();
            let inf0 = self.infeasibility(&prob, &slots, &it);
            let m0 = f0 + mu * inf0;
            let dm = gd - mu * inf0;
            let mut alpha = 1.0;
            let mut accepted = None;
            let mut zt = vec![0.0; nv];
            for _ in 0..12 {
                for j in 0..nv {
                    zt[j] = z[j] + alpha * d[j];
                }
                let trial = self.from_z(&layout, &zt, &x0);
                let ft = self.quad_value(qp, &q, &zt, &mut pz);
                let mt = ft + mu * self.infeasibility(&prob, &slots, &trial);
                if mt <= m0 + 1e-4 * alpha * dm.min(0.0) || dm >= 0.0 && mt <= m0 {
                    accepted = Some(trial);
                    break;
                }
                alpha *= 0.5;
            }
            trace.push((kkt, alpha));
            it = match accepted {
                Some(t) => t,
                None => self.from_z(&layout, &zt, &x0),
            };
            y.clone_from(&yq);
            have_y = true;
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
            let mut used_fallback = false;
            if needs_fallback {
                if let Some((pxs, pus)) = self.shifted_previous(&x0) {
                    if self.feasible(&prob, &pxs) {
                        status = SolveStatus::Fallback;
                        it = Iterate {
                            xs: pxs.clone(),
                            us: pus.clone(),
                            slack: vec![0.0; n],
                        };
                        xs_plan = pxs;
                        us_plan = pus;
                        used_fallback = true;
                    } else {
                        xs_plan = xs;
                        us_plan = us;
                    }
                } else {
                    xs_plan = xs;
                    us_plan = us;
                }
            } else {
                xs_plan = xs;
                us_plan = us;
            }
            let _ = used_fallback;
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
        });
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
