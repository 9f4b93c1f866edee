//! One control step: its state ([`StepState`]) and the SQP / RTI loop over it.
//!
//! A step starts from the warm start and the previous step's multipliers, then repeats:
//! the KKT test at the iterate (stop when it passes), an active-set Newton attempt (kept
//! when it decreases the merit), a QP step with a line search (or, in RTI, the full QP step
//! and stop). What the step leaves for the next one is in [`super::Memory`].

use std::time::Instant;

use nalgebra::Vector2;

use super::super::dynamics::StateJacobian;
use super::super::problem::Problem;
use super::super::qp::{Layout, Pattern, QpOutcome, QpSolver};
use super::super::settings::MpcSettings;
use super::super::{PlanRequest, State};
use super::assemble::{self, Rows};
use super::hessian::{self, RawBlock};
use super::iterate::{CurvatureMultipliers, Iterate, KktResidual};
use super::merit::{self, Merit};
use super::newton::{self, MAX_NEWTON_REJECTS, MAX_NEWTON_TRIES, NewtonInput};
use super::rti::Parametric;
use super::{Memory, Patterns, fallback, kkt, warm};
use crate::scenario::{ConstraintSpec, SolverMode};

/// Line searches that may fail in a row (each from the same iterate, the second with the
/// strict QP tolerance and the new multipliers' Hessian) before a control step stops its QPs.
const MAX_FAILED_SEARCHES: u32 = 2;
/// Stationarity above which a converged point gets one polishing Newton step
/// ([`StepState::polish`]). Measured on the OCP exports of `corridor_following` run 4
/// (`tools/reference/resolve.py`): without it IPOPT kept in our solution's basin found a lower
/// objective by more than 1e-6 relative in 3 of 28 converged steps (at most 3.2e-6), with it in
/// none; `bench planner`'s QP counts are unchanged.
const POLISH_STATIONARITY: f64 = 1e-6;

/// Everything one control step works on. Built by [`StepState::new`], advanced by
/// [`StepState::solve`], consumed by the step's report.
pub(super) struct StepState {
    /// The step's OCP, resampled onto the planner's grid.
    pub prob: Problem,
    /// Indices into `prob.tracks` of the pedestrians in the QP, in slot order.
    pub slots: Vec<usize>,
    pub layout: Layout,
    /// One QP and stop (real-time iteration) instead of a converged SQP.
    pub rti: bool,
    /// QPs allowed in this step.
    pub max_qps: u32,
    /// Whether active-set Newton steps are tried.
    pub newton: bool,
    /// The QP's linear cost (slack penalty included) and the cost's Hessian (upper triangle).
    pub q: Vec<f64>,
    pub cost_p: Pattern,
    /// The QP Hessian's values of the current iteration (same pattern as `cost_p`).
    pub hess_p: Pattern,
    /// The constraint rows linearised at `it`, and `it` as the QP's variable vector.
    pub rows: Rows,
    pub z: Vec<f64>,
    /// The iterate the solve started from, and the current one.
    pub start: Iterate,
    pub it: Iterate,
    /// The multipliers of all rows at `it` (none before the first QP).
    pub y: Option<Vec<f64>>,
    /// The previous step's multipliers carried onto this step's rows, for a KKT test at the
    /// warm start (taken by the first test).
    pub carried_y: Option<Vec<f64>>,
    /// The multipliers that weight the constraint curvature of the next Hessian.
    pub curvature: CurvatureMultipliers,
    /// The L1 merit's penalty weights, one per dynamics, collision and wall row.
    pub merit_weights: Vec<f64>,
    /// The last KKT residual computed.
    pub kkt: KktResidual,
    /// The least divisor of the stationarity and complementarity residuals
    /// ([`kkt::residual`]): 1 for the NLP, the slack penalty for the phase-1 problem.
    pub kkt_floor: f64,
    pub converged: bool,
    /// A QP failed or the iterate stopped being finite.
    pub failed: bool,
    /// Solve the remaining QPs to `qp_tol_strict` (set after a failed line search).
    pub strict_qp: bool,
    /// Line searches failed in a row (each leaves the iterate where it is).
    pub failed_searches: u32,
    /// The last QP ended with clarabel's reduced accuracy only ([`QpOutcome::AlmostSolved`]).
    pub qp_almost_solved: bool,
    /// QPs solved (the SQP iterations), and the time spent inside clarabel (s).
    pub qps: u32,
    pub qp_time_s: f64,
    /// Active-set Newton attempts, rejected attempts and accepted steps.
    pub newton_tries: u32,
    pub newton_rejected: u32,
    pub newton_steps: u32,
    /// Per QP: the KKT residual before it and the accepted step length.
    pub trace: Vec<(KktResidual, f64)>,
    /// How the rows of the first horizon step depend on `x_0` (for [`StepState::inject_state`]).
    pub first: FirstStage,
    /// The phase-1 solve from the final plan converged with slack ([`super::phase1`]).
    pub locally_infeasible: bool,
    /// [`crate::plan::classify::proved_infeasible`] of `prob`, once it has been run (by the
    /// phase-1 decision), so that the step's classification does not run it again.
    pub proved_infeasible: Option<bool>,
    /// The collision rows' slack penalty of the solve this state holds: the settings', or
    /// the raised one of a feasibility restoration (`phase1::restoration_settings`).
    pub slack_penalty: f64,
}

