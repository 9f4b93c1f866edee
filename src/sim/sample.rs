//! Sampling one run's scene from a [`ScenarioPlan`]: the robot's start and goal, every
//! pedestrian's ground-truth path (scripted or replayed) with the noise models applied,
//! and the assumptions (a rejected sample is redrawn; the number of draws is recorded).
//!
//! Semantics (documented in `book/src/verification.md`):
//! - A scripted pedestrian *enters* at its first waypoint at its start time, walks the
//!   waypoints at its speed, waits `wait_s` at each, and *leaves* the scene after the wait
//!   at its last waypoint. Group members share waypoints, speed and start time; member `j`
//!   is offset by `j * spacing_m`; the radius is drawn per member.
//! - Noise models (per pedestrian, per run): `initial_position_m` shifts the entry point
//!   (a replayed track is translated); `speed_m_s` adds to the walking speed (at least
//!   0.05 m/s); `heading_rad` rotates the path about the entry point; `path_deviation_m`
//!   drives a mean-reverting lateral random walk `e' = 0.9 e + N(0, s^2)` while walking.
//!   Speed and heading perturbations do not apply to replays (their timing is data).
//!   Sensing noise and missed detections are drawn per observation during the episode.
//! - A noise block's std values are themselves [`Dist`]s, drawn once per run.

use std::collections::HashMap;
use std::sync::Arc;

use nalgebra::Vector2;
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use super::crowd::{self, MAX_SPEED_FACTOR, OrcaParams, SocialForceParams};
use super::seed::{STREAM_NOISE_BASE, STREAM_SCENE, stream_rng};
use crate::scenario::{
    Assumption, Behavior, CrowdModel, Dist, NoiseModel, PedestrianSpec, ReplayPedestrians,
    ScenarioPlan, ScriptedPedestrians,
};

/// Redraws before a run is reported as an error (the assumptions reject almost everything).
pub const MAX_SCENE_ATTEMPTS: u32 = 1000;

/// Trajectories loaded from a data set, resampled by the caller to nothing: positions at
/// `(start_step + j) * dt_s` in data time, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackSet {
    pub dt_s: f64,
    pub tracks: Vec<DataTrack>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct DataTrack {
    pub id: u64,
    pub start_step: usize,
    pub positions: Vec<[f64; 2]>,
}

impl TrackSet {
    /// Data times of the recording's first and last frame (0, 0 when it is empty).
    pub fn time_range(&self) -> (f64, f64) {
        let tracks = self.tracks.iter().filter(|t| !t.positions.is_empty());
        let first = tracks.clone().map(|t| t.start_step).min().unwrap_or(0);
        let last = tracks
            .map(|t| t.start_step + t.positions.len() - 1)
            .max()
            .unwrap_or(first);
        (first as f64 * self.dt_s, last as f64 * self.dt_s)
    }
}

/// Replay data of a scenario, keyed by the index of the replay block in
/// [`ScenarioPlan::pedestrians`].
pub type ReplayData = HashMap<usize, Arc<TrackSet>>;

/// The ground truth of one pedestrian in one run.
#[derive(Debug, Clone, PartialEq)]
pub struct PedTruth {
    /// Unique within the run: `1000 * block + member` for scripted, `1000 * block + 1 + track index`
    /// would not be unique for large sets, so replays use `1_000_000 * (block + 1) + data id`.
    pub id: u64,
    pub group: String,
    pub radius_m: f64,
    /// First simulation step at which the pedestrian is present.
    pub first_step: usize,
    /// Positions at steps `first_step, first_step + 1, ...`; absent afterwards.
    pub positions: Vec<Vector2<f64>>,
    /// Noise models (indices into the plan's list) that act on its observations.
    pub noise: Vec<usize>,
    /// `Some` for a reactive pedestrian: `positions` is then its script or recording (what
    /// it would do undisturbed), and the episode moves it with its crowd model.
    pub reactive: Option<Reactive>,
}

/// A reactive pedestrian's drawn model and what drives it.
#[derive(Debug, Clone, PartialEq)]
pub struct Reactive {
    pub behavior: crowd::Behavior,
    pub sees_robot: bool,
    pub avoids_pedestrians: bool,
    /// Speed its model never exceeds.
    pub max_speed_m_s: f64,
    pub driver: Driver,
}

