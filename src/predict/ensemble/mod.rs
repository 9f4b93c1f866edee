//! The deep ensemble of the reference study: `M` sequence-to-sequence members (GRU encoder,
//! attention decoder, full 2x2 covariance per step, see [`net`]), combined as a Gaussian
//! mixture's moments (Lakshminarayanan et al. 2017):
//! `mu* = mean_i mu_i`, `Sigma* = mean_i Sigma_i + Cov_i(mu_i)` = aleatoric + epistemic,
//! with the population covariance `Cov_i(mu_i) = mean_i (mu_i - mu*)(mu_i - mu*)^T`.
//!
//! A model directory holds `model.json` ([`ModelMeta`]: configuration, normalisation, data
//! checksums, command, per-member training record, calibration, metrics) and one
//! `member<i>.safetensors` per member. Loading checks the format, every tensor's shape and
//! dtype and each file's SHA-256 against the metadata.
//!
//! Inference is the hand-written f32 forward pass in [`net`] (no candle); training
//! (`crowdspec predict train`, feature `train`) is in `train`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix2, Vector2};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::baseline::history;
use super::{Forecast, Observation, PredictError, Predictor};
use crate::data::{OBS_LEN, PRED_LEN};

pub mod calibrate;
pub mod features;
pub mod merge;
pub mod net;
pub mod shrink;
#[cfg(feature = "train")]
pub mod train;

pub use net::MemberWeights;

/// `format` field of `model.json`.
pub const MODEL_FORMAT: &str = "crowdspec-ensemble-v1";

/// Input / output scales (fitted on the training data).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Normalisation {
    /// Time step the model was trained at (0.4 s).
    pub dt_s: f64,
    pub pos_scale_m: f64,
    pub vel_scale_mps: f64,
}

/// Training settings (defaults from the study where it gives them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// GRU hidden size. Default 64.
    pub hidden: usize,
    /// Batch size. Default 64.
    pub batch: usize,
    /// Adam learning rate. Default 8e-3.
    pub learning_rate: f64,
    /// Learning rate multiplied by this factor after each epoch. Default 0.95.
    pub lr_decay_per_epoch: f64,
    /// Global gradient-norm clip. Default 1.0.
    pub grad_clip: f64,
    /// Upper bound on epochs. Default 100.
    pub max_epochs: usize,
    /// Stop after this many epochs without a better validation NLL. Default 5.
    pub patience: usize,
    /// Wall-clock cap per member in seconds (0: none).
    pub max_seconds_per_member: f64,
    /// Number of members. Default 3.
    pub members: usize,
    /// Seed of member `i` is `seed + i`.
    pub seed: u64,
    /// Floor of the Cholesky diagonal in units of the position scale (0.01: about 1.2 cm).
    #[serde(default = "default_min_diag")]
    pub min_diag: f64,
    /// beta of the beta-NLL loss (Seitzer et al., ICLR 2022): each sample's NLL is weighted by
    /// `det(Sigma)^(beta / 2)` (gradient stopped), which keeps the network from buying a low
    /// NLL with a wide covariance instead of a good mean; 1 gives the mean the gradient of a
    /// squared error. 0 is the study's plain NLL. Default 0.
    #[serde(default)]
    pub beta_nll: f64,
    /// Also train on every window mirrored about the canonical x axis (the heading), which
    /// doubles the data (and the epoch time). Default false.
    #[serde(default)]
    pub mirror: bool,
    /// Add the network's mean to the constant-velocity prior `(speed * dt * k, 0)` (true), or
    /// let the network predict the displacement itself (false: the study's output, no prior).
    /// Models written before this setting existed have the prior. Default true.
    #[serde(default = "default_true")]
    pub cv_prior: bool,
    /// The `K` nearest other pedestrians at the last observed step as a social input (a
    /// max-pooled MLP encoding added to the decoder's initial state, see [`net`]); 0 is the
    /// study's network, which sees each pedestrian alone. Default 0.
    #[serde(default)]
    pub neighbours: usize,
    /// What early stopping watches and which epoch is kept: the validation NLL (the study) or
    /// the validation ADE. Default NLL.
    #[serde(default)]
    pub early_stop: EarlyStop,
    /// Early stopping on the first half of each validation file's windows and calibration on
    /// the second (`eval::ValHalf`), so the calibration set is not the one that chose the
    /// epoch; false: both on the whole val part (models written before this setting).
    /// Default true.
    #[serde(default)]
    pub split_val: bool,
    /// Validate and keep an exponential moving average of the weights over the optimiser
    /// steps, `avg = d avg + (1 - d) w` with this `d` (Polyak averaging; 0: the weights
    /// themselves, as the study). Default 0.
    #[serde(default)]
    pub weight_average: f64,
    /// Train without the files of this scene (`crate::data::scene_of`): the models of the
    /// transfer folds that choose `ModelMeta::shrink`, which then see the left-out scene as a
    /// shipped model sees its test scene. `None`: every training scene. Default `None`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub leave_out: Option<String>,
}

