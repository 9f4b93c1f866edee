//! Training the ensemble members with candle (feature `train`).
//!
//! Deterministic for a seed: weights are initialised from `ChaCha8Rng(seed)` (PyTorch's
//! uniform `+-1/sqrt(fan_in)`, the output layer scaled by 0.1 so that training starts near the
//! constant-velocity prior), batches are shuffled by the same generator, and candle's CPU
//! kernels are run single-threaded-deterministic (fixed reduction order for a fixed thread
//! count). Adam (no weight decay) at the configured rate, decayed per epoch, with global
//! gradient-norm clipping (the study's 8e-3 without clipping gave occasional NLL spikes);
//! early stopping on the validation NLL, keeping the best epoch's weights.

use std::time::Instant;

use candle_core::{D, DType, Device, Tensor, Var};
use candle_nn::{AdamW, Optimizer, ParamsAdamW};
use indicatif::{ProgressBar, ProgressStyle};
use nalgebra::Vector2;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::features::{Canonical, IN_DIM, NB_DIM, canonicalise, scene_neighbours};
use super::net::{self, DEC_IN, MemberWeights, NeighbourInput, OUT_DIM};
use super::{EarlyStop, MemberMeta, Normalisation, TrainConfig};
use crate::data::{OBS_LEN, PRED_LEN};
use crate::predict::PredictError;
use crate::predict::eval::Sample;

fn ce(e: candle_core::Error) -> PredictError {
    PredictError::Other(format!("candle: {e}"))
}

/// Training samples in the canonical frame.
#[derive(Debug, Clone)]
pub struct Prepared {
    pub features: Vec<[f32; OBS_LEN * IN_DIM]>,
    /// Constant-velocity displacement per step (`speed * dt`, metres).
    pub cv_step_m: Vec<f32>,
    /// The network's mean is added to the constant-velocity prior `cv_step_m` (true), or to zero
    /// (`TrainConfig::cv_prior`).
    pub cv_prior: bool,
    /// Canonical-frame targets, `PRED_LEN` per sample.
    pub targets: Vec<[[f32; 2]; PRED_LEN]>,
    /// Neighbour slots per sample (`TrainConfig::neighbours`; 0: none).
    pub k: usize,
    /// `k * NB_DIM` neighbour features per sample (the others of its window).
    pub nb_feats: Vec<f32>,
    /// `k` mask entries per sample.
    pub nb_mask: Vec<f32>,
}

impl Prepared {
    pub fn len(&self) -> usize {
        self.features.len()
    }
    pub fn is_empty(&self) -> bool {
        self.features.is_empty()
    }
    /// The prior of sample `i` that the network's mean is added to: its constant-velocity step,
    /// or zero without the prior.
    pub fn prior_step_m(&self, i: usize) -> f32 {
        if self.cv_prior {
            self.cv_step_m[i]
        } else {
            0.0
        }
    }
    /// The neighbour input of samples `range` (`None` without neighbours).
    pub fn neighbours(&self, range: std::ops::Range<usize>) -> Option<NeighbourInput<'_>> {
        (self.k > 0).then(|| NeighbourInput {
            k: self.k,
            feats: &self.nb_feats[range.start * self.k * NB_DIM..range.end * self.k * NB_DIM],
            mask: &self.nb_mask[range.start * self.k..range.end * self.k],
        })
    }
}

/// Fit the normalisation on training samples: RMS of canonical observed positions and of
/// observed speeds.
pub fn fit_normalisation(samples: &[Sample], dt_s: f64) -> Normalisation {
    let (mut sp, mut sv, mut n) = (0.0, 0.0, 0usize);
    for s in samples {
        let c = canonicalise(&s.obs, dt_s, 1.0, 1.0);
        for t in 0..OBS_LEN {
            let f = &c.features[t * IN_DIM..(t + 1) * IN_DIM];
            sp += (f[0] * f[0] + f[1] * f[1]) as f64;
            sv += (f[2] * f[2] + f[3] * f[3]) as f64;
            n += 1;
        }
    }
    let n = n.max(1) as f64;
    Normalisation {
        dt_s,
        pos_scale_m: (sp / n).sqrt().max(0.1),
        vel_scale_mps: (sv / n).sqrt().max(0.1),
    }
}

