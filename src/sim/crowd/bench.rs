//! `crowdspec bench crowd`: the speed of one crowd step, and what the contact guard does.
//!
//! - Speed: 50 reactive pedestrians walking both ways in a 3 m wide, 20 m long corridor
//!   (two wall segments), one model at a time, timed step by step on the calling thread
//!   (one core). A pedestrian that leaves one end re-enters at the other, so the density
//!   stays put.
//! - Contact study: one pedestrian, from a random start 1.5-5 m from a robot standing still
//!   at the origin, walks toward a random goal behind it (within 0.3 m of the line through
//!   the robot) at a random speed of 0.8-2.5 m/s, for 20 s; with and without the guard.

use std::time::Instant;

use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use super::{
    Agent, Behavior, RobotDisc, StepBuffers, StepOptions, step_in, step_with, waypoint_velocity,
};
use crate::sim::geometry::Segment;

/// Corridor of the speed bench (m).
const CORRIDOR_LENGTH_M: f64 = 20.0;
const CORRIDOR_WIDTH_M: f64 = 3.0;
/// Preferred walking speed of the bench pedestrians (m/s; Weidmann's 1.34 m/s rounded).
const WALK_SPEED_M_S: f64 = 1.3;

/// Timing of one model.
#[derive(Debug, Clone, Serialize)]
pub struct SpeedRow {
    pub model: &'static str,
    pub pedestrians: usize,
    pub walls: usize,
    pub steps: usize,
    pub median_us: f64,
    pub p95_us: f64,
}

/// The corridor's two walls.
pub fn corridor_walls() -> Vec<Segment> {
    let h = CORRIDOR_WIDTH_M / 2.0;
    [h, -h]
        .iter()
        .map(|&y| Segment {
            a: Vector2::new(-CORRIDOR_LENGTH_M / 2.0, y),
            b: Vector2::new(CORRIDOR_LENGTH_M / 2.0, y),
        })
        .collect()
}

/// `n` pedestrians on a grid in the corridor, alternate ones walking left and right.
pub fn corridor_crowd(b: Behavior, n: usize) -> Vec<Agent> {
    let rows = 4;
    let cols = n.div_ceil(rows);
    (0..n)
        .map(|k| {
            let x = -CORRIDOR_LENGTH_M / 2.0 + (k / rows) as f64 * CORRIDOR_LENGTH_M / cols as f64;
            let y = -1.05 + (k % rows) as f64 * 0.7;
            let dir = if k % 2 == 0 { 1.0 } else { -1.0 };
            Agent {
                position: Vector2::new(x + 0.2, y),
                velocity: Vector2::new(dir * WALK_SPEED_M_S, 0.0),
                radius_m: 0.2,
                preferred_velocity: Vector2::new(dir * WALK_SPEED_M_S, 0.0),
                max_speed_m_s: 2.0,
                behavior: Some(b),
                sees_robot: true,
                avoids_pedestrians: true,
                recorded: None,
            }
        })
        .collect()
}

/// Each agent walks along the corridor in its direction `dirs` (+1 or -1): one past the end
/// re-enters at the other, and its preferred velocity points 5 m beyond the end.
fn steer_along_corridor(agents: &mut [Agent], dirs: &[f64], dt_s: f64) {
    for (a, &dir) in agents.iter_mut().zip(dirs) {
        let end = CORRIDOR_LENGTH_M / 2.0;
        if a.position.x * dir > end {
            a.position.x -= dir * CORRIDOR_LENGTH_M;
        }
        let target = Vector2::new(dir * (end + 5.0), a.position.y);
        a.preferred_velocity = waypoint_velocity(a.position, target, WALK_SPEED_M_S, dt_s);
    }
}