/// The `x_0` Jacobians of the rows that see the current state: the first dynamics rows
/// (`d x_1 / d x_0` of the RK4 step) and, for the CBF, the first collision rows (`h_0`'s
/// gradient in `p_0`, one per QP slot). Taken at the linearisation.
#[derive(Debug, Clone, Default)]
pub(super) struct FirstStage {
    pub ax: StateJacobian,
    pub grad_prev: Vec<Vector2<f64>>,
}

impl FirstStage {
    fn of(l: &Layout, lin: &assemble::Lin) -> FirstStage {
        FirstStage {
            ax: lin.ax[0],
            grad_prev: lin.rows[..l.k].iter().map(|r| r.grad_prev).collect(),
        }
    }
}

/// The QP of an RTI step once prepared: its Hessian (triplets) and linear cost, and (the first
/// preparation of a step) its solution at the predicted state factorised on its active set.
pub(super) struct PreparedQp {
    p_trip: Vec<(usize, usize, f64)>,
    q_qp: Vec<f64>,
    parametric: Option<Parametric>,
}

impl StepState {
    /// The step's problem, warm start, pedestrian selection, cost and first linearisation.
    /// Drops `qp` when its layout differs; uses `patterns` when they match the layout.
    pub fn new(
        s: &MpcSettings,
        req: &PlanRequest<'_>,
        memory: &Memory,
        patterns: Option<Patterns>,
        qp: &mut Option<QpSolver>,
        guess: Option<Iterate>,
    ) -> StepState {
        let prob = Problem::new(req, memory.u_prev, s);
        let warm_started = guess.is_none();
        let (it, slots, layout) = initial_iterate(s, &prob, memory, guess, &req.x0);
        if qp.as_ref().is_some_and(|qp| qp.layout != layout) {
            *qp = None;
        }
        let rti = s.mode == SolverMode::Rti;
        let curvature = match &memory.multipliers.curvature {
            Some((pd, pc)) if warm_started => {
                warm::shifted_curvature(prob.n, pd, pc, &prob, &slots)
            }
            _ => CurvatureMultipliers::default(),
        };
        let carried_y = match &memory.multipliers.full {
            Some((pl, ids, py))
                if warm_started && !rti && *pl == layout && py.len() == layout.num_rows() =>
            {
                Some(warm::carry_multipliers(&layout, ids, py, &prob, &slots))
            }
            _ => None,
        };
        let lin = assemble::linearize(s, &prob, &slots, &it);
        let (cost_p, rows) = initial_rows(s, &layout, &prob, &slots, &it, &lin, patterns);
        let first = FirstStage::of(&layout, &lin);
        StepState {
            q: assemble::linear_cost(s, &layout, &prob),
            hess_p: cost_p.clone(),
            cost_p,
            z: it.to_z(&layout),
            rows,
            merit_weights: vec![1.0; layout.num_dyn_rows() + layout.n * (layout.k + layout.h)],
            max_qps: if rti {
                s.rti_max_qps
            } else {
                s.max_sqp_iterations
            },
            newton: s.active_set_newton && !rti,
            prob,
            slots,
            layout,
            rti,
            start: it.clone(),
            it,
            y: None,
            carried_y,
            curvature,
            kkt: KktResidual::default(),
            kkt_floor: 1.0,
            converged: false,
            failed: false,
            strict_qp: false,
            failed_searches: 0,
            qp_almost_solved: false,
            qps: 0,
            qp_time_s: 0.0,
            newton_tries: 0,
            newton_rejected: 0,
            newton_steps: 0,
            trace: Vec::new(),
            first,
            locally_infeasible: false,
            proved_infeasible: None,
            slack_penalty: s.slack_penalty,
        }
    }

