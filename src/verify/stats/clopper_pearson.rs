//! Exact Clopper-Pearson bounds for a binomial proportion, and minimum numbers of runs.
//!
//! With `k` events in `n` runs and `α = 1 - c`:
//!
//! - the one-sided **upper** bound `U` at confidence `c` solves `P(X ≤ k | n, U) = α`, i.e.
//!   `U = B⁻¹(c; k + 1, n - k)` (beta quantile); `U = 1` at `k = n` and, in closed form,
//!   `U = 1 - α^(1/n)` at `k = 0`;
//! - the one-sided **lower** bound `L` solves `P(X ≥ k | n, L) = α`, i.e. `L = B⁻¹(α; k, n-k+1)`;
//!   `L = 0` at `k = 0` and `L = α^(1/n)` at `k = n`;
//! - the **two-sided** interval at confidence `c` is `[L, U]` with `α/2` on each side
//!   (so `k = 0` gives `[0, 1 - (α/2)^(1/n)]`).
//!
//! `P(p ≤ U) ≥ c` for every true `p` (exact, conservative coverage). The beta quantile is found by
//! bisection on the exact binomial tail of [`super::binomial`] down to adjacent floats, and the end
//! of the final bracket on the safe side is returned (`U` from above, `L` from below), so a bound
//! is never optimistic by rounding. Bounds are monotone: `U` grows with `k` and shrinks with `n`.
//! With no runs (`n = 0`) the interval is `[0, 1]`.

use super::{StatsError, alpha_of, binomial, check_counts, check_threshold};

/// A two-sided interval for a probability, `lower ≤ upper`, both in `[0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Interval {
    /// Lower end.
    pub lower: f64,
    /// Upper end.
    pub upper: f64,
}

/// One-sided upper Clopper-Pearson bound at `confidence` for `k` events in `n` runs.
pub fn upper_bound(k: u64, n: u64, confidence: f64) -> Result<f64, StatsError> {
    check_counts(k, n)?;
    Ok(upper_at_alpha(k, n, alpha_of(confidence)?))
}

/// One-sided lower Clopper-Pearson bound at `confidence` for `k` events in `n` runs.
pub fn lower_bound(k: u64, n: u64, confidence: f64) -> Result<f64, StatsError> {
    check_counts(k, n)?;
    Ok(lower_at_alpha(k, n, alpha_of(confidence)?))
}

/// Two-sided Clopper-Pearson interval at `confidence` (`α/2` in each tail).
pub fn two_sided(k: u64, n: u64, confidence: f64) -> Result<Interval, StatsError> {
    check_counts(k, n)?;
    let half = 0.5 * alpha_of(confidence)?;
    Ok(Interval {
        lower: lower_at_alpha(k, n, half),
        upper: upper_at_alpha(k, n, half),
    })
}

/// `U` with `P(X ≤ k | U) = alpha`; inputs already validated (`k ≤ n`, `0 < alpha < 1`).
pub(crate) fn upper_at_alpha(k: u64, n: u64, alpha: f64) -> f64 {
    if k >= n {
        return 1.0;
    }
    if k == 0 {
        // (1 - U)^n = α  ⇒  U = 1 - α^(1/n), via expm1 for small n·U.
        return -(alpha.ln() / n as f64).exp_m1();
    }
    binomial::bisect(|p| binomial::cdf(k, n, p), alpha, false).1
}

/// `L` with `P(X ≥ k | L) = alpha`; inputs already validated.
pub(crate) fn lower_at_alpha(k: u64, n: u64, alpha: f64) -> f64 {
    if k == 0 || n == 0 {
        return 0.0;
    }
    if k == n {
        // L^n = α  ⇒  L = α^(1/n).
        return (alpha.ln() / n as f64).exp();
    }
    binomial::bisect(|p| binomial::sf(k, n, p), alpha, true).0
}

/// Largest run count accepted by the minimum-run searches (beyond this a claim is impractical).
pub const MAX_RUNS: u64 = 1 << 53;

/// Smallest `n` for which zero events in `n` runs pass the claim `p < delta` at `confidence`,
/// i.e. the smallest `n` with `U(0, n) = 1 - α^(1/n) < δ`, equivalently `(1 - δ)^n < α`,
/// `n > ln α / ln(1 - δ)`. 59 runs for `δ = 0.05` at 95 %, 299 for `δ = 0.01`.
///
/// A plan with fewer runs can never pass, whatever happens. When `m` expectations are corrected
/// together with Holm, the first one is tested at `α/m`: pass `1 - α/m` as the confidence to get
/// the runs that let every expectation of the family pass.
pub fn min_runs_zero_failures(delta: f64, confidence: f64) -> Result<u64, StatsError> {
    let delta = check_threshold("delta", delta)?;
    let alpha = alpha_of(confidence)?;
    let passes = |n: u64| upper_at_alpha(0, n, alpha) < delta;
    search_min_runs(alpha.ln() / (-delta).ln_1p(), passes, delta)
}

/// Smallest `n` for which `n` events in `n` runs pass the claim `p ≥ p0` (strictly: `L > p0`) at
/// `confidence`: `L(n, n) = α^(1/n) > p0`, i.e. `n > ln α / ln p0`. Symmetric to
/// [`min_runs_zero_failures`] with `p0 = 1 - δ` (59 runs for `p0 = 0.95` at 95 %).
pub fn min_runs_all_success(p0: f64, confidence: f64) -> Result<u64, StatsError> {
    let p0 = check_threshold("p0", p0)?;
    let alpha = alpha_of(confidence)?;
    let passes = |n: u64| lower_at_alpha(n, n, alpha) > p0;
    search_min_runs(alpha.ln() / p0.ln(), passes, p0)
}

/// Starts at the closed-form estimate `floor(ratio) + 1` and steps to the exact smallest `n`
/// for which `passes` holds (the floating-point bound decides, so the answer agrees with the
/// decision functions to the last run).
fn search_min_runs(
    ratio: f64,
    passes: impl Fn(u64) -> bool,
    threshold: f64,
) -> Result<u64, StatsError> {
    if !ratio.is_finite() || ratio >= MAX_RUNS as f64 {
        return Err(StatsError::TooManyRuns { threshold });
    }
    let mut n = (ratio.max(0.0).floor() as u64 + 1).max(1);
    while n > 1 && passes(n - 1) {
        n -= 1;
    }
    while !passes(n) {
        n += 1;
    }
    Ok(n)
}
