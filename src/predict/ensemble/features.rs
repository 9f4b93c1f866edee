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

use super::Normalisation;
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

/// Feature width per neighbour (see [`neighbour_features`]).
pub const NB_DIM: usize = 8;

/// The other pedestrians of a scene at the last observed step, as the social input of one
/// pedestrian: the `k` nearest (by distance, nearest first), each as
/// `[qx, qy, vx, vy, rx, ry, d, 0.5 / (d + 0.5)]` in the pedestrian's canonical frame
/// `c`: relative position `q` and distance `d` over `pos_scale_m`, the neighbour's velocity
/// `v` and the relative velocity `r = v - v_self` over `vel_scale_mps` (the `0.5 m` of the
/// last entry is in metres). `others` are world-frame `(position, velocity)` pairs. Returns
/// `k * NB_DIM` features and `k` mask entries (1 for a neighbour, 0 for padding).
pub fn neighbour_features(
    c: &Canonical,
    others: &[(Vector2<f64>, Vector2<f64>)],
    k: usize,
    pos_scale_m: f64,
    vel_scale_mps: f64,
) -> (Vec<f32>, Vec<f32>) {
    let inv = c.rot.transpose();
    let v_self = c.rot * Vector2::new(c.speed_mps, 0.0);
    let mut near: Vec<(f64, usize)> = others
        .iter()
        .enumerate()
        .filter(|(_, (p, v))| p.iter().chain(v.iter()).all(|x| x.is_finite()))
        .map(|(i, (p, _))| ((p - c.origin).norm(), i))
        .collect();
    near.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut feats = vec![0f32; k * NB_DIM];
    let mut mask = vec![0f32; k];
    for (slot, &(d, i)) in near.iter().take(k).enumerate() {
        let (p, v) = others[i];
        let q = inv * (p - c.origin);
        let vn = inv * v;
        let r = inv * (v - v_self);
        let f = &mut feats[slot * NB_DIM..(slot + 1) * NB_DIM];
        f[0] = (q.x / pos_scale_m) as f32;
        f[1] = (q.y / pos_scale_m) as f32;
        f[2] = (vn.x / vel_scale_mps) as f32;
        f[3] = (vn.y / vel_scale_mps) as f32;
        f[4] = (r.x / vel_scale_mps) as f32;
        f[5] = (r.y / vel_scale_mps) as f32;
        f[6] = (d / pos_scale_m) as f32;
        f[7] = (0.5 / (d + 0.5)) as f32;
        mask[slot] = 1.0;
    }
    (feats, mask)
}

/// Last position and backward-difference velocity of a (non-empty) history sampled every
/// `dt_s` (zero velocity for a single position): what [`neighbour_features`] takes.
pub fn last_state(h: &[Vector2<f64>], dt_s: f64) -> (Vector2<f64>, Vector2<f64>) {
    let p = h[h.len() - 1];
    let v = if h.len() >= 2 {
        (p - h[h.len() - 2]) / dt_s
    } else {
        Vector2::zeros()
    };
    (p, v)
}

/// The neighbour input of every pedestrian of one scene: the others' last states (see
/// [`neighbour_features`]), flattened: `histories` (non-empty each) were observed up to the
/// same instant and `canon[p]` is history `p`'s canonical frame.
pub fn scene_neighbours(
    histories: &[&[Vector2<f64>]],
    canon: &[Canonical],
    k: usize,
    n: &Normalisation,
) -> (Vec<f32>, Vec<f32>) {
    let states: Vec<_> = histories.iter().map(|h| last_state(h, n.dt_s)).collect();
    let mut feats = Vec::with_capacity(histories.len() * k * NB_DIM);
    let mut mask = Vec::with_capacity(histories.len() * k);
    let mut others = Vec::with_capacity(states.len());
    for (p, c) in canon.iter().enumerate() {
        others.clear();
        others.extend(
            states
                .iter()
                .enumerate()
                .filter(|&(q, _)| q != p)
                .map(|(_, s)| *s),
        );
        let (f, m) = neighbour_features(c, &others, k, n.pos_scale_m, n.vel_scale_mps);
        feats.extend(f);
        mask.extend(m);
    }
    (feats, mask)
}
