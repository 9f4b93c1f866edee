//! One closed-loop episode: observe (noisy, last [`HISTORY_STEPS`] positions), predict,
//! plan, step the robot's dynamics, move the pedestrians, measure. Ends at the goal, at a
//! collision or at the time limit.
//!
//! Between two control steps the robot and every pedestrian are taken to move straight, so
//! a collision inside a step is found too: with a pedestrian when their discs overlap
//! (centre distance below the sum of radii), with a wall when the robot's disc overlaps a
//! corridor wall, the room's boundary or an obstacle by more than
//! [`super::geometry::WALL_CONTACT_TOLERANCE_M`]. The earliest contact ends the episode.

use std::sync::Arc;
use std::time::Instant;

use nalgebra::{Matrix2, Vector2};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

use super::crowd::RobotDisc;
use super::geometry::{ROUTE_CORNER_CLEARANCE_M, Walls, closest_approach, first_overlap};
use super::pedestrians::Crowd;
use super::sample::{ReplayData, SampleError, SampledScene, episode_steps, sample_scene};
use super::seed::{STREAM_NOISE_BASE, stream_rng};
use crate::plan::export::OcpInstance;
use crate::plan::{
    HalfPlane, Input, PlanRequest, Planner, SolveStatus, State, StepOutcome, Unsolved,
};
use crate::predict::{Forecast, Observation, PredictError, Predictor};
use crate::scenario::{CollisionBy, CollisionFilter, CollisionWith, PredictorKind, ScenarioPlan};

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
    /// Of those, the steps proved infeasible, those with a local infeasibility certificate,
    /// and the rest ([`crate::plan::Unsolved`]).
    #[serde(default)]
    pub infeasible_steps: u32,
    #[serde(default)]
    pub locally_infeasible_steps: u32,
    #[serde(default)]
    pub not_converged_steps: u32,
    /// Minimum clearance to walls / obstacles (surface; negative = through a wall), over the
    /// executed path: at every step and along the straight move between steps.
    pub min_wall_clearance_m: Option<f64>,
    /// Scene draws until the assumptions held.
    pub scene_attempts: u32,
    /// What the episode collided with, who caused it, and which pedestrian (its id), when
    /// it collided.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collision_with: Option<CollisionWith>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collision_by: Option<CollisionBy>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub collision_pedestrian: Option<u64>,
    pub timing: Timing,
}

impl EpisodeMetrics {
    /// The metrics of an episode that has not started.
    fn new(scene_attempts: u32) -> Self {
        EpisodeMetrics {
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
            infeasible_steps: 0,
            locally_infeasible_steps: 0,
            not_converged_steps: 0,
            min_wall_clearance_m: None,
            scene_attempts,
            collision_with: None,
            collision_by: None,
            collision_pedestrian: None,
            timing: Timing::default(),
        }
    }

    /// Whether the episode had a collision that `filter` counts.
    pub fn collided(&self, filter: &CollisionFilter) -> bool {
        match (self.collision_with, self.collision_by) {
            (Some(w), Some(b)) => filter.matches(w, b),
            // Results written before collisions were classified: every one was a pedestrian's.
            _ => self.collision && filter.is_any(),
        }
    }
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
    pub goal_tolerance_m: f64,
    /// Where the episode's collision happened, if it had one.
    pub contact: Option<TraceContact>,
    /// When `Some` at the start, receives the OCP instance of every control step whose
    /// planner reports one ([`Planner::solve_report`]), for `replay --export`.
    pub instances: Option<Vec<OcpInstance>>,
}