    /// The converged SQP: iterate until the KKT test passes, the QP budget is spent, or a QP
    /// fails. (RTI steps run [`StepState::prepare_rti`] and [`StepState::feedback_rti`].)
    pub fn solve(&mut self, s: &MpcSettings, qp: &mut Option<QpSolver>) {
        debug_assert!(
            !self.rti,
            "an RTI step is prepared and fed back, not solved"
        );
        loop {
            if self.stop_test(s) {
                self.polish(s);
                self.converged = true;
                return;
            }
            let attempt = self.newton_allowed();
            if !attempt && self.qps >= self.max_qps {
                return;
            }
            // the exact stage blocks at this iterate: the Newton attempt's Hessian, and
            // convexified the next QP's
            let raw = self.exact_blocks(s);
            if attempt && self.newton_step(s, &raw) {
                self.relinearise(s);
                continue;
            }
            if self.qps >= self.max_qps || !self.qp_step(s, qp, &raw) {
                return;
            }
            self.relinearise(s);
        }
    }

    /// At a point the KKT test accepts with stationarity above [`POLISH_STATIONARITY`], one
    /// more active-set Newton step (when the Newton phase is on): kept only when the KKT test
    /// still passes there with lower stationarity, else the accepted point stands. The
    /// stationarity tolerance (1e-3) lets converged plans stop up to 3e-6 above the optimum of
    /// their basin; the Newton step, quadratically convergent there, closes that gap.
    fn polish(&mut self, s: &MpcSettings) {
        if !self.newton
            || self.rti
            || self.kkt.stationarity <= POLISH_STATIONARITY
            || self.y.is_none()
            || self.newton_tries >= MAX_NEWTON_TRIES
        {
            return;
        }
        let saved = (
            self.it.clone(),
            self.y.clone(),
            self.curvature.clone(),
            self.kkt,
        );
        let raw = self.exact_blocks(s);
        if !self.newton_step(s, &raw) {
            return;
        }
        self.relinearise(s);
        if self.stop_test(s) && self.kkt.stationarity < saved.3.stationarity {
            return;
        }
        self.newton_steps -= 1;
        (self.it, self.y, self.curvature, self.kkt) = saved;
        self.relinearise(s);
    }

    /// The Lagrangian's exact stage blocks at the iterate, with the current curvature
    /// multipliers.
    fn exact_blocks(&self, s: &MpcSettings) -> Vec<RawBlock> {
        hessian::hessian_blocks(
            s,
            &self.layout,
            &self.prob,
            &self.it,
            &self.slots,
            &self.curvature,
        )
    }

    /// RTI preparation: the QP's Hessian and linear cost at the iterate (everything but the
    /// current state, which enters in [`StepState::feedback_rti`]), and the QP solved at the
    /// predicted state with its KKT matrix factorised on the active rows ([`rti`]), so that
    /// the feedback is one solve with that factorisation.
    pub fn prepare_rti(&mut self, s: &MpcSettings, qp: &mut Option<QpSolver>) -> PreparedQp {
        let mut prepared = self.prepare_rti_qp(s);
        if let Some((z, y)) = self.solve_qp(s, qp, &prepared.p_trip, &prepared.q_qp) {
            prepared.parametric = Parametric::prepare(
                &self.layout,
                &prepared.p_trip,
                &prepared.q_qp,
                &self.rows,
                (&z, &y),
                s.kkt_primal_tol,
            );
        }
        prepared
    }

    /// The QP's Hessian and linear cost at the iterate (no solve).
    fn prepare_rti_qp(&mut self, s: &MpcSettings) -> PreparedQp {
        let raw = self.exact_blocks(s);
        let p_trip = hessian::qp_hessian(s, &self.layout, &raw);
        let q_qp = self.centred_cost(&p_trip);
        PreparedQp {
            p_trip,
            q_qp,
            parametric: None,
        }
    }

