//! Reactive pedestrians: the crowd models that move pedestrians with a `behavior`
//! (social force, ORCA) one simulation step at a time.
//!
//! The episode loop ([`super::episode`]) owns the agents. Each step it
//! 1. sets every agent's `preferred_velocity` (its driver: toward the next waypoint of a
//!    scripted pedestrian, toward the recording a little ahead for a reactive replay) and
//!    the positions of the non-reactive agents (scripts and plain replays),
//! 2. calls [`step`] with what the pedestrians can see of the robot *now* (its disc and
//!    velocity at this step, never its plan),
//! 3. reads the new positions back.
//!
//! Everything is deterministic: agents are visited in slice order and no random number
//! is drawn here (per-run variation enters through the parameters, drawn by the sampler).

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::geometry::Segment;

pub mod bench;
pub mod calibrate;
pub mod grid;
pub mod guard;
pub mod orca;
pub mod orca_lp;
pub mod params;
pub mod social_force;
pub mod strips;
pub mod tracking;

pub use params::{CrowdParamError, ParamsFile, load_params, save_params};

/// Social force parameters of one pedestrian (SI units; see [`social_force`] for the
/// model, and its `Default` for the sources of each default).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SocialForceParams {
    /// Relaxation time toward the preferred velocity (s).
    pub tau_s: f64,
    /// Strength of the pedestrian-pedestrian (and pedestrian-robot) repulsion (m/s^2).
    pub a_m_s2: f64,
    /// Range of that repulsion (m).
    pub b_m: f64,
    /// Anisotropy: weight of interactions behind the pedestrian, in [0, 1].
    pub lambda: f64,
    /// Strength of the wall repulsion, at centre distance 0 from the wall (m/s^2).
    pub wall_a_m_s2: f64,
    /// Range of the wall repulsion, from the pedestrian's centre (m).
    pub wall_b_m: f64,
}

/// ORCA parameters of one pedestrian (see [`orca`] and its `Default` for the sources).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OrcaParams {
    /// Time horizon for other agents (s).
    pub time_horizon_s: f64,
    /// Time horizon for walls (s).
    pub wall_time_horizon_s: f64,
    /// Neighbours farther than this are ignored (m).
    pub neighbour_distance_m: f64,
}

/// How a reactive pedestrian moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Behavior {
    SocialForce(SocialForceParams),
    Orca(OrcaParams),
}

/// One pedestrian present at this step.
#[derive(Debug, Clone, PartialEq)]
pub struct Agent {
    pub position: Vector2<f64>,
    pub velocity: Vector2<f64>,
    pub radius_m: f64,
    /// Set by the driver before every step.
    pub preferred_velocity: Vector2<f64>,
    /// Speed the model never exceeds (m/s).
    pub max_speed_m_s: f64,
    /// `None`: not reactive (moved by its script or recording; an obstacle to the others).
    pub behavior: Option<Behavior>,
    /// Whether the robot is one of the agents it avoids.
    pub sees_robot: bool,
    /// Whether the other pedestrians are (false for a replay that reacts to the robot only).
    pub avoids_pedestrians: bool,
    /// A reactive replay's recording over this step; `None` for everyone else. The social
    /// force model then applies the walls' force as its change from the recorded position,
    /// `F_wall(p) - F_wall(recorded)` (see [`social_force`]).
    pub recorded: Option<RecordedPath>,
}

/// Where a replayed pedestrian's recording is over one step: at its start, and its
/// velocity until the next recorded position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordedPath {
    pub position: Vector2<f64>,
    pub velocity: Vector2<f64>,
}

impl RecordedPath {
    /// The recording between `now` (this step) and `next` (the next one, `dt_s` later).
    pub fn between(now: Vector2<f64>, next: Vector2<f64>, dt_s: f64) -> Self {
        RecordedPath {
            position: now,
            velocity: (next - now) / dt_s.max(1e-9),
        }
    }

    /// The recorded position `t_s` into the step.
    pub fn at(&self, t_s: f64) -> Vector2<f64> {
        self.position + self.velocity * t_s
    }
}

/// What the pedestrians see of the robot at this step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotDisc {
    pub position: Vector2<f64>,
    pub velocity: Vector2<f64>,
    pub radius_m: f64,
}

/// Advance the reactive agents by `dt_s`: new velocities from their behaviour, then
/// positions. Non-reactive agents are left as they are.
///
/// The update is synchronous: every reactive agent reacts to where the others are at the
/// start of the step, so the result does not depend on the order of the slice (beyond the
/// order of floating-point sums, which is fixed). Non-reactive agents and the robot stay
/// where the caller put them for the whole step. After its model, every reactive agent's
/// move passes the contact guard ([`guard`]): it never moves into overlap with a wall, nor
/// with another pedestrian when it `avoids_pedestrians` (guarded in slice order), nor,
/// when it `sees_robot`, within 1 mm of the path the robot sweeps over the step at its
/// present velocity ([`guard::RobotPath`]; the episode does move the robot meanwhile).
pub fn step(agents: &mut [Agent], robot: Option<&RobotDisc>, walls: &[Segment], dt_s: f64) {
    step_with(agents, robot, walls, dt_s, &StepOptions::default());
}

/// Options of [`step_with`]; the default is what [`step`] does.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepOptions {
    /// Apply the contact guard ([`guard`]). Off only to measure what the models do alone.
    pub contact_guard: bool,
}