/// A collision as pictures mark it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceContact {
    /// Time of the contact (s from the episode start).
    pub time_s: f64,
    /// Robot centre at the contact.
    pub robot: Vector2<f64>,
    /// The pedestrian's centre at the contact (pedestrian collisions).
    pub pedestrian: Option<Vector2<f64>>,
    pub with: CollisionWith,
    pub by: CollisionBy,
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
    let steps = episode_steps(plan);
    let mut ep = Episode::new(plan, scene, stack, run)?;
    if let Some(t) = trace.as_deref_mut() {
        t.dt_s = ep.dt;
        t.robot_radius_m = ep.r_robot;
        t.goal = scene.goal;
        t.goal_tolerance_m = plan.robot.goal_tolerance_m;
    }
    ep.measure_start(trace.as_deref_mut());
    let mut step = 0;
    while step < steps && ep.contact.is_none() && !ep.reached() {
        let t0 = Instant::now();
        let forecast = ep.observe_and_predict(step)?;
        let out = ep.plan(&forecast, step)?;
        if let Some(v) = trace.as_deref_mut().and_then(|t| t.instances.as_mut())
            && let Some((s, report)) = ep.planner.solve_report()
        {
            v.push(OcpInstance::from_step(step, s, &out, report));
        }
        let next = (stack.dynamics)(&ep.x, &out.input, ep.dt);
        if !next.iter().all(|v| v.is_finite()) {
            return Err(EpisodeError::NonFinite { step });
        }
        if let Some(t) = trace.as_deref_mut() {
            t.forecasts.push(forecast);
            t.plans.push(out.plan);
        }
        ep.advance(next, trace.as_deref_mut());
        step += 1;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        ep.step_ms.push(ms);
        if let Some(t) = trace.as_deref_mut() {
            t.step_ms.push(ms);
        }
    }
    if let (Some(t), Some(c)) = (trace, ep.contact) {
        t.contact = Some(TraceContact {
            time_s: step as f64 * ep.dt,
            robot: c.robot_at,
            pedestrian: c.pedestrian_at,
            with: c.with,
            by: c.by,
        });
    }
    Ok(ep.finish(step))
}

/// A collision: when in the step it happened, with what, and who caused it.
#[derive(Debug, Clone, Copy)]
struct Contact {
    with: CollisionWith,
    by: CollisionBy,
    pedestrian: Option<u64>,
    /// Robot and pedestrian centres at the contact.
    robot_at: Vector2<f64>,
    pedestrian_at: Option<Vector2<f64>>,
}

/// The state of one episode between control steps.
struct Episode<'a> {
    plan: &'a ScenarioPlan,
    stack: &'a Stack,
    dt: f64,
    horizon: usize,
    r_robot: f64,
    goal: Vector2<f64>,
    oracle: bool,
    walls: Walls,
    /// `walls.route_corners` at the robot's clearance, built once.
    route_corners: Vec<Vector2<f64>>,
    planner: Box<dyn Planner>,
    /// Robot state now.
    x: State,
    crowd: Crowd<'a>,
    /// Observed positions per pedestrian per step since it entered (None = missed).
    observed: Vec<Vec<Option<Vector2<f64>>>>,
    sense_rngs: Vec<ChaCha8Rng>,
    half_planes: Vec<HalfPlane>,
    /// Radii of the pedestrians in the current forecast, in its order.
    radii: Vec<f64>,
    m: EpisodeMetrics,
    contact: Option<Contact>,
    solve_ms: Vec<f64>,
    step_ms: Vec<f64>,
}

