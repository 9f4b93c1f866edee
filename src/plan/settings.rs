//! Planner settings: one struct with the study's defaults, validated once.

use super::dynamics::BicycleParams;
use crate::scenario::{ConstraintSpec, PlannerSpec, Robot, SolverMode, Weights};

/// `MpcSettings::multi_start_max` that tries every guess with the default
/// `multi_start_pedestrians` = 2: the cold roll-out and four passes.
pub const MULTI_START_ALL: u32 = 5;

/// Bad planner settings (a user error, kept apart from numerical outcomes).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("planner setting `{field}` = {value}: {reason}")]
    InvalidSetting {
        field: &'static str,
        value: String,
        reason: &'static str,
    },
    #[error("clarabel rejected the QP set-up: {0}")]
    Solver(String),
}

/// Everything the MPC needs besides the per-step request. Defaults are the study's values
/// (`../shared/reference/NOTES.md`) and the documented choices of `book/src/planner.md`.
/// Fields missing from serialised settings (e.g. an OCP export written before a field existed)
/// take their defaults.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct MpcSettings {
    /// Horizon N in steps. Default 12.
    pub horizon_steps: usize,
    /// Control and discretisation step (s). Default 0.4.
    pub dt_s: f64,
    /// Collision constraint family. Default `Cbf { gamma: 0.3 }` (the study's final choice).
    pub constraint: ConstraintSpec,
    /// Converged SQP or one QP per control step. Default `Sqp`.
    pub mode: SolverMode,
    /// K: pedestrians in the QP (the most relevant ones). Default 8.
    pub max_pedestrians: usize,
    /// Cost weights (the study's Q, P = 10 Q, R, S = 100 R).
    pub weights: Weights,
    /// Robot radius (m). Default 0.3.
    pub robot_radius_m: f64,
    /// Pedestrian radius a0 when the request gives none (m). Default 0.15.
    pub default_pedestrian_radius_m: f64,
    /// Bicycle model and bounds.
    pub bicycle: BicycleParams,
    /// Exact-penalty weight on the per-step slack of the collision rows. Default 1e4.
    pub slack_penalty: f64,
    /// Exact-penalty weight on the per-step slack of the wall rows (half-planes and segments),
    /// a slack of their own: used only when no plan respects the walls. Default 1e6 (a wall
    /// multiplier is a force-like price of the wall; 1e6 is two orders above the collision
    /// penalty, so a plan never trades a wall violation for a pedestrian one).
    pub wall_slack_penalty: f64,
    /// Extra clearance the plan keeps from every wall beyond the robot radius (m). Default 1e-4
    /// (`violation_tol_m`): with the QP solved to 1e-6 and dynamics defects up to
    /// `kkt_primal_tol`, a plan that touches a wall exactly would leave executed states up to
    /// ~1e-8 m inside it by round-off (measured in the head-on corridor).
    pub wall_margin_m: f64,
    /// SQP iteration cap (QPs per control step). Default 120: the steps that reach it converge
    /// only linearly (`book/src/planner.md`). On the shipped corridor scenarios (150 runs each;
    /// following / head-on / overtaking / crossing) 80 instead of 40 QPs lowered the
    /// not-converged steps from 4.83 / 1.93 / 4.73 / 0.13 % to 2.64 / 1.40 / 1.63 / 0.03 %, and
    /// with the feasibility restoration and exact Newton slacks 120 instead of 80 lower them
    /// from 1.47 / 0.77 / 1.43 / 0.03 % to 0.72 / 0.49 / 0.71 / 0.03 %, the canonical
    /// benchmark's hard and chance rows unchanged (no step of them reaches 40).
    pub max_sqp_iterations: u32,
    /// Stationarity tolerance of the KKT stopping test, relative to `1 + |grad f|_inf`. Default 1e-3
    /// (the residual left by a QP solved to 1e-6 times the Lagrangian curvature sits near 1e-4).
    pub kkt_stationarity_tol: f64,
    /// Primal tolerance (dynamics defects, constraint violation; m). Default 1e-5.
    pub kkt_primal_tol: f64,
    /// Complementarity tolerance `|y_i g_i|`. Default 1e-5.
    pub kkt_complementarity_tol: f64,
    /// Slack above this counts as "solved with slack" (m). Default 1e-5.
    pub slack_tol_m: f64,
    /// A constraint violated by more than this in the returned plan is reported (m). Default 1e-4.
    pub violation_tol_m: f64,
    /// Try a second-order correction when the full SQP step is rejected. Default true.
    pub second_order_correction: bool,
    /// After each QP of a control step, try an active-set Newton step: the exact
    /// (unconvexified) Hessian of the Lagrangian, equality-constrained on the rows the QP made
    /// active, solved by a sparse LDL' factorisation and kept only when the factorisation's
    /// inertia shows the reduced Hessian positive definite and the step decreases the merit
    /// function. Default true (measured in `book/src/planner-bench.md`).
    pub active_set_newton: bool,
    /// Clarabel gap and feasibility tolerances in SQP mode. Default 1e-6 (the issue's value; with
    /// the QP slack tightened to the least value its rows need, the canonical runs take the same
    /// number of SQP iterations as with 1e-8, while 1e-5 already adds iterations and failures).
    /// After a failed line search the step continues with `qp_tol_strict`.
    pub qp_tol: f64,
    /// Clarabel tolerances in SQP mode for the rest of a control step once a line search has
    /// failed (no merit decrease along the QP step): near a solution with a tiny objective, e.g.
    /// the robot parked at its goal, a QP solved to `qp_tol` = 1e-6 gives a direction and
    /// multipliers too inexact for the line search and the KKT test. Also used once only the
    /// complementarity part of the KKT test fails. Default 1e-8.
    pub qp_tol_strict: f64,
    /// Clarabel's relative gap tolerance with `qp_tol_strict` (clarabel stops when the absolute
    /// or the relative gap is small enough, and the relative one, with an objective of order
    /// 1e3, let single complementarity products of 2e-5 stand, twice `kkt_complementarity_tol`,
    /// so that converged steps ran to the iteration limit). Default 1e-12: the absolute gap
    /// decides.
    pub qp_gap_rel_strict: f64,
    /// Clarabel tolerances in RTI mode (one QP, no line search). Default 1e-5, the order of
    /// `slack_tol_m`: a QP less accurate than the slack threshold turns feasibility errors into
    /// slack (measured: 1e-4 is 10 % faster at 20 pedestrians but at 100 pedestrians gives 36
    /// instead of 5 slack steps with the CBF and a closest approach of 0 m instead of 0.34 m).
    pub rti_qp_tol: f64,
    /// QPs an RTI step may take: after its QP, another full QP step is taken (relinearised at
    /// the new iterate) only while the plan it gives puts the robot's disc into a wall by more
    /// than `violation_tol_m` (a safeguard; 1 = plain RTI). Default 5 (measured in
    /// `book/src/planner.md`: with the wall rows along each move, one step of the L-shaped
    /// room takes 4 QPs, and 3 left it 4 mm into the wall; scenes without walls never take a
    /// second one).
    pub rti_max_qps: u32,
    /// Initial guesses a converged-SQP step tries, in order, after its warm-started solve ends
    /// with slack above `slack_tol_m` (no constraint-respecting plan found):
    /// the cold roll-out, then passing each of the `multi_start_pedestrians` most relevant
    /// pedestrians on the left and on the right, up to this many (0 = off; not used in RTI).
    /// The first clean solve (converged, no slack) is kept, else the warm-started one.
    /// Default 0 (off): on, 5 (every guess with two pedestrians) cut the unsolved steps of the
    /// head-on and following corridors by a third but raised the canonical CBF benchmark's
    /// QPs per step from 3.06 to 4.54 and its median step time by about 50 %, beyond the
    /// issue's 10 % (measured in `book/src/planner.md`).
    pub multi_start_max: u32,
    /// Pedestrians (most relevant first) whose left and right passes are guesses. Default 2.
    pub multi_start_pedestrians: usize,
    /// Rollouts per round of the sampled phase-1 search ([`super::sqp`]'s `sampled` module)
    /// that a converged-SQP step runs when its solves (the warm start's and any multi-start
    /// guesses') all end with slack above `slack_tol_m`; the SQP is solved again from the
    /// best rollout when that rollout meets every row, and that solve is kept when it is
    /// clean. 0 = off; not used in RTI. Default 0 (off): with 400 samples and 20 rounds the
    /// unsolved steps of the shipped corridor scenarios fell by a quarter to a third, but the
    /// closed loop got worse in two of four (in following, plans that meet the CBF now lead the
    /// robot into states where it is infeasible later and it turns away: goal 0.973 -> 0.873,
    /// three collisions), measured in `book/src/planner.md#sampled-rescue`. Suggested when
    /// on: 400.
    pub rescue_samples: u32,
    /// Rounds of the cross-entropy update of the sampled search (it stops early once the
    /// whole elite set meets every row).
    pub rescue_rounds: u32,
    /// Which converged-SQP steps that still end with slack run the phase-1 solve of
    /// [`super::sqp`]'s `phase1` module, which classifies a step
    /// [`super::Unsolved::LocallyInfeasible`] when it converges with slack. Not used in RTI.
    /// Default [`Phase1Check::Unproved`].
    pub phase1_check: Phase1Check,
    /// Clarabel iteration cap. Default 50.
    pub qp_max_iterations: u32,
    /// Weight (m/s) of the time of closest approach in the relevance score. Default 0.25.
    pub relevance_time_weight_m_s: f64,
    /// Distance to the goal below which the reference heading is the current heading (m). Default 0.5.
    pub heading_reference_radius_m: f64,
}

