//! `crowdspec bench mc`: Monte Carlo throughput (runs per second with 1 and 2 threads, and
//! the speed-up), and the closed-loop step time (predict + plan + simulate) with 20
//! pedestrians, on a built-in scene. Figures go to `book/`, never into timed unit tests.

use std::path::PathBuf;
use std::time::Instant;

use serde::Serialize;

use super::stack::{DataCache, prepare};
use super::{Prepared, run_many};
use crate::scenario::*;

/// Ensemble folders tried in order when `--model` is not given (the leave-one-out splits).
pub const DEFAULT_MODELS: [&str; 5] = [
    "models/zara1",
    "models/eth",
    "models/hotel",
    "models/univ",
    "models/zara2",
];

#[derive(Debug, Clone)]
pub struct BenchMcSettings {
    /// Runs per thread setting.
    pub runs: u32,
    /// Closed-loop steps to time (whole episodes, until at least this many).
    pub steps: usize,
    /// Ensemble model folder (relative to the working directory); `None`: the first of
    /// [`DEFAULT_MODELS`] that exists.
    pub model: Option<String>,
    pub data_dir: Option<PathBuf>,
    /// How the 20 pedestrians move (scripted, or a crowd model with its defaults).
    pub behavior: Behavior,
}

/// A reactive behaviour with every parameter at its default, by model name
/// (`scripted`, `social_force`, `orca`), as `bench mc --crowd` names it.
pub fn default_behavior(name: &str) -> Option<Behavior> {
    use crate::sim::crowd::{OrcaParams, SocialForceParams};
    let f = Dist::fixed;
    let model = match name {
        "scripted" => return Some(Behavior::Scripted),
        "social_force" => {
            let d = SocialForceParams::default();
            CrowdModel::SocialForce {
                tau_s: f(d.tau_s),
                a_m_s2: f(d.a_m_s2),
                b_m: f(d.b_m),
                lambda: f(d.lambda),
                wall_a_m_s2: f(d.wall_a_m_s2),
                wall_b_m: f(d.wall_b_m),
            }
        }
        "orca" => {
            let d = OrcaParams::default();
            CrowdModel::Orca {
                time_horizon_s: f(d.time_horizon_s),
                wall_time_horizon_s: f(d.wall_time_horizon_s),
                neighbour_distance_m: f(d.neighbour_distance_m),
            }
        }
        _ => return None,
    };
    Some(Behavior::Reactive(Reaction {
        model,
        sees_robot: true,
        avoids_pedestrians: true,
    }))
}

impl BenchMcSettings {
    /// At least one run and one step: the figures are medians and ratios of what is timed.
    pub fn validate(&self) -> Result<(), String> {
        if self.runs == 0 || self.steps == 0 {
            return Err(format!(
                "--runs and --steps must be at least 1 (got --runs {}, --steps {})",
                self.runs, self.steps
            ));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Serialize)]
pub struct ThroughputFigure {
    pub threads: usize,
    pub runs: u32,
    pub wall_s: f64,
    pub runs_per_s: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct BenchMcReport {
    pub predictor: String,
    pub pedestrians: usize,
    pub throughput: Vec<ThroughputFigure>,
    pub speedup_2_threads: f64,
    pub step_ms_median: f64,
    pub step_ms_p90: f64,
    pub steps_timed: usize,
    pub available_cores: usize,
}

impl BenchMcReport {
    pub fn text(&self) -> String {
        let mut o = format!(
            "bench mc: built-in scene with {} pedestrians, predictor {}, MPC (CBF, RTI); {} cores available\n",
            self.pedestrians, self.predictor, self.available_cores
        );
        for t in &self.throughput {
            o.push_str(&format!(
                "  {} thread(s): {} runs in {:.2} s = {:.2} runs/s\n",
                t.threads, t.runs, t.wall_s, t.runs_per_s
            ));
        }
        o.push_str(&format!(
            "  speed-up 1 -> 2 threads: {:.2}x\n  closed-loop step (predict + plan + simulate): median {:.3} ms, p90 {:.3} ms over {} steps\n",
            self.speedup_2_threads, self.step_ms_median, self.step_ms_p90, self.steps_timed
        ));
        o
    }
}

/// The benchmark scene: an open area, the robot crossing it, 20 pedestrians walking between
/// random points.
pub fn bench_plan(predictor: PredictorKind, pedestrians: u32, behavior: &Behavior) -> ScenarioPlan {
    let u = |low: f64, high: f64| Dist::Uniform { low, high };
    let peds = (0..pedestrians)
        .map(|i| {
            PedestrianSpec::Scripted(ScriptedPedestrians {
                name: format!("p{i}"),
                count: 1,
                spacing_m: [0.0, 0.0],
                radius_m: Dist::fixed(0.15),
                start_time_s: u(0.0, 4.0),
                speed_m_s: u(0.8, 1.4),
                waypoints: vec![
                    Waypoint {
                        x_m: u(-2.0, 14.0),
                        y_m: u(-6.0, 6.0),
                        wait_s: Dist::fixed(0.0),
                    },
                    Waypoint {
                        x_m: u(-2.0, 14.0),
                        y_m: u(-6.0, 6.0),
                        wait_s: Dist::fixed(0.0),
                    },
                ],
                noise: vec![],
                behavior: behavior.clone(),
            })
        })
        .collect();
    ScenarioPlan {
        language_version: LANGUAGE_VERSION,
        name: "bench_mc".into(),
        source: "<built-in>".into(),
        description: Some("crowdspec bench mc scene".into()),
        sweep: vec![],
        world: World {
            shape: WorldShape::Open,
            obstacles: vec![],
            dt_s: 0.4,
            time_limit_s: 30.0,
        },
        robot: Robot {
            start_x_m: Dist::fixed(0.0),
            start_y_m: Dist::fixed(0.0),
            start_heading_rad: Dist::fixed(0.0),
            goal_x_m: Dist::fixed(12.0),
            goal_y_m: Dist::fixed(0.0),
            goal_tolerance_m: 0.6,
            radius_m: 0.3,
            limits: RobotLimits::default(),
        },
        pedestrians: peds,
        noise: vec![],
        predictor: PredictorSpec {
            kind: predictor,
            stochastic: true,
            horizon_steps: 12,
            calibrated: false,
        },
        planner: PlannerSpec {
            constraint: ConstraintSpec::Cbf { gamma: 0.3 },
            horizon_steps: 12,
            mode: SolverMode::Rti,
            max_pedestrians: 8,
            weights: Weights::default(),
        },
        runs: RunPlan {
            mode: RunMode::Fixed { count: 0 },
            master_seed: 2024,
            paired: None,
        },
        assumptions: vec![Assumption::MinStartClearance { distance_m: 0.5 }],
        expectations: vec![],
        needs_data: false,
    }
}

fn pool(threads: usize) -> Result<rayon::ThreadPool, String> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| e.to_string())
}

