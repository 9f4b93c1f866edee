//! The deep ensemble: combination, file format checks, forward-pass equivalence, invariants.
use std::collections::BTreeMap;

use crowdspec::predict::ensemble::{
    Calibration, Ensemble, MODEL_FORMAT, MemberMeta, MemberWeights, ModelMeta, Normalisation,
    TrainConfig, combine, write_model,
};
use crowdspec::predict::{Observation, Predictor};
use nalgebra::{Matrix2, Vector2};
use proptest::prelude::*;

fn meta(members: usize) -> ModelMeta {
    ModelMeta {
        format: MODEL_FORMAT.into(),
        split: "zara1".into(),
        obs_len: 8,
        pred_len: 12,
        config: TrainConfig {
            hidden: 16,
            ..TrainConfig::default()
        },
        normalisation: Normalisation {
            dt_s: 0.4,
            pos_scale_m: 1.2,
            vel_scale_mps: 0.7,
        },
        members: (0..members)
            .map(|i| MemberMeta {
                file: String::new(),
                sha256: String::new(),
                seed: i as u64,
                epochs_run: 0,
                best_epoch: 0,
                best_val_nll: 0.0,
                best_val_ade: None,
                train_time_s: 0.0,
                stopped: "test".into(),
            })
            .collect(),
        data_checksums: BTreeMap::new(),
        command: "test fixture".into(),
        calibration: Some(Calibration {
            level: 0.95,
            n_samples: 1,
            source: "test".into(),
            step_scale: vec![2.0; 12],
        }),
        metrics: None,
        shrink: None,
    }
}

fn fixture_model() -> (tempfile::TempDir, Vec<MemberWeights>) {
    let dir = tempfile::tempdir().expect("temp dir");
    let members: Vec<MemberWeights> = (0..3).map(|i| MemberWeights::random(16, 10 + i)).collect();
    write_model(dir.path(), meta(3), &members).expect("writes");
    (dir, members)
}

fn walk(id: u64, v: Vector2<f64>, n: usize) -> Observation {
    Observation {
        id,
        positions: (0..n)
            .map(|i| Vector2::new(1.0, 2.0) + v * (i as f64 * 0.4))
            .collect(),
        future: None,
    }
}

#[test]
fn combination_matches_hand_computed_moments() {
    let members = [
        (Vector2::new(0.0, 0.0), Matrix2::new(1.0, 0.0, 0.0, 1.0)),
        (Vector2::new(2.0, 0.0), Matrix2::new(3.0, 1.0, 1.0, 2.0)),
        (Vector2::new(1.0, 3.0), Matrix2::new(2.0, -1.0, -1.0, 3.0)),
    ];
    let (mu, cov, alea, epi) = combine(&members);
    assert!((mu - Vector2::new(1.0, 1.0)).norm() < 1e-12);
    // aleatoric: mean of covariances
    assert!((alea - Matrix2::new(2.0, 0.0, 0.0, 2.0)).norm() < 1e-12);
    // epistemic: deviations (-1,-1), (1,-1), (0,2): sum of outer products / 3
    let epi_hand = Matrix2::new(2.0, 0.0, 0.0, 6.0) / 3.0;
    assert!((epi - epi_hand).norm() < 1e-12);
    assert!((cov - (alea + epi_hand)).norm() < 1e-12);
    // equals the 1-D mixture formula per axis: mean(sigma^2 + mu^2) - mu*^2
    let var_x = (1.0 + 3.0 + 2.0 + 0.0 + 4.0 + 1.0) / 3.0 - 1.0;
    assert!((cov[(0, 0)] - var_x).abs() < 1e-12);
}

#[test]
fn ensemble_forecast_parts_add_up_and_calibration_scales() {
    let (dir, _) = fixture_model();
    let raw = Ensemble::load(dir.path(), false).expect("loads");
    let cal = Ensemble::load(dir.path(), true).expect("loads calibrated");
    let obs = [
        walk(1, Vector2::new(1.0, 0.2), 8),
        walk(2, Vector2::zeros(), 1),
    ];
    let f = raw.predict(&obs, 14, 0.4).expect("predicts");
    let g = cal.predict(&obs, 14, 0.4).expect("predicts");
    let (a, e) = (f.aleatoric.as_ref().unwrap(), f.epistemic.as_ref().unwrap());
    for i in 0..f.cov.len() {
        assert!((f.cov[i] - (a[i] + e[i])).norm() < 1e-12);
        assert!((g.cov[i] - f.cov[i] * 2.0).norm() < 1e-9 * (1.0 + f.cov[i].norm()));
        assert_eq!(f.mean[i], g.mean[i]);
    }
    assert_eq!(f.mean.len(), 2 * 14);
    assert!(raw.predict(&obs, 12, 0.5).is_err(), "trained at 0.4 s only");
}

/// With a zero output layer the network's correction is zero, so the mean is the prior: the
/// constant-velocity extrapolation with `cv_prior`, the last observed position without it.
#[test]
fn zero_output_layer_predicts_the_prior_with_and_without_constant_velocity() {
    let v = Vector2::new(1.0, 0.2);
    let obs = [walk(1, v, 8), walk(2, Vector2::new(-0.5, 0.7), 5)];
    for cv_prior in [true, false] {
        let dir = tempfile::tempdir().expect("temp dir");
        let members: Vec<MemberWeights> = (0..3)
            .map(|i| {
                let mut w = MemberWeights::random(16, 20 + i);
                w.out_w.iter_mut().for_each(|x| *x = 0.0);
                w.out_b.iter_mut().for_each(|x| *x = 0.0);
                w
            })
            .collect();
        let mut m = meta(3);
        m.config.cv_prior = cv_prior;
        write_model(dir.path(), m, &members).expect("writes");
        let e = Ensemble::load(dir.path(), false).expect("loads");
        let f = e.predict(&obs, 12, 0.4).expect("predicts");
        for (p, o) in obs.iter().enumerate() {
            let last = *o.positions.last().unwrap();
            let n = o.positions.len();
            let vel = (o.positions[n - 1] - o.positions[n - 2]) / 0.4;
            for k in 0..12 {
                let want = if cv_prior {
                    last + vel * (0.4 * (k + 1) as f64)
                } else {
                    last
                };
                let got = f.mean[p * 12 + k];
                assert!(
                    (got - want).norm() < 1e-4,
                    "cv_prior {cv_prior}, pedestrian {p}, step {k}: {got:?} vs {want:?}"
                );
            }
        }
    }
}