/// The validation figure early stopping watches (`TrainConfig::early_stop`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EarlyStop {
    /// Mean Gaussian NLL (the study).
    #[default]
    Nll,
    /// Average displacement error of the mean.
    Ade,
}

/// Largest `TrainConfig::neighbours`.
pub const MAX_NEIGHBOURS: usize = 32;

fn default_true() -> bool {
    true
}

fn default_min_diag() -> f64 {
    net::MIN_DIAG as f64
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            hidden: 64,
            batch: 64,
            learning_rate: 8e-3,
            lr_decay_per_epoch: 0.95,
            grad_clip: 1.0,
            max_epochs: 100,
            patience: 5,
            max_seconds_per_member: 0.0,
            members: 3,
            seed: 1,
            min_diag: default_min_diag(),
            beta_nll: 0.0,
            mirror: false,
            cv_prior: true,
            neighbours: 0,
            early_stop: EarlyStop::Nll,
            split_val: true,
            weight_average: 0.0,
            leave_out: None,
        }
    }
}

impl TrainConfig {
    pub fn validate(&self) -> Result<(), PredictError> {
        let bad = |m: &str| Err(PredictError::Other(format!("train config: {m}")));
        if self.hidden == 0 || self.batch == 0 || self.members == 0 || self.max_epochs == 0 {
            return bad("hidden, batch, members and max_epochs must be positive");
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return bad("learning_rate must be positive");
        }
        if !(self.min_diag > 0.0 && self.min_diag < 10.0) {
            return bad("min_diag must be in (0, 10)");
        }
        if !(0.0..=1.0).contains(&self.beta_nll) {
            return bad("beta_nll must be in [0, 1]");
        }
        if !(self.lr_decay_per_epoch > 0.0 && self.lr_decay_per_epoch <= 1.0) {
            return bad("lr_decay_per_epoch must be in (0, 1]");
        }
        if !(0.0..1.0).contains(&self.weight_average) {
            return bad("weight_average must be in [0, 1)");
        }
        if self.neighbours > MAX_NEIGHBOURS {
            return bad(&format!("neighbours must be at most {MAX_NEIGHBOURS}"));
        }
        Ok(())
    }
}

/// Training record of one member.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MemberMeta {
    pub file: String,
    pub sha256: String,
    pub seed: u64,
    pub epochs_run: usize,
    pub best_epoch: usize,
    pub best_val_nll: f64,
    /// Validation ADE (metres) at the kept epoch (records written before it have none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_val_ade: Option<f64>,
    pub train_time_s: f64,
    /// Why training stopped: `early_stopping`, `max_epochs` or `time_cap`.
    pub stopped: String,
}

/// Split-conformal covariance scaling: step `k`'s covariance is multiplied by
/// `step_scale[k]`, the conformal quantile of the squared Mahalanobis distance on the
/// calibration samples divided by the chi-square(2) quantile of `level`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub level: f64,
    pub n_samples: usize,
    /// Where the calibration samples come from.
    pub source: String,
    pub step_scale: Vec<f64>,
}

/// `model.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelMeta {
    pub format: String,
    pub split: String,
    pub obs_len: usize,
    pub pred_len: usize,
    pub config: TrainConfig,
    pub normalisation: Normalisation,
    pub members: Vec<MemberMeta>,
    /// SHA-256 of each training / validation file, by path relative to the data directory.
    pub data_checksums: BTreeMap<String, String>,
    pub command: String,
    pub calibration: Option<Calibration>,
    /// Test metrics written by training (`raw` and `calibrated`), for the record.
    pub metrics: Option<serde_json::Value>,
    /// The shrinkage of each member's mean toward the constant-velocity prior and the transfer
    /// folds that chose it (`crowdspec predict shrink`); `None`: the network's mean as it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shrink: Option<shrink::Shrink>,
}