/// Samples in the canonical frame, with `k` neighbour slots each (the other samples of its
/// window, see `eval::scene_groups`).
pub fn prepare(samples: &[Sample], norm: &Normalisation, cv_prior: bool, k: usize) -> Prepared {
    let mut p = Prepared {
        features: Vec::with_capacity(samples.len()),
        cv_step_m: Vec::with_capacity(samples.len()),
        cv_prior,
        targets: Vec::with_capacity(samples.len()),
        k,
        nb_feats: Vec::with_capacity(samples.len() * k * NB_DIM),
        nb_mask: Vec::with_capacity(samples.len() * k),
    };
    for group in crate::predict::eval::scene_groups(samples) {
        let canon: Vec<Canonical> = group
            .iter()
            .map(|s| canonicalise(&s.obs, norm.dt_s, norm.pos_scale_m, norm.vel_scale_mps))
            .collect();
        if k > 0 {
            let histories: Vec<&[Vector2<f64>]> = group.iter().map(|s| &s.obs[..]).collect();
            let (f, m) = scene_neighbours(&histories, &canon, k, norm);
            p.nb_feats.extend(f);
            p.nb_mask.extend(m);
        }
        for (s, c) in group.iter().zip(canon) {
            push_sample(&mut p, s, c, norm);
        }
    }
    p
}

/// Append one sample's canonical features, prior and targets.
fn push_sample(p: &mut Prepared, s: &Sample, c: Canonical, norm: &Normalisation) {
    let inv = c.rot.transpose();
    let t: [[f32; 2]; PRED_LEN] = std::array::from_fn(|k| {
        let q: Vector2<f64> = inv * (s.fut[k] - c.origin);
        [q.x as f32, q.y as f32]
    });
    p.features.push(c.features);
    p.cv_step_m.push((c.speed_mps * norm.dt_s) as f32);
    p.targets.push(t);
}

/// `data` followed by each window mirrored about the canonical x axis (`y -> -y`, `v -> -v`).
pub fn mirrored(mut data: Prepared) -> Prepared {
    let n = data.len();
    for i in 0..n {
        let mut f = data.features[i];
        for t in 0..OBS_LEN {
            f[t * IN_DIM + 1] = -f[t * IN_DIM + 1];
            f[t * IN_DIM + 3] = -f[t * IN_DIM + 3];
        }
        let mut t = data.targets[i];
        for p in &mut t {
            p[1] = -p[1];
        }
        data.features.push(f);
        data.cv_step_m.push(data.cv_step_m[i]);
        data.targets.push(t);
        let k = data.k;
        for j in 0..k {
            let src = (i * k + j) * NB_DIM;
            let mut g: [f32; NB_DIM] = std::array::from_fn(|d| data.nb_feats[src + d]);
            // the y components: relative position, velocity, relative velocity
            for d in [1, 3, 5] {
                g[d] = -g[d];
            }
            data.nb_feats.extend(g);
            data.nb_mask.push(data.nb_mask[i * k + j]);
        }
    }
    data
}

/// Weights initialised as described in the module documentation.
pub fn init_weights(hidden: usize, social: bool, seed: u64) -> MemberWeights {
    MemberWeights::random_with(hidden, social, seed)
}

/// The member as candle variables, in [`net::param_shapes`] order.
pub struct CandleMember {
    pub hidden: usize,
    /// With the social encoder (its variables follow the 13 others).
    pub social: bool,
    pub vars: Vec<Var>,
    /// Floor of the Cholesky diagonal (units of the position scale).
    pub min_diag: f64,
}

