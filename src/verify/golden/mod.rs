//! Golden outputs: one canonical result per scenario in `golden/results/<name>.yaml`,
//! with the exact fields (n, k, verdicts, failing runs and their seeds, the plan's content
//! hash and the crate version), rounded statistics (bounds rounded in the safe direction: an
//! upper bound up, a lower bound down, 4 decimals; means and per-run values to 3 decimals),
//! and the median solve and step times as information only (never compared as a change).
//!
//! `golden diff` ([`diff`]) lists every change between a new result and the golden one and
//! tests whether it exceeds Monte Carlo noise. Files written before plan hashes, per-run
//! values and timings existed are read with those fields absent.

mod diff;

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::result::{BoundSide, CheckResult, PerRunMetrics, ScenarioResult, Verdict};
use super::stats::{round_down, round_up};

pub use diff::*;

/// Decimals of stored bounds and p-values.
pub const BOUND_DECIMALS: usize = 4;
/// Decimals of stored means.
pub const MEAN_DECIMALS: usize = 3;
/// Default level at which a rate change counts as exceeding Monte Carlo noise.
pub const DEFAULT_DIFF_ALPHA: f64 = 0.05;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoldenExpectation {
    pub id: String,
    pub claim: String,
    pub confidence: f64,
    pub n: u64,
    pub k: u64,
    /// Verdict of this expectation alone at its confidence (independent of what else
    /// was checked with it; the Holm verdict depends on the whole check).
    pub verdict: Verdict,
    pub bound_side: BoundSide,
    /// Rounded in the safe direction.
    pub bound: f64,
    pub failing_runs: Vec<u32>,
    pub failing_seeds: Vec<String>,
    /// Order-statistic bound of a quantile claim (seconds, rounded up), when finite.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quantile_bound_s: Option<f64>,
    /// Sequential mode: the state the SPRT stopped in (`verdict` is the SPRT's verdict).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sequential: Option<String>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoldenMetrics {
    pub goal_rate: f64,
    pub collision_rate: f64,
    pub success_rate: f64,
    pub path_length_m_mean: f64,
    pub time_to_goal_s_mean: Option<f64>,
    pub min_distance_m_mean: Option<f64>,
    pub min_distance_m_min: Option<f64>,
    pub time_below_safety_s_mean: f64,
    pub time_intimate_s_mean: f64,
    pub time_personal_s_mean: f64,
    pub fallbacks: u64,
    pub unsolved_steps: u64,
    pub control_steps: u64,
    pub acceptance_rate: f64,
    /// Scene draws behind the acceptance rate (absent in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_draws: Option<u64>,
}

/// Per-run values (finished runs, in run order), rounded to 3 decimals, for the seed-paired
/// metric tests of `golden diff`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoldenPerRun {
    pub runs: Vec<u32>,
    pub min_distance_m: Vec<Option<f64>>,
    pub path_length_m: Vec<f64>,
    pub time_to_goal_s: Vec<Option<f64>>,
    pub unsolved_steps: Vec<u32>,
}

impl GoldenPerRun {
    fn of(p: &PerRunMetrics) -> Option<Self> {
        (!p.runs.is_empty()).then(|| GoldenPerRun {
            runs: p.runs.clone(),
            min_distance_m: p.min_distance_m.iter().map(|v| v.map(near)).collect(),
            path_length_m: p.path_length_m.iter().copied().map(near).collect(),
            time_to_goal_s: p.time_to_goal_s.iter().map(|v| v.map(near)).collect(),
            unsolved_steps: p.unsolved_steps.clone(),
        })
    }

    /// Each compared metric: its name, and its value per run (runs without a value left out).
    pub fn series(&self) -> Vec<(&'static str, Vec<(u32, f64)>)> {
        let keep = |v: &[Option<f64>]| -> Vec<(u32, f64)> {
            self.runs
                .iter()
                .zip(v)
                .filter_map(|(&r, x)| x.map(|x| (r, x)))
                .collect()
        };
        let all = |v: Vec<f64>| self.runs.iter().copied().zip(v).collect();
        vec![
            ("min distance (m)", keep(&self.min_distance_m)),
            ("path length (m)", all(self.path_length_m.clone())),
            ("time to goal (s)", keep(&self.time_to_goal_s)),
            (
                "unsolved steps",
                all(self.unsolved_steps.iter().map(|&u| f64::from(u)).collect()),
            ),
        ]
    }
}

/// Wall-clock medians (ms), stored and shown as information only: they vary with the
/// machine and its load, so they never make a diff, a verdict or an exit code.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoldenTiming {
    pub solve_ms_median: f64,
    pub step_ms_median: f64,
}

