//! Shrinking the network's correction toward its constant-velocity prior,
//! `mean = cv + alpha (network - cv)` per member and step, by an `alpha` chosen on *transfer
//! folds*: for each training scene, a model trained without it forecasts that scene, as the
//! shipped model forecasts its unseen test scene. On the validation windows of the training
//! scenes the network beats the prior by 3-4 %, on an unseen scene often not (the transfer
//! gap); the folds measure that gap without any test data, and the blend of two forecasts whose
//! errors are partly independent can beat both (James-Stein's idea, with the shrinkage
//! estimated by cross-validation over scenes).
//!
//! The criterion is the mean over folds of `ADE(alpha) / ADE(prior)`: each scene counts once
//! whatever its size, as in the four-scene average the literature reports.
//!
//! The covariance follows on the same folds ([`CovBlend`]): each member's covariance becomes
//! `(1 - beta) Sigma_net + beta Sigma_cv`, with `Sigma_cv` the constant-velocity Gaussian's
//! fitted per-step covariance, and `beta` minimises the mean over folds of the NLL gap to the
//! constant-velocity Gaussian at the chosen `alpha`. A mean moved toward the prior makes errors
//! the prior's covariance describes; the network's own covariance was trained for its own
//! mean, so shrinking the mean alone can raise the NLL on an unseen scene. With `alpha = 0` and
//! `beta = 1` a one-member model *is* the constant-velocity Gaussian.

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};

use super::Ensemble;
use crate::data::{ETHUCY_DT_S, OBS_LEN, PRED_LEN};
use crate::predict::PredictError;
use crate::predict::baseline::{CvParams, backward_velocity};
use crate::predict::eval::{Sample, for_each_window};
use crate::predict::metrics::gaussian_nll;

/// Step of the `alpha` grid `0, ALPHA_STEP, ..., 1`.
pub const ALPHA_STEP: f64 = 0.05;

/// Step of the covariance blend's `beta` grid `0, BETA_STEP, ..., 1`.
pub const BETA_STEP: f64 = 0.05;

/// The shrinkage a model applies (`ModelMeta::shrink`) and the evidence that chose it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Shrink {
    /// `mean = cv + alpha (network - cv)`; 1 is the network itself, 0 the prior.
    pub alpha: f64,
    /// What `alpha` minimises.
    pub criterion: String,
    /// The criterion at every `alpha` of the grid.
    pub curve: Vec<ShrinkPoint>,
    pub folds: Vec<ShrinkFold>,
    /// The command that chose it.
    pub command: String,
    /// The covariance blend toward the constant-velocity Gaussian chosen at `alpha`; `None`:
    /// the members' covariances as they are (models shrunk before the blend existed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cov: Option<CovBlend>,
}

/// Each member's covariance at step `k` becomes `(1 - beta) Sigma_net + beta cv_step_cov[k]`
/// (world frame, after the mean's shrinkage), and the evidence that chose `beta`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CovBlend {
    pub beta: f64,
    /// The constant-velocity Gaussian's covariance per step, `[xx, xy, yy]` m^2: the one
    /// `predict eval --predictor cv` uses for this model's split, copied so the model does not
    /// change when the baselines are refitted.
    pub cv_step_cov: Vec<[f64; 3]>,
    /// Where `cv_step_cov` was fitted.
    pub cv_fitted_on: String,
    /// What `beta` minimises.
    pub criterion: String,
    pub curve: Vec<BlendPoint>,
    pub folds: Vec<BlendFold>,
}

/// The blend's criterion at one `beta`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BlendPoint {
    pub beta: f64,
    /// Mean over folds of `NLL(alpha, beta) - NLL(constant-velocity Gaussian)`, nats.
    pub nll_gap: f64,
}

/// One fold's NLL (nats, mean over samples and steps) for the covariance blend; the fold's
/// constant-velocity Gaussian is fitted on the fold model's own training part.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BlendFold {
    pub scene: String,
    pub cv_nll: f64,
    /// At the chosen `alpha` with the network's covariance (`beta = 0`).
    pub net_nll: f64,
    /// At the chosen `alpha` and `beta`.
    pub nll: f64,
}

/// The criterion at one `alpha`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShrinkPoint {
    pub alpha: f64,
    /// Mean over folds of `ADE(alpha) / ADE(prior)`.
    pub ade_ratio: f64,
    /// Mean over folds of `FDE(alpha) / FDE(prior)` (reported, not optimised).
    pub fde_ratio: f64,
}

/// One transfer fold: a model trained without `scene`, evaluated on `scene`'s training and
/// validation windows of the split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShrinkFold {
    pub scene: String,
    /// The fold model's directory and training command.
    pub model: String,
    pub command: String,
    pub samples: usize,
    pub prior_ade: f64,
    pub prior_fde: f64,
    /// The fold model itself (`alpha = 1`).
    pub net_ade: f64,
    pub net_fde: f64,
    /// At the chosen `alpha`.
    pub ade: f64,
    pub fde: f64,
}

