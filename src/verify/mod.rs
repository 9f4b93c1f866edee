//! Verification: seeded Monte Carlo over scenario plans, statistical verdicts per
//! expectation (Holm over the whole check), sequential (SPRT) mode, per-run result files
//! with resume, sharding and merge, and golden outputs.
//!
//! Determinism: every run is a pure function of (plan, run index) (see
//! [`crate::sim::seed`]); runs are collected per run and reduced in run order, so thread
//! count, sharding and resuming never change a result. Wall-clock figures are the only
//! exception and are kept apart ([`result::TimingSummary`]).

pub mod bench;
pub mod explain;
pub mod golden;
pub mod paired;
pub mod result;
pub mod runner;
pub mod sequential;
pub mod stack;
pub mod stats;
pub mod store;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Instant;

pub use result::{CheckResult, ExpectationResult, ScenarioResult, Verdict};
pub use runner::{Progress, RunOutcome, RunRecord, Shard, run_many, run_one};
pub use stack::{DataCache, PrepareError, Prepared, prepare};

use crate::scenario::{ExpectationKind, RunMode, ScenarioPlan};
use result::{Pending, SequentialInfo};
use sequential::SequentialScenario;
pub use sequential::{SEQUENTIAL_BATCH, SPRT_BETA, SPRT_RATIO};
use store::{Manifest, ManifestScenario, OutDir, plan_hash};

