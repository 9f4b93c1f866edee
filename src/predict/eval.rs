//! Evaluation on the ETH/UCY splits and fitting of the baseline parameters.

use std::path::Path;

use nalgebra::{Matrix2, Vector2};
use rayon::prelude::*;
use serde::Serialize;

use super::baseline::{BaselineParams, CvParams, Kalman, KalmanParams, backward_velocity};
use super::metrics::{EvalMetrics, MetricAccumulator, average, gaussian_nll};
use super::{Observation, PredictError, Predictor};
use crate::data::{
    DataError, ETHUCY_DT_S, OBS_LEN, PRED_LEN, SEQ_LEN, Split, Window, WindowSettings,
    load_split_windows,
};

/// One pedestrian window: 8 observed and 12 future positions (metres).
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub obs: [Vector2<f64>; OBS_LEN],
    pub fut: [Vector2<f64>; PRED_LEN],
    /// The window (scene and time) the sample belongs to: samples of one window are observed
    /// together, so each is the others' neighbour (see [`scene_groups`]).
    pub window: usize,
}

impl Sample {
    /// The sample of one track of window 0.
    pub fn from_track(t: &[[f64; 2]; SEQ_LEN]) -> Self {
        Self::from_track_in(t, 0)
    }
    /// The sample of one track of window `window`.
    pub fn from_track_in(t: &[[f64; 2]; SEQ_LEN], window: usize) -> Self {
        let v = |i: usize| Vector2::new(t[i][0], t[i][1]);
        Sample {
            obs: std::array::from_fn(v),
            fut: std::array::from_fn(|k| v(OBS_LEN + k)),
            window,
        }
    }
    pub fn observation(&self, id: u64, with_future: bool) -> Observation {
        Observation {
            id,
            positions: self.obs.to_vec(),
            future: with_future.then(|| self.fut.to_vec()),
        }
    }
}

/// Flatten windows into samples (window order, pedestrians by id).
pub fn samples(windows: &[Window]) -> Vec<Sample> {
    windows
        .iter()
        .enumerate()
        .flat_map(|(i, w)| w.tracks.iter().map(move |t| Sample::from_track_in(t, i)))
        .collect()
}

/// Consecutive samples of the same window, in order: what one predictor call sees (a
/// predictor with neighbours takes the other pedestrians of the call as them).
pub fn scene_groups(samples: &[Sample]) -> impl Iterator<Item = &[Sample]> {
    samples.chunk_by(|a, b| a.window == b.window)
}

/// Samples of one split part with the default window settings.
pub fn load_samples(data_dir: &Path, split: &str, part: Split) -> Result<Vec<Sample>, DataError> {
    load_samples_leaving_out(data_dir, split, part, None)
}

/// [`load_samples`] without the files of scene `leave_out` ([`crate::data::scene_of`]), for
/// models that estimate how the network transfers to a scene it has not seen.
pub fn load_samples_leaving_out(
    data_dir: &Path,
    split: &str,
    part: Split,
    leave_out: Option<&str>,
) -> Result<Vec<Sample>, DataError> {
    let windows = load_split_windows(data_dir, split, part, &WindowSettings::default())?;
    Ok(samples(&without_scene(windows, leave_out)))
}

/// `windows` less those of the files of scene `leave_out` (all of them for `None`).
fn without_scene(mut windows: Vec<Window>, leave_out: Option<&str>) -> Vec<Window> {
    if let Some(scene) = leave_out {
        windows.retain(|w| crate::data::scene_of(&w.file) != Some(scene));
    }
    windows
}

/// The two halves of a validation part: each file's windows in time order, the first half
/// selects the training epoch (early stopping), the second calibrates; the sets share at most
/// the 19 frames where the halves meet.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ValHalf {
    Stop,
    Calibrate,
}

/// The samples of one half of `split`'s val part (see [`ValHalf`]), without scene `leave_out`.
pub fn load_val_half(
    data_dir: &Path,
    split: &str,
    half: ValHalf,
    leave_out: Option<&str>,
) -> Result<Vec<Sample>, DataError> {
    let windows = without_scene(
        load_split_windows(data_dir, split, Split::Val, &WindowSettings::default())?,
        leave_out,
    );
    let mut kept = Vec::with_capacity(windows.len() / 2 + 1);
    for file in windows.chunk_by(|a, b| a.file == b.file) {
        let mut idx: Vec<usize> = (0..file.len()).collect();
        idx.sort_by_key(|&i| file[i].start_frame);
        let (first, second) = idx.split_at(file.len() / 2);
        let part = match half {
            ValHalf::Stop => first,
            ValHalf::Calibrate => second,
        };
        kept.extend(part.iter().map(|&i| file[i].clone()));
    }
    Ok(samples(&kept))
}

/// Evaluate `predictor` on `samples`, one call per window ([`scene_groups`]), in order.
pub fn evaluate(
    predictor: &dyn Predictor,
    samples: &[Sample],
) -> Result<EvalMetrics, PredictError> {
    let mut acc = MetricAccumulator::new(PRED_LEN);
    for_each_window(predictor, samples, |chunk, f| {
        for (p, s) in chunk.iter().enumerate() {
            let r = p * PRED_LEN..(p + 1) * PRED_LEN;
            acc.add(&f.mean[r.clone()], &f.cov[r], &s.fut);
        }
    })?;
    Ok(acc.finish())
}