impl Default for StepOptions {
    fn default() -> Self {
        StepOptions {
            contact_guard: true,
        }
    }
}

/// Buffers of a crowd's steps, kept by whoever steps the crowd and reused from step to
/// step so that a step allocates nothing once they have grown; nothing in them carries
/// over from one step to the next (the result of a step does not depend on them).
#[derive(Debug, Default)]
pub struct StepBuffers {
    orca: orca::OrcaBuffers,
    social: social_force::SfStep,
    bodies: Vec<guard::Body>,
}

/// [`step`] with explicit options.
pub fn step_with(
    agents: &mut [Agent],
    robot: Option<&RobotDisc>,
    walls: &[Segment],
    dt_s: f64,
    opts: &StepOptions,
) {
    step_in(
        &mut StepBuffers::default(),
        agents,
        robot,
        walls,
        dt_s,
        opts,
    );
}

/// [`step_with`] in the caller's buffers.
pub fn step_in(
    bufs: &mut StepBuffers,
    agents: &mut [Agent],
    robot: Option<&RobotDisc>,
    walls: &[Segment],
    dt_s: f64,
    opts: &StepOptions,
) {
    if !(dt_s > 0.0 && dt_s.is_finite()) {
        return;
    }
    orca::velocities(agents, robot, walls, dt_s, &mut bufs.orca);
    let path = robot.map(|r| guard::RobotPath::of(r, dt_s));
    let around = guard::Surroundings {
        robot: path.as_ref(),
        walls,
        contact_guard: opts.contact_guard,
    };
    social_force::advance(&mut bufs.social, agents, robot, &around, dt_s);
    let (orca, bodies) = (&bufs.orca.moves, &mut bufs.bodies);
    for (k, &(i, v)) in orca.moves.iter().enumerate() {
        let (from, near) = (agents[i].position, Some(orca.candidates(k)));
        let d = guard::guarded(agents, i, from, v * dt_s, &around, bodies, near);
        let a = &mut agents[i];
        a.velocity = d / dt_s;
        a.position += d;
    }
}

/// Slack on [`closing_in_step`] for rounding (m).
const REACH_SLACK_M: f64 = 1e-9;

/// How far two agents can close in on each other within a step of `dt_s` when one moves at
/// most `va` and the other at most `vb` (m/s; [`move_speed`]): each moves at most its
/// speed cap, and a non-reactive one not at all while the models move the others. Every
/// neighbour test of the models adds this to the sum of the two radii.
fn closing_in_step(va: f64, vb: f64, dt_s: f64) -> f64 {
    (va + vb) * dt_s + REACH_SLACK_M
}

/// The speed at which `b` may move while the models move the others (m/s): its speed cap
/// when it is reactive, 0 when it is not.
fn move_speed(b: &Agent) -> f64 {
    if b.behavior.is_some() {
        b.max_speed_m_s
    } else {
        0.0
    }
}

/// Preferred velocity of a pedestrian walking to `target` at `speed`: straight at it,
/// slowing so as not to overshoot within one step.
pub fn waypoint_velocity(
    position: Vector2<f64>,
    target: Vector2<f64>,
    speed_m_s: f64,
    dt_s: f64,
) -> Vector2<f64> {
    let d = target - position;
    let n = d.norm();
    if n < 1e-12 {
        return Vector2::zeros();
    }
    d / n * speed_m_s.min(n / dt_s)
}

/// Preferred velocity of a reactive replayed pedestrian at `position` whose recording is
/// at `recorded_now` at this step and at `recorded_next` one step (`dt_s`) later: the
/// recording's own velocity plus a pull back toward it (so an undisturbed pedestrian stays
/// on its recording, and one that stepped aside returns to it).
pub fn tracking_velocity(
    position: Vector2<f64>,
    recorded_now: Vector2<f64>,
    recorded_next: Vector2<f64>,
    dt_s: f64,
) -> Vector2<f64> {
    let dt = dt_s.max(1e-9);
    // The recording's velocity, plus the gap to the recording closed in one step: a
    // pedestrian on its recording keeps to it, one that stepped aside heads back at once
    // (the speed cap of its model limits how fast).
    (recorded_next - recorded_now) / dt + (recorded_now - position) / dt
}

/// A reactive pedestrian walks at most this many times its preferred speed (Helbing et al.
/// 2000 use `v_max = 1.3 v_0`).
pub const MAX_SPEED_FACTOR: f64 = 1.3;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tracking_keeps_to_the_recording_and_returns_to_it() {
        let (now, next) = (Vector2::new(1.0, 2.0), Vector2::new(1.5, 2.0));
        let on = tracking_velocity(now, now, next, 0.5);
        assert!((on - Vector2::new(1.0, 0.0)).norm() < 1e-12, "{on}");
        // 0.2 m to the side: the pull closes that gap within the step.
        let off = tracking_velocity(now + Vector2::new(0.0, 0.2), now, next, 0.5);
        assert!((off - Vector2::new(1.0, -0.4)).norm() < 1e-12, "{off}");
        // A waypoint closer than one step is reached, not overshot.
        let w = waypoint_velocity(Vector2::zeros(), Vector2::new(0.2, 0.0), 1.3, 0.4);
        assert!((w.x - 0.5).abs() < 1e-12, "{w}");
    }
}