impl CandleMember {
    pub fn from_weights(
        w: &MemberWeights,
        min_diag: f64,
        dev: &Device,
    ) -> Result<Self, PredictError> {
        let vars = w
            .named()
            .into_iter()
            .map(|(_, shape, data)| {
                Tensor::from_slice(data, shape.as_slice(), dev)
                    .and_then(|t| Var::from_tensor(&t))
                    .map_err(ce)
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(CandleMember {
            hidden: w.hidden,
            social: w.social.is_some(),
            vars,
            min_diag,
        })
    }

    pub fn to_weights(&self) -> Result<MemberWeights, PredictError> {
        let tensors: Vec<&Tensor> = self.vars.iter().map(|v| v.as_tensor()).collect();
        self.weights_of(&tensors)
    }

    /// Weights from tensors in the order of `vars` (the variables or their average).
    fn weights_of(&self, tensors: &[&Tensor]) -> Result<MemberWeights, PredictError> {
        let mut it = tensors.iter();
        MemberWeights::from_named(self.hidden, self.social, |_, _| {
            let v = it.next().ok_or("missing var")?;
            v.flatten_all()
                .and_then(|t| t.to_vec1::<f32>())
                .map_err(|e| e.to_string())
        })
        .map_err(PredictError::Other)
    }

    fn v(&self, i: usize) -> &Tensor {
        self.vars[i].as_tensor()
    }

    fn gru_step(&self, base: usize, x: &Tensor, h: &Tensor) -> candle_core::Result<Tensor> {
        let hd = self.hidden;
        let gi = x
            .matmul(&self.v(base).t()?)?
            .broadcast_add(self.v(base + 2))?;
        let gh = h
            .matmul(&self.v(base + 1).t()?)?
            .broadcast_add(self.v(base + 3))?;
        let sig = |t: Tensor| -> candle_core::Result<Tensor> { (t.neg()?.exp()? + 1.0)?.recip() };
        let r = sig((gi.narrow(1, 0, hd)? + gh.narrow(1, 0, hd)?)?)?;
        let z = sig((gi.narrow(1, hd, hd)? + gh.narrow(1, hd, hd)?)?)?;
        let n = (gi.narrow(1, 2 * hd, hd)? + (r * gh.narrow(1, 2 * hd, hd)?)?)?.tanh()?;
        // (1 - z) n + z h = n + z (h - n)
        &n + (z * (h - &n)?)?
    }

    /// The social encoder's offset of the decoder's initial state: neighbour features
    /// `(B, K, NB_DIM)` and mask `(B, K)` give `(B, H)` (the hand-written pass:
    /// `net::social_offsets`).
    fn social_offset(&self, g: &Tensor, mask: &Tensor) -> candle_core::Result<Tensor> {
        let (b, k, _) = g.dims3()?;
        let x = g.reshape((b * k, NB_DIM))?;
        let h1 = x
            .matmul(&self.v(13).t()?)?
            .broadcast_add(self.v(14))?
            .relu()?;
        let h2 = h1
            .matmul(&self.v(15).t()?)?
            .broadcast_add(self.v(16))?
            .relu()?;
        // every phi_j >= 0, so zeroing the padding and taking the maximum over all K slots
        // is the maximum over the neighbours present, or 0 without any
        let h2 = h2
            .reshape((b, k, net::SOCIAL_HIDDEN))?
            .broadcast_mul(&mask.unsqueeze(2)?)?;
        h2.max(1)?.matmul(&self.v(17).t()?)
    }

    /// Forward pass: features `(B, 8, 4)`, cv `(B, 1)`, neighbours `(features (B, K, 8),
    /// mask (B, K))` for a member with the social encoder; returns per step `(mean (B, 2),
    /// chol (B, 3))`.
    pub fn forward(
        &self,
        feats: &Tensor,
        cv: &Tensor,
        pos_scale_m: f64,
        nb: Option<&(Tensor, Tensor)>,
    ) -> candle_core::Result<Vec<(Tensor, Tensor)>> {
        let b = feats.dim(0)?;
        let dev = feats.device();
        let mut h = Tensor::zeros((b, self.hidden), DType::F32, dev)?;
        let mut enc = Vec::with_capacity(OBS_LEN);
        for t in 0..OBS_LEN {
            let x = feats.narrow(1, t, 1)?.squeeze(1)?;
            h = self.gru_step(0, &x, &h)?;
            enc.push(h.clone());
        }
        let e = Tensor::stack(&enc, 1)?; // (B, 8, H)
        let ew = e.broadcast_matmul(&self.v(8).t()?)?; // (B, 8, H)
        if let (true, Some((g, m))) = (self.social, nb) {
            h = (h + self.social_offset(g, m)?)?;
        }
        let mut prev = Tensor::zeros((b, DEC_IN), DType::F32, dev)?;
        let mut out = Vec::with_capacity(PRED_LEN);
        for k in 0..PRED_LEN {
            h = self.gru_step(4, &prev, &h)?;
            let score = ew.matmul(&h.unsqueeze(2)?)?.squeeze(2)?; // (B, 8)
            let mx = score.max_keepdim(1)?.detach();
            let ex = score.broadcast_sub(&mx)?.exp()?;
            let alpha = ex.broadcast_div(&ex.sum_keepdim(1)?)?;
            let ctx = e.broadcast_mul(&alpha.unsqueeze(2)?)?.sum(1)?; // (B, H)
            let cat = Tensor::cat(&[&h, &ctx], 1)?;
            let a = cat
                .matmul(&self.v(9).t()?)?
                .broadcast_add(self.v(10))?
                .tanh()?;
            let o = a.matmul(&self.v(11).t()?)?.broadcast_add(self.v(12))?; // (B, 5)
            let cvk = (cv * (k + 1) as f64)?;
            let m0 = (cvk + (o.narrow(1, 0, 1)? * pos_scale_m)?)?;
            let m1 = (o.narrow(1, 1, 1)? * pos_scale_m)?;
            let mean = Tensor::cat(&[&m0, &m1], 1)?;
            let softplus = |x: Tensor| -> candle_core::Result<Tensor> {
                x.relu()? + (x.abs()?.neg()?.exp()? + 1.0)?.log()?
            };
            let l11 = ((softplus(o.narrow(1, 2, 1)?)? + self.min_diag)? * pos_scale_m)?;
            let l21 = (o.narrow(1, 3, 1)? * pos_scale_m)?;
            let l22 = ((softplus(o.narrow(1, 4, 1)?)? + self.min_diag)? * pos_scale_m)?;
            let chol = Tensor::cat(&[&l11, &l21, &l22], 1)?;
            prev = (&mean / pos_scale_m)?;
            out.push((mean, chol));
        }
        let _ = OUT_DIM;
        Ok(out)
    }
}

/// Mean Gaussian NLL (nats) of per-step outputs against targets `(B, 12, 2)`; with
/// `beta > 0` each term is weighted by `det(Sigma)^(beta / 2) = (l11 l22)^beta`, detached
/// (beta-NLL; the constant `log 2 pi` is then left out of the weighted part).
pub fn nll_loss(
    out: &[(Tensor, Tensor)],
    targets: &Tensor,
    beta: f64,
) -> candle_core::Result<Tensor> {
    let mut total: Option<Tensor> = None;
    for (k, (mean, chol)) in out.iter().enumerate() {
        let y = targets.narrow(1, k, 1)?.squeeze(1)?;
        let e = (y - mean)?;
        let e1 = e.narrow(1, 0, 1)?;
        let e2 = e.narrow(1, 1, 1)?;
        let l11 = chol.narrow(1, 0, 1)?;
        let l21 = chol.narrow(1, 1, 1)?;
        let l22 = chol.narrow(1, 2, 1)?;
        let z1 = (&e1 / &l11)?;
        let z2 = ((e2 - (&l21 * &z1)?)? / &l22)?;
        let nll = ((l11.log()? + l22.log()?)? + ((z1.sqr()? + z2.sqr()?)? * 0.5)?)?;
        let nll = if beta > 0.0 {
            let wgt = (&l11 * &l22)?.powf(beta)?.detach();
            (nll * wgt)?
        } else {
            nll
        };
        let m = nll.mean_all()?;
        total = Some(match total {
            None => m,
            Some(t) => (t + m)?,
        });
    }
    let t = total.ok_or_else(|| candle_core::Error::Msg("no steps".into()))?;
    (t / PRED_LEN as f64)? + (2.0 * std::f64::consts::PI).ln()
}

/// Validation figures of one member: mean NLL (nats), ADE and FDE (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValMetrics {
    pub nll: f64,
    pub ade: f64,
    pub fde: f64,
}

/// Mean NLL (nats), ADE and FDE of the plain-Rust forward pass on prepared samples.
pub fn eval_member(
    w: &MemberWeights,
    min_diag: f64,
    data: &Prepared,
    pos_scale_m: f64,
) -> ValMetrics {
    let fast = net::FastWeights::with_min_diag(w, min_diag as f32);
    let mut total = 0.0f64;
    let mut disp = Displacements::default();
    let chunk = 2048;
    for start in (0..data.len()).step_by(chunk) {
        let end = (start + chunk).min(data.len());
        let out = net::forward_fast(
            &fast,
            &data.features[start..end],
            &(start..end)
                .map(|i| data.prior_step_m(i))
                .collect::<Vec<_>>(),
            pos_scale_m as f32,
            data.neighbours(start..end),
        );
        for (o, t) in out.iter().zip(&data.targets[start..end]) {
            for k in 0..PRED_LEN {
                let s = o[k];
                let (l11, l21, l22) = (s.chol[0] as f64, s.chol[1] as f64, s.chol[2] as f64);
                let e1 = t[k][0] as f64 - s.mean[0] as f64;
                let e2 = t[k][1] as f64 - s.mean[1] as f64;
                let z1 = e1 / l11;
                let z2 = (e2 - l21 * z1) / l22;
                total += l11.ln() + l22.ln() + 0.5 * (z1 * z1 + z2 * z2);
                disp.add(k, e1.hypot(e2));
            }
        }
    }
    let n = data.len().max(1) as f64;
    let (ade, fde) = disp.mean(data.len());
    ValMetrics {
        nll: total / (n * PRED_LEN as f64) + (2.0 * std::f64::consts::PI).ln(),
        ade,
        fde,
    }
}

/// Sums of the displacement errors over samples and steps, for ADE and FDE.
#[derive(Debug, Default)]
struct Displacements {
    ade: f64,
    fde: f64,
}

impl Displacements {
    /// The error `d` (metres) at step `k` (0-based) of one sample.
    fn add(&mut self, k: usize, d: f64) {
        self.ade += d;
        if k == PRED_LEN - 1 {
            self.fde += d;
        }
    }

