//! One closed-loop episode: observe (noisy, last [`HISTORY_STEPS`] positions), predict,
//! plan, step the robot's dynamics, move the pedestrians, measure. Ends at the goal, at a
//! collision (centre distance below the sum of radii) or at the time limit.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::{Matrix2, Vector2};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::geometry::Walls;
use super::sample::{ReplayData, SampleError, SampledScene, episode_steps, sample_scene};
use super::seed::{STREAM_NOISE_BASE, stream_rng};
use crate::plan::{HalfPlane, Input, PlanRequest, Planner, SolveStatus, State};
use crate::predict::{Forecast, Observation, PredictError, Predictor};
use crate::scenario::{PredictorKind, ScenarioPlan};

/// The predictor sees at most this many observed positions per pedestrian (the study's 8).
pub const HISTORY_STEPS: usize = 8;
/// The study's safety distance (surface to surface).
pub const SAFETY_DISTANCE_M: f64 = 0.2;
/// Proxemics (Hall): intimate and personal space, surface to surface.
pub const INTIMATE_M: f64 = 0.45;
pub const PERSONAL_M: f64 = 1.2;

/// Robot dynamics `x' = f(x, u, dt)` (the real stack uses `plan::dynamics::rk4_step`).
pub type Dynamics = dyn Fn(&State, &Input, f64) -> State + Send + Sync;
/// Makes a fresh planner for one episode (a planner keeps its warm start); an error is a
/// planner that cannot be set up (reported as a run error).
pub type PlannerFactory = dyn Fn() -> Result<Box<dyn Planner>, String> + Send + Sync;

/// The prediction + planning stack an episode runs.
#[derive(Clone)]
pub struct Stack {
    pub predictor: Arc<dyn Predictor>,
    pub planner: Arc<PlannerFactory>,
    pub dynamics: Arc<Dynamics>,
}

/// Why an episode ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    Goal,
    Collision,
    TimeLimit,
}

/// Wall-clock figures of an episode. They vary between machines and runs, so they are
/// kept apart from the deterministic metrics (never part of verdicts or golden files).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Timing {
    pub solve_ms_mean: f64,
    pub solve_ms_median: f64,
    pub solve_ms_p95: f64,
    pub solve_ms_max: f64,
    /// Predict + plan + simulate, per control step.
    pub step_ms_median: f64,
}

/// Per-episode metrics (all deterministic given the seed, except [`Timing`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMetrics {
    pub end: EndReason,
    pub goal_reached: bool,
    pub collision: bool,
    /// The study's success: goal reached, no collision, never closer than 0.2 m, in time.
    pub success: bool,
    /// Minimum surface-to-surface distance to any pedestrian (negative = overlap); `None`
    /// when no pedestrian was ever present.
    pub min_distance_m: Option<f64>,
    pub time_below_safety_s: f64,
    pub time_intimate_s: f64,
    pub time_personal_s: f64,
    pub path_length_m: f64,
    pub time_to_goal_s: Option<f64>,
    /// Control steps run.
    pub steps: u32,
    pub fallbacks: u32,
    /// Steps whose status was not `Solved`.
    pub unsolved_steps: u32,
    /// Minimum clearance to walls / obstacles (surface; negative = through a wall).
    pub min_wall_clearance_m: Option<f64>,
    /// Scene draws until the assumptions held.
    pub scene_attempts: u32,
    pub timing: Timing,
}

/// A run that could not be completed (reported as ERROR, never dropped).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EpisodeError {
    #[error("scene sampling: {0}")]
    Sample(#[from] SampleError),
    #[error("predictor at step {step}: {source}")]
    Predict { step: usize, source: PredictError },
    #[error("non-finite robot state at step {step}")]
    NonFinite { step: usize },
    #[error("non-finite planner input at step {step}")]
    NonFiniteInput { step: usize },
    #[error("planner set-up: {0}")]
    Planner(String),
}