#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    #[error(transparent)]
    Store(#[from] store::StoreError),
    #[error("statistics: {0}")]
    Stats(#[from] stats::StatsError),
    #[error("{0}")]
    Input(String),
}

/// How to run a check.
#[derive(Debug, Clone, Default)]
pub struct CheckOptions {
    pub shard: Option<Shard>,
    pub out: Option<PathBuf>,
    pub resume: bool,
    /// Run at most this many runs per scenario (a quick profile; verdicts then need not pass).
    pub max_runs: Option<u32>,
    /// Told of every scenario and run as the check goes (see [`Progress`]); none: silent.
    pub progress: Option<Arc<dyn Progress>>,
}

/// Runs a scenario is asked for (all shards together).
pub fn planned_runs(plan: &ScenarioPlan, max_runs: Option<u32>) -> u32 {
    let n = match plan.runs.mode {
        RunMode::Fixed { count } => count,
        RunMode::Sequential { max } => max,
    };
    max_runs.map_or(n, |m| n.min(m))
}

fn is_sequential(plan: &ScenarioPlan) -> bool {
    matches!(plan.runs.mode, RunMode::Sequential { .. })
}

/// The manifest of a check.
pub fn manifest(prepared: &[Prepared], opts: &CheckOptions) -> Manifest {
    Manifest {
        crowdspec_version: env!("CARGO_PKG_VERSION").to_string(),
        shard: opts.shard,
        scenarios: prepared
            .iter()
            .map(|p| ManifestScenario {
                name: p.plan.name.clone(),
                source: p.plan.source.clone(),
                plan_hash: plan_hash(&p.plan),
                runs_planned: planned_runs(&p.plan, opts.max_runs),
                sequential: is_sequential(&p.plan),
                plan: p.plan.clone(),
            })
            .collect(),
    }
}

/// What a check produced: the verdicts, or (for one shard) only the records.
pub enum CheckOutput {
    Complete(CheckResult),
    Shard {
        shard: Shard,
        runs: u64,
        errors: u64,
    },
}

/// Run every scenario's runs and decide its expectations (Holm over all of them).
pub fn check(prepared: &[Prepared], opts: &CheckOptions) -> Result<CheckOutput, VerifyError> {
    if opts.shard.is_some()
        && let Some(p) = prepared.iter().find(|p| is_sequential(&p.plan))
    {
        return Err(VerifyError::Input(format!(
            "scenario `{}` runs sequentially (SPRT): its stopping point depends on every earlier run, so it cannot be sharded; run it unsharded",
            p.plan.name
        )));
    }
    let out = match &opts.out {
        Some(dir) => Some(OutDir::open(dir, &manifest(prepared, opts), opts.resume)?),
        None => None,
    };
    let (family_alpha, family_size) = family_of(prepared.iter().map(|p| &p.plan));
    let alpha_each = sequential::sequential_alpha(family_alpha, family_size);
    let mut per_scenario = Vec::with_capacity(prepared.len());
    let (mut shard_runs, mut shard_errors) = (0u64, 0u64);
    let progress = opts.progress.as_deref();
    if let Some(pr) = progress {
        let total = prepared
            .iter()
            .map(|p| runs_in_shard(planned_runs(&p.plan, opts.max_runs), opts.shard))
            .sum();
        pr.check_started(prepared.len(), total);
    }
    for p in prepared {
        let t0 = Instant::now();
        let planned = planned_runs(&p.plan, opts.max_runs);
        let (records, seq) = run_scenario(p, planned, alpha_each, out.as_ref(), opts)?;
        shard_runs += records.len() as u64;
        shard_errors += records.iter().filter(|r| r.metrics().is_none()).count() as u64;
        if let Some(pr) = progress {
            pr.scenario_finished(&p.plan.name, records.len(), t0.elapsed().as_secs_f64());
        }
        if opts.shard.is_none() {
            let (mut s, mut pending) = result::scenario_pending(&p.plan, planned, &records)?;
            s.timing.wall_s = t0.elapsed().as_secs_f64();
            if let Some(seq) = seq {
                result::attach_sequential(&mut pending, seq);
            }
            per_scenario.push((s, pending));
        }
    }
    if let Some(pr) = progress {
        pr.check_finished();
    }
    match opts.shard {
        Some(shard) => Ok(CheckOutput::Shard {
            shard,
            runs: shard_runs,
            errors: shard_errors,
        }),
        None => {
            let result = result::finish(per_scenario)?;
            if let Some(o) = &out {
                o.write_result(
                    &(serde_json::to_string_pretty(&result).unwrap_or_default() + "\n"),
                )?;
            }
            Ok(CheckOutput::Complete(result))
        }
    }
}

/// One scenario's runs (those of the shard, the resumed ones read back from `out`), each
/// written to `out` and reported to the progress display as it finishes; with the
/// sequential test's state when the scenario runs sequentially.
fn run_scenario(
    p: &Prepared,
    planned: u32,
    alpha_each: f64,
    out: Option<&OutDir>,
    opts: &CheckOptions,
) -> Result<SeqOut, VerifyError> {
    let progress = opts.progress.as_deref();
    let done: BTreeMap<u32, RunRecord> = match (out, opts.resume) {
        (Some(o), true) => store::read_records(&o.root, &p.plan.name)?,
        _ => BTreeMap::new(),
    };
    if let Some(pr) = progress {
        let resumed = done
            .keys()
            .filter(|r| **r < planned && opts.shard.is_none_or(|s| s.contains(**r)))
            .count();
        pr.scenario_started(
            &p.plan.name,
            runs_in_shard(planned, opts.shard),
            resumed as u64,
        );
    }
    let writer = match out {
        Some(o) => Some(Mutex::new(o.writer(&p.plan.name)?)),
        None => None,
    };
    let write_err: Mutex<Option<store::StoreError>> = Mutex::new(None);
    let sink_fn = |rec: &RunRecord| {
        if let Some(w) = &writer {
            let mut w = w.lock().unwrap_or_else(|e| e.into_inner());
            if let Err(e) = w.append(rec) {
                let mut slot = write_err.lock().unwrap_or_else(|e| e.into_inner());
                slot.get_or_insert(e);
            }
        }
        if let Some(pr) = progress {
            pr.run_finished(rec);
        }
    };
    let sink: &(dyn Fn(&RunRecord) + Sync) = &sink_fn;
    let records_and_seq = if is_sequential(&p.plan) {
        run_sequential(p, planned, alpha_each, &done, sink)?
    } else {
        (run_fixed(p, planned, opts.shard, done, sink), None)
    };
    if let Some(e) = write_err.into_inner().unwrap_or_else(|e| e.into_inner()) {
        return Err(e.into());
    }
    Ok(records_and_seq)
}

/// A fixed-sample scenario's runs of the shard, in run order: the resumed ones in `done`
/// and the others run now.
fn run_fixed(
    p: &Prepared,
    planned: u32,
    shard: Option<Shard>,
    done: BTreeMap<u32, RunRecord>,
    sink: &(dyn Fn(&RunRecord) + Sync),
) -> Vec<RunRecord> {
    let wanted: Vec<u32> = (0..planned)
        .filter(|r| shard.is_none_or(|s| s.contains(*r)))
        .collect();
    let todo: Vec<u32> = wanted
        .iter()
        .copied()
        .filter(|r| !done.contains_key(r))
        .collect();
    let fresh = run_many(&p.plan, &p.replay, &p.stack, &todo, Some(sink));
    let mut all: BTreeMap<u32, RunRecord> = done
        .into_iter()
        .filter(|(r, _)| wanted.contains(r))
        .collect();
    for rec in fresh {
        all.insert(rec.run, rec);
    }
    all.into_values().collect()
}

/// How many of runs `0..planned` a shard (or the whole check) computes.
fn runs_in_shard(planned: u32, shard: Option<Shard>) -> u64 {
    match shard {
        None => planned as u64,
        Some(s) => (0..planned).filter(|r| s.contains(*r)).count() as u64,
    }
}

/// The family-wise level: the strictest `1 - confidence` among the expectations.
pub fn family_alpha<'a>(plans: impl Iterator<Item = &'a ScenarioPlan>) -> f64 {
    let a = plans
        .flat_map(|p| p.expectations.iter().map(|e| 1.0 - e.confidence))
        .fold(f64::INFINITY, f64::min);
    if a.is_finite() && a > 0.0 {
        result::clean_alpha(a)
    } else {
        0.05
    }
}

