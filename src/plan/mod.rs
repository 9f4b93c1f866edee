//! Nonlinear MPC for a car-like robot (kinematic bicycle) with collision constraints
//! fed by the forecast covariance, solved by SQP on clarabel QPs.

use nalgebra::{SVector, Vector2};

/// `[px, py, phi, vx, vy, r, delta]`.
pub type State = SVector<f64, 7>;
/// `[F, ddelta]`.
pub type Input = SVector<f64, 2>;

/// A static linear constraint on the robot centre: `normal . p <= offset`
/// (corridor walls and obstacle faces, already shrunk by the robot radius by the caller or not: see docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfPlane {
    pub normal: Vector2<f64>,
    pub offset: f64,
}

/// Numerical outcome of one control step (kept apart from bad-input errors).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    Solved,
    SolvedWithSlack,
    IterationLimit,
    Fallback,
    NumericalError,
}

/// Why a control step is not [`SolveStatus::Solved`] ([`classify`] says what is proved).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Unsolved {
    /// Proved: every input violates a row of the first horizon step (a pedestrian's
    /// collision row or a wall) by more than `MpcSettings::violation_tol_m`.
    Infeasible,
    /// Not proved, but the phase-1 solve from the returned plan converged with slack: the
    /// plan is a stationary point of the constraint violation, so no plan near it meets every
    /// row (a distant one may). See `plan::sqp`'s `phase1` module.
    LocallyInfeasible,
    /// Neither: the solver ended without a constraint-respecting converged plan.
    NotConverged,
}

/// Everything the planner needs for one control step.
#[derive(Debug, Clone)]
pub struct PlanRequest<'a> {
    /// Current robot state.
    pub x0: State,
    /// Goal position (metres).
    pub goal: Vector2<f64>,
    /// Forecast of the pedestrians (means and covariances per step, `dt` = the planner's dt).
    pub forecast: &'a crate::predict::Forecast,
    /// Radius of each pedestrian in `forecast` order (metres).
    pub pedestrian_radius_m: &'a [f64],
    /// Static linear constraints on the robot centre (corridor walls), robot radius already
    /// included.
    pub half_planes: &'a [HalfPlane],
    /// Wall segments as given (room edges, obstacle faces; robot radius not included): the
    /// robot's disc keeps clear of each at every horizon step, each segment linearised at that
    /// step's position of the current iterate, on the side of the segment the robot is on now.
    pub wall_segments: &'a [crate::sim::geometry::Segment],
}

/// A constraint that is violated in the returned plan (after the solve).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Violation {
    /// Index into the forecast's pedestrians.
    pub pedestrian: usize,
    /// Horizon step (1-based).
    pub step: usize,
    /// By how much the constraint is violated (metres, > 0).
    pub amount_m: f64,
}

/// The result of one control step. `input` is always finite and within bounds.
#[derive(Debug, Clone)]
pub struct StepOutcome {
    pub input: Input,
    pub status: SolveStatus,
    pub sqp_iterations: u32,
    /// Wall time of the whole step, and of the part spent inside clarabel (seconds).
    pub solve_time_s: f64,
    pub qp_time_s: f64,
    /// The latency from the measured state to the input (seconds): in RTI mode the feedback
    /// phase alone (the QP prepared at the predicted state gets the measured one, is solved,
    /// and its input is checked and clamped), else the whole step.
    pub feedback_time_s: f64,
    /// Planned states `x_0 .. x_N`.
    pub plan: Vec<State>,
    pub violations: Vec<Violation>,
    /// Largest penetration of the robot's disc into a wall (half-plane or segment) over the
    /// applied plan (m; 0 when none). Positive only when no wall-respecting plan was found: the
    /// wall rows have their own slack with `MpcSettings::wall_slack_penalty`.
    pub wall_violation_m: f64,
    /// Why the step is unsolved (none when `status` is `Solved`).
    pub unsolved: Option<Unsolved>,
}

/// A closed-loop planner. One instance per episode (it keeps its warm start).
pub trait Planner: Send {
    fn step(&mut self, request: &PlanRequest<'_>) -> StepOutcome;

    /// The settings and solve report of the last step, for an OCP export
    /// ([`export::OcpInstance::from_step`]); none for a planner without them.
    fn solve_report(&self) -> Option<(&MpcSettings, &SolveReport)> {
        None
    }
}

pub mod bench;
pub mod classify;
pub mod constraints;
pub mod dynamics;
pub mod export;
pub mod interval;
pub mod problem;
pub mod qp;
pub mod settings;
pub mod sqp;

pub use dynamics::BicycleParams;
pub use settings::{MpcSettings, Phase1Check, PlanError};
pub use sqp::{Iterate, KktResidual, Mpc, SolveReport};