/// What [`run_episode`] records for pictures (only when asked).
#[derive(Debug, Clone, Default)]
pub struct Trace {
    pub dt_s: f64,
    pub robot_radius_m: f64,
    pub goal: [f64; 2],
    /// Robot state at steps `0..=steps`.
    pub robot: Vec<State>,
    /// Ground-truth pedestrians at each step: `(id, position, radius)`.
    pub pedestrians: Vec<Vec<(u64, Vector2<f64>, f64)>>,
    /// Forecast used at each control step.
    pub forecasts: Vec<Forecast>,
    /// Planned robot states at each control step.
    pub plans: Vec<Vec<State>>,
    /// Wall time of each control step (predict + plan + simulate), milliseconds.
    pub step_ms: Vec<f64>,
}

fn empty_forecast(steps: usize, dt_s: f64) -> Forecast {
    Forecast::new(dt_s, steps, vec![], vec![], vec![])
}

fn quantile_sorted(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i.min(v.len() - 1)]
}

/// Run episode `run` of `plan` with `stack`. `trace`, when given, receives the pictures' data.
pub fn run_episode(
    plan: &ScenarioPlan,
    replay: &ReplayData,
    stack: &Stack,
    run: u32,
    trace: Option<&mut Trace>,
) -> Result<EpisodeMetrics, EpisodeError> {
    let scene = sample_scene(plan, replay, run)?;
    simulate(plan, &scene, stack, run, trace)
}