impl<'a> Episode<'a> {
    fn new(
        plan: &'a ScenarioPlan,
        scene: &'a SampledScene,
        stack: &'a Stack,
        run: u32,
    ) -> Result<Self, EpisodeError> {
        // Sensing draws continue the noise models' streams after the scene draws; a fresh
        // sub-stream (offset 1 << 32) keeps them independent of how many scene draws there were.
        let sense_rngs = (0..plan.noise.len())
            .map(|i| {
                stream_rng(
                    plan.runs.master_seed,
                    plan.seed_name(),
                    run,
                    (1u64 << 32) + STREAM_NOISE_BASE + i as u64,
                )
            })
            .collect();
        let planner = (stack.planner)().map_err(EpisodeError::Planner)?;
        let [sx, sy, sh] = scene.robot_start;
        let walls = Walls::new(&plan.world, plan.robot.radius_m);
        let route_corners = walls.route_corners(plan.robot.radius_m + ROUTE_CORNER_CLEARANCE_M);
        Ok(Episode {
            plan,
            stack,
            dt: plan.world.dt_s,
            horizon: plan.predictor.horizon_steps as usize,
            r_robot: plan.robot.radius_m,
            goal: Vector2::new(scene.goal[0], scene.goal[1]),
            oracle: matches!(plan.predictor.kind, PredictorKind::Oracle),
            walls,
            route_corners,
            planner,
            x: State::from_column_slice(&[sx, sy, sh, 0.0, 0.0, 0.0, 0.0]),
            crowd: Crowd::new(scene, plan.world.dt_s),
            observed: scene.pedestrians.iter().map(|_| Vec::new()).collect(),
            sense_rngs,
            half_planes: Vec::new(),
            radii: Vec::new(),
            m: EpisodeMetrics::new(scene.attempts),
            contact: None,
            solve_ms: Vec::new(),
            step_ms: Vec::new(),
        })
    }

    fn position(&self) -> Vector2<f64> {
        Vector2::new(self.x[0], self.x[1])
    }

    fn reached(&self) -> bool {
        (self.position() - self.goal).norm() <= self.plan.robot.goal_tolerance_m
    }

    /// Sense the pedestrians present at `step` (noise, misses) and forecast them.
    fn observe_and_predict(&mut self, step: usize) -> Result<Forecast, EpisodeError> {
        let mut obs = Vec::new();
        self.radii.clear();
        let present: Vec<_> = self.crowd.present().collect();
        for (i, ped, truth) in present {
            let mut z = truth;
            let mut missed = false;
            for &k in &ped.noise {
                let s = self.crowd.scene().sensing[k];
                let rng = &mut self.sense_rngs[k];
                if s.std_m > 0.0 {
                    z.x += s.std_m * rng.sample::<f64, _>(StandardNormal);
                    z.y += s.std_m * rng.sample::<f64, _>(StandardNormal);
                }
                if s.missed > 0.0 && rng.random::<f64>() < s.missed {
                    missed = true;
                }
            }
            let hist = &mut self.observed[i];
            hist.push(if missed { None } else { Some(z) });
            if missed {
                continue;
            }
            obs.push(Observation {
                id: ped.id,
                positions: history(hist),
                future: self.oracle.then(|| self.crowd.future(i, self.horizon)),
            });
            self.radii.push(ped.radius_m);
        }
        if obs.is_empty() {
            return Ok(empty_forecast(self.horizon, self.dt));
        }
        let f = self
            .stack
            .predictor
            .predict(&obs, self.horizon, self.dt)
            .map_err(|source| EpisodeError::Predict { step, source })?;
        Ok(if self.plan.predictor.stochastic {
            f
        } else {
            f.deterministic()
        })
    }

    /// One planner step on `forecast`.
    fn plan(&mut self, forecast: &Forecast, step: usize) -> Result<StepOutcome, EpisodeError> {
        self.walls.half_planes(&mut self.half_planes);
        let here = Vector2::new(self.x[0], self.x[1]);
        let request = PlanRequest {
            x0: self.x,
            goal: self
                .walls
                .route_goal_via(&self.route_corners, here, self.goal),
            forecast,
            pedestrian_radius_m: &self.radii,
            half_planes: &self.half_planes,
            wall_segments: &self.walls.segments,
        };
        let out = self.planner.step(&request);
        if !out.input.iter().all(|v| v.is_finite()) {
            return Err(EpisodeError::NonFiniteInput { step });
        }
        self.solve_ms.push(out.solve_time_s * 1e3);
        if out.status == SolveStatus::Fallback {
            self.m.fallbacks += 1;
        }
        if out.status != SolveStatus::Solved {
            self.m.unsolved_steps += 1;
            match out.unsolved {
                Some(Unsolved::Infeasible) => self.m.infeasible_steps += 1,
                Some(Unsolved::LocallyInfeasible) => self.m.locally_infeasible_steps += 1,
                _ => self.m.not_converged_steps += 1,
            }
        }
        Ok(out)
    }

