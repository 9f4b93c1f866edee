//! Collision-constraint constructors: known answers.
use crowdspec::plan::constraints::{
    barrier, cbf, chance, chance_margin, hard, hard_radius, lambda_max, normal_quantile_upper,
};
use nalgebra::{Matrix2, Vector2};

#[test]
fn chance_margin_equals_closed_form_quantile() {
    // Phi^-1(0.95) = 1.6448536269514722, Phi^-1(0.99) = 2.3263478740408408,
    // Phi^-1(0.5) = 0 (tables)
    assert!((normal_quantile_upper(0.05) - 1.6448536269514722).abs() < 1e-9);
    assert!((normal_quantile_upper(0.01) - 2.3263478740408408).abs() < 1e-9);
    assert!(normal_quantile_upper(0.5).abs() < 1e-12);
    // kappa = x axis, Sigma = diag(0.04, 0.09): kappa' Sigma kappa = 0.04 -> 0.2 * 1.64485...
    let k = Vector2::new(1.0, 0.0);
    let s = Matrix2::new(0.04, 0.0, 0.0, 0.09);
    assert!((chance_margin(&k, &s, 0.05) - 0.2 * 1.6448536269514722).abs() < 1e-9);
    // kappa at 45 degrees, Sigma = [[0.05, 0.01], [0.01, 0.03]]:
    // kappa' Sigma kappa = (0.05 + 0.03 + 2 * 0.01) / 2 = 0.05
    let k = Vector2::new(1.0, 1.0) / 2f64.sqrt();
    let s = Matrix2::new(0.05, 0.01, 0.01, 0.03);
    let expected = 0.05f64.sqrt() * 2.3263478740408408;
    assert!((chance_margin(&k, &s, 0.01) - expected).abs() < 1e-9);
    // the study's form sqrt(2 k'Sk) erfinv(1 - 2 delta) is the same number
    let study = (2.0 * 0.05f64).sqrt() * statrs::function::erf::erf_inv(1.0 - 2.0 * 0.01);
    assert!((study - expected).abs() < 1e-9);
}

#[test]
fn chance_row_value_and_gradient() {
    let p = Vector2::new(3.0, 0.0);
    let mu = Vector2::new(0.0, 0.0);
    let s = Matrix2::new(0.04, 0.0, 0.0, 0.09);
    let row = chance(&p, &mu, &s, 0.3, 0.15, 0.05);
    // ||p - mu|| - 0.2 * z - 0.45
    assert!((row.value - (3.0 - 0.2 * 1.6448536269514722 - 0.45)).abs() < 1e-9);
    // on an eigen-axis the tangential term vanishes: gradient = kappa
    assert!((row.grad_now - Vector2::new(1.0, 0.0)).norm() < 1e-12);
    // off-axis: compare with central differences of g(p)
    let g = |q: Vector2<f64>| {
        chance(
            &q,
            &mu,
            &Matrix2::new(0.05, 0.02, 0.02, 0.01),
            0.3,
            0.15,
            0.1,
        )
        .value
    };
    let q = Vector2::new(1.3, -0.7);
    let row = chance(
        &q,
        &mu,
        &Matrix2::new(0.05, 0.02, 0.02, 0.01),
        0.3,
        0.15,
        0.1,
    );
    let h = 1e-6;
    for i in 0..2 {
        let mut e = Vector2::zeros();
        e[i] = h;
        let fd = (g(q + e) - g(q - e)) / (2.0 * h);
        assert!(
            (fd - row.grad_now[i]).abs() < 1e-6,
            "component {i}: fd {fd} vs {}",
            row.grad_now[i]
        );
    }
}

#[test]
fn hard_radius_uses_largest_eigenvalue() {
    // eigenvalues of [[0.05, 0.02], [0.02, 0.02]]: 0.035 +- sqrt(0.000225 + 0.0004) = 0.06, 0.01
    let s = Matrix2::new(0.05, 0.02, 0.02, 0.02);
    assert!((lambda_max(&s) - 0.06).abs() < 1e-12);
    assert!((hard_radius(0.3, 0.15, &s, 2.0) - (0.45 + 2.0 * 0.06f64.sqrt())).abs() < 1e-12);
    let row = hard(
        &Vector2::new(0.0, 2.0),
        &Vector2::zeros(),
        &s,
        0.3,
        0.15,
        1.0,
    );
    assert!((row.value - (2.0 - 0.45 - 0.06f64.sqrt())).abs() < 1e-12);
    assert!((row.grad_now - Vector2::new(0.0, 1.0)).norm() < 1e-12);
    // a non-PSD or NaN covariance never yields NaN
    let bad = Matrix2::new(-1.0, 0.0, 0.0, -2.0);
    assert_eq!(lambda_max(&bad), 0.0);
    assert_eq!(lambda_max(&Matrix2::new(f64::NAN, 0.0, 0.0, 1.0)), 0.0);
}