/// Simulate an already sampled scene.
pub fn simulate(
    plan: &ScenarioPlan,
    scene: &SampledScene,
    stack: &Stack,
    run: u32,
    mut trace: Option<&mut Trace>,
) -> Result<EpisodeMetrics, EpisodeError> {
    let dt = plan.world.dt_s;
    let steps = episode_steps(plan);
    let horizon = plan.predictor.horizon_steps as usize;
    let r_robot = plan.robot.radius_m;
    let walls = Walls::new(&plan.world, r_robot);
    let goal = Vector2::new(scene.goal[0], scene.goal[1]);
    let oracle = matches!(plan.predictor.kind, PredictorKind::Oracle);
    // Sensing draws continue the noise models' streams after the scene draws; a fresh
    // sub-stream (offset 1 << 32) keeps them independent of how many scene draws there were.
    let mut sense_rngs: Vec<ChaCha8Rng> = (0..plan.noise.len())
        .map(|i| {
            stream_rng(
                plan.runs.master_seed,
                &plan.name,
                run,
                (1u64 << 32) + STREAM_NOISE_BASE + i as u64,
            )
        })
        .collect();
    let mut planner = (stack.planner)().map_err(EpisodeError::Planner)?;
    let [sx, sy, sh] = scene.robot_start;
    let mut x = State::from_column_slice(&[sx, sy, sh, 0.0, 0.0, 0.0, 0.0]);
    // Observed positions per pedestrian per step since it entered (None = missed).
    let mut observed: Vec<Vec<Option<Vector2<f64>>>> =
        scene.pedestrians.iter().map(|_| Vec::new()).collect();

    let mut m = EpisodeMetrics {
        end: EndReason::TimeLimit,
        goal_reached: false,
        collision: false,
        success: false,
        min_distance_m: None,
        time_below_safety_s: 0.0,
        time_intimate_s: 0.0,
        time_personal_s: 0.0,
        path_length_m: 0.0,
        time_to_goal_s: None,
        steps: 0,
        fallbacks: 0,
        unsolved_steps: 0,
        min_wall_clearance_m: None,
        scene_attempts: scene.attempts,
        timing: Timing::default(),
    };
    let mut solve_ms = Vec::with_capacity(steps);
    let mut step_ms = Vec::with_capacity(steps);
    let mut half_planes: Vec<HalfPlane> = Vec::new();

    if let Some(t) = trace.as_deref_mut() {
        t.dt_s = dt;
        t.robot_radius_m = r_robot;
        t.goal = scene.goal;
    }

    // Measure the state at `step`; returns true on collision.
    let measure =
        |step: usize, x: &State, m: &mut EpisodeMetrics, trace: Option<&mut Trace>| -> bool {
            let p = Vector2::new(x[0], x[1]);
            let mut dmin: Option<f64> = None;
            let mut collided = false;
            let mut peds = Vec::new();
            for ped in &scene.pedestrians {
                if let Some(q) = ped.at(step) {
                    let centre = (p - q).norm();
                    if centre < r_robot + ped.radius_m {
                        collided = true;
                    }
                    let d = centre - r_robot - ped.radius_m;
                    dmin = Some(dmin.map_or(d, |v| v.min(d)));
                    peds.push((ped.id, q, ped.radius_m));
                }
            }
            if let Some(d) = dmin {
                m.min_distance_m = Some(m.min_distance_m.map_or(d, |v| v.min(d)));
                if d < SAFETY_DISTANCE_M {
                    m.time_below_safety_s += dt;
                }
                if d < INTIMATE_M {
                    m.time_intimate_s += dt;
                }
                if d < PERSONAL_M {
                    m.time_personal_s += dt;
                }
            }
            if let Some(c) = walls.clearance(&p, r_robot) {
                m.min_wall_clearance_m = Some(m.min_wall_clearance_m.map_or(c, |v| v.min(c)));
            }
            if let Some(t) = trace {
                t.robot.push(*x);
                t.pedestrians.push(peds);
            }
            collided
        };

    let mut collided = measure(0, &x, &mut m, trace.as_deref_mut());
    let mut reached = (Vector2::new(x[0], x[1]) - goal).norm() <= plan.robot.goal_tolerance_m;
    let mut step = 0;
    while step < steps && !collided && !reached {
        let t0 = Instant::now();
        // Observe.
        let mut obs = Vec::new();
        let mut radii = Vec::new();
        for (i, ped) in scene.pedestrians.iter().enumerate() {
            let Some(truth) = ped.at(step) else { continue };
            let mut z = truth;
            let mut missed = false;
            for &k in &ped.noise {
                let s = scene.sensing[k];
                let rng = &mut sense_rngs[k];
                if s.std_m > 0.0 {
                    z.x += s.std_m * rng.sample::<f64, _>(StandardNormal);
                    z.y += s.std_m * rng.sample::<f64, _>(StandardNormal);
                }
                if s.missed > 0.0 && rng.random::<f64>() < s.missed {
                    missed = true;
                }
            }
            let hist = &mut observed[i];
            hist.push(if missed { None } else { Some(z) });
            if missed {
                continue;
            }
            let positions = history(hist);
            let future = oracle.then(|| {
                (1..=horizon)
                    .map(|k| {
                        ped.at(step + k)
                            .unwrap_or(ped.positions[ped.positions.len() - 1])
                    })
                    .collect()
            });
            obs.push(Observation {
                id: ped.id,
                positions,
                future,
            });
            radii.push(ped.radius_m);
        }
        // Predict.
        let forecast = if obs.is_empty() {
            empty_forecast(horizon, dt)
        } else {
            let f = stack
                .predictor
                .predict(&obs, horizon, dt)
                .map_err(|source| EpisodeError::Predict { step, source })?;
            if plan.predictor.stochastic {
                f
            } else {
                f.deterministic()
            }
        };
        // Plan.
        let p = Vector2::new(x[0], x[1]);
        walls.half_planes(&p, r_robot, &mut half_planes);
        let request = PlanRequest {
            x0: x,
            goal,
            forecast: &forecast,
            pedestrian_radius_m: &radii,
            half_planes: &half_planes,
            wall_segments: &[],
        };
        let out = planner.step(&request);
        if !out.input.iter().all(|v| v.is_finite()) {
            return Err(EpisodeError::NonFiniteInput { step });
        }
        solve_ms.push(out.solve_time_s * 1e3);
        if out.status == SolveStatus::Fallback {
            m.fallbacks += 1;
        }
        if out.status != SolveStatus::Solved {
            m.unsolved_steps += 1;
        }
        // Simulate.
        let next = (stack.dynamics)(&x, &out.input, dt);
        if !next.iter().all(|v| v.is_finite()) {
            return Err(EpisodeError::NonFinite { step });
        }
        if let Some(t) = trace.as_deref_mut() {
            t.forecasts.push(forecast);
            t.plans.push(out.plan);
        }
        m.path_length_m += (Vector2::new(next[0], next[1]) - p).norm();
        x = next;
        step += 1;
        collided = measure(step, &x, &mut m, trace.as_deref_mut());
        reached = (Vector2::new(x[0], x[1]) - goal).norm() <= plan.robot.goal_tolerance_m;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        step_ms.push(ms);
        if let Some(t) = trace.as_deref_mut() {
            t.step_ms.push(ms);
        }
    }
    m.steps = step as u32;
    m.collision = collided;
    m.goal_reached = reached && !collided;
    m.end = if collided {
        EndReason::Collision
    } else if reached {
        EndReason::Goal
    } else {
        EndReason::TimeLimit
    };
    if m.goal_reached {
        m.time_to_goal_s = Some(step as f64 * dt);
    }
    m.success = m.goal_reached && m.time_below_safety_s == 0.0;
    solve_ms.sort_by(f64::total_cmp);
    step_ms.sort_by(f64::total_cmp);
    if !solve_ms.is_empty() {
        m.timing = Timing {
            solve_ms_mean: solve_ms.iter().sum::<f64>() / solve_ms.len() as f64,
            solve_ms_median: quantile_sorted(&solve_ms, 0.5),
            solve_ms_p95: quantile_sorted(&solve_ms, 0.95),
            solve_ms_max: solve_ms[solve_ms.len() - 1],
            step_ms_median: quantile_sorted(&step_ms, 0.5),
        };
    }
    Ok(m)
}

