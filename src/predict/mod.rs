//! Forecasting: every predictor turns observed pedestrian histories into a
//! [`Forecast`] (mean and covariance per pedestrian and future step).
//! The planner depends on nothing else from this module.

use std::path::Path;
use std::sync::Arc;

use nalgebra::{Matrix2, Vector2};

pub mod baseline;
pub mod ensemble;
pub mod eval;
pub mod metrics;

pub use baseline::{BaselineParams, BaselinesFile, ConstantVelocity, Kalman, Oracle};
pub use ensemble::{Ensemble, combine};
pub use metrics::{EvalMetrics, gaussian_nll, mahalanobis2};

/// The observed history of one pedestrian, oldest first, one position every `dt_s`;
/// the last entry is the current observation. Positions are metres, world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    pub id: u64,
    pub positions: Vec<Vector2<f64>>,
    /// Ground-truth future positions, only used by the oracle predictor.
    pub future: Option<Vec<Vector2<f64>>>,
}

/// Means `(P, K, 2)` and covariances `(P, K, 2, 2)` in metres, flattened
/// pedestrian-major: entry `p * steps + k` is pedestrian `p`, step `k + 1`.
#[derive(Debug, Clone, PartialEq)]
pub struct Forecast {
    pub dt_s: f64,
    pub steps: usize,
    pub ids: Vec<u64>,
    pub mean: Vec<Vector2<f64>>,
    pub cov: Vec<Matrix2<f64>>,
    /// Aleatoric part of `cov`, where the predictor has one.
    pub aleatoric: Option<Vec<Matrix2<f64>>>,
    /// Epistemic part of `cov`, where the predictor has one.
    pub epistemic: Option<Vec<Matrix2<f64>>>,
}

impl Forecast {
    /// A forecast without an aleatoric / epistemic split (every predictor but the ensemble).
    pub fn new(
        dt_s: f64,
        steps: usize,
        ids: Vec<u64>,
        mean: Vec<Vector2<f64>>,
        cov: Vec<Matrix2<f64>>,
    ) -> Self {
        Forecast {
            dt_s,
            steps,
            ids,
            mean,
            cov,
            aleatoric: None,
            epistemic: None,
        }
    }
    pub fn num_pedestrians(&self) -> usize {
        self.ids.len()
    }
    pub fn mean_at(&self, p: usize, k: usize) -> Vector2<f64> {
        self.mean[p * self.steps + k]
    }
    pub fn cov_at(&self, p: usize, k: usize) -> Matrix2<f64> {
        self.cov[p * self.steps + k]
    }
    /// Mean-only forecast (the study's deterministic setting): all covariances zero.
    pub fn deterministic(mut self) -> Self {
        for c in &mut self.cov {
            *c = Matrix2::zeros();
        }
        self.aleatoric = None;
        self.epistemic = None;
        self
    }
}

/// Why a predictor could not produce a forecast (bad input, not a numerical outcome).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PredictError {
    #[error("pedestrian {id}: no observed position")]
    EmptyHistory { id: u64 },
    #[error("pedestrian {id}: non-finite observed position")]
    NonFinite { id: u64 },
    #[error("oracle predictor needs the ground-truth future of pedestrian {id}")]
    NoFuture { id: u64 },
    #[error("{0}")]
    Other(String),
}

/// A forecaster. Stateless across calls: everything it needs is in the observations
/// (a Kalman filter re-runs over the history), so one instance can serve many threads.
pub trait Predictor: Send + Sync {
    /// Short name used in reports (`cv`, `kalman`, `ensemble`, `oracle`).
    fn name(&self) -> &str;
    /// Forecast `steps` future positions spaced `dt_s` apart for every observation,
    /// in the order given.
    fn predict(
        &self,
        observations: &[Observation],
        steps: usize,
        dt_s: f64,
    ) -> Result<Forecast, PredictError>;
}

/// Wraps a predictor and zeroes its covariances (the study's deterministic setting).
pub struct MeanOnly(pub Arc<dyn Predictor>);

impl Predictor for MeanOnly {
    fn name(&self) -> &str {
        self.0.name()
    }
    fn predict(
        &self,
        observations: &[Observation],
        steps: usize,
        dt_s: f64,
    ) -> Result<Forecast, PredictError> {
        Ok(self.0.predict(observations, steps, dt_s)?.deterministic())
    }
}

/// The predictor a scenario asks for.
///
/// `cv`, `kalman` and `oracle` need no files: they use the shipped parameters fitted on
/// `ethucy/raw/train` (split `all` of `models/baselines.json`). `ensemble` loads
/// `spec.kind.model` relative to `base_dir`; `calibrated` applies the model's conformal
/// scaling (baselines have none, so the flag does not change them); `stochastic: false`
/// zeroes every covariance.
pub fn from_spec(
    spec: &crate::scenario::PredictorSpec,
    base_dir: &Path,
) -> Result<Arc<dyn Predictor>, PredictError> {
    use crate::scenario::PredictorKind;
    let inner: Arc<dyn Predictor> = match &spec.kind {
        PredictorKind::ConstantVelocity => {
            let b = BaselinesFile::shipped()?;
            Arc::new(ConstantVelocity::new(b.get("all")?)?)
        }
        PredictorKind::Kalman {
            measurement_noise_m,
        } => {
            let b = BaselinesFile::shipped()?;
            let mut params = b.get("all")?.kalman;
            if let Some(sigma) = measurement_noise_m {
                params.meas_var_m2 += sigma * sigma;
            }
            Arc::new(Kalman::new_with(params)?)
        }
        PredictorKind::Oracle => Arc::new(Oracle),
        PredictorKind::Ensemble {
            model,
            model_digest,
        } => {
            let dir = base_dir.join(model);
            let ens = ensemble::Ensemble::load(&dir, spec.calibrated)?;
            let now = ens.meta.digest();
            if let Some(d) = model_digest.as_ref().filter(|d| **d != now) {
                return Err(PredictError::Other(format!(
                    "ensemble model {}: changed since the scenario was compiled (digest {now}, \
                     the plan has {d}); check the scenario again",
                    dir.display()
                )));
            }
            Arc::new(ens)
        }
    };
    Ok(if spec.stochastic {
        inner
    } else {
        Arc::new(MeanOnly(inner))
    })
}
