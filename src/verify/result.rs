//! The result of a check: per scenario, per expectation, reduced from the per-run records
//! in run order (so it does not depend on threads or shards).

use serde::{Deserialize, Serialize};

use super::runner::{RunOutcome, RunRecord};
use super::sequential::{self, Member, decide_members, holm_levels};
use super::stats::{self, Claim, Decision, QuantileSide};
use crate::scenario::{CollisionBy, CollisionWith, Expectation, ExpectationKind, ScenarioPlan};
use crate::sim::Timing;

/// The verdict of one expectation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "UPPERCASE")]
pub enum Verdict {
    Pass,
    Inconclusive,
    Fail,
    /// At least one run errored or crashed (the runs that did finish are still counted).
    Error,
}

impl From<Decision> for Verdict {
    fn from(d: Decision) -> Self {
        match d {
            Decision::Pass => Verdict::Pass,
            Decision::Fail => Verdict::Fail,
            Decision::Inconclusive => Verdict::Inconclusive,
        }
    }
}

impl std::fmt::Display for Verdict {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Verdict::Pass => "PASS",
            Verdict::Fail => "FAIL",
            Verdict::Inconclusive => "INCONCLUSIVE",
            Verdict::Error => "ERROR",
        })
    }
}

/// The order-statistic margin of a quantile claim.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuantileMargin {
    pub q: f64,
    /// 1-based rank of the order statistic used as the bound (`None`: too few runs).
    pub rank: Option<u64>,
    /// Its value in seconds (`None`: too few runs, or the run behind it missed the goal).
    pub bound_s: Option<f64>,
    /// `threshold - bound` (positive iff the claim passes), when finite.
    pub margin_s: Option<f64>,
    /// The empirical quantile (`None` when it is a run that missed the goal).
    pub empirical_s: Option<f64>,
}

/// The SPRT record of an expectation decided sequentially.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequentialInfo {
    /// `AcceptH0`, `AcceptH1` or `Truncated`.
    pub state: String,
    /// Run count at which this expectation was decided.
    pub decided_at: Option<u32>,
    pub p0: f64,
    pub p1: f64,
    /// Anytime-valid p-value of "the claim is false" (`1 / max Λ`), the one Holm sees.
    #[serde(default = "one")]
    pub p_value: f64,
    /// Log-likelihood ratio at the end and the boundaries `b < a` it had to reach.
    #[serde(default)]
    pub llr: f64,
    #[serde(default)]
    pub lower: f64,
    #[serde(default)]
    pub upper: f64,
    /// Fewest runs with which this SPRT can PASS (all runs free of the bad event).
    #[serde(default)]
    pub min_runs: u64,
}

