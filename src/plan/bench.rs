//! The canonical closed-loop planner benchmark (`crowdspec bench planner`): pedestrians
//! crossing the robot's path at constant velocity, forecast by their true constant-velocity
//! motion with covariances that grow along the horizon, seeded.

use nalgebra::{Matrix2, Vector2};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::export::{ExportEpisode, OcpInstance};
use super::{Mpc, MpcSettings, PlanError, PlanRequest, Planner, SolveStatus, State};
use crate::predict::Forecast;
use crate::scenario::{ConstraintSpec, SolverMode};

/// A scripted pedestrian: constant velocity from `start`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchPedestrian {
    pub start: [f64; 2],
    pub velocity: [f64; 2],
    pub radius_m: f64,
}

/// One benchmark scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchScene {
    pub robot_start: [f64; 3],
    pub goal: [f64; 2],
    pub pedestrians: Vec<BenchPedestrian>,
    /// Forecast standard deviations: `sigma(t) = sigma0 + rate t`, along and across the
    /// walking direction.
    pub sigma0_m: f64,
    pub sigma_rate_along_m_s: f64,
    pub sigma_rate_across_m_s: f64,
}

/// The canonical scene: the robot drives from (0, 0) to (24, 0); `count` pedestrians cross its
/// line (half from each side) at x in [3, 21], with speeds 0.8..1.3 m/s and a small drift along x,
/// timed so that they reach the line between 1 s and 18 s; seeded by `seed` (ChaCha8).
pub fn canonical_scene(count: usize, seed: u64) -> BenchScene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut pedestrians = Vec::with_capacity(count);
    for i in 0..count {
        let x = rng.random_range(3.0..21.0);
        let speed = rng.random_range(0.8..1.3);
        let t_cross = rng.random_range(1.0..18.0);
        let side = if i % 2 == 0 { 1.0 } else { -1.0 };
        let drift = rng.random_range(-0.2..0.2);
        let vy = -side * speed;
        let y0 = -vy * t_cross;
        let x0 = x - drift * t_cross;
        pedestrians.push(BenchPedestrian {
            start: [x0, y0],
            velocity: [drift, vy],
            radius_m: 0.15,
        });
    }
    BenchScene {
        robot_start: [0.0, 0.0, 0.0],
        goal: [24.0, 0.0],
        pedestrians,
        sigma0_m: 0.05,
        sigma_rate_along_m_s: 0.12,
        sigma_rate_across_m_s: 0.06,
    }
}

impl BenchScene {
    /// True position of pedestrian `i` at time `t_s`.
    pub fn position(&self, i: usize, t_s: f64) -> Vector2<f64> {
        let p = &self.pedestrians[i];
        Vector2::new(p.start[0], p.start[1]) + Vector2::new(p.velocity[0], p.velocity[1]) * t_s
    }

    /// Forecast at time `t_s` for `steps` steps of `dt_s`.
    pub fn forecast(&self, t_s: f64, steps: usize, dt_s: f64) -> Forecast {
        let np = self.pedestrians.len();
        let mut mean = Vec::with_capacity(np * steps);
        let mut cov = Vec::with_capacity(np * steps);
        for (i, p) in self.pedestrians.iter().enumerate() {
            let v = Vector2::new(p.velocity[0], p.velocity[1]);
            let dir = if v.norm() > 1e-9 {
                v / v.norm()
            } else {
                Vector2::new(1.0, 0.0)
            };
            let rot = Matrix2::new(dir[0], -dir[1], dir[1], dir[0]);
            for k in 1..=steps {
                let tau = k as f64 * dt_s;
                mean.push(self.position(i, t_s + tau));
                let sa = self.sigma0_m + self.sigma_rate_along_m_s * tau;
                let sc = self.sigma0_m + self.sigma_rate_across_m_s * tau;
                let d = Matrix2::new(sa * sa, 0.0, 0.0, sc * sc);
                cov.push(rot * d * rot.transpose());
            }
        }
        Forecast::new(dt_s, steps, (0..np as u64).collect(), mean, cov)
    }
}

/// Per-step record of a closed-loop episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub solve_time_s: f64,
    pub qp_time_s: f64,
    /// The feedback phase (RTI) or the whole step (SQP): [`super::StepOutcome::feedback_time_s`].
    #[serde(default)]
    pub feedback_time_s: f64,
    pub sqp_iterations: u32,
    /// Accepted active-set Newton steps (see `MpcSettings::active_set_newton`).
    #[serde(default)]
    pub newton_steps: u32,
    /// clarabel solves of the step: its QPs plus second-order-correction re-solves.
    #[serde(default)]
    pub qp_solves: u32,
    /// clarabel's interior-point iterations over those solves.
    #[serde(default)]
    pub ipm_iterations: u32,
    pub status: SolveStatus,
    /// Smallest surface-to-surface distance to any pedestrian after the step (m).
    pub min_distance_m: f64,
}

