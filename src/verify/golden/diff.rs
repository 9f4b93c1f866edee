//! `golden diff`: every change between new results and the golden files, and which changes
//! exceed Monte Carlo noise.
//!
//! - **Why it changed**: equal plan hashes mean the same compiled scenario, so a change is
//!   the code's behaviour ([`Cause::BehaviourChanged`]); different hashes mean the scenario
//!   itself changed ([`Cause::ScenarioChanged`]); a golden file without a hash (written before
//!   hashes were stored) gives [`Cause::Unknown`].
//! - **Rates** (collision, goal missed, each expectation's failing runs): on the same seeds
//!   (same scenario name and master seed, so run `i` saw the same scene) the exact McNemar
//!   test on the runs both results share; runs only the new result has (raised `runs`) are
//!   tested on their own against the golden rate with Fisher's exact test; on other seeds,
//!   Fisher on all runs.
//! - **Metrics** (min distance, path length, time to goal, unsolved steps): the exact sign test
//!   on the seed-paired per-run values, with the median and mean change and the number of runs
//!   that rose and fell as effect sizes (golden files without per-run values skip this).
//! - **Correction**: every rate and metric test of one diff together, Benjamini-Hochberg at
//!   `alpha` (false discovery rate): "significant" means the adjusted p-value is below it.
//! - **Removed scenarios** are listed with the new scenarios of the same source file they may
//!   have been renamed to. Timing is shown, never judged.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use serde::Serialize;

use super::{GoldenError, GoldenResult, GoldenTiming, RemovedScenario, read_golden, removed};
use crate::verify::stats::{self, ChangeTest, Comparison, SignTest, benjamini_hochberg, sign_test};

/// One changed field.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FieldChange {
    /// Dotted path, e.g. `expectations.collision.k`.
    pub field: String,
    pub golden: String,
    pub new: String,
}

/// Which runs a rate test compares.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RunSet {
    /// The runs both results have (paired by seed when the seeds are the same).
    Shared,
    /// The runs only the new result has, against the golden rate (independent runs).
    Added,
}

/// One compared rate.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RateChange {
    /// e.g. `collision`, `goal missed`, `expectation clearance`.
    pub rate: String,
    pub runs: RunSet,
    pub golden_k: u64,
    pub golden_n: u64,
    pub new_k: u64,
    pub new_n: u64,
    /// `significant` is judged on the corrected p-value.
    pub comparison: Comparison,
    /// Benjamini-Hochberg adjusted p-value over every test of the diff.
    pub adjusted_p: f64,
    /// Runs with the event only in the golden result / only in the new one (paired case).
    pub only_golden: Vec<u32>,
    pub only_new: Vec<u32>,
}

/// One metric compared run by run on paired seeds.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MetricChange {
    pub metric: String,
    pub test: SignTest,
    pub adjusted_p: f64,
    pub significant: bool,
    /// Runs whose value changed, largest change first (at most [`CHANGED_RUNS_KEPT`]).
    pub changed_runs: Vec<u32>,
}

/// Changed runs kept per metric.
pub const CHANGED_RUNS_KEPT: usize = 20;

/// Why a scenario's result changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Cause {
    Unchanged,
    /// The compiled plan differs: the scenario itself was edited (or its defaults changed).
    ScenarioChanged,
    /// Same plan, different result: the code behaves differently.
    BehaviourChanged,
    /// The golden file has no plan hash (written by an older crowdspec).
    Unknown,
}

/// Timing of the golden and the new result (information only).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TimingInfo {
    pub golden: Option<GoldenTiming>,
    pub new: Option<GoldenTiming>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioDiff {
    pub scenario: String,
    pub source: String,
    /// No golden file yet.
    pub new_scenario: bool,
    /// Paired by seed (same master seed): McNemar and sign tests; otherwise Fisher only.
    pub paired: bool,
    pub cause: Cause,
    pub golden_version: Option<String>,
    pub new_version: Option<String>,
    pub changes: Vec<FieldChange>,
    /// Every rate compared (changed or not), so a report can plot them.
    pub rates: Vec<RateChange>,
    pub metrics: Vec<MetricChange>,
    /// Scene acceptance rate of the golden and the new result (what the verdicts are
    /// conditional on).
    pub acceptance: (Option<f64>, f64),
    pub timing: TimingInfo,
}