fn one() -> f64 {
    1.0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExpectationResult {
    pub id: String,
    /// The claim in words, e.g. `P(collision) < 0.05`.
    pub claim: String,
    /// The event counted per episode, e.g. `collision`.
    pub event: String,
    pub confidence: f64,
    /// Runs that finished (errored runs are not counted here; they make the verdict ERROR).
    pub n: u64,
    /// Episodes with the counted event.
    pub k: u64,
    pub estimate: f64,
    /// The exact one-sided bound that decides PASS, and which side it is.
    pub bound: f64,
    pub bound_side: BoundSide,
    /// The opposite one-sided bound, which decides FAIL.
    pub opposite_bound: f64,
    pub p_pass: f64,
    pub p_fail: f64,
    pub adjusted_p_pass: f64,
    pub adjusted_p_fail: f64,
    /// Verdict of this expectation alone at its confidence.
    pub verdict_alone: Verdict,
    /// Verdict after Holm's correction over the whole check (the one that counts).
    pub verdict: Verdict,
    /// Runs whose outcome counts against the claim, with their seed ids.
    pub failing_runs: Vec<u32>,
    pub failing_seeds: Vec<String>,
    /// Fewest runs for which the best outcome passes this claim alone.
    pub min_runs: u64,
    pub quantile: Option<QuantileMargin>,
    pub sequential: Option<SequentialInfo>,
    /// Why the verdict is INCONCLUSIVE, and about how many runs would decide it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub why_inconclusive: Option<super::explain::Inconclusive>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BoundSide {
    Upper,
    Lower,
}

/// Means over the runs that finished (deterministic).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct MetricSummary {
    pub goal_rate: f64,
    pub collision_rate: f64,
    pub success_rate: f64,
    pub path_length_m_mean: f64,
    /// Over the runs that reached the goal.
    pub time_to_goal_s_mean: Option<f64>,
    /// Over the runs with a pedestrian present.
    pub min_distance_m_mean: Option<f64>,
    pub min_distance_m_min: Option<f64>,
    pub time_below_safety_s_mean: f64,
    pub time_intimate_s_mean: f64,
    pub time_personal_s_mean: f64,
    /// Sample standard deviations (n - 1) of the per-run values behind the means above.
    pub path_length_m_sd: f64,
    pub time_to_goal_s_sd: Option<f64>,
    pub min_distance_m_sd: Option<f64>,
    /// Runs behind `time_to_goal_s_*` (goal reached) and `min_distance_m_*` (a pedestrian present).
    pub goal_runs: u64,
    pub distance_runs: u64,
    pub fallbacks: u64,
    pub control_steps: u64,
    pub unsolved_steps: u64,
    /// Of those, the steps proved infeasible, those with a local infeasibility certificate,
    /// and the rest (summed [`crate::sim::EpisodeMetrics`] counts).
    #[serde(default)]
    pub infeasible_steps: u64,
    #[serde(default)]
    pub locally_infeasible_steps: u64,
    #[serde(default)]
    pub not_converged_steps: u64,
    /// Accepted scenes / scene draws (1 = the assumptions never rejected a draw). The draws
    /// include those of runs that errored because the assumptions rejected every draw
    /// ([`crate::sim::sample::MAX_SCENE_ATTEMPTS`] in a row). Every verdict is conditional on
    /// the assumptions: it is about the accepted scenes only.
    pub acceptance_rate: f64,
    /// Collisions by kind and cause: with a pedestrian, caused by the robot / by the
    /// pedestrian; with a wall.
    #[serde(default)]
    pub collisions_robot_caused: u64,
    #[serde(default)]
    pub collisions_pedestrian_caused: u64,
    #[serde(default)]
    pub collisions_wall: u64,
    /// Smallest wall clearance of any run (negative = into a wall); `None` without walls.
    #[serde(default)]
    pub min_wall_clearance_m_min: Option<f64>,
    /// Scene draws, and the draws accepted (one per finished run).
    #[serde(default)]
    pub scene_draws: u64,
    #[serde(default)]
    pub scenes_accepted: u64,
}

/// Scene acceptance below this is a warning in the text and JUnit outputs (the assumptions
/// then reject most draws, so the verdicts are about a minority of the scenes the scenario
/// describes).
pub const LOW_ACCEPTANCE_RATE: f64 = 0.5;

/// Wall-clock summary (not deterministic; excluded from golden files and comparisons).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct TimingSummary {
    /// Mean over runs of each run's mean solve time.
    pub solve_ms_mean: f64,
    /// Median over runs of each run's median solve time.
    pub solve_ms_median: f64,
    /// Largest per-run 95th percentile.
    pub solve_ms_p95_max: f64,
    pub step_ms_median: f64,
    /// Wall time of the scenario's runs in this process (seconds).
    pub wall_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunError {
    pub run: u32,
    pub seed: String,
    pub message: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ScenarioResult {
    pub name: String,
    pub source: String,
    pub master_seed: u64,
    /// Runs asked for (for sequential mode: the maximum).
    pub runs_planned: u32,
    /// Runs done (finished + errored).
    pub runs_done: u32,
    pub errors: Vec<RunError>,
    /// Runs with a collision, and runs that missed the goal (for paired comparisons).
    pub collision_runs: Vec<u32>,
    pub goal_missed_runs: Vec<u32>,
    pub expectations: Vec<ExpectationResult>,
    pub metrics: MetricSummary,
    pub timing: TimingSummary,
    /// Content hash of the compiled plan ([`super::store::plan_hash`]): tells a changed
    /// scenario from changed behaviour in `golden diff`.
    #[serde(default)]
    pub plan_hash: String,
    /// Per-run values of the metrics `golden diff` pairs by seed.
    #[serde(default)]
    pub per_run: PerRunMetrics,
    /// Warnings about the verdicts (a low scene acceptance rate).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// With `paired`: the key the runs' random streams are keyed by (shared by every member
    /// of the sweep, or every scenario naming the same key), so results with the same
    /// `paired_base` and master seed are paired run by run ([`super::paired`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paired_base: Option<String>,
    /// Finished runs that were not a success (the study's success: goal reached, no
    /// collision, never closer than the safety distance), with `paired true` only.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub unsuccessful_runs: Vec<u32>,
}

/// Per-run values of the metrics that `golden diff` compares run by run (seed-paired), for
/// the runs that finished, in run order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct PerRunMetrics {
    pub runs: Vec<u32>,
    /// `None`: no pedestrian was ever present.
    pub min_distance_m: Vec<Option<f64>>,
    pub path_length_m: Vec<f64>,
    /// `None`: the goal was missed.
    pub time_to_goal_s: Vec<Option<f64>>,
    pub unsolved_steps: Vec<u32>,
}