    /// RTI feedback: the measured state `x0` into the prepared QP, its solution (the prepared
    /// active set's when still right, else a full QP solve) and full step; then, while the
    /// plan puts the disc into a wall and `rti_max_qps` allows, another QP at the new iterate.
    pub fn feedback_rti(
        &mut self,
        s: &MpcSettings,
        qp: &mut Option<QpSolver>,
        prepared: PreparedQp,
        x0: &State,
    ) {
        self.inject_state(x0);
        let mut prepared = prepared;
        let parametric = prepared
            .parametric
            .as_mut()
            .and_then(|p| p.feedback(&self.layout, &prepared.q_qp, &self.rows));
        let mut more = match parametric {
            Some((mut z, y)) => {
                assemble::tighten_slack(&self.layout, &self.rows, &mut z);
                self.qp_almost_solved = false;
                self.take_rti(s, &z, &y)
            }
            None => self.rti_qp_step(s, qp, &prepared),
        };
        while more {
            self.relinearise(s);
            prepared = self.prepare_rti_qp(s);
            more = self.rti_qp_step(s, qp, &prepared);
        }
    }

    /// Put the measured state `x0` into rows linearised at the predicted `prob.x0`, as the QP
    /// of a lifted `x_0` fixed to `x0` would have them: the right-hand sides of the first
    /// dynamics rows move by `A_0 (x0 - x0_pred)`, the CBF's first collision rows by
    /// `grad h_0 . (p0 - p0_pred)`; then `x0` becomes the iterate's first state. The rest of the
    /// preparation (the warm start, the pedestrians chosen, the bounds' relaxation, the
    /// Hessian) stays that of the prediction, as in real-time iteration.
    fn inject_state(&mut self, x0: &State) {
        let dx = x0 - self.prob.x0;
        if dx.iter().all(|v| *v == 0.0) {
            return;
        }
        let adx = self.first.ax * dx;
        for i in 0..7 {
            self.rows.b[i] += adx[i];
        }
        if self.layout.cbf {
            let dp = Vector2::new(dx[0], dx[1]);
            for (j, g) in self.first.grad_prev.iter().enumerate() {
                self.rows.b[self.layout.coll_row(1, j)] += g.dot(&dp);
            }
        }
        self.prob.x0 = *x0;
        self.it.xs[0] = *x0;
        self.start.xs[0] = *x0;
    }

    /// One RTI QP: solve the prepared QP and take its full step. Returns whether another one
    /// is wanted: only while the plan it gives puts the disc into a wall and QPs are left.
    fn rti_qp_step(
        &mut self,
        s: &MpcSettings,
        qp: &mut Option<QpSolver>,
        prepared: &PreparedQp,
    ) -> bool {
        let Some((zq, yq)) = self.solve_qp(s, qp, &prepared.p_trip, &prepared.q_qp) else {
            self.failed = true;
            return false;
        };
        self.take_rti(s, &zq, &yq)
    }

    /// Take an RTI QP's solution `(zq, yq)` as the iterate (its full step). Returns whether
    /// another QP is wanted: only while the plan puts the disc into a wall and QPs are left.
    fn take_rti(&mut self, s: &MpcSettings, zq: &[f64], yq: &[f64]) -> bool {
        self.it = Iterate::from_z(&self.layout, zq, &self.prob.x0);
        self.curvature = CurvatureMultipliers::of_qp(&self.layout, yq);
        // a QP solved to reduced accuracy only is not a solved step
        self.converged = !self.qp_almost_solved;
        self.qps < self.max_qps
            && self.layout.has_walls()
            && fallback::rollout_wall_violation(s, &self.prob, &self.it) > s.violation_tol_m
    }

    /// Linearise and assemble the constraint rows at the current iterate.
    fn relinearise(&mut self, s: &MpcSettings) {
        let lin = assemble::linearize(s, &self.prob, &self.slots, &self.it);
        self.first = FirstStage::of(&self.layout, &lin);
        assemble::assemble(
            s,
            &self.layout,
            &self.prob,
            &lin,
            &self.it,
            &mut self.rows.trip,
            &mut self.rows.b,
        );
        self.rows.a.set_values(&self.rows.trip);
        self.z = self.it.to_z(&self.layout);
    }

    /// The KKT test: first with the carried multipliers (the warm start may already be a KKT
    /// point, e.g. a robot parked at its goal: then no QP is solved), then, in SQP mode, with
    /// the last multipliers.
    fn stop_test(&mut self, s: &MpcSettings) -> bool {
        if let Some(y0) = self.carried_y.take() {
            let r = kkt::residual(
                &self.layout,
                &self.cost_p,
                &self.q,
                &self.rows,
                &self.z,
                &y0,
                self.kkt_floor,
            );
            if kkt::accepts(s, &r) {
                self.kkt = r;
                self.y = Some(y0);
                return true;
            }
        }
        match (&self.y, self.rti) {
            (Some(y), false) => {
                self.kkt = kkt::residual(
                    &self.layout,
                    &self.cost_p,
                    &self.q,
                    &self.rows,
                    &self.z,
                    y,
                    self.kkt_floor,
                );
                // only complementarity left: the QP's interior-point products (of the order
                // of its gap) are what remains, so solve the next QPs to `qp_tol_strict`
                self.strict_qp |= kkt::only_complementarity_fails(s, &self.kkt);
                kkt::accepts(s, &self.kkt)
            }
            _ => false,
        }
    }

