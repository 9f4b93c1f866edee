//! The typed, fully resolved scenario description: what [`crate::lang`] compiles a
//! `.crowd` file into and what [`crate::sim`] / [`crate::verify`] run.
//!
//! All quantities are SI (metres, seconds, radians, newtons); field names carry the
//! unit. Every number that a user may randomise is a [`Dist`]. Serialisation uses
//! serde with a stable field order (declaration order), which is the order of the
//! compiled JSON / YAML plan and of the golden snapshots.

use serde::{Deserialize, Serialize};

/// The language version this crate reads and writes.
pub const LANGUAGE_VERSION: u32 = 1;

/// Limits of a plan that more than one stage reads (the checker, the planner settings, the
/// spec): each fact once.
pub mod defaults {
    /// Longest forecast and MPC horizon, in steps of `dt` (`predictor.horizon`,
    /// `planner.horizon`).
    pub const MAX_HORIZON_STEPS: u64 = 100;
    /// `world.dt` when not given: the control and simulation time step (s).
    pub const DT_S: f64 = 0.4;
    /// `world.time_limit` when not given (s); also a replay's `window` when neither is given.
    pub const TIME_LIMIT_S: f64 = 30.0;
    /// `confidence` when not given: the level of every expectation's claim.
    pub const CONFIDENCE: f64 = 0.95;
}