/// A loaded ensemble.
#[derive(Debug, Clone)]
pub struct Ensemble {
    pub meta: ModelMeta,
    pub members: Vec<MemberWeights>,
    /// The members in inference layout (built by [`Ensemble::new`]).
    pub fast: Vec<net::FastWeights>,
    /// Apply `meta.calibration`.
    pub calibrated: bool,
    pub dir: PathBuf,
    /// `meta.shrink`'s covariance blend as `(beta, per-step covariance)` (built by
    /// [`Ensemble::new`]).
    blend: Option<(f64, [Matrix2<f64>; PRED_LEN])>,
}

/// SHA-256 of each of `split`'s training and validation files not of scene `leave_out`
/// ([`crate::data::scene_of_file`]), by path relative to `data_dir` (what
/// `ModelMeta::data_checksums` records), and how many files were left out.
pub fn training_file_digests(
    data_dir: &Path,
    split: &str,
    leave_out: Option<&str>,
) -> Result<(BTreeMap<String, String>, usize), PredictError> {
    use crate::data::{Split, windows::split_files};
    let mut sums = BTreeMap::new();
    let mut left_out = 0;
    for part in [Split::Train, Split::Val] {
        for f in
            split_files(data_dir, split, part).map_err(|e| PredictError::Other(e.to_string()))?
        {
            if leave_out.is_some() && crate::data::scene_of_file(&f) == leave_out {
                left_out += 1;
                continue;
            }
            let bytes = std::fs::read(&f)
                .map_err(|e| PredictError::Other(format!("{}: {e}", f.display())))?;
            let rel = f
                .strip_prefix(data_dir)
                .unwrap_or(&f)
                .to_string_lossy()
                .into_owned();
            sums.insert(rel, sha256_hex(&bytes));
        }
    }
    Ok((sums, left_out))
}

/// SHA-256 of a byte string, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex::encode(Sha256::digest(bytes))
}

fn model_err(dir: &Path, msg: impl std::fmt::Display) -> PredictError {
    PredictError::Other(format!("ensemble model {}: {msg}", dir.display()))
}

/// Read one member's safetensors bytes, checking names, dtypes and shapes (with the social
/// encoder's tensors when `social`).
pub fn member_from_safetensors(
    bytes: &[u8],
    hidden: usize,
    social: bool,
) -> Result<MemberWeights, String> {
    let st = safetensors::SafeTensors::deserialize(bytes).map_err(|e| e.to_string())?;
    let expected = net::all_shapes(hidden, social);
    if st.len() != expected.len() {
        return Err(format!("{} tensors, expected {}", st.len(), expected.len()));
    }
    MemberWeights::from_named(hidden, social, |name, shape| {
        let t = st
            .tensor(name)
            .map_err(|_| format!("missing tensor `{name}`"))?;
        if t.dtype() != safetensors::Dtype::F32 {
            return Err(format!("tensor `{name}` is {:?}, expected F32", t.dtype()));
        }
        if t.shape() != shape {
            return Err(format!(
                "tensor `{name}` has shape {:?}, expected {:?}",
                t.shape(),
                shape
            ));
        }
        Ok(t.data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
            .collect())
    })
}