/// `predictor`'s 12-step forecast of every window of `samples` ([`scene_groups`], one call
/// per window, the samples in order as ids 0, 1, ...), handed to `f` with the window's samples.
pub fn for_each_window(
    predictor: &dyn Predictor,
    samples: &[Sample],
    mut f: impl FnMut(&[Sample], &super::Forecast),
) -> Result<(), PredictError> {
    for chunk in scene_groups(samples) {
        let obs: Vec<Observation> = chunk
            .iter()
            .enumerate()
            .map(|(i, s)| s.observation(i as u64, true))
            .collect();
        f(chunk, &predictor.predict(&obs, PRED_LEN, ETHUCY_DT_S)?);
    }
    Ok(())
}

/// The JSON report of `crowdspec predict eval --json`.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub predictor: String,
    pub scenes: serde_json::Map<String, serde_json::Value>,
    /// Mean of the per-scene values (of the scenes evaluated).
    pub average: EvalMetrics,
}

impl EvalReport {
    pub fn new(predictor: &str, per_scene: &[(String, EvalMetrics)]) -> Self {
        let mut scenes = serde_json::Map::new();
        for (name, m) in per_scene {
            scenes.insert(
                name.clone(),
                serde_json::to_value(m).unwrap_or(serde_json::Value::Null),
            );
        }
        let ms: Vec<EvalMetrics> = per_scene.iter().map(|(_, m)| m.clone()).collect();
        EvalReport {
            predictor: predictor.to_string(),
            scenes,
            average: average(&ms),
        }
    }
}

/// Per-step covariance `E[e e^T]` of the constant-velocity error on `samples`.
pub fn fit_cv(samples: &[Sample]) -> CvParams {
    let mut sums = [[0.0f64; 3]; PRED_LEN];
    for s in samples {
        let last = s.obs[OBS_LEN - 1];
        let v = backward_velocity(&s.obs, ETHUCY_DT_S);
        for (k, sum) in sums.iter_mut().enumerate() {
            let e = s.fut[k] - (last + v * ((k + 1) as f64 * ETHUCY_DT_S));
            sum[0] += e.x * e.x;
            sum[1] += e.x * e.y;
            sum[2] += e.y * e.y;
        }
    }
    let n = samples.len().max(1) as f64;
    CvParams {
        step_cov: sums
            .iter()
            .map(|s| [s[0] / n, s[1] / n, s[2] / n])
            .collect(),
    }
}

/// Mean 12-step NLL of the Kalman forecast on `samples`.
pub fn kalman_nll(params: KalmanParams, samples: &[Sample]) -> f64 {
    let kf = Kalman::with_params(params);
    let total: f64 = samples
        .par_iter()
        .map(|s| {
            let (m, c) = kf.forecast_one(&s.obs, PRED_LEN, ETHUCY_DT_S);
            (0..PRED_LEN)
                .map(|k| gaussian_nll(&s.fut[k], &m[k], &c[k]).unwrap_or(1e6))
                .sum::<f64>()
        })
        .collect::<Vec<f64>>()
        .iter()
        .sum();
    total / (samples.len().max(1) * PRED_LEN) as f64
}

/// Fit the Kalman noise by grid search (log-spaced, then refined) minimising the mean
/// forecast NLL on every `stride`-th sample.
pub fn fit_kalman(samples: &[Sample], stride: usize) -> KalmanParams {
    let sub: Vec<Sample> = samples.iter().step_by(stride.max(1)).cloned().collect();
    let mut best = (f64::INFINITY, 1.0, 1e-2);
    let grid = |lo: f64, hi: f64, n: usize| -> Vec<f64> {
        (0..n)
            .map(|i| (lo.ln() + (hi.ln() - lo.ln()) * i as f64 / (n - 1) as f64).exp())
            .collect()
    };
    for &q in &grid(1e-3, 10.0, 13) {
        for &r in &grid(1e-6, 1e-1, 11) {
            let v = kalman_nll(
                KalmanParams {
                    accel_psd: q,
                    meas_var_m2: r,
                },
                &sub,
            );
            if v < best.0 {
                best = (v, q, r);
            }
        }
    }
    // refine around the best point
    let (_, q0, r0) = best;
    for &q in &grid(q0 / 2.2, q0 * 2.2, 7) {
        for &r in &grid(r0 / 3.2, r0 * 3.2, 7) {
            let v = kalman_nll(
                KalmanParams {
                    accel_psd: q,
                    meas_var_m2: r,
                },
                &sub,
            );
            if v < best.0 {
                best = (v, q, r);
            }
        }
    }
    KalmanParams {
        accel_psd: best.1,
        meas_var_m2: best.2,
    }
}

/// Fit all baseline parameters on `samples`.
pub fn fit_baselines(samples: &[Sample], fitted_on: &str) -> BaselineParams {
    BaselineParams {
        dt_s: ETHUCY_DT_S,
        fitted_on: fitted_on.to_string(),
        n_samples: samples.len(),
        cv: fit_cv(samples),
        kalman: fit_kalman(samples, 8),
    }
}

/// Symmetric 2x2 from `[xx, xy, yy]`.
pub fn sym2(c: [f64; 3]) -> Matrix2<f64> {
    Matrix2::new(c[0], c[1], c[1], c[2])
}