/// A closed-loop episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    pub steps: Vec<StepRecord>,
    pub goal_reached: bool,
    pub final_distance_to_goal_m: f64,
    pub min_distance_m: f64,
}

/// An error between the planner's model and the plant: after every step the measured `px`,
/// `py` (m) and `v` (m/s) are moved by independent uniform errors in
/// `[-amplitude, amplitude]`, drawn from a stream seeded with `seed` (the same errors for every
/// configuration of a benchmark). RTI prepares at the predicted state, so this is what its
/// feedback has to absorb.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateNoise {
    pub amplitude: f64,
    pub seed: u64,
}

impl StateNoise {
    fn stream(&self) -> (f64, ChaCha8Rng) {
        (self.amplitude, ChaCha8Rng::seed_from_u64(self.seed))
    }
}

/// Closed loop: the robot follows `u_0` of each plan (RK4, the planner's own model, plus
/// `noise` where given), pedestrians follow their scripts; the episode ends when the robot is
/// within `goal_tolerance_m` of the goal, or after `max_steps`.
pub fn run_episode(
    settings: &MpcSettings,
    scene: &BenchScene,
    max_steps: usize,
    goal_tolerance_m: f64,
    noise: Option<StateNoise>,
    mut export: Option<&mut Vec<OcpInstance>>,
) -> Result<Episode, PlanError> {
    let mut noise = noise.map(|n| n.stream());
    let mut mpc = Mpc::new(settings.clone())?;
    let dt = settings.dt_s;
    let mut x = State::zeros();
    x[0] = scene.robot_start[0];
    x[1] = scene.robot_start[1];
    x[2] = scene.robot_start[2];
    let goal = Vector2::new(scene.goal[0], scene.goal[1]);
    let radii: Vec<f64> = scene.pedestrians.iter().map(|p| p.radius_m).collect();
    let mut steps = Vec::new();
    let mut min_all = f64::INFINITY;
    let mut reached = false;
    for step in 0..max_steps {
        let t = step as f64 * dt;
        let forecast = scene.forecast(t, settings.horizon_steps, dt);
        let req = PlanRequest {
            x0: x,
            goal,
            forecast: &forecast,
            pedestrian_radius_m: &radii,
            half_planes: &[],
            wall_segments: &[],
        };
        let before = mpc.qp_counters();
        let out = mpc.step(&req);
        let after = mpc.qp_counters();
        if let (Some(e), Some(report)) = (export.as_mut(), mpc.last_report()) {
            e.push(OcpInstance::from_step(step, settings, &out, report));
        }
        // the counters restart when the step had to build a new QP solver (a new layout)
        let (qp_solves, ipm_iterations) = if after.0 >= before.0 && after.1 >= before.1 {
            (after.0 - before.0, after.1 - before.1)
        } else {
            after
        };
        x = super::dynamics::rk4_step(&x, &out.input, dt, &settings.bicycle);
        if let Some((a, rng)) = noise.as_mut() {
            for i in [0usize, 1, 3] {
                x[i] += rng.random_range(-*a..=*a);
            }
        }
        let p = Vector2::new(x[0], x[1]);
        let mut dmin = f64::INFINITY;
        for (i, ped) in scene.pedestrians.iter().enumerate() {
            let d = (p - scene.position(i, t + dt)).norm() - settings.robot_radius_m - ped.radius_m;
            dmin = dmin.min(d);
        }
        min_all = min_all.min(dmin);
        steps.push(StepRecord {
            solve_time_s: out.solve_time_s,
            qp_time_s: out.qp_time_s,
            feedback_time_s: out.feedback_time_s,
            sqp_iterations: out.sqp_iterations,
            newton_steps: mpc.last_report().map_or(0, |r| r.newton_steps),
            qp_solves: u32::try_from(qp_solves).unwrap_or(u32::MAX),
            ipm_iterations: u32::try_from(ipm_iterations).unwrap_or(u32::MAX),
            status: out.status,
            min_distance_m: dmin,
        });
        if (p - goal).norm() <= goal_tolerance_m {
            reached = true;
            break;
        }
    }
    let p = Vector2::new(x[0], x[1]);
    Ok(Episode {
        steps,
        goal_reached: reached,
        final_distance_to_goal_m: (p - goal).norm(),
        min_distance_m: min_all,
    })
}

