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
//!
//! Files: [`step`] holds the per-step state and the loop; [`iterate`] the iterate and
//! multiplier types; [`assemble`] the QP's rows, [`hessian`] its `P`, [`kkt`] the stopping
//! test, [`merit`] the merit function and line search, [`newton`] the active-set Newton step,
//! [`warm`] the warm start, [`fallback`] what is applied when the solve gives no usable plan.

mod assemble;
mod fallback;
mod hessian;
mod iterate;
mod kkt;
mod merit;
mod multistart;
mod newton;
mod phase1;
mod rti;
mod sampled;
mod step;
#[cfg(test)]
mod tests;
mod warm;
pub use phase1::RESTORATION_PENALTY_FACTOR;

use std::time::Instant;

use super::problem::Problem;
use super::qp::{Layout, Pattern, QpSolver};
use super::settings::{MpcSettings, Phase1Check, PlanError};
use super::{Input, PlanRequest, Planner, SolveStatus, State, StepOutcome};
use crate::scenario::SolverMode;
use fallback::Applied;
use iterate::PreviousMultipliers;
pub use iterate::{Iterate, KktResidual};
use step::StepState;
use warm::PreviousPlan;

/// Details of the last control step, beyond [`StepOutcome`].
#[derive(Debug, Clone, PartialEq)]
pub struct SolveReport {
    /// The step's OCP as the solver saw it (resampled forecast, bounds, walls).
    pub problem: Problem,
    /// The problem's cost of the applied plan (the returned iterate's inputs, clamped and
    /// rolled out; without the slack penalty). [`ocp_cost`] of `iterate` gives that of the
    /// multiple-shooting iterate itself.
    pub cost: f64,
    /// Largest collision slack of the returned iterate (m).
    pub max_slack_m: f64,
    /// Largest wall slack of the returned iterate (m).
    pub max_wall_slack_m: f64,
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
    /// The phase-1 solve from the returned plan converged with slack (a local infeasibility
    /// certificate; false when it did not run or did not converge). See the `phase1` module.
    pub locally_infeasible: bool,
    /// The QP's layout (how `multipliers` splits into rows).
    pub layout: Layout,
    /// The multipliers of every QP row at the solver's last iterate (from its last QP or
    /// Newton step, rows in [`Layout`] order, clarabel's signs: `y >= 0` on the inequality
    /// rows); none when no QP gave any or a QP failed.
    pub multipliers: Option<Vec<f64>>,
    /// The iterate the solve started from (the shifted warm start, the cold roll-out or, after
    /// a multi-start, the guess of the kept solve).
    pub start: Iterate,
    /// The collision rows' slack penalty of the kept solve: `MpcSettings::slack_penalty`, or
    /// after a feasibility restoration the raised one (the problem the plan and multipliers
    /// are a solution of).
    pub slack_penalty: f64,
}

/// What one control step leaves for the next: the plan for the warm start, the applied input
/// (the rate cost's `u_{-1}`) and the final multipliers.
struct Memory {
    warm: Option<PreviousPlan>,
    u_prev: Input,
    multipliers: PreviousMultipliers,
    /// Where the applied input takes the robot by the planner's own model: the state the next
    /// RTI step prepares its QP at, before the measured one arrives.
    predicted_x0: Option<State>,
}

impl Memory {
    fn new() -> Memory {
        Memory {
            warm: None,
            u_prev: Input::zeros(),
            multipliers: PreviousMultipliers::default(),
            predicted_x0: None,
        }
    }
}

/// The sparsity patterns of one layout's QP: the cost's Hessian and the constraint matrix
/// (values are overwritten each iteration).
struct Patterns {
    layout: Layout,
    cost: Pattern,
    rows: Pattern,
}

/// The step solved again with settings `s` from `guess` (a multi-start guess, the sampled
/// rescue's rollout, the phase-1 start), with `like`'s QP patterns (the same layout).
fn solve_from(
    s: &MpcSettings,
    req: &PlanRequest<'_>,
    memory: &Memory,
    qp: &mut Option<QpSolver>,
    like: &StepState,
    guess: Iterate,
) -> StepState {
    let mut st = start_from(s, req, memory, qp, like, guess);
    st.solve(s, qp);
    st
}

/// The step state [`solve_from`] solves: `like`'s problem from `guess`, not yet solved.
fn start_from(
    s: &MpcSettings,
    req: &PlanRequest<'_>,
    memory: &Memory,
    qp: &mut Option<QpSolver>,
    like: &StepState,
    guess: Iterate,
) -> StepState {
    let patterns = Some(Patterns {
        layout: like.layout,
        cost: like.cost_p.clone(),
        rows: like.rows.a.clone(),
    });
    StepState::new(s, req, memory, patterns, qp, Some(guess))
}