impl PerRunMetrics {
    fn of(records: &[RunRecord]) -> Self {
        let mut p = PerRunMetrics::default();
        for (r, m) in records.iter().filter_map(|r| r.metrics().map(|m| (r, m))) {
            p.runs.push(r.run);
            p.min_distance_m.push(m.min_distance_m);
            p.path_length_m.push(m.path_length_m);
            p.time_to_goal_s.push(m.time_to_goal_s);
            p.unsolved_steps.push(m.unsolved_steps);
        }
        p
    }
}

/// The warning for a scenario whose assumptions reject most scene draws (`None` if not).
pub fn acceptance_warning(m: &MetricSummary) -> Option<String> {
    (m.scene_draws > 0 && m.acceptance_rate < LOW_ACCEPTANCE_RATE).then(|| {
        format!(
            "the assumptions accepted only {} of {} scene draws ({:.3}, below {LOW_ACCEPTANCE_RATE}): every verdict is about the accepted scenes only, not about the scenes the scenario describes",
            m.scenes_accepted, m.scene_draws, m.acceptance_rate
        )
    })
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Tally {
    pub pass: u32,
    pub fail: u32,
    pub inconclusive: u32,
    pub error: u32,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckResult {
    pub crowdspec_version: String,
    /// Family-wise error level of the Holm correction (the strictest `1 - confidence`).
    pub family_alpha: f64,
    /// Number of expectations corrected together.
    pub family_size: usize,
    pub scenarios: Vec<ScenarioResult>,
    pub tally: Tally,
}

impl CheckResult {
    /// The overall verdict: ERROR over FAIL over INCONCLUSIVE over PASS.
    pub fn overall(&self) -> Verdict {
        self.scenarios
            .iter()
            .flat_map(|s| s.expectations.iter().map(|e| e.verdict))
            .max()
            .unwrap_or(Verdict::Pass)
    }
    /// The same result with every wall-clock figure zeroed (for comparisons and golden files).
    pub fn without_timing(&self) -> CheckResult {
        let mut c = self.clone();
        for s in &mut c.scenarios {
            s.timing = TimingSummary::default();
        }
        c
    }
}

/// The per-episode event an expectation counts, and whether the event is favourable.
fn event_of(kind: &ExpectationKind) -> (&'static str, String) {
    match kind {
        ExpectationKind::CollisionProbability { below, filter } => {
            let what = collision_words(filter);
            (
                if filter.is_any() { "collision" } else { what },
                format!("P({what}) < {below}"),
            )
        }
        ExpectationKind::GoalReached { at_least } => {
            ("goal reached", format!("P(goal reached) >= {at_least}"))
        }
        ExpectationKind::MinDistance {
            distance_m,
            fraction,
        } => (
            "min distance >= threshold",
            format!("P(min distance >= {distance_m} m) >= {fraction}"),
        ),
        ExpectationKind::TimeToGoalQuantile {
            quantile,
            at_most_s,
        } => (
            "time to goal <= threshold",
            format!("q{} of time to goal <= {at_most_s} s", fmt_q(*quantile)),
        ),
    }
}

/// The event a collision filter counts, in words.
fn collision_words(f: &crate::scenario::CollisionFilter) -> &'static str {
    use crate::scenario::{CollisionBy, CollisionWith};
    match (f.with, f.by) {
        (None, None) => "collision",
        (Some(CollisionWith::Pedestrian), None) => "collision with a pedestrian",
        (Some(CollisionWith::Wall), None) => "collision with a wall",
        (None | Some(CollisionWith::Pedestrian), Some(CollisionBy::Robot)) => {
            "collision caused by the robot"
        }
        (None | Some(CollisionWith::Pedestrian), Some(CollisionBy::Pedestrian)) => {
            "collision caused by a pedestrian"
        }
        (Some(CollisionWith::Wall), Some(CollisionBy::Robot)) => "collision with a wall",
        (Some(CollisionWith::Wall), Some(CollisionBy::Pedestrian)) => {
            "collision with a wall caused by a pedestrian"
        }
    }
}

fn fmt_q(q: f64) -> String {
    let pct = q * 100.0;
    if (pct - pct.round()).abs() < 1e-9 {
        format!("{}", pct.round() as i64)
    } else {
        format!("{pct}")
    }
}

/// A first-pass outcome of one expectation before the family correction.
pub(crate) struct Pending {
    pub result: ExpectationResult,
    pub outcome: stats::ClaimOutcome,
    pub errored: bool,
}

fn not_nan(v: f64) -> f64 {
    if v.is_nan() { 0.0 } else { v }
}

/// Evaluate one expectation on a scenario's records (in run order).
pub(crate) fn evaluate(
    exp: &Expectation,
    records: &[RunRecord],
) -> Result<Pending, stats::StatsError> {
    let ok: Vec<(&RunRecord, &crate::sim::EpisodeMetrics)> = records
        .iter()
        .filter_map(|r| r.metrics().map(|m| (r, m)))
        .collect();
    let errored = ok.len() < records.len();
    let n = ok.len() as u64;
    let (event, claim_text) = event_of(&exp.kind);
    // The runs that count against the claim: one definition with sequential mode.
    let (_, is_bad) = super::bad_event(&exp.kind);
    let failing: Vec<&RunRecord> = ok
        .iter()
        .filter(|(_, m)| is_bad(m))
        .map(|(r, _)| *r)
        .collect();
    let (outcome, quantile) = decide_expectation(exp, &ok, failing.len() as u64)?;
    let min_runs = outcome.claim.min_runs(exp.confidence)?;
    let alone = Verdict::from(outcome.decision);
    Ok(Pending {
        result: ExpectationResult {
            id: exp.id.clone(),
            claim: claim_text,
            event: event.to_string(),
            confidence: clean_alpha(exp.confidence),
            n,
            k: outcome.k,
            estimate: not_nan(outcome.estimate),
            bound: not_nan(outcome.bound),
            bound_side: match outcome.claim {
                Claim::RateBelow { .. } => BoundSide::Upper,
                Claim::RateAtLeast { .. } => BoundSide::Lower,
            },
            opposite_bound: not_nan(outcome.opposite_bound),
            p_pass: not_nan(outcome.p_pass),
            p_fail: not_nan(outcome.p_fail),
            adjusted_p_pass: 1.0,
            adjusted_p_fail: 1.0,
            verdict_alone: if errored { Verdict::Error } else { alone },
            verdict: Verdict::Inconclusive,
            failing_runs: failing.iter().map(|r| r.run).collect(),
            failing_seeds: failing.iter().map(|r| r.seed.clone()).collect(),
            min_runs,
            quantile,
            sequential: None,
            why_inconclusive: None,
        },
        outcome,
        errored,
    })
}

/// The claim of `exp` decided alone on the runs with metrics `ok` (`bad` of them count
/// against it), and for a time-to-goal quantile its margin.
fn decide_expectation(
    exp: &Expectation,
    ok: &[(&RunRecord, &crate::sim::EpisodeMetrics)],
    bad: u64,
) -> Result<(stats::ClaimOutcome, Option<QuantileMargin>), stats::StatsError> {
    let n = ok.len() as u64;
    let decide = |claim, k| stats::decide(claim, k, n, exp.confidence);
    let outcome = match &exp.kind {
        ExpectationKind::CollisionProbability { below, .. } => {
            decide(Claim::RateBelow { delta: *below }, bad)?
        }
        ExpectationKind::GoalReached { at_least } => {
            decide(Claim::RateAtLeast { p0: *at_least }, n - bad)?
        }
        ExpectationKind::MinDistance { fraction, .. } => {
            decide(Claim::RateAtLeast { p0: *fraction }, n - bad)?
        }
        ExpectationKind::TimeToGoalQuantile {
            quantile: q,
            at_most_s,
        } => {
            let sample: Vec<f64> = ok
                .iter()
                .map(|(_, m)| m.time_to_goal_s.unwrap_or(f64::INFINITY))
                .collect();
            let qo = stats::decide_quantile(
                &sample,
                QuantileSide::AtMost,
                *q,
                *at_most_s,
                exp.confidence,
            )?;
            let finite = |v: Option<f64>| v.filter(|x| x.is_finite());
            let quantile = QuantileMargin {
                q: *q,
                rank: qo.bound.rank,
                bound_s: finite(qo.bound.value),
                margin_s: finite(qo.margin),
                empirical_s: finite(qo.empirical),
            };
            return Ok((qo.outcome, Some(quantile)));
        }
    };
    Ok((outcome, None))
}

/// Sample standard deviation (`n - 1`), summed in order; `None` below two values.
fn sample_sd(v: &[f64]) -> Option<f64> {
    if v.len() < 2 {
        return None;
    }
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    let ss: f64 = v.iter().map(|x| (x - mean) * (x - mean)).sum();
    Some((ss / (v.len() - 1) as f64).sqrt())
}

/// Means of the per-run metrics, in run order.
pub(crate) fn summarize(records: &[RunRecord]) -> (MetricSummary, TimingSummary) {
    let ok: Vec<&crate::sim::EpisodeMetrics> = records.iter().filter_map(|r| r.metrics()).collect();
    let mut s = MetricSummary::default();
    summarize_draws(&mut s, records, &ok);
    if ok.is_empty() {
        return (s, TimingSummary::default());
    }
    summarize_outcomes(&mut s, &ok);
    summarize_distances(&mut s, &ok);
    summarize_steps(&mut s, &ok);
    (s, summarize_timing(&ok))
}

/// The mean of `f` over the runs `ok` (not empty), summed in run order.
fn mean_of(
    ok: &[&crate::sim::EpisodeMetrics],
    f: impl Fn(&crate::sim::EpisodeMetrics) -> f64,
) -> f64 {
    ok.iter().map(|m| f(m)).sum::<f64>() / ok.len() as f64
}

/// The mean of `v`, summed in order; `None` when empty.
fn opt_mean(v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        None
    } else {
        Some(v.iter().sum::<f64>() / v.len() as f64)
    }
}

