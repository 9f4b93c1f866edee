//! Dynamics: RK4 Jacobians against finite differences, and the corrected bicycle rows.
use crowdspec::plan::dynamics::{continuous, rk4_step, rk4_step_with_jacobians};
use crowdspec::plan::{BicycleParams, Input, State};
use proptest::prelude::*;

fn fd_check(x: State, u: Input) -> Result<(), TestCaseError> {
    let p = BicycleParams::default();
    let dt = 0.4;
    let (f, jx, ju) = rk4_step_with_jacobians(&x, &u, dt, &p);
    let f2 = rk4_step(&x, &u, dt, &p);
    prop_assert!((f - f2).norm() < 1e-12);
    for j in 0..9 {
        let h = 1e-6;
        let (mut xp, mut xm, mut up, mut um) = (x, x, u, u);
        if j < 7 {
            xp[j] += h;
            xm[j] -= h;
        } else {
            up[j - 7] += h;
            um[j - 7] -= h;
        }
        let col = (rk4_step(&xp, &up, dt, &p) - rk4_step(&xm, &um, dt, &p)) / (2.0 * h);
        for i in 0..7 {
            let exact = if j < 7 { jx[(i, j)] } else { ju[(i, j - 7)] };
            let tol = 1e-6 * (1.0 + exact.abs());
            prop_assert!(
                (col[i] - exact).abs() < tol,
                "d x+[{i}] / d w[{j}]: fd {} exact {}",
                col[i],
                exact
            );
        }
    }
    Ok(())
}

proptest! {
    #[test]
    fn rk4_jacobians_match_finite_differences(
        px in -20.0..20.0f64, py in -20.0..20.0f64, phi in -7.0..7.0f64,
        vx in -1.0..2.0f64, vy in -0.5..0.5f64, r in -2.0..2.0f64, delta in -0.6..0.6f64,
        f in -4.0..4.0f64, dd in -1.0..1.0f64,
    ) {
        fd_check(State::from([px, py, phi, vx, vy, r, delta]), Input::new(f, dd))?;
    }
}

#[test]
fn corrected_bicycle_rows() {
    // vy' = (ddelta vx + delta vx') lR / L, r' = (ddelta vx + delta vx') / L (NOTES.md erratum)
    let p = BicycleParams::default();
    let x = State::from([0.0, 0.0, 0.3, 1.2, 0.0, 0.0, 0.2]);
    let u = Input::new(2.0, 0.5);
    let xd = continuous(&x, &u, &p);
    let l = p.l_rear_m + p.l_front_m;
    let ax = 2.0 / p.mass_kg;
    let w = 0.5 * 1.2 + 0.2 * ax;
    assert!((xd[3] - ax).abs() < 1e-15);
    assert!((xd[4] - w * p.l_rear_m / l).abs() < 1e-15);
    assert!((xd[5] - w / l).abs() < 1e-15);
    assert!((xd[6] - 0.5).abs() < 1e-15);
    // kinematic consistency: vy = delta vx lR / L and r = delta vx / L are preserved
    let x0 = State::from([0.0, 0.0, 0.0, 1.0, 0.1 * 1.0 * p.l_rear_m / l, 0.1 / l, 0.1]);
    let x1 = rk4_step(&x0, &u, 0.4, &p);
    assert!((x1[4] - x1[6] * x1[3] * p.l_rear_m / l).abs() < 1e-3);
    assert!((x1[5] - x1[6] * x1[3] / l).abs() < 1e-3);
}

proptest! {
    #[test]
    fn jacobian_is_zero_outside_its_pattern(
        phi in -7.0..7.0f64, vx in -1.0..2.0f64, vy in -0.5..0.5f64, r in -2.0..2.0f64,
        delta in -0.6..0.6f64, f in -4.0..4.0f64, dd in -1.0..1.0f64,
    ) {
        let p = BicycleParams::default();
        let x = State::from([1.0, -2.0, phi, vx, vy, r, delta]);
        let (_, jx, ju) = rk4_step_with_jacobians(&x, &Input::new(f, dd), 0.4, &p);
        for i in 0..7 {
            for j in 0..9 {
                let v = if j < 7 { jx[(i, j)] } else { ju[(i, j - 7)] };
                if !crowdspec::plan::dynamics::JACOBIAN_PATTERN[i][j] {
                    prop_assert_eq!(v, 0.0, "entry ({}, {})", i, j);
                }
            }
        }
    }
}

proptest! {
    #[test]
    fn reverse_sweep_equals_jacobian_transpose_product(
        phi in -7.0..7.0f64, vx in -1.0..2.0f64, delta in -0.6..0.6f64,
        f in -4.0..4.0f64, dd in -1.0..1.0f64, y0 in -5.0..5.0f64, y3 in -5.0..5.0f64,
    ) {
        let p = BicycleParams::default();
        let x = State::from([0.5, -1.0, phi, vx, 0.1, -0.2, delta]);
        let u = Input::new(f, dd);
        let y = State::from([y0, 1.0, -2.0, y3, 0.5, 3.0, -1.5]);
        let (_, jx, ju) = rk4_step_with_jacobians(&x, &u, 0.4, &p);
        let (xb, ub) = crowdspec::plan::dynamics::rk4_vjp(&x, &u, 0.4, &p, &y);
        prop_assert!((jx.transpose() * y - xb).norm() < 1e-10 * (1.0 + xb.norm()));
        prop_assert!((ju.transpose() * y - ub).norm() < 1e-10 * (1.0 + ub.norm()));
    }
}
