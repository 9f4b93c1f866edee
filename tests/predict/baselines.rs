//! Constant velocity, Kalman and oracle: known answers.
use crowdspec::predict::baseline::{BaselinesFile, ConstantVelocity, Kalman, Oracle};
use crowdspec::predict::{Observation, PredictError, Predictor, from_spec};
use crowdspec::scenario::{PredictorKind, PredictorSpec};
use nalgebra::Vector2;

fn walk(id: u64, start: Vector2<f64>, vel: Vector2<f64>, n: usize, dt: f64) -> Observation {
    Observation {
        id,
        positions: (0..n).map(|i| start + vel * (i as f64 * dt)).collect(),
        future: None,
    }
}

#[test]
fn constant_velocity_extrapolates_a_straight_walk_exactly() {
    let b = BaselinesFile::shipped().expect("shipped");
    let cv = ConstantVelocity::new(b.get("all").expect("all")).expect("cv");
    let (p0, v) = (Vector2::new(1.5, -2.0), Vector2::new(1.2, 0.7));
    let obs = [walk(7, p0, v, 8, 0.4), walk(8, p0, -v, 3, 0.4)];
    let f = cv.predict(&obs, 12, 0.4).expect("predicts");
    assert_eq!(f.ids, vec![7, 8]);
    for k in 0..12 {
        let t = (7 + k + 1) as f64 * 0.4;
        assert!((f.mean_at(0, k) - (p0 + v * t)).norm() < 1e-12);
        let t2 = (2 + k + 1) as f64 * 0.4;
        assert!((f.mean_at(1, k) - (p0 - v * t2)).norm() < 1e-12);
        // fitted covariance grows with the horizon and is positive definite
        let c = f.cov_at(0, k);
        assert!(c.determinant() > 0.0 && c[(0, 0)] > 0.0);
        if k > 0 {
            assert!(c.trace() > f.cov_at(0, k - 1).trace());
        }
    }
}

#[test]
fn kalman_tracks_a_noise_free_straight_walk() {
    let b = BaselinesFile::shipped().expect("shipped");
    let kf = Kalman::new(b.get("all").expect("all")).expect("kalman");
    let (p0, v) = (Vector2::new(0.0, 3.0), Vector2::new(-1.0, 0.5));
    let f = kf
        .predict(&[walk(1, p0, v, 8, 0.4)], 12, 0.4)
        .expect("predicts");
    for k in 0..12 {
        let truth = p0 + v * ((8 + k) as f64 * 0.4);
        assert!((f.mean_at(0, k) - truth).norm() < 1e-9, "step {k}");
        let c = f.cov_at(0, k);
        assert!(c.determinant() > 0.0);
    }
    // a single observation: stays put
    let f = kf
        .predict(&[walk(2, p0, v, 1, 0.4)], 3, 0.4)
        .expect("predicts");
    assert!((f.mean_at(0, 2) - p0).norm() < 1e-12);
}

#[test]
fn oracle_returns_the_future_and_needs_it() {
    let mut o = walk(3, Vector2::zeros(), Vector2::new(1.0, 0.0), 8, 0.4);
    assert_eq!(
        Oracle.predict(&[o.clone()], 4, 0.4).unwrap_err(),
        PredictError::NoFuture { id: 3 }
    );
    o.future = Some(vec![Vector2::new(9.0, 9.0), Vector2::new(10.0, 9.0)]);
    let f = Oracle.predict(&[o], 4, 0.4).expect("predicts");
    assert_eq!(f.mean_at(0, 1), Vector2::new(10.0, 9.0));
    assert_eq!(
        f.mean_at(0, 3),
        Vector2::new(10.0, 9.0),
        "holds the last position"
    );
    assert!(f.cov.iter().all(|c| c.norm() == 0.0));
}