#[test]
fn evaluation_refuses_a_model_of_another_split() {
    let (dir, _) = fixture_model();
    let e = Ensemble::load(dir.path(), false).expect("loads");
    assert!(e.ensure_held_out("zara1").is_ok(), "its own split");
    let err = e
        .ensure_held_out("eth")
        .expect_err("eth is in zara1's training data");
    let msg = err.to_string();
    assert!(
        msg.contains("trained for split `zara1`") && msg.contains("`eth` test scene"),
        "{msg}"
    );
}

#[test]
fn loading_rejects_mismatched_files() {
    let (dir, members) = fixture_model();
    // metadata says hidden 32: every shape mismatches
    let mut m = meta(3);
    m.config.hidden = 32;
    let other = tempfile::tempdir().expect("temp dir");
    write_model(other.path(), m, &members).expect("writes");
    let msg = Ensemble::load(other.path(), false).unwrap_err().to_string();
    assert!(msg.contains("shape"), "{msg}");
    // a changed file fails its checksum
    std::fs::write(dir.path().join("member1.safetensors"), b"garbage").expect("write");
    let msg = Ensemble::load(dir.path(), false).unwrap_err().to_string();
    assert!(msg.contains("SHA-256"), "{msg}");
    // wrong format string
    let mut m = meta(3);
    m.format = "something-else".into();
    let third = tempfile::tempdir().expect("temp dir");
    write_model(third.path(), m, &members).expect("writes");
    let msg = Ensemble::load(third.path(), false).unwrap_err().to_string();
    assert!(msg.contains("format"), "{msg}");
}

#[cfg(feature = "train")]
#[test]
fn hand_written_forward_equals_candle() {
    // 64: the shipped size; 10: a size that is not a multiple of the SIMD tiles, so every
    // remainder path of the hand-written kernels runs too
    for hidden in [64, 10] {
        forward_equals_candle(hidden);
    }
}

#[cfg(feature = "train")]
fn forward_equals_candle(hidden: usize) {
    use crowdspec::predict::ensemble::net::forward;
    use crowdspec::predict::ensemble::train::{candle_forward, prepare};
    use crowdspec::predict::eval::Sample;
    let w = MemberWeights::random(hidden, 3);
    let norm = meta(1).normalisation;
    let samples: Vec<Sample> = (0..37)
        .map(|i| {
            let a = i as f64 * 0.37;
            let v = Vector2::new(a.cos(), a.sin()) * (0.2 + 0.05 * i as f64);
            let t: [[f64; 2]; 20] = std::array::from_fn(|k| {
                let p = v * (k as f64 * 0.4) + Vector2::new(0.1 * (k as f64 * a).sin(), 0.0);
                [p.x, p.y]
            });
            Sample::from_track(&t)
        })
        .collect();
    let data = prepare(&samples, &norm, true, 0);
    let plain = forward(
        &w,
        &data.features,
        &data.cv_step_m,
        norm.pos_scale_m as f32,
        None,
    );
    let cand = candle_forward(&w, &data, norm.pos_scale_m).expect("candle runs");
    let mut max_diff = 0f32;
    for (a, b) in plain.iter().zip(&cand) {
        for k in 0..12 {
            for j in 0..2 {
                max_diff = max_diff.max((a[k].mean[j] - b[k].mean[j]).abs());
            }
            for j in 0..3 {
                max_diff = max_diff.max((a[k].chol[j] - b[k].chol[j]).abs());
            }
        }
    }
    assert!(
        max_diff < 1e-4,
        "hidden {hidden}: max difference {max_diff}"
    );
}

/// With the social encoder, the hand-written forward pass (neighbour offsets in plain loops)
/// equals candle's (masked max-pool) on windows of 1 to 5 pedestrians with 4 neighbour slots
/// (so some slots are padding), and the neighbours change the forecast (the social path is
/// not dead).
#[cfg(feature = "train")]
#[test]
fn hand_written_forward_with_neighbours_equals_candle() {
    use crowdspec::predict::ensemble::net::forward;
    use crowdspec::predict::ensemble::train::{candle_forward, prepare};
    use crowdspec::predict::eval::Sample;
    let w = MemberWeights::random_with(16, true, 5);
    let norm = meta(1).normalisation;
    let mut samples = Vec::new();
    for win in 0..6usize {
        for j in 0..(win % 5 + 1) {
            let a = (win * 7 + j) as f64 * 0.61;
            let v = Vector2::new(a.cos(), a.sin()) * (0.4 + 0.1 * j as f64);
            let o = Vector2::new(j as f64 * 0.8, (win as f64 * 1.3).sin());
            let t: [[f64; 2]; 20] = std::array::from_fn(|k| {
                let p = o + v * (k as f64 * 0.4);
                [p.x, p.y]
            });
            samples.push(Sample::from_track_in(&t, win));
        }
    }
    let data = prepare(&samples, &norm, true, 4);
    assert_eq!(
        data.nb_mask.iter().sum::<f32>(),
        40.0,
        "neighbour pairs of windows of 1..5"
    );
    let n = data.len();
    let ps = norm.pos_scale_m as f32;
    let plain = forward(
        &w,
        &data.features,
        &data.cv_step_m,
        ps,
        data.neighbours(0..n),
    );
    let alone = forward(&w, &data.features, &data.cv_step_m, ps, None);
    let cand = candle_forward(&w, &data, norm.pos_scale_m).expect("candle runs");
    let (mut max_diff, mut social) = (0f32, 0f32);
    for ((a, b), c) in plain.iter().zip(&cand).zip(&alone) {
        for k in 0..12 {
            for j in 0..2 {
                max_diff = max_diff.max((a[k].mean[j] - b[k].mean[j]).abs());
                social = social.max((a[k].mean[j] - c[k].mean[j]).abs());
            }
            for j in 0..3 {
                max_diff = max_diff.max((a[k].chol[j] - b[k].chol[j]).abs());
            }
        }
    }
    assert!(max_diff < 1e-4, "max difference {max_diff}");
    assert!(social > 1e-4, "the neighbours moved no mean (by {social})");
}

