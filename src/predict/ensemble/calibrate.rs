//! Split-conformal calibration of the ensemble's covariance, one scale per step.
//!
//! On calibration samples not used for gradient steps (the split's `val` part), the score of
//! step `k` is the squared Mahalanobis distance `d2` of the truth under the combined
//! `Sigma*_k`. With `n` scores, the conformal quantile is the `ceil((n + 1) level)`-th smallest;
//! dividing it by the chi-square(2) quantile of `level` gives `step_scale[k]`, and
//! `step_scale[k] * Sigma*_k` then covers the truth with probability at least `level` for
//! exchangeable data.

use super::{Calibration, Ensemble};
use crate::data::PRED_LEN;
use crate::predict::PredictError;
use crate::predict::eval::{Sample, for_each_window};
use crate::predict::metrics::{chi2_2_quantile, mahalanobis2};

/// The conformal quantile of `scores` at `level` (`+inf` when there are too few scores).
pub fn conformal_quantile(scores: &mut [f64], level: f64) -> f64 {
    scores.sort_by(f64::total_cmp);
    let n = scores.len();
    let rank = ((n as f64 + 1.0) * level).ceil() as usize;
    if rank == 0 || rank > n {
        return f64::INFINITY;
    }
    scores[rank - 1]
}

/// Fit the per-step scales on `samples` with the uncalibrated ensemble.
pub fn calibrate(
    ensemble: &Ensemble,
    samples: &[Sample],
    level: f64,
    source: &str,
) -> Result<Calibration, PredictError> {
    if !(level > 0.0 && level < 1.0) {
        return Err(PredictError::Other(format!(
            "calibration level must be in (0, 1), got {level}"
        )));
    }
    let raw = Ensemble {
        calibrated: false,
        ..ensemble.clone()
    };
    let mut scores: Vec<Vec<f64>> = (0..PRED_LEN)
        .map(|_| Vec::with_capacity(samples.len()))
        .collect();
    for_each_window(&raw, samples, |chunk, f| {
        for (p, s) in chunk.iter().enumerate() {
            for (k, sc) in scores.iter_mut().enumerate() {
                let d2 = mahalanobis2(&s.fut[k], &f.mean_at(p, k), &f.cov_at(p, k))
                    .unwrap_or(f64::INFINITY);
                sc.push(d2);
            }
        }
    })?;
    let target = chi2_2_quantile(level);
    let mut step_scale = Vec::with_capacity(PRED_LEN);
    for sc in &mut scores {
        let q = conformal_quantile(sc, level);
        if !q.is_finite() {
            return Err(PredictError::Other(
                "calibration: too few samples or singular covariances".into(),
            ));
        }
        step_scale.push((q / target).max(1e-6));
    }
    Ok(Calibration {
        level,
        n_samples: samples.len(),
        source: source.to_string(),
        step_scale,
    })
}
