//! Claims, the verdict rule, p-values, and order-statistic bounds for quantile claims.
//!
//! # The rule
//!
//! Let `U` and `L` be the one-sided Clopper-Pearson upper and lower bounds at confidence `c`
//! (`α = 1 - c`) for `k` counted events in `n` runs.
//!
//! | claim                  | PASS       | FAIL       | p-value for PASS        | p-value for FAIL        |
//! |------------------------|------------|------------|-------------------------|-------------------------|
//! | `p < δ`                | `U < δ`    | `L > δ`    | `P(X ≤ k ∣ n, δ)`       | `P(X ≥ k ∣ n, δ)`       |
//! | `p ≥ p0`               | `L > p0`   | `U < p0`   | `P(X ≥ k ∣ n, p0)`      | `P(X ≤ k ∣ n, p0)`      |
//!
//! and INCONCLUSIVE otherwise. PASS means the one-sided bound lies strictly on the claim's side
//! of the threshold; FAIL means the opposite one-sided bound at the same confidence lies strictly
//! on the wrong side. Because the binomial tails are monotone in `p`, each bound condition is
//! equivalent to its p-value being `< α` (the p-value of the exact one-sided binomial test of the
//! null hypothesis "the claim is false", resp. "the claim is true"). PASS and FAIL exclude each
//! other whenever `α ≤ 1/2`, since the two p-values sum to `1 + P(X = k) > 1`.
//!
//! Guarantee: if the claim is false, `P(PASS) ≤ α` (exactly, not asymptotically); if it is true,
//! `P(FAIL) ≤ α`.
//!
//! # Quantile claims
//!
//! "The `q`-quantile of `T` is at most `t`" holds iff `P(T ≤ t) ≥ q`: a claim `p ≥ q` on the
//! indicator `T ≤ t`. "The `q`-quantile of `T` is at least `t`" holds iff `P(T < t) ≤ q`: a
//! claim `p < q` on the indicator `T < t` (the boundary case `= q` is decided alike). The margin
//! reported is the order-statistic confidence bound of the quantile on the claim's side, with
//! the rank chosen so that it agrees with the verdict exactly: the bound lies on the claim's side
//! of `t` iff the claim passes (see [`quantile_upper_bound`], [`quantile_lower_bound`]).

use super::clopper_pearson::{lower_at_alpha, upper_at_alpha};
use super::{StatsError, alpha_of, binomial, check_alpha, check_counts, check_threshold, holm};

/// The verdict of one expectation (an ERROR verdict for crashed runs is the caller's business:
/// runs that errored never reach these functions).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Decision {
    /// The claim holds at the confidence.
    Pass,
    /// The claim is false at the confidence.
    Fail,
    /// The runs do not decide the claim either way.
    Inconclusive,
}

impl std::fmt::Display for Decision {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Decision::Pass => "PASS",
            Decision::Fail => "FAIL",
            Decision::Inconclusive => "INCONCLUSIVE",
        })
    }
}

/// A claim about a Bernoulli rate `p` (the rate of the counted event).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Claim {
    /// `p < delta` (e.g. the collision rate per episode).
    RateBelow {
        /// Threshold, in (0, 1).
        delta: f64,
    },
    /// `p ≥ p0` (e.g. the goal-reached rate, the fraction of runs keeping a minimum distance).
    RateAtLeast {
        /// Threshold, in (0, 1).
        p0: f64,
    },
}

impl Claim {
    /// The claim's threshold (`delta` or `p0`).
    pub fn threshold(&self) -> f64 {
        match *self {
            Claim::RateBelow { delta } => delta,
            Claim::RateAtLeast { p0 } => p0,
        }
    }

    fn validate(&self) -> Result<(), StatsError> {
        match *self {
            Claim::RateBelow { delta } => check_threshold("delta", delta).map(drop),
            Claim::RateAtLeast { p0 } => check_threshold("p0", p0).map(drop),
        }
    }