/// The neighbour features of a known scene: a pedestrian walking north at 1 m/s, a neighbour
/// 2 m ahead walking south and one 1 m to its right standing; the nearest comes first, in the
/// walker's frame (x ahead, y to the left), and the third slot is padding.
#[test]
fn neighbour_features_are_in_the_walkers_frame_nearest_first() {
    use crowdspec::predict::ensemble::features::{canonicalise, neighbour_features};
    let h: Vec<Vector2<f64>> = (0..8).map(|i| Vector2::new(0.0, 0.4 * i as f64)).collect();
    let c = canonicalise(&h, 0.4, 1.0, 1.0);
    let me = h[7];
    let others = [
        (me + Vector2::new(0.0, 2.0), Vector2::new(0.0, -1.0)),
        (me + Vector2::new(1.0, 0.0), Vector2::zeros()),
    ];
    let (f, m) = neighbour_features(&c, &others, 3, 1.0, 1.0);
    assert_eq!(m, vec![1.0, 1.0, 0.0]);
    let want: [[f64; 8]; 2] = [
        // to the right (world +x) is canonical -y; standing, so relative velocity -v_self
        [0.0, -1.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.5 / 1.5],
        // ahead, coming towards: velocity -1 along x, relative -2
        [2.0, 0.0, -1.0, 0.0, -2.0, 0.0, 2.0, 0.5 / 2.5],
    ];
    for (slot, w) in want.iter().enumerate() {
        for (d, &x) in w.iter().enumerate() {
            let got = f64::from(f[slot * 8 + d]);
            assert!(
                (got - x).abs() < 1e-6,
                "slot {slot} feature {d}: {got}, want {x}"
            );
        }
    }
    assert!(f[16..].iter().all(|&x| x == 0.0), "padding is zero");
}

#[cfg(feature = "train")]
fn straight_samples(n: usize) -> Vec<crowdspec::predict::eval::Sample> {
    use crowdspec::predict::eval::Sample;
    (0..n)
        .map(|i| {
            let a = i as f64 * 0.9;
            let v = Vector2::new(a.cos(), a.sin()) * (0.5 + 0.1 * i as f64);
            let t: [[f64; 2]; 20] = std::array::from_fn(|k| {
                let p = Vector2::new(1.0, -2.0) + v * (k as f64 * 0.4);
                [p.x, p.y]
            });
            Sample::from_track(&t)
        })
        .collect()
}

#[cfg(feature = "train")]
#[test]
fn constant_velocity_reference_of_training_is_exact_on_straight_walks() {
    use crowdspec::predict::ensemble::train::{cv_errors, prepare};
    let data = prepare(&straight_samples(9), &meta(1).normalisation, true, 0);
    let (ade, fde) = cv_errors(&data);
    assert!(ade < 1e-5 && fde < 1e-5, "ADE {ade}, FDE {fde}");
}

#[cfg(feature = "train")]
#[test]
fn mirrored_windows_flip_the_lateral_axis() {
    use crowdspec::predict::ensemble::train::{mirrored, prepare};
    let mut samples = straight_samples(3);
    // give the first window a lateral component in the canonical frame
    samples[0].fut[5].y += 0.3;
    let data = prepare(&samples, &meta(1).normalisation, true, 0);
    let m = mirrored(data.clone());
    assert_eq!(m.len(), 2 * data.len());
    for i in 0..data.len() {
        let (a, b) = (&data, &m);
        let j = data.len() + i;
        assert_eq!(b.cv_step_m[j], a.cv_step_m[i]);
        for t in 0..8 {
            assert_eq!(b.features[j][4 * t], a.features[i][4 * t]);
            assert_eq!(b.features[j][4 * t + 1], -a.features[i][4 * t + 1]);
            assert_eq!(b.features[j][4 * t + 2], a.features[i][4 * t + 2]);
            assert_eq!(b.features[j][4 * t + 3], -a.features[i][4 * t + 3]);
        }
        for k in 0..12 {
            assert_eq!(b.targets[j][k], [a.targets[i][k][0], -a.targets[i][k][1]]);
        }
    }
    assert!(m.targets[3][5][1] < -0.1, "the lateral offset is mirrored");
}