    /// The robot's velocity in the world frame.
    fn robot_velocity(&self) -> Vector2<f64> {
        let (s, c) = self.x[2].sin_cos();
        Vector2::new(c * self.x[3] - s * self.x[4], s * self.x[3] + c * self.x[4])
    }

    /// Move the robot to `next` and the pedestrians one step, and measure the step.
    fn advance(&mut self, next: State, trace: Option<&mut Trace>) {
        let p0 = self.position();
        let p1 = Vector2::new(next[0], next[1]);
        let robot = RobotDisc {
            position: p0,
            velocity: self.robot_velocity(),
            radius_m: self.r_robot,
        };
        let before: Vec<(usize, Vector2<f64>)> =
            self.crowd.present().map(|(i, _, q)| (i, q)).collect();
        self.crowd
            .advance(&robot, self.walls.crowd_segments(), self.dt);
        self.m.path_length_m += (p1 - p0).norm();
        self.x = next;
        self.measure_step(p0, p1, &before);
        self.measure_point(trace);
    }

    /// Contacts during the step from `p0` to `p1` (robot and pedestrians moving straight):
    /// the earliest one ends the episode.
    fn measure_step(
        &mut self,
        p0: Vector2<f64>,
        p1: Vector2<f64>,
        before: &[(usize, Vector2<f64>)],
    ) {
        let mut first: Option<(f64, Contact)> = None;
        let mut keep = |tau: f64, c: Contact| {
            if first.is_none_or(|(t, _)| tau < t) {
                first = Some((tau, c));
            }
        };
        if let Some(tau) = self.walls.first_contact(&p0, &p1, self.r_robot) {
            keep(tau, wall_contact(p0 + (p1 - p0) * tau));
        }
        // along the move (its ends are measured by `measure_point`)
        if let Some(c) = self.walls.segment_clearance_along(&p0, &p1, self.r_robot) {
            let m = &mut self.m;
            m.min_wall_clearance_m = Some(m.min_wall_clearance_m.map_or(c, |v| v.min(c)));
        }
        let v_robot = (p1 - p0) / self.dt;
        let scene = self.crowd.scene();
        for &(i, q0) in before {
            let Some(q1) = self.crowd.at(i) else { continue };
            let ped = &scene.pedestrians[i];
            let sum_r = self.r_robot + ped.radius_m;
            let (d0, d1) = (q0 - p0, q1 - p1);
            let d = closest_approach(&d0, &d1, sum_r);
            self.m.min_distance_m = Some(self.m.min_distance_m.map_or(d, |v| v.min(d)));
            if let Some(tau) = first_overlap(&d0, &d1, sum_r) {
                let robot_at = p0 + (p1 - p0) * tau;
                let ped_at = q0 + (q1 - q0) * tau;
                keep(tau, pedestrian_contact(ped.id, v_robot, robot_at, ped_at));
            }
        }
        if let Some((_, c)) = first {
            self.contact = Some(c);
        }
    }