/// The scenes accepted (one per run with metrics, `ok`), drawn (including the draws rejected
/// in the runs of `records` that found no scene) and the acceptance rate.
fn summarize_draws(
    s: &mut MetricSummary,
    records: &[RunRecord],
    ok: &[&crate::sim::EpisodeMetrics],
) {
    let rejected: u64 = records
        .iter()
        .map(|r| match &r.outcome {
            RunOutcome::Error {
                rejected_draws: Some(d),
                ..
            } => u64::from(*d),
            _ => 0,
        })
        .sum();
    s.scenes_accepted = ok.len() as u64;
    s.scene_draws = ok.iter().map(|m| u64::from(m.scene_attempts)).sum::<u64>() + rejected;
    s.acceptance_rate = if s.scene_draws == 0 {
        1.0
    } else {
        s.scenes_accepted as f64 / s.scene_draws as f64
    };
}

/// Goal, collision and success rates, the collisions by cause, the wall clearance and the
/// time spent in each proximity zone, over the runs `ok` (not empty).
fn summarize_outcomes(s: &mut MetricSummary, ok: &[&crate::sim::EpisodeMetrics]) {
    s.goal_rate = mean_of(ok, |m| f64::from(u8::from(m.goal_reached)));
    s.collision_rate = mean_of(ok, |m| f64::from(u8::from(m.collision)));
    let count = |with: CollisionWith, by: Option<CollisionBy>| {
        ok.iter()
            .filter(|m| {
                m.collision_with == Some(with) && by.is_none_or(|b| m.collision_by == Some(b))
            })
            .count() as u64
    };
    s.collisions_robot_caused = count(CollisionWith::Pedestrian, Some(CollisionBy::Robot));
    s.collisions_pedestrian_caused =
        count(CollisionWith::Pedestrian, Some(CollisionBy::Pedestrian));
    s.collisions_wall = count(CollisionWith::Wall, None);
    s.min_wall_clearance_m_min = ok
        .iter()
        .filter_map(|m| m.min_wall_clearance_m)
        .reduce(f64::min);
    s.success_rate = mean_of(ok, |m| f64::from(u8::from(m.success)));
    s.time_below_safety_s_mean = mean_of(ok, |m| m.time_below_safety_s);
    s.time_intimate_s_mean = mean_of(ok, |m| m.time_intimate_s);
    s.time_personal_s_mean = mean_of(ok, |m| m.time_personal_s);
}