/// The prior's and the network's mean forecasts of one fold's samples, with the truth.
#[derive(Debug, Clone)]
pub struct FoldForecasts {
    prior: Vec<[Vector2<f64>; PRED_LEN]>,
    net: Vec<[Vector2<f64>; PRED_LEN]>,
    net_cov: Vec<[Matrix2<f64>; PRED_LEN]>,
    truth: Vec<[Vector2<f64>; PRED_LEN]>,
    /// The constant-velocity Gaussian fitted on the fold model's training part.
    cv_cov: [Matrix2<f64>; PRED_LEN],
}

/// `[xx, xy, yy]` per step as matrices (`PRED_LEN` entries; missing steps are zero).
pub fn step_cov_matrices(step_cov: &[[f64; 3]]) -> [Matrix2<f64>; PRED_LEN] {
    std::array::from_fn(|k| {
        step_cov
            .get(k)
            .map_or(Matrix2::zeros(), |c| Matrix2::new(c[0], c[1], c[1], c[2]))
    })
}

impl FoldForecasts {
    /// `ens` (unshrunk, uncalibrated) and the constant-velocity prior on `samples`, one call per
    /// window; `cv` is the constant-velocity Gaussian fitted on `ens`'s training part.
    pub fn new(ens: &Ensemble, samples: &[Sample], cv: &CvParams) -> Result<Self, PredictError> {
        let mut out = FoldForecasts {
            prior: Vec::with_capacity(samples.len()),
            net: Vec::with_capacity(samples.len()),
            net_cov: Vec::with_capacity(samples.len()),
            truth: Vec::with_capacity(samples.len()),
            cv_cov: step_cov_matrices(&cv.step_cov),
        };
        for_each_window(ens, samples, |chunk, f| {
            for (p, s) in chunk.iter().enumerate() {
                out.net
                    .push(std::array::from_fn(|k| f.mean[p * PRED_LEN + k]));
                out.net_cov
                    .push(std::array::from_fn(|k| f.cov[p * PRED_LEN + k]));
                out.prior.push(cv_prior(&s.obs));
                out.truth.push(s.fut);
            }
        })?;
        Ok(out)
    }

    /// From per-sample prior and network means, the network's covariances, the truth (equal
    /// lengths) and the fold's constant-velocity covariance (for tests and forecasts made
    /// elsewhere).
    pub fn from_parts(
        prior: Vec<[Vector2<f64>; PRED_LEN]>,
        net: Vec<[Vector2<f64>; PRED_LEN]>,
        net_cov: Vec<[Matrix2<f64>; PRED_LEN]>,
        truth: Vec<[Vector2<f64>; PRED_LEN]>,
        cv_cov: [Matrix2<f64>; PRED_LEN],
    ) -> Self {
        assert!(
            prior.len() == net.len() && net.len() == truth.len() && net_cov.len() == truth.len()
        );
        FoldForecasts {
            prior,
            net,
            net_cov,
            truth,
            cv_cov,
        }
    }

    /// Mean NLL (nats, over samples and steps) of the Gaussian with mean
    /// `prior + alpha (net - prior)` and covariance `(1 - beta) net_cov + beta cv_cov`;
    /// infinite where a covariance is singular. `(0, 1)` is the constant-velocity Gaussian.
    pub fn nll(&self, alpha: f64, beta: f64) -> f64 {
        let mut sum = 0.0;
        for (((c, n), s), t) in self
            .prior
            .iter()
            .zip(&self.net)
            .zip(&self.net_cov)
            .zip(&self.truth)
        {
            for k in 0..PRED_LEN {
                let mu = c[k] + (n[k] - c[k]) * alpha;
                let cov = s[k] * (1.0 - beta) + self.cv_cov[k] * beta;
                sum += gaussian_nll(&t[k], &mu, &cov).unwrap_or(f64::INFINITY);
            }
        }
        sum / (self.len().max(1) * PRED_LEN) as f64
    }

    pub fn len(&self) -> usize {
        self.truth.len()
    }

    pub fn is_empty(&self) -> bool {
        self.truth.is_empty()
    }

    /// ADE and FDE of `prior + alpha (net - prior)`.
    pub fn ade_fde(&self, alpha: f64) -> (f64, f64) {
        let (mut ade, mut fde) = (0.0, 0.0);
        for ((c, n), t) in self.prior.iter().zip(&self.net).zip(&self.truth) {
            for k in 0..PRED_LEN {
                let e = (c[k] + (n[k] - c[k]) * alpha - t[k]).norm();
                ade += e;
                if k == PRED_LEN - 1 {
                    fde += e;
                }
            }
        }
        let n = self.len().max(1) as f64;
        (ade / (n * PRED_LEN as f64), fde / n)
    }
}

/// The network's constant-velocity prior: the last position continued with the last backward
/// difference (what `features::Canonical::speed_mps` along the heading is).
pub fn cv_prior(obs: &[Vector2<f64>; OBS_LEN]) -> [Vector2<f64>; PRED_LEN] {
    let v = backward_velocity(obs, ETHUCY_DT_S);
    std::array::from_fn(|k| obs[OBS_LEN - 1] + v * ((k + 1) as f64 * ETHUCY_DT_S))
}

