//! Exact statistics for verdicts (issue 5).
//!
//! Everything a `check` needs to turn counted Monte Carlo outcomes into verdicts with a
//! statistical guarantee, and everything `golden diff` needs to tell a real rate change from
//! Monte Carlo noise:
//!
//! - [`binomial`]: the regularized incomplete beta function and exact binomial tails, robust for
//!   `n` up to and beyond 10^6 (no NaN, accurate small tails);
//! - [`clopper_pearson`]: exact Clopper-Pearson intervals and one-sided bounds (closed forms at
//!   `k = 0` and `k = n`), and the minimum number of runs a claim needs to be able to pass;
//! - [`decide`]: claims (`p < δ`, `p ≥ p0`, quantile claims), the [`Decision`] rule, p-values,
//!   and the order-statistic bound reported as the margin of a quantile claim;
//! - [`holm`]: Holm-Bonferroni over a family of expectations;
//! - [`bh`]: Benjamini-Hochberg over the tests of one `golden diff`;
//! - [`sprt`]: Wald's sequential probability ratio test for a Bernoulli rate, with exact and
//!   approximate (Wald) operating characteristic and expected sample size;
//! - [`compare`]: exact McNemar (paired seeds) and Fisher (2x2) tests for `golden diff`;
//! - [`rounding`]: rounding in the safe direction for golden files.
//!
//! ```
//! use crowdspec::verify::stats::{Claim, Decision, decide, min_runs_zero_failures};
//!
//! // 59 runs without a collision show `p < 5 %` at 95 %; 58 cannot.
//! assert_eq!(min_runs_zero_failures(0.05, 0.95)?, 59);
//! let outcome = decide(Claim::RateBelow { delta: 0.05 }, 0, 59, 0.95)?;
//! assert_eq!(outcome.decision, Decision::Pass);
//! assert!(outcome.bound < 0.05 && outcome.p_pass < 0.05);
//! # Ok::<(), crowdspec::verify::stats::StatsError>(())
//! ```
//!
//! Conventions. `k` counts *events* out of `n` Bernoulli runs; for a collision claim an event is
//! a collision, for a goal claim it is a reached goal. A *confidence* `c` lies strictly in
//! (0, 1) and `α = 1 - c`. All functions are pure and deterministic; inputs that could come from
//! a user (a confidence, a threshold) are validated and give a [`StatsError`], never a panic.

pub mod bh;
pub mod binomial;
pub mod clopper_pearson;
pub mod compare;
pub mod decide;
pub mod holm;
pub mod rounding;
pub mod sprt;

pub use bh::benjamini_hochberg;
pub use clopper_pearson::{
    Interval, lower_bound, min_runs_all_success, min_runs_zero_failures, two_sided, upper_bound,
};
pub use compare::{
    ChangeTest, Comparison, SignTest, fisher_exact, mcnemar_exact, paired_change, sign_test,
    unpaired_change,
};
pub use decide::{
    Claim, ClaimOutcome, Decision, FamilyDecision, QuantileBound, QuantileOutcome, QuantileSide,
    decide, decide_family, decide_quantile, quantile_lower_bound, quantile_upper_bound,
};
pub use holm::{HolmResult, holm};
pub use rounding::{format_down, format_up, round_down, round_up};
pub use sprt::{
    Boundaries, Sprt, SprtCharacteristics, SprtSettings, SprtState, WaldApproximation,
    exact_characteristics, wald_approximation,
};

/// Bad input to a statistics function: a value that came from a scenario or a command line.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StatsError {
    /// A confidence must lie strictly between 0 and 1.
    #[error("confidence {0} is not strictly between 0 and 1")]
    Confidence(f64),
    /// A significance level (alpha) must lie strictly between 0 and 1.
    #[error("significance level {0} is not strictly between 0 and 1")]
    Alpha(f64),
    /// A probability threshold must lie strictly between 0 and 1 (a claim `p < 0` or `p ≥ 1`
    /// can never pass, a claim `p < 1` or `p ≥ 0` needs no test).
    #[error("probability threshold {name} = {value} is not strictly between 0 and 1")]
    Threshold {
        /// Which threshold (`delta`, `p0`, `q`, ...).
        name: &'static str,
        /// The rejected value.
        value: f64,
    },
    /// More events than runs.
    #[error("{k} events out of {n} runs")]
    CountExceedsRuns {
        /// Events counted.
        k: u64,
        /// Runs.
        n: u64,
    },
    /// A sample value is NaN (a quantile claim needs ordered values).
    #[error("sample value {index} is NaN")]
    NanSample {
        /// Index of the first NaN in the sample as given.
        index: usize,
    },
    /// A p-value outside `[0, 1]` (or NaN) given to a multiple-testing correction.
    #[error("p-value {0} is not in [0, 1]")]
    PValue(f64),
    /// A claim so tight that no practical number of runs can pass it.
    #[error("threshold {threshold} needs more than 2^53 runs to pass")]
    TooManyRuns {
        /// The claim's threshold.
        threshold: f64,
    },
    /// A rate outside `[0, 1]` given to the SPRT's characteristics.
    #[error("rate {0} is not in [0, 1]")]
    Rate(f64),
    /// Invalid SPRT settings.
    #[error("invalid SPRT settings: {0}")]
    Sprt(&'static str),
    /// Two paired samples of different lengths.
    #[error("paired samples differ in length: {left} and {right}")]
    PairedLength {
        /// Length of the first sample.
        left: usize,
        /// Length of the second sample.
        right: usize,
    },
}

/// Validates a confidence and returns `α = 1 - c`.
pub(crate) fn alpha_of(confidence: f64) -> Result<f64, StatsError> {
    if confidence > 0.0 && confidence < 1.0 {
        Ok(1.0 - confidence)
    } else {
        Err(StatsError::Confidence(confidence))
    }
}

/// Validates a significance level.
pub(crate) fn check_alpha(alpha: f64) -> Result<f64, StatsError> {
    if alpha > 0.0 && alpha < 1.0 {
        Ok(alpha)
    } else {
        Err(StatsError::Alpha(alpha))
    }
}

/// Validates a probability threshold strictly inside (0, 1).
pub(crate) fn check_threshold(name: &'static str, value: f64) -> Result<f64, StatsError> {
    if value > 0.0 && value < 1.0 {
        Ok(value)
    } else {
        Err(StatsError::Threshold { name, value })
    }
}

/// Validates `k ≤ n`.
pub(crate) fn check_counts(k: u64, n: u64) -> Result<(), StatsError> {
    if k <= n {
        Ok(())
    } else {
        Err(StatsError::CountExceedsRuns { k, n })
    }
}