/// Time to goal, minimum distance and path length: means, spreads and extremes over the
/// runs `ok` (not empty) that have them.
fn summarize_distances(s: &mut MetricSummary, ok: &[&crate::sim::EpisodeMetrics]) {
    s.path_length_m_mean = mean_of(ok, |m| m.path_length_m);
    let times: Vec<f64> = ok.iter().filter_map(|m| m.time_to_goal_s).collect();
    s.goal_runs = times.len() as u64;
    s.time_to_goal_s_sd = sample_sd(&times);
    s.time_to_goal_s_mean = opt_mean(times);
    let dists: Vec<f64> = ok.iter().filter_map(|m| m.min_distance_m).collect();
    s.distance_runs = dists.len() as u64;
    s.min_distance_m_sd = sample_sd(&dists);
    s.min_distance_m_min = dists.iter().copied().reduce(f64::min);
    s.min_distance_m_mean = opt_mean(dists);
    let lengths: Vec<f64> = ok.iter().map(|m| m.path_length_m).collect();
    s.path_length_m_sd = sample_sd(&lengths).unwrap_or(0.0);
}

/// The planner's step counts (fallbacks, control steps, and the unsolved ones by class),
/// summed over the runs `ok`.
fn summarize_steps(s: &mut MetricSummary, ok: &[&crate::sim::EpisodeMetrics]) {
    s.fallbacks = ok.iter().map(|m| u64::from(m.fallbacks)).sum();
    s.control_steps = ok.iter().map(|m| u64::from(m.steps)).sum();
    s.unsolved_steps = ok.iter().map(|m| u64::from(m.unsolved_steps)).sum();
    s.infeasible_steps = ok.iter().map(|m| u64::from(m.infeasible_steps)).sum();
    s.locally_infeasible_steps = ok
        .iter()
        .map(|m| u64::from(m.locally_infeasible_steps))
        .sum();
    s.not_converged_steps = ok.iter().map(|m| u64::from(m.not_converged_steps)).sum();
}