/// Where a reactive pedestrian wants to go.
#[derive(Debug, Clone, PartialEq)]
pub enum Driver {
    /// Walk the (perturbed) waypoints at `speed_m_s`, waiting `.1` seconds at each, then
    /// leave the scene.
    Waypoints {
        path: Vec<(Vector2<f64>, f64)>,
        speed_m_s: f64,
    },
    /// Follow the recording (`PedTruth::positions`) as a moving target; leave with it.
    Recording,
}

impl PedTruth {
    /// Position at simulation step `step`, if present then.
    pub fn at(&self, step: usize) -> Option<Vector2<f64>> {
        step.checked_sub(self.first_step)
            .and_then(|i| self.positions.get(i).copied())
    }
    pub fn last_step(&self) -> usize {
        self.first_step + self.positions.len().saturating_sub(1)
    }
}

/// One run's sampled scene.
#[derive(Debug, Clone, PartialEq)]
pub struct SampledScene {
    /// `[x, y, heading]`.
    pub robot_start: [f64; 3],
    pub goal: [f64; 2],
    pub pedestrians: Vec<PedTruth>,
    /// Number of draws until the assumptions held (1 = first draw accepted).
    pub attempts: u32,
    /// Per noise model: sensing std (m) and missed-detection probability drawn for this run.
    pub sensing: Vec<SensingNoise>,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensingNoise {
    pub std_m: f64,
    pub missed: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SampleError {
    #[error("distribution {0:?} cannot be sampled")]
    BadDist(Dist),
    #[error("noise model `{0}` is not defined")]
    UnknownNoise(String),
    #[error("replay data for pedestrian block {0} was not loaded")]
    MissingReplay(usize),
    #[error("the assumptions rejected {0} scene draws in a row")]
    Rejected(u32),
    #[error(
        "replay `{name}`: the window {start_s:.1} s .. {end_s:.1} s after the first frame of `{file}` holds no pedestrian (the recording spans 0 s .. {span_s:.1} s)"
    )]
    EmptyWindow {
        name: String,
        file: String,
        start_s: f64,
        end_s: f64,
        span_s: f64,
    },
}

/// Draw a number from a [`Dist`].
pub fn sample_dist(d: &Dist, rng: &mut ChaCha8Rng) -> Result<f64, SampleError> {
    let bad = || SampleError::BadDist(d.clone());
    let v = match d {
        Dist::Fixed { value } => *value,
        Dist::Uniform { low, high } => {
            if low.partial_cmp(high).is_none_or(|o| o.is_gt()) {
                return Err(bad());
            }
            low + (high - low) * rng.random::<f64>()
        }
        Dist::Normal { mean, std } => {
            if std.is_nan() || *std < 0.0 {
                return Err(bad());
            }
            mean + std * rng.sample::<f64, _>(StandardNormal)
        }
        Dist::TruncatedNormal {
            mean,
            std,
            low,
            high,
        } => {
            if std.is_nan() || *std < 0.0 || low.partial_cmp(high).is_none_or(|o| o.is_gt()) {
                return Err(bad());
            }
            let mut out = None;
            for _ in 0..1000 {
                let v = mean + std * rng.sample::<f64, _>(StandardNormal);
                if v >= *low && v <= *high {
                    out = Some(v);
                    break;
                }
            }
            // Far-out truncation windows: fall back to the uniform on the window.
            out.unwrap_or_else(|| low + (high - low) * rng.random::<f64>())
        }
        Dist::Choice { options } => {
            if options.is_empty() {
                return Err(bad());
            }
            let u = rng.random::<f64>();
            let total: f64 = options.iter().map(|o| o.weight).sum();
            let mut acc = 0.0;
            let mut chosen = options[options.len() - 1].value;
            for o in options {
                acc += o.weight / total;
                if u < acc {
                    chosen = o.value;
                    break;
                }
            }
            chosen
        }
    };
    if v.is_finite() { Ok(v) } else { Err(bad()) }
}

/// Number of simulation steps of an episode (`ceil(time_limit / dt)`).
pub fn episode_steps(plan: &ScenarioPlan) -> usize {
    let n = (plan.world.time_limit_s / plan.world.dt_s - 1e-9).ceil();
    if n.is_finite() && n > 0.0 {
        n as usize
    } else {
        0
    }
}

/// Per-run draws of one noise model.
#[derive(Debug, Clone, Copy, Default)]
struct NoiseDraw {
    initial_std: f64,
    speed_std: f64,
    heading_std: f64,
    deviation_std: f64,
}