fn prepared(
    kind: PredictorKind,
    data_dir: Option<&PathBuf>,
    behavior: &Behavior,
) -> Result<Prepared, String> {
    let plan = bench_plan(kind, 20, behavior);
    prepare(
        &plan,
        std::path::Path::new("."),
        data_dir,
        &mut DataCache::default(),
    )
    .map_err(|e| e.to_string())
}

pub fn bench_mc(s: &BenchMcSettings) -> Result<BenchMcReport, String> {
    s.validate()?;
    let model = s.model.clone().unwrap_or_else(|| {
        DEFAULT_MODELS
            .iter()
            .find(|m| std::path::Path::new(m).is_dir())
            .unwrap_or(&DEFAULT_MODELS[0])
            .to_string()
    });
    let (p, predictor) = match prepared(
        PredictorKind::Ensemble {
            model: model.clone(),
            model_digest: None,
        },
        s.data_dir.as_ref(),
        &s.behavior,
    ) {
        Ok(p) => (p, format!("ensemble ({model})")),
        Err(e) => {
            eprintln!(
                "note: ensemble unavailable ({e}); timing the constant-velocity predictor instead"
            );
            (
                prepared(
                    PredictorKind::ConstantVelocity,
                    s.data_dir.as_ref(),
                    &s.behavior,
                )?,
                "constant velocity (ensemble unavailable)".to_string(),
            )
        }
    };
    // Closed-loop steps, one thread, whole episodes.
    let mut step_ms = Vec::new();
    let mut run = 1000;
    while step_ms.len() < s.steps {
        let mut trace = crate::sim::Trace::default();
        crate::sim::run_episode(&p.plan, &p.replay, &p.stack, run, Some(&mut trace))
            .map_err(|e| e.to_string())?;
        step_ms.extend(trace.step_ms);
        run += 1;
    }
    step_ms.sort_by(f64::total_cmp);
    let q = |f: f64| step_ms[((step_ms.len() - 1) as f64 * f).round() as usize];
    let (median, p90) = (q(0.5), q(0.9));
    // Throughput.
    let runs: Vec<u32> = (0..s.runs).collect();
    let mut throughput = Vec::new();
    for threads in [1, 2] {
        let pl = pool(threads)?;
        let t0 = Instant::now();
        let recs = pl.install(|| run_many(&p.plan, &p.replay, &p.stack, &runs, None));
        let wall = t0.elapsed().as_secs_f64();
        if let Some(e) = recs.iter().find(|r| r.metrics().is_none()) {
            return Err(format!("run {} errored: {:?}", e.run, e.outcome));
        }
        throughput.push(ThroughputFigure {
            threads,
            runs: s.runs,
            wall_s: wall,
            runs_per_s: f64::from(s.runs) / wall,
        });
    }
    Ok(BenchMcReport {
        predictor,
        pedestrians: 20,
        speedup_2_threads: throughput[1].runs_per_s / throughput[0].runs_per_s,
        throughput,
        step_ms_median: median,
        step_ms_p90: p90,
        steps_timed: step_ms.len(),
        available_cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
    })
}