    /// After a QP, an active-set Newton step may finish the job (a fast local phase).
    fn newton_allowed(&self) -> bool {
        self.newton
            && self.y.is_some()
            && self.qps >= 1
            && self.newton_tries < MAX_NEWTON_TRIES
            && self.newton_rejected < MAX_NEWTON_REJECTS
    }

    pub(super) fn merit<'a>(&'a self, s: &'a MpcSettings) -> Merit<'a> {
        Merit {
            s,
            l: &self.layout,
            prob: &self.prob,
            slots: &self.slots,
            cost_p: &self.cost_p,
            q: &self.q,
        }
    }

    /// An active-set Newton attempt ([`newton::candidates`]); its first candidate that does not
    /// increase the merit becomes the iterate. Returns whether one was accepted.
    fn newton_step(&mut self, s: &MpcSettings, raw: &[RawBlock]) -> bool {
        self.newton_tries += 1;
        let Some(y) = self.y.as_deref() else {
            return false;
        };
        let cands = newton::candidates(&NewtonInput {
            s,
            l: &self.layout,
            prob: &self.prob,
            it: &self.it,
            slots: &self.slots,
            cost_p: &self.cost_p,
            q: &self.q,
            rows: &self.rows,
            z: &self.z,
            y,
            raw,
        });
        let accepted = {
            let m = self.merit(s);
            let w = &self.merit_weights;
            let base = (!cands.is_empty()).then(|| m.base(&self.z, &self.it, w));
            base.and_then(|base| {
                cands.into_iter().find_map(|(zn, yn)| {
                    let trial = Iterate::from_z(&self.layout, &zn, &self.prob.x0);
                    m.accepts_newton(&base, &self.z, &zn, &trial, w)
                        .then_some((trial, yn))
                })
            })
        };
        match accepted {
            Some((trial, yn)) => {
                self.newton_steps += 1;
                self.it = trial;
                self.curvature = CurvatureMultipliers::of_qp(&self.layout, &yn);
                self.y = Some(yn);
                true
            }
            None => {
                self.newton_rejected += 1;
                false
            }
        }
    }

    /// The QP's linear cost centred at the iterate: the QP is in absolute variables, so
    /// `q_qp = q - (P_qp - P_cost) z`. Sets `hess_p` to `p_trip`.
    fn centred_cost(&mut self, p_trip: &[(usize, usize, f64)]) -> Vec<f64> {
        let nv = self.layout.num_vars();
        let mut pz = vec![0.0; nv];
        self.hess_p.set_values(p_trip);
        self.hess_p.mul_sym_upper(&self.z, &mut pz);
        let mut q_qp = self.q.clone();
        for j in 0..nv {
            q_qp[j] -= pz[j];
        }
        self.cost_p.mul_sym_upper(&self.z, &mut pz);
        for j in 0..nv {
            q_qp[j] += pz[j];
        }
        q_qp
    }

    /// Solve the QP (building the solver on first use) to the tolerance the step is at;
    /// `(z, y)` with the slack tightened, none when it failed. A solution to clarabel's
    /// reduced accuracy only is returned too (a direction the line search judges) and
    /// recorded in `qp_almost_solved`.
    fn solve_qp(
        &mut self,
        s: &MpcSettings,
        qp: &mut Option<QpSolver>,
        p_trip: &[(usize, usize, f64)],
        q_qp: &[f64],
    ) -> Option<(Vec<f64>, Vec<f64>)> {
        let (tol, gap_rel) = match (self.rti, self.strict_qp) {
            (true, _) => (s.rti_qp_tol, s.rti_qp_tol),
            (false, false) => (s.qp_tol, s.qp_tol),
            (false, true) => (s.qp_tol_strict, s.qp_gap_rel_strict),
        };
        if let Some(qp) = qp.as_mut() {
            qp.set_tolerances(tol, gap_rel);
        }
        let (mut zq, mut yq) = (Vec::new(), Vec::new());
        let (trip, b) = (&self.rows.trip, &self.rows.b);
        let tq = Instant::now();
        let outcome = match qp.as_mut() {
            Some(qp) => qp.solve(trip, p_trip, q_qp, b, &mut zq, &mut yq),
            None => match QpSolver::new(self.layout, s, trip, p_trip, q_qp, b) {
                Ok(mut fresh) => {
                    fresh.set_tolerances(tol, gap_rel);
                    let o = fresh.solve_current(&mut zq, &mut yq);
                    *qp = Some(fresh);
                    o
                }
                Err(_) => QpOutcome::Failed(clarabel::solver::SolverStatus::NumericalError),
            },
        };
        self.qp_time_s += tq.elapsed().as_secs_f64();
        self.qps += 1;
        self.qp_almost_solved = outcome == QpOutcome::AlmostSolved;
        if !matches!(outcome, QpOutcome::Solved | QpOutcome::AlmostSolved) {
            return None;
        }
        assemble::tighten_slack(&self.layout, &self.rows, &mut zq);
        Some((zq, yq))
    }

