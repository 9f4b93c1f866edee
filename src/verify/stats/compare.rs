//! Exact tests of whether a rate changed: McNemar on paired runs, Fisher on independent ones.
//!
//! `golden diff` compares a rate (collisions, goals reached) between the golden result and a new
//! one. When both were run on the same seeds, run `i` of each forms a pair and only the
//! *discordant* pairs carry information about a change: with `b` pairs that had the event only
//! before and `c` only after, under "no change" `c ~ Bin(b + c, 1/2)` given `b + c`, and the exact
//! McNemar p-value is
//!
//! ```text
//! p = min(1, 2 · P(Bin(b + c, 1/2) ≤ min(b, c))).
//! ```
//!
//! Runs on different seeds are independent samples; the table `[[k1, n1 - k1], [k2, n2 - k2]]`
//! is tested with Fisher's exact test: given the margins the count `k1` is hypergeometric, and the
//! two-sided p-value sums the probabilities of all tables no more likely than the observed one
//! (with a relative tolerance of `1e-7` for ties, as R's `fisher.test`).

use super::{StatsError, binomial, check_alpha, check_counts};
use statrs::function::factorial::ln_binomial;

/// Which exact test produced a [`Comparison`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChangeTest {
    /// Exact McNemar on paired runs (same seeds).
    McNemar,
    /// Fisher's exact test on independent runs.
    Fisher,
}

/// Whether a rate changed by more than Monte Carlo noise.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Comparison {
    /// The test used.
    pub test: ChangeTest,
    /// Rate before (golden), `k1 / n1`.
    pub before: f64,
    /// Rate after (new result), `k2 / n2`.
    pub after: f64,
    /// Two-sided exact p-value of "the rate did not change".
    pub p_value: f64,
    /// Level the change was judged at.
    pub alpha: f64,
    /// `p_value < alpha`: the change exceeds Monte Carlo noise.
    pub significant: bool,
}

/// Two-sided exact McNemar p-value from the discordant counts `b` (event before only) and `c`
/// (event after only). 1 when there are no discordant pairs.
pub fn mcnemar_exact(b: u64, c: u64) -> f64 {
    let n = b + c;
    if n == 0 {
        return 1.0;
    }
    (2.0 * binomial::cdf(b.min(c), n, 0.5)).min(1.0)
}

/// Two-sided Fisher exact p-value of the 2x2 table `[[a, b], [c, d]]`.
pub fn fisher_exact(table: [[u64; 2]; 2]) -> f64 {
    let [[a, b], [c, d]] = table;
    let row1 = a + b;
    let row2 = c + d;
    let col1 = a + c;
    let total = row1 + row2;
    if row1 == 0 || row2 == 0 || col1 == 0 || col1 == total {
        return 1.0;
    }
    let lo = col1.saturating_sub(row2);
    let hi = row1.min(col1);
    let ln_denominator = ln_binomial(total, col1);
    let ln_pmf = |x: u64| ln_binomial(row1, x) + ln_binomial(row2, col1 - x) - ln_denominator;
    let observed = ln_pmf(a);
    // Tables at most as likely as the observed one, up to a relative tolerance of 1e-7.
    let cutoff = observed + (1.0e-7_f64).ln_1p();
    let mut p = 0.0;
    for x in lo..=hi {
        let v = ln_pmf(x);
        if v <= cutoff {
            p += v.exp();
        }
    }
    p.min(1.0)
}

/// Compares paired outcomes (`before[i]` and `after[i]` from the same seed): exact McNemar.
pub fn paired_change(
    before: &[bool],
    after: &[bool],
    alpha: f64,
) -> Result<Comparison, StatsError> {
    let alpha = check_alpha(alpha)?;
    if before.len() != after.len() {
        return Err(StatsError::PairedLength {
            left: before.len(),
            right: after.len(),
        });
    }
    let only_before = before.iter().zip(after).filter(|&(&x, &y)| x && !y).count() as u64;
    let only_after = before.iter().zip(after).filter(|&(&x, &y)| !x && y).count() as u64;
    let rate = |v: &[bool]| {
        if v.is_empty() {
            0.0
        } else {
            v.iter().filter(|&&x| x).count() as f64 / v.len() as f64
        }
    };
    let p_value = mcnemar_exact(only_before, only_after);
    Ok(Comparison {
        test: ChangeTest::McNemar,
        before: rate(before),
        after: rate(after),
        p_value,
        alpha,
        significant: p_value < alpha,
    })
}

/// Compares `k1` events in `n1` runs with `k2` in `n2` on independent seeds: Fisher's exact test.
pub fn unpaired_change(
    k1: u64,
    n1: u64,
    k2: u64,
    n2: u64,
    alpha: f64,
) -> Result<Comparison, StatsError> {
    let alpha = check_alpha(alpha)?;
    check_counts(k1, n1)?;
    check_counts(k2, n2)?;
    let rate = |k: u64, n: u64| if n == 0 { 0.0 } else { k as f64 / n as f64 };
    let p_value = fisher_exact([[k1, n1 - k1], [k2, n2 - k2]]);
    Ok(Comparison {
        test: ChangeTest::Fisher,
        before: rate(k1, n1),
        after: rate(k2, n2),
        p_value,
        alpha,
        significant: p_value < alpha,
    })
}

/// The exact sign test of paired values, with effect sizes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SignTest {
    /// Pairs compared (both values present).
    pub pairs: u64,
    /// Pairs whose value rose / fell (ties carry no information and are dropped).
    pub increased: u64,
    pub decreased: u64,
    /// Median and mean of `after - before` over all pairs (0 without pairs).
    pub median_change: f64,
    pub mean_change: f64,
    /// Two-sided exact p-value of "a rise and a fall are equally likely": the McNemar formula
    /// on the rises and falls, `min(1, 2 P(Bin(r + f, 1/2) ≤ min(r, f)))`.
    pub p_value: f64,
}

/// The exact sign test on seed-paired values `(before, after)`.
pub fn sign_test(pairs: &[(f64, f64)]) -> SignTest {
    let increased = pairs.iter().filter(|(a, b)| b > a).count() as u64;
    let decreased = pairs.iter().filter(|(a, b)| b < a).count() as u64;
    let mut d: Vec<f64> = pairs.iter().map(|(a, b)| b - a).collect();
    d.sort_by(f64::total_cmp);
    let median_change = match d.len() {
        0 => 0.0,
        n if n % 2 == 1 => d[n / 2],
        n => 0.5 * (d[n / 2 - 1] + d[n / 2]),
    };
    let mean_change = if d.is_empty() {
        0.0
    } else {
        d.iter().sum::<f64>() / d.len() as f64
    };
    SignTest {
        pairs: pairs.len() as u64,
        increased,
        decreased,
        median_change,
        mean_change,
        p_value: mcnemar_exact(increased, decreased),
    }
}
