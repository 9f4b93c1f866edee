//! Reactive replays without a robot: how far the pedestrians drift from their recording.
//!
//! Every recorded pedestrian becomes a reactive agent driven by [`tracking_velocity`]
//! (toward its recording one step ahead) and moved by its crowd model; with no robot in the
//! scene it should reproduce the recording. [`replay_displacement`] measures the mean and
//! largest distance between simulated and recorded positions, over every step of every
//! pedestrian after its first.

use nalgebra::Vector2;
use serde::Serialize;

use super::{Agent, Behavior, RecordedPath, StepBuffers, StepOptions, step_in, tracking_velocity};
use crate::data::Scene;
use crate::sim::geometry::Segment;

/// Settings of a replay measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplaySettings {
    /// Pedestrian disc radius (m); the language's default pedestrian radius.
    pub radius_m: f64,
    /// Speed cap of the reactive pedestrians (m/s): above any walking speed in the data, so
    /// that a pedestrian that stepped aside can catch up with its recording.
    pub max_speed_m_s: f64,
    /// Whether the replayed pedestrians also avoid each other (not only the robot).
    pub avoids_pedestrians: bool,
}

impl Default for ReplaySettings {
    fn default() -> Self {
        ReplaySettings {
            radius_m: 0.15,
            max_speed_m_s: 3.0,
            avoids_pedestrians: false,
        }
    }
}

/// Displacement between simulated and recorded positions.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct Displacement {
    /// Pedestrians simulated.
    pub pedestrians: usize,
    /// Positions compared.
    pub points: usize,
    /// Mean distance over all compared positions (m).
    pub mean_m: f64,
    /// Largest distance (m).
    pub max_m: f64,
}

/// Running sums of a [`Displacement`], merged in a fixed order.
#[derive(Debug, Clone, Copy, Default)]
pub struct DisplacementSum {
    pub pedestrians: usize,
    pub points: usize,
    pub sum_m: f64,
    pub max_m: f64,
}

impl DisplacementSum {
    pub fn add(&mut self, d: f64) {
        self.points += 1;
        self.sum_m += d;
        self.max_m = self.max_m.max(d);
    }
    pub fn merge(&mut self, o: &DisplacementSum) {
        self.pedestrians += o.pedestrians;
        self.points += o.points;
        self.sum_m += o.sum_m;
        self.max_m = self.max_m.max(o.max_m);
    }
    pub fn finish(&self) -> Displacement {
        Displacement {
            pedestrians: self.pedestrians,
            points: self.points,
            mean_m: if self.points > 0 {
                self.sum_m / self.points as f64
            } else {
                0.0
            },
            max_m: self.max_m,
        }
    }
}

pub(crate) fn v2(p: [f64; 2]) -> Vector2<f64> {
    Vector2::new(p[0], p[1])
}

/// Replay every pedestrian of `scene` reactively with `behavior`, no robot, among `walls`.
pub fn replay_displacement(
    scene: &Scene,
    behavior: Behavior,
    walls: &[Segment],
    s: &ReplaySettings,
) -> DisplacementSum {
    let dt = scene.dt_s;
    let mut state: Vec<Option<(Vector2<f64>, Vector2<f64>)>> = vec![None; scene.tracks.len()];
    let mut sum = DisplacementSum::default();
    let mut agents = Vec::new();
    let mut index = Vec::new();
    let mut bufs = StepBuffers::default();
    for k in 0..scene.num_steps().saturating_sub(1) {
        agents.clear();
        index.clear();
        for (t, track) in scene.tracks.iter().enumerate() {
            let (Some(now), Some(next)) = (track.at(k), track.at(k + 1)) else {
                continue;
            };
            let (now, next) = (v2(now), v2(next));
            let (p, v) = *state[t].get_or_insert_with(|| {
                sum.pedestrians += 1;
                (now, (next - now) / dt)
            });
            agents.push(Agent {
                position: p,
                velocity: v,
                radius_m: s.radius_m,
                preferred_velocity: tracking_velocity(p, now, next, dt),
                max_speed_m_s: s.max_speed_m_s,
                behavior: Some(behavior),
                sees_robot: true,
                avoids_pedestrians: s.avoids_pedestrians,
                recorded: Some(RecordedPath::between(now, next, dt)),
            });
            index.push((t, next));
        }
        step_in(
            &mut bufs,
            &mut agents,
            None,
            walls,
            dt,
            &StepOptions::default(),
        );
        for (a, &(t, next)) in agents.iter().zip(&index) {
            state[t] = Some((a.position, a.velocity));
            sum.add((a.position - next).norm());
        }
    }
    sum
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::Track;
    use crate::sim::crowd::SocialForceParams;

    /// One pedestrian walking at 1.3 m/s along `y`, `gap_m` from a wall at `x = 0`, 30
    /// steps of 0.4 s.
    fn beside_a_wall(gap_m: f64) -> (Scene, Vec<Segment>) {
        let positions = (0..30).map(|k| [gap_m, -6.0 + 0.52 * k as f64]).collect();
        let scene = Scene {
            name: "beside a wall".into(),
            dt_s: 0.4,
            tracks: vec![Track {
                id: 1,
                start_step: 0,
                positions,
            }],
        };
        let wall = Segment {
            a: Vector2::new(0.0, -20.0),
            b: Vector2::new(0.0, 20.0),
        };
        (scene, vec![wall])
    }

    #[test]
    fn a_social_force_replay_beside_a_wall_keeps_to_its_recording() {
        // At 0.3 m from the wall its force is 50 exp(-1.5) = 11 m/s^2: applied whole, it
        // pushes the pedestrian off a recording that already keeps that distance.
        let sf = Behavior::SocialForce(SocialForceParams::default());
        for gap in [0.3, 0.5, 1.0] {
            let (scene, walls) = beside_a_wall(gap);
            let d = replay_displacement(&scene, sf, &walls, &ReplaySettings::default());
            let d = d.finish();
            assert_eq!(d.points, 29);
            assert!(d.max_m < 1e-9, "gap {gap} m: {d:?}");
        }
    }
}
