//! Optimal reciprocal collision avoidance (van den Berg, Guy, Lin & Manocha 2011) through
//! `dodgy_2d`, the maintained Rust port of RVO2.
//!
//! Each reactive ORCA agent picks the velocity closest to its preferred one that keeps it
//! clear of its neighbours for `time_horizon_s` and of the walls for `wall_time_horizon_s`
//! (a linear program over velocity half-planes, speed capped at `max_speed_m_s`), then
//! holds it for the step. How the pieces map onto `dodgy_2d`:
//!
//! - Avoidance responsibility: a reactive neighbour that avoids pedestrians shares the
//!   avoidance half and half (ORCA's reciprocity); a non-reactive pedestrian and the robot
//!   do not react, so the reactive agent takes all of it (responsibility 0 for them).
//! - Reciprocity, and why it is not left to `dodgy_2d`: since its commit b824f3b (2023,
//!   "Add an avoidance weight to agents", still so in 0.5.5) `dodgy_2d` applies the
//!   responsibility share only when the relative velocity is already inside the velocity
//!   obstacle; outside it each agent takes the whole correction `u`, where ORCA (and RVO2)
//!   has each take `u / 2`. Two reactive agents then both use up all the slack and can
//!   enter each other's velocity obstacle: 20 agents swapping across a circle overlapped by
//!   up to 0.35 m (radius 0.25 m, step 0.4 s; 0.02 m even at 0.1 s). So the share is
//!   applied here: a sharing neighbour is passed to `dodgy_2d` with responsibility 0 and
//!   its velocity moved by `-u / 2` ([`vo_correction`], RVO2's projection onto the
//!   velocity obstacle). The velocity obstacle is convex, so the moved relative velocity
//!   has the same closest boundary point, and `dodgy_2d`'s half-plane becomes exactly
//!   ORCA's (point `v + u / 2`, same normal), inside and outside the obstacle.
//! - Neighbours: the [`MAX_NEIGHBOURS`] nearest pedestrians within `neighbour_distance_m`
//!   (RVO2's `maxNeighbors`), plus the robot whenever the agent `sees_robot`, whatever its
//!   distance: the robot is the one neighbour never dropped.
//! - Walls: each [`Segment`] is a two-vertex closed obstacle (solid on both sides, as in
//!   RVO2), kept when it is within reach of the agent in `wall_time_horizon_s`; the
//!   obstacle margin is the agent's radius.
//! - Precision: `dodgy_2d` works in `f32` (glam), so positions are taken relative to the
//!   first ORCA agent of the step before the conversion, and results converted back.
//! - Determinism: `dodgy_2d` draws a random direction (thread-local RNG) only when two
//!   agents overlap with exactly the relative velocity that would bring their centres
//!   together in one step; a neighbour whose centre coincides with the agent's is
//!   therefore moved by [`COINCIDENT_NUDGE_M`] along a direction fixed by the two indices,
//!   so that case is never passed to it. No other randomness is involved.

use std::borrow::Cow;

use dodgy_2d::{Agent as DAgent, AvoidanceOptions, Obstacle, Vec2};
use nalgebra::Vector2;

use super::{Agent, Behavior, OrcaParams, RobotDisc};
use crate::sim::geometry::Segment;

/// Most pedestrians an agent considers (RVO2's `maxNeighbors`; CrowdNav uses 10 too).
pub const MAX_NEIGHBOURS: usize = 10;
/// Added to every radius inside ORCA (m), as CrowdNav's ORCA does (`radius + 0.01`), so
/// that rounding in the `f32` half-planes keeps the discs apart rather than in contact.
pub const SAFETY_MARGIN_M: f64 = 0.01;
/// Offset given to a neighbour whose centre coincides with the agent's (m).
pub const COINCIDENT_NUDGE_M: f64 = 1e-4;

