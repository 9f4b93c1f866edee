//! Golden outputs: one canonical result per scenario in `golden/results/<name>.yaml`,
//! with the exact fields (n, k, verdicts, failing runs and their seeds) and rounded
//! statistics (bounds rounded in the safe direction: an upper bound up, a lower bound
//! down, 4 decimals; means to 3 decimals). Wall-clock figures are never stored.
//!
//! `golden diff` lists every change between a new result and the golden one and says
//! for each rate whether the change exceeds Monte Carlo noise: exact McNemar on the
//! runs both results share when they used the same seeds (same scenario name and master
//! seed, so run `i` saw the same scene), Fisher's exact test otherwise.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::result::{BoundSide, CheckResult, ScenarioResult, Verdict};
use super::stats::{self, ChangeTest, Comparison, round_down, round_up};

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
}

/// The canonical result of one scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GoldenResult {
    pub scenario: String,
    pub source: String,
    pub master_seed: u64,
    pub runs: u32,
    pub errored_runs: Vec<u32>,
    /// Runs with a collision / that missed the goal (so rates can be paired by seed).
    pub collision_runs: Vec<u32>,
    pub goal_missed_runs: Vec<u32>,
    pub expectations: Vec<GoldenExpectation>,
    pub metrics: GoldenMetrics,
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
            },
        }
    }

    /// Runs that finished (all runs but the errored ones).
    fn finished(&self) -> BTreeSet<u32> {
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

/// One changed field.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FieldChange {
    /// Dotted path, e.g. `expectations.collision.k`.
    pub field: String,
    pub golden: String,
    pub new: String,
}

/// One compared rate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RateChange {
    /// e.g. `collision`, `goal missed`, `expectation clearance`.
    pub rate: String,
    pub golden_k: u64,
    pub golden_n: u64,
    pub new_k: u64,
    pub new_n: u64,
    pub comparison: Comparison,
    /// Runs with the event only in the golden result / only in the new one (paired case).
    pub only_golden: Vec<u32>,
    pub only_new: Vec<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioDiff {
    pub scenario: String,
    /// No golden file yet.
    pub new_scenario: bool,
    /// Paired by seed (same master seed): McNemar; otherwise Fisher.
    pub paired: bool,
    pub changes: Vec<FieldChange>,
    /// Every rate compared (changed or not), so a report can plot them.
    pub rates: Vec<RateChange>,
}

