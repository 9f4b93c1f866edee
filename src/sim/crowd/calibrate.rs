//! Fitting the crowd models to recorded crowds.
//!
//! Each recorded pedestrian in turn is simulated from its recorded start (position and
//! first velocity) toward its recorded end point, at its recorded mean speed
//! ([`waypoint_velocity`]), among the other recorded pedestrians at their recorded
//! positions (non-reactive, so it takes all of the avoidance) and the corridor walls. The
//! error is the mean distance between simulated and recorded positions over every step of
//! every pedestrian (the average displacement error). The main parameters are fitted by
//! minimising it with a Nelder–Mead simplex on their logarithms (a logit for the
//! anisotropy), starting at the defaults; everything is deterministic.
//!
//! Constant velocity from the first recorded velocity is the baseline.

use nalgebra::Vector2;
use rayon::prelude::*;
use serde::Serialize;

use super::params::ParamsFile;
use super::tracking::{Displacement, DisplacementSum, v2};
use super::{
    Agent, Behavior, OrcaParams, SocialForceParams, StepBuffers, StepOptions, step_in,
    waypoint_velocity,
};
use crate::data::{Scene, Track};
use crate::sim::geometry::Segment;

/// One recorded scene with its walls.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub name: String,
    pub scene: Scene,
    pub walls: Vec<Segment>,
}

/// Which model to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelKind {
    SocialForce,
    Orca,
}

/// Settings of a calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrationSettings {
    /// Pedestrian disc radius (m) of the simulated and the recorded pedestrians.
    pub radius_m: f64,
    /// Speed cap of the simulated pedestrian (m/s).
    pub max_speed_m_s: f64,
    /// Tracks shorter than this many steps are left out (too short to show interaction).
    pub min_track_steps: usize,
    /// Objective evaluations of the simplex search at most.
    pub max_evaluations: usize,
    /// Initial simplex size, in the log of each parameter.
    pub initial_step: f64,
    /// The search stops when the simplex's objective values span less than this (m).
    pub tolerance_m: f64,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        CalibrationSettings {
            radius_m: 0.15,
            max_speed_m_s: 3.0,
            min_track_steps: 5,
            max_evaluations: 80,
            initial_step: 0.5,
            tolerance_m: 1e-4,
        }
    }
}

/// The result of a calibration.
#[derive(Debug, Clone, Serialize)]
pub struct Fit {
    pub model: &'static str,
    pub fitted: ParamsFile,
    pub default: ParamsFile,
    pub fitted_error: Displacement,
    pub default_error: Displacement,
    pub constant_velocity_error: Displacement,
    /// Walking straight to the recorded end at the recorded mean speed, no interaction.
    pub straight_error: Displacement,
    pub evaluations: usize,
}

/// The walls of a HERMES corridor file: `x = 0` and `x = W` for `|y| <= 4 m`, with the
/// width `W` read from the file name (`*-300-*`: 3.0 m, `*-360-*`: 3.6 m; see the data's
/// SOURCE.md). Within `|y| <= 4 m` every recorded position lies between them; beyond,
/// the recordings reach into the entrance areas. `None` for a name without a width.
pub fn hermes_walls(name: &str) -> Option<Vec<Segment>> {
    let width_cm: f64 = name.split('-').nth(1)?.parse().ok()?;
    let w = width_cm / 100.0;
    let wall = |x: f64| Segment {
        a: Vector2::new(x, -4.0),
        b: Vector2::new(x, 4.0),
    };
    Some(vec![wall(0.0), wall(w)])
}

fn velocity_at(track: &Track, k: usize, dt: f64) -> Vector2<f64> {
    match (
        track.at(k),
        track.at(k + 1),
        k.checked_sub(1).and_then(|j| track.at(j)),
    ) {
        (Some(a), Some(b), _) => (v2(b) - v2(a)) / dt,
        (Some(a), None, Some(p)) => (v2(a) - v2(p)) / dt,
        _ => Vector2::zeros(),
    }
}

/// The tracks a calibration simulates.
fn usable(d: &Dataset, s: &CalibrationSettings) -> Vec<usize> {
    (0..d.scene.tracks.len())
        .filter(|&t| d.scene.tracks[t].positions.len() >= s.min_track_steps.max(2))
        .collect()
}