/// Serialise one member to safetensors bytes.
pub fn member_to_safetensors(w: &MemberWeights) -> Result<Vec<u8>, String> {
    let named = w.named();
    let bytes: Vec<(String, Vec<usize>, Vec<u8>)> = named
        .iter()
        .map(|(n, s, d)| {
            (
                n.to_string(),
                s.clone(),
                d.iter().flat_map(|x| x.to_le_bytes()).collect(),
            )
        })
        .collect();
    let views: Vec<(String, safetensors::tensor::TensorView<'_>)> = bytes
        .iter()
        .map(|(n, s, b)| {
            safetensors::tensor::TensorView::new(safetensors::Dtype::F32, s.clone(), b)
                .map(|v| (n.clone(), v))
                .map_err(|e| e.to_string())
        })
        .collect::<Result<_, _>>()?;
    safetensors::serialize(views, None).map_err(|e| e.to_string())
}

impl ModelMeta {
    /// SHA-256 (hex) of everything in the model that changes a forecast: format, configuration,
    /// normalisation, each member's file digest, the calibration's step scales and the
    /// shrinkage. Not the training record or the test metrics: recalibrating or re-evaluating
    /// without a change keeps the digest.
    pub fn digest(&self) -> String {
        let mut v = serde_json::json!({
            "format": self.format,
            "config": self.config,
            "normalisation": self.normalisation,
            "members": self.members.iter().map(|m| &m.sha256).collect::<Vec<_>>(),
            "step_scale": self.calibration.as_ref().map(|c| &c.step_scale),
            "shrink": self.shrink.as_ref().map(|s| s.alpha),
        });
        // only when present, so models without a blend keep the digest they had
        if let Some(b) = self.shrink.as_ref().and_then(|s| s.cov.as_ref()) {
            v["cov_blend"] = serde_json::json!({ "beta": b.beta, "cv_step_cov": b.cv_step_cov });
        }
        sha256_hex(v.to_string().as_bytes())
    }

    /// Read `dir/model.json` (parsed only; [`Ensemble::load`] checks it against this build
    /// and the member files).
    pub fn read(dir: &Path) -> Result<Self, PredictError> {
        let text = std::fs::read_to_string(dir.join("model.json"))
            .map_err(|e| model_err(dir, format!("cannot read model.json: {e}")))?;
        serde_json::from_str(&text).map_err(|e| model_err(dir, format!("model.json: {e}")))
    }
}

impl Ensemble {
    /// Load `dir/model.json` and its members.
    pub fn load(dir: &Path, calibrated: bool) -> Result<Self, PredictError> {
        let meta = ModelMeta::read(dir)?;
        if meta.format != MODEL_FORMAT {
            return Err(model_err(
                dir,
                format!("format `{}`, expected `{MODEL_FORMAT}`", meta.format),
            ));
        }
        if meta.obs_len != OBS_LEN || meta.pred_len != PRED_LEN {
            return Err(model_err(
                dir,
                format!(
                    "model is for {} observed / {} predicted steps, this build uses {OBS_LEN} / {PRED_LEN}",
                    meta.obs_len, meta.pred_len
                ),
            ));
        }
        let n = meta.normalisation;
        if !(n.dt_s > 0.0 && n.pos_scale_m > 0.0 && n.vel_scale_mps > 0.0) {
            return Err(model_err(dir, "normalisation must be positive"));
        }
        if meta.members.is_empty() {
            return Err(model_err(dir, "no members"));
        }
        meta.config.validate().map_err(|e| model_err(dir, e))?;
        if let Some(s) = &meta.shrink
            && !(0.0..=1.0).contains(&s.alpha)
        {
            return Err(model_err(
                dir,
                format!("shrink alpha {} not in [0, 1]", s.alpha),
            ));
        }
        if let Some(b) = meta.shrink.as_ref().and_then(|s| s.cov.as_ref())
            && let Err(e) = check_blend(b)
        {
            return Err(model_err(dir, e));
        }
        if calibrated {
            match &meta.calibration {
                Some(c)
                    if c.step_scale.len() == PRED_LEN
                        && c.step_scale.iter().all(|s| s.is_finite() && *s > 0.0) => {}
                Some(_) => return Err(model_err(dir, "calibration has bad step scales")),
                None => return Err(model_err(dir, "no calibration in model.json")),
            }
        }
        let mut members = Vec::with_capacity(meta.members.len());
        for m in &meta.members {
            let path = dir.join(&m.file);
            let bytes =
                std::fs::read(&path).map_err(|e| model_err(dir, format!("{}: {e}", m.file)))?;
            let sum = sha256_hex(&bytes);
            if sum != m.sha256 {
                return Err(model_err(
                    dir,
                    format!(
                        "{}: SHA-256 {sum} does not match model.json ({})",
                        m.file, m.sha256
                    ),
                ));
            }
            let w = member_from_safetensors(&bytes, meta.config.hidden, meta.config.neighbours > 0)
                .map_err(|e| model_err(dir, format!("{}: {e}", m.file)))?;
            members.push(w);
        }
        Ok(Ensemble::new(meta, members, calibrated, dir))
    }

    /// Assemble from already checked parts.
    pub fn new(meta: ModelMeta, members: Vec<MemberWeights>, calibrated: bool, dir: &Path) -> Self {
        let d = meta.config.min_diag as f32;
        let fast = members
            .iter()
            .map(|w| net::FastWeights::with_min_diag(w, d))
            .collect();
        let blend = meta
            .shrink
            .as_ref()
            .and_then(|s| s.cov.as_ref())
            .map(|b| (b.beta, shrink::step_cov_matrices(&b.cv_step_cov)));
        Ensemble {
            meta,
            members,
            fast,
            calibrated,
            dir: dir.to_path_buf(),
            blend,
        }
    }

    /// Checks that `split`'s test scene was held out of this model's training. Under
    /// leave-one-scene-out a model trained for another split (or for `all`) has that scene in its
    /// training data, so its test figures there would be test-on-train.
    pub fn ensure_held_out(&self, split: &str) -> Result<(), PredictError> {
        if self.meta.split == split {
            return Ok(());
        }
        Err(PredictError::Other(format!(
            "ensemble model {} was trained for split `{}`, whose training data holds the \
             `{split}` test scene; evaluate it with `--split {}` (or give the model trained for \
             `{split}`)",
            self.dir.display(),
            self.meta.split,
            self.meta.split
        )))
    }

    /// Per-member forecasts in the world frame: `out[i][p * PRED_LEN + k]` (mean, cov). The
    /// histories are one scene's, observed up to the same instant: for a model with
    /// neighbours each pedestrian's neighbours are the others.
    pub fn member_forecasts(
        &self,
        histories: &[&[Vector2<f64>]],
    ) -> Vec<Vec<(Vector2<f64>, Matrix2<f64>)>> {
        let n = self.meta.normalisation;
        let canon: Vec<features::Canonical> = histories
            .iter()
            .map(|h| features::canonicalise(h, n.dt_s, n.pos_scale_m, n.vel_scale_mps))
            .collect();
        let k = self.meta.config.neighbours;
        let (nb_feats, nb_mask) = if k > 0 {
            features::scene_neighbours(histories, &canon, k, &n)
        } else {
            (Vec::new(), Vec::new())
        };
        let nb = (k > 0).then_some(net::NeighbourInput {
            k,
            feats: &nb_feats,
            mask: &nb_mask,
        });
        let feats: Vec<[f32; OBS_LEN * features::IN_DIM]> =
            canon.iter().map(|c| c.features).collect();
        let cv: Vec<f32> = canon
            .iter()
            .map(|c| {
                if self.meta.config.cv_prior {
                    (c.speed_mps * n.dt_s) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let alpha = self.meta.shrink.as_ref().map(|s| s.alpha);
        self.fast
            .iter()
            .map(|w| {
                let out = net::forward_fast(w, &feats, &cv, n.pos_scale_m as f32, nb);
                let mut v = Vec::with_capacity(out.len() * PRED_LEN);
                for (c, steps) in canon.iter().zip(&out) {
                    for (k, s) in steps.iter().enumerate() {
                        let mut mean = Vector2::new(s.mean[0] as f64, s.mean[1] as f64);
                        if let Some(a) = alpha {
                            // the prior in the canonical frame: (speed dt (k + 1), 0)
                            let cv = Vector2::new(c.speed_mps * n.dt_s * (k + 1) as f64, 0.0);
                            mean = cv + (mean - cv) * a;
                        }
                        let (l11, l21, l22) =
                            (s.chol[0] as f64, s.chol[1] as f64, s.chol[2] as f64);
                        let cov =
                            Matrix2::new(l11 * l11, l11 * l21, l11 * l21, l21 * l21 + l22 * l22);
                        let mut cov = c.cov_to_world(cov);
                        if let Some((beta, cv)) = &self.blend {
                            cov = cov * (1.0 - beta) + cv[k] * *beta;
                        }
                        v.push((c.to_world(mean), cov));
                    }
                }
                v
            })
            .collect()
    }
}

/// A covariance blend a model may carry: `beta` in [0, 1], `PRED_LEN` finite positive
/// semi-definite step covariances.
fn check_blend(b: &shrink::CovBlend) -> Result<(), String> {
    if !(0.0..=1.0).contains(&b.beta) {
        return Err(format!("covariance blend beta {} not in [0, 1]", b.beta));
    }
    if b.cv_step_cov.len() != PRED_LEN {
        return Err(format!(
            "covariance blend has {} step covariances, expected {PRED_LEN}",
            b.cv_step_cov.len()
        ));
    }
    for (k, [xx, xy, yy]) in b.cv_step_cov.iter().enumerate() {
        let finite = [xx, xy, yy].iter().all(|v| v.is_finite());
        if !(finite && *xx >= 0.0 && *yy >= 0.0 && xx * yy - xy * xy >= 0.0) {
            return Err(format!(
                "covariance blend step {} covariance [{xx}, {xy}, {yy}] is not positive \
                 semi-definite",
                k + 1
            ));
        }
    }
    Ok(())
}

/// Moments of the equal-weight mixture of member Gaussians `(mu_i, Sigma_i)`:
/// `(mu*, Sigma*, aleatoric, epistemic)` with `Sigma* = aleatoric + epistemic`.
pub fn combine(
    members: &[(Vector2<f64>, Matrix2<f64>)],
) -> (Vector2<f64>, Matrix2<f64>, Matrix2<f64>, Matrix2<f64>) {
    let m = members.len().max(1) as f64;
    let mu = members.iter().map(|(u, _)| u).sum::<Vector2<f64>>() / m;
    let alea = members.iter().map(|(_, s)| s).sum::<Matrix2<f64>>() / m;
    let epi = members
        .iter()
        .map(|(u, _)| (u - mu) * (u - mu).transpose())
        .sum::<Matrix2<f64>>()
        / m;
    (mu, alea + epi, alea, epi)
}

impl Predictor for Ensemble {
    fn name(&self) -> &str {
        "ensemble"
    }
    fn predict(
        &self,
        observations: &[Observation],
        steps: usize,
        dt_s: f64,
    ) -> Result<Forecast, PredictError> {
        let n = self.meta.normalisation;
        if (dt_s - n.dt_s).abs() > 1e-9 {
            return Err(PredictError::Other(format!(
                "ensemble trained at dt {} s, asked for {dt_s} s",
                n.dt_s
            )));
        }
        if steps == 0 {
            return Err(PredictError::Other("steps must be at least 1".into()));
        }
        let histories: Vec<&[Vector2<f64>]> =
            observations.iter().map(history).collect::<Result<_, _>>()?;
        let per_member = self.member_forecasts(&histories);
        let scale = if self.calibrated {
            self.meta.calibration.as_ref().map(|c| c.step_scale.clone())
        } else {
            None
        };
        let total = observations.len() * steps;
        let (mut mean, mut cov) = (Vec::with_capacity(total), Vec::with_capacity(total));
        let (mut alea, mut epi) = (Vec::with_capacity(total), Vec::with_capacity(total));
        let mut buf = Vec::with_capacity(per_member.len());
        for p in 0..observations.len() {
            let mut last = (Vector2::zeros(), Matrix2::zeros(), Matrix2::zeros());
            let mut vel = Vector2::zeros();
            for k in 0..steps {
                if k < PRED_LEN {
                    buf.clear();
                    buf.extend(per_member.iter().map(|m| m[p * PRED_LEN + k]));
                    let (mu, _, a, e) = combine(&buf);
                    let s = scale.as_ref().map_or(1.0, |s| s[k]);
                    if k > 0 {
                        vel = mu - last.0;
                    }
                    last = (mu, a * s, e * s);
                    mean.push(mu);
                    alea.push(a * s);
                    epi.push(e * s);
                    cov.push((a + e) * s);
                } else {
                    // beyond the trained horizon: continue the last mean velocity, grow the
                    // covariance as t^2
                    let g = ((k + 1) as f64 / PRED_LEN as f64).powi(2);
                    let mu = last.0 + vel * (k + 1 - PRED_LEN) as f64;
                    mean.push(mu);
                    alea.push(last.1 * g);
                    epi.push(last.2 * g);
                    cov.push((last.1 + last.2) * g);
                }
            }
        }
        Ok(Forecast {
            dt_s,
            steps,
            ids: observations.iter().map(|o| o.id).collect(),
            mean,
            cov,
            aleatoric: Some(alea),
            epistemic: Some(epi),
        })
    }
}

/// Write `members` as `dir/member<i>.safetensors` and `meta` (its member files and checksums
/// filled in) as `dir/model.json`; returns the written metadata.
pub fn write_model(
    dir: &Path,
    mut meta: ModelMeta,
    members: &[MemberWeights],
) -> Result<ModelMeta, PredictError> {
    std::fs::create_dir_all(dir).map_err(|e| model_err(dir, e))?;
    if meta.members.len() != members.len() {
        return Err(model_err(dir, "one MemberMeta per member expected"));
    }
    for (i, (w, m)) in members.iter().zip(meta.members.iter_mut()).enumerate() {
        let bytes = member_to_safetensors(w).map_err(|e| model_err(dir, e))?;
        m.file = format!("member{i}.safetensors");
        m.sha256 = sha256_hex(&bytes);
        std::fs::write(dir.join(&m.file), &bytes).map_err(|e| model_err(dir, e))?;
    }
    let text = serde_json::to_string_pretty(&meta).map_err(|e| model_err(dir, e))?;
    std::fs::write(dir.join("model.json"), text + "\n").map_err(|e| model_err(dir, e))?;
    Ok(meta)
}