/// The canonical result of one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoldenResult {
    pub scenario: String,
    pub source: String,
    /// sha256 of the compiled plan ([`super::store::plan_hash`]): equal hashes mean the same
    /// scenario, so a change is the code's behaviour (absent in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plan_hash: Option<String>,
    /// Version of crowdspec that wrote the file (absent in older files).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crowdspec_version: Option<String>,
    pub master_seed: u64,
    pub runs: u32,
    pub errored_runs: Vec<u32>,
    /// Runs with a collision / that missed the goal (so rates can be paired by seed).
    pub collision_runs: Vec<u32>,
    pub goal_missed_runs: Vec<u32>,
    pub expectations: Vec<GoldenExpectation>,
    pub metrics: GoldenMetrics,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_run: Option<GoldenPerRun>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timing: Option<GoldenTiming>,
}

fn near(x: f64) -> f64 {
    let s = 10f64.powi(MEAN_DECIMALS as i32);
    let r = (x * s).round() / s;
    if r == 0.0 { 0.0 } else { r }
}

impl GoldenResult {
    pub fn from_scenario(s: &ScenarioResult) -> Self {
        let m = &s.metrics;
        GoldenResult {
            scenario: s.name.clone(),
            source: s.source.clone(),
            plan_hash: (!s.plan_hash.is_empty()).then(|| s.plan_hash.clone()),
            crowdspec_version: Some(env!("CARGO_PKG_VERSION").to_string()),
            master_seed: s.master_seed,
            runs: s.runs_done,
            errored_runs: s.errors.iter().map(|e| e.run).collect(),
            collision_runs: s.collision_runs.clone(),
            goal_missed_runs: s.goal_missed_runs.clone(),
            expectations: s
                .expectations
                .iter()
                .map(|e| GoldenExpectation {
                    id: e.id.clone(),
                    claim: e.claim.clone(),
                    confidence: e.confidence,
                    n: e.n,
                    k: e.k,
                    verdict: e.verdict_alone,
                    bound_side: e.bound_side,
                    bound: match e.bound_side {
                        BoundSide::Upper => round_up(e.bound, BOUND_DECIMALS),
                        BoundSide::Lower => round_down(e.bound, BOUND_DECIMALS),
                    },
                    failing_runs: e.failing_runs.clone(),
                    failing_seeds: e.failing_seeds.clone(),
                    quantile_bound_s: e
                        .quantile
                        .as_ref()
                        .and_then(|q| q.bound_s)
                        .map(|b| round_up(b, BOUND_DECIMALS)),
                    sequential: e.sequential.as_ref().map(|q| q.state.clone()),
                })
                .collect(),
            metrics: GoldenMetrics {
                goal_rate: near(m.goal_rate),
                collision_rate: near(m.collision_rate),
                success_rate: near(m.success_rate),
                path_length_m_mean: near(m.path_length_m_mean),
                time_to_goal_s_mean: m.time_to_goal_s_mean.map(near),
                min_distance_m_mean: m.min_distance_m_mean.map(near),
                min_distance_m_min: m.min_distance_m_min.map(near),
                time_below_safety_s_mean: near(m.time_below_safety_s_mean),
                time_intimate_s_mean: near(m.time_intimate_s_mean),
                time_personal_s_mean: near(m.time_personal_s_mean),
                fallbacks: m.fallbacks,
                unsolved_steps: m.unsolved_steps,
                control_steps: m.control_steps,
                acceptance_rate: near(m.acceptance_rate),
                scene_draws: Some(m.scene_draws),
            },
            per_run: GoldenPerRun::of(&s.per_run),
            timing: (s.timing.solve_ms_median > 0.0 || s.timing.step_ms_median > 0.0).then(|| {
                GoldenTiming {
                    solve_ms_median: near(s.timing.solve_ms_median),
                    step_ms_median: near(s.timing.step_ms_median),
                }
            }),
        }
    }

    /// Runs that finished (all runs but the errored ones).
    pub fn finished(&self) -> BTreeSet<u32> {
        let err: BTreeSet<u32> = self.errored_runs.iter().copied().collect();
        (0..self.runs).filter(|r| !err.contains(r)).collect()
    }

    pub fn to_yaml(&self) -> String {
        serde_yaml_ng::to_string(self).unwrap_or_default()
    }
}

/// Golden results of a check (one per scenario, in check order).
pub fn golden_of(result: &CheckResult) -> Vec<GoldenResult> {
    result
        .scenarios
        .iter()
        .map(GoldenResult::from_scenario)
        .collect()
}

/// The file of a scenario's golden result under `dir`.
pub fn golden_path(dir: &Path, scenario: &str) -> PathBuf {
    dir.join(format!("{}.yaml", super::store::file_stem(scenario)))
}

#[derive(Debug, thiserror::Error)]
pub enum GoldenError {
    #[error("{path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error(
        "golden folder {0} does not exist (a mistyped --golden? `crowdspec golden accept --golden DIR` creates it)"
    )]
    MissingFolder(PathBuf),
    #[error(
        "refusing to accept failing claims as golden: {0} (fix them, or pass --allow-fail to accept them anyway)"
    )]
    Refused(String),
}

