//! Sequential mode (`runs sequential(max: N)`): one Wald SPRT per expectation, fed in run
//! order, and how its outcome enters the family correction.
//!
//! One definition serves `check`, `--resume`, `merge`, golden files and the compiler:
//!
//! - [`SequentialDecider`] is fed one run at a time (its bad events, or `None` for an errored
//!   run) and says when the scenario stops. `check` feeds it fresh runs; `merge` and `--resume`
//!   feed it the stored records in run order, and stop reading at the same run, so a run
//!   computed past the stopping point (runs are computed in parallel batches) is never read.
//! - Each SPRT runs at `α/m` ([`sequential_alpha`]: Bonferroni over the check's `m`
//!   expectations), `β` = [`SPRT_BETA`], `p1 = δ ·` [`SPRT_RATIO`].
//! - [`decide_members`] decides a family of fixed and sequential expectations: fixed ones by
//!   Holm as before, with every sequential one entering Holm with its anytime-valid p-value
//!   ([`crate::verify::stats::Sprt::p_value`], valid whatever the stopping rule by Ville's
//!   inequality) for PASS and 1 for FAIL, so the fixed claims keep their family-wise guarantee.
//!   A sequential claim's verdict is its SPRT's: PASS (accept H1) means its p-value is at most
//!   `α/m`, which Holm rejects too, so every PASS of the family is a Holm rejection and
//!   `P(any false claim passes) ≤ α`.
//!
//! What a sequential FAIL means (it is *not* bounded by `α`): the SPRT accepted H0, i.e. the
//! runs favour `p ≥ δ` over `p ≤ p1`. Its probability is at most `β` when the true rate is at most
//! `p1 = δ/2`; for a true rate between `p1` and `δ` (the indifference region: the claim holds
//! but the test does not promise to show it) it is not bounded and can be large (about 0.7 at
//! `p = 0.8 δ` for `δ = 0.05`, `α = 0.05`; see `tests/stats/meta.rs`).

use super::stats::{
    ClaimOutcome, Decision, FamilyDecision, Sprt, SprtSettings, SprtState, StatsError, holm,
};

/// `p1 = SPRT_RATIO · δ`: the alternative of every SPRT.
pub const SPRT_RATIO: f64 = 0.5;
/// `β`: the SPRT's FAIL probability at `p = p1` is at most this.
pub const SPRT_BETA: f64 = 0.1;
/// Runs computed per parallel batch in sequential mode (does not change any result).
pub const SEQUENTIAL_BATCH: u32 = 32;

/// The level of each SPRT: the family level over the family size (Bonferroni).
pub fn sequential_alpha(family_alpha: f64, family_size: usize) -> f64 {
    family_alpha / family_size.max(1) as f64
}

/// The SPRT settings of an expectation whose bad-event rate is claimed below `delta`.
pub fn settings(delta: f64, alpha_each: f64, max_runs: u32) -> SprtSettings {
    SprtSettings {
        delta,
        ratio: SPRT_RATIO,
        alpha: alpha_each,
        beta: SPRT_BETA,
        max_runs: u64::from(max_runs.max(1)),
    }
}

/// The fewest runs with which a sequential claim on a bad-event rate below `delta` can PASS
/// at level `alpha_each` (every run free of the bad event): 116 for `δ = 0.05`, `α = 0.05`.
pub fn min_runs(delta: f64, alpha_each: f64) -> Result<u64, StatsError> {
    Ok(Sprt::new(settings(delta, alpha_each, 1))?.min_runs_to_pass())
}

/// How an expectation's SPRT ended, as recorded in a result.
#[derive(Debug, Clone, PartialEq)]
pub struct SequentialOutcome {
    pub state: SprtState,
    /// Runs fed to the SPRT when it stopped (`None`: it never stopped before the runs ran out).
    pub decided_at: Option<u32>,
    /// Anytime-valid p-value of "the claim is false" ([`Sprt::p_value`]).
    pub p_value: f64,
    pub p0: f64,
    pub p1: f64,
    /// Log-likelihood ratio at the end, and the boundaries `(b, a)`.
    pub llr: f64,
    pub boundaries: (f64, f64),
}