    /// The minimum runs for this claim to be able to pass at `confidence` (zero events for
    /// `p < δ`, all events for `p ≥ p0`).
    pub fn min_runs(&self, confidence: f64) -> Result<u64, StatsError> {
        match *self {
            Claim::RateBelow { delta } => {
                super::clopper_pearson::min_runs_zero_failures(delta, confidence)
            }
            Claim::RateAtLeast { p0 } => {
                super::clopper_pearson::min_runs_all_success(p0, confidence)
            }
        }
    }
}

/// The statistical outcome of one claim on `k` events in `n` runs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClaimOutcome {
    /// The claim decided.
    pub claim: Claim,
    /// Verdict at `confidence` for this claim alone (see [`decide_family`] for a family).
    pub decision: Decision,
    /// Runs.
    pub n: u64,
    /// Counted events.
    pub k: u64,
    /// Confidence of the bounds.
    pub confidence: f64,
    /// Point estimate `k / n` (0 when `n = 0`).
    pub estimate: f64,
    /// The bound that decides PASS: `U` for `p < δ`, `L` for `p ≥ p0`.
    pub bound: f64,
    /// The opposite bound, which decides FAIL: `L` for `p < δ`, `U` for `p ≥ p0`.
    pub opposite_bound: f64,
    /// Exact p-value of "the claim is false" (PASS iff `< α`).
    pub p_pass: f64,
    /// Exact p-value of "the claim is true" (FAIL iff `< α`).
    pub p_fail: f64,
}

/// Decides `claim` from `k` events in `n` runs at `confidence` (the rule in the module docs).
pub fn decide(claim: Claim, k: u64, n: u64, confidence: f64) -> Result<ClaimOutcome, StatsError> {
    claim.validate()?;
    check_counts(k, n)?;
    let alpha = alpha_of(confidence)?;
    let upper = upper_at_alpha(k, n, alpha);
    let lower = lower_at_alpha(k, n, alpha);
    let (decision, bound, opposite_bound, p_pass, p_fail) = match claim {
        Claim::RateBelow { delta } => {
            let decision = if upper < delta {
                Decision::Pass
            } else if lower > delta {
                Decision::Fail
            } else {
                Decision::Inconclusive
            };
            let p_pass = binomial::cdf(k, n, delta);
            let p_fail = binomial::sf(k, n, delta);
            (decision, upper, lower, p_pass, p_fail)
        }
        Claim::RateAtLeast { p0 } => {
            let decision = if lower > p0 {
                Decision::Pass
            } else if upper < p0 {
                Decision::Fail
            } else {
                Decision::Inconclusive
            };
            let p_pass = binomial::sf(k, n, p0);
            let p_fail = binomial::cdf(k, n, p0);
            (decision, lower, upper, p_pass, p_fail)
        }
    };
    Ok(ClaimOutcome {
        claim,
        decision,
        n,
        k,
        confidence,
        estimate: if n == 0 { 0.0 } else { k as f64 / n as f64 },
        bound,
        opposite_bound,
        p_pass,
        p_fail,
    })
}

/// The verdict of one member of a family after Holm's correction.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FamilyDecision {
    /// Verdict with the family-wise guarantee.
    pub decision: Decision,
    /// Holm-adjusted p-value for PASS.
    pub adjusted_p_pass: f64,
    /// Holm-adjusted p-value for FAIL.
    pub adjusted_p_fail: f64,
}

