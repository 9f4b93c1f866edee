//! The documented schema of a `.crowd` file: every key of every block and every named
//! value (distributions, constraints, predictor kinds, ...), with a one-line signature
//! and its documentation. Hover, completion and the editor grammar's keyword lists read
//! this one table; a test checks that its keys are exactly the keys the checker accepts
//! (`tests/lsp/schema.rs`), so it cannot drift from the language. Units are documented
//! from [`crate::lang::units`] directly.

use crate::lang::ast::{Unit, UnitAtom};
use crate::lang::units;

/// One key of one block.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyDoc {
    /// The block it belongs in: `file` (top level), `scenario` (also `base`), `world`,
    /// `corridor`, `robot`, `limits`, `pedestrian`, `replay`, `social_force`, `orca`,
    /// `noise`, `predictor`, `planner` or `weights`.
    pub block: &'static str,
    pub key: &'static str,
    /// How the entry is written.
    pub signature: &'static str,
    /// What it means, with its default in brackets.
    pub doc: &'static str,
}

/// What a named value is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameKind {
    Distribution,
    Constraint,
    PredictorKind,
    ReplaySource,
    SolverMode,
    Expectation,
    Assumption,
    RunCount,
}

impl NameKind {
    pub fn describe(self) -> &'static str {
        match self {
            NameKind::Distribution => "distribution",
            NameKind::Constraint => "planner constraint",
            NameKind::PredictorKind => "predictor kind",
            NameKind::ReplaySource => "replay source",
            NameKind::SolverMode => "solver mode",
            NameKind::Expectation => "expectation",
            NameKind::Assumption => "assumption",
            NameKind::RunCount => "run count",
        }
    }
}

/// One named value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NameDoc {
    pub kind: NameKind,
    pub name: &'static str,
    pub signature: &'static str,
    pub doc: &'static str,
}

const fn k(
    block: &'static str,
    key: &'static str,
    signature: &'static str,
    doc: &'static str,
) -> KeyDoc {
    KeyDoc {
        block,
        key,
        signature,
        doc,
    }
}