impl ScenarioDiff {
    pub fn is_empty(&self) -> bool {
        !self.new_scenario && self.changes.is_empty()
    }
    pub fn significant(&self) -> bool {
        self.rates.iter().any(|r| r.comparison.significant)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoldenDiff {
    pub alpha: f64,
    pub scenarios: Vec<ScenarioDiff>,
}

impl GoldenDiff {
    pub fn is_empty(&self) -> bool {
        self.scenarios.iter().all(ScenarioDiff::is_empty)
    }
}

fn show<T: Serialize>(v: &T) -> String {
    serde_json::to_string(v).unwrap_or_default()
}

fn push_if<T: Serialize + PartialEq>(out: &mut Vec<FieldChange>, field: &str, a: &T, b: &T) {
    if a != b {
        out.push(FieldChange {
            field: field.to_string(),
            golden: show(a),
            new: show(b),
        });
    }
}

/// Compare a new golden result with the stored one.
pub fn diff_scenario(
    old: Option<&GoldenResult>,
    new: &GoldenResult,
    alpha: f64,
) -> Result<ScenarioDiff, stats::StatsError> {
    let Some(old) = old else {
        return Ok(ScenarioDiff {
            scenario: new.scenario.clone(),
            new_scenario: true,
            paired: false,
            changes: vec![],
            rates: vec![],
        });
    };
    let mut changes = Vec::new();
    push_if(&mut changes, "source", &old.source, &new.source);
    push_if(
        &mut changes,
        "master_seed",
        &old.master_seed,
        &new.master_seed,
    );
    push_if(&mut changes, "runs", &old.runs, &new.runs);
    push_if(
        &mut changes,
        "errored_runs",
        &old.errored_runs,
        &new.errored_runs,
    );
    push_if(
        &mut changes,
        "collision_runs",
        &old.collision_runs,
        &new.collision_runs,
    );
    push_if(
        &mut changes,
        "goal_missed_runs",
        &old.goal_missed_runs,
        &new.goal_missed_runs,
    );
    let ids: Vec<&str> = old
        .expectations
        .iter()
        .map(|e| e.id.as_str())
        .chain(new.expectations.iter().map(|e| e.id.as_str()))
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect();
    for id in &ids {
        let a = old.expectations.iter().find(|e| e.id == *id);
        let b = new.expectations.iter().find(|e| e.id == *id);
        let base = format!("expectations.{id}");
        match (a, b) {
            (Some(a), Some(b)) => {
                push_if(&mut changes, &format!("{base}.claim"), &a.claim, &b.claim);
                push_if(
                    &mut changes,
                    &format!("{base}.confidence"),
                    &a.confidence,
                    &b.confidence,
                );
                push_if(&mut changes, &format!("{base}.n"), &a.n, &b.n);
                push_if(&mut changes, &format!("{base}.k"), &a.k, &b.k);
                push_if(
                    &mut changes,
                    &format!("{base}.verdict"),
                    &a.verdict,
                    &b.verdict,
                );
                push_if(&mut changes, &format!("{base}.bound"), &a.bound, &b.bound);
                push_if(
                    &mut changes,
                    &format!("{base}.failing_runs"),
                    &a.failing_runs,
                    &b.failing_runs,
                );
                push_if(
                    &mut changes,
                    &format!("{base}.quantile_bound_s"),
                    &a.quantile_bound_s,
                    &b.quantile_bound_s,
                );
            }
            (a, b) => push_if(
                &mut changes,
                &base,
                &a.map(|e| &e.claim),
                &b.map(|e| &e.claim),
            ),
        }
    }
    let ma = serde_json::to_value(&old.metrics).unwrap_or_default();
    let mb = serde_json::to_value(&new.metrics).unwrap_or_default();
    if let (Some(ma), Some(mb)) = (ma.as_object(), mb.as_object()) {
        for (k, va) in ma {
            let vb = mb.get(k).cloned().unwrap_or_default();
            if *va != vb {
                changes.push(FieldChange {
                    field: format!("metrics.{k}"),
                    golden: va.to_string(),
                    new: vb.to_string(),
                });
            }
        }
    }
    // Rates, paired by seed where possible.
    let paired = old.scenario == new.scenario && old.master_seed == new.master_seed;
    let mut rates = Vec::new();
    let mut sets: Vec<(String, &Vec<u32>, &Vec<u32>)> = vec![
        ("collision".into(), &old.collision_runs, &new.collision_runs),
        (
            "goal missed".into(),
            &old.goal_missed_runs,
            &new.goal_missed_runs,
        ),
    ];
    for id in &ids {
        if let (Some(a), Some(b)) = (
            old.expectations.iter().find(|e| e.id == *id),
            new.expectations.iter().find(|e| e.id == *id),
        ) {
            sets.push((
                format!("expectation {id} (failing)"),
                &a.failing_runs,
                &b.failing_runs,
            ));
        }
    }
    let fa = old.finished();
    let fb = new.finished();
    for (name, ra, rb) in sets {
        let sa: BTreeSet<u32> = ra.iter().copied().collect();
        let sb: BTreeSet<u32> = rb.iter().copied().collect();
        let (comparison, only_golden, only_new) = if paired {
            let common: Vec<u32> = fa.intersection(&fb).copied().collect();
            let before: Vec<bool> = common.iter().map(|r| sa.contains(r)).collect();
            let after: Vec<bool> = common.iter().map(|r| sb.contains(r)).collect();
            let c = stats::paired_change(&before, &after, alpha)?;
            let og = common
                .iter()
                .copied()
                .filter(|r| sa.contains(r) && !sb.contains(r))
                .collect();
            let on = common
                .iter()
                .copied()
                .filter(|r| !sa.contains(r) && sb.contains(r))
                .collect();
            (c, og, on)
        } else {
            let c = stats::unpaired_change(
                sa.len() as u64,
                fa.len() as u64,
                sb.len() as u64,
                fb.len() as u64,
                alpha,
            )?;
            (c, vec![], vec![])
        };
        rates.push(RateChange {
            rate: name,
            golden_k: sa.len() as u64,
            golden_n: fa.len() as u64,
            new_k: sb.len() as u64,
            new_n: fb.len() as u64,
            comparison,
            only_golden,
            only_new,
        });
    }
    Ok(ScenarioDiff {
        scenario: new.scenario.clone(),
        new_scenario: false,
        paired,
        changes,
        rates,
    })
}

/// Compare each new result with its golden file in `dir`.
pub fn diff(dir: &Path, new: &[GoldenResult], alpha: f64) -> Result<GoldenDiff, DiffError> {
    let mut scenarios = Vec::new();
    for g in new {
        let old = read_golden(dir, &g.scenario)?;
        scenarios.push(diff_scenario(old.as_ref(), g, alpha)?);
    }
    Ok(GoldenDiff { alpha, scenarios })
}

#[derive(Debug, thiserror::Error)]
pub enum DiffError {
    #[error(transparent)]
    Golden(#[from] GoldenError),
    #[error("statistics: {0}")]
    Stats(#[from] stats::StatsError),
}

/// Name of the test that judged a rate.
pub fn test_name(t: ChangeTest) -> &'static str {
    match t {
        ChangeTest::McNemar => "exact McNemar (paired seeds)",
        ChangeTest::Fisher => "Fisher exact (independent seeds)",
    }
}
