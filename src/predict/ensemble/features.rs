//! Input preparation shared by training (candle) and inference (plain Rust).
//!
//! A history is first brought to exactly [`OBS_LEN`] positions (the last 8; a shorter one is
//! extended backwards at its first velocity, or repeated when it has one position), then
//! expressed in a *canonical frame*: origin at the last observed position, x axis along the
//! last backward-difference velocity (no rotation when the pedestrian stands, speed below
//! 1 cm/s). The network sees `[x, y, u, v]` per step: positions divided by `pos_scale_m`,
//! backward-difference velocities (the first step copies the second's) divided by
//! `vel_scale_mps`. Predictions are rotated back to the world frame.

use nalgebra::{Matrix2, Vector2};

use crate::data::OBS_LEN;

/// Feature width per observed step.
pub const IN_DIM: usize = 4;

/// A history in the canonical frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Canonical {
    /// World position of the canonical origin (the last observation).
    pub origin: Vector2<f64>,
    /// Rotation canonical -> world.
    pub rot: Matrix2<f64>,
    /// Last backward-difference speed, m/s (the constant-velocity prior runs along +x).
    pub speed_mps: f64,
    /// `OBS_LEN * IN_DIM` network inputs.
    pub features: [f32; OBS_LEN * IN_DIM],
}

impl Canonical {
    pub fn to_world(&self, p: Vector2<f64>) -> Vector2<f64> {
        self.origin + self.rot * p
    }
    pub fn cov_to_world(&self, c: Matrix2<f64>) -> Matrix2<f64> {
        self.rot * c * self.rot.transpose()
    }
}

/// Exactly `OBS_LEN` positions (see the module documentation). `h` must be non-empty.
pub fn pad_history(h: &[Vector2<f64>]) -> [Vector2<f64>; OBS_LEN] {
    if h.len() >= OBS_LEN {
        return std::array::from_fn(|i| h[h.len() - OBS_LEN + i]);
    }
    let missing = OBS_LEN - h.len();
    let step = if h.len() >= 2 {
        h[1] - h[0]
    } else {
        Vector2::zeros()
    };
    std::array::from_fn(|i| {
        if i < missing {
            h[0] - step * (missing - i) as f64
        } else {
            h[i - missing]
        }
    })
}

/// Canonical frame and features of a (non-empty, finite) history sampled every `dt_s`.
pub fn canonicalise(
    h: &[Vector2<f64>],
    dt_s: f64,
    pos_scale_m: f64,
    vel_scale_mps: f64,
) -> Canonical {
    let p = pad_history(h);
    let origin = p[OBS_LEN - 1];
    let v_last = (p[OBS_LEN - 1] - p[OBS_LEN - 2]) / dt_s;
    let speed = v_last.norm();
    let (c, s) = if speed > 0.01 {
        (v_last.x / speed, v_last.y / speed)
    } else {
        (1.0, 0.0)
    };
    let rot = Matrix2::new(c, -s, s, c);
    let inv = rot.transpose();
    let mut features = [0f32; OBS_LEN * IN_DIM];
    for t in 0..OBS_LEN {
        let q = inv * (p[t] - origin);
        let v = if t == 0 {
            inv * (p[1] - p[0]) / dt_s
        } else {
            inv * (p[t] - p[t - 1]) / dt_s
        };
        features[t * IN_DIM] = (q.x / pos_scale_m) as f32;
        features[t * IN_DIM + 1] = (q.y / pos_scale_m) as f32;
        features[t * IN_DIM + 2] = (v.x / vel_scale_mps) as f32;
        features[t * IN_DIM + 3] = (v.y / vel_scale_mps) as f32;
    }
    Canonical {
        origin,
        rot,
        speed_mps: speed,
        features,
    }
}
