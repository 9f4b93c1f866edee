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

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use super::Ensemble;
use crate::data::{ETHUCY_DT_S, OBS_LEN, PRED_LEN};
use crate::predict::PredictError;
use crate::predict::baseline::backward_velocity;
use crate::predict::eval::{Sample, for_each_window};

/// Step of the `alpha` grid `0, ALPHA_STEP, ..., 1`.
pub const ALPHA_STEP: f64 = 0.05;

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
    truth: Vec<[Vector2<f64>; PRED_LEN]>,
}

impl FoldForecasts {
    /// `ens` (unshrunk) and the constant-velocity prior on `samples`, one call per window.
    pub fn new(ens: &Ensemble, samples: &[Sample]) -> Result<Self, PredictError> {
        let mut out = FoldForecasts {
            prior: Vec::with_capacity(samples.len()),
            net: Vec::with_capacity(samples.len()),
            truth: Vec::with_capacity(samples.len()),
        };
        for_each_window(ens, samples, |chunk, f| {
            for (p, s) in chunk.iter().enumerate() {
                out.net
                    .push(std::array::from_fn(|k| f.mean[p * PRED_LEN + k]));
                out.prior.push(cv_prior(&s.obs));
                out.truth.push(s.fut);
            }
        })?;
        Ok(out)
    }

    /// From per-sample prior and network means and the truth (equal lengths; for tests and
    /// forecasts made elsewhere).
    pub fn from_parts(
        prior: Vec<[Vector2<f64>; PRED_LEN]>,
        net: Vec<[Vector2<f64>; PRED_LEN]>,
        truth: Vec<[Vector2<f64>; PRED_LEN]>,
    ) -> Self {
        assert!(prior.len() == net.len() && net.len() == truth.len());
        FoldForecasts { prior, net, truth }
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
    let n = (1.0 / ALPHA_STEP).round() as usize;
    (0..=n).map(|i| i as f64 / n as f64).collect()
}

/// Choose `alpha` on `folds` (scene, model directory, command, forecasts): the grid point with
/// the smallest mean ADE ratio (the larger `alpha` on a tie). Errors when there is no fold or
/// a fold has no sample.
pub fn choose(
    folds: &[(String, String, String, FoldForecasts)],
    command: &str,
) -> Result<Shrink, PredictError> {
    if folds.is_empty() {
        return Err(PredictError::Other("shrink: no transfer fold".into()));
    }
    if let Some((scene, ..)) = folds.iter().find(|f| f.3.is_empty()) {
        return Err(PredictError::Other(format!(
            "shrink: fold `{scene}` has no sample"
        )));
    }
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
    })
}
