//! Forecast metrics: ADE/FDE, Gaussian negative log-likelihood, ellipse coverage and the
//! mean absolute calibration error (MACE).
//!
//! For a 2-D Gaussian `N(mu, Sigma)` the squared Mahalanobis distance
//! `d2 = (y - mu)^T Sigma^-1 (y - mu)` is chi-square with 2 degrees of freedom, so the
//! ellipse `d2 <= c` holds probability `1 - exp(-c / 2)`:
//! - 1-sigma ellipse (`c = 1`): 0.3935;
//! - 2-sigma ellipse (`c = 4`): 0.8647;
//! - 95 % ellipse (`c = -2 ln 0.05 = 5.9915`).
//!
//! MACE is the mean over the nominal levels 0.05, 0.10, ..., 0.95 of
//! `|empirical coverage - nominal|`.
//! A singular (e.g. zero) covariance is a point mass: the truth is inside every ellipse only
//! when it equals the mean (within 1e-9 m), and the NLL is undefined (reported as `None`).

use nalgebra::{Matrix2, Vector2};
use serde::Serialize;

/// Nominal probability of the 1-sigma ellipse in 2-D.
pub const NOMINAL_1SIGMA: f64 = 0.393_469_340_287_366_6;
/// Nominal probability of the 2-sigma ellipse in 2-D.
pub const NOMINAL_2SIGMA: f64 = 0.864_664_716_763_387_3;

/// Squared Mahalanobis radius of the 2-D ellipse holding probability `level`.
pub fn chi2_2_quantile(level: f64) -> f64 {
    -2.0 * (1.0 - level).ln()
}

/// The levels used by MACE.
pub fn mace_levels() -> Vec<f64> {
    (1..=19).map(|i| i as f64 * 0.05).collect()
}

/// `(y - mu)^T Sigma^-1 (y - mu)`, `None` for a singular or non-PD covariance.
pub fn mahalanobis2(y: &Vector2<f64>, mu: &Vector2<f64>, cov: &Matrix2<f64>) -> Option<f64> {
    let det = cov[(0, 0)] * cov[(1, 1)] - cov[(0, 1)] * cov[(1, 0)];
    if det.is_nan() || det <= 1e-300 || cov[(0, 0)].is_nan() || cov[(0, 0)] <= 0.0 {
        return None;
    }
    let d = y - mu;
    let inv = Matrix2::new(cov[(1, 1)], -cov[(0, 1)], -cov[(1, 0)], cov[(0, 0)]) / det;
    Some((d.transpose() * inv * d)[(0, 0)])
}

/// `-log N2(y; mu, Sigma)` in nats, `None` for a singular or non-PD covariance.
pub fn gaussian_nll(y: &Vector2<f64>, mu: &Vector2<f64>, cov: &Matrix2<f64>) -> Option<f64> {
    let det = cov[(0, 0)] * cov[(1, 1)] - cov[(0, 1)] * cov[(1, 0)];
    let m2 = mahalanobis2(y, mu, cov)?;
    Some(0.5 * m2 + 0.5 * det.ln() + (2.0 * std::f64::consts::PI).ln())
}

/// Per-split (or per-scene) evaluation figures, in the JSON shape.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalMetrics {
    /// Number of samples (pedestrian windows).
    pub n: usize,
    /// Average displacement error, metres.
    pub ade: f64,
    /// Final displacement error, metres.
    pub fde: f64,
    /// Mean `-log N2` over steps and samples, nats; `None` for singular covariances.
    pub nll: Option<f64>,
    pub coverage_1sigma: f64,
    pub coverage_2sigma: f64,
    pub coverage_95: f64,
    pub mace: f64,
}

/// Accumulates errors of forecasts against ground truth.
#[derive(Debug, Clone)]
pub struct MetricAccumulator {
    n: usize,
    steps: usize,
    sum_ade: f64,
    sum_fde: f64,
    sum_nll: f64,
    nll_defined: bool,
    count_points: usize,
    inside_1: usize,
    inside_2: usize,
    inside_95: usize,
    inside_levels: Vec<usize>,
    radii: Vec<f64>,
}