/// The SPRTs of one sequential scenario, fed run by run in run order.
#[derive(Debug, Clone)]
pub struct SequentialDecider {
    tests: Vec<Sprt>,
    decided_at: Vec<Option<u32>>,
    /// Runs fed so far (finished or errored).
    fed: u32,
    max: u32,
}

impl SequentialDecider {
    /// One SPRT per bad-event rate bound in `deltas`, each at `alpha_each`, stopping at `max`.
    pub fn new(deltas: &[f64], alpha_each: f64, max: u32) -> Result<Self, StatsError> {
        let tests = deltas
            .iter()
            .map(|&d| Sprt::new(settings(d, alpha_each, max)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            decided_at: vec![None; tests.len()],
            tests,
            fed: 0,
            max,
        })
    }

    /// Whether the scenario has stopped: every SPRT decided, or `max` runs fed.
    pub fn stopped(&self) -> bool {
        self.fed >= self.max || self.tests.iter().all(|t| t.state() != SprtState::Continue)
    }

    /// Runs fed so far: after [`Self::stopped`], the runs the verdicts are about.
    pub fn runs_fed(&self) -> u32 {
        self.fed
    }

    /// Feeds the next run: `Some(bad events)` (one per SPRT) for a finished run, `None` for an
    /// errored one (it stops nothing: it makes the verdicts ERROR). Returns [`Self::stopped`].
    /// A run fed after the stop is ignored.
    pub fn feed(&mut self, events: Option<&[bool]>) -> bool {
        if self.stopped() {
            return true;
        }
        self.fed += 1;
        if let Some(events) = events {
            for ((t, &e), at) in self.tests.iter_mut().zip(events).zip(&mut self.decided_at) {
                if t.state() == SprtState::Continue && t.update(e) != SprtState::Continue {
                    *at = Some(self.fed);
                }
            }
        }
        self.stopped()
    }

    /// Each SPRT's outcome; one still running (the runs ran out, or errored runs kept it from
    /// `max` updates) counts as truncated.
    pub fn outcomes(&self) -> Vec<SequentialOutcome> {
        self.tests
            .iter()
            .zip(&self.decided_at)
            .map(|(t, &at)| SequentialOutcome {
                state: match t.state() {
                    SprtState::Continue => SprtState::Truncated,
                    s => s,
                },
                decided_at: at,
                p_value: t.p_value(),
                p0: t.settings().delta,
                p1: t.p1(),
                llr: t.log_likelihood_ratio(),
                boundaries: t.boundaries(),
            })
            .collect()
    }
}

/// One expectation of a family, as [`decide_members`] sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Member {
    /// Decided on a fixed number of runs.
    Fixed(ClaimOutcome),
    /// Decided by its SPRT (the state it stopped in, its anytime p-value).
    Sequential { state: SprtState, p_value: f64 },
    /// A run errored: no verdict; enters Holm with p-values 1 (it can make no other claim pass).
    Errored,
}

/// Decides a family of fixed and sequential expectations at `family_alpha` (module docs):
/// Holm over every member's PASS p-values and, separately, FAIL p-values; a sequential
/// member's decision is its SPRT's; an errored member's is INCONCLUSIVE (the caller reports
/// ERROR).
pub fn decide_members(
    members: &[Member],
    family_alpha: f64,
) -> Result<Vec<FamilyDecision>, StatsError> {
    let (pass, fail): (Vec<f64>, Vec<f64>) = members
        .iter()
        .map(|m| match *m {
            Member::Fixed(o) => (nan_to_one(o.p_pass), nan_to_one(o.p_fail)),
            Member::Sequential { p_value, .. } => (nan_to_one(p_value), 1.0),
            Member::Errored => (1.0, 1.0),
        })
        .unzip();
    let hp = holm(&pass, family_alpha)?;
    let hf = holm(&fail, family_alpha)?;
    Ok(members
        .iter()
        .enumerate()
        .map(|(i, m)| FamilyDecision {
            decision: match *m {
                Member::Sequential { state, .. } => {
                    state.decision().unwrap_or(Decision::Inconclusive)
                }
                Member::Errored => Decision::Inconclusive,
                Member::Fixed(_) => match (hp.rejected[i], hf.rejected[i]) {
                    (true, false) => Decision::Pass,
                    (false, true) => Decision::Fail,
                    _ => Decision::Inconclusive,
                },
            },
            adjusted_p_pass: hp.adjusted[i],
            adjusted_p_fail: hf.adjusted[i],
        })
        .collect())
}