#[cfg(feature = "train")]
#[test]
fn beta_nll_weights_each_term_by_the_covariance_determinant() {
    use candle_core::{Device, Tensor};
    use crowdspec::predict::ensemble::train::nll_loss;
    let dev = Device::Cpu;
    // two samples, every step the same mean, Cholesky factor and target
    let chol_v = [[0.5f32, 0.1, 0.4], [2.0, -0.3, 1.5]];
    let mean_v = [[0.0f32, 0.0], [1.0, 1.0]];
    let y_v = [[0.3f32, -0.2], [2.0, 0.0]];
    let mean = Tensor::new(&mean_v, &dev).unwrap();
    let chol = Tensor::new(&chol_v, &dev).unwrap();
    let out: Vec<(Tensor, Tensor)> = (0..12).map(|_| (mean.clone(), chol.clone())).collect();
    let tgt: Vec<f32> = (0..2)
        .flat_map(|b| (0..12).flat_map(move |_| y_v[b]))
        .collect();
    let targets = Tensor::from_vec(tgt, (2, 12, 2), &dev).unwrap();
    // closed form per sample: log l11 + log l22 + |z|^2 / 2 (log 2 pi added once at the end)
    let term = |b: usize| {
        let [l11, l21, l22] = chol_v[b].map(f64::from);
        let e1 = f64::from(y_v[b][0] - mean_v[b][0]);
        let e2 = f64::from(y_v[b][1] - mean_v[b][1]);
        let z1 = e1 / l11;
        let z2 = (e2 - l21 * z1) / l22;
        (l11.ln() + l22.ln() + 0.5 * (z1 * z1 + z2 * z2), l11 * l22)
    };
    let ln2pi = (2.0 * std::f64::consts::PI).ln();
    for beta in [0.0, 0.5, 1.0] {
        let want = (0..2)
            .map(|b| {
                let (t, det_sqrt) = term(b);
                t * det_sqrt.powf(beta)
            })
            .sum::<f64>()
            / 2.0
            + ln2pi;
        let got = nll_loss(&out, &targets, beta)
            .unwrap()
            .to_scalar::<f32>()
            .unwrap() as f64;
        assert!(
            (got - want).abs() < 1e-5 * (1.0 + want.abs()),
            "beta {beta}: {got} vs {want}"
        );
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    #[test]
    fn outputs_finite_and_covariances_pd(
        seed in 0u64..1000,
        pts in prop::collection::vec((-50.0f64..50.0, -50.0f64..50.0), 1..12),
        jitter in 0.0f64..3.0,
    ) {
        let members: Vec<MemberWeights> =
            (0..2).map(|i| MemberWeights::random(16, seed + i)).collect();
        let dir = tempfile::tempdir().expect("temp dir");
        write_model(dir.path(), meta(2), &members).expect("writes");
        let ens = Ensemble::load(dir.path(), true).expect("loads");
        // a bounded walk: start anywhere in the box, steps of at most `jitter` metres
        let start = Vector2::new(pts[0].0, pts[0].1);
        let positions: Vec<Vector2<f64>> = pts
            .iter()
            .scan(start, |p, (x, y)| {
                *p += Vector2::new(*x, *y) * (jitter / 50.0);
                Some(*p)
            })
            .collect();
        let obs = Observation { id: 0, positions, future: None };
        let f = ens.predict(&[obs], 12, 0.4).expect("predicts");
        for (m, c) in f.mean.iter().zip(&f.cov) {
            prop_assert!(m.iter().all(|v| v.is_finite()));
            prop_assert!(c.iter().all(|v| v.is_finite()));
            prop_assert!((c[(0, 1)] - c[(1, 0)]).abs() <= 1e-9 * c.norm());
            prop_assert!(c[(0, 0)] > 0.0 && c.determinant() > 0.0, "{c}");
        }
    }
}

#[test]
fn fast_softplus_and_exp_match_the_f64_formulas() {
    use crowdspec::predict::ensemble::net::{exp_approx, softplus};
    for i in 0..=6000 {
        let x = -30.0 + i as f32 * 0.01;
        let xf = f64::from(x);
        let sp = xf.max(0.0) + (-xf.abs()).exp().ln_1p();
        let got = f64::from(softplus(x));
        assert!(
            (got - sp).abs() <= 4e-7 * (1.0 + sp),
            "softplus({x}) = {got}, want {sp}"
        );
        let e = xf.exp();
        let ge = f64::from(exp_approx(x));
        assert!((ge - e).abs() <= 4e-7 * e, "exp({x}) = {ge}, want {e}");
    }
}

/// The canonical frame makes every predictor equivariant to rotations of the world: a
/// history rotated about the origin by `a` gives the forecast rotated by `a` (means `R mu`,
/// covariances `R Sigma R^T`), to 1e-9 m, for the fixture ensemble, constant velocity and the
/// Kalman filter. (The network sees the same canonical inputs up to f64 rounding, which the
/// f32 cast of its inputs absorbs for these histories.) A pedestrian standing still has no
/// direction to align with; its forecast stays in the world frame (not tested here). The
/// constant-velocity Gaussian's covariance is fitted in world axes (`E[e e^T]` over every
/// direction of the training scenes), so only its mean is equivariant.
#[test]
fn rotated_input_gives_the_rotated_forecast() {
    use crowdspec::predict::BaselinesFile;
    use crowdspec::predict::baseline::{ConstantVelocity, Kalman};
    let (dir, _) = fixture_model();
    let ens = Ensemble::load(dir.path(), false).expect("loads");
    let b = BaselinesFile::shipped().expect("shipped baselines");
    let params = b.get("all").expect("all");
    let predictors: Vec<Box<dyn Predictor>> = vec![
        Box::new(ens),
        Box::new(ConstantVelocity::new(params).expect("cv")),
        Box::new(Kalman::new(params).expect("kalman")),
    ];
    // a curving, accelerating walk and a short one (a standing pedestrian, below 1 cm/s, has
    // no direction to align the frame with: its forecast is in the world frame)
    let curve = Observation {
        id: 1,
        positions: (0..8)
            .map(|i| {
                let t = i as f64 * 0.4;
                Vector2::new(1.0 + 1.1 * t, 2.0 + 0.3 * t * t - 0.1 * t)
            })
            .collect(),
        future: None,
    };
    let obs = [curve, walk(2, Vector2::new(-0.5, 0.7), 3)];
    for p in &predictors {
        let f = p.predict(&obs, 12, 0.4).expect("predicts");
        for a in [0.3f64, 1.0, 2.5, -2.0, std::f64::consts::FRAC_PI_2] {
            let r = Matrix2::new(a.cos(), -a.sin(), a.sin(), a.cos());
            let rotated: Vec<Observation> = obs
                .iter()
                .map(|o| Observation {
                    id: o.id,
                    positions: o.positions.iter().map(|x| r * x).collect(),
                    future: None,
                })
                .collect();
            let g = p.predict(&rotated, 12, 0.4).expect("predicts");
            for i in 0..f.mean.len() {
                let dm = (g.mean[i] - r * f.mean[i]).norm();
                let dc = if p.name() == "cv" {
                    0.0
                } else {
                    (g.cov[i] - r * f.cov[i] * r.transpose()).norm()
                };
                assert!(
                    dm < 1e-9 && dc < 1e-9,
                    "{} at {a} rad, entry {i}: mean off by {dm:e} m, covariance by {dc:e} m^2",
                    p.name()
                );
            }
        }
    }
}

/// A tiny training set-up: 24 straight walks to train on, 6 to validate, hidden 8, batch 8,
/// 3 epochs.
#[cfg(feature = "train")]
fn tiny_training() -> (
    crowdspec::predict::ensemble::Normalisation,
    crowdspec::predict::ensemble::train::Prepared,
    crowdspec::predict::ensemble::train::Prepared,
    crowdspec::predict::ensemble::TrainConfig,
) {
    use crowdspec::predict::ensemble::TrainConfig;
    use crowdspec::predict::ensemble::train::prepare;
    let norm = meta(1).normalisation;
    let train = prepare(&straight_samples(24), &norm, true, 0);
    let val = prepare(&straight_samples(6), &norm, true, 0);
    let cfg = TrainConfig {
        hidden: 8,
        batch: 8,
        max_epochs: 3,
        patience: 10,
        ..TrainConfig::default()
    };
    (norm, train, val, cfg)
}

/// Training is repeatable: two trainings of a member with the same seed give the same weights
/// bit for bit (and the record says how it stopped); another seed gives other weights.
#[cfg(feature = "train")]
#[test]
fn a_member_trained_twice_with_one_seed_has_the_same_weights() {
    use crowdspec::predict::ensemble::train::train_member;
    let (norm, train, val, cfg) = tiny_training();
    let (a, meta_a) = train_member(&cfg, &norm, &train, &val, 7, "a").expect("trains");
    let (b, _) = train_member(&cfg, &norm, &train, &val, 7, "b").expect("trains");
    let (c, _) = train_member(&cfg, &norm, &train, &val, 8, "c").expect("trains");
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!(meta_a.epochs_run, 3);
    assert_eq!(meta_a.stopped, "max_epochs");
}

/// `weight_average`: validation sees (and training keeps) the moving average of the weights,
/// started from a copy of the initial weights. With `d` = 1 - 1e-7 over 9 optimiser steps the
/// average is the initial weights to within 1e-5 of the steps' change, while the trained
/// weights themselves moved.
#[cfg(feature = "train")]
#[test]
fn the_weight_average_starts_at_the_initial_weights_and_is_kept() {
    use crowdspec::predict::ensemble::TrainConfig;
    use crowdspec::predict::ensemble::train::{init_weights, train_member};
    let (norm, train, val, cfg) = tiny_training();
    let max_change = |w: &MemberWeights| {
        let init = init_weights(8, false, 7);
        w.named()
            .iter()
            .zip(init.named())
            .flat_map(|(a, b)| a.2.iter().zip(b.2).map(|(x, y)| (x - y).abs()))
            .fold(0f32, f32::max)
    };
    let (plain, _) = train_member(&cfg, &norm, &train, &val, 7, "plain").expect("trains");
    let avg_cfg = TrainConfig {
        weight_average: 1.0 - 1e-7,
        ..cfg
    };
    let (avg, _) = train_member(&avg_cfg, &norm, &train, &val, 7, "avg").expect("trains");
    assert!(max_change(&plain) > 1e-3, "training moved the weights");
    assert!(
        max_change(&avg) < 1e-5 * max_change(&plain).max(1.0),
        "average {} away from the initial weights",
        max_change(&avg)
    );
}

/// A member with neighbours trains: the gradient reaches the social encoder through the
/// masked max-pool (its first layer moves), and a second training with the seed gives the
/// same weights.
#[cfg(feature = "train")]
#[test]
fn a_member_with_neighbours_trains_its_social_encoder() {
    use crowdspec::predict::ensemble::TrainConfig;
    use crowdspec::predict::ensemble::train::{init_weights, prepare, train_member};
    use crowdspec::predict::eval::Sample;
    let norm = meta(1).normalisation;
    let mut samples = straight_samples(24);
    for (i, s) in samples.iter_mut().enumerate() {
        *s = Sample {
            window: i / 3,
            ..s.clone()
        };
    }
    let train = prepare(&samples, &norm, true, 2);
    let val = prepare(&samples[..6], &norm, true, 2);
    let cfg = TrainConfig {
        hidden: 8,
        batch: 8,
        max_epochs: 2,
        patience: 10,
        neighbours: 2,
        ..TrainConfig::default()
    };
    let (a, _) = train_member(&cfg, &norm, &train, &val, 3, "a").expect("trains");
    let (b, _) = train_member(&cfg, &norm, &train, &val, 3, "b").expect("trains");
    assert_eq!(a, b);
    let init = init_weights(8, true, 3);
    let (sa, si) = (a.social.expect("social"), init.social.expect("social"));
    let moved = sa
        .w1
        .iter()
        .zip(&si.w1)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max);
    assert!(moved > 1e-4, "soc.w1 moved by {moved}");
}

