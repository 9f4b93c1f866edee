//! Baseline predictors: constant velocity with a fitted per-step Gaussian, a
//! constant-velocity Kalman filter with fitted noise, and the ground-truth oracle.
//!
//! Their fitted parameters live in `models/baselines.json` (compiled into the crate, so
//! these predictors need no data directory and no files at run time). The file is produced by
//! `crowdspec predict fit-baselines --out models/baselines.json`, which fits one parameter set
//! per split on that split's training part and one, `all`, on `ethucy/raw/train` (the temporal
//! training parts of all eight scenes), used by scenarios.

use std::collections::BTreeMap;

use nalgebra::{Matrix2, Matrix4, Vector2, Vector4};
use serde::{Deserialize, Serialize};

use super::{Forecast, Observation, PredictError, Predictor};

/// The shipped baseline parameters (see the module documentation).
pub const SHIPPED_BASELINES_JSON: &str = include_str!("../../models/baselines.json");

/// Fitted parameters of all baselines for one training set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselineParams {
    /// Grid step the parameters were fitted on (0.4 s).
    pub dt_s: f64,
    /// Training files, for provenance.
    pub fitted_on: String,
    /// Number of training samples (pedestrian windows) used.
    pub n_samples: usize,
    pub cv: CvParams,
    pub kalman: KalmanParams,
}

/// Constant-velocity Gaussian: the covariance of the CV error at step `k` (time `k * dt_s`),
/// `[xx, xy, yy]` in m^2, `step_cov[k - 1]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CvParams {
    pub step_cov: Vec<[f64; 3]>,
}

/// Constant-velocity Kalman filter: white-noise acceleration with spectral density
/// `accel_psd` (m^2/s^3, per axis) and position measurement variance `meas_var_m2`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct KalmanParams {
    pub accel_psd: f64,
    pub meas_var_m2: f64,
}

/// `models/baselines.json`: parameters per split name (`eth` ... `zara2`, `all`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BaselinesFile {
    pub command: String,
    pub splits: BTreeMap<String, BaselineParams>,
}

impl BaselinesFile {
    pub fn shipped() -> Result<Self, PredictError> {
        serde_json::from_str(SHIPPED_BASELINES_JSON)
            .map_err(|e| PredictError::Other(format!("models/baselines.json: {e}")))
    }
    pub fn get(&self, split: &str) -> Result<&BaselineParams, PredictError> {
        self.splits.get(split).ok_or_else(|| {
            PredictError::Other(format!("no baseline parameters for split `{split}`"))
        })
    }
}

/// Checked history of one observation.
pub(crate) fn history(o: &Observation) -> Result<&[Vector2<f64>], PredictError> {
    if o.positions.is_empty() {
        return Err(PredictError::EmptyHistory { id: o.id });
    }
    if o.positions.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(PredictError::NonFinite { id: o.id });
    }
    Ok(&o.positions)
}

fn check_request(steps: usize, dt_s: f64) -> Result<(), PredictError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(PredictError::Other(format!(
            "dt_s must be positive and finite, got {dt_s}"
        )));
    }
    if steps == 0 {
        return Err(PredictError::Other("steps must be at least 1".into()));
    }
    Ok(())
}

/// Backward-difference velocity (m/s) from the last two positions; zero with one position.
pub fn backward_velocity(h: &[Vector2<f64>], dt_s: f64) -> Vector2<f64> {
    if h.len() < 2 {
        Vector2::zeros()
    } else {
        (h[h.len() - 1] - h[h.len() - 2]) / dt_s
    }
}

fn sym(c: [f64; 3]) -> Matrix2<f64> {
    Matrix2::new(c[0], c[1], c[1], c[2])
}

/// Constant velocity: mean `p_last + v * t` with the backward-difference velocity, and the
/// fitted error covariance of its step. At a time `t` between fitted step times the covariance
/// is interpolated linearly (zero at `t = 0`); beyond the last fitted step it grows as `t^2`.
#[derive(Debug, Clone)]
pub struct ConstantVelocity {
    params: CvParams,
    fit_dt_s: f64,
}