impl Default for OrcaParams {
    /// Defaults of the ORCA baseline of CrowdNav (Chen, Liu, Kreiss & Alahi 2019), the
    /// common reference in crowd navigation: `time_horizon_s` = 5 s,
    /// `wall_time_horizon_s` = 5 s, `neighbour_distance_m` = 10 m (with 10 neighbours,
    /// [`MAX_NEIGHBOURS`]).
    fn default() -> Self {
        OrcaParams {
            time_horizon_s: 5.0,
            wall_time_horizon_s: 5.0,
            neighbour_distance_m: 10.0,
        }
    }
}

/// The scene of one step in `dodgy_2d`'s terms, relative to `origin`.
struct OrcaStep {
    origin: Vector2<f64>,
    obstacles: Vec<Obstacle>,
}

fn f32v(v: Vector2<f64>) -> Vec2 {
    Vec2::new(v.x as f32, v.y as f32)
}

/// New velocities of the ORCA agents, from the state at the start of the step, as
/// `(index, velocity)`; nothing is moved here.
pub(super) fn velocities(
    agents: &[Agent],
    robot: Option<&RobotDisc>,
    walls: &[Segment],
    dt_s: f64,
) -> Vec<(usize, Vector2<f64>)> {
    let is_orca = |a: &Agent| matches!(a.behavior, Some(Behavior::Orca(_)));
    let Some(first) = agents.iter().find(|a| is_orca(a)) else {
        return Vec::new();
    };
    let st = OrcaStep::new(first.position, walls);
    let mut out = Vec::new();
    for (i, a) in agents.iter().enumerate() {
        if let Some(Behavior::Orca(p)) = a.behavior {
            out.push((i, st.velocity(agents, i, &p, robot, walls, dt_s)));
        }
    }
    out
}

impl OrcaStep {
    fn new(origin: Vector2<f64>, walls: &[Segment]) -> Self {
        let obstacles = walls
            .iter()
            .map(|w| Obstacle::Closed {
                vertices: vec![f32v(w.a - origin), f32v(w.b - origin)],
            })
            .collect();
        OrcaStep { origin, obstacles }
    }

    fn velocity(
        &self,
        agents: &[Agent],
        i: usize,
        p: &OrcaParams,
        robot: Option<&RobotDisc>,
        walls: &[Segment],
        dt_s: f64,
    ) -> Vector2<f64> {
        let a = &agents[i];
        let me = DAgent {
            position: f32v(a.position - self.origin),
            velocity: f32v(a.velocity),
            radius: (a.radius_m + SAFETY_MARGIN_M) as f32,
            avoidance_responsibility: 1.0,
        };
        let mut neighbours = self.neighbours(agents, i, p, dt_s);
        if let Some(r) = robot.filter(|_| a.sees_robot) {
            let mut pos = r.position;
            if (pos - a.position).norm() < COINCIDENT_NUDGE_M {
                pos = a.position + Vector2::new(COINCIDENT_NUDGE_M, 0.0);
            }
            neighbours.push(Cow::Owned(DAgent {
                position: f32v(pos - self.origin),
                velocity: f32v(r.velocity),
                radius: (r.radius_m + SAFETY_MARGIN_M) as f32,
                avoidance_responsibility: 0.0,
            }));
        }
        let reach = p.wall_time_horizon_s * a.max_speed_m_s + a.radius_m;
        let obstacles: Vec<Cow<'_, Obstacle>> = walls
            .iter()
            .zip(&self.obstacles)
            .filter(|(w, _)| w.distance(&a.position) <= reach)
            .map(|(_, o)| Cow::Borrowed(o))
            .collect();
        let options = AvoidanceOptions {
            obstacle_margin: (a.radius_m + SAFETY_MARGIN_M) as f32,
            time_horizon: p.time_horizon_s as f32,
            obstacle_time_horizon: p.wall_time_horizon_s as f32,
        };
        let v = me.compute_avoiding_velocity(
            &neighbours,
            &obstacles,
            f32v(a.preferred_velocity),
            a.max_speed_m_s as f32,
            dt_s as f32,
            &options,
        );
        let v = Vector2::new(f64::from(v.x), f64::from(v.y));
        // The f32 speed cap may exceed the f64 one by an ulp.
        let s = v.norm();
        if s > a.max_speed_m_s {
            v * (a.max_speed_m_s / s)
        } else {
            v
        }
    }