impl ScenarioDiff {
    pub fn is_empty(&self) -> bool {
        !self.new_scenario && self.changes.is_empty()
    }
    pub fn significant(&self) -> bool {
        self.rates.iter().any(|r| r.comparison.significant)
            || self.metrics.iter().any(|m| m.significant)
    }
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GoldenDiff {
    pub alpha: f64,
    /// How the tests were corrected together, in words.
    pub correction: String,
    pub scenarios: Vec<ScenarioDiff>,
    /// Golden files whose scenario is gone (see [`removed`]).
    pub removed: Vec<RemovedScenario>,
}

impl GoldenDiff {
    /// A diff of the given scenarios, corrected together.
    pub fn new(
        alpha: f64,
        mut scenarios: Vec<ScenarioDiff>,
        removed: Vec<RemovedScenario>,
    ) -> Self {
        let correction = correct(&mut scenarios, alpha);
        GoldenDiff {
            alpha,
            correction,
            scenarios,
            removed,
        }
    }
    pub fn is_empty(&self) -> bool {
        self.removed.is_empty() && self.scenarios.iter().all(ScenarioDiff::is_empty)
    }
}

/// Benjamini-Hochberg over every rate and metric test of `scenarios`; sets each adjusted
/// p-value and `significant`. Returns the correction in words.
fn correct(scenarios: &mut [ScenarioDiff], alpha: f64) -> String {
    let p: Vec<f64> = scenarios
        .iter()
        .flat_map(|s| {
            s.rates
                .iter()
                .map(|r| r.comparison.p_value)
                .chain(s.metrics.iter().map(|m| m.test.p_value))
        })
        .map(|p| if p.is_nan() { 1.0 } else { p.clamp(0.0, 1.0) })
        .collect();
    let Ok(bh) = benjamini_hochberg(&p, alpha) else {
        return "none".into();
    };
    let mut i = 0;
    for s in scenarios.iter_mut() {
        for r in &mut s.rates {
            r.adjusted_p = bh.adjusted[i];
            r.comparison.significant = bh.rejected[i];
            i += 1;
        }
        for m in &mut s.metrics {
            m.adjusted_p = bh.adjusted[i];
            m.significant = bh.rejected[i];
            i += 1;
        }
    }
    format!(
        "Benjamini-Hochberg over the {} rate and metric tests of this diff (false discovery rate {alpha})",
        p.len()
    )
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

fn expectation_ids(old: &GoldenResult, new: &GoldenResult) -> Vec<String> {
    old.expectations
        .iter()
        .chain(&new.expectations)
        .map(|e| e.id.clone())
        .collect::<BTreeSet<_>>()
        .into_iter()
        .collect()
}

/// Every changed field (timing excluded: it is information, not a change).
fn field_changes(old: &GoldenResult, new: &GoldenResult) -> Vec<FieldChange> {
    let mut c = Vec::new();
    push_if(&mut c, "source", &old.source, &new.source);
    if old.plan_hash.is_some() {
        push_if(&mut c, "plan_hash", &old.plan_hash, &new.plan_hash);
    }
    push_if(&mut c, "master_seed", &old.master_seed, &new.master_seed);
    push_if(&mut c, "runs", &old.runs, &new.runs);
    push_if(&mut c, "errored_runs", &old.errored_runs, &new.errored_runs);
    push_if(
        &mut c,
        "collision_runs",
        &old.collision_runs,
        &new.collision_runs,
    );
    push_if(
        &mut c,
        "goal_missed_runs",
        &old.goal_missed_runs,
        &new.goal_missed_runs,
    );
    for id in expectation_ids(old, new) {
        let a = old.expectations.iter().find(|e| e.id == id);
        let b = new.expectations.iter().find(|e| e.id == id);
        let base = format!("expectations.{id}");
        match (a, b) {
            (Some(a), Some(b)) => {
                push_if(&mut c, &format!("{base}.claim"), &a.claim, &b.claim);
                push_if(
                    &mut c,
                    &format!("{base}.confidence"),
                    &a.confidence,
                    &b.confidence,
                );
                push_if(&mut c, &format!("{base}.n"), &a.n, &b.n);
                push_if(&mut c, &format!("{base}.k"), &a.k, &b.k);
                push_if(&mut c, &format!("{base}.verdict"), &a.verdict, &b.verdict);
                push_if(&mut c, &format!("{base}.bound"), &a.bound, &b.bound);
                push_if(
                    &mut c,
                    &format!("{base}.failing_runs"),
                    &a.failing_runs,
                    &b.failing_runs,
                );
                push_if(
                    &mut c,
                    &format!("{base}.quantile_bound_s"),
                    &a.quantile_bound_s,
                    &b.quantile_bound_s,
                );
            }
            (a, b) => push_if(&mut c, &base, &a.map(|e| &e.claim), &b.map(|e| &e.claim)),
        }
    }
    // Metrics present in the golden file (older files lack the newer fields).
    let ma = serde_json::to_value(&old.metrics).unwrap_or_default();
    let mb = serde_json::to_value(&new.metrics).unwrap_or_default();
    if let (Some(ma), Some(mb)) = (ma.as_object(), mb.as_object()) {
        for (k, va) in ma {
            let vb = mb.get(k).cloned().unwrap_or_default();
            if *va != vb {
                c.push(FieldChange {
                    field: format!("metrics.{k}"),
                    golden: va.to_string(),
                    new: vb.to_string(),
                });
            }
        }
    }
    c
}

/// The event sets compared as rates: (name, golden runs, new runs).
fn rate_sets<'a>(
    old: &'a GoldenResult,
    new: &'a GoldenResult,
) -> Vec<(String, &'a [u32], &'a [u32])> {
    let mut sets: Vec<(String, &[u32], &[u32])> = vec![
        ("collision".into(), &old.collision_runs, &new.collision_runs),
        (
            "goal missed".into(),
            &old.goal_missed_runs,
            &new.goal_missed_runs,
        ),
    ];
    for id in expectation_ids(old, new) {
        if let (Some(a), Some(b)) = (
            old.expectations.iter().find(|e| e.id == id),
            new.expectations.iter().find(|e| e.id == id),
        ) {
            sets.push((
                format!("expectation {id} (failing)"),
                &a.failing_runs,
                &b.failing_runs,
            ));
        }
    }
    sets
}

fn rate(name: &str, runs: RunSet, k: (u64, u64), n: (u64, u64), c: Comparison) -> RateChange {
    RateChange {
        rate: name.to_string(),
        runs,
        golden_k: k.0,
        golden_n: n.0,
        new_k: k.1,
        new_n: n.1,
        adjusted_p: c.p_value,
        comparison: c,
        only_golden: vec![],
        only_new: vec![],
    }
}

/// The rate tests of one scenario (module docs).
fn rate_changes(
    old: &GoldenResult,
    new: &GoldenResult,
    paired: bool,
    alpha: f64,
) -> Result<Vec<RateChange>, stats::StatsError> {
    let (fa, fb) = (old.finished(), new.finished());
    let mut rates = Vec::new();
    for (name, ra, rb) in rate_sets(old, new) {
        let sa: BTreeSet<u32> = ra.iter().copied().collect();
        let sb: BTreeSet<u32> = rb.iter().copied().collect();
        if !paired {
            let (ka, kb) = (sa.len() as u64, sb.len() as u64);
            let (na, nb) = (fa.len() as u64, fb.len() as u64);
            let c = stats::unpaired_change(ka, na, kb, nb, alpha)?;
            rates.push(rate(&name, RunSet::Shared, (ka, kb), (na, nb), c));
            continue;
        }
        let common: Vec<u32> = fa.intersection(&fb).copied().collect();
        let before: Vec<bool> = common.iter().map(|r| sa.contains(r)).collect();
        let after: Vec<bool> = common.iter().map(|r| sb.contains(r)).collect();
        let c = stats::paired_change(&before, &after, alpha)?;
        let count = |v: &[bool]| v.iter().filter(|&&x| x).count() as u64;
        let n = common.len() as u64;
        let mut r = rate(
            &name,
            RunSet::Shared,
            (count(&before), count(&after)),
            (n, n),
            c,
        );
        r.only_golden = common
            .iter()
            .copied()
            .filter(|x| sa.contains(x) && !sb.contains(x))
            .collect();
        r.only_new = common
            .iter()
            .copied()
            .filter(|x| !sa.contains(x) && sb.contains(x))
            .collect();
        rates.push(r);
        // Runs only the new result has: their own rate against the golden one.
        let added: Vec<u32> = fb.difference(&fa).copied().collect();
        if !added.is_empty() {
            let ka = sa.iter().filter(|x| fa.contains(x)).count() as u64;
            let kb = added.iter().filter(|x| sb.contains(x)).count() as u64;
            let (na, nb) = (fa.len() as u64, added.len() as u64);
            let c = stats::unpaired_change(ka, na, kb, nb, alpha)?;
            let mut r = rate(&name, RunSet::Added, (ka, kb), (na, nb), c);
            r.only_new = added.iter().copied().filter(|x| sb.contains(x)).collect();
            rates.push(r);
        }
    }
    Ok(rates)
}

/// The seed-paired sign tests of the per-run metrics (none without per-run values).
fn metric_changes(old: &GoldenResult, new: &GoldenResult) -> Vec<MetricChange> {
    let (Some(pa), Some(pb)) = (&old.per_run, &new.per_run) else {
        return vec![];
    };
    let sb: BTreeMap<&str, BTreeMap<u32, f64>> = pb
        .series()
        .into_iter()
        .map(|(name, v)| (name, v.into_iter().collect()))
        .collect();
    let mut out = Vec::new();
    for (name, a) in pa.series() {
        let Some(b) = sb.get(name) else { continue };
        let pairs: Vec<(u32, f64, f64)> = a
            .iter()
            .filter_map(|&(r, x)| b.get(&r).map(|&y| (r, x, y)))
            .collect();
        if pairs.is_empty() {
            continue;
        }
        let test = sign_test(&pairs.iter().map(|&(_, x, y)| (x, y)).collect::<Vec<_>>());
        let mut changed: Vec<(u32, f64)> = pairs
            .iter()
            .filter(|(_, x, y)| x != y)
            .map(|&(r, x, y)| (r, (y - x).abs()))
            .collect();
        changed.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
        out.push(MetricChange {
            metric: name.to_string(),
            adjusted_p: test.p_value,
            significant: false,
            test,
            changed_runs: changed
                .iter()
                .take(CHANGED_RUNS_KEPT)
                .map(|c| c.0)
                .collect(),
        });
    }
    out
}

/// Compares a new golden result with the stored one (tests corrected within this scenario;
/// [`diff`] corrects over all scenarios of a diff).
pub fn diff_scenario(
    old: Option<&GoldenResult>,
    new: &GoldenResult,
    alpha: f64,
) -> Result<ScenarioDiff, stats::StatsError> {
    stats::check_alpha(alpha)?;
    let timing = TimingInfo {
        golden: old.and_then(|o| o.timing.clone()),
        new: new.timing.clone(),
    };
    let Some(old) = old else {
        return Ok(ScenarioDiff {
            scenario: new.scenario.clone(),
            source: new.source.clone(),
            new_scenario: true,
            paired: false,
            cause: Cause::Unknown,
            golden_version: None,
            new_version: new.crowdspec_version.clone(),
            changes: vec![],
            rates: vec![],
            metrics: vec![],
            acceptance: (None, new.metrics.acceptance_rate),
            timing,
        });
    };
    let changes = field_changes(old, new);
    let paired = old.scenario == new.scenario && old.master_seed == new.master_seed;
    let cause = match (&old.plan_hash, &new.plan_hash) {
        _ if changes.is_empty() => Cause::Unchanged,
        (Some(a), Some(b)) if a == b => Cause::BehaviourChanged,
        (Some(_), _) => Cause::ScenarioChanged,
        (None, _) => Cause::Unknown,
    };
    let mut d = ScenarioDiff {
        scenario: new.scenario.clone(),
        source: new.source.clone(),
        new_scenario: false,
        paired,
        cause,
        golden_version: old.crowdspec_version.clone(),
        new_version: new.crowdspec_version.clone(),
        rates: rate_changes(old, new, paired, alpha)?,
        metrics: if paired {
            metric_changes(old, new)
        } else {
            vec![]
        },
        changes,
        acceptance: (
            Some(old.metrics.acceptance_rate),
            new.metrics.acceptance_rate,
        ),
        timing,
    };
    correct(std::slice::from_mut(&mut d), alpha);
    Ok(d)
}

/// Compares each new result with its golden file in `dir` (which must exist), lists the
/// removed scenarios, and corrects every test of the diff together.
pub fn diff(dir: &Path, new: &[GoldenResult], alpha: f64) -> Result<GoldenDiff, DiffError> {
    let gone = removed(dir, new)?;
    let mut scenarios = Vec::new();
    for g in new {
        let old = read_golden(dir, &g.scenario)?;
        scenarios.push(diff_scenario(old.as_ref(), g, alpha)?);
    }
    Ok(GoldenDiff::new(alpha, scenarios, gone))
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
        ChangeTest::Fisher => "Fisher exact (independent runs)",
    }
}