impl ConstantVelocity {
    pub fn new(params: &BaselineParams) -> Result<Self, PredictError> {
        if params.cv.step_cov.is_empty() {
            return Err(PredictError::Other("cv: no fitted step covariance".into()));
        }
        Ok(ConstantVelocity {
            params: params.cv.clone(),
            fit_dt_s: params.dt_s,
        })
    }

    /// Covariance of the forecast `t_s` seconds ahead.
    pub fn cov_at_time(&self, t_s: f64) -> Matrix2<f64> {
        let c = &self.params.step_cov;
        let x = t_s / self.fit_dt_s; // in fitted steps
        let n = c.len() as f64;
        if x >= n {
            return sym(c[c.len() - 1]) * (x / n).powi(2);
        }
        let lo = x.floor() as usize; // 0..n-1
        let frac = x - lo as f64;
        let a = if lo == 0 {
            Matrix2::zeros()
        } else {
            sym(c[lo - 1])
        };
        let b = sym(c[lo]);
        a * (1.0 - frac) + b * frac
    }
}

impl Predictor for ConstantVelocity {
    fn name(&self) -> &str {
        "cv"
    }
    fn predict(
        &self,
        observations: &[Observation],
        steps: usize,
        dt_s: f64,
    ) -> Result<Forecast, PredictError> {
        check_request(steps, dt_s)?;
        let covs: Vec<Matrix2<f64>> = (1..=steps)
            .map(|k| self.cov_at_time(k as f64 * dt_s))
            .collect();
        let mut mean = Vec::with_capacity(observations.len() * steps);
        let mut cov = Vec::with_capacity(observations.len() * steps);
        for o in observations {
            let h = history(o)?;
            let last = h[h.len() - 1];
            let v = backward_velocity(h, dt_s);
            for (k, c) in covs.iter().enumerate() {
                mean.push(last + v * ((k + 1) as f64 * dt_s));
                cov.push(*c);
            }
        }
        Ok(Forecast::new(
            dt_s,
            steps,
            observations.iter().map(|o| o.id).collect(),
            mean,
            cov,
        ))
    }
}

/// Constant-velocity Kalman filter per pedestrian (state `[x, y, vx, vy]`), run over the
/// whole history, then propagated. Initialised from the first two positions
/// (`v = (p1 - p0) / dt`, the two-point covariance); with one position the velocity is zero
/// with variance 1 (m/s)^2. The forecast covariance is that of the future *measured*
/// position: the state's position covariance plus the measurement variance.
#[derive(Debug, Clone)]
pub struct Kalman {
    params: KalmanParams,
}

impl Kalman {
    pub fn new(params: &BaselineParams) -> Result<Self, PredictError> {
        Self::new_with(params.kalman)
    }

    /// A filter with the given noise (both must be positive and finite).
    pub fn new_with(p: KalmanParams) -> Result<Self, PredictError> {
        if !(p.accel_psd > 0.0
            && p.meas_var_m2 > 0.0
            && p.accel_psd.is_finite()
            && p.meas_var_m2.is_finite())
        {
            return Err(PredictError::Other(
                "kalman: noise parameters must be positive".into(),
            ));
        }
        Ok(Kalman { params: p })
    }

    pub fn with_params(params: KalmanParams) -> Self {
        Kalman { params }
    }

    fn transition(dt: f64, q: f64) -> (Matrix4<f64>, Matrix4<f64>) {
        #[rustfmt::skip]
        let f = Matrix4::new(
            1.0, 0.0, dt, 0.0,
            0.0, 1.0, 0.0, dt,
            0.0, 0.0, 1.0, 0.0,
            0.0, 0.0, 0.0, 1.0,
        );
        let (d3, d2, d1) = (dt.powi(3) / 3.0, dt.powi(2) / 2.0, dt);
        #[rustfmt::skip]
        let qm = Matrix4::new(
            d3, 0.0, d2, 0.0,
            0.0, d3, 0.0, d2,
            d2, 0.0, d1, 0.0,
            0.0, d2, 0.0, d1,
        ) * q;
        (f, qm)
    }

