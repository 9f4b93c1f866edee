//! Holm-Bonferroni step-down correction over a family of hypotheses.
//!
//! With `m` p-values sorted increasingly, `p_(1) ≤ … ≤ p_(m)`, Holm's adjusted p-values are
//!
//! ```text
//! p̃_(i) = max_{j ≤ i} min(1, (m - j + 1) · p_(j)),
//! ```
//!
//! and `H_(i)` is rejected iff `p̃_(i) < α`, i.e. iff `p_(j) < α / (m - j + 1)` for every
//! `j ≤ i`: the procedure stops at the first p-value above its threshold. This controls the
//! family-wise error rate at `α` under any dependence between the tests (Holm 1979) and rejects
//! everything Bonferroni rejects, and more. Ties are broken by input order (stable sort); the
//! comparison is strict (`< α`), matching the verdict rule of [`super::decide`].

use super::{StatsError, check_alpha};

/// Holm's adjusted p-values and rejections, in the input order.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HolmResult {
    /// Family-wise level used.
    pub alpha: f64,
    /// Adjusted p-values `p̃_i`, in input order.
    pub adjusted: Vec<f64>,
    /// `p̃_i < alpha`, in input order.
    pub rejected: Vec<bool>,
}

/// Applies Holm's procedure at family-wise level `alpha` to `p_values` (each in `[0, 1]`).
pub fn holm(p_values: &[f64], alpha: f64) -> Result<HolmResult, StatsError> {
    let alpha = check_alpha(alpha)?;
    if let Some(&bad) = p_values.iter().find(|p| !(0.0..=1.0).contains(*p)) {
        return Err(StatsError::PValue(bad));
    }
    let m = p_values.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| p_values[a].total_cmp(&p_values[b]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0_f64;
    for (rank, &i) in order.iter().enumerate() {
        let scaled = ((m - rank) as f64 * p_values[i]).min(1.0);
        running = running.max(scaled);
        adjusted[i] = running;
    }
    let rejected = adjusted.iter().map(|&p| p < alpha).collect();
    Ok(HolmResult {
        alpha,
        adjusted,
        rejected,
    })
}