    /// `(ADE, FDE)` over `samples` samples of `PRED_LEN` steps.
    fn mean(&self, samples: usize) -> (f64, f64) {
        let n = samples.max(1) as f64;
        (self.ade / (n * PRED_LEN as f64), self.fde / n)
    }
}

/// ADE and FDE (metres) of the constant-velocity prior alone on prepared samples.
pub fn cv_errors(data: &Prepared) -> (f64, f64) {
    let mut disp = Displacements::default();
    for (t, &cv) in data.targets.iter().zip(&data.cv_step_m) {
        for (k, p) in t.iter().enumerate() {
            disp.add(
                k,
                (p[0] as f64 - cv as f64 * (k + 1) as f64).hypot(p[1] as f64),
            );
        }
    }
    disp.mean(data.len())
}

/// One batch as tensors.
struct Batch {
    /// `(B, 8, 4)`.
    feats: Tensor,
    /// `(B, 1)`.
    cv: Tensor,
    /// `(B, 12, 2)`.
    targets: Tensor,
    /// Neighbour features `(B, K, NB_DIM)` and mask `(B, K)`, when the data has them.
    nb: Option<(Tensor, Tensor)>,
}

fn batch_tensors(data: &Prepared, idx: &[usize], dev: &Device) -> candle_core::Result<Batch> {
    let mut f = Vec::with_capacity(idx.len() * OBS_LEN * IN_DIM);
    let mut c = Vec::with_capacity(idx.len());
    let mut t = Vec::with_capacity(idx.len() * PRED_LEN * 2);
    let k = data.k;
    let (mut g, mut m) = (
        Vec::with_capacity(idx.len() * k * NB_DIM),
        Vec::with_capacity(idx.len() * k),
    );
    for &i in idx {
        f.extend_from_slice(&data.features[i]);
        c.push(data.prior_step_m(i));
        for p in &data.targets[i] {
            t.extend_from_slice(p);
        }
        g.extend_from_slice(&data.nb_feats[i * k * NB_DIM..(i + 1) * k * NB_DIM]);
        m.extend_from_slice(&data.nb_mask[i * k..(i + 1) * k]);
    }
    let b = idx.len();
    let nb = if k > 0 {
        Some((
            Tensor::from_vec(g, (b, k, NB_DIM), dev)?,
            Tensor::from_vec(m, (b, k), dev)?,
        ))
    } else {
        None
    };
    Ok(Batch {
        feats: Tensor::from_vec(f, (b, OBS_LEN, IN_DIM), dev)?,
        cv: Tensor::from_vec(c, (b, 1), dev)?,
        targets: Tensor::from_vec(t, (b, PRED_LEN, 2), dev)?,
        nb,
    })
}

/// Scale `grads` so that their global norm is at most `clip` (when that norm is finite);
/// returns the norm before scaling.
fn clip_gradients(
    member: &CandleMember,
    grads: &mut candle_core::backprop::GradStore,
    clip: f64,
) -> Result<f64, PredictError> {
    let mut sq = 0.0f64;
    for v in &member.vars {
        if let Some(g) = grads.get(v.as_tensor()) {
            sq += g
                .sqr()
                .and_then(|s| s.sum_all())
                .and_then(|s| s.to_scalar::<f32>())
                .map_err(ce)? as f64;
        }
    }
    let norm_g = sq.sqrt();
    if norm_g.is_finite() && norm_g > clip {
        let s = clip / norm_g;
        for v in &member.vars {
            if let Some(g) = grads.remove(v.as_tensor()) {
                grads.insert(v.as_tensor(), (g * s).map_err(ce)?);
            }
        }
    }
    Ok(norm_g)
}

/// What one member's training loop carries from epoch to epoch.
struct MemberRun<'a> {
    cfg: &'a TrainConfig,
    norm: &'a Normalisation,
    member: CandleMember,
    opt: AdamW,
    dev: Device,
    label: &'a str,
    /// The exponential moving average of the variables (`TrainConfig::weight_average`).
    average: Option<Vec<Tensor>>,
}