    /// One SQP step: solve the QP, then search along its step on the merit. Returns whether
    /// the loop goes on.
    fn qp_step(&mut self, s: &MpcSettings, qp: &mut Option<QpSolver>, raw: &[RawBlock]) -> bool {
        let p_trip = hessian::qp_hessian(s, &self.layout, raw);
        let q_qp = self.centred_cost(&p_trip);
        let Some((zq, yq)) = self.solve_qp(s, qp, &p_trip, &q_qp) else {
            self.failed = true;
            return false;
        };
        merit::raise_weights(&mut self.merit_weights, &yq);
        let mut soc_time_s = 0.0;
        let search = {
            let trip = &self.rows.trip;
            let mut soc = |bsoc: &[f64]| -> Option<(Vec<f64>, Vec<f64>)> {
                let qp = qp.as_mut()?;
                let (mut zs, mut ys) = (Vec::new(), Vec::new());
                let tq = Instant::now();
                let o = qp.solve(trip, &p_trip, &q_qp, bsoc, &mut zs, &mut ys);
                soc_time_s += tq.elapsed().as_secs_f64();
                matches!(o, QpOutcome::Solved | QpOutcome::AlmostSolved).then_some((zs, ys))
            };
            let soc_ref: Option<merit::SocSolve<'_>> = if s.second_order_correction {
                Some(&mut soc)
            } else {
                None
            };
            let m = self.merit(s);
            merit::line_search(
                &m,
                &self.it,
                &self.z,
                &zq,
                &self.rows,
                &self.merit_weights,
                soc_ref,
            )
        };
        self.qp_time_s += soc_time_s;
        self.trace.push((self.kkt, search.alpha));
        self.accept(search, yq)
    }

    /// Take a line search's result: the accepted iterate (after a failed search, the iterate
    /// stays where it is) and the multipliers following the step. Returns whether the loop
    /// goes on: not after [`MAX_FAILED_SEARCHES`] failed searches in a row.
    pub(super) fn accept(&mut self, search: merit::Search, yq: Vec<f64>) -> bool {
        let ls_ok = search.accepted.is_some();
        // no merit decrease along this QP's step: solve the next QPs of this control step
        // more accurately (their Hessian also carries the new multipliers)
        self.strict_qp |= !ls_ok;
        self.failed_searches = if ls_ok { 0 } else { self.failed_searches + 1 };
        let yq = search.soc_multipliers.unwrap_or(yq);
        let alpha = search.alpha;
        // before, a failed search took its last (rejected, uphill) trial point
        if let Some(t) = search.accepted {
            self.it = t;
        }
        // multipliers follow the step; after a failed line search (no progress in z) the QP's
        // multipliers are the best estimate at the unchanged iterate
        let y = match self.y.take() {
            Some(mut y) if y.len() == yq.len() && alpha < 1.0 && ls_ok => {
                for (a, b) in y.iter_mut().zip(&yq) {
                    *a += alpha * (b - *a);
                }
                y
            }
            _ => yq,
        };
        self.curvature = CurvatureMultipliers::of_qp(&self.layout, &y);
        self.y = Some(y);
        if !self.it.all_finite() {
            self.failed = true;
            return false;
        }
        self.failed_searches < MAX_FAILED_SEARCHES
    }
}