/// Summary of one benchmark configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BenchResult {
    pub constraint: String,
    pub mode: String,
    pub pedestrians: usize,
    pub horizon: usize,
    pub median_ms: f64,
    pub p95_ms: f64,
    pub max_ms: f64,
    /// Median and 95th percentile over steps of the latency from the measured state to the
    /// input (per-step minimum over the repeats): RTI's feedback phase; for SQP the whole step.
    #[serde(default)]
    pub feedback_median_ms: f64,
    #[serde(default)]
    pub feedback_p95_ms: f64,
    /// QPs per control step.
    pub iterations_mean: f64,
    /// Accepted active-set Newton steps per control step (not QPs).
    pub newton_mean: f64,
    /// Step time per QP solved (ms): the per-step minimum times summed over the steps that
    /// solved at least one QP, divided by their QP count. Separates the cost of one SQP
    /// iteration (what the problem size sets) from the number of iterations (what the
    /// problem's difficulty sets); the step time includes the active-set Newton attempts, so
    /// with those on it is an upper bound on one QP's cost. 0 when no step solved a QP.
    pub ms_per_qp: f64,
    /// clarabel's interior-point iterations per solve (second-order-correction re-solves
    /// included). 0 when nothing was solved.
    #[serde(default)]
    pub ipm_per_qp: f64,
    /// Time inside clarabel per interior-point iteration (microseconds; the per-step minimum
    /// of the QP time over the repeats, summed, over the iterations): the cost of one
    /// factorisation and its solves, which is what the QP's size sets. 0 when nothing was
    /// solved.
    #[serde(default)]
    pub us_per_ipm: f64,
    /// Share of the step time spent inside clarabel.
    pub qp_share: f64,
    /// Steps that ended with `IterationLimit` or `NumericalError`.
    pub failures: usize,
    /// Steps that applied the fallback (`Fallback`).
    pub fallbacks: usize,
    /// Steps that ended with `SolvedWithSlack`.
    pub with_slack: usize,
    /// RTI steps whose feedback solved no QP (the active set prepared at the predicted state
    /// held; the step's one QP is the preparation's); 0 for SQP rows.
    #[serde(default)]
    pub feedback_without_qp: usize,
    pub steps: usize,
    pub goal_reached: bool,
    pub min_distance_m: f64,
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let idx = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[idx.min(sorted.len() - 1)]
}

/// `num / den`, 0 when `den` is 0 (a mean over nothing).
fn ratio(num: f64, den: f64) -> f64 {
    if den > 0.0 { num / den } else { 0.0 }
}

/// Per step, the least-disturbed measurement of a time over the repeats, in ms.
fn step_minima_ms(repeats: &[Episode], time: fn(&StepRecord) -> f64) -> Vec<f64> {
    (0..repeats[0].steps.len())
        .map(|i| {
            repeats
                .iter()
                .filter_map(|e| e.steps.get(i))
                .map(time)
                .fold(f64::INFINITY, f64::min)
                * 1e3
        })
        .collect()
}