/// The last [`HISTORY_STEPS`] steps of a pedestrian's observations as evenly spaced
/// positions: gaps (missed detections) between two observations are filled by linear
/// interpolation (past data only), missing steps before the first observation in the
/// window are dropped.
fn history(hist: &[Option<Vector2<f64>>]) -> Vec<Vector2<f64>> {
    let start = hist.len().saturating_sub(HISTORY_STEPS);
    let window = &hist[start..];
    let Some(first) = window.iter().position(Option::is_some) else {
        return Vec::new();
    };
    let mut out: Vec<Vector2<f64>> = Vec::with_capacity(window.len() - first);
    let mut last_i = first;
    let mut last = window[first].unwrap_or_default();
    out.push(last);
    for (i, z) in window.iter().enumerate().skip(first + 1) {
        if let Some(z) = z {
            let gap = i - last_i;
            for g in 1..gap {
                out.push(last + (z - last) * (g as f64 / gap as f64));
            }
            out.push(*z);
            last = *z;
            last_i = i;
        }
    }
    out
}

/// Mean of a 2x2 covariance's eigenvalues' square roots (used by pictures).
pub fn ellipse_axes(cov: &Matrix2<f64>) -> (f64, f64, f64) {
    let a = cov[(0, 0)];
    let b = cov[(0, 1)];
    let d = cov[(1, 1)];
    let tr = a + d;
    let det = a * d - b * b;
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    let l1 = (tr / 2.0 + disc).max(0.0);
    let l2 = (tr / 2.0 - disc).max(0.0);
    let angle = if b.abs() < 1e-15 {
        if a >= d {
            0.0
        } else {
            std::f64::consts::FRAC_PI_2
        }
    } else {
        (l1 - a).atan2(b)
    };
    (l1.sqrt(), l2.sqrt(), angle)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn history_fills_gaps_and_keeps_last_eight() {
        let p = |x: f64| Some(Vector2::new(x, 0.0));
        let h = vec![p(0.0), p(1.0), None, p(3.0)];
        let out = history(&h);
        assert_eq!(out.len(), 4);
        assert!((out[2].x - 2.0).abs() < 1e-12);
        let long: Vec<_> = (0..12).map(|i| p(i as f64)).collect();
        let out = history(&long);
        assert_eq!(out.len(), HISTORY_STEPS);
        assert_eq!(out[0].x, 4.0);
        // Leading misses are dropped, a fully missed window gives nothing.
        assert_eq!(history(&[None, p(1.0)]).len(), 1);
        assert!(history(&[None, None]).is_empty());
    }

    #[test]
    fn ellipse_axes_of_a_rotated_covariance() {
        // Rotate diag(4, 1) by 30 degrees.
        let th = 30f64.to_radians();
        let r = nalgebra::Rotation2::new(th).into_inner();
        let c = r * Matrix2::new(4.0, 0.0, 0.0, 1.0) * r.transpose();
        let (a, b, ang) = ellipse_axes(&c);
        assert!((a - 2.0).abs() < 1e-9 && (b - 1.0).abs() < 1e-9);
        assert!((ang - th).abs() < 1e-9);
    }
}