/// Every key of every block.
pub const KEYS: &[KeyDoc] = &[
    k(
        "file",
        "crowdspec",
        "crowdspec 1",
        "The language-version line; the first line of every file.",
    ),
    k(
        "file",
        "import",
        "import \"other.crowd\" as NAME",
        "Load another file; its scenarios and bases are named `NAME.x`. The path is relative to this file.",
    ),
    k(
        "file",
        "scenario",
        "scenario NAME [extends OTHER] { ... }",
        "A scenario that is checked. `extends` starts from another scenario or base; entries it sets again need `override`.",
    ),
    k(
        "file",
        "base",
        "base NAME [extends OTHER] { ... }",
        "Shared settings that are not run on their own; scenarios extend them.",
    ),
    k(
        "scenario",
        "description",
        "description \"TEXT\"",
        "Free text shown in reports [none].",
    ),
    k(
        "scenario",
        "world",
        "world { ... }",
        "Walls, time step and time limit (required).",
    ),
    k(
        "scenario",
        "robot",
        "robot { ... }",
        "Start, goal, size and limits of the car-like robot (required).",
    ),
    k(
        "scenario",
        "pedestrian",
        "pedestrian NAME { ... }",
        "A scripted pedestrian or group walking through waypoints (repeatable).",
    ),
    k(
        "scenario",
        "replay",
        "replay NAME { ... }",
        "Pedestrians replayed from a data set (repeatable; needs the data directory).",
    ),
    k(
        "scenario",
        "noise",
        "noise NAME { ... }",
        "A noise model that pedestrians and replays name in their `noise [...]` (repeatable; an unused one is an error).",
    ),
    k(
        "scenario",
        "predictor",
        "predictor { ... }",
        "The forecaster the planner uses [cv].",
    ),
    k(
        "scenario",
        "planner",
        "planner { ... }",
        "The MPC planner: constraint, horizon, mode, weights.",
    ),
    k(
        "scenario",
        "runs",
        "runs N | runs sequential(max: N)",
        "A fixed number of Monte Carlo runs, or Wald's SPRT stopping at `max` (required; N in [1, 100000]).",
    ),
    k(
        "scenario",
        "seed",
        "seed S",
        "Master seed, an integer in [0, 2^64) [0].",
    ),
    k(
        "scenario",
        "paired",
        "paired true | false | \"KEY\"",
        "Common random numbers: `true` gives every member of this scenario's sweep the same scenes and noise per run, `\"KEY\"` every scenario with that key; compare them with `crowdspec compare` [false].",
    ),
    k(
        "scenario",
        "confidence",
        "confidence C",
        "Default confidence of the expectations, in (0, 1) [95 percent].",
    ),
    k(
        "scenario",
        "assume",
        "assume KIND VALUE",
        "A predicate on the sampled scene; rejected samples are redrawn (repeatable).",
    ),
    k(
        "scenario",
        "expect",
        "expect KIND ...",
        "A statistical claim over the runs (repeatable, at least one).",
    ),
    k(
        "scenario",
        "sweep",
        "sweep PATH in [v1, v2, ...]",
        "One scenario per value (the product over several sweeps), e.g. `sweep planner.horizon in [4, 8, 12]`.",
    ),
    k(
        "world",
        "corridor",
        "corridor { length L  width W }",
        "A corridor x in [0, L], y in [-W/2, W/2]. Exactly one of `corridor`, `room`, `open`.",
    ),
    k(
        "world",
        "room",
        "room [POINT, ...]",
        "A simple polygon of at least 3 fixed points, counter-clockwise.",
    ),
    k("world", "open", "open", "No walls (for replays)."),
    k(
        "world",
        "obstacle",
        "obstacle segment(A, B) | obstacle polygon([A, B, C, ...])",
        "A wall segment or a simple polygonal obstacle (repeatable).",
    ),
    k(
        "world",
        "dt",
        "dt T",
        "Control and simulation step, a time in (0, 5 s] [0.4 s].",
    ),
    k(
        "world",
        "time_limit",
        "time_limit T",
        "Episode time limit, a time in [dt, 3600 s] [30 s].",
    ),
    k(
        "corridor",
        "length",
        "length L",
        "Corridor length, a length > 0 (required).",
    ),
    k(
        "corridor",
        "width",
        "width W",
        "Corridor width, a length > 0 (required).",
    ),
    k(
        "robot",
        "start",
        "start (x, y)",
        "Start position, lengths or distributions (required).",
    ),
    k(
        "robot",
        "heading",
        "heading A",
        "Start heading, an angle or a distribution [0 rad].",
    ),
    k("robot", "goal", "goal (x, y)", "Goal position (required)."),
    k(
        "robot",
        "goal_tolerance",
        "goal_tolerance D",
        "The goal is reached when the centre is this close, a length > 0 [0.6 m].",
    ),
    k(
        "robot",
        "radius",
        "radius R",
        "Robot disc radius, a length > 0 [0.3 m].",
    ),
    k(
        "robot",
        "limits",
        "limits { ... }",
        "Model limits of the robot.",
    ),
    k(
        "limits",
        "max_force",
        "max_force F",
        "Largest driving force, a force > 0 [4 N].",
    ),
    k(
        "limits",
        "max_steer_rate",
        "max_steer_rate W",
        "Largest steering rate, an angular rate > 0 [54 deg/s].",
    ),
    k(
        "limits",
        "max_steer",
        "max_steer A",
        "Largest steering angle, an angle > 0 [0.5 rad].",
    ),
    k(
        "limits",
        "max_speed",
        "max_speed V",
        "Largest forward speed, a speed > 0 [1.5 m/s].",
    ),
    k(
        "limits",
        "max_reverse_speed",
        "max_reverse_speed V",
        "Largest reverse speed, a speed >= 0 [0 m/s].",
    ),
    k("limits", "mass", "mass M", "Robot mass, a mass > 0 [5 kg]."),
    k(
        "limits",
        "l_rear",
        "l_rear L",
        "Centre of mass to rear axle, a length > 0 [0.15 m].",
    ),
    k(
        "limits",
        "l_front",
        "l_front L",
        "Centre of mass to front axle, a length > 0 [0.15 m].",
    ),
    k(
        "pedestrian",
        "waypoints",
        "waypoints [(x, y), (x, y, wait: T), ...]",
        "The path, at least 2 points; the first is the start (required).",
    ),
    k(
        "pedestrian",
        "speed",
        "speed V",
        "Walking speed, a speed or a distribution [1.3 m/s].",
    ),
    k(
        "pedestrian",
        "start_time",
        "start_time T",
        "When the pedestrian appears, a time or a distribution [0 s].",
    ),
    k(
        "pedestrian",
        "count",
        "count N",
        "A group of N identical pedestrians, an integer >= 1 [1].",
    ),
    k(
        "pedestrian",
        "spacing",
        "spacing (dx, dy)",
        "Offset between successive group members, fixed lengths [(0 m, 0 m)].",
    ),
    k(
        "pedestrian",
        "radius",
        "radius R",
        "Disc radius, a length or a distribution [0.15 m].",
    ),
    k(
        "pedestrian",
        "noise",
        "noise [NAME, ...]",
        "Noise models applied to this pedestrian [none].",
    ),
    k(
        "pedestrian",
        "behavior",
        "behavior scripted | social_force | orca (parameters in an optional block)",
        "How the group moves: its script exactly, or reactively by a crowd model toward its next waypoint [scripted].",
    ),
    k(
        "pedestrian",
        "sees_robot",
        "sees_robot B",
        "Whether a reactive pedestrian avoids the robot (only with a reactive behavior) [true].",
    ),
    k(
        "social_force",
        "tau",
        "tau T",
        "Relaxation time toward the preferred velocity, a time or a distribution.",
    ),
    k(
        "social_force",
        "strength",
        "strength A",
        "Repulsion of pedestrians and the robot at contact, an acceleration.",
    ),
    k(
        "social_force",
        "range",
        "range B",
        "Decay length of that repulsion.",
    ),
    k(
        "social_force",
        "anisotropy",
        "anisotropy L",
        "Weight of what is behind the pedestrian, in [0, 1] (1: isotropic).",
    ),
    k(
        "social_force",
        "wall_strength",
        "wall_strength A",
        "Repulsion of the walls at contact, an acceleration.",
    ),
    k(
        "social_force",
        "wall_range",
        "wall_range B",
        "Decay length of the walls' repulsion.",
    ),
    k(
        "orca",
        "time_horizon",
        "time_horizon T",
        "How far ahead other agents are avoided, a time.",
    ),
    k(
        "orca",
        "wall_time_horizon",
        "wall_time_horizon T",
        "How far ahead walls are avoided, a time.",
    ),
    k(
        "orca",
        "neighbour_distance",
        "neighbour_distance D",
        "Agents farther away than this are ignored.",
    ),
    k(
        "replay",
        "source",
        "source ethucy(scene: S) | hermes(\"F\") | file(\"P\", dt: T)",
        "Where the trajectories come from (required).",
    ),
    k(
        "replay",
        "window_start",
        "window_start T",
        "Start of the replayed window in data time, a time or a distribution [0 s].",
    ),
    k(
        "replay",
        "window",
        "window T",
        "Window length, a time > 0 [the scenario's time limit].",
    ),
    k(
        "replay",
        "max_count",
        "max_count N",
        "Keep at most N pedestrians, drawn per run [all].",
    ),
    k(
        "replay",
        "offset",
        "offset (dx, dy)",
        "Translation of data coordinates, fixed lengths [(0 m, 0 m)].",
    ),
    k(
        "replay",
        "radius",
        "radius R",
        "Disc radius of the replayed pedestrians [0.15 m].",
    ),
    k(
        "replay",
        "noise",
        "noise [NAME, ...]",
        "Noise models applied to the replayed pedestrians [none].",
    ),
    k(
        "replay",
        "react",
        "react social_force | orca (parameters in an optional block)",
        "The recorded pedestrians follow their recording as a moving target and step aside for the robot [plain replay].",
    ),
    k(
        "replay",
        "sees_robot",
        "sees_robot B",
        "Whether reactive replayed pedestrians avoid the robot (only with react) [true].",
    ),
    k(
        "replay",
        "avoid_pedestrians",
        "avoid_pedestrians B",
        "Whether reactive replayed pedestrians also avoid each other (only with react) [false].",
    ),
    k(
        "noise",
        "initial_position",
        "initial_position SD",
        "Standard deviation of the start position, each axis, once per run (m).",
    ),
    k(
        "noise",
        "speed",
        "speed SD",
        "Standard deviation of the walking speed, once per run (m/s).",
    ),
    k(
        "noise",
        "heading",
        "heading SD",
        "Standard deviation of the heading, once per run (rad).",
    ),
    k(
        "noise",
        "path_deviation",
        "path_deviation SD",
        "Lateral random walk, per step (m).",
    ),
    k(
        "noise",
        "sensing",
        "sensing SD",
        "Noise of the observed positions, each axis, per step (m).",
    ),
    k(
        "noise",
        "missed_detection",
        "missed_detection P",
        "Probability in [0, 1) that an observation is missed.",
    ),
    k(
        "predictor",
        "kind",
        "kind cv | kalman | kalman(measurement_noise: L) | oracle | ensemble(model: \"DIR\")",
        "The forecaster [cv].",
    ),
    k(
        "predictor",
        "stochastic",
        "stochastic true | false",
        "`false` forecasts the mean only (covariance zero) [true].",
    ),
    k(
        "predictor",
        "horizon",
        "horizon N",
        "Forecast horizon in steps of `dt`, an integer >= 1 [12].",
    ),
    k(
        "predictor",
        "calibrated",
        "calibrated true | false",
        "Apply the model's conformal calibration [false].",
    ),
    k(
        "planner",
        "constraint",
        "constraint hard | hard(sigma: k) | chance(delta) | cbf(gamma)",
        "How pedestrians constrain the MPC [cbf(0.3)].",
    ),
    k(
        "planner",
        "horizon",
        "horizon N",
        "MPC horizon in steps, an integer >= 1 [12].",
    ),
    k(
        "planner",
        "mode",
        "mode sqp | rti",
        "Converged SQP or one real-time iteration per step [sqp].",
    ),
    k(
        "planner",
        "max_pedestrians",
        "max_pedestrians N",
        "Pedestrians in the QP, the nearest first, an integer >= 1 [8].",
    ),
    k(
        "planner",
        "weights",
        "weights { q [...]  terminal_scale x  r [...]  s [...] }",
        "Cost weights [the study's].",
    ),
    k(
        "weights",
        "q",
        "q [7 numbers]",
        "State weights, diag Q [2, 2, 1, 1, 1, 1e-5, 1e-5].",
    ),
    k(
        "weights",
        "terminal_scale",
        "terminal_scale x",
        "Terminal weight P = x Q [10].",
    ),
    k(
        "weights",
        "r",
        "r [2 numbers]",
        "Input weights, diag R [0.01, 0.01].",
    ),
    k(
        "weights",
        "s",
        "s [2 numbers]",
        "Input-rate weights, diag S [100 R].",
    ),
];