/// Which unsolved SQP steps get the phase-1 certificate ([`MpcSettings::phase1_check`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Phase1Check {
    /// None.
    Off,
    /// Those the interval proof of `plan::classify` does not show infeasible (a proved step is
    /// `Infeasible` whatever phase 1 finds, so its up to `2 max_sqp_iterations` QPs would buy
    /// nothing).
    Unproved,
    /// Every one, proved or not (to measure the certificate on known infeasible steps).
    Always,
}

impl Default for MpcSettings {
    fn default() -> Self {
        MpcSettings {
            horizon_steps: 12,
            dt_s: 0.4,
            constraint: ConstraintSpec::Cbf { gamma: 0.3 },
            mode: SolverMode::Sqp,
            max_pedestrians: 8,
            weights: Weights::default(),
            robot_radius_m: 0.3,
            default_pedestrian_radius_m: 0.15,
            bicycle: BicycleParams::default(),
            slack_penalty: 1e4,
            wall_slack_penalty: 1e6,
            wall_margin_m: 1e-4,
            max_sqp_iterations: 120,
            kkt_stationarity_tol: 1e-3,
            kkt_primal_tol: 1e-5,
            kkt_complementarity_tol: 1e-5,
            slack_tol_m: 1e-5,
            violation_tol_m: 1e-4,
            second_order_correction: true,
            active_set_newton: true,
            qp_tol: 1e-6,
            qp_tol_strict: 1e-8,
            qp_gap_rel_strict: 1e-12,
            rti_qp_tol: 1e-5,
            rti_max_qps: 5,
            multi_start_max: 0,
            multi_start_pedestrians: 2,
            rescue_samples: 0,
            rescue_rounds: 20,
            phase1_check: Phase1Check::Unproved,
            qp_max_iterations: 50,
            relevance_time_weight_m_s: 0.25,
            heading_reference_radius_m: 0.5,
        }
    }
}