/// Nonlinear MPC. One instance per episode: it keeps the warm start and the clarabel solver.
pub struct Mpc {
    s: MpcSettings,
    qp: Option<QpSolver>,
    memory: Memory,
    patterns: Option<Patterns>,
    last: Option<SolveReport>,
}

impl std::fmt::Debug for Mpc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mpc")
            .field("settings", &self.s)
            .finish_non_exhaustive()
    }
}

impl Mpc {
    pub fn new(settings: MpcSettings) -> Result<Self, PlanError> {
        settings.validate()?;
        Ok(Mpc {
            s: settings,
            qp: None,
            memory: Memory::new(),
            patterns: None,
            last: None,
        })
    }

    pub fn settings(&self) -> &MpcSettings {
        &self.s
    }

    /// Forget the warm start and the previous input (a new episode); keeps the solver.
    pub fn reset(&mut self) {
        self.memory = Memory::new();
        self.last = None;
    }

    /// `(QP solves, interior-point iterations)` of this instance's current clarabel solver.
    pub fn qp_counters(&self) -> (u64, u64) {
        self.qp
            .as_ref()
            .map(|q| (q.solves, q.ipm_iterations))
            .unwrap_or((0, 0))
    }

    /// Details of the last step (none when it could not be planned: a non-finite state).
    pub fn last_report(&self) -> Option<&SolveReport> {
        self.last.as_ref()
    }

    /// The OCP cost of an iterate (stage 0 included, slack penalty excluded).
    pub fn cost(&self, prob: &Problem, xs: &[State], us: &[Input]) -> f64 {
        merit::cost(&self.s, prob, xs, us)
    }
}

/// The OCP cost of states and inputs (stage 0 included, slack penalty excluded), as the
/// solver computes it.
pub fn ocp_cost(s: &MpcSettings, prob: &Problem, xs: &[State], us: &[Input]) -> f64 {
    merit::cost(s, prob, xs, us)
}

impl Mpc {
    /// Brake (a non-finite state: nothing can be planned).
    fn brake_outcome(&mut self, x0: &State, t0: Instant) -> StepOutcome {
        let u = fallback::brake_input(&self.s, x0);
        let plan = if x0.iter().all(|v| v.is_finite()) {
            fallback::brake_plan(&self.s, x0).0
        } else {
            Vec::new()
        };
        self.memory.warm = None;
        self.memory.u_prev = u;
        self.memory.predicted_x0 = None;
        self.last = None;
        let elapsed_s = t0.elapsed().as_secs_f64();
        StepOutcome {
            input: u,
            status: SolveStatus::NumericalError,
            sqp_iterations: 0,
            solve_time_s: elapsed_s,
            qp_time_s: 0.0,
            feedback_time_s: elapsed_s,
            plan,
            violations: Vec::new(),
            wall_violation_m: 0.0,
            unsolved: Some(super::Unsolved::NotConverged),
        }
    }

    /// Set up the step, solve, decide what to apply, keep what the next step needs.
    fn step_impl(&mut self, req: &PlanRequest<'_>) -> StepOutcome {
        let t0 = Instant::now();
        if !req.x0.iter().all(|v| v.is_finite()) {
            return self.brake_outcome(&req.x0, t0);
        }
        let (st, t_feedback) = if self.s.mode == SolverMode::Rti {
            self.rti_step(req)
        } else {
            (self.sqp_step(req), t0)
        };
        let mut st = st;
        let it = std::mem::take(&mut st.it);
        let applied = fallback::decide(
            &self.s,
            &st.prob,
            self.memory.warm.as_ref(),
            it,
            st.converged,
            st.failed,
        );
        self.finish(st, applied, t0, t_feedback)
    }

    /// The converged SQP (with multi-start when it is on and wanted).
    fn sqp_step(&mut self, req: &PlanRequest<'_>) -> StepState {
        let patterns = self.patterns.take();
        let mut st = StepState::new(&self.s, req, &self.memory, patterns, &mut self.qp, None);
        st.solve(&self.s, &mut self.qp);
        if multistart::wanted(&self.s, &st) {
            st = self.multi_start(req, st);
        }
        if self.s.rescue_samples > 0 && multistart::needs_rescue(&self.s, &st) {
            st = self.sampled_rescue(req, st);
        }
        if multistart::needs_rescue(&self.s, &st)
            && self.wants_phase1(&mut st)
            && let Some(feasible) = self.phase1(req, &mut st)
        {
            st = self.restore(req, st, feasible);
        }
        st
    }