const fn n(
    kind: NameKind,
    name: &'static str,
    signature: &'static str,
    doc: &'static str,
) -> NameDoc {
    NameDoc {
        kind,
        name,
        signature,
        doc,
    }
}

use NameKind::*;

/// Every named value.
pub const NAMES: &[NameDoc] = &[
    n(
        Distribution,
        "uniform",
        "uniform(low, high)",
        "Uniform on [low, high], low < high.",
    ),
    n(
        Distribution,
        "normal",
        "normal(mean, std)",
        "Normal, std > 0 (not for fields that must be positive).",
    ),
    n(
        Distribution,
        "truncated_normal",
        "truncated_normal(mean, std, low, high)",
        "Normal conditioned on [low, high], low < high.",
    ),
    n(
        Distribution,
        "choice",
        "choice((w1, v1), (w2, v2), ...)",
        "Weighted choice of fixed values; weights > 0, normalised to sum 1.",
    ),
    n(
        Constraint,
        "hard",
        "hard | hard(sigma: k)",
        "Keep out of the mean prediction inflated by k standard deviations [k = 1].",
    ),
    n(
        Constraint,
        "chance",
        "chance(delta)",
        "Collision probability below delta per step and pedestrian, delta in (0, 1).",
    ),
    n(
        Constraint,
        "cbf",
        "cbf(gamma)",
        "Discrete control barrier function with decay gamma in (0, 1].",
    ),
    n(
        PredictorKind,
        "cv",
        "cv",
        "Constant velocity from the last two observations.",
    ),
    n(
        PredictorKind,
        "kalman",
        "kalman",
        "Constant-velocity Kalman filter over the noisy observations; `kalman(measurement_noise: L)` adds the scenario's sensing noise L (m, per axis) to the fitted measurement noise.",
    ),
    n(
        PredictorKind,
        "oracle",
        "oracle",
        "The pedestrians' true future (an upper bound).",
    ),
    n(
        PredictorKind,
        "ensemble",
        "ensemble(model: \"DIR\")",
        "A trained deep ensemble; DIR relative to this file or a parent directory.",
    ),
    n(
        ReplaySource,
        "ethucy",
        "ethucy(scene: S [, file: \"F\"])",
        "An ETH/UCY scene: eth, hotel, univ, zara1, zara2.",
    ),
    n(
        ReplaySource,
        "hermes",
        "hermes(\"F\")",
        "A HERMES file `<data_dir>/hermes/F.txt`.",
    ),
    n(
        ReplaySource,
        "file",
        "file(\"P\", dt: T [, unit: L])",
        "A generic `frame id x y` file relative to this file.",
    ),
    n(
        SolverMode,
        "sqp",
        "sqp",
        "Sequential quadratic programming to convergence.",
    ),
    n(
        SolverMode,
        "rti",
        "rti",
        "One real-time iteration per control step.",
    ),
    n(
        Expectation,
        "collision",
        "expect collision below P",
        "P(an episode has a collision) < P.",
    ),
    n(
        Expectation,
        "goal_reached",
        "expect goal_reached at_least P",
        "P(the goal is reached before the time limit and any collision) >= P.",
    ),
    n(
        Expectation,
        "min_distance",
        "expect min_distance at_least D fraction Q",
        "P(minimum surface distance to any pedestrian >= D) >= Q.",
    ),
    n(
        Expectation,
        "time_to_goal",
        "expect time_to_goal quantile Q at_most T",
        "The Q-quantile of time to goal (a miss is infinite) is at most T.",
    ),
    n(
        Assumption,
        "start_clearance",
        "assume start_clearance D",
        "Every pedestrian present at t = 0 is at least D from the robot.",
    ),
    n(
        Assumption,
        "goal_clearance",
        "assume goal_clearance D",
        "Every pedestrian's first position is at least D from the goal.",
    ),
    n(
        Assumption,
        "pedestrian_separation",
        "assume pedestrian_separation D",
        "Pedestrians present at t = 0 are pairwise at least D apart.",
    ),
    n(
        RunCount,
        "sequential",
        "runs sequential(max: N)",
        "Wald's SPRT per probability expectation, stopping at N runs at most.",
    ),
];

