//! Run-by-run comparison of the members of a paired sweep (`paired true`).
//!
//! Members of a paired sweep share their random streams, so run `i` of every member sees the
//! same sampled scene and noise. Two members therefore differ on run `i` only through what
//! the sweep changed (the predictor, the constraint, ...), and whether one of them collides
//! more often is the exact McNemar test on the discordant runs: `b` runs where only the
//! baseline had the event, `c` where only the other member had it; under "no difference"
//! `b ~ Binomial(b + c, 1/2)`. Runs that errored in either member are left out of the pair.
//! Rates carry exact two-sided Clopper-Pearson intervals.

use std::collections::BTreeSet;

use serde::Serialize;

use super::result::{CheckResult, ScenarioResult};
use super::stats::{self, StatsError, clopper_pearson};

/// What went wrong pairing results.
#[derive(Debug, thiserror::Error)]
pub enum PairedError {
    #[error("no scenario of the result is a member of a paired sweep (`paired true`)")]
    NothingPaired,
    #[error("baseline `{0}` is not a scenario of the result")]
    UnknownBaseline(String),
    #[error("baseline `{0}` is not from a paired sweep (`paired true`)")]
    BaselineNotPaired(String),
    #[error(transparent)]
    Stats(#[from] StatsError),
}

/// A rate with its exact interval.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Rate {
    pub k: u64,
    pub n: u64,
    pub low: f64,
    pub high: f64,
}

/// One event (collision, goal missed, no success) of a member against the baseline.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairedEvent {
    pub event: &'static str,
    pub baseline: Rate,
    pub member: Rate,
    /// Runs with the event in the baseline only.
    pub baseline_only: u64,
    /// Runs with the event in the member only.
    pub member_only: u64,
    /// Two-sided exact McNemar p-value of "the member's rate equals the baseline's".
    pub p_value: f64,
}

/// One member compared with the baseline on the runs both finished.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PairedRow {
    pub baseline: String,
    pub member: String,
    /// Runs finished by both.
    pub pairs: u64,
    pub events: Vec<PairedEvent>,
}

/// Compare every member of each paired group with its baseline: `baseline` if given (its
/// group only), else the first member of each group in result order.
pub fn compare(
    result: &CheckResult,
    baseline: Option<&str>,
    confidence: f64,
) -> Result<Vec<PairedRow>, PairedError> {
    let key = |s: &ScenarioResult| s.paired_base.clone().map(|b| (b, s.master_seed));
    let bases: Vec<&ScenarioResult> = match baseline {
        Some(name) => {
            let b = result
                .scenarios
                .iter()
                .find(|s| s.name == name)
                .ok_or_else(|| PairedError::UnknownBaseline(name.to_string()))?;
            if b.paired_base.is_none() {
                return Err(PairedError::BaselineNotPaired(name.to_string()));
            }
            vec![b]
        }
        None => {
            let mut seen = BTreeSet::new();
            result
                .scenarios
                .iter()
                .filter(|s| key(s).is_some_and(|k| seen.insert(k)))
                .collect()
        }
    };
    if bases.is_empty() {
        return Err(PairedError::NothingPaired);
    }
    let mut rows = Vec::new();
    for b in bases {
        for m in result
            .scenarios
            .iter()
            .filter(|m| m.name != b.name && key(m) == key(b))
        {
            rows.push(compare_two(b, m, confidence)?);
        }
    }
    Ok(rows)
}

/// Finished runs of a result (done runs without the errored ones).
fn finished(s: &ScenarioResult) -> BTreeSet<u32> {
    let errored: BTreeSet<u32> = s.errors.iter().map(|e| e.run).collect();
    (0..s.runs_done).filter(|r| !errored.contains(r)).collect()
}

/// The runs of a result with one kind of event.
type RunsOf = fn(&ScenarioResult) -> &Vec<u32>;

fn compare_two(
    b: &ScenarioResult,
    m: &ScenarioResult,
    confidence: f64,
) -> Result<PairedRow, PairedError> {
    let both: BTreeSet<u32> = finished(b).intersection(&finished(m)).copied().collect();
    let events: [(&'static str, RunsOf); 3] = [
        ("collision", |s| &s.collision_runs),
        ("goal missed", |s| &s.goal_missed_runs),
        ("no success", |s| &s.unsuccessful_runs),
    ];
    let mut out = Vec::new();
    for (event, runs_of) in events {
        let in_b: BTreeSet<u32> = runs_of(b)
            .iter()
            .filter(|r| both.contains(r))
            .copied()
            .collect();
        let in_m: BTreeSet<u32> = runs_of(m)
            .iter()
            .filter(|r| both.contains(r))
            .copied()
            .collect();
        let n = both.len() as u64;
        let baseline_only = in_b.difference(&in_m).count() as u64;
        let member_only = in_m.difference(&in_b).count() as u64;
        out.push(PairedEvent {
            event,
            baseline: rate(in_b.len() as u64, n, confidence)?,
            member: rate(in_m.len() as u64, n, confidence)?,
            baseline_only,
            member_only,
            p_value: stats::mcnemar_exact(baseline_only, member_only),
        });
    }
    Ok(PairedRow {
        baseline: b.name.clone(),
        member: m.name.clone(),
        pairs: both.len() as u64,
        events: out,
    })
}

fn rate(k: u64, n: u64, confidence: f64) -> Result<Rate, PairedError> {
    let (low, high) = if n == 0 {
        (0.0, 1.0)
    } else {
        let i = clopper_pearson::two_sided(k, n, confidence)?;
        (i.lower, i.upper)
    };
    Ok(Rate { k, n, low, high })
}

/// A fraction as a percentage with one decimal.
fn pct(x: f64) -> String {
    format!("{:.1}", 100.0 * x)
}

impl Rate {
    /// `k/n [low, high]`, the interval in percent.
    fn show(&self) -> String {
        format!(
            "{}/{} [{}, {}]",
            self.k,
            self.n,
            pct(self.low),
            pct(self.high)
        )
    }
}

/// The comparison as a plain-text table (one line per member and event).
pub fn text(rows: &[PairedRow], confidence: f64) -> String {
    let r = |x: &Rate| format!("{} %", x.show());
    let mut out = format!(
        "paired runs (same scene and noise per run); rates with exact {} % intervals; \
         exact McNemar on the discordant runs\n",
        pct(confidence)
    );
    for row in rows {
        out.push_str(&format!(
            "\n{} against {} ({} runs):\n",
            row.member, row.baseline, row.pairs
        ));
        for e in &row.events {
            out.push_str(&format!(
                "  {:<11} {:>26} vs {:>26}   only baseline {:>3}, only member {:>3}, p = {:.3}\n",
                e.event,
                r(&e.member),
                r(&e.baseline),
                e.baseline_only,
                e.member_only,
                e.p_value
            ));
        }
    }
    out
}

/// The comparison as one Markdown table.
pub fn markdown(rows: &[PairedRow], confidence: f64) -> String {
    let r = Rate::show;
    let mut out = format!(
        "| member | event | member, % [{} % CI] | baseline | only baseline | only member | McNemar p |\n|---|---|---|---|---|---|---|\n",
        pct(confidence)
    );
    for row in rows {
        for e in &row.events {
            out.push_str(&format!(
                "| {} | {} | {} | {} | {} | {} | {:.3} |\n",
                row.member,
                e.event,
                r(&e.member),
                r(&e.baseline),
                e.baseline_only,
                e.member_only,
                e.p_value
            ));
        }
    }
    out
}