/// The cost's Hessian alone (no multipliers): the sparsity pattern of every QP's `P`.
/// The step's first iterate (the guess, or the warm start nudged off saddles), clamped to
/// the bounds; the pedestrians chosen for the QP's slots along it; and the QP's layout.
fn initial_iterate(
    s: &MpcSettings,
    prob: &Problem,
    memory: &Memory,
    guess: Option<Iterate>,
    x0: &State,
) -> (Iterate, Vec<usize>, Layout) {
    let warm_started = guess.is_none();
    let mut it = match guess {
        Some(g) => g,
        None => {
            let mut it = warm::warm_start(s, memory.warm.as_ref(), x0);
            warm::uncross(s, prob, &mut it);
            it
        }
    };
    warm::clamp_to_bounds(prob, &mut it);
    let kslots = s.max_pedestrians.min(prob.tracks.len());
    let slots = prob.select(s, &it.xs, kslots);
    if warm_started {
        let margin = if s.mode == SolverMode::Rti {
            warm::RTI_NUDGE_MARGIN_M
        } else {
            0.0
        };
        warm::nudge(s, prob, &slots, margin, &mut it);
    }
    let layout = Layout {
        n: prob.n,
        k: kslots,
        h: prob.num_walls(),
        cbf: matches!(s.constraint, ConstraintSpec::Cbf { .. }),
    };
    (it, slots, layout)
}

/// The cost's Hessian pattern and the constraint rows linearised at `it` (the patterns of the
/// last step reused when its layout is the same).
fn initial_rows(
    s: &MpcSettings,
    layout: &Layout,
    prob: &Problem,
    slots: &[usize],
    it: &Iterate,
    lin: &assemble::Lin,
    patterns: Option<Patterns>,
) -> (Pattern, Rows) {
    let (mut trip, mut b) = (Vec::new(), Vec::new());
    assemble::assemble(s, layout, prob, lin, it, &mut trip, &mut b);
    let (cost_p, a) = match patterns {
        Some(p) if p.layout == *layout => (p.cost, p.rows),
        _ => (
            cost_pattern(s, layout, prob, it, slots),
            Pattern::from_triplets(layout.num_rows(), layout.num_vars(), &trip),
        ),
    };
    let mut rows = Rows { trip, b, a };
    rows.a.set_values(&rows.trip);
    (cost_p, rows)
}

