//! The three collision-constraint families, each linearised at the current SQP iterate.
//!
//! Every constructor returns a [`LinearRow`]: the value `g` of the nonlinear constraint
//! `g >= 0` at the iterate and its gradient with respect to the robot position at this step
//! (and, for the CBF, at the previous step), so that the QP row is
//! `g + grad_now . (p_k - pbar_k) + grad_prev . (p_{k-1} - pbar_{k-1}) + s_k >= 0`
//! with `s_k >= 0` the step's slack (exact L1 penalty). All functions are total: they return
//! finite numbers for finite input, even with the robot exactly on a pedestrian's mean.

use nalgebra::{Matrix2, Vector2};

/// The linearisation of one collision constraint `g >= 0` at one horizon step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearRow {
    /// `g` at the iterate (metres).
    pub value: f64,
    /// `dg / dp_k`.
    pub grad_now: Vector2<f64>,
    /// `dg / dp_{k-1}` (zero except for the CBF).
    pub grad_prev: Vector2<f64>,
}

/// Below this distance the direction from pedestrian to robot is undefined and the unit
/// x axis is used instead (any unit vector is a valid subgradient of `||p - mu||` there).
pub const MIN_DIRECTION_NORM_M: f64 = 1e-9;

/// `(||p - mu||, kappa)` with `kappa` the unit vector from the pedestrian mean to the robot.
pub fn distance_and_direction(p: &Vector2<f64>, mu: &Vector2<f64>) -> (f64, Vector2<f64>) {
    let d = p - mu;
    let rho = d.norm();
    if rho.is_finite() && rho > MIN_DIRECTION_NORM_M {
        (rho, d / rho)
    } else {
        (rho.max(0.0), Vector2::new(1.0, 0.0))
    }
}

/// Below this distance the curvature terms use it instead (they stay bounded at the mean).
pub const MIN_CURVATURE_DISTANCE_M: f64 = 1e-2;

/// The Hessian of `||p - mu||` in `p`, `(I - kappa kappa^T) / rho` (rho floored at
/// [`MIN_CURVATURE_DISTANCE_M`]).
pub fn distance_hessian(p: &Vector2<f64>, mu: &Vector2<f64>) -> Matrix2<f64> {
    let (rho, kap) = distance_and_direction(p, mu);
    (Matrix2::identity() - kap * kap.transpose()) / rho.max(MIN_CURVATURE_DISTANCE_M)
}

/// Largest eigenvalue of the symmetric part of a 2x2 covariance, clamped at 0.
pub fn lambda_max(cov: &Matrix2<f64>) -> f64 {
    let a = cov[(0, 0)];
    let d = cov[(1, 1)];
    let b = 0.5 * (cov[(0, 1)] + cov[(1, 0)]);
    let l = 0.5 * (a + d) + (0.25 * (a - d) * (a - d) + b * b).sqrt();
    if l.is_finite() { l.max(0.0) } else { 0.0 }
}

/// Standard normal quantile `Phi^-1(1 - delta) = sqrt(2) erfinv(1 - 2 delta)`.
pub fn normal_quantile_upper(delta: f64) -> f64 {
    std::f64::consts::SQRT_2 * statrs::function::erf::erf_inv(1.0 - 2.0 * delta)
}

/// The chance-constraint back-off `sqrt(kappa^T Sigma kappa) Phi^-1(1 - delta)`, which equals
/// the study's `sqrt(2 kappa^T Sigma kappa) erfinv(1 - 2 delta)`.
pub fn chance_margin(kappa: &Vector2<f64>, cov: &Matrix2<f64>, delta: f64) -> f64 {
    let var = (kappa.transpose() * cov * kappa)[(0, 0)].max(0.0);
    var.sqrt() * normal_quantile_upper(delta)
}

/// The radius `r_robot + a0 + m sqrt(lambda_max(Sigma))` of the hard constraint
/// (Remark 1 of the study, `m` = `sigma_multiple`).
pub fn hard_radius(robot_radius_m: f64, ped_radius_m: f64, cov: &Matrix2<f64>, m: f64) -> f64 {
    robot_radius_m + ped_radius_m + m * lambda_max(cov).sqrt()
}

/// Hard constraint (Remark 1): `g(p) = ||p - mu|| - (r_robot + a0 + m sqrt(lambda_max(Sigma)))`.
///
/// Linearised at `pbar` this is the half-plane `kappa^T (p - mu) >= r` through the point of
/// the inflated disc closest to `pbar`, `kappa = (pbar - mu) / ||pbar - mu||`.
pub fn hard(
    pbar: &Vector2<f64>,
    mu: &Vector2<f64>,
    cov: &Matrix2<f64>,
    robot_radius_m: f64,
    ped_radius_m: f64,
    sigma_multiple: f64,
) -> LinearRow {
    let (rho, kappa) = distance_and_direction(pbar, mu);
    LinearRow {
        value: rho - hard_radius(robot_radius_m, ped_radius_m, cov, sigma_multiple),
        grad_now: kappa,
        grad_prev: Vector2::zeros(),
    }
}