/// A shrinkage record with `alpha` and `cov` and no evidence (for tests of what it does).
fn bare_shrink(
    alpha: f64,
    cov: Option<crowdspec::predict::ensemble::shrink::CovBlend>,
) -> crowdspec::predict::ensemble::shrink::Shrink {
    crowdspec::predict::ensemble::shrink::Shrink {
        alpha,
        criterion: "test".into(),
        curve: Vec::new(),
        folds: Vec::new(),
        command: String::new(),
        cov,
    }
}

/// Shrinkage toward the prior (`ModelMeta::shrink`): at alpha 0 every member's mean is the
/// constant-velocity extrapolation exactly (whatever the weights), at 1 the network's mean
/// unchanged, in between the point `alpha` of the way from the prior to it; the covariance
/// of each member is not touched, the epistemic part (the spread of the member means) scales
/// by `alpha^2`.
#[test]
fn a_shrunk_ensemble_moves_its_mean_toward_constant_velocity() {
    let v = Vector2::new(0.9, -0.3);
    let obs = [walk(1, v, 8), walk(2, Vector2::new(-0.5, 0.7), 8)];
    let (dir, members) = fixture_model();
    let plain = Ensemble::load(dir.path(), false).expect("loads");
    let f1 = plain.predict(&obs, 12, 0.4).expect("predicts");
    let with = |alpha: f64| {
        let mut m = plain.meta.clone();
        m.shrink = Some(bare_shrink(alpha, None));
        Ensemble::new(m, members.clone(), false, dir.path())
            .predict(&obs, 12, 0.4)
            .expect("predicts")
    };
    let (f0, fh) = (with(0.0), with(0.5));
    for (p, o) in obs.iter().enumerate() {
        let last = o.positions[7];
        let vel = (last - o.positions[6]) / 0.4;
        for k in 0..12 {
            let i = p * 12 + k;
            let cv = last + vel * (0.4 * (k + 1) as f64);
            assert!((f0.mean[i] - cv).norm() < 1e-9, "alpha 0 is the prior");
            assert!((fh.mean[i] - (cv + f1.mean[i]) / 2.0).norm() < 1e-9);
            assert!(
                (f0.aleatoric.as_ref().unwrap()[i] - f1.aleatoric.as_ref().unwrap()[i]).norm()
                    < 1e-12
            );
            let (e1, eh) = (
                f1.epistemic.as_ref().unwrap()[i],
                fh.epistemic.as_ref().unwrap()[i],
            );
            assert!((eh - e1 * 0.25).norm() < 1e-9 * (1.0 + e1.norm()));
        }
        assert!(
            (f1.mean[p * 12 + 11] - f0.mean[p * 12 + 11]).norm() > 1e-3,
            "the network moves the mean"
        );
    }
    let mut bad = plain.meta.clone();
    bad.shrink = Some(bare_shrink(1.5, None));
    write_model(dir.path(), bad, &members).expect("writes");
    let e = Ensemble::load(dir.path(), false).expect_err("alpha outside [0, 1]");
    assert!(e.to_string().contains("shrink alpha 1.5"), "{e}");
}