fn cost_pattern(
    s: &MpcSettings,
    l: &Layout,
    prob: &Problem,
    it: &Iterate,
    slots: &[usize],
) -> Pattern {
    let raw = hessian::hessian_blocks(s, l, prob, it, slots, &CurvatureMultipliers::default());
    let t = hessian::qp_hessian(s, l, &raw);
    Pattern::from_triplets(l.num_vars(), l.num_vars(), &t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::bench::canonical_scene;

    /// The rows' residuals `A z - b` at the step's own iterate.
    fn residual(st: &StepState) -> Vec<f64> {
        let az = st.rows.a_times(&st.z);
        az.iter().zip(&st.rows.b).map(|(a, b)| a - b).collect()
    }

    fn max_diff(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    /// An RTI step of the canonical scene with 6 pedestrians (CBF rows) at t = 4 s: settings,
    /// forecast, radii and the robot's state.
    struct RtiScene {
        s: MpcSettings,
        forecast: crate::predict::Forecast,
        radii: Vec<f64>,
        x0: State,
    }

    impl RtiScene {
        fn new() -> RtiScene {
            let s = MpcSettings {
                mode: SolverMode::Rti,
                ..MpcSettings::default()
            };
            let scene = canonical_scene(6, 1);
            let forecast = scene.forecast(4.0, s.horizon_steps, s.dt_s);
            let radii = vec![0.3; scene.pedestrians.len()];
            let mut x0 = State::zeros();
            (x0[0], x0[1], x0[2], x0[3], x0[6]) = (4.0, 0.1, 0.05, 0.9, 0.02);
            RtiScene {
                s,
                forecast,
                radii,
                x0,
            }
        }

        fn request(&self) -> PlanRequest<'_> {
            PlanRequest {
                x0: self.x0,
                goal: Vector2::new(24.0, 0.0),
                forecast: &self.forecast,
                pedestrian_radius_m: &self.radii,
                half_planes: &[],
                wall_segments: &[],
            }
        }
    }

    /// RTI's feedback puts the measured state into rows linearised at a predicted one as a
    /// lifted `x_0` would: at the iterate, every row agrees with the rows linearised at the
    /// measured state to second order in the prediction error (halving the error quarters
    /// the difference), while without the correction it is first order.
    #[test]
    fn injected_state_matches_a_linearisation_at_it_to_second_order() {
        let fx = RtiScene::new();
        let (s, x0) = (&fx.s, fx.x0);
        let req = fx.request();
        let memory = Memory::new();
        let gap = |eps: f64| {
            let mut err = State::zeros();
            (err[0], err[1], err[2], err[3]) = (eps, -0.7 * eps, 0.5 * eps, 2.0 * eps);
            let at_prediction = PlanRequest {
                x0: x0 + err,
                ..req
            };
            let new = || StepState::new(s, &at_prediction, &memory, None, &mut None, None);
            let (mut injected, plain, mut reference) = (new(), new(), new());
            assert!(injected.layout.k > 0 && injected.layout.cbf);
            injected.inject_state(&x0);
            reference.prob.x0 = x0;
            reference.it.xs[0] = x0;
            reference.relinearise(s);
            let r = residual(&reference);
            (
                max_diff(&residual(&injected), &r),
                max_diff(&residual(&plain), &r),
            )
        };
        let (with_1, without_1) = gap(2e-3);
        let (with_2, without_2) = gap(1e-3);
        assert!(with_1 < 0.05 * without_1, "{with_1} {without_1}");
        assert!(with_1 / with_2 > 3.0, "second order: {with_1} / {with_2}");
        assert!(
            (1.5..2.5).contains(&(without_1 / without_2)),
            "first order without: {without_1} / {without_2}"
        );
    }

    /// `0.5 z' P z + q' z` of a prepared QP (`P` as upper-triangle triplets).
    fn qp_objective(prepared: &PreparedQp, z: &[f64]) -> f64 {
        let quad: f64 = prepared
            .p_trip
            .iter()
            .map(|&(r, c, v)| if r == c { 0.5 } else { 1.0 } * v * z[r] * z[c])
            .sum();
        quad + z
            .iter()
            .zip(&prepared.q_qp)
            .map(|(a, b)| a * b)
            .sum::<f64>()
    }

    /// The parametric feedback against clarabel on the same QP: an RTI step of the canonical
    /// scene (6 pedestrians, CBF rows) prepared at a predicted state, the measured state
    /// injected, then the QP solved both ways. Wherever the prepared active set holds, the two
    /// are the same optimum to clarabel's tolerance (the QP is strictly convex); the set holds
    /// for the prediction itself and a 1 mm error, and larger ones (1 cm, 30 cm) must not be
    /// answered wrongly (either refused, as both are here, or again the same optimum).
    #[test]
    fn the_parametric_feedback_is_clarabels_solution_of_the_same_qp() {
        let fx = RtiScene::new();
        let (s, x0) = (&fx.s, fx.x0);
        let req = fx.request();
        let memory = Memory::new();
        let mut answered = 0;
        for eps in [0.0, 1e-3, 1e-2, 0.3] {
            let mut err = State::zeros();
            (err[0], err[1], err[3]) = (eps, -0.7 * eps, 2.0 * eps);
            let mut qp = None;
            let mut st = StepState::new(s, &req, &memory, None, &mut qp, None);
            let mut prepared = st.prepare_rti(s, &mut qp);
            st.inject_state(&(x0 + err));
            let parametric = prepared
                .parametric
                .as_mut()
                .and_then(|p| p.feedback(&st.layout, &prepared.q_qp, &st.rows));
            let (zc, _) = st
                .solve_qp(s, &mut qp, &prepared.p_trip, &prepared.q_qp)
                .expect("clarabel solves the QP");
            if let Some((mut zp, _)) = parametric {
                assemble::tighten_slack(&st.layout, &st.rows, &mut zp);
                // the same optimum: objectives within clarabel's tolerance (the parametric one
                // is exact, so not above it), positions within a millimetre (the QP is flat in
                // some inputs, e.g. a late force, where the interior point stops mm off)
                let (op, oc) = (qp_objective(&prepared, &zp), qp_objective(&prepared, &zc));
                assert!(
                    op <= oc + 1e-9 * oc.abs() && oc - op <= 1e-6 * oc.abs(),
                    "error {eps}: objectives {op} (parametric) and {oc} (clarabel)"
                );
                let l = st.layout;
                for k in 1..=l.n {
                    for i in 0..2 {
                        let d = (zp[l.x(k, i)] - zc[l.x(k, i)]).abs();
                        assert!(d < 1e-3, "error {eps}: position {k}.{i} differs by {d}");
                    }
                }
                answered += 1;
            } else {
                assert!(
                    eps > 1e-3,
                    "error {eps}: the prepared active set was refused"
                );
            }
        }
        assert!(answered >= 2, "{answered} of 4 answered");
    }
}