impl MetricAccumulator {
    pub fn new(steps: usize) -> Self {
        let levels = mace_levels();
        MetricAccumulator {
            n: 0,
            steps,
            sum_ade: 0.0,
            sum_fde: 0.0,
            sum_nll: 0.0,
            nll_defined: true,
            count_points: 0,
            inside_1: 0,
            inside_2: 0,
            inside_95: 0,
            inside_levels: vec![0; levels.len()],
            radii: levels.iter().map(|&l| chi2_2_quantile(l)).collect(),
        }
    }

    /// Add one sample: `steps` means, covariances and truths.
    pub fn add(&mut self, mean: &[Vector2<f64>], cov: &[Matrix2<f64>], truth: &[Vector2<f64>]) {
        debug_assert_eq!(mean.len(), self.steps);
        let mut ade = 0.0;
        for k in 0..self.steps {
            let err = (mean[k] - truth[k]).norm();
            ade += err;
            if k + 1 == self.steps {
                self.sum_fde += err;
            }
            let m2 = mahalanobis2(&truth[k], &mean[k], &cov[k]);
            match gaussian_nll(&truth[k], &mean[k], &cov[k]) {
                Some(v) => self.sum_nll += v,
                None => self.nll_defined = false,
            }
            // point mass: inside iff exactly on the mean
            let d2 = m2.unwrap_or(if err <= 1e-9 { 0.0 } else { f64::INFINITY });
            self.count_points += 1;
            self.inside_1 += usize::from(d2 <= 1.0);
            self.inside_2 += usize::from(d2 <= 4.0);
            self.inside_95 += usize::from(d2 <= chi2_2_quantile(0.95));
            for (c, r) in self.inside_levels.iter_mut().zip(&self.radii) {
                *c += usize::from(d2 <= *r);
            }
        }
        self.sum_ade += ade / self.steps as f64;
        self.n += 1;
    }

    pub fn finish(&self) -> EvalMetrics {
        let n = self.n.max(1) as f64;
        let pts = self.count_points.max(1) as f64;
        let levels = mace_levels();
        let mace = levels
            .iter()
            .zip(&self.inside_levels)
            .map(|(l, &c)| (c as f64 / pts - l).abs())
            .sum::<f64>()
            / levels.len() as f64;
        EvalMetrics {
            n: self.n,
            ade: self.sum_ade / n,
            fde: self.sum_fde / n,
            nll: if self.nll_defined && self.count_points > 0 {
                Some(self.sum_nll / pts)
            } else {
                None
            },
            coverage_1sigma: self.inside_1 as f64 / pts,
            coverage_2sigma: self.inside_2 as f64 / pts,
            coverage_95: self.inside_95 as f64 / pts,
            mace,
        }
    }
}

/// The mean of per-scene metrics (the literature's "average": each scene weighs the same).
/// `n` is the total sample count; `nll` is `None` when any scene's is.
pub fn average(per_scene: &[EvalMetrics]) -> EvalMetrics {
    let m = per_scene.len().max(1) as f64;
    let mean = |f: &dyn Fn(&EvalMetrics) -> f64| per_scene.iter().map(f).sum::<f64>() / m;
    let nll = if per_scene.iter().all(|e| e.nll.is_some()) && !per_scene.is_empty() {
        Some(mean(&|e| e.nll.unwrap_or(0.0)))
    } else {
        None
    };
    EvalMetrics {
        n: per_scene.iter().map(|e| e.n).sum(),
        ade: mean(&|e| e.ade),
        fde: mean(&|e| e.fde),
        nll,
        coverage_1sigma: mean(&|e| e.coverage_1sigma),
        coverage_2sigma: mean(&|e| e.coverage_2sigma),
        coverage_95: mean(&|e| e.coverage_95),
        mace: mean(&|e| e.mace),
    }
}