impl MemberRun<'_> {
    /// The line printed after each epoch.
    fn report(&self, epoch: usize, train_loss: f64, vm: &ValMetrics, start: Instant) {
        eprintln!(
            "{} epoch {epoch}: train loss {:.4}, val NLL {:.4}, val ADE/FDE {:.3}/{:.3}, lr {:.2e}, {:.0} s",
            self.label,
            train_loss,
            vm.nll,
            vm.ade,
            vm.fde,
            self.opt.learning_rate(),
            start.elapsed().as_secs_f64()
        );
    }

    /// `avg = d avg + (1 - d) w` for every variable, `d = TrainConfig::weight_average`.
    fn update_average(&mut self) -> candle_core::Result<()> {
        let d = self.cfg.weight_average;
        if let Some(avg) = &mut self.average {
            for (a, v) in avg.iter_mut().zip(&self.member.vars) {
                *a = ((&*a * d)? + (v.as_tensor() * (1.0 - d))?)?.detach();
            }
        }
        Ok(())
    }

    /// The weights validation sees: the moving average when there is one, else the variables.
    fn current_weights(&self) -> Result<MemberWeights, PredictError> {
        match &self.average {
            Some(avg) => self.member.weights_of(&avg.iter().collect::<Vec<_>>()),
            None => self.member.to_weights(),
        }
    }

    /// One pass over `order` in batches of `cfg.batch`, with a progress bar: the sum of the
    /// batch losses.
    fn epoch(
        &mut self,
        train: &Prepared,
        order: &[usize],
        epoch: usize,
    ) -> Result<f64, PredictError> {
        let batches = train.len().div_ceil(self.cfg.batch);
        let pb = ProgressBar::new(batches as u64);
        pb.set_style(
            ProgressStyle::with_template(
                "{prefix} [{elapsed_precise}] {bar:30} {pos}/{len} batches {msg}",
            )
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
        );
        pb.set_prefix(format!("{} epoch {epoch}", self.label));
        let mut sum_loss = 0.0;
        for (bi, idx) in order.chunks(self.cfg.batch).enumerate() {
            let b = batch_tensors(train, idx, &self.dev).map_err(ce)?;
            let out = self
                .member
                .forward(&b.feats, &b.cv, self.norm.pos_scale_m, b.nb.as_ref())
                .map_err(ce)?;
            let loss = nll_loss(&out, &b.targets, self.cfg.beta_nll).map_err(ce)?;
            let mut grads = loss.backward().map_err(ce)?;
            let norm_g = clip_gradients(&self.member, &mut grads, self.cfg.grad_clip)?;
            if norm_g.is_finite() {
                self.opt.step(&grads).map_err(ce)?;
                self.update_average().map_err(ce)?;
            }
            let l = loss.to_scalar::<f32>().map_err(ce)? as f64;
            sum_loss += l;
            pb.inc(1);
            if bi % 20 == 0 {
                pb.set_message(format!("loss {:.3}", sum_loss / (bi + 1) as f64));
            }
        }
        pb.finish_and_clear();
        Ok(sum_loss)
    }
}