/// A number, fixed or drawn from a distribution (SI units of the field it sits in).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "dist", rename_all = "snake_case")]
pub enum Dist {
    Fixed {
        value: f64,
    },
    Uniform {
        low: f64,
        high: f64,
    },
    Normal {
        mean: f64,
        std: f64,
    },
    /// Normal truncated to `[low, high]` (sampled by rejection / inverse CDF).
    TruncatedNormal {
        mean: f64,
        std: f64,
        low: f64,
        high: f64,
    },
    /// Weighted choice; weights are normalised at compile time to sum to 1.
    Choice {
        options: Vec<WeightedValue>,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WeightedValue {
    pub weight: f64,
    pub value: f64,
}

impl Dist {
    pub fn fixed(value: f64) -> Self {
        Dist::Fixed { value }
    }
}

/// One compiled scenario. A sweep compiles into several of these (a family).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioPlan {
    pub language_version: u32,
    /// Unique name; sweep members are named `base[key=value,...]`.
    pub name: String,
    /// Path of the source file as given on the command line / relative to the scenarios root.
    pub source: String,
    pub description: Option<String>,
    /// Sweep parameters of this member (empty when not from a sweep), in sweep order.
    pub sweep: Vec<SweepBinding>,
    pub world: World,
    pub robot: Robot,
    pub pedestrians: Vec<PedestrianSpec>,
    pub noise: Vec<NoiseModel>,
    pub predictor: PredictorSpec,
    pub planner: PlannerSpec,
    pub runs: RunPlan,
    pub assumptions: Vec<Assumption>,
    pub expectations: Vec<Expectation>,
    /// True when the scenario reads the data directory.
    pub needs_data: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepBinding {
    pub key: String,
    pub value: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    pub shape: WorldShape,
    pub obstacles: Vec<Obstacle>,
    /// Control / simulation time step. Default 0.4 s.
    pub dt_s: f64,
    /// Episode time limit. Default 30 s.
    pub time_limit_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum WorldShape {
    /// Axis-aligned corridor `x in [0, length]`, `y in [-width/2, width/2]`.
    Corridor { length_m: f64, width_m: f64 },
    /// Simple polygon (counter-clockwise vertices, metres).
    Room { vertices: Vec<[f64; 2]> },
    /// No walls (for data replays in open space).
    Open,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Obstacle {
    Segment { a: [f64; 2], b: [f64; 2] },
    Polygon { vertices: Vec<[f64; 2]> },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Robot {
    pub start_x_m: Dist,
    pub start_y_m: Dist,
    pub start_heading_rad: Dist,
    pub goal_x_m: Dist,
    pub goal_y_m: Dist,
    /// Default 0.6 m.
    pub goal_tolerance_m: f64,
    /// Default 0.3 m (the study's 0.6 m diameter).
    pub radius_m: f64,
    pub limits: RobotLimits,
}

/// Model limits of the kinematic bicycle. Defaults: `../shared/reference/NOTES.md`
/// values and documented choices for a small indoor robot (see `spec/`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotLimits {
    /// |F| bound. Default 4 N.
    pub max_force_n: f64,
    /// |ddelta| bound. Default 0.3 pi rad/s.
    pub max_steer_rate_rad_s: f64,
    /// |delta| bound. Default 0.5 rad.
    pub max_steer_rad: f64,
    /// Forward speed bound. Default 1.5 m/s.
    pub max_speed_m_s: f64,
    /// Reverse speed bound (>= 0). Default 0 m/s (no reversing).
    pub max_reverse_speed_m_s: f64,
    /// Mass. Default 5 kg (a small indoor robot: 4 N gives 0.8 m/s^2).
    pub mass_kg: f64,
    /// Rear axle to centre of mass. Default 0.15 m.
    pub l_rear_m: f64,
    /// Front axle to centre of mass. Default 0.15 m.
    pub l_front_m: f64,
}

impl Default for RobotLimits {
    /// The study's input bounds; the rest (not given by the study) fit a small indoor robot.
    fn default() -> Self {
        RobotLimits {
            max_force_n: 4.0,
            max_steer_rate_rad_s: 0.3 * std::f64::consts::PI,
            max_steer_rad: 0.5,
            max_speed_m_s: 1.5,
            max_reverse_speed_m_s: 0.0,
            mass_kg: 5.0,
            l_rear_m: 0.15,
            l_front_m: 0.15,
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PedestrianSpec {
    /// One or more scripted pedestrians following waypoints.
    Scripted(ScriptedPedestrians),
    /// Pedestrians replayed from a data set.
    Replay(ReplayPedestrians),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScriptedPedestrians {
    pub name: String,
    /// Number of pedestrians in this group (default 1).
    pub count: u32,
    /// Offset between successive group members, applied to all waypoints.
    pub spacing_m: [f64; 2],
    /// Default 0.15 m.
    pub radius_m: Dist,
    pub start_time_s: Dist,
    pub speed_m_s: Dist,
    pub waypoints: Vec<Waypoint>,
    /// Names of the noise models (in [`ScenarioPlan::noise`]) applied to this group.
    pub noise: Vec<String>,
    /// How the group moves: its script (the default) or a crowd model driven toward its
    /// next waypoint.
    #[serde(default, skip_serializing_if = "Behavior::is_scripted")]
    pub behavior: Behavior,
}

/// How a pedestrian moves: along its script, or reactively with a crowd model
/// ([`crate::sim::crowd`]). Every model parameter is a [`Dist`], drawn per pedestrian per run.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
// One per pedestrian block of a plan, never in a hot loop: boxing would only add noise.
#[allow(clippy::large_enum_variant)]
pub enum Behavior {
    /// Follows its waypoints (or recording) exactly; reacts to nothing.
    #[default]
    Scripted,
    /// A reactive crowd model.
    Reactive(Reaction),
}

impl Behavior {
    pub fn is_scripted(&self) -> bool {
        matches!(self, Behavior::Scripted)
    }
}

/// A reactive pedestrian's model and what it reacts to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reaction {
    pub model: CrowdModel,
    /// Whether the robot is one of the agents it avoids. Default true.
    pub sees_robot: bool,
    /// Whether it avoids the other pedestrians. Default true for scripted groups, false
    /// for reactive replays (which follow their recording and deviate only for the robot).
    pub avoids_pedestrians: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum CrowdModel {
    /// The social force model; fields as in [`crate::sim::crowd::SocialForceParams`].
    SocialForce {
        tau_s: Dist,
        a_m_s2: Dist,
        b_m: Dist,
        lambda: Dist,
        wall_a_m_s2: Dist,
        wall_b_m: Dist,
    },
    /// Optimal reciprocal collision avoidance; fields as in [`crate::sim::crowd::OrcaParams`].
    Orca {
        time_horizon_s: Dist,
        wall_time_horizon_s: Dist,
        neighbour_distance_m: Dist,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Waypoint {
    pub x_m: Dist,
    pub y_m: Dist,
    /// Time to wait on arrival. Default 0 s.
    pub wait_s: Dist,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayPedestrians {
    pub name: String,
    pub source: DatasetSource,
    /// Start of the replayed window, measured from the recording's first frame.
    pub window_start_s: Dist,
    pub window_duration_s: f64,
    /// Keep at most this many pedestrians (chosen by the run's random stream), None = all.
    pub max_count: Option<u32>,
    /// Translation applied to data coordinates.
    pub offset_m: [f64; 2],
    /// Default 0.15 m.
    pub radius_m: Dist,
    pub noise: Vec<String>,
    /// `Scripted` (the default): the recording exactly; `Reactive`: the recording as a
    /// moving target, deviating to avoid.
    #[serde(default, skip_serializing_if = "Behavior::is_scripted")]
    pub behavior: Behavior,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "format", rename_all = "snake_case")]
pub enum DatasetSource {
    /// An ETH/UCY scene (`eth`, `hotel`, `univ`, `zara1`, `zara2`) from the data directory;
    /// `file` is the raw file name under `ethucy/raw/all_data`.
    EthUcy { scene: String, file: String },
    /// A HERMES file under `hermes/` in the data directory.
    Hermes { file: String },
    /// A generic `frame id x y` text file (path resolved relative to the scenario file).
    Generic {
        path: String,
        dt_s: f64,
        unit_m: f64,
    },
}

/// A named noise block, with its own random stream (stream = index in the plan's list).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NoiseModel {
    pub name: String,
    /// Std of the initial-position perturbation (each axis).
    pub initial_position_m: Option<Dist>,
    /// Std of the (per-run) speed perturbation.
    pub speed_m_s: Option<Dist>,
    /// Std of the (per-run) heading perturbation.
    pub heading_rad: Option<Dist>,
    /// Std of a lateral random-walk path deviation per time step.
    pub path_deviation_m: Option<Dist>,
    /// Std of the sensing noise on observed positions (each axis, each step).
    pub sensing_m: Option<Dist>,
    /// Probability that a pedestrian is missed in one observation.
    pub missed_detection: Option<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PredictorSpec {
    pub kind: PredictorKind,
    /// `false`: mean only (covariance zero) as in the study's deterministic setting.
    pub stochastic: bool,
    /// Forecast horizon in steps of `world.dt_s`. Default 12.
    pub horizon_steps: u32,
    /// Apply the model's conformal calibration, if it has one.
    pub calibrated: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PredictorKind {
    ConstantVelocity,
    /// The constant-velocity Kalman filter with the noise fitted on `ethucy/raw/train`.
    /// `measurement_noise_m` (per axis, standard deviation) is added to the fitted
    /// measurement noise (`r = r_fit + sigma^2`): the scenario's sensing noise, which the
    /// smoothed annotations the fit saw do not have. `None`: the fitted value alone.
    Kalman {
        #[serde(default, skip_serializing_if = "Option::is_none")]
        measurement_noise_m: Option<f64>,
    },
    /// Deep ensemble; `model` is a model directory (resolved relative to the scenario
    /// file, or `models/<split>` in the crate). `model_digest` is what the compiler read
    /// there ([`crate::predict::ensemble::ModelMeta::digest`]: weights, configuration,
    /// calibration, shrinkage), so a retrained model changes the plan's hash and a run refuses
    /// a model that changed since; `None` (plans built in code): not checked.
    Ensemble {
        model: String,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        model_digest: Option<String>,
    },
    Oracle,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlannerSpec {
    pub constraint: ConstraintSpec,
    /// MPC horizon in steps. Default 12.
    pub horizon_steps: u32,
    pub mode: SolverMode,
    /// Number of pedestrians in the QP (the K most relevant). Default 8.
    pub max_pedestrians: u32,
    pub weights: Weights,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ConstraintSpec {
    /// Inflated hard constraint; `sigma_multiple` of sqrt(lambda_max) (default 1).
    Hard { sigma_multiple: f64 },
    /// Linear chance constraint with per-step, per-pedestrian risk `delta` in (0, 1).
    Chance { delta: f64 },
    /// Discrete-time CBF with `gamma` in (0, 1].
    Cbf { gamma: f64 },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolverMode {
    /// SQP iterated to convergence.
    Sqp,
    /// Real-time iteration: one QP per control step.
    Rti,
}

/// Cost weights. Defaults are the study's: Q = diag(2,2,1,1,1,1e-5,1e-5), P = 10 Q,
/// R = 0.01 I, S = 100 R.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Weights {
    pub q: [f64; 7],
    pub terminal_scale: f64,
    pub r: [f64; 2],
    pub s: [f64; 2],
}

impl Default for Weights {
    fn default() -> Self {
        Weights {
            q: [2.0, 2.0, 1.0, 1.0, 1.0, 1e-5, 1e-5],
            terminal_scale: 10.0,
            r: [0.01, 0.01],
            s: [1.0, 1.0],
        }
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunPlan {
    pub mode: RunMode,
    pub master_seed: u64,
    /// The name the runs' random streams are keyed by, when it is not the plan's own:
    /// `paired true` gives the scenario's base name (without a sweep member's `[...]`),
    /// `paired "KEY"` the key. Plans with the same key and master seed see the same sampled
    /// scene and noise draws in run `i` (common random numbers), so they can be compared run
    /// by run (`crowdspec compare`). Default `None`: each plan has its own streams.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paired: Option<String>,
}

impl ScenarioPlan {
    /// The name the run's random streams are keyed by ([`crate::sim::seed`]): the pairing
    /// key of `paired`, else the plan's name.
    pub fn seed_name(&self) -> &str {
        self.runs.paired.as_deref().unwrap_or(&self.name)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum RunMode {
    Fixed {
        count: u32,
    },
    /// Wald SPRT per probability expectation, stopping when all are decided or at `max`.
    Sequential {
        max: u32,
    },
}

/// Predicates on a sampled scene (before simulation); a rejected sample is redrawn
/// and counted in the acceptance rate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Assumption {
    /// Every pedestrian present at t = 0 is at least this far (surface to surface) from the robot.
    MinStartClearance { distance_m: f64 },
    /// Every pedestrian's first position is at least this far from the robot's goal.
    MinGoalClearance { distance_m: f64 },
    /// Pedestrians present at t = 0 are pairwise at least this far apart (surface to surface).
    MinPedestrianSeparation { distance_m: f64 },
}

/// A verdict-bearing claim, decided per episode (see `spec/`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Expectation {
    /// Stable identifier, e.g. `collision`, `goal`, `clearance`, `time_to_goal_p90`.
    pub id: String,
    pub kind: ExpectationKind,
    /// Confidence level, e.g. 0.95.
    pub confidence: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ExpectationKind {
    /// P(episode has a collision of the kind `filter` selects) < `below`.
    CollisionProbability {
        below: f64,
        #[serde(default, skip_serializing_if = "CollisionFilter::is_any")]
        filter: CollisionFilter,
    },
    /// P(goal reached) >= `at_least`.
    GoalReached { at_least: f64 },
    /// P(min surface distance >= `distance_m`) >= `fraction`.
    MinDistance { distance_m: f64, fraction: f64 },
    /// The `quantile` of time to goal is at most `at_most_s` (episodes that miss the goal count as infinite).
    TimeToGoalQuantile { quantile: f64, at_most_s: f64 },
}

/// What an episode collided with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionWith {
    Pedestrian,
    /// A corridor wall, a room's boundary or an obstacle.
    Wall,
}

/// Who caused a collision (see `spec/` for the rule; a wall collision is the robot's).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CollisionBy {
    Robot,
    Pedestrian,
}

/// Which collisions a `collision` expectation counts (both `None`: every collision).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CollisionFilter {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub with: Option<CollisionWith>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub by: Option<CollisionBy>,
}

impl CollisionFilter {
    pub fn is_any(&self) -> bool {
        self.with.is_none() && self.by.is_none()
    }
    /// Whether a collision of kind `with`, caused by `by`, counts.
    pub fn matches(&self, with: CollisionWith, by: CollisionBy) -> bool {
        self.with.is_none_or(|w| w == with) && self.by.is_none_or(|b| b == by)
    }
}