/// The `alpha` grid, 0 to 1.
pub fn alpha_grid() -> Vec<f64> {
    unit_grid(ALPHA_STEP)
}

/// `0, step, ..., 1`.
fn unit_grid(step: f64) -> Vec<f64> {
    let n = (1.0 / step).round() as usize;
    (0..=n).map(|i| i as f64 / n as f64).collect()
}

/// Choose the covariance blend's `beta` on `folds` at the mean's `alpha`: the grid point with
/// the smallest mean over folds of `NLL(alpha, beta) - NLL(constant-velocity Gaussian)` (the
/// smaller `beta` on a tie: the network's covariance unless the folds say otherwise). `cv` is
/// what the shipped model blends toward, fitted on `cv_fitted_on`. Errors as [`choose`].
pub fn choose_blend(
    folds: &[(String, String, String, FoldForecasts)],
    alpha: f64,
    cv: &CvParams,
    cv_fitted_on: &str,
) -> Result<CovBlend, PredictError> {
    check_folds(folds)?;
    if cv.step_cov.len() != PRED_LEN {
        return Err(PredictError::Other(format!(
            "shrink: the constant-velocity covariance has {} steps, expected {PRED_LEN}",
            cv.step_cov.len()
        )));
    }
    let cv_nll: Vec<f64> = folds.iter().map(|f| f.3.nll(0.0, 1.0)).collect();
    let curve: Vec<BlendPoint> = unit_grid(BETA_STEP)
        .into_iter()
        .map(|beta| BlendPoint {
            beta,
            nll_gap: folds
                .iter()
                .zip(&cv_nll)
                .map(|(f, c)| f.3.nll(alpha, beta) - c)
                .sum::<f64>()
                / folds.len() as f64,
        })
        .collect();
    let best = curve
        .iter()
        .fold(curve[0], |b, p| if p.nll_gap < b.nll_gap { *p } else { b });
    Ok(CovBlend {
        beta: best.beta,
        cv_step_cov: cv.step_cov.clone(),
        cv_fitted_on: cv_fitted_on.to_string(),
        criterion: format!(
            "mean over transfer folds of NLL(alpha {alpha}, beta) - NLL(constant-velocity \
             Gaussian fitted on the fold's training part)"
        ),
        curve,
        folds: folds
            .iter()
            .zip(&cv_nll)
            .map(|((scene, _, _, fc), &cv_nll)| BlendFold {
                scene: scene.clone(),
                cv_nll,
                net_nll: fc.nll(alpha, 0.0),
                nll: fc.nll(alpha, best.beta),
            })
            .collect(),
    })
}

fn check_folds(folds: &[(String, String, String, FoldForecasts)]) -> Result<(), PredictError> {
    if folds.is_empty() {
        return Err(PredictError::Other("shrink: no transfer fold".into()));
    }
    if let Some((scene, ..)) = folds.iter().find(|f| f.3.is_empty()) {
        return Err(PredictError::Other(format!(
            "shrink: fold `{scene}` has no sample"
        )));
    }
    Ok(())
}

/// Choose `alpha` on `folds` (scene, model directory, command, forecasts): the grid point with
/// the smallest mean ADE ratio (the larger `alpha` on a tie). Errors when there is no fold or
/// a fold has no sample.
pub fn choose(
    folds: &[(String, String, String, FoldForecasts)],
    command: &str,
) -> Result<Shrink, PredictError> {
    check_folds(folds)?;
    let priors: Vec<(f64, f64)> = folds.iter().map(|f| f.3.ade_fde(0.0)).collect();
    let curve: Vec<ShrinkPoint> = alpha_grid()
        .into_iter()
        .map(|alpha| {
            let (mut a, mut f) = (0.0, 0.0);
            for (fold, (pa, pf)) in folds.iter().zip(&priors) {
                let (ade, fde) = fold.3.ade_fde(alpha);
                a += ade / pa;
                f += fde / pf;
            }
            let m = folds.len() as f64;
            ShrinkPoint {
                alpha,
                ade_ratio: a / m,
                fde_ratio: f / m,
            }
        })
        .collect();
    let best = curve.iter().fold(
        curve[0],
        |b, p| if p.ade_ratio <= b.ade_ratio { *p } else { b },
    );
    let folds = folds
        .iter()
        .zip(&priors)
        .map(|((scene, model, cmd, fc), &(pa, pf))| {
            let (net_ade, net_fde) = fc.ade_fde(1.0);
            let (ade, fde) = fc.ade_fde(best.alpha);
            ShrinkFold {
                scene: scene.clone(),
                model: model.clone(),
                command: cmd.clone(),
                samples: fc.len(),
                prior_ade: pa,
                prior_fde: pf,
                net_ade,
                net_fde,
                ade,
                fde,
            }
        })
        .collect();
    Ok(Shrink {
        alpha: best.alpha,
        criterion: "mean over transfer folds of ADE(alpha) / ADE(constant-velocity prior)".into(),
        curve,
        folds,
        command: command.to_string(),
        cov: None,
    })
}