/// Solver and step timings over the runs `ok` (not empty): the mean of the means, the
/// median of the medians, the largest 95th percentile.
fn summarize_timing(ok: &[&crate::sim::EpisodeMetrics]) -> TimingSummary {
    let n = ok.len() as f64;
    let mut t = TimingSummary::default();
    let timing: Vec<&Timing> = ok.iter().map(|m| &m.timing).collect();
    t.solve_ms_mean = timing.iter().map(|x| x.solve_ms_mean).sum::<f64>() / n;
    let mut med: Vec<f64> = timing.iter().map(|x| x.solve_ms_median).collect();
    med.sort_by(f64::total_cmp);
    t.solve_ms_median = med[med.len() / 2];
    t.solve_ms_p95_max = timing.iter().map(|x| x.solve_ms_p95).fold(0.0, f64::max);
    let mut st: Vec<f64> = timing.iter().map(|x| x.step_ms_median).collect();
    st.sort_by(f64::total_cmp);
    t.step_ms_median = st[st.len() / 2];
    t
}

/// Everything of a scenario except the family-corrected verdicts.
pub(crate) fn scenario_pending(
    plan: &ScenarioPlan,
    runs_planned: u32,
    records: &[RunRecord],
) -> Result<(ScenarioResult, Vec<Pending>), stats::StatsError> {
    let pending = plan
        .expectations
        .iter()
        .map(|e| evaluate(e, records))
        .collect::<Result<Vec<_>, _>>()?;
    let (metrics, timing) = summarize(records);
    let errors = records
        .iter()
        .filter_map(|r| match &r.outcome {
            RunOutcome::Error { message, .. } => Some(RunError {
                run: r.run,
                seed: r.seed.clone(),
                message: message.clone(),
            }),
            RunOutcome::Ok { .. } => None,
        })
        .collect();
    Ok((
        ScenarioResult {
            name: plan.name.clone(),
            source: plan.source.clone(),
            master_seed: plan.runs.master_seed,
            runs_planned,
            runs_done: records.len() as u32,
            errors,
            collision_runs: records
                .iter()
                .filter(|r| r.metrics().is_some_and(|m| m.collision))
                .map(|r| r.run)
                .collect(),
            goal_missed_runs: records
                .iter()
                .filter(|r| r.metrics().is_some_and(|m| !m.goal_reached))
                .map(|r| r.run)
                .collect(),
            expectations: vec![],
            warnings: acceptance_warning(&metrics).into_iter().collect(),
            per_run: PerRunMetrics::of(records),
            metrics,
            timing,
            plan_hash: super::store::plan_hash(plan),
            paired_base: plan.runs.paired.clone(),
            unsuccessful_runs: if plan.runs.paired.is_some() {
                records
                    .iter()
                    .filter(|r| r.metrics().is_some_and(|m| !m.success))
                    .map(|r| r.run)
                    .collect()
            } else {
                Vec::new()
            },
        },
        pending,
    ))
}

