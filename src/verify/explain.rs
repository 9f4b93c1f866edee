//! Why an expectation is INCONCLUSIVE, and about how many runs would decide it.
//!
//! A fixed-run expectation is INCONCLUSIVE when its Holm-adjusted p-values reach the family
//! level on both sides. The explanation names the bound and threshold, the Holm level its
//! PASS p-value had to beat (`α / (m - r)` for rank `r` among the family's `m` PASS p-values)
//! and its verdict alone; "runs to decide" is the smallest run count at which the observed
//! rate, kept fixed, would PASS (rate on the claim's side) or FAIL (other side) at that level.
//! At exactly the threshold no run count decides it. A sequential expectation is INCONCLUSIVE
//! when its SPRT reached `max` without crossing a boundary; the estimate is Wald's average
//! sample number at the observed bad-event rate.

use serde::{Deserialize, Serialize};

use super::result::{ExpectationResult, Verdict};
use super::sequential::settings;
use super::stats::{Claim, ClaimOutcome, Decision, Sprt, decide, wald_approximation};

/// Largest run count "runs to decide" searches (beyond it: `None`).
pub const MAX_RUNS_TO_DECIDE: u64 = 10_000_000;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Inconclusive {
    /// The Holm level its PASS p-value (its FAIL p-value when the observed rate lies on the
    /// wrong side of the threshold) had to beat: `family_alpha / (family_size - rank)` for
    /// fixed runs, the SPRT's `α/m` for sequential ones.
    pub level: f64,
    pub family_alpha: f64,
    pub family_size: usize,
    /// The claim's threshold on the counted event's rate (`δ`, `p0`, or `q`), and the
    /// observed rate `k / n`.
    pub threshold: f64,
    pub rate: f64,
    /// Its verdict alone at its own confidence (what its golden file stores).
    pub verdict_alone: Verdict,
    /// About how many runs (all together) would decide it at the observed rate, and which
    /// way; `None`: the rate sits at the threshold, or more than [`MAX_RUNS_TO_DECIDE`].
    pub runs_to_decide: Option<u64>,
    pub would_be: Option<Verdict>,
    /// The explanation in one sentence.
    pub reason: String,
}

/// The explanation of a fixed-run INCONCLUSIVE verdict; `levels` are the Holm levels of its
/// PASS and its FAIL p-value.
pub fn fixed(
    r: &ExpectationResult,
    o: &ClaimOutcome,
    levels: (f64, f64),
    family_alpha: f64,
    family_size: usize,
) -> Inconclusive {
    let threshold = o.claim.threshold();
    let rate = if o.n == 0 {
        0.0
    } else {
        o.k as f64 / o.n as f64
    };
    let good_side = match o.claim {
        Claim::RateBelow { .. } => rate < threshold,
        Claim::RateAtLeast { .. } => rate > threshold,
    };
    let target = if rate == threshold {
        None
    } else if good_side {
        Some(Decision::Pass)
    } else {
        Some(Decision::Fail)
    };
    // The side the observed rate points to: its p-value and the Holm level it had to beat.
    let (side_name, p, level) = if target == Some(Decision::Fail) {
        ("FAIL", o.p_fail, levels.1)
    } else {
        ("PASS", o.p_pass, levels.0)
    };
    let runs = target.and_then(|t| runs_to_reach(o.claim, rate, o.n.max(1), 1.0 - level, t));
    let side = if r.bound_side == super::result::BoundSide::Upper {
        "upper"
    } else {
        "lower"
    };
    let alone = if r.verdict_alone == Verdict::Inconclusive {
        "alone it is INCONCLUSIVE too".to_string()
    } else {
        format!(
            "alone, at {} confidence, it would be {}",
            r.confidence, r.verdict_alone
        )
    };
    let bound = if side_name == "FAIL" {
        r.opposite_bound
    } else {
        r.bound
    };
    let side = match (side, side_name) {
        ("upper", "FAIL") => "lower",
        ("lower", "FAIL") => "upper",
        (s, _) => s,
    };
    let mut reason = format!(
        "{side} bound {bound:.4} vs threshold {threshold}; its {side_name} p-value {p:.3e} had to beat the Holm level {level:.3e} (family alpha {family_alpha} over {family_size} expectations); {alone}"
    );
    reason.push_str(&match (runs, target) {
        (Some(n), Some(t)) => format!("; about {n} runs at the observed rate {rate:.3} would {t}"),
        (None, Some(_)) => format!(
            "; the observed rate {rate:.3} is too close to the threshold to decide within {MAX_RUNS_TO_DECIDE} runs"
        ),
        _ => format!("; the observed rate {rate:.3} equals the threshold: no run count decides it"),
    });
    Inconclusive {
        level,
        family_alpha,
        family_size,
        threshold,
        rate,
        verdict_alone: r.verdict_alone,
        runs_to_decide: runs,
        would_be: target.map(Verdict::from),
        reason,
    }
}

/// Smallest run count `N ≥ n` at which `round(rate · N)` events decide `claim` as `target`
/// at `confidence` (exponential then binary search; the decision is monotone in `N` at a
/// fixed rate up to rounding, so this is "about").
fn runs_to_reach(
    claim: Claim,
    rate: f64,
    n: u64,
    confidence: f64,
    target: Decision,
) -> Option<u64> {
    let hits = |runs: u64| {
        let k = ((rate * runs as f64).round() as u64).min(runs);
        decide(claim, k, runs, confidence).is_ok_and(|o| o.decision == target)
    };
    let mut hi = n;
    while !hits(hi) {
        if hi >= MAX_RUNS_TO_DECIDE {
            return None;
        }
        hi = (hi * 2).min(MAX_RUNS_TO_DECIDE);
    }
    let mut lo = (hi / 2).max(n.saturating_sub(1));
    if lo >= hi {
        return Some(hi);
    }
    // hits(hi); search the smallest in (lo, hi].
    while hi - lo > 1 {
        let mid = lo + (hi - lo) / 2;
        if hits(mid) {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Some(hi)
}

/// The explanation of a truncated SPRT.
pub fn sequential(
    r: &ExpectationResult,
    family_alpha: f64,
    family_size: usize,
) -> Option<Inconclusive> {
    let seq = r.sequential.as_ref()?;
    let level = (-seq.upper).exp();
    let bad_rate = if r.n == 0 {
        0.0
    } else {
        r.failing_runs.len() as f64 / r.n as f64
    };
    let runs = Sprt::new(settings(seq.p0, level, u32::MAX))
        .ok()
        .and_then(|t| wald_approximation(&t, bad_rate).ok())
        .map(|w| w.expected_runs)
        .filter(|e| e.is_finite() && *e > 0.0)
        .map(|e| e.ceil() as u64);
    let reason = format!(
        "the SPRT used all {} runs without reaching a boundary: log-likelihood ratio {:.2} between {:.2} (FAIL) and {:.2} (PASS, level {:.3e} = family alpha {family_alpha} / {family_size}); {}",
        r.n,
        seq.llr,
        seq.lower,
        seq.upper,
        level,
        match runs {
            Some(e) => format!(
                "at the observed bad-event rate {bad_rate:.3} it stops after about {e} runs on average (Wald)"
            ),
            None => "no estimate of the runs it needs".to_string(),
        }
    );
    Some(Inconclusive {
        level,
        family_alpha,
        family_size,
        threshold: seq.p0,
        rate: bad_rate,
        verdict_alone: r.verdict_alone,
        runs_to_decide: runs,
        would_be: None,
        reason,
    })
}