/// Sample the scene of run `run` (redrawing until the assumptions hold).
pub fn sample_scene(
    plan: &ScenarioPlan,
    replay: &ReplayData,
    run: u32,
) -> Result<SampledScene, SampleError> {
    let seed = plan.runs.master_seed;
    let mut scene_rng = stream_rng(seed, plan.seed_name(), run, STREAM_SCENE);
    let mut noise_rngs: Vec<ChaCha8Rng> = (0..plan.noise.len())
        .map(|i| stream_rng(seed, plan.seed_name(), run, STREAM_NOISE_BASE + i as u64))
        .collect();
    // Horizon needed beyond the episode for the oracle's ground-truth future.
    let total_steps = episode_steps(plan) + plan.predictor.horizon_steps as usize + 2;
    for attempt in 1..=MAX_SCENE_ATTEMPTS {
        let scene = draw_once(
            plan,
            replay,
            &mut scene_rng,
            &mut noise_rngs,
            total_steps,
            attempt,
        )?;
        if assumptions_hold(plan, &scene) {
            return Ok(scene);
        }
    }
    Err(SampleError::Rejected(MAX_SCENE_ATTEMPTS))
}

fn noise_indices(plan: &ScenarioPlan, names: &[String]) -> Result<Vec<usize>, SampleError> {
    names
        .iter()
        .map(|n| {
            plan.noise
                .iter()
                .position(|m| &m.name == n)
                .ok_or_else(|| SampleError::UnknownNoise(n.clone()))
        })
        .collect()
}

fn opt_std(d: &Option<Dist>, rng: &mut ChaCha8Rng) -> Result<f64, SampleError> {
    match d {
        Some(d) => Ok(sample_dist(d, rng)?.abs()),
        None => Ok(0.0),
    }
}

fn draw_noise(
    m: &NoiseModel,
    rng: &mut ChaCha8Rng,
) -> Result<(NoiseDraw, SensingNoise), SampleError> {
    let d = NoiseDraw {
        initial_std: opt_std(&m.initial_position_m, rng)?,
        speed_std: opt_std(&m.speed_m_s, rng)?,
        heading_std: opt_std(&m.heading_rad, rng)?,
        deviation_std: opt_std(&m.path_deviation_m, rng)?,
    };
    let s = SensingNoise {
        std_m: opt_std(&m.sensing_m, rng)?,
        missed: m.missed_detection.unwrap_or(0.0).clamp(0.0, 1.0),
    };
    Ok((d, s))
}

fn normal(rng: &mut ChaCha8Rng, std: f64) -> f64 {
    if std > 0.0 {
        std * rng.sample::<f64, _>(StandardNormal)
    } else {
        0.0
    }
}

fn draw_once(
    plan: &ScenarioPlan,
    replay: &ReplayData,
    rng: &mut ChaCha8Rng,
    noise_rngs: &mut [ChaCha8Rng],
    total_steps: usize,
    attempt: u32,
) -> Result<SampledScene, SampleError> {
    let r = &plan.robot;
    let robot_start = [
        sample_dist(&r.start_x_m, rng)?,
        sample_dist(&r.start_y_m, rng)?,
        sample_dist(&r.start_heading_rad, rng)?,
    ];
    let goal = [
        sample_dist(&r.goal_x_m, rng)?,
        sample_dist(&r.goal_y_m, rng)?,
    ];
    let mut draws = Vec::with_capacity(plan.noise.len());
    let mut sensing = Vec::with_capacity(plan.noise.len());
    for (m, nrng) in plan.noise.iter().zip(noise_rngs.iter_mut()) {
        let (d, s) = draw_noise(m, nrng)?;
        draws.push(d);
        sensing.push(s);
    }
    let mut pedestrians = Vec::new();
    for (block, spec) in plan.pedestrians.iter().enumerate() {
        match spec {
            PedestrianSpec::Scripted(s) => scripted(
                plan,
                s,
                block,
                rng,
                noise_rngs,
                &draws,
                total_steps,
                &mut pedestrians,
            )?,
            PedestrianSpec::Replay(s) => {
                let data = replay
                    .get(&block)
                    .ok_or(SampleError::MissingReplay(block))?;
                replayed(
                    plan,
                    s,
                    block,
                    data,
                    rng,
                    noise_rngs,
                    &draws,
                    total_steps,
                    &mut pedestrians,
                )?
            }
        }
    }
    Ok(SampledScene {
        robot_start,
        goal,
        pedestrians,
        attempts: attempt,
        sensing,
    })
}

