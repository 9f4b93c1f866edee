//! The Monte Carlo runner: runs are independent (each seeded from the master seed, the
//! scenario name, its index and a stream id, see [`crate::sim::seed`]), computed on rayon,
//! collected per run and reduced in run order, so the result is the same for any thread
//! count and any sharding. A run that panics or errors is recorded as an error, never dropped.

use std::panic::{AssertUnwindSafe, catch_unwind};

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::scenario::ScenarioPlan;
use crate::sim::sample::SampleError;
use crate::sim::seed::run_seed_hex;
use crate::sim::{EpisodeError, EpisodeMetrics, ReplayData, Stack, run_episode};

/// The outcome of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum RunOutcome {
    Ok {
        metrics: EpisodeMetrics,
    },
    Error {
        message: String,
        /// Scene draws the assumptions rejected before the run gave up (the run errored
        /// because no draw was accepted); counted in the scenario's acceptance rate.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        rejected_draws: Option<u32>,
    },
}

/// One run's record, as written to `--out DIR/runs/*.jsonl` (one JSON object per line).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    pub scenario: String,
    pub run: u32,
    /// Printable id of the run's scene seed ([`run_seed_hex`]).
    pub seed: String,
    #[serde(flatten)]
    pub outcome: RunOutcome,
}

impl RunRecord {
    pub fn metrics(&self) -> Option<&EpisodeMetrics> {
        match &self.outcome {
            RunOutcome::Ok { metrics } => Some(metrics),
            RunOutcome::Error { .. } => None,
        }
    }
}

/// Run one episode, turning errors and panics into an error record.
pub fn run_one(plan: &ScenarioPlan, replay: &ReplayData, stack: &Stack, run: u32) -> RunRecord {
    let outcome = match catch_unwind(AssertUnwindSafe(|| {
        run_episode(plan, replay, stack, run, None)
    })) {
        Ok(Ok(metrics)) => RunOutcome::Ok { metrics },
        Ok(Err(e)) => RunOutcome::Error {
            message: e.to_string(),
            rejected_draws: match e {
                EpisodeError::Sample(SampleError::Rejected(n)) => Some(n),
                _ => None,
            },
        },
        Err(panic) => {
            let what = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            RunOutcome::Error {
                message: format!("panic: {what}"),
                rejected_draws: None,
            }
        }
    };
    RunRecord {
        scenario: plan.name.clone(),
        run,
        seed: run_seed_hex(plan.runs.master_seed, plan.seed_name(), run),
        outcome,
    }
}

/// What a check reports while it runs, e.g. to draw a progress bar (the CLI's, on a
/// terminal only). Calls come from the worker threads; every method has an empty default.
/// Nothing here feeds back into the runs, so a reporter never changes a result.
pub trait Progress: Send + Sync + std::fmt::Debug {
    /// The check is about to compute at most `runs` runs (this shard's, over every scenario;
    /// a sequential scenario counts its maximum).
    fn check_started(&self, _scenarios: usize, _runs: u64) {}
    /// Scenario `name` starts: at most `runs` runs of this shard, `resumed` of them already
    /// stored (not computed again).
    fn scenario_started(&self, _name: &str, _runs: u64, _resumed: u64) {}
    /// One run finished (in completion order).
    fn run_finished(&self, _rec: &RunRecord) {}
    /// The scenario is done: its result uses `used` runs (fewer than planned when a
    /// sequential test stopped early), after `wall_s` seconds.
    fn scenario_finished(&self, _name: &str, _used: usize, _wall_s: f64) {}
    /// Every scenario is done.
    fn check_finished(&self) {}
}

/// Run `runs` in parallel on the current rayon pool; `sink` sees each record as it
/// finishes (in completion order, e.g. to write it to disk); the returned records are in
/// the order of `runs`.
pub fn run_many(
    plan: &ScenarioPlan,
    replay: &ReplayData,
    stack: &Stack,
    runs: &[u32],
    sink: Option<&(dyn Fn(&RunRecord) + Sync)>,
) -> Vec<RunRecord> {
    runs.par_iter()
        .with_max_len(1)
        .map(|&run| {
            let rec = run_one(plan, replay, stack, run);
            if let Some(sink) = sink {
                sink(&rec);
            }
            rec
        })
        .collect()
}

/// Shard `K/N` (1-based `K`): runs `r` with `r % N == K - 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: u32,
    pub count: u32,
}

impl Shard {
    pub fn parse(s: &str) -> Result<Shard, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| format!("shard `{s}`: expected K/N, like 2/4"))?;
        let k: u32 = k
            .trim()
            .parse()
            .map_err(|_| format!("shard `{s}`: K is not a number"))?;
        let n: u32 = n
            .trim()
            .parse()
            .map_err(|_| format!("shard `{s}`: N is not a number"))?;
        if n == 0 || k == 0 || k > n {
            return Err(format!("shard `{s}`: need 1 <= K <= N"));
        }
        Ok(Shard { index: k, count: n })
    }
    pub fn contains(&self, run: u32) -> bool {
        run % self.count == self.index - 1
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_runs() {
        let shards: Vec<Shard> = (1..=3)
            .map(|k| Shard::parse(&format!("{k}/3")).unwrap())
            .collect();
        for r in 0..100 {
            assert_eq!(shards.iter().filter(|s| s.contains(r)).count(), 1);
        }
        assert!(Shard::parse("0/3").is_err());
        assert!(Shard::parse("4/3").is_err());
        assert!(Shard::parse("x").is_err());
    }
}