/// Reduce repeated episodes of one configuration: times are the per-step minimum over the
/// repeats (the least-disturbed measurement of the same deterministic computation), then
/// median / p95 / max over steps.
pub fn summarize(
    constraint: &str,
    mode: &str,
    pedestrians: usize,
    horizon: usize,
    repeats: &[Episode],
) -> BenchResult {
    let first = &repeats[0];
    let steps = &first.steps;
    let n = steps.len();
    let mut times = step_minima_ms(repeats, |s| s.solve_time_s);
    let mut feedback = step_minima_ms(repeats, |s| s.feedback_time_s);
    feedback.sort_by(f64::total_cmp);
    let (qp_step_ms, qps) = times
        .iter()
        .zip(steps)
        .filter(|(_, s)| s.sqp_iterations > 0)
        .fold((0.0, 0u64), |(t, q), (ms, s)| {
            (t + ms, q + u64::from(s.sqp_iterations))
        });
    let qp: f64 = steps.iter().map(|s| s.qp_time_s).sum();
    let qp_min_ms: f64 = step_minima_ms(repeats, |s| s.qp_time_s).iter().sum();
    let solves: u64 = steps.iter().map(|s| u64::from(s.qp_solves)).sum();
    let ipm: u64 = steps.iter().map(|s| u64::from(s.ipm_iterations)).sum();
    let total: f64 = steps.iter().map(|s| s.solve_time_s).sum();
    times.sort_by(f64::total_cmp);
    let count = |f: &dyn Fn(SolveStatus) -> bool| steps.iter().filter(|s| f(s.status)).count();
    let mean = |f: fn(&StepRecord) -> f64| ratio(steps.iter().map(f).sum(), n as f64);
    BenchResult {
        constraint: constraint.to_string(),
        mode: mode.to_string(),
        pedestrians,
        horizon,
        median_ms: quantile(&times, 0.5),
        p95_ms: quantile(&times, 0.95),
        max_ms: times.last().copied().unwrap_or(0.0),
        feedback_median_ms: quantile(&feedback, 0.5),
        feedback_p95_ms: quantile(&feedback, 0.95),
        iterations_mean: mean(|s| f64::from(s.sqp_iterations)),
        newton_mean: mean(|s| f64::from(s.newton_steps)),
        ms_per_qp: ratio(qp_step_ms, qps as f64),
        ipm_per_qp: ratio(ipm as f64, solves as f64),
        us_per_ipm: ratio(qp_min_ms * 1e3, ipm as f64),
        qp_share: ratio(qp, total),
        failures: count(&|s| {
            matches!(s, SolveStatus::IterationLimit | SolveStatus::NumericalError)
        }),
        fallbacks: count(&|s| s == SolveStatus::Fallback),
        with_slack: count(&|s| s == SolveStatus::SolvedWithSlack),
        feedback_without_qp: if mode == mode_name(SolverMode::Rti) {
            steps.iter().filter(|s| s.sqp_iterations == 1).count()
        } else {
            0
        },
        steps: n,
        goal_reached: first.goal_reached,
        min_distance_m: first.min_distance_m,
    }
}

/// The constraint families of the benchmark with their default parameters.
pub fn bench_constraints() -> Vec<(&'static str, ConstraintSpec)> {
    vec![
        (
            "hard",
            ConstraintSpec::Hard {
                sigma_multiple: 1.0,
            },
        ),
        ("chance", ConstraintSpec::Chance { delta: 0.05 }),
        ("cbf", ConstraintSpec::Cbf { gamma: 0.3 }),
    ]
}

fn mode_name(m: SolverMode) -> &'static str {
    match m {
        SolverMode::Sqp => "sqp",
        SolverMode::Rti => "rti",
    }
}

/// Options of [`run_bench`].
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Scene seed. Default 1.
    pub seed: u64,
    /// Repeats per configuration, interleaved across configurations (per-step minimum time is
    /// reported). Default 3.
    pub repeats: usize,
    /// Episode cap in steps. Default 75 (30 s).
    pub max_steps: usize,
    /// Also run the scaling study. Default true.
    pub scaling: bool,
    /// Record every OCP instance of the canonical runs.
    pub export: bool,
    /// The planner's `MpcSettings::active_set_newton`. Default true (the planner's default).
    pub active_set_newton: bool,
    /// The planner's `MpcSettings::multi_start_max`. Default the planner's default.
    pub multi_start_max: u32,
    /// The plant's state error per step ([`StateNoise::amplitude`], seeded with `seed`);
    /// 0 (the default): the plant is the planner's model.
    pub state_noise: f64,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            seed: 1,
            repeats: 3,
            max_steps: 75,
            scaling: true,
            export: false,
            active_set_newton: MpcSettings::default().active_set_newton,
            multi_start_max: MpcSettings::default().multi_start_max,
            state_noise: 0.0,
        }
    }
}

/// Everything `crowdspec bench planner` reports.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct BenchReport {
    pub machine: String,
    /// Canonical closed loop: 20 pedestrians, N = 12, every constraint and mode.
    pub results: Vec<BenchResult>,
    /// Scaling: every constraint, both modes, pedestrians 5/20/50/100 at N = 12,
    /// N = 4/8/20 at 20 pedestrians, and N = 4/8/12/20 in free space (no pedestrians: the three
    /// constraints give the same problem there).
    pub scaling: Vec<BenchResult>,
    #[serde(skip)]
    pub export: Vec<ExportEpisode>,
}

/// One benchmark configuration: its constraint label, settings and scene (the row's mode,
/// horizon and pedestrian count are those of the settings and the scene).
struct Config {
    constraint: &'static str,
    settings: MpcSettings,
    scene: BenchScene,
    /// Export name (canonical runs only, with `--export`).
    export: Option<String>,
}