/// Sum of the per-model perturbations of one pedestrian (each model draws from its own stream).
struct Perturbation {
    shift: Vector2<f64>,
    speed: f64,
    heading: f64,
    deviation_std: f64,
}

fn perturbation(
    noise: &[usize],
    noise_rngs: &mut [ChaCha8Rng],
    draws: &[NoiseDraw],
) -> Perturbation {
    let mut p = Perturbation {
        shift: Vector2::zeros(),
        speed: 0.0,
        heading: 0.0,
        deviation_std: 0.0,
    };
    for &i in noise {
        let d = draws[i];
        let rng = &mut noise_rngs[i];
        p.shift += Vector2::new(normal(rng, d.initial_std), normal(rng, d.initial_std));
        p.speed += normal(rng, d.speed_std);
        p.heading += normal(rng, d.heading_std);
        p.deviation_std = p.deviation_std.hypot(d.deviation_std);
    }
    p
}

/// Apply the mean-reverting lateral deviation to a path sampled at unit steps.
fn deviate(
    positions: &mut [Vector2<f64>],
    std: f64,
    noise: &[usize],
    noise_rngs: &mut [ChaCha8Rng],
    draws: &[NoiseDraw],
) {
    if std <= 0.0 || positions.len() < 2 {
        return;
    }
    let truth: Vec<Vector2<f64>> = positions.to_vec();
    let mut e = 0.0;
    for i in 1..positions.len() {
        let dir = truth[i] - truth[i - 1];
        let norm = dir.norm();
        // Each model contributes its share of the innovation from its own stream.
        let mut innov = 0.0;
        for &m in noise {
            innov += normal(&mut noise_rngs[m], draws[m].deviation_std);
        }
        e = 0.9 * e + innov;
        if norm > 1e-9 {
            let lateral = Vector2::new(-dir.y, dir.x) / norm;
            positions[i] = truth[i] + lateral * e;
        } else {
            positions[i] = positions[i - 1];
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn scripted(
    plan: &ScenarioPlan,
    s: &ScriptedPedestrians,
    block: usize,
    rng: &mut ChaCha8Rng,
    noise_rngs: &mut [ChaCha8Rng],
    draws: &[NoiseDraw],
    total_steps: usize,
    out: &mut Vec<PedTruth>,
) -> Result<(), SampleError> {
    let noise = noise_indices(plan, &s.noise)?;
    let dt = plan.world.dt_s;
    // Shared by the group.
    let start_time = sample_dist(&s.start_time_s, rng)?.max(0.0);
    let speed = sample_dist(&s.speed_m_s, rng)?;
    let mut wps = Vec::with_capacity(s.waypoints.len());
    for w in &s.waypoints {
        wps.push((
            Vector2::new(sample_dist(&w.x_m, rng)?, sample_dist(&w.y_m, rng)?),
            sample_dist(&w.wait_s, rng)?.max(0.0),
        ));
    }
    for j in 0..s.count.max(1) {
        let radius_m = sample_dist(&s.radius_m, rng)?.max(0.0);
        let pert = perturbation(&noise, noise_rngs, draws);
        let offset = Vector2::new(s.spacing_m[0], s.spacing_m[1]) * f64::from(j);
        let origin = wps.first().map(|w| w.0).unwrap_or_default() + offset;
        let start = origin + pert.shift;
        let (sin, cos) = pert.heading.sin_cos();
        let path: Vec<(Vector2<f64>, f64)> = wps
            .iter()
            .map(|(p, wait)| {
                let rel = *p + offset - origin;
                let rot = Vector2::new(cos * rel.x - sin * rel.y, sin * rel.x + cos * rel.y);
                (start + rot, *wait)
            })
            .collect();
        let v = (speed + pert.speed).max(0.05);
        let first_step = (start_time / dt - 1e-9).ceil().max(0.0) as usize;
        let mut positions = Vec::new();
        for step in first_step..total_steps {
            let t = step as f64 * dt - start_time;
            match position_on_path(&path, v, t) {
                Some(p) => positions.push(p),
                None => break,
            }
        }
        deviate(
            &mut positions,
            pert.deviation_std,
            &noise,
            noise_rngs,
            draws,
        );
        let driver = || Driver::Waypoints {
            path: path.clone(),
            speed_m_s: v,
        };
        let reactive = reactive(&s.behavior, rng, MAX_SPEED_FACTOR * v, driver)?;
        if !positions.is_empty() {
            out.push(PedTruth {
                id: 1000 * block as u64 + u64::from(j),
                group: s.name.clone(),
                radius_m,
                first_step,
                positions,
                noise: noise.clone(),
                reactive,
            });
        }
    }
    Ok(())
}

/// Position `t` seconds after entering, or `None` once the pedestrian has left.
fn position_on_path(path: &[(Vector2<f64>, f64)], speed: f64, t: f64) -> Option<Vector2<f64>> {
    let (first, wait0) = *path.first()?;
    let mut clock = 0.0;
    if t < 0.0 {
        return None;
    }
    if t <= clock + wait0 && path.len() > 1 {
        return Some(first);
    }
    clock += wait0;
    for w in path.windows(2) {
        let (a, _) = w[0];
        let (b, wait_b) = w[1];
        let len = (b - a).norm();
        let walk = len / speed;
        if t <= clock + walk {
            let f = if walk > 0.0 { (t - clock) / walk } else { 1.0 };
            return Some(a + (b - a) * f);
        }
        clock += walk;
        if t <= clock + wait_b {
            return Some(b);
        }
        clock += wait_b;
    }
    if path.len() == 1 && t <= wait0 {
        return Some(first);
    }
    None
}

#[allow(clippy::too_many_arguments)]
fn replayed(
    plan: &ScenarioPlan,
    s: &ReplayPedestrians,
    block: usize,
    data: &TrackSet,
    rng: &mut ChaCha8Rng,
    noise_rngs: &mut [ChaCha8Rng],
    draws: &[NoiseDraw],
    total_steps: usize,
    out: &mut Vec<PedTruth>,
) -> Result<(), SampleError> {
    let noise = noise_indices(plan, &s.noise)?;
    let dt = plan.world.dt_s;
    // `window_start` counts from the recording's first frame.
    let (first_s, last_s) = data.time_range();
    let w0 = first_s + sample_dist(&s.window_start_s, rng)?;
    let window_end = w0 + s.window_duration_s;
    let before = out.len();
    let offset = Vector2::new(s.offset_m[0], s.offset_m[1]);
    let chosen = tracks_in_window(data, w0, window_end, s.max_count, rng);
    for t in chosen {
        let radius_m = sample_dist(&s.radius_m, rng)?.max(0.0);
        let pert = perturbation(&noise, noise_rngs, draws);
        let shift = offset + pert.shift;
        let mut first_step = None;
        let mut positions = Vec::new();
        for step in 0..total_steps {
            let time = w0 + step as f64 * dt;
            // Present only inside the window; the ground truth beyond it is not needed.
            if time > window_end + 1e-9 {
                break;
            }
            match interpolate(data, t, time) {
                Some(p) => {
                    if first_step.is_none() {
                        first_step = Some(step);
                    }
                    positions.push(p + shift);
                }
                None => {
                    if first_step.is_some() {
                        break;
                    }
                }
            }
        }
        deviate(
            &mut positions,
            pert.deviation_std,
            &noise,
            noise_rngs,
            draws,
        );
        if let Some(first_step) = first_step {
            let cap = replay_max_speed(&positions, dt);
            let reactive = reactive(&s.behavior, rng, cap, || Driver::Recording)?;
            out.push(PedTruth {
                id: 1_000_000 * (block as u64 + 1) + t.id,
                group: s.name.clone(),
                radius_m,
                first_step,
                positions,
                noise: noise.clone(),
                reactive,
            });
        }
    }
    if out.len() == before {
        return Err(SampleError::EmptyWindow {
            name: s.name.clone(),
            file: source_name(&s.source),
            start_s: w0 - first_s,
            end_s: window_end - first_s,
            span_s: last_s - first_s,
        });
    }
    Ok(())
}

/// The tracks present at some time in `[w0, window_end]` (data time), in data order; with
/// `max_count`, that many of them drawn by a partial Fisher-Yates on the scene stream.
fn tracks_in_window<'d>(
    data: &'d TrackSet,
    w0: f64,
    window_end: f64,
    max_count: Option<u32>,
    rng: &mut ChaCha8Rng,
) -> Vec<&'d DataTrack> {
    let chosen: Vec<&DataTrack> = data
        .tracks
        .iter()
        .filter(|t| {
            if t.positions.is_empty() {
                return false;
            }
            let a = t.start_step as f64 * data.dt_s;
            let b = (t.start_step + t.positions.len() - 1) as f64 * data.dt_s;
            b >= w0 && a <= window_end
        })
        .collect();
    let Some(max) = max_count else {
        return chosen;
    };
    let mut idx: Vec<usize> = (0..chosen.len()).collect();
    let len = idx.len();
    let keep = (max as usize).min(len);
    for i in 0..keep {
        let j = i + (rng.random::<f64>() * (len - i) as f64) as usize;
        idx.swap(i, j.min(len - 1));
    }
    idx.truncate(keep);
    idx.sort_unstable();
    idx.into_iter().map(|i| chosen[i]).collect()
}

/// A short name of a replay's data source for messages.
pub fn source_name(src: &crate::scenario::DatasetSource) -> String {
    use crate::scenario::DatasetSource;
    match src {
        DatasetSource::EthUcy { file, .. } => format!("ethucy/{file}"),
        DatasetSource::Hermes { file } => format!("hermes/{file}"),
        DatasetSource::Generic { path, .. } => path.clone(),
    }
}

/// The slowest a reactive replayed pedestrian may be capped at (m/s), so that one
/// recorded standing still can still step aside and return.
pub const REPLAY_MIN_MAX_SPEED_M_S: f64 = 1.0;

/// Speed cap of a reactive replayed pedestrian: [`MAX_SPEED_FACTOR`] times its fastest
/// recorded step, and at least [`REPLAY_MIN_MAX_SPEED_M_S`].
fn replay_max_speed(positions: &[Vector2<f64>], dt_s: f64) -> f64 {
    let fastest = positions
        .windows(2)
        .map(|w| (w[1] - w[0]).norm() / dt_s)
        .fold(0.0, f64::max);
    (MAX_SPEED_FACTOR * fastest).max(REPLAY_MIN_MAX_SPEED_M_S)
}

/// A pedestrian's reaction drawn from its behaviour (`None`: scripted), capped at
/// `max_speed_m_s` and driven by `driver`.
fn reactive(
    b: &Behavior,
    rng: &mut ChaCha8Rng,
    max_speed_m_s: f64,
    driver: impl FnOnce() -> Driver,
) -> Result<Option<Reactive>, SampleError> {
    let Behavior::Reactive(r) = b else {
        return Ok(None);
    };
    Ok(Some(Reactive {
        behavior: draw_model(&r.model, rng)?,
        sees_robot: r.sees_robot,
        avoids_pedestrians: r.avoids_pedestrians,
        max_speed_m_s,
        driver: driver(),
    }))
}

/// Draw one pedestrian's crowd-model parameters.
fn draw_model(m: &CrowdModel, rng: &mut ChaCha8Rng) -> Result<crowd::Behavior, SampleError> {
    Ok(match m {
        CrowdModel::SocialForce {
            tau_s,
            a_m_s2,
            b_m,
            lambda,
            wall_a_m_s2,
            wall_b_m,
        } => crowd::Behavior::SocialForce(SocialForceParams {
            tau_s: sample_dist(tau_s, rng)?,
            a_m_s2: sample_dist(a_m_s2, rng)?,
            b_m: sample_dist(b_m, rng)?,
            lambda: sample_dist(lambda, rng)?,
            wall_a_m_s2: sample_dist(wall_a_m_s2, rng)?,
            wall_b_m: sample_dist(wall_b_m, rng)?,
        }),
        CrowdModel::Orca {
            time_horizon_s,
            wall_time_horizon_s,
            neighbour_distance_m,
        } => crowd::Behavior::Orca(OrcaParams {
            time_horizon_s: sample_dist(time_horizon_s, rng)?,
            wall_time_horizon_s: sample_dist(wall_time_horizon_s, rng)?,
            neighbour_distance_m: sample_dist(neighbour_distance_m, rng)?,
        }),
    })
}

/// Linear interpolation of a data track at data time `time`.
fn interpolate(data: &TrackSet, t: &DataTrack, time: f64) -> Option<Vector2<f64>> {
    let u = time / data.dt_s - t.start_step as f64;
    if u < -1e-9 || u > (t.positions.len() - 1) as f64 + 1e-9 {
        return None;
    }
    let u = u.max(0.0);
    let i = (u.floor() as usize).min(t.positions.len() - 1);
    let f = u - i as f64;
    let a = t.positions[i];
    let b = t.positions.get(i + 1).copied().unwrap_or(a);
    Some(Vector2::new(
        a[0] + (b[0] - a[0]) * f,
        a[1] + (b[1] - a[1]) * f,
    ))
}

fn assumptions_hold(plan: &ScenarioPlan, scene: &SampledScene) -> bool {
    let robot = Vector2::new(scene.robot_start[0], scene.robot_start[1]);
    let goal = Vector2::new(scene.goal[0], scene.goal[1]);
    let r_robot = plan.robot.radius_m;
    let at0: Vec<(Vector2<f64>, f64)> = scene
        .pedestrians
        .iter()
        .filter_map(|p| p.at(0).map(|x| (x, p.radius_m)))
        .collect();
    plan.assumptions.iter().all(|a| match a {
        Assumption::MinStartClearance { distance_m } => at0
            .iter()
            .all(|(p, r)| (p - robot).norm() - r - r_robot >= *distance_m),
        Assumption::MinGoalClearance { distance_m } => scene.pedestrians.iter().all(|p| {
            p.positions
                .first()
                .is_none_or(|x| (x - goal).norm() >= *distance_m)
        }),
        Assumption::MinPedestrianSeparation { distance_m } => {
            at0.iter().enumerate().all(|(i, (p, r))| {
                at0[i + 1..]
                    .iter()
                    .all(|(q, s)| (p - q).norm() - r - s >= *distance_m)
            })
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::seed::stream_rng;

    #[test]
    fn path_timing_is_exact() {
        let path = vec![
            (Vector2::new(0.0, 0.0), 1.0),
            (Vector2::new(2.0, 0.0), 0.5),
            (Vector2::new(2.0, 1.0), 0.0),
        ];
        // wait 1 s, walk 2 m at 1 m/s, wait 0.5 s, walk 1 m, leave.
        assert_eq!(
            position_on_path(&path, 1.0, 0.5),
            Some(Vector2::new(0.0, 0.0))
        );
        assert_eq!(
            position_on_path(&path, 1.0, 2.0),
            Some(Vector2::new(1.0, 0.0))
        );
        assert_eq!(
            position_on_path(&path, 1.0, 3.2),
            Some(Vector2::new(2.0, 0.0))
        );
        let p = position_on_path(&path, 1.0, 4.0).unwrap();
        assert!((p - Vector2::new(2.0, 0.5)).norm() < 1e-12);
        assert_eq!(position_on_path(&path, 1.0, 4.6), None);
    }

    #[test]
    fn dists_sample_in_range() {
        let mut rng = stream_rng(1, "d", 0, 0);
        for _ in 0..200 {
            let u = sample_dist(
                &Dist::Uniform {
                    low: 1.0,
                    high: 2.0,
                },
                &mut rng,
            )
            .unwrap();
            assert!((1.0..=2.0).contains(&u));
            let t = sample_dist(
                &Dist::TruncatedNormal {
                    mean: 0.0,
                    std: 1.0,
                    low: 0.5,
                    high: 0.7,
                },
                &mut rng,
            )
            .unwrap();
            assert!((0.5..=0.7).contains(&t));
        }
        assert!(
            sample_dist(
                &Dist::Uniform {
                    low: 2.0,
                    high: 1.0
                },
                &mut rng
            )
            .is_err()
        );
    }

    #[test]
    fn interpolation_between_samples() {
        let data = TrackSet {
            dt_s: 0.4,
            tracks: vec![DataTrack {
                id: 3,
                start_step: 2,
                positions: vec![[0.0, 0.0], [0.4, 0.0], [0.8, 0.4]],
            }],
        };
        let t = &data.tracks[0];
        assert_eq!(interpolate(&data, t, 0.7), None);
        let p = interpolate(&data, t, 1.0).unwrap();
        assert!((p - Vector2::new(0.2, 0.0)).norm() < 1e-12);
        let p = interpolate(&data, t, 1.6).unwrap();
        assert!((p - Vector2::new(0.8, 0.4)).norm() < 1e-12);
        assert_eq!(interpolate(&data, t, 1.7), None);
    }
}