/// `shrink::choose` on known answers: a fold whose truth lies 30 % of the way from the prior
/// to the network is best at alpha 0.3 (ADE 0 there), and the criterion is the mean of the
/// per-fold ratios, checked against the closed form with a second fold where the network is exact:
/// the choice is where
/// the mean ratio is least.
#[test]
fn the_shrinkage_is_chosen_where_the_mean_ade_ratio_is_least() {
    use crowdspec::predict::ensemble::shrink::{FoldForecasts, choose};
    let track = |x0: f64, pull: f64| -> [[Vector2<f64>; 12]; 3] {
        let prior = std::array::from_fn(|k| Vector2::new(x0 + k as f64 + 1.0, 0.0));
        let net = std::array::from_fn(|k| Vector2::new(x0 + k as f64 + 1.0, 0.1 * (k + 1) as f64));
        let truth =
            std::array::from_fn(|k| Vector2::new(x0 + k as f64 + 1.0, pull * 0.1 * (k + 1) as f64));
        [prior, net, truth]
    };
    let fold = |pull: f64| {
        let t: Vec<_> = (0..4).map(|i| track(i as f64, pull)).collect();
        FoldForecasts::from_parts(
            t.iter().map(|x| x[0]).collect(),
            t.iter().map(|x| x[1]).collect(),
            vec![[Matrix2::identity(); 12]; t.len()],
            t.iter().map(|x| x[2]).collect(),
            [Matrix2::identity(); 12],
        )
    };
    let one = vec![("a".to_string(), String::new(), String::new(), fold(0.3))];
    let s = choose(&one, "cmd").expect("chooses");
    assert!((s.alpha - 0.3).abs() < 1e-12, "{}", s.alpha);
    assert!(s.folds[0].ade < 1e-12);
    assert!((s.folds[0].net_ade / s.folds[0].prior_ade - 0.7 / 0.3).abs() < 1e-9);
    assert_eq!(s.curve.len(), 21);
    // a second fold where the network is exact: the mean ratio
    // (|alpha - 0.3| / 0.3 + |alpha - 1|) / 2 still rises from 0.3 on
    let two = vec![
        ("a".to_string(), String::new(), String::new(), fold(0.3)),
        ("b".to_string(), String::new(), String::new(), fold(1.0)),
    ];
    let s2 = choose(&two, "cmd").expect("chooses");
    assert!((s2.alpha - 0.3).abs() < 1e-12, "{}", s2.alpha);
    let r = |a: f64| ((a - 0.3).abs() / 0.3 + (a - 1.0).abs()) / 2.0;
    for p in &s2.curve {
        assert!((p.ade_ratio - r(p.alpha)).abs() < 1e-9, "{p:?}");
    }
    // no fold, or a fold without samples, is an error
    let empty = vec![(
        "c".to_string(),
        String::new(),
        String::new(),
        FoldForecasts::from_parts(
            Vec::new(),
            Vec::new(),
            Vec::new(),
            Vec::new(),
            [Matrix2::identity(); 12],
        ),
    )];
    assert!(choose(&empty, "cmd").is_err());
    assert!(choose(&[], "cmd").is_err());
}

/// The covariance blend (`Shrink::cov`): each member's covariance becomes
/// `(1 - beta) Sigma_member + beta Sigma_cv[k]`, so with `alpha = 0` (every member's mean the
/// prior, no spread) and `beta = 1` the forecast is the constant-velocity Gaussian exactly, at
/// `beta = 0.5` the aleatoric part is the midpoint of the members' and the CV covariance, and
/// the means do not move. A blend outside [0, 1] or with a wrong step count is refused at load;
/// the blend is part of the digest, a model without one keeps its digest.
#[test]
fn a_covariance_blend_moves_each_members_covariance_toward_the_cv_gaussian() {
    use crowdspec::predict::ensemble::shrink::CovBlend;
    let obs = [
        walk(1, Vector2::new(0.9, -0.3), 8),
        walk(2, Vector2::new(-0.5, 0.7), 8),
    ];
    let (dir, members) = fixture_model();
    let plain = Ensemble::load(dir.path(), false).expect("loads");
    let cv: Vec<[f64; 3]> = (1..=12)
        .map(|k| [0.01 * k as f64, 0.002 * k as f64, 0.02 * k as f64])
        .collect();
    let meta_with = |alpha: f64, beta: f64, cv: Vec<[f64; 3]>| {
        let mut m = plain.meta.clone();
        m.shrink = Some(bare_shrink(
            alpha,
            Some(CovBlend {
                beta,
                cv_step_cov: cv,
                cv_fitted_on: "test".into(),
                criterion: "test".into(),
                curve: Vec::new(),
                folds: Vec::new(),
            }),
        ));
        m
    };
    let with = |alpha: f64, beta: f64| {
        Ensemble::new(
            meta_with(alpha, beta, cv.clone()),
            members.clone(),
            false,
            dir.path(),
        )
        .predict(&obs, 12, 0.4)
        .expect("predicts")
    };
    let cv_m = |k: usize| Matrix2::new(cv[k][0], cv[k][1], cv[k][1], cv[k][2]);
    let (f1, f0_1, fh) = (
        plain.predict(&obs, 12, 0.4).unwrap(),
        with(0.0, 1.0),
        with(1.0, 0.5),
    );
    for i in 0..obs.len() * 12 {
        let k = i % 12;
        assert!(
            (f0_1.cov[i] - cv_m(k)).norm() < 1e-12,
            "alpha 0, beta 1 is the CV Gaussian"
        );
        let alea = (f1.aleatoric.as_ref().unwrap()[i] + cv_m(k)) / 2.0;
        assert!((fh.aleatoric.as_ref().unwrap()[i] - alea).norm() < 1e-9);
        assert!(
            (fh.epistemic.as_ref().unwrap()[i] - f1.epistemic.as_ref().unwrap()[i]).norm() < 1e-12
        );
        assert!(
            (fh.mean[i] - f1.mean[i]).norm() < 1e-12,
            "the blend leaves the mean"
        );
    }
    let d = |m: &ModelMeta| m.digest();
    assert_ne!(
        d(&meta_with(1.0, 0.5, cv.clone())),
        d(&meta_with(1.0, 0.4, cv.clone()))
    );
    let mut no_blend = meta_with(1.0, 0.5, cv.clone());
    no_blend.shrink.as_mut().unwrap().cov = None;
    let mut old = no_blend.clone();
    old.shrink.as_mut().unwrap().curve.clear();
    assert_eq!(d(&no_blend), d(&old));
    for (bad, what) in [
        (meta_with(1.0, 1.2, cv.clone()), "beta 1.2 not in [0, 1]"),
        (
            meta_with(1.0, 0.5, cv[..11].to_vec()),
            "11 step covariances",
        ),
        (
            meta_with(1.0, 0.5, [[1.0, 2.0, 1.0]; 12].to_vec()),
            "not positive semi-definite",
        ),
    ] {
        write_model(dir.path(), bad, &members).expect("writes");
        let e = Ensemble::load(dir.path(), false).expect_err(what);
        assert!(e.to_string().contains(what), "{e}");
    }
}