/// Give each exported instance the per-step minimum of its times over the repeats (the
/// figure the benchmark rows use; the instances are recorded in the first repeat, and every
/// repeat solves the same problems).
fn least_disturbed_times(
    export: &mut [ExportEpisode],
    configs: &[Config],
    episodes: &[Vec<Episode>],
) {
    let exported = configs
        .iter()
        .zip(episodes)
        .filter(|(c, _)| c.export.is_some());
    for (e, (_, eps)) in export.iter_mut().zip(exported) {
        for inst in &mut e.instances {
            let min = |f: fn(&StepRecord) -> f64| {
                eps.iter()
                    .filter_map(|ep| ep.steps.get(inst.step))
                    .map(f)
                    .fold(f64::INFINITY, f64::min)
            };
            let t = &mut inst.solution.timing;
            t.solve_time_s = min(|s| s.solve_time_s);
            t.qp_time_s = min(|s| s.qp_time_s);
            t.feedback_time_s = min(|s| s.feedback_time_s);
        }
    }
}

/// Run the canonical benchmark (and the scaling study).
///
/// The repeats are interleaved: each repeat runs every configuration once, in a fixed order,
/// so the per-step minimum of a configuration combines runs several seconds apart and a slow
/// phase of the machine (seen on shared virtual machines: the same run 30 % slower for a few
/// seconds) does not bias one configuration.
/// The benchmark's configurations: the canonical ones (every constraint in both modes at 20
/// pedestrians and the default horizon, exported when asked) first, then the scaling sweep
/// when on; and how many are canonical.
fn bench_configs(opts: &BenchOptions) -> (Vec<Config>, usize) {
    // every constraint in both modes at one scene size and horizon; canonical rows are exported
    let configs_at = |peds: usize, n: usize, canonical: bool| {
        let scene = canonical_scene(peds, opts.seed);
        let mut out = Vec::new();
        for (name, c) in bench_constraints() {
            for mode in [SolverMode::Sqp, SolverMode::Rti] {
                out.push(Config {
                    constraint: name,
                    settings: MpcSettings {
                        constraint: c.clone(),
                        horizon_steps: n,
                        mode,
                        active_set_newton: opts.active_set_newton,
                        multi_start_max: opts.multi_start_max,
                        ..MpcSettings::default()
                    },
                    scene: scene.clone(),
                    export: (canonical && opts.export)
                        .then(|| format!("canonical/{name}/{}", mode_name(mode))),
                });
            }
        }
        out
    };
    let defaults = MpcSettings::default();
    let mut configs = configs_at(20, defaults.horizon_steps, true);
    let canonical = configs.len();
    if opts.scaling {
        let mut sizes: Vec<(usize, usize)> = [5, 20, 50, 100].iter().map(|&p| (p, 12)).collect();
        sizes.extend([4, 8, 20].iter().map(|&n| (20, n)));
        // free space: the horizon sweep without a crowd separates the solver's own growth in N
        // from that of the problem (a longer horizon sees, and bends around, more pedestrians)
        sizes.extend([4, 8, 12, 20].iter().map(|&n| (0, n)));
        for (peds, n) in sizes {
            configs.extend(configs_at(peds, n, false));
        }
    }
    (configs, canonical)
}

pub fn run_bench(machine: String, opts: &BenchOptions) -> Result<BenchReport, PlanError> {
    let (configs, canonical) = bench_configs(opts);
    let mut episodes: Vec<Vec<Episode>> = vec![Vec::new(); configs.len()];
    let mut export = Vec::new();
    let noise = (opts.state_noise > 0.0).then_some(StateNoise {
        amplitude: opts.state_noise,
        seed: opts.seed,
    });
    for r in 0..opts.repeats.max(1) {
        for (c, eps) in configs.iter().zip(episodes.iter_mut()) {
            let mut recorded = Vec::new();
            let rec = (r == 0 && c.export.is_some()).then_some(&mut recorded);
            eps.push(run_episode(
                &c.settings,
                &c.scene,
                opts.max_steps,
                0.6,
                noise,
                rec,
            )?);
            if let (0, Some(name)) = (r, &c.export) {
                export.push(ExportEpisode {
                    name: name.clone(),
                    instances: recorded,
                });
            }
        }
    }
    least_disturbed_times(&mut export, &configs, &episodes);
    let mut rows: Vec<BenchResult> = configs
        .iter()
        .zip(&episodes)
        .map(|(c, eps)| {
            summarize(
                c.constraint,
                mode_name(c.settings.mode),
                c.scene.pedestrians.len(),
                c.settings.horizon_steps,
                eps,
            )
        })
        .collect();
    let scaling = rows.split_off(canonical);
    Ok(BenchReport {
        machine,
        results: rows,
        scaling,
        export,
    })
}