/// Simulate track `t` of `d` toward its end among the others; the summed error.
fn one_pedestrian(d: &Dataset, t: usize, b: Behavior, s: &CalibrationSettings) -> DisplacementSum {
    let dt = d.scene.dt_s;
    let me = &d.scene.tracks[t];
    let rec = &me.positions;
    let goal = v2(rec[rec.len() - 1]);
    let path: f64 = rec.windows(2).map(|w| (v2(w[1]) - v2(w[0])).norm()).sum();
    let speed = path / ((rec.len() - 1) as f64 * dt);
    let mut p = v2(rec[0]);
    let mut v = velocity_at(me, me.start_step, dt);
    let mut sum = DisplacementSum {
        pedestrians: 1,
        ..DisplacementSum::default()
    };
    let mut agents = Vec::new();
    let mut bufs = StepBuffers::default();
    for k in me.start_step..me.end_step() - 1 {
        agents.clear();
        agents.push(Agent {
            position: p,
            velocity: v,
            radius_m: s.radius_m,
            preferred_velocity: waypoint_velocity(p, goal, speed, dt),
            max_speed_m_s: s.max_speed_m_s,
            behavior: Some(b),
            sees_robot: true,
            avoids_pedestrians: true,
            recorded: None,
        });
        for (o, other) in d.scene.tracks.iter().enumerate() {
            if let (true, Some(q)) = (o != t, other.at(k)) {
                agents.push(Agent {
                    position: v2(q),
                    velocity: velocity_at(other, k, dt),
                    radius_m: s.radius_m,
                    preferred_velocity: Vector2::zeros(),
                    max_speed_m_s: s.max_speed_m_s,
                    behavior: None,
                    sees_robot: false,
                    avoids_pedestrians: false,
                    recorded: None,
                });
            }
        }
        step_in(
            &mut bufs,
            &mut agents,
            None,
            &d.walls,
            dt,
            &StepOptions::default(),
        );
        p = agents[0].position;
        v = agents[0].velocity;
        sum.add((p - v2(rec[k + 1 - me.start_step])).norm());
    }
    sum
}

/// Average displacement error of `behavior` over every usable track of `data` (tracks in
/// parallel, summed in a fixed order).
pub fn goal_displacement(data: &[Dataset], b: Behavior, s: &CalibrationSettings) -> Displacement {
    let jobs: Vec<(usize, usize)> = data
        .iter()
        .enumerate()
        .flat_map(|(i, d)| usable(d, s).into_iter().map(move |t| (i, t)))
        .collect();
    let parts: Vec<DisplacementSum> = jobs
        .par_iter()
        .map(|&(i, t)| one_pedestrian(&data[i], t, b, s))
        .collect();
    let mut total = DisplacementSum::default();
    for p in &parts {
        total.merge(p);
    }
    total.finish()
}

/// Constant velocity from the first recorded velocity, on the same tracks.
pub fn constant_velocity_displacement(data: &[Dataset], s: &CalibrationSettings) -> Displacement {
    let mut total = DisplacementSum::default();
    for d in data {
        for t in usable(d, s) {
            let rec = &d.scene.tracks[t].positions;
            let (p0, v) = (v2(rec[0]), (v2(rec[1]) - v2(rec[0])) / d.scene.dt_s);
            total.pedestrians += 1;
            for (j, q) in rec.iter().enumerate().skip(1) {
                total.add((p0 + v * (j as f64 * d.scene.dt_s) - v2(*q)).norm());
            }
        }
    }
    total.finish()
}

/// The fitted parameters of each model, as a point in the search space and back.
fn encode(kind: ModelKind) -> Vec<f64> {
    match kind {
        ModelKind::SocialForce => {
            let p = SocialForceParams::default();
            let logit = (p.lambda / (1.0 - p.lambda)).ln();
            vec![p.tau_s.ln(), p.a_m_s2.ln(), p.b_m.ln(), logit]
        }
        ModelKind::Orca => {
            let p = OrcaParams::default();
            vec![p.time_horizon_s.ln(), p.wall_time_horizon_s.ln()]
        }
    }
}

/// The parameters at point `x` (clamped into the valid ranges).
fn decode(kind: ModelKind, x: &[f64]) -> ParamsFile {
    let e = |v: f64, lo: f64, hi: f64| v.exp().clamp(lo, hi);
    match kind {
        ModelKind::SocialForce => ParamsFile::SocialForce(SocialForceParams {
            tau_s: e(x[0], 0.05, 10.0),
            a_m_s2: e(x[1], 0.01, 200.0),
            b_m: e(x[2], 0.01, 10.0),
            lambda: 1.0 / (1.0 + (-x[3]).exp()),
            ..SocialForceParams::default()
        }),
        ModelKind::Orca => ParamsFile::Orca(OrcaParams {
            time_horizon_s: e(x[0], 0.1, 30.0),
            wall_time_horizon_s: e(x[1], 0.1, 30.0),
            ..OrcaParams::default()
        }),
    }
}