/// Linear chance constraint (Lemma 3 of the study):
/// `kappa^T (p - mu) >= sqrt(2 kappa^T Sigma kappa) erfinv(1 - 2 delta) + r_robot + a0`,
/// `kappa = (p - mu) / ||p - mu||`. With `kappa` a function of `p`, `kappa^T (p - mu) = ||p - mu||`, so
/// `g(p) = ||p - mu|| - sigma(p) z - (r_robot + a0)` with `sigma(p) = sqrt(kappa^T Sigma kappa)` and
/// `z = Phi^-1(1 - delta)`. The gradient is exact:
/// `dg/dp = kappa - z (I - kappa kappa^T) Sigma kappa / (||p - mu|| sigma)`; for isotropic `Sigma`
/// the second term vanishes and the row is the half-plane of the study with `kappa` frozen.
/// (The tangential term uses `max(||p - mu||, 1 cm)` so it stays bounded at the mean.)
pub fn chance(
    pbar: &Vector2<f64>,
    mu: &Vector2<f64>,
    cov: &Matrix2<f64>,
    robot_radius_m: f64,
    ped_radius_m: f64,
    delta: f64,
) -> LinearRow {
    let (rho, kappa) = distance_and_direction(pbar, mu);
    let z = normal_quantile_upper(delta);
    let sym = 0.5 * (cov + cov.transpose());
    let sk = sym * kappa;
    let var = kappa.dot(&sk).max(0.0);
    let sigma = var.sqrt();
    let mut grad = kappa;
    if sigma > 1e-12 {
        let tangential = sk - kappa * kappa.dot(&sk);
        grad -= tangential * (z / (rho.max(1e-2) * sigma));
    }
    if !(grad[0].is_finite() && grad[1].is_finite()) {
        grad = kappa;
    }
    LinearRow {
        value: rho - sigma * z - (robot_radius_m + ped_radius_m),
        grad_now: grad,
        grad_prev: Vector2::zeros(),
    }
}

/// The Hessian in `p` of the chance row [`chance`]'s `g(p) = ||p - mu|| - sigma(p) z - r`,
/// `sigma(p) = sqrt(kappa^T Sigma kappa)`: with `P = I - kappa kappa^T`, `a = Sigma kappa`,
/// `c = sigma^2`, the tangential part of the gradient `v = P a` and `w = 1 / (rho sigma)`,
/// `H = P / rho - z (w (Sigma - c I - 2 kappa a^T) P / rho + v (dw/dp)^T)`,
/// `dw/dp = -w^2 (sigma kappa + v / sigma)`. The back-off turns with `kappa`, so for an
/// anisotropic `Sigma` this differs from the distance's `P / rho` (which the planner used
/// before). `rho` is floored at [`MIN_CURVATURE_DISTANCE_M`] as in the gradient; where
/// `sigma` vanishes the row is the distance's.
pub fn chance_hessian(
    p: &Vector2<f64>,
    mu: &Vector2<f64>,
    cov: &Matrix2<f64>,
    delta: f64,
) -> Matrix2<f64> {
    let (rho, kappa) = distance_and_direction(p, mu);
    let rho = rho.max(MIN_CURVATURE_DISTANCE_M);
    let proj = Matrix2::identity() - kappa * kappa.transpose();
    let z = normal_quantile_upper(delta);
    let sym = 0.5 * (cov + cov.transpose());
    let a = sym * kappa;
    let c = kappa.dot(&a).max(0.0);
    let sigma = c.sqrt();
    let dist = proj / rho;
    if sigma <= 1e-12 {
        return dist;
    }
    let w = 1.0 / (rho * sigma);
    let v = proj * a;
    let dv = (sym - Matrix2::identity() * c - 2.0 * kappa * a.transpose()) * proj / rho;
    let dw = -w * w * (sigma * kappa + v / sigma);
    let h = dist - z * (w * dv + v * dw.transpose());
    let h = 0.5 * (h + h.transpose());
    if h.iter().all(|x| x.is_finite()) {
        h
    } else {
        dist
    }
}

/// The barrier `h(p) = ||p - mu|| - (r_robot + r_th)` with `r_th = a0 + sqrt(lambda_max(Sigma))`
/// (the major semi-axis of the pedestrian's bounding ellipse, Remark 1).
pub fn barrier(
    p: &Vector2<f64>,
    mu: &Vector2<f64>,
    cov: &Matrix2<f64>,
    robot_radius_m: f64,
    ped_radius_m: f64,
) -> (f64, Vector2<f64>) {
    let (rho, kappa) = distance_and_direction(p, mu);
    (
        rho - hard_radius(robot_radius_m, ped_radius_m, cov, 1.0),
        kappa,
    )
}

/// Discrete-time CBF: `g = h_k(p_k) - (1 - gamma) h_{k-1}(p_{k-1}) >= 0`, `0 < gamma <= 1`, with
/// [`barrier`] `h` evaluated against the pedestrian's forecast at each of the two steps.
/// `prev` is `(h_{k-1}, dh_{k-1}/dp_{k-1})` at the iterate; when step `k - 1` is the current,
/// fixed state its gradient is irrelevant (the QP has no variable there).
pub fn cbf(now: (f64, Vector2<f64>), prev: (f64, Vector2<f64>), gamma: f64) -> LinearRow {
    LinearRow {
        value: now.0 - (1.0 - gamma) * prev.0,
        grad_now: now.1,
        grad_prev: -(1.0 - gamma) * prev.1,
    }
}