fn bad(field: &'static str, value: f64, reason: &'static str) -> PlanError {
    PlanError::InvalidSetting {
        field,
        value: format!("{value}"),
        reason,
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), PlanError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(bad(field, v, "must be finite and > 0"))
    }
}

fn non_negative(field: &'static str, v: f64) -> Result<(), PlanError> {
    if v.is_finite() && v >= 0.0 {
        Ok(())
    } else {
        Err(bad(field, v, "must be finite and >= 0"))
    }
}

impl MpcSettings {
    /// Settings of a compiled scenario's planner block, robot and world step.
    pub fn from_scenario(spec: &PlannerSpec, robot: &Robot, dt_s: f64) -> Result<Self, PlanError> {
        let s = MpcSettings {
            horizon_steps: spec.horizon_steps as usize,
            dt_s,
            constraint: spec.constraint.clone(),
            mode: spec.mode,
            max_pedestrians: spec.max_pedestrians as usize,
            weights: spec.weights.clone(),
            robot_radius_m: robot.radius_m,
            bicycle: BicycleParams::from_limits(&robot.limits),
            ..MpcSettings::default()
        };
        s.validate()?;
        Ok(s)
    }

    /// Check every field once; [`super::Mpc::new`] calls this.
    pub fn validate(&self) -> Result<(), PlanError> {
        self.validate_problem()?;
        self.validate_robot()?;
        self.validate_solver()
    }

    /// The horizon, the pedestrians in the QP, the constraint and the cost weights.
    fn validate_problem(&self) -> Result<(), PlanError> {
        let max = crate::scenario::defaults::MAX_HORIZON_STEPS as usize;
        if self.horizon_steps == 0 || self.horizon_steps > max {
            return Err(bad(
                "horizon_steps",
                self.horizon_steps as f64,
                "must be at least 1 and at most scenario::defaults::MAX_HORIZON_STEPS",
            ));
        }
        at_most_pedestrians("max_pedestrians", self.max_pedestrians)?;
        positive("dt_s", self.dt_s)?;
        match self.constraint {
            ConstraintSpec::Hard { sigma_multiple } => {
                non_negative("constraint.sigma_multiple", sigma_multiple)?
            }
            ConstraintSpec::Chance { delta } => {
                if !(delta.is_finite() && delta > 0.0 && delta < 1.0) {
                    return Err(bad("constraint.delta", delta, "must be in (0, 1)"));
                }
            }
            ConstraintSpec::Cbf { gamma } => {
                if !(gamma.is_finite() && gamma > 0.0 && gamma <= 1.0) {
                    return Err(bad("constraint.gamma", gamma, "must be in (0, 1]"));
                }
            }
        }
        for &q in &self.weights.q {
            non_negative("weights.q", q)?;
        }
        for &r in &self.weights.r {
            non_negative("weights.r", r)?;
        }
        for &s in &self.weights.s {
            non_negative("weights.s", s)?;
        }
        non_negative("weights.terminal_scale", self.weights.terminal_scale)
    }