/// A social force pedestrian that feels nothing and follows its preferred velocity at
/// once: the straight walk to the end point.
fn straight() -> Behavior {
    Behavior::SocialForce(SocialForceParams {
        tau_s: 1e-3,
        a_m_s2: 0.0,
        wall_a_m_s2: 0.0,
        ..SocialForceParams::default()
    })
}

/// Fit `kind` to `data`.
pub fn calibrate(data: &[Dataset], kind: ModelKind, s: &CalibrationSettings) -> Fit {
    let objective = |x: &[f64]| goal_displacement(data, decode(kind, x).behavior(), s).mean_m;
    let x0 = encode(kind);
    let (best, evaluations) = nelder_mead(objective, &x0, s);
    let fitted = decode(kind, &best);
    let default = decode(kind, &x0);
    Fit {
        model: match kind {
            ModelKind::SocialForce => "social_force",
            ModelKind::Orca => "orca",
        },
        fitted,
        default,
        fitted_error: goal_displacement(data, fitted.behavior(), s),
        default_error: goal_displacement(data, default.behavior(), s),
        constant_velocity_error: constant_velocity_displacement(data, s),
        straight_error: goal_displacement(data, straight(), s),
        evaluations,
    }
}

/// Nelder–Mead (reflection 1, expansion 2, contraction 1/2, shrink 1/2) from `x0` with an
/// axis simplex of `s.initial_step`; returns the best point and the evaluations used.
pub fn nelder_mead(
    f: impl Fn(&[f64]) -> f64,
    x0: &[f64],
    s: &CalibrationSettings,
) -> (Vec<f64>, usize) {
    let n = x0.len();
    let mut simplex: Vec<(Vec<f64>, f64)> = Vec::with_capacity(n + 1);
    simplex.push((x0.to_vec(), f(x0)));
    for i in 0..n {
        let mut x = x0.to_vec();
        x[i] += s.initial_step;
        let fx = f(&x);
        simplex.push((x, fx));
    }
    let mut evals = n + 1;
    let towards = |a: &[f64], b: &[f64], t: f64| -> Vec<f64> {
        a.iter().zip(b).map(|(a, b)| a + t * (b - a)).collect()
    };
    while evals < s.max_evaluations {
        simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
        if simplex[n].1 - simplex[0].1 < s.tolerance_m {
            break;
        }
        let centroid: Vec<f64> = (0..n)
            .map(|j| simplex[..n].iter().map(|p| p.0[j]).sum::<f64>() / n as f64)
            .collect();
        let worst = simplex[n].clone();
        let reflected = towards(&centroid, &worst.0, -1.0);
        let fr = f(&reflected);
        evals += 1;
        if fr < simplex[0].1 {
            let expanded = towards(&centroid, &worst.0, -2.0);
            let fe = f(&expanded);
            evals += 1;
            simplex[n] = if fe < fr {
                (expanded, fe)
            } else {
                (reflected, fr)
            };
        } else if fr < simplex[n - 1].1 {
            simplex[n] = (reflected, fr);
        } else {
            let contracted = towards(&centroid, &worst.0, 0.5);
            let fc = f(&contracted);
            evals += 1;
            if fc < worst.1 {
                simplex[n] = (contracted, fc);
            } else {
                let best = simplex[0].0.clone();
                for p in simplex.iter_mut().skip(1) {
                    p.0 = towards(&best, &p.0, 0.5);
                    p.1 = f(&p.0);
                    evals += 1;
                }
            }
        }
    }
    simplex.sort_by(|a, b| a.1.total_cmp(&b.1));
    (simplex[0].0.clone(), evals)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nelder_mead_finds_the_minimum_of_a_quadratic() {
        let s = CalibrationSettings {
            max_evaluations: 400,
            tolerance_m: 1e-12,
            ..CalibrationSettings::default()
        };
        let f = |x: &[f64]| (x[0] - 1.0).powi(2) + 3.0 * (x[1] + 0.5).powi(2);
        let (x, _) = nelder_mead(f, &[0.0, 0.0], &s);
        assert!(
            (x[0] - 1.0).abs() < 1e-4 && (x[1] + 0.5).abs() < 1e-4,
            "{x:?}"
        );
    }

    #[test]
    fn hermes_walls_follow_the_file_name() {
        let w = hermes_walls("bo-360-050-050").expect("width");
        assert_eq!(w[1].a.x, 3.6);
        assert!(hermes_walls("H").is_none());
    }
}