/// Whether one episode had an expectation's bad event.
pub type EventFn = Box<dyn Fn(&crate::sim::EpisodeMetrics) -> bool>;

/// The bad-event rate bound `delta` an expectation amounts to, and whether an episode had the
/// bad event: every expectation is a claim "P(bad event) < delta" on an episode indicator.
/// The one definition of each expectation's counted event: the fixed-run verdicts
/// (`result::evaluate`: its failing runs), sequential mode and the compiler's minimum use it.
pub fn bad_event(kind: &ExpectationKind) -> (f64, EventFn) {
    match *kind {
        ExpectationKind::CollisionProbability { below, filter } => {
            (below, Box::new(move |m| m.collided(&filter)))
        }
        ExpectationKind::GoalReached { at_least } => {
            (1.0 - at_least, Box::new(|m| !m.goal_reached))
        }
        ExpectationKind::MinDistance {
            distance_m,
            fraction,
        } => (
            1.0 - fraction,
            Box::new(move |m| m.min_distance_m.is_some_and(|d| d < distance_m)),
        ),
        ExpectationKind::TimeToGoalQuantile {
            quantile,
            at_most_s,
        } => (
            1.0 - quantile,
            Box::new(move |m| m.time_to_goal_s.is_none_or(|t| t > at_most_s)),
        ),
    }
}

type SeqOut = (Vec<RunRecord>, Option<Vec<SequentialInfo>>);

/// The family level and size of a check (every expectation of every scenario).
pub fn family_of<'a>(plans: impl Iterator<Item = &'a ScenarioPlan> + Clone) -> (f64, usize) {
    let size = plans.clone().map(|p| p.expectations.len()).sum();
    (family_alpha(plans), size)
}

/// Sequential mode (see [`sequential`]): one SPRT per expectation at `alpha_each`, fed in run
/// order; the scenario stops at the first run after which every SPRT has stopped, or at
/// `max`. Runs are computed in parallel batches, but the records past the stopping point are
/// neither fed nor returned (they may be in `--out`, where `merge` and `--resume` stop reading
/// at the same run), so the result does not depend on the batch size or thread count.
fn run_sequential(
    p: &Prepared,
    max: u32,
    alpha_each: f64,
    done: &BTreeMap<u32, RunRecord>,
    sink: &(dyn Fn(&RunRecord) + Sync),
) -> Result<SeqOut, VerifyError> {
    let mut seq = SequentialScenario::new(&p.plan, max, alpha_each)?;
    let mut records = Vec::new();
    let mut next = 0u32;
    while !seq.stopped() && next < max {
        let end = (next + SEQUENTIAL_BATCH).min(max);
        let todo: Vec<u32> = (next..end).filter(|r| !done.contains_key(r)).collect();
        let fresh = run_many(&p.plan, &p.replay, &p.stack, &todo, Some(sink));
        let mut batch: BTreeMap<u32, RunRecord> = (next..end)
            .filter_map(|r| done.get(&r).cloned().map(|x| (r, x)))
            .collect();
        for rec in fresh {
            batch.insert(rec.run, rec);
        }
        for rec in batch.into_values() {
            let stop = seq.feed(&rec);
            records.push(rec);
            if stop {
                break;
            }
        }
        next = end;
    }
    Ok((records, Some(seq.infos())))
}

/// The stored records of a sequential scenario fed in run order until it stops: the records
/// read, its SPRT records, or the first missing run (an unfinished check).
fn replay_sequential(
    mut seq: SequentialScenario,
    max: u32,
    all: &BTreeMap<u32, RunRecord>,
) -> Result<(Vec<RunRecord>, Vec<SequentialInfo>), u32> {
    let mut records = Vec::new();
    for run in 0..max {
        if seq.stopped() {
            break;
        }
        let rec = all.get(&run).ok_or(run)?;
        seq.feed(rec);
        records.push(rec.clone());
    }
    Ok((records, seq.infos()))
}