/// `shrink::choose_blend` on a known answer: every error is the same vector `d` with
/// `|d|^2 = 1.2`, the network's covariance `0.1 I`, the CV covariance `1.1 I`, so
/// `NLL(beta) = 0.6 / s + ln s + ln 2 pi` with `s = 0.1 + beta`, least at `s = 0.6`
/// (`beta = 0.5`), and the fold's CV NLL is that at `s = 1.1`.
#[test]
fn the_covariance_blend_is_chosen_where_the_mean_nll_gap_is_least() {
    use crowdspec::predict::baseline::CvParams;
    use crowdspec::predict::ensemble::shrink::{FoldForecasts, choose_blend};
    let d = Vector2::new(0.6f64.sqrt(), 0.6f64.sqrt());
    let n = 5;
    let prior: Vec<[Vector2<f64>; 12]> = (0..n)
        .map(|i| std::array::from_fn(|k| Vector2::new(i as f64, k as f64)))
        .collect();
    let truth: Vec<[Vector2<f64>; 12]> = prior.iter().map(|p| p.map(|x| x + d)).collect();
    let fold = FoldForecasts::from_parts(
        prior.clone(),
        prior,
        vec![[Matrix2::identity() * 0.1; 12]; n],
        truth,
        [Matrix2::identity() * 1.1; 12],
    );
    let nll = |s: f64| 0.6 / s + s.ln() + (2.0 * std::f64::consts::PI).ln();
    assert!((fold.nll(0.0, 1.0) - nll(1.1)).abs() < 1e-12);
    let cv = CvParams {
        step_cov: vec![[1.1, 0.0, 1.1]; 12],
    };
    let folds = vec![("a".to_string(), String::new(), String::new(), fold)];
    let b = choose_blend(&folds, 0.7, &cv, "fixture").expect("chooses");
    assert!((b.beta - 0.5).abs() < 1e-12, "{}", b.beta);
    assert_eq!(b.curve.len(), 21);
    for p in &b.curve {
        assert!(
            (p.nll_gap - (nll(0.1 + p.beta) - nll(1.1))).abs() < 1e-9,
            "{p:?}"
        );
    }
    assert!((b.folds[0].net_nll - nll(0.1)).abs() < 1e-12);
    assert!((b.folds[0].nll - nll(0.6)).abs() < 1e-12);
    assert_eq!(b.cv_step_cov, cv.step_cov);
    let short = CvParams {
        step_cov: vec![[1.0, 0.0, 1.0]; 3],
    };
    assert!(choose_blend(&folds, 0.7, &short, "fixture").is_err());
    assert!(choose_blend(&[], 0.7, &cv, "fixture").is_err());
}

/// The digest a compiled plan records: equal for the same model read twice and after a
/// re-evaluation (test metrics), different after a retraining (a member's file digest) or a
/// new calibration; a plan whose digest no longer matches the model directory is refused.
#[test]
fn a_plan_refuses_an_ensemble_that_changed_since_it_was_compiled() {
    use crowdspec::predict::from_spec;
    use crowdspec::scenario::{PredictorKind, PredictorSpec};
    let (dir, _) = fixture_model();
    let meta = ModelMeta::read(dir.path()).expect("reads");
    let d = meta.digest();
    let mut m = meta.clone();
    m.metrics = Some(serde_json::json!({"test": 1}));
    assert_eq!(m.digest(), d, "metrics are a record, not the model");
    m.members[0].sha256 = "0".repeat(64);
    assert_ne!(m.digest(), d, "retrained member");
    let mut c = meta.clone();
    c.calibration.as_mut().unwrap().step_scale[3] = 2.5;
    assert_ne!(c.digest(), d, "recalibrated");
    let spec = |digest: &str| PredictorSpec {
        kind: PredictorKind::Ensemble {
            model: dir.path().display().to_string(),
            model_digest: Some(digest.to_string()),
        },
        stochastic: true,
        horizon_steps: 12,
        calibrated: false,
    };
    assert!(from_spec(&spec(&d), std::path::Path::new(".")).is_ok());
    let e = from_spec(&spec(&m.digest()), std::path::Path::new("."))
        .err()
        .expect("a changed model is refused")
        .to_string();
    assert!(e.contains("changed since the scenario was compiled"), "{e}");
}

/// `crowdspec predict shrink` end to end on a fixture split (`hotel` with an eth and a zara1
/// file in train and val): it finds each fold model by what it trained on (left-out scene and
/// the remaining files' SHA-256), evaluates it on the left-out scene, writes the chosen alpha
/// (one of the grid) and the folds into model.json and recalibrates; `--alpha` sets it; a fold
/// trained on other files is not taken.
#[test]
fn predict_shrink_chooses_alpha_on_the_folds_and_records_them() {
    use crowdspec::predict::BaselinesFile;
    use crowdspec::predict::ensemble::sha256_hex;
    use std::process::Command;
    let root = tempfile::tempdir().expect("temp dir");
    // curving walks: the prior is off, random networks are off differently
    let walk = |frames: i64, bend: f64| {
        (0..frames)
            .map(|f| {
                let t = f as f64 * 0.4;
                format!(
                    "{} 1 {} {}\n{} 2 {} {}\n",
                    f * 10,
                    1.2 * t,
                    bend * t * t,
                    f * 10,
                    5.0 - t,
                    1.0 + 0.5 * bend * t
                )
            })
            .collect::<String>()
    };
    let split = root.path().join("ethucy/hotel");
    let mut sums = BTreeMap::new();
    for (part, n) in [("train", 30), ("val", 60)] {
        std::fs::create_dir_all(split.join(part)).expect("dir");
        for (name, bend) in [("biwi_eth", 0.05), ("crowds_zara01", -0.08)] {
            let file = format!("{name}_{part}.txt");
            let text = walk(n, bend);
            std::fs::write(split.join(part).join(&file), &text).expect("write");
            sums.insert(
                format!("ethucy/hotel/{part}/{file}"),
                sha256_hex(text.as_bytes()),
            );
        }
    }
    std::fs::create_dir_all(split.join("test")).expect("dir");
    std::fs::write(split.join("test/biwi_hotel.txt"), walk(24, 0.02)).expect("write");
    let model_meta = |leave_out: Option<&str>| {
        let mut m = meta(1);
        m.split = "hotel".into();
        m.calibration = None;
        m.config.leave_out = leave_out.map(str::to_string);
        m.data_checksums = sums
            .iter()
            .filter(|(k, _)| {
                leave_out
                    .is_none_or(|l| !k.contains(if l == "eth" { "biwi_eth" } else { "zara01" }))
            })
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect();
        m
    };
    let model = root.path().join("model");
    let folds = root.path().join("folds");
    write_model(&model, model_meta(None), &[MemberWeights::random(16, 3)]).expect("writes");
    for (i, l) in ["eth", "zara1"].iter().enumerate() {
        let w = [MemberWeights::random(16, 20 + i as u64)];
        write_model(&folds.join(format!("hotel-{l}")), model_meta(Some(l)), &w).expect("writes");
    }
    // a decoy: left out zara1 but trained on the eth files only of another version
    let mut decoy = model_meta(Some("zara1"));
    for v in decoy.data_checksums.values_mut() {
        *v = "0".repeat(64);
    }
    write_model(
        &folds.join("a-decoy"),
        decoy,
        &[MemberWeights::random(16, 9)],
    )
    .expect("writes");
    let run = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_crowdspec"))
            .args(["predict", "shrink", "--model"])
            .arg(&model)
            .arg("--folds")
            .arg(&folds)
            .args(extra)
            .env("CROWDSPEC_DATA", root.path())
            .output()
            .expect("runs")
    };
    let out = run(&[]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("alpha  ade/prior") && text.contains("<-"),
        "{text}"
    );
    let m = ModelMeta::read(&model).expect("reads");
    let s = m.shrink.as_ref().expect("shrink recorded");
    assert!(
        (s.alpha * 20.0 - (s.alpha * 20.0).round()).abs() < 1e-9,
        "on the grid"
    );
    let scenes: Vec<&str> = s.folds.iter().map(|f| f.scene.as_str()).collect();
    assert_eq!(scenes, ["eth", "zara1"]);
    assert!(s.folds[1].model.ends_with("hotel-zara1"), "not the decoy");
    assert_eq!(s.folds[0].samples, 2 * (11 + 41));
    let points: Vec<(f64, f64)> = s.curve.iter().map(|p| (p.alpha, p.ade_ratio)).collect();
    assert_chosen_is_least(&points, s.alpha);
    assert!(m.calibration.is_some(), "recalibrated with the shrinkage");
    // --alpha sets it
    assert!(run(&["--alpha", "0.25"]).status.success());
    let m = ModelMeta::read(&model).expect("reads");
    assert_eq!(m.shrink.as_ref().map(|s| s.alpha), Some(0.25));
    assert!(!run(&["--alpha", "2"]).status.success());
    // the covariance blend is chosen at that alpha, toward the split's CV Gaussian
    let b = m
        .shrink
        .as_ref()
        .and_then(|s| s.cov.as_ref())
        .expect("blend");
    let hotel = &BaselinesFile::shipped().unwrap().splits["hotel"];
    assert_eq!(b.cv_step_cov, hotel.cv.step_cov);
    assert_eq!(b.curve.len(), 21);
    let points: Vec<(f64, f64)> = b.curve.iter().map(|p| (p.beta, p.nll_gap)).collect();
    let least = assert_chosen_is_least(&points, b.beta);
    let fold_gap = b.folds.iter().map(|f| f.nll - f.cv_nll).sum::<f64>() / 2.0;
    assert!((fold_gap - least).abs() < 1e-9, "{fold_gap} vs {least}");
    assert!(text.contains("beta  NLL - CV NLL"), "{text}");
    assert!(run(&["--beta", "0.4"]).status.success());
    let m = ModelMeta::read(&model).expect("reads");
    assert_eq!(m.shrink.and_then(|s| s.cov).map(|b| b.beta), Some(0.4));
    assert!(!run(&["--beta", "-0.1"]).status.success());
    // without the eth fold there is nothing to choose from
    std::fs::remove_dir_all(folds.join("hotel-eth")).expect("rm");
    let out = run(&[]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no fold model for split `hotel` without `eth`"),
        "{err}"
    );
}