/// Time `steps` steps of `n` pedestrians of `b` in the corridor.
pub fn time_steps(b: Behavior, n: usize, steps: usize, dt_s: f64) -> SpeedRow {
    let walls = corridor_walls();
    let mut agents = corridor_crowd(b, n);
    let dirs: Vec<f64> = agents
        .iter()
        .map(|a| a.preferred_velocity.x.signum())
        .collect();
    let mut times = Vec::with_capacity(steps);
    let mut bufs = StepBuffers::default();
    for _ in 0..steps {
        steer_along_corridor(&mut agents, &dirs, dt_s);
        let t0 = Instant::now();
        step_in(
            &mut bufs,
            &mut agents,
            None,
            &walls,
            dt_s,
            &StepOptions::default(),
        );
        times.push(t0.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(f64::total_cmp);
    let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    SpeedRow {
        model: model_name(&b),
        pedestrians: n,
        walls: walls.len(),
        steps,
        median_us: q(0.5),
        p95_us: q(0.95),
    }
}

pub fn model_name(b: &Behavior) -> &'static str {
    match b {
        Behavior::SocialForce(_) => "social_force",
        Behavior::Orca(_) => "orca",
    }
}

/// Result of the contact study for one model and guard setting.
#[derive(Debug, Clone, Serialize)]
pub struct ContactRow {
    pub model: &'static str,
    pub guard: bool,
    pub draws: usize,
    /// Draws in which the pedestrian's disc overlapped the robot's at some step.
    pub in_contact: usize,
    /// Smallest surface gap over all draws and steps (m; negative = overlap).
    pub min_gap_m: f64,
    /// Draws that ended within 0.1 m of their goal.
    pub arrived: usize,
}

/// The contact study (see the module documentation).
pub fn contact_study(b: Behavior, guard: bool, seed: u64, draws: usize, dt_s: f64) -> ContactRow {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let robot = RobotDisc {
        position: Vector2::zeros(),
        velocity: Vector2::zeros(),
        radius_m: 0.3,
    };
    let opts = StepOptions {
        contact_guard: guard,
    };
    let mut row = ContactRow {
        model: model_name(&b),
        guard,
        draws,
        in_contact: 0,
        min_gap_m: f64::INFINITY,
        arrived: 0,
    };
    for _ in 0..draws {
        let a: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let start = Vector2::new(a.cos(), a.sin()) * rng.random_range(1.5..5.0);
        let side = Vector2::new(-a.sin(), a.cos()) * rng.random_range(-0.3..0.3);
        let goal = -start * rng.random_range(0.5..1.5) + side;
        let speed: f64 = rng.random_range(0.8..2.5);
        let mut agents = [Agent {
            position: start,
            velocity: (goal - start).normalize() * speed,
            radius_m: 0.2,
            preferred_velocity: Vector2::zeros(),
            max_speed_m_s: speed,
            behavior: Some(b),
            sees_robot: true,
            avoids_pedestrians: true,
            recorded: None,
        }];
        let mut gap = f64::INFINITY;
        for _ in 0..(20.0 / dt_s).ceil() as usize {
            agents[0].preferred_velocity = waypoint_velocity(agents[0].position, goal, speed, dt_s);
            step_with(&mut agents, Some(&robot), &[], dt_s, &opts);
            gap = gap.min((agents[0].position - robot.position).norm() - 0.2 - robot.radius_m);
        }
        row.in_contact += usize::from(gap < 0.0);
        row.min_gap_m = row.min_gap_m.min(gap);
        row.arrived += usize::from((agents[0].position - goal).norm() < 0.1);
    }
    row
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::crowd::{OrcaParams, RecordedPath, SocialForceParams};

    /// FNV-1a over the bits of every agent's position and velocity.
    fn fold(h: &mut u64, agents: &[Agent]) {
        for a in agents {
            for x in [a.position.x, a.position.y, a.velocity.x, a.velocity.y] {
                for byte in x.to_bits().to_le_bytes() {
                    *h = (*h ^ u64::from(byte)).wrapping_mul(0x0100_0000_01b3);
                }
            }
        }
    }

    /// The corridor crowd of the speed bench, mixed: every third agent social force, every
    /// fifth not reactive, some blind to the robot or to the others, one a reactive
    /// replay; a robot walks up the corridor through them.
    fn mixed_crowd(n: usize) -> Vec<Agent> {
        let sf = Behavior::SocialForce(SocialForceParams::default());
        let orca = Behavior::Orca(OrcaParams::default());
        let mut agents = corridor_crowd(orca, n);
        for (k, a) in agents.iter_mut().enumerate() {
            if k % 3 == 0 {
                a.behavior = Some(sf);
            }
            if k % 5 == 0 {
                a.behavior = None;
            }
            a.sees_robot = k % 7 != 0;
            a.avoids_pedestrians = k % 11 != 0;
            a.radius_m = 0.18 + 0.01 * (k % 4) as f64;
        }
        agents[1].recorded = Some(RecordedPath {
            position: agents[1].position,
            velocity: agents[1].preferred_velocity,
        });
        agents
    }

    /// Bits of `steps` steps of `agents` in the corridor with a robot walking along it.
    fn trajectory_hash(mut agents: Vec<Agent>, steps: usize) -> u64 {
        let dt_s = 0.4;
        let walls = corridor_walls();
        let dirs: Vec<f64> = agents
            .iter()
            .map(|a| a.preferred_velocity.x.signum())
            .collect();
        let mut bufs = StepBuffers::default();
        let mut h = 0xcbf2_9ce4_8422_2325_u64;
        for s in 0..steps {
            let robot = RobotDisc {
                position: Vector2::new(-9.0 + 0.5 * s as f64 * dt_s, 0.1),
                velocity: Vector2::new(0.5, 0.0),
                radius_m: 0.3,
            };
            steer_along_corridor(&mut agents, &dirs, dt_s);
            let opts = StepOptions::default();
            step_in(&mut bufs, &mut agents, Some(&robot), &walls, dt_s, &opts);
            fold(&mut h, &agents);
        }
        h
    }

    /// The crowd steps give the same bits as when these hashes were recorded (commit
    /// c36be6d, before the speed-ups of the neighbour search): a pure speed-up keeps them.
    #[test]
    fn the_bench_crowds_move_bit_for_bit_as_recorded() {
        let sf = Behavior::SocialForce(SocialForceParams::default());
        let orca = Behavior::Orca(OrcaParams::default());
        let got = [
            trajectory_hash(corridor_crowd(sf, 50), 60),
            trajectory_hash(corridor_crowd(orca, 50), 60),
            trajectory_hash(mixed_crowd(50), 60),
        ];
        let recorded = [
            0xd369_d1a0_2732_8538,
            0x06ff_2d6f_f773_b729,
            0xe277_00bd_e9f4_e0da,
        ];
        assert_eq!(got, recorded, "{got:#x?}");
    }
}