#[test]
fn robot_on_the_mean_gives_finite_rows() {
    let p = Vector2::new(1.0, 1.0);
    let s = Matrix2::new(0.1, 0.0, 0.0, 0.1);
    for row in [
        hard(&p, &p, &s, 0.3, 0.15, 1.0),
        chance(&p, &p, &s, 0.3, 0.15, 0.05),
    ] {
        assert!(row.value.is_finite() && row.value < 0.0);
        assert!((row.grad_now.norm() - 1.0).abs() < 1e-9);
    }
    let (h, k) = barrier(&p, &p, &s, 0.3, 0.15);
    assert!(h < 0.0 && (k.norm() - 1.0).abs() < 1e-12);
}

#[test]
fn cbf_row_is_decay_condition() {
    let now = (0.5, Vector2::new(1.0, 0.0));
    let prev = (1.0, Vector2::new(0.0, 1.0));
    let row = cbf(now, prev, 0.3);
    assert!((row.value - (0.5 - 0.7 * 1.0)).abs() < 1e-12);
    assert!((row.grad_prev - Vector2::new(0.0, -0.7)).norm() < 1e-12);
}

#[test]
fn forecast_resampling_extrapolates_a_straight_line_exactly() {
    use crowdspec::plan::problem::forecast_at;
    use crowdspec::predict::Forecast;
    // 3 forecast steps of a pedestrian at 1 m/s along x, dt 0.4 s, starting from x = 0 at t = 0
    let f = Forecast::new(
        0.4,
        3,
        vec![0],
        (1..=3).map(|k| Vector2::new(0.4 * k as f64, 2.0)).collect(),
        vec![Matrix2::identity() * 0.1; 3],
    );
    for &t in &[0.0, 0.2, 0.4, 1.0, 1.2, 2.0, 4.8] {
        let (m, c) = forecast_at(&f, 0, t);
        assert!((m - Vector2::new(t, 2.0)).norm() < 1e-12, "t = {t}: {m:?}");
        let expected_scale = if t < 0.4 { t / 0.4 } else { 1.0 };
        assert!((c[(0, 0)] - 0.1 * expected_scale).abs() < 1e-12, "t = {t}");
    }
    // a forecast at another dt is interpolated onto the planner grid
    let f2 = Forecast {
        dt_s: 0.2,
        steps: 6,
        mean: (1..=6).map(|k| Vector2::new(0.2 * k as f64, 0.0)).collect(),
        cov: vec![Matrix2::zeros(); 6],
        ..f
    };
    let (m, _) = forecast_at(&f2, 0, 0.9);
    assert!((m[0] - 0.9).abs() < 1e-12);
}

/// The Hessian the planner uses for a collision row (`Problem::collision_hessian`) equals the
/// central difference of the row's exact gradient, for every constraint family, with an
/// anisotropic covariance (where the chance row's back-off `sigma(p) z` turns with `kappa`).
#[test]
fn collision_hessian_matches_finite_differences_of_the_gradient() {
    use crowdspec::plan::problem::Problem;
    use crowdspec::plan::{Input, MpcSettings, PlanRequest, State};
    use crowdspec::predict::Forecast;
    use crowdspec::scenario::ConstraintSpec;
    let cov = Matrix2::new(0.09, 0.03, 0.03, 0.02);
    for constraint in [
        ConstraintSpec::Hard {
            sigma_multiple: 1.0,
        },
        ConstraintSpec::Chance { delta: 0.05 },
        ConstraintSpec::Cbf { gamma: 0.3 },
    ] {
        let s = MpcSettings {
            constraint: constraint.clone(),
            ..MpcSettings::default()
        };
        let n = s.horizon_steps;
        let f = Forecast::new(
            s.dt_s,
            n,
            vec![0],
            (1..=n)
                .map(|k| Vector2::new(2.0 + 0.1 * k as f64, 0.5))
                .collect(),
            vec![cov; n],
        );
        let req = PlanRequest {
            x0: State::zeros(),
            goal: Vector2::new(5.0, 0.0),
            forecast: &f,
            pedestrian_radius_m: &[0.3],
            half_planes: &[],
            wall_segments: &[],
        };
        let prob = Problem::new(&req, Input::zeros(), &s);
        let t = &prob.tracks[0];
        let k = 3;
        let pkm1 = Vector2::new(1.0, 0.1);
        for pk in [
            Vector2::new(1.2, -0.4),
            Vector2::new(3.5, 1.7),
            Vector2::new(2.0, 2.5),
        ] {
            let h = prob.collision_hessian(&s, t, k, &pk);
            let e = 1e-6;
            for j in 0..2 {
                let mut hi = pk;
                let mut lo = pk;
                hi[j] += e;
                lo[j] -= e;
                let fd = (prob.collision_row(&s, t, k, &hi, &pkm1).grad_now
                    - prob.collision_row(&s, t, k, &lo, &pkm1).grad_now)
                    / (2.0 * e);
                for i in 0..2 {
                    assert!(
                        (h[(i, j)] - fd[i]).abs() < 1e-6 * (1.0 + fd[i].abs()),
                        "{constraint:?} at {pk:?}: H[{i},{j}] = {} vs {}",
                        h[(i, j)],
                        fd[i]
                    );
                }
            }
        }
    }
}