    /// Distances, clearances and proxemics at the current step (pedestrians that just
    /// entered included); records the trace.
    fn measure_point(&mut self, trace: Option<&mut Trace>) {
        let p = self.position();
        let mut dmin: Option<f64> = None;
        let mut peds = Vec::new();
        for (_, ped, q) in self.crowd.present() {
            let d = (p - q).norm() - self.r_robot - ped.radius_m;
            if d < 0.0 && self.contact.is_none() {
                // Overlapping at a step it was not present at before (it just entered).
                self.contact = Some(pedestrian_contact(ped.id, Vector2::zeros(), p, q));
            }
            dmin = Some(dmin.map_or(d, |v| v.min(d)));
            peds.push((ped.id, q, ped.radius_m));
        }
        let m = &mut self.m;
        if let Some(d) = dmin {
            m.min_distance_m = Some(m.min_distance_m.map_or(d, |v| v.min(d)));
            for (limit, time) in [
                (SAFETY_DISTANCE_M, &mut m.time_below_safety_s),
                (INTIMATE_M, &mut m.time_intimate_s),
                (PERSONAL_M, &mut m.time_personal_s),
            ] {
                if d < limit {
                    *time += self.dt;
                }
            }
        }
        if let Some(c) = self.walls.clearance(&p, self.r_robot) {
            m.min_wall_clearance_m = Some(m.min_wall_clearance_m.map_or(c, |v| v.min(c)));
        }
        if let Some(t) = trace {
            t.robot.push(self.x);
            t.pedestrians.push(peds);
        }
    }

    /// The start state: overlaps at step 0 (a wall, a pedestrian) end the episode at once.
    fn measure_start(&mut self, trace: Option<&mut Trace>) {
        let p = self.position();
        if self.walls.first_contact(&p, &p, self.r_robot).is_some() {
            self.contact = Some(wall_contact(p));
        }
        self.measure_point(trace);
    }

    fn finish(mut self, step: usize) -> EpisodeMetrics {
        let dt = self.dt;
        let reached = self.reached();
        let m = &mut self.m;
        m.steps = step as u32;
        m.collision = self.contact.is_some();
        if let Some(c) = self.contact {
            m.collision_with = Some(c.with);
            m.collision_by = Some(c.by);
            m.collision_pedestrian = c.pedestrian;
        }
        m.goal_reached = reached && !m.collision;
        m.end = if m.collision {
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
        self.solve_ms.sort_by(f64::total_cmp);
        self.step_ms.sort_by(f64::total_cmp);
        if let Some(max) = self.solve_ms.last() {
            let s = &self.solve_ms;
            m.timing = Timing {
                solve_ms_mean: s.iter().sum::<f64>() / s.len() as f64,
                solve_ms_median: quantile_sorted(s, 0.5),
                solve_ms_p95: quantile_sorted(s, 0.95),
                solve_ms_max: *max,
                step_ms_median: quantile_sorted(&self.step_ms, 0.5),
            };
        }
        self.m
    }
}

/// A robot moving faster than this counts as moving when a collision is attributed.
pub const ATTRIBUTION_SPEED_M_S: f64 = 0.1;

/// Who caused a pedestrian collision (`spec/language.md`): the robot when it was moving
/// faster than [`ATTRIBUTION_SPEED_M_S`] with a positive velocity component toward the
/// pedestrian (`towards`: from the robot to the pedestrian at contact); else the pedestrian.
pub fn attribute(v_robot: Vector2<f64>, towards: Vector2<f64>) -> CollisionBy {
    if v_robot.norm() > ATTRIBUTION_SPEED_M_S && v_robot.dot(&towards) > 0.0 {
        CollisionBy::Robot
    } else {
        CollisionBy::Pedestrian
    }
}

fn pedestrian_contact(
    id: u64,
    v_robot: Vector2<f64>,
    robot_at: Vector2<f64>,
    ped_at: Vector2<f64>,
) -> Contact {
    Contact {
        with: CollisionWith::Pedestrian,
        by: attribute(v_robot, ped_at - robot_at),
        pedestrian: Some(id),
        robot_at,
        pedestrian_at: Some(ped_at),
    }
}

fn wall_contact(robot_at: Vector2<f64>) -> Contact {
    Contact {
        with: CollisionWith::Wall,
        by: CollisionBy::Robot,
        pedestrian: None,
        robot_at,
        pedestrian_at: None,
    }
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