/// The criterion's least value over `(grid point, criterion)`, checked to be at `chosen`.
fn assert_chosen_is_least(points: &[(f64, f64)], chosen: f64) -> f64 {
    let least = points.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    assert!(
        points.iter().any(|&(x, c)| x == chosen && c == least),
        "{chosen} is not where the criterion is least: {points:?}"
    );
    least
}

/// `predict merge`: members trained apart form one ensemble whose forecast is the mixture of
/// all of them (the same as one model written with all the members), member files copied
/// byte for byte, seeds kept, no calibration or shrinkage carried over; models trained on
/// other files, with another configuration or with a repeated seed are refused.
#[test]
fn merged_models_forecast_as_one_ensemble_of_all_their_members() {
    use crowdspec::predict::ensemble::merge::merge;
    let root = tempfile::tempdir().expect("temp dir");
    let w: Vec<MemberWeights> = (0..3).map(|i| MemberWeights::random(16, 40 + i)).collect();
    let one = |seed: u64| {
        let mut m = meta(1);
        m.members[0].seed = seed;
        m.config.seed = seed;
        m.config.members = 1;
        m
    };
    let (a, b) = (root.path().join("a"), root.path().join("b"));
    write_model(&a, one(1), &w[..1]).expect("writes");
    let mut two = meta(2);
    two.members[0].seed = 2;
    two.members[1].seed = 3;
    two.config.seed = 2;
    two.config.members = 2;
    write_model(&b, two, &w[1..]).expect("writes");
    let whole = root.path().join("whole");
    let mut m3 = meta(3);
    for (i, m) in m3.members.iter_mut().enumerate() {
        m.seed = i as u64 + 1;
    }
    write_model(&whole, m3, &w).expect("writes");
    let out = root.path().join("merged");
    let merged = merge(&[a.as_path(), b.as_path()], &out, "test merge").expect("merges");
    let seeds: Vec<u64> = merged.members.iter().map(|m| m.seed).collect();
    assert_eq!(seeds, [1, 2, 3]);
    assert_eq!((merged.config.members, merged.config.seed), (3, 1));
    assert!(merged.calibration.is_none() && merged.shrink.is_none());
    assert_eq!(
        std::fs::read(out.join("member1.safetensors")).unwrap(),
        std::fs::read(b.join("member0.safetensors")).unwrap()
    );
    let obs = [
        walk(1, Vector2::new(0.9, -0.3), 8),
        walk(2, Vector2::new(-0.5, 0.7), 8),
    ];
    let f = Ensemble::load(&out, false)
        .unwrap()
        .predict(&obs, 12, 0.4)
        .unwrap();
    let g = Ensemble::load(&whole, false)
        .unwrap()
        .predict(&obs, 12, 0.4)
        .unwrap();
    for i in 0..24 {
        assert!((f.mean[i] - g.mean[i]).norm() < 1e-12 && (f.cov[i] - g.cov[i]).norm() < 1e-12);
    }
    // refused: other training files, another configuration, a repeated seed, one model
    let other = |edit: &dyn Fn(&mut ModelMeta), name: &str| {
        let d = root.path().join(name);
        let mut m = one(9);
        edit(&mut m);
        write_model(&d, m, &w[..1]).expect("writes");
        merge(&[a.as_path(), d.as_path()], &root.path().join("x"), "t")
            .expect_err(name)
            .to_string()
    };
    let e = other(
        &|m| {
            m.data_checksums.insert("f.txt".into(), "0".repeat(64));
        },
        "files",
    );
    assert!(e.contains("training files"), "{e}");
    let e = other(&|m| m.config.max_epochs = 7, "config");
    assert!(e.contains("training configuration"), "{e}");
    let e = other(&|m| m.members[0].seed = 1, "seed");
    assert!(e.contains("seed 1"), "{e}");
    assert!(merge(&[a.as_path()], &root.path().join("y"), "t").is_err());
}