/// The keys of one block.
pub fn keys_of(block: &str) -> impl Iterator<Item = &'static KeyDoc> + '_ {
    KEYS.iter().filter(move |d| d.block == block)
}

/// The documentation of `key` in `block`.
pub fn key(block: &str, key: &str) -> Option<&'static KeyDoc> {
    KEYS.iter().find(|d| d.block == block && d.key == key)
}

/// The documentation of a named value, preferring `kind` when a name has several.
pub fn name(name: &str, kind: Option<NameKind>) -> Option<&'static NameDoc> {
    let mut it = NAMES.iter().filter(|d| d.name == name);
    match kind {
        Some(kd) => NAMES
            .iter()
            .find(|d| d.name == name && d.kind == kd)
            .or_else(|| it.next()),
        None => it.next(),
    }
}

/// The named values of one kind.
pub fn names_of(kind: NameKind) -> impl Iterator<Item = &'static NameDoc> {
    NAMES.iter().filter(move |d| d.kind == kind)
}

/// The kind of value the entry `key` of `block` takes by name, if any; otherwise values
/// are quantities or distributions.
pub fn value_kind(block: &str, key: &str) -> Option<NameKind> {
    Some(match (block, key) {
        ("planner", "constraint") => Constraint,
        ("predictor", "kind") => PredictorKind,
        ("replay", "source") => ReplaySource,
        ("planner", "mode") => SolverMode,
        ("scenario", "expect") => Expectation,
        ("scenario", "assume") => Assumption,
        ("scenario", "runs") => RunCount,
        _ => return None,
    })
}