/// Holm over every expectation of the check, then the final verdicts.
pub(crate) fn finish(
    mut scenarios: Vec<(ScenarioResult, Vec<Pending>)>,
) -> Result<CheckResult, stats::StatsError> {
    let all: Vec<&Pending> = scenarios.iter().flat_map(|(_, p)| p.iter()).collect();
    let family_alpha = all
        .iter()
        .map(|p| 1.0 - p.result.confidence)
        .fold(f64::INFINITY, f64::min);
    let family_alpha = if family_alpha.is_finite() {
        clean_alpha(family_alpha)
    } else {
        0.05
    };
    let members: Vec<Member> = all.iter().map(|p| member(p)).collect();
    let family = if members.is_empty() {
        vec![]
    } else {
        decide_members(&members, family_alpha)?
    };
    let levels = holm_levels(&members, family_alpha);
    let family_size = members.len();
    let mut i = 0;
    let mut tally = Tally::default();
    let mut out = Vec::with_capacity(scenarios.len());
    for (mut s, pending) in scenarios.drain(..) {
        for p in pending {
            let mut r = p.result;
            let f = &family[i];
            i += 1;
            r.adjusted_p_pass = not_nan(f.adjusted_p_pass);
            r.adjusted_p_fail = not_nan(f.adjusted_p_fail);
            // Sequential expectations are decided by their SPRT (`decide_members`).
            r.verdict = if p.errored {
                Verdict::Error
            } else {
                Verdict::from(f.decision)
            };
            if r.verdict == Verdict::Inconclusive {
                r.why_inconclusive = if r.sequential.is_some() {
                    super::explain::sequential(&r, family_alpha, family_size)
                } else {
                    Some(super::explain::fixed(
                        &r,
                        &p.outcome,
                        (levels.0[i - 1], levels.1[i - 1]),
                        family_alpha,
                        family_size,
                    ))
                };
            }
            match r.verdict {
                Verdict::Pass => tally.pass += 1,
                Verdict::Fail => tally.fail += 1,
                Verdict::Inconclusive => tally.inconclusive += 1,
                Verdict::Error => tally.error += 1,
            }
            s.expectations.push(r);
        }
        out.push(s);
    }
    Ok(CheckResult {
        crowdspec_version: env!("CARGO_PKG_VERSION").to_string(),
        family_alpha,
        family_size,
        scenarios: out,
        tally,
    })
}

fn sequential_verdict(seq: &SequentialInfo) -> Verdict {
    Verdict::from(
        sequential::state_of(&seq.state)
            .decision()
            .unwrap_or(Decision::Inconclusive),
    )
}

/// How a pending expectation enters the family correction.
fn member(p: &Pending) -> Member {
    match &p.result.sequential {
        _ if p.errored => Member::Errored,
        Some(seq) => Member::Sequential {
            state: sequential::state_of(&seq.state),
            p_value: seq.p_value,
        },
        None => Member::Fixed(p.outcome),
    }
}

/// Records each expectation's SPRT: its verdict alone is the SPRT's, and so is the fewest
/// runs it could pass with.
pub(crate) fn attach_sequential(pending: &mut [Pending], infos: Vec<SequentialInfo>) {
    for (pe, info) in pending.iter_mut().zip(infos) {
        if !pe.errored {
            pe.result.verdict_alone = sequential_verdict(&info);
        }
        pe.result.min_runs = info.min_runs;
        pe.result.sequential = Some(info);
    }
}

/// `1 - confidence` without the binary noise (`1 - 0.95` is `0.04999999999999993`): rounded
/// to 12 decimals, far below any level a user writes.
pub fn clean_alpha(a: f64) -> f64 {
    (a * 1e12).round() / 1e12
}