/// Train one member; returns the best weights and the training record.
pub fn train_member(
    cfg: &TrainConfig,
    norm: &Normalisation,
    train: &Prepared,
    val: &Prepared,
    seed: u64,
    label: &str,
) -> Result<(MemberWeights, MemberMeta), PredictError> {
    let dev = Device::Cpu;
    let start = Instant::now();
    let init = init_weights(cfg.hidden, cfg.neighbours > 0, seed);
    let member = CandleMember::from_weights(&init, cfg.min_diag, &dev)?;
    let params = ParamsAdamW {
        lr: cfg.learning_rate,
        weight_decay: 0.0,
        ..Default::default()
    };
    let opt = AdamW::new(member.vars.clone(), params).map_err(ce)?;
    // a copy, not a view: the optimiser updates the variables' storage in place
    let average = if cfg.weight_average > 0.0 {
        Some(
            member
                .vars
                .iter()
                .map(|v| v.as_tensor().copy())
                .collect::<candle_core::Result<Vec<_>>>()
                .map_err(ce)?,
        )
    } else {
        None
    };
    let mut run = MemberRun {
        cfg,
        norm,
        member,
        opt,
        dev,
        label,
        average,
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x05ee_d0fb_a7c4);
    let mut order: Vec<usize> = (0..train.len()).collect();
    let mut best = (f64::INFINITY, init.clone(), 0usize, None::<ValMetrics>);
    let mut since_best = 0;
    let mut epochs_run = 0;
    let mut stopped = "max_epochs";
    let batches = train.len().div_ceil(cfg.batch);
    let (cv_ade, cv_fde) = cv_errors(val);
    eprintln!("{label}: constant velocity on the validation part: ADE/FDE {cv_ade:.3}/{cv_fde:.3}");
    for epoch in 1..=cfg.max_epochs {
        order.shuffle(&mut rng);
        let sum_loss = run.epoch(train, &order, epoch)?;
        epochs_run = epoch;
        let w = run.current_weights()?;
        let vm = eval_member(&w, cfg.min_diag, val, norm.pos_scale_m);
        let v = match cfg.early_stop {
            EarlyStop::Nll => vm.nll,
            EarlyStop::Ade => vm.ade,
        };
        run.report(epoch, sum_loss / batches.max(1) as f64, &vm, start);
        if v < best.0 {
            best = (v, w, epoch, Some(vm));
            since_best = 0;
        } else {
            since_best += 1;
            if since_best >= cfg.patience {
                stopped = "early_stopping";
                break;
            }
        }
        run.opt
            .set_learning_rate(run.opt.learning_rate() * cfg.lr_decay_per_epoch);
        if cfg.max_seconds_per_member > 0.0
            && start.elapsed().as_secs_f64() >= cfg.max_seconds_per_member
        {
            stopped = "time_cap";
            break;
        }
    }
    let (_, weights, best_epoch, best_vm) = best;
    let meta = MemberMeta {
        file: String::new(),
        sha256: String::new(),
        seed,
        epochs_run,
        best_epoch,
        best_val_nll: best_vm.map_or(f64::INFINITY, |m| m.nll),
        best_val_ade: best_vm.map(|m| m.ade),
        train_time_s: start.elapsed().as_secs_f64(),
        stopped: stopped.to_string(),
    };
    Ok((weights, meta))
}