    /// The nearest pedestrians of agent `i` within its neighbour distance.
    fn neighbours(
        &self,
        agents: &[Agent],
        i: usize,
        p: &OrcaParams,
        dt_s: f64,
    ) -> Vec<Cow<'static, DAgent>> {
        let a = &agents[i];
        if !a.avoids_pedestrians {
            return Vec::new();
        }
        let mut near: Vec<(f64, usize)> = agents
            .iter()
            .enumerate()
            .filter(|&(j, _)| j != i)
            .map(|(j, b)| ((b.position - a.position).norm(), j))
            .filter(|&(d, _)| d <= p.neighbour_distance_m)
            .collect();
        let order = |x: &(f64, usize), y: &(f64, usize)| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1));
        if near.len() > MAX_NEIGHBOURS {
            near.select_nth_unstable_by(MAX_NEIGHBOURS, order);
            near.truncate(MAX_NEIGHBOURS);
        }
        near.sort_unstable_by(order);
        near.into_iter()
            .map(|(d, j)| {
                let b = &agents[j];
                let mut pos = b.position;
                if d < COINCIDENT_NUDGE_M {
                    let sign = if j > i { 1.0 } else { -1.0 };
                    pos = a.position + Vector2::new(sign * COINCIDENT_NUDGE_M, 0.0);
                }
                let mut vel = b.velocity;
                if b.behavior.is_some() && b.avoids_pedestrians {
                    let rel_vel = a.velocity - b.velocity;
                    let r = a.radius_m + b.radius_m + 2.0 * SAFETY_MARGIN_M;
                    vel -=
                        vo_correction(pos - a.position, rel_vel, r, p.time_horizon_s, dt_s) * 0.5;
                }
                Cow::Owned(DAgent {
                    position: f32v(pos - self.origin),
                    velocity: f32v(vel),
                    radius: (b.radius_m + SAFETY_MARGIN_M) as f32,
                    avoidance_responsibility: 0.0,
                })
            })
            .collect()
    }
}

/// ORCA's `u` (van den Berg et al. 2011; RVO2's `Agent::computeNewVelocity`): the smallest
/// change of the relative velocity `rel_vel` (agent minus neighbour) that takes it to the
/// boundary of the velocity obstacle of a neighbour at `rel_pos` (neighbour minus agent),
/// sum of radii `r`, horizon `tau`; when the two already overlap, the obstacle is the one
/// of the next step `dt`.
pub fn vo_correction(
    rel_pos: Vector2<f64>,
    rel_vel: Vector2<f64>,
    r: f64,
    tau: f64,
    dt: f64,
) -> Vector2<f64> {
    let dist2 = rel_pos.norm_squared();
    let r2 = r * r;
    if dist2 <= r2 {
        // Overlap: project onto the cut-off circle of one step.
        let w = rel_vel - rel_pos / dt;
        let n = w.norm();
        let normal = if n > 0.0 {
            w / n
        } else {
            Vector2::new(1.0, 0.0)
        };
        return normal * (r / dt) - w;
    }
    let w = rel_vel - rel_pos / tau;
    let w2 = w.norm_squared();
    let dot = w.dot(&rel_pos);
    if dot < 0.0 && dot * dot > r2 * w2 {
        // Project onto the cut-off circle.
        let n = w.norm();
        let normal = if n > 0.0 {
            w / n
        } else {
            Vector2::new(1.0, 0.0)
        };
        return normal * (r / tau) - w;
    }
    // Project onto the nearer leg of the cone.
    let leg = (dist2 - r2).sqrt();
    let side = if rel_pos.perp(&w) >= 0.0 { 1.0 } else { -1.0 };
    let dir = (rel_pos * (leg * side) + Vector2::new(-rel_pos.y, rel_pos.x) * r) / dist2;
    rel_vel.dot(&dir) * dir - rel_vel
}