#[test]
fn bad_observations_are_errors() {
    let b = BaselinesFile::shipped().expect("shipped");
    let cv = ConstantVelocity::new(b.get("all").expect("all")).expect("cv");
    let empty = Observation {
        id: 4,
        positions: vec![],
        future: None,
    };
    assert_eq!(
        cv.predict(&[empty], 12, 0.4).unwrap_err(),
        PredictError::EmptyHistory { id: 4 }
    );
    let nan = Observation {
        id: 5,
        positions: vec![Vector2::new(f64::NAN, 0.0)],
        future: None,
    };
    assert_eq!(
        cv.predict(&[nan], 12, 0.4).unwrap_err(),
        PredictError::NonFinite { id: 5 }
    );
    assert!(cv.predict(&[], 12, 0.0).is_err());
}

/// `kalman(measurement_noise: s)` is the fitted filter with `s^2` added to its measurement
/// variance: the same forecast as `Kalman::new_with` of those parameters, and a noisy
/// observation moves its velocity estimate less than with the fitted noise alone.
#[test]
fn kalman_measurement_noise_adds_to_the_fitted_variance() {
    let dir = std::path::Path::new("/nonexistent");
    let spec = |m: Option<f64>| PredictorSpec {
        kind: PredictorKind::Kalman {
            measurement_noise_m: m,
        },
        stochastic: true,
        horizon_steps: 12,
        calibrated: false,
    };
    let b = BaselinesFile::shipped().expect("shipped");
    let mut params = b.get("all").expect("all").kalman;
    params.meas_var_m2 += 0.05 * 0.05;
    let want = Kalman::new_with(params).expect("kalman");
    // a straight walk whose last observation is 5 cm off to the side
    let mut o = walk(1, Vector2::zeros(), Vector2::new(1.0, 0.0), 8, 0.4);
    o.positions[7].y += 0.05;
    let noisy = from_spec(&spec(Some(0.05)), dir).expect("builds");
    let fitted = from_spec(&spec(None), dir).expect("builds");
    let f = noisy
        .predict(std::slice::from_ref(&o), 12, 0.4)
        .expect("predicts");
    let g = want
        .predict(std::slice::from_ref(&o), 12, 0.4)
        .expect("predicts");
    assert_eq!(f.mean, g.mean);
    assert_eq!(f.cov, g.cov);
    let h = fitted
        .predict(std::slice::from_ref(&o), 12, 0.4)
        .expect("predicts");
    // lateral drift after 4.8 s: the fitted filter extrapolates the 5 cm jump as a lateral
    // velocity (more than the jump itself, its steady-state velocity gain exceeds one), the
    // noise-aware one much less
    let (drift_fitted, drift_noisy) = (h.mean[11].y, f.mean[11].y);
    assert!(drift_fitted > 0.5, "fitted: {drift_fitted}");
    assert!(
        drift_noisy < 0.5 * drift_fitted,
        "noisy {drift_noisy} vs {drift_fitted}"
    );
}

#[test]
fn from_spec_builds_baselines_without_files() {
    let dir = std::path::Path::new("/nonexistent");
    for (kind, name) in [
        (PredictorKind::ConstantVelocity, "cv"),
        (
            PredictorKind::Kalman {
                measurement_noise_m: None,
            },
            "kalman",
        ),
        (PredictorKind::Oracle, "oracle"),
    ] {
        let spec = PredictorSpec {
            kind,
            stochastic: false,
            horizon_steps: 12,
            calibrated: true,
        };
        let p = from_spec(&spec, dir).expect("builds");
        assert_eq!(p.name(), name);
        if name != "oracle" {
            let f = p
                .predict(
                    &[walk(1, Vector2::zeros(), Vector2::new(1.0, 0.0), 8, 0.4)],
                    12,
                    0.4,
                )
                .expect("predicts");
            assert!(f.cov.iter().all(|c| c.norm() == 0.0), "mean-only");
        }
    }
    let spec = PredictorSpec {
        kind: PredictorKind::Ensemble {
            model: "missing".into(),
            model_digest: None,
        },
        stochastic: true,
        horizon_steps: 12,
        calibrated: false,
    };
    let msg = from_spec(&spec, dir)
        .err()
        .expect("missing model")
        .to_string();
    assert!(msg.contains("model.json"), "{msg}");
}