pub fn read_golden(dir: &Path, scenario: &str) -> Result<Option<GoldenResult>, GoldenError> {
    let path = golden_path(dir, scenario);
    match std::fs::read_to_string(&path) {
        Ok(t) => serde_yaml_ng::from_str(&t)
            .map(Some)
            .map_err(|e| GoldenError::Io {
                path,
                message: e.to_string(),
            }),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(GoldenError::Io {
            path,
            message: e.to_string(),
        }),
    }
}

pub fn write_golden(dir: &Path, g: &GoldenResult) -> Result<PathBuf, GoldenError> {
    let path = golden_path(dir, &g.scenario);
    std::fs::create_dir_all(dir)
        .and_then(|_| std::fs::write(&path, g.to_yaml()))
        .map_err(|e| GoldenError::Io {
            path: path.clone(),
            message: e.to_string(),
        })?;
    Ok(path)
}

/// Every golden file in `dir` (`*.yaml`, in name order) with its path.
pub fn read_all(dir: &Path) -> Result<Vec<(PathBuf, GoldenResult)>, GoldenError> {
    if !dir.is_dir() {
        return Err(GoldenError::MissingFolder(dir.to_path_buf()));
    }
    let io = |e: std::io::Error| GoldenError::Io {
        path: dir.to_path_buf(),
        message: e.to_string(),
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == "yaml"))
        .collect();
    files.sort();
    files
        .into_iter()
        .map(|path| {
            let text = std::fs::read_to_string(&path).map_err(|e| GoldenError::Io {
                path: path.clone(),
                message: e.to_string(),
            })?;
            serde_yaml_ng::from_str(&text)
                .map(|g| (path.clone(), g))
                .map_err(|e| GoldenError::Io {
                    path,
                    message: e.to_string(),
                })
        })
        .collect()
}

/// A golden file whose scenario the new results no longer have.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RemovedScenario {
    pub scenario: String,
    pub source: String,
    pub file: PathBuf,
    /// New scenarios (no golden file yet) of the same source file: it may have been renamed
    /// to one of these.
    pub renamed_to: Vec<String>,
}

/// Golden files in `dir` of scenarios that are gone: their source file was checked and no
/// longer has them, or their source file no longer exists. Golden files of source files that
/// were simply not part of this check are left alone.
pub fn removed(dir: &Path, new: &[GoldenResult]) -> Result<Vec<RemovedScenario>, GoldenError> {
    let names: BTreeSet<&str> = new.iter().map(|g| g.scenario.as_str()).collect();
    let sources: BTreeSet<&str> = new.iter().map(|g| g.source.as_str()).collect();
    let all = read_all(dir)?;
    let have: BTreeSet<&str> = all.iter().map(|(_, g)| g.scenario.as_str()).collect();
    Ok(all
        .iter()
        .filter(|(_, g)| !names.contains(g.scenario.as_str()))
        .filter(|(_, g)| sources.contains(g.source.as_str()) || !Path::new(&g.source).exists())
        .map(|(path, g)| RemovedScenario {
            scenario: g.scenario.clone(),
            source: g.source.clone(),
            file: path.clone(),
            renamed_to: new
                .iter()
                .filter(|n| n.source == g.source && !have.contains(n.scenario.as_str()))
                .map(|n| n.scenario.clone())
                .collect(),
        })
        .collect())
}

/// What `golden accept` did.
#[derive(Debug, Clone, PartialEq)]
pub struct Accepted {
    pub written: Vec<PathBuf>,
    pub removed: Vec<RemovedScenario>,
}

/// The failing claims of a result (Holm verdict or verdict alone FAIL), as `scenario/id`.
pub fn failing_claims(result: &CheckResult) -> Vec<String> {
    result
        .scenarios
        .iter()
        .flat_map(|s| {
            s.expectations
                .iter()
                .filter(|e| e.verdict == Verdict::Fail || e.verdict_alone == Verdict::Fail)
                .map(move |e| format!("{}/{}", s.name, e.id))
        })
        .collect()
}

/// `golden accept`: refuses a result with a failing claim unless `allow_fail`, writes one
/// golden file per scenario into `dir` (created if needed) and deletes the golden files of
/// removed scenarios ([`removed`]).
pub fn accept(dir: &Path, result: &CheckResult, allow_fail: bool) -> Result<Accepted, GoldenError> {
    let failing = failing_claims(result);
    if !failing.is_empty() && !allow_fail {
        return Err(GoldenError::Refused(failing.join(", ")));
    }
    let new = golden_of(result);
    let gone = if dir.is_dir() {
        removed(dir, &new)?
    } else {
        vec![]
    };
    let mut written = Vec::new();
    for g in &new {
        written.push(write_golden(dir, g)?);
    }
    for r in &gone {
        std::fs::remove_file(&r.file).map_err(|e| GoldenError::Io {
            path: r.file.clone(),
            message: e.to_string(),
        })?;
    }
    Ok(Accepted {
        written,
        removed: gone,
    })
}