/// Merge the records of shard folders into the unsharded result.
pub fn merge(dirs: &[PathBuf]) -> Result<CheckResult, VerifyError> {
    let mut manifests = Vec::new();
    for d in dirs {
        let m = store::read_manifest(d).map_err(|e| {
            VerifyError::Input(format!(
                "{}: not a check result folder (written by `check --out DIR`): {e}",
                d.display()
            ))
        })?;
        manifests.push((d.clone(), m));
    }
    let Some((first_dir, first)) = manifests.first() else {
        return Err(VerifyError::Input("merge: no result folders given".into()));
    };
    let names: Vec<&str> = first.scenarios.iter().map(|s| s.name.as_str()).collect();
    for (d, m) in &manifests[1..] {
        let other: Vec<&str> = m.scenarios.iter().map(|s| s.name.as_str()).collect();
        if other != names
            || m.scenarios
                .iter()
                .zip(&first.scenarios)
                .any(|(a, b)| a.plan_hash != b.plan_hash || a.runs_planned != b.runs_planned)
        {
            return Err(VerifyError::Input(format!(
                "merge: {} and {} hold different checks (scenarios, plans or run counts differ)",
                first_dir.display(),
                d.display()
            )));
        }
    }
    let (fam_alpha, fam_size) = family_of(first.scenarios.iter().map(|s| &s.plan));
    let alpha_each = sequential::sequential_alpha(fam_alpha, fam_size);
    let mut per_scenario = Vec::new();
    for s in &first.scenarios {
        let mut all: BTreeMap<u32, RunRecord> = BTreeMap::new();
        for (d, _) in &manifests {
            for (run, rec) in store::read_records(d, &s.name)? {
                all.entry(run).or_insert(rec);
            }
        }
        let unfinished = |missing: &[u32]| {
            let shown: Vec<String> = missing.iter().take(10).map(|r| r.to_string()).collect();
            VerifyError::Input(format!(
                "merge: scenario `{}` lacks {} of {} runs (e.g. runs {}): a shard is missing or unfinished (finish it with --resume)",
                s.name,
                missing.len(),
                s.runs_planned,
                shown.join(", ")
            ))
        };
        if s.sequential {
            // The SPRT's own stopping point, read in run order: runs computed past it (in
            // the last parallel batch) are not read.
            let seq = SequentialScenario::new(&s.plan, s.runs_planned, alpha_each)?;
            let (records, infos) = replay_sequential(seq, s.runs_planned, &all).map_err(|run| {
                unfinished(
                    &(run..s.runs_planned)
                        .filter(|r| !all.contains_key(r))
                        .collect::<Vec<_>>(),
                )
            })?;
            let (sr, mut pending) = result::scenario_pending(&s.plan, s.runs_planned, &records)?;
            result::attach_sequential(&mut pending, infos);
            per_scenario.push((sr, pending));
            continue;
        }
        let missing: Vec<u32> = (0..s.runs_planned)
            .filter(|r| !all.contains_key(r))
            .collect();
        if !missing.is_empty() {
            return Err(unfinished(&missing));
        }
        let records: Vec<RunRecord> = all
            .into_values()
            .filter(|r| r.run < s.runs_planned)
            .collect();
        per_scenario.push(result::scenario_pending(&s.plan, s.runs_planned, &records)?);
    }
    Ok(result::finish(per_scenario)?)
}

/// Pending results of one scenario from given records (used by `golden` and tests).
pub fn result_from_records(
    plans_and_records: &[(ScenarioPlan, u32, Vec<RunRecord>)],
) -> Result<CheckResult, VerifyError> {
    let mut v: Vec<(ScenarioResult, Vec<Pending>)> = Vec::new();
    for (plan, planned, recs) in plans_and_records {
        v.push(result::scenario_pending(plan, *planned, recs)?);
    }
    Ok(result::finish(v)?)
}

/// Expand `paths` into scenario files: a file as given; a folder's `*.crowd` files at its
/// top level only, sorted by name.
pub fn scenario_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, VerifyError> {
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| VerifyError::Input(format!("{}: {e}", p.display())))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.is_file() && f.extension().is_some_and(|x| x == "crowd"))
                .collect();
            files.sort();
            out.extend(files);
        } else if p.is_file() {
            out.push(p.clone());
        } else {
            return Err(VerifyError::Input(format!(
                "{}: no such file or folder",
                p.display()
            )));
        }
    }
    Ok(out)
}

/// A folder's path relative to the current directory when possible (for messages).
pub fn display_path(p: &Path) -> String {
    std::env::current_dir()
        .ok()
        .and_then(|c| p.strip_prefix(c).ok().map(|r| r.display().to_string()))
        .unwrap_or_else(|| p.display().to_string())
}