/// Candle forward of `w` on prepared samples (for the equivalence test).
pub fn candle_forward(
    w: &MemberWeights,
    data: &Prepared,
    pos_scale_m: f64,
) -> Result<Vec<[net::StepOut; PRED_LEN]>, PredictError> {
    let dev = Device::Cpu;
    let m = CandleMember::from_weights(w, net::MIN_DIAG as f64, &dev)?;
    let idx: Vec<usize> = (0..data.len()).collect();
    let b = batch_tensors(data, &idx, &dev).map_err(ce)?;
    let out = m
        .forward(&b.feats, &b.cv, pos_scale_m, b.nb.as_ref())
        .map_err(ce)?;
    let mut res = vec![[net::StepOut::default(); PRED_LEN]; data.len()];
    for (k, (mean, chol)) in out.iter().enumerate() {
        let mv = mean.to_vec2::<f32>().map_err(ce)?;
        let cv = chol.to_vec2::<f32>().map_err(ce)?;
        for p in 0..data.len() {
            res[p][k] = net::StepOut {
                mean: [mv[p][0], mv[p][1]],
                chol: [cv[p][0], cv[p][1], cv[p][2]],
            };
        }
    }
    let _ = D::Minus1;
    Ok(res)
}

/// Train an ensemble on `split` (train part; early stopping on the val part, or on its first half
/// with `split_val`),
/// write `out/member<i>.safetensors` and `out/model.json`, and return the metadata.
/// Members are written as soon as each is trained (and `model.json` rewritten), so an
/// interrupted run keeps what is done.
pub fn train_ensemble(
    data_dir: &std::path::Path,
    split: &str,
    out: &std::path::Path,
    cfg: &TrainConfig,
    command: &str,
) -> Result<super::ModelMeta, PredictError> {
    use crate::data::Split;
    use crate::predict::eval::{ValHalf, load_samples_leaving_out};
    cfg.validate()?;
    let de = |e: crate::data::DataError| PredictError::Other(e.to_string());
    let leave_out = cfg.leave_out.as_deref();
    let train_s = load_samples_leaving_out(data_dir, split, Split::Train, leave_out).map_err(de)?;
    let val_s = if cfg.split_val {
        crate::predict::eval::load_val_half(data_dir, split, ValHalf::Stop, leave_out)
    } else {
        load_samples_leaving_out(data_dir, split, Split::Val, leave_out)
    }
    .map_err(de)?;
    let (checksums, left_out_files) = super::training_file_digests(data_dir, split, leave_out)?;
    if let Some(scene) = leave_out
        && (left_out_files == 0 || train_s.is_empty())
    {
        return Err(PredictError::Other(format!(
            "--leave-out {scene}: split {split} trains on no file of that scene"
        )));
    }
    let norm = fit_normalisation(&train_s, crate::data::ETHUCY_DT_S);
    let mut train = prepare(&train_s, &norm, cfg.cv_prior, cfg.neighbours);
    if cfg.mirror {
        train = mirrored(train);
    }
    let val = prepare(&val_s, &norm, cfg.cv_prior, cfg.neighbours);
    eprintln!(
        "{split}: {} training and {} validation samples; pos scale {:.3} m, vel scale {:.3} m/s",
        train.len(),
        val.len(),
        norm.pos_scale_m,
        norm.vel_scale_mps
    );
    std::fs::create_dir_all(out)
        .map_err(|e| PredictError::Other(format!("{}: {e}", out.display())))?;
    let mut meta = super::ModelMeta {
        format: super::MODEL_FORMAT.to_string(),
        split: split.to_string(),
        obs_len: OBS_LEN,
        pred_len: PRED_LEN,
        config: cfg.clone(),
        normalisation: norm,
        members: Vec::new(),
        data_checksums: checksums,
        command: command.to_string(),
        calibration: None,
        metrics: None,
        shrink: None,
    };
    let write_meta = |meta: &super::ModelMeta| -> Result<(), PredictError> {
        let text =
            serde_json::to_string_pretty(meta).map_err(|e| PredictError::Other(e.to_string()))?;
        std::fs::write(out.join("model.json"), text + "\n")
            .map_err(|e| PredictError::Other(format!("{}: {e}", out.display())))
    };
    for i in 0..cfg.members {
        let seed = cfg.seed + i as u64;
        let label = format!("{split} member {}/{}", i + 1, cfg.members);
        let (w, mut m) = train_member(cfg, &norm, &train, &val, seed, &label)?;
        let bytes = super::member_to_safetensors(&w).map_err(PredictError::Other)?;
        m.file = format!("member{i}.safetensors");
        m.sha256 = super::sha256_hex(&bytes);
        std::fs::write(out.join(&m.file), &bytes)
            .map_err(|e| PredictError::Other(format!("{}: {e}", out.display())))?;
        eprintln!(
            "{label}: kept epoch {} of {} ({}): val NLL {:.4}, ADE {:.3}, {:.0} s",
            m.best_epoch,
            m.epochs_run,
            m.stopped,
            m.best_val_nll,
            m.best_val_ade.unwrap_or(f64::NAN),
            m.train_time_s
        );
        meta.members.push(m);
        write_meta(&meta)?;
    }
    Ok(meta)
}
