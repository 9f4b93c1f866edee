//! Benjamini-Hochberg step-up procedure: controls the false discovery rate (the expected share
//! of false findings among the changes flagged) at `α` for independent or positively dependent
//! tests. `golden diff` uses it over every rate and metric test of one diff: a reviewer wants
//! the list of changes worth a look, most of which should be real.
//!
//! With `m` p-values sorted increasingly, the adjusted p-values are
//! `p̃_(i) = min_{j ≥ i} min(1, m · p_(j) / j)`, and `H_(i)` is rejected iff `p̃_(i) < α`.

use super::holm::HolmResult;
use super::{StatsError, check_alpha};

/// Benjamini-Hochberg adjusted p-values and rejections at `alpha`, in the input order.
pub fn benjamini_hochberg(p_values: &[f64], alpha: f64) -> Result<HolmResult, StatsError> {
    let alpha = check_alpha(alpha)?;
    if let Some(&bad) = p_values.iter().find(|p| !(0.0..=1.0).contains(*p)) {
        return Err(StatsError::PValue(bad));
    }
    let m = p_values.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p_values[a].total_cmp(&p_values[b]));
    let mut adjusted = vec![0.0; m];
    let mut running = 1.0_f64;
    for (rank, &i) in order.iter().enumerate().rev() {
        let scaled = (m as f64 * p_values[i] / (rank + 1) as f64).min(1.0);
        running = running.min(scaled);
        adjusted[i] = running;
    }
    let rejected = adjusted.iter().map(|&p| p < alpha).collect();
    Ok(HolmResult {
        alpha,
        adjusted,
        rejected,
    })
}