    /// Whether the unsolved step `st` gets the phase-1 certificate ([`Phase1Check`]); the
    /// proof it may run is kept in `st` for the classification.
    fn wants_phase1(&self, st: &mut StepState) -> bool {
        match self.s.phase1_check {
            Phase1Check::Off => false,
            // a step proved infeasible needs no certificate: its class is `Infeasible`
            Phase1Check::Unproved => {
                let proved = super::classify::proved_infeasible(&self.s, &st.prob);
                st.proved_infeasible = Some(proved);
                !proved
            }
            Phase1Check::Always => true,
        }
    }

    /// The phase-1 solve from `st`'s plan ([`phase1`]): sets `st.locally_infeasible` when it
    /// converges with slack; its QPs and QP time are counted in `st`. Returns its plan when
    /// that meets every row (converged or not): the step is feasible, and its slack was the
    /// price of a penalty too low to be exact.
    fn phase1(&mut self, req: &PlanRequest<'_>, st: &mut StepState) -> Option<Iterate> {
        let s1 = phase1::settings(&self.s);
        let mut p = start_from(&s1, req, &self.memory, &mut self.qp, st, st.it.clone());
        p.kkt_floor = phase1::kkt_floor(&self.s);
        p.solve(&s1, &mut self.qp);
        st.qps += p.qps;
        st.qp_time_s += p.qp_time_s;
        st.locally_infeasible = p.converged && multistart::needs_rescue(&s1, &p);
        (p.it.all_finite() && multistart::respects_rows(&s1, &p)).then_some(p.it)
    }

    /// Feasibility restoration with an exact penalty: the NLP solved again from `feasible`
    /// (a plan meeting every row, found by phase 1) with the collision slack penalty raised by
    /// [`phase1::RESTORATION_PENALTY_FACTOR`] ([`phase1::restoration_settings`]). Kept when it
    /// is clean, or when it meets every row without converging while `first` does not
    /// (the rule of the sampled rescue); the QPs and QP time of both solves are counted.
    fn restore(&mut self, req: &PlanRequest<'_>, first: StepState, feasible: Iterate) -> StepState {
        let sr = phase1::restoration_settings(&self.s);
        let cand = solve_from(&sr, req, &self.memory, &mut self.qp, &first, feasible);
        let (qps, qp_time_s) = (first.qps + cand.qps, first.qp_time_s + cand.qp_time_s);
        let better = multistart::clean(&sr, &cand)
            || (multistart::respects_rows(&sr, &cand)
                && !multistart::respects_rows(&self.s, &first));
        let mut kept = if better {
            StepState {
                proved_infeasible: first.proved_infeasible,
                ..cand
            }
        } else {
            first
        };
        kept.qps = qps;
        kept.qp_time_s = qp_time_s;
        kept
    }

    /// The sampled search ([`sampled::search`]) around the plan `first` ended with, then
    /// around the guess it started from; when a search's best rollout meets every row, the SQP
    /// is solved again from it, and that solve is kept when it is clean, or when it meets every
    /// row without converging while `first` does not. The QPs and QP time of every solve are
    /// counted.
    fn sampled_rescue(&mut self, req: &PlanRequest<'_>, first: StepState) -> StepState {
        let s = &self.s;
        let budget = sampled::SampledSearch {
            samples: s.rescue_samples as usize,
            rounds: s.rescue_rounds as usize,
        };
        // around the plan the solve ended with, then around the guess it started from
        let found = [&first.it.us, &first.start.us]
            .into_iter()
            .find_map(|seed| {
                let (violation, guess) = sampled::search(s, &first.prob, seed, budget);
                (violation <= 0.0).then_some(guess)
            });
        let Some(guess) = found else {
            return first;
        };
        let cand = solve_from(s, req, &self.memory, &mut self.qp, &first, guess);
        let (qps, qp_time_s) = (first.qps + cand.qps, first.qp_time_s + cand.qp_time_s);
        let better = multistart::clean(s, &cand)
            || (multistart::respects_rows(s, &cand) && !multistart::respects_rows(s, &first));
        let mut kept = if better { cand } else { first };
        kept.qps = qps;
        kept.qp_time_s = qp_time_s;
        kept
    }