    /// Filter one history and return the forecast means and covariances.
    pub fn forecast_one(
        &self,
        h: &[Vector2<f64>],
        steps: usize,
        dt_s: f64,
    ) -> (Vec<Vector2<f64>>, Vec<Matrix2<f64>>) {
        let r = self.params.meas_var_m2;
        let (f, qm) = Self::transition(dt_s, self.params.accel_psd);
        let (mut x, mut p, start) = if h.len() >= 2 {
            let v = (h[1] - h[0]) / dt_s;
            let cv = r / dt_s;
            let vv = 2.0 * r / (dt_s * dt_s);
            #[rustfmt::skip]
            let p = Matrix4::new(
                r, 0.0, cv, 0.0,
                0.0, r, 0.0, cv,
                cv, 0.0, vv, 0.0,
                0.0, cv, 0.0, vv,
            );
            (Vector4::new(h[1].x, h[1].y, v.x, v.y), p, 2)
        } else {
            (
                Vector4::new(h[0].x, h[0].y, 0.0, 0.0),
                Matrix4::from_diagonal(&Vector4::new(r, r, 1.0, 1.0)),
                1,
            )
        };
        for z in &h[start..] {
            x = f * x;
            p = f * p * f.transpose() + qm;
            // update with H = [I 0]
            let s = p.fixed_view::<2, 2>(0, 0) + Matrix2::identity() * r;
            let s_inv = s.try_inverse().unwrap_or_else(Matrix2::zeros);
            let k = p.fixed_view::<4, 2>(0, 0) * s_inv;
            let innov = z - Vector2::new(x[0], x[1]);
            x += k * innov;
            let kh = {
                let mut m = Matrix4::zeros();
                m.fixed_view_mut::<4, 2>(0, 0).copy_from(&k);
                m
            };
            p = (Matrix4::identity() - kh) * p;
            p = (p + p.transpose()) * 0.5;
        }
        let mut means = Vec::with_capacity(steps);
        let mut covs = Vec::with_capacity(steps);
        for _ in 0..steps {
            x = f * x;
            p = f * p * f.transpose() + qm;
            means.push(Vector2::new(x[0], x[1]));
            let pc: Matrix2<f64> = p.fixed_view::<2, 2>(0, 0).into();
            covs.push((pc + pc.transpose()) * 0.5 + Matrix2::identity() * r);
        }
        (means, covs)
    }
}

impl Predictor for Kalman {
    fn name(&self) -> &str {
        "kalman"
    }
    fn predict(
        &self,
        observations: &[Observation],
        steps: usize,
        dt_s: f64,
    ) -> Result<Forecast, PredictError> {
        check_request(steps, dt_s)?;
        let mut mean = Vec::with_capacity(observations.len() * steps);
        let mut cov = Vec::with_capacity(observations.len() * steps);
        for o in observations {
            let (m, c) = self.forecast_one(history(o)?, steps, dt_s);
            mean.extend(m);
            cov.extend(c);
        }
        Ok(Forecast::new(
            dt_s,
            steps,
            observations.iter().map(|o| o.id).collect(),
            mean,
            cov,
        ))
    }
}

/// Ground truth with zero covariance (an upper bound). Needs `Observation::future`; when the
/// recorded future is shorter than the horizon (the pedestrian leaves the recording) its last
/// position is held.
#[derive(Debug, Clone, Default)]
pub struct Oracle;

impl Predictor for Oracle {
    fn name(&self) -> &str {
        "oracle"
    }
    fn predict(
        &self,
        observations: &[Observation],
        steps: usize,
        dt_s: f64,
    ) -> Result<Forecast, PredictError> {
        check_request(steps, dt_s)?;
        let mut mean = Vec::with_capacity(observations.len() * steps);
        for o in observations {
            let h = history(o)?;
            let fut = o
                .future
                .as_ref()
                .ok_or(PredictError::NoFuture { id: o.id })?;
            if fut.iter().any(|p| !p.iter().all(|v| v.is_finite())) {
                return Err(PredictError::NonFinite { id: o.id });
            }
            let hold = fut.last().copied().unwrap_or(h[h.len() - 1]);
            for k in 0..steps {
                mean.push(fut.get(k).copied().unwrap_or(hold));
            }
        }
        let cov = vec![Matrix2::zeros(); mean.len()];
        let ids = observations.iter().map(|o| o.id).collect();
        Ok(Forecast::new(dt_s, steps, ids, mean, cov))
    }
}