    /// The robot's and pedestrians' sizes and the bicycle model.
    fn validate_robot(&self) -> Result<(), PlanError> {
        non_negative("robot_radius_m", self.robot_radius_m)?;
        non_negative(
            "default_pedestrian_radius_m",
            self.default_pedestrian_radius_m,
        )?;
        let b = &self.bicycle;
        positive("bicycle.mass_kg", b.mass_kg)?;
        positive("bicycle.l_rear_m", b.l_rear_m)?;
        non_negative("bicycle.l_front_m", b.l_front_m)?;
        positive("bicycle.max_force_n", b.max_force_n)?;
        positive("bicycle.max_steer_rate_rad_s", b.max_steer_rate_rad_s)?;
        positive("bicycle.max_steer_rad", b.max_steer_rad)?;
        positive("bicycle.max_speed_m_s", b.max_speed_m_s)?;
        non_negative("bicycle.max_reverse_speed_m_s", b.max_reverse_speed_m_s)
    }

    /// Penalties, tolerances and iteration limits of the solver.
    fn validate_solver(&self) -> Result<(), PlanError> {
        positive("slack_penalty", self.slack_penalty)?;
        positive("wall_slack_penalty", self.wall_slack_penalty)?;
        non_negative("wall_margin_m", self.wall_margin_m)?;
        if self.max_sqp_iterations == 0 {
            return Err(bad("max_sqp_iterations", 0.0, "must be >= 1"));
        }
        positive("kkt_stationarity_tol", self.kkt_stationarity_tol)?;
        positive("kkt_primal_tol", self.kkt_primal_tol)?;
        positive("kkt_complementarity_tol", self.kkt_complementarity_tol)?;
        positive("slack_tol_m", self.slack_tol_m)?;
        positive("violation_tol_m", self.violation_tol_m)?;
        positive("qp_tol", self.qp_tol)?;
        positive("rti_qp_tol", self.rti_qp_tol)?;
        positive("qp_tol_strict", self.qp_tol_strict)?;
        positive("qp_gap_rel_strict", self.qp_gap_rel_strict)?;
        if self.rti_max_qps == 0 {
            return Err(bad("rti_max_qps", 0.0, "must be >= 1"));
        }
        at_most_pedestrians("multi_start_pedestrians", self.multi_start_pedestrians)?;
        if self.rescue_samples > MAX_RESCUE_SAMPLES {
            return Err(bad(
                "rescue_samples",
                f64::from(self.rescue_samples),
                "must be at most settings::MAX_RESCUE_SAMPLES (100000)",
            ));
        }
        if self.rescue_samples > 0 && !(1..=MAX_RESCUE_ROUNDS).contains(&self.rescue_rounds) {
            return Err(bad(
                "rescue_rounds",
                f64::from(self.rescue_rounds),
                "must be in 1..=settings::MAX_RESCUE_ROUNDS (1000) when rescue_samples > 0",
            ));
        }
        if self.qp_max_iterations == 0 {
            return Err(bad("qp_max_iterations", 0.0, "must be >= 1"));
        }
        non_negative("relevance_time_weight_m_s", self.relevance_time_weight_m_s)?;
        non_negative(
            "heading_reference_radius_m",
            self.heading_reference_radius_m,
        )
    }
}

/// The most pedestrians a setting may name (QP slots, multi-start guesses).
pub const MAX_SETTING_PEDESTRIANS: usize = 1000;

/// Most rollouts per round the sampled rescue search may take (a bound on its time).
pub const MAX_RESCUE_SAMPLES: u32 = 100_000;
/// Most rounds the sampled rescue search may take.
pub const MAX_RESCUE_ROUNDS: u32 = 1000;

fn at_most_pedestrians(field: &'static str, n: usize) -> Result<(), PlanError> {
    if n > MAX_SETTING_PEDESTRIANS {
        return Err(bad(field, n as f64, "must be at most 1000"));
    }
    Ok(())
}