    /// Real-time iteration: the preparation at the state predicted by the last step (the
    /// measured one on the first step), then the feedback with the measured `req.x0`. Returns
    /// the step and when its feedback phase began.
    fn rti_step(&mut self, req: &PlanRequest<'_>) -> (StepState, Instant) {
        let predicted = self
            .memory
            .predicted_x0
            .filter(|x| x.iter().all(|v| v.is_finite()))
            .unwrap_or(req.x0);
        let at_prediction = PlanRequest {
            x0: predicted,
            ..*req
        };
        let patterns = self.patterns.take();
        let mut st = StepState::new(
            &self.s,
            &at_prediction,
            &self.memory,
            patterns,
            &mut self.qp,
            None,
        );
        let prepared = st.prepare_rti(&self.s, &mut self.qp);
        let t_feedback = Instant::now();
        st.feedback_rti(&self.s, &mut self.qp, prepared, &req.x0);
        (st, t_feedback)
    }

    /// Solve again from [`multistart::starts`] in order until one solve is clean; that solve,
    /// or `first` when none is, with the QPs and QP time of every solve counted.
    fn multi_start(&mut self, req: &PlanRequest<'_>, first: StepState) -> StepState {
        let s = &self.s;
        let starts = multistart::starts(s, &first.prob, &first.slots, &first.start);
        let (mut qps, mut qp_time_s) = (first.qps, first.qp_time_s);
        let mut kept = first;
        for guess in starts {
            let cand = solve_from(s, req, &self.memory, &mut self.qp, &kept, guess);
            qps += cand.qps;
            qp_time_s += cand.qp_time_s;
            if multistart::clean(s, &cand) {
                kept = cand;
                break;
            }
        }
        kept.qps = qps;
        kept.qp_time_s = qp_time_s;
        kept
    }

    /// Keep the multipliers, warm start, patterns and report of a finished step.
    /// `t_feedback`: when the measured state entered the step (the start of the feedback phase).
    fn finish(
        &mut self,
        st: StepState,
        applied: Applied,
        t0: Instant,
        t_feedback: Instant,
    ) -> StepOutcome {
        let s = &self.s;
        let input = s.bicycle.clamp_input(&applied.us[0]);
        let feedback_time_s = t_feedback.elapsed().as_secs_f64();
        let (violations, wall_violation) = fallback::violations(s, &st.prob, &applied.xs);
        let unsolved =
            super::classify::classify_with(applied.status, st.locally_infeasible, || {
                st.proved_infeasible
                    .unwrap_or_else(|| super::classify::proved_infeasible(s, &st.prob))
            });
        let cost = merit::cost(s, &st.prob, &applied.xs, &applied.us);
        let (l, prob, slots) = (st.layout, &st.prob, &st.slots);
        let selected: Vec<usize> = slots.iter().map(|&t| prob.tracks[t].index).collect();
        let multipliers =
            st.y.as_ref()
                .filter(|y| !st.failed && y.len() == l.num_rows())
                .cloned();
        let full = multipliers
            .as_ref()
            .map(|y| (l, selected.clone(), y.clone()));
        let curvature = match (&st.curvature.dynamics, &st.curvature.collision) {
            (Some(d), Some(c)) if !st.failed => {
                Some((d.clone(), warm::keyed_collision(l.n, c, prob, slots)))
            }
            _ => None,
        };
        self.memory = Memory {
            warm: Some((applied.it.xs.clone(), applied.it.us.clone())),
            u_prev: input,
            multipliers: PreviousMultipliers { curvature, full },
            predicted_x0: (s.mode == SolverMode::Rti)
                .then(|| super::dynamics::rk4_step(&st.prob.x0, &input, s.dt_s, &s.bicycle)),
        };
        self.patterns = Some(Patterns {
            layout: l,
            cost: st.cost_p,
            rows: st.rows.a,
        });
        self.last = Some(SolveReport {
            problem: st.prob,
            cost,
            max_slack_m: applied.it.max_slack(),
            max_wall_slack_m: applied.it.max_wall_slack(),
            kkt: st.kkt,
            converged: st.converged,
            selected,
            iterate: applied.it,
            trace: st.trace,
            newton_steps: st.newton_steps,
            locally_infeasible: st.locally_infeasible,
            layout: l,
            multipliers,
            start: st.start,
            slack_penalty: st.slack_penalty,
        });
        StepOutcome {
            input,
            status: applied.status,
            sqp_iterations: st.qps,
            solve_time_s: t0.elapsed().as_secs_f64(),
            qp_time_s: st.qp_time_s,
            feedback_time_s,
            plan: applied.xs,
            violations,
            wall_violation_m: wall_violation.max(0.0),
            unsolved,
        }
    }
}

impl Planner for Mpc {
    fn step(&mut self, req: &PlanRequest<'_>) -> StepOutcome {
        self.step_impl(req)
    }

    fn solve_report(&self) -> Option<(&MpcSettings, &SolveReport)> {
        self.last.as_ref().map(|r| (&self.s, r))
    }
}