/// Decides a family of expectations together at family-wise level `family_alpha`.
///
/// Holm's step-down procedure is applied to the PASS p-values (an expectation PASSES iff its
/// adjusted `p_pass < family_alpha`) and, separately, to the FAIL p-values (it FAILS iff its
/// adjusted `p_fail < family_alpha`); otherwise it is INCONCLUSIVE. So the probability that any
/// false claim of the family passes is at most `family_alpha`, whatever the dependence between
/// the expectations (they are usually measured on the same runs), and likewise for any true claim
/// failing. Both at once is impossible for `family_alpha ≤ 1/2`; should it happen for a larger
/// level the verdict is INCONCLUSIVE.
pub fn decide_family(
    outcomes: &[ClaimOutcome],
    family_alpha: f64,
) -> Result<Vec<FamilyDecision>, StatsError> {
    let family_alpha = check_alpha(family_alpha)?;
    let pass: Vec<f64> = outcomes.iter().map(|o| o.p_pass).collect();
    let fail: Vec<f64> = outcomes.iter().map(|o| o.p_fail).collect();
    let pass = holm(&pass, family_alpha)?;
    let fail = holm(&fail, family_alpha)?;
    Ok((0..outcomes.len())
        .map(|i| FamilyDecision {
            decision: match (pass.rejected[i], fail.rejected[i]) {
                (true, false) => Decision::Pass,
                (false, true) => Decision::Fail,
                _ => Decision::Inconclusive,
            },
            adjusted_p_pass: pass.adjusted[i],
            adjusted_p_fail: fail.adjusted[i],
        })
        .collect())
}

/// A one-sided order-statistic confidence bound of a quantile.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QuantileBound {
    /// The quantile level `q`.
    pub q: f64,
    /// Confidence of the bound.
    pub confidence: f64,
    /// 1-based rank `r` of the order statistic `X_(r)` that is the bound; `None` when the sample
    /// is too small for any order statistic to be a bound at this confidence (the bound is then
    /// `+∞` for an upper bound, `-∞` for a lower one).
    pub rank: Option<u64>,
    /// The bound's value `X_(r)` in the sorted sample; `None` with `rank`.
    pub value: Option<f64>,
}

/// Upper confidence bound of the `q`-quantile `ξ_q` from `n` observations:
/// `X_(r)` with the smallest rank `r` such that `P(Bin(n, q) ≥ r) < α`.
///
/// Coverage: `P(X_(r) < ξ_q) = P(#{X_i < ξ_q} ≥ r) ≤ P(Bin(n, q) ≥ r) < α`, since
/// `P(X < ξ_q) ≤ q` for any distribution (atoms included); so `P(ξ_q ≤ X_(r)) > c`.
/// `X_(r) ≤ t` iff `#{X_i ≤ t} ≥ r` iff `P(Bin(n, q) ≥ #{X_i ≤ t}) < α`: exactly the PASS rule
/// of the claim "the `q`-quantile is at most `t`".
pub fn quantile_upper_bound(
    sample: &[f64],
    q: f64,
    confidence: f64,
) -> Result<QuantileBound, StatsError> {
    let q = check_threshold("q", q)?;
    let alpha = alpha_of(confidence)?;
    let sorted = sorted_sample(sample)?;
    let n = sorted.len() as u64;
    let rank = upper_rank(n, q, alpha);
    Ok(QuantileBound {
        q,
        confidence,
        rank,
        value: rank.map(|r| sorted[(r - 1) as usize]),
    })
}

/// Lower confidence bound of the `q`-quantile `ξ_q`: `X_(r)` with `r = j + 1` for the largest
/// `j` such that `P(Bin(n, q) ≤ j) < α`.
///
/// Coverage: `P(X_(r) > ξ_q) = P(#{X_i ≤ ξ_q} ≤ r - 1) ≤ P(Bin(n, q) ≤ r - 1) < α`, since
/// `P(X ≤ ξ_q) ≥ q`. `X_(r) ≥ t` iff `#{X_i < t} ≤ r - 1` iff `P(Bin(n, q) ≤ #{X_i < t}) < α`:
/// exactly the PASS rule of the claim "the `q`-quantile is at least `t`".
pub fn quantile_lower_bound(
    sample: &[f64],
    q: f64,
    confidence: f64,
) -> Result<QuantileBound, StatsError> {
    let q = check_threshold("q", q)?;
    let alpha = alpha_of(confidence)?;
    let sorted = sorted_sample(sample)?;
    let n = sorted.len() as u64;
    let rank = lower_rank(n, q, alpha);
    Ok(QuantileBound {
        q,
        confidence,
        rank,
        value: rank.map(|r| sorted[(r - 1) as usize]),
    })
}