/// The block that the entry `key` of `block` opens (`scenario` for `base`).
pub fn child_block(block: &str, key: &str) -> Option<&'static str> {
    let found = KEYS
        .iter()
        .find(|d| d.block == block && d.key == key && d.signature.contains('{'))?;
    Some(if found.key == "base" {
        "scenario"
    } else {
        found.key
    })
}

/// Markdown documentation of a unit expression (`m/s^2`), from [`units::resolve`].
pub fn unit_doc(unit: &Unit) -> Option<String> {
    let (factor, dim) = units::resolve(unit).ok()?;
    let text = crate::lang::format::unit_text(unit);
    let value = if factor == 1.0 {
        String::new()
    } else {
        format!("; 1 {text} = {}{}", trim_float(factor), si_unit(dim))
    };
    Some(format!("`{text}`: {}{value}", dim.describe()))
}

/// Documentation of the unit atom `name` alone (`deg`).
pub fn unit_atom_doc(name: &str) -> Option<String> {
    unit_doc(&Unit {
        atoms: vec![UnitAtom {
            divide: false,
            name: name.to_string(),
            power: 1,
        }]
        .into(),
        span: Default::default(),
    })
}

/// The SI unit of a dimension, with a leading space (`" rad/s"`; empty when dimensionless).
fn si_unit(dim: units::Dim) -> String {
    let names = ["m", "s", "kg", "rad"];
    let part = |p: i32, n: &str| {
        if p == 1 {
            n.to_string()
        } else {
            format!("{n}^{p}")
        }
    };
    let up: Vec<String> = (0..4)
        .filter(|&i| dim.0[i] > 0)
        .map(|i| part(dim.0[i], names[i]))
        .collect();
    let down: Vec<String> = (0..4)
        .filter(|&i| dim.0[i] < 0)
        .map(|i| part(-dim.0[i], names[i]))
        .collect();
    match (up.is_empty(), down.is_empty()) {
        (true, true) => String::new(),
        (false, true) => format!(" {}", up.join(" ")),
        (true, false) => format!(" 1/{}", down.join("/")),
        (false, false) => format!(" {}/{}", up.join(" "), down.join("/")),
    }
}

fn trim_float(x: f64) -> String {
    let s = format!("{x:.6}");
    s.trim_end_matches('0').trim_end_matches('.').to_string()
}

/// Markdown hover text of a key.
pub fn key_markdown(d: &KeyDoc) -> String {
    format!("```crowd\n{}\n```\n{}", d.signature, d.doc)
}

/// Markdown hover text of a named value.
pub fn name_markdown(d: &NameDoc) -> String {
    format!(
        "```crowd\n{}\n```\n{} ({})",
        d.signature,
        d.doc,
        d.kind.describe()
    )
}