fn nan_to_one(p: f64) -> f64 {
    if p.is_nan() { 1.0 } else { p.clamp(0.0, 1.0) }
}

/// The Holm level each member had to beat, for PASS and for FAIL: `α / (m - r)` with `r` its
/// 0-based rank among the family's PASS (resp. FAIL) p-values (ties by input order, as in
/// [`holm`]).
pub fn holm_levels(members: &[Member], family_alpha: f64) -> (Vec<f64>, Vec<f64>) {
    let (pass, fail): (Vec<f64>, Vec<f64>) = members
        .iter()
        .map(|m| match *m {
            Member::Fixed(o) => (nan_to_one(o.p_pass), nan_to_one(o.p_fail)),
            Member::Sequential { p_value, .. } => (nan_to_one(p_value), 1.0),
            Member::Errored => (1.0, 1.0),
        })
        .unzip();
    (ranks(&pass, family_alpha), ranks(&fail, family_alpha))
}

fn ranks(p: &[f64], family_alpha: f64) -> Vec<f64> {
    let m = p.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p[a].total_cmp(&p[b]));
    let mut levels = vec![family_alpha; m];
    for (rank, &i) in order.iter().enumerate() {
        levels[i] = family_alpha / (m - rank) as f64;
    }
    levels
}

/// One sequential scenario's SPRTs with the bad-event function of each expectation: fed
/// [`RunRecord`]s in run order by `check`, `--resume` and `merge` alike.
pub struct SequentialScenario {
    decider: SequentialDecider,
    events: Vec<super::EventFn>,
    min_runs: Vec<u64>,
}

impl SequentialScenario {
    pub fn new(
        plan: &crate::scenario::ScenarioPlan,
        max: u32,
        alpha_each: f64,
    ) -> Result<Self, StatsError> {
        let (deltas, events): (Vec<f64>, Vec<super::EventFn>) = plan
            .expectations
            .iter()
            .map(|e| super::bad_event(&e.kind))
            .unzip();
        let min_runs = deltas
            .iter()
            .map(|&d| min_runs(d, alpha_each))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            decider: SequentialDecider::new(&deltas, alpha_each, max)?,
            events,
            min_runs,
        })
    }

    /// Feeds the next run (the caller feeds runs 0, 1, 2, ... in order); returns whether the
    /// scenario has stopped.
    pub fn feed(&mut self, rec: &super::RunRecord) -> bool {
        let ev: Option<Vec<bool>> = rec
            .metrics()
            .map(|m| self.events.iter().map(|f| f(m)).collect());
        self.decider.feed(ev.as_deref())
    }

    pub fn stopped(&self) -> bool {
        self.decider.stopped()
    }

    pub fn runs_fed(&self) -> u32 {
        self.decider.runs_fed()
    }

    /// The SPRT record of each expectation.
    pub fn infos(&self) -> Vec<super::result::SequentialInfo> {
        self.decider
            .outcomes()
            .into_iter()
            .zip(&self.min_runs)
            .map(|(o, &min_runs)| super::result::SequentialInfo {
                state: state_name(o.state).to_string(),
                decided_at: o.decided_at,
                p0: o.p0,
                p1: o.p1,
                p_value: o.p_value,
                llr: o.llr,
                lower: o.boundaries.0,
                upper: o.boundaries.1,
                min_runs,
            })
            .collect()
    }
}

/// The name a result stores for an SPRT state.
pub fn state_name(s: SprtState) -> &'static str {
    match s {
        SprtState::AcceptH1 => "AcceptH1",
        SprtState::AcceptH0 => "AcceptH0",
        SprtState::Truncated | SprtState::Continue => "Truncated",
    }
}

/// The SPRT state of a stored name (anything unknown counts as truncated: INCONCLUSIVE).
pub fn state_of(name: &str) -> SprtState {
    match name {
        "AcceptH1" => SprtState::AcceptH1,
        "AcceptH0" => SprtState::AcceptH0,
        _ => SprtState::Truncated,
    }
}