/// Smallest `r ∈ 1..=n` with `P(Bin(n, q) ≥ r) < α` (the tail falls with `r`: binary search).
fn upper_rank(n: u64, q: f64, alpha: f64) -> Option<u64> {
    if n == 0 || binomial::sf(n, n, q) >= alpha {
        return None;
    }
    let (mut lo, mut hi) = (0_u64, n); // invariant: sf(lo) ≥ α (sf(0) = 1), sf(hi) < α
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if binomial::sf(mid, n, q) < alpha {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// `1 +` the largest `j ∈ 0..n` with `P(Bin(n, q) ≤ j) < α` (the cdf grows with `j`).
fn lower_rank(n: u64, q: f64, alpha: f64) -> Option<u64> {
    if n == 0 || binomial::cdf(0, n, q) >= alpha {
        return None;
    }
    let (mut lo, mut hi) = (0_u64, n); // invariant: cdf(lo) < α, cdf(hi) = 1 ≥ α
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if binomial::cdf(mid, n, q) < alpha {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(lo + 1)
}

fn sorted_sample(sample: &[f64]) -> Result<Vec<f64>, StatsError> {
    if let Some(index) = sample.iter().position(|v| v.is_nan()) {
        return Err(StatsError::NanSample { index });
    }
    let mut sorted = sample.to_vec();
    sorted.sort_by(f64::total_cmp);
    Ok(sorted)
}

/// Which way a quantile claim goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QuantileSide {
    /// "The `q`-quantile of `T` is at most `t`" (e.g. time to goal).
    AtMost,
    /// "The `q`-quantile of `T` is at least `t`" (e.g. minimum distance).
    AtLeast,
}

/// The outcome of a quantile claim: the binomial outcome on the indicator and the margin.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QuantileOutcome {
    /// The binomial claim on the indicator (`T ≤ t` with `p ≥ q` for [`QuantileSide::AtMost`],
    /// `T < t` with `p < q` for [`QuantileSide::AtLeast`]); its `decision` is the verdict.
    pub outcome: ClaimOutcome,
    /// The order-statistic bound of the quantile on the claim's side.
    pub bound: QuantileBound,
    /// Signed margin in the unit of `T`, positive iff the claim passes: `t - bound` for
    /// [`QuantileSide::AtMost`], `bound - t` for [`QuantileSide::AtLeast`]; `None` when there is
    /// no finite bound (too few runs).
    pub margin: Option<f64>,
    /// The empirical `q`-quantile, `X_(⌈q n⌉)` (`None` for an empty sample).
    pub empirical: Option<f64>,
}

/// Decides "the `q`-quantile of `T` is at most (or at least) `t`" at `confidence` from the
/// observed values of `T`, one per run.
pub fn decide_quantile(
    sample: &[f64],
    side: QuantileSide,
    q: f64,
    t: f64,
    confidence: f64,
) -> Result<QuantileOutcome, StatsError> {
    let q = check_threshold("q", q)?;
    let sorted = sorted_sample(sample)?;
    let n = sorted.len() as u64;
    let (claim, k, bound) = match side {
        QuantileSide::AtMost => (
            Claim::RateAtLeast { p0: q },
            sorted.iter().filter(|&&v| v <= t).count() as u64,
            quantile_upper_bound(&sorted, q, confidence)?,
        ),
        QuantileSide::AtLeast => (
            Claim::RateBelow { delta: q },
            sorted.iter().filter(|&&v| v < t).count() as u64,
            quantile_lower_bound(&sorted, q, confidence)?,
        ),
    };
    let outcome = decide(claim, k, n, confidence)?;
    let margin = bound.value.map(|b| match side {
        QuantileSide::AtMost => t - b,
        QuantileSide::AtLeast => b - t,
    });
    let empirical = if n == 0 {
        None
    } else {
        let rank = ((q * n as f64).ceil() as usize).clamp(1, sorted.len());
        Some(sorted[rank - 1])
    };
    Ok(QuantileOutcome {
        outcome,
        bound,
        margin,
        empirical,
    })
}
