//! The kinematic bicycle of the reference study with the corrected derivatives
//! (`../shared/reference/NOTES.md`), its RK4 discretisation and exact Jacobians.
//!
//! State `x = [px, py, phi, vx, vy, r, delta]`, input `u = [F, ddelta]`, `L = l_R + l_F`:
//!
//! ```text
//! px'    = vx cos(phi) - vy sin(phi)
//! py'    = vx sin(phi) + vy cos(phi)
//! phi'   = r
//! vx'    = F / m
//! vy'    = (ddelta vx + delta vx') l_R / L
//! r'     = (ddelta vx + delta vx') / L
//! delta' = ddelta
//! ```
//!
//! The study prints `(vx' + delta vx) l_R / L` for the last two rows; that is an erratum:
//! `vy = delta vx l_R / L` and `r = delta vx / L` differentiate to the rows above.

use nalgebra::SMatrix;

use super::{Input, State};
use crate::scenario::RobotLimits;

/// 7x7 state Jacobian.
pub type StateJacobian = SMatrix<f64, 7, 7>;
/// 7x2 input Jacobian.
pub type InputJacobian = SMatrix<f64, 7, 2>;

/// Structural non-zeros of the RK4 step's Jacobian `[dx+/dx, dx+/du]` (rows: state; columns:
/// the 7 states then the 2 inputs). The QP keeps exactly these entries, so its sparsity pattern
/// is fixed; a test checks that every other entry is zero at random points.
pub const JACOBIAN_PATTERN: [[bool; 9]; 7] = {
    const O: bool = false;
    const I: bool = true;
    [
        [I, O, I, I, I, I, I, I, I],
        [O, I, I, I, I, I, I, I, I],
        [O, O, I, I, O, I, I, I, I],
        [O, O, O, I, O, O, O, I, O],
        [O, O, O, I, I, O, I, I, I],
        [O, O, O, I, O, I, I, I, I],
        [O, O, O, O, O, O, I, O, I],
    ]
};

/// Physical parameters and bounds of the bicycle (SI units). Built from
/// [`RobotLimits`], whose `Default` holds the documented values.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BicycleParams {
    /// Mass (kg). Default 5.
    pub mass_kg: f64,
    /// Rear axle to centre of mass (m). Default 0.15.
    pub l_rear_m: f64,
    /// Front axle to centre of mass (m). Default 0.15.
    pub l_front_m: f64,
    /// `|F|` bound (N). Default 4.
    pub max_force_n: f64,
    /// `|ddelta|` bound (rad/s). Default 0.3 pi.
    pub max_steer_rate_rad_s: f64,
    /// `|delta|` bound (rad). Default 0.5.
    pub max_steer_rad: f64,
    /// Upper bound of `vx` (m/s). Default 1.5.
    pub max_speed_m_s: f64,
    /// `vx >= -max_reverse_speed_m_s` (m/s). Default 0.
    pub max_reverse_speed_m_s: f64,
}

impl BicycleParams {
    /// Copy the model limits of a scenario's robot.
    pub fn from_limits(l: &RobotLimits) -> Self {
        BicycleParams {
            mass_kg: l.mass_kg,
            l_rear_m: l.l_rear_m,
            l_front_m: l.l_front_m,
            max_force_n: l.max_force_n,
            max_steer_rate_rad_s: l.max_steer_rate_rad_s,
            max_steer_rad: l.max_steer_rad,
            max_speed_m_s: l.max_speed_m_s,
            max_reverse_speed_m_s: l.max_reverse_speed_m_s,
        }
    }

    /// Wheelbase `l_R + l_F` (m).
    pub fn wheelbase_m(&self) -> f64 {
        self.l_rear_m + self.l_front_m
    }

    /// Clamp an input into the box `|F| <= max_force_n`, `|ddelta| <= max_steer_rate_rad_s`
    /// (non-finite entries become 0).
    pub fn clamp_input(&self, u: &Input) -> Input {
        let c = |v: f64, b: f64| if v.is_finite() { v.clamp(-b, b) } else { 0.0 };
        Input::new(
            c(u[0], self.max_force_n),
            c(u[1], self.max_steer_rate_rad_s),
        )
    }
}

impl Default for BicycleParams {
    fn default() -> Self {
        BicycleParams::from_limits(&RobotLimits::default())
    }
}

/// Continuous-time right-hand side `x' = f(x, u)`.
pub fn continuous(x: &State, u: &Input, p: &BicycleParams) -> State {
    let (phi, vx, vy, r, delta) = (x[2], x[3], x[4], x[5], x[6]);
    let (f, dd) = (u[0], u[1]);
    let l = p.wheelbase_m();
    let (s, c) = phi.sin_cos();
    let ax = f / p.mass_kg;
    let w = dd * vx + delta * ax;
    State::from([
        vx * c - vy * s,
        vx * s + vy * c,
        r,
        ax,
        w * p.l_rear_m / l,
        w / l,
        dd,
    ])
}

/// Jacobians `(df/dx, df/du)` of [`continuous`].
pub fn continuous_jacobians(
    x: &State,
    u: &Input,
    p: &BicycleParams,
) -> (StateJacobian, InputJacobian) {
    let (phi, vx, vy, delta) = (x[2], x[3], x[4], x[6]);
    let (f, dd) = (u[0], u[1]);
    let l = p.wheelbase_m();
    let m = p.mass_kg;
    let kr = p.l_rear_m / l;
    let (s, c) = phi.sin_cos();
    let mut a = StateJacobian::zeros();
    a[(0, 2)] = -vx * s - vy * c;
    a[(0, 3)] = c;
    a[(0, 4)] = -s;
    a[(1, 2)] = vx * c - vy * s;
    a[(1, 3)] = s;
    a[(1, 4)] = c;
    a[(2, 5)] = 1.0;
    a[(4, 3)] = dd * kr;
    a[(4, 6)] = f / m * kr;
    a[(5, 3)] = dd / l;
    a[(5, 6)] = f / (m * l);
    let mut b = InputJacobian::zeros();
    b[(3, 0)] = 1.0 / m;
    b[(4, 0)] = delta / m * kr;
    b[(4, 1)] = vx * kr;
    b[(5, 0)] = delta / (m * l);
    b[(5, 1)] = vx / l;
    b[(6, 1)] = 1.0;
    (a, b)
}

/// One classical Runge-Kutta 4 step of length `dt_s` with the input held constant.
pub fn rk4_step(x: &State, u: &Input, dt_s: f64, p: &BicycleParams) -> State {
    let h = dt_s;
    let k1 = continuous(x, u, p);
    let k2 = continuous(&(x + k1 * (0.5 * h)), u, p);
    let k3 = continuous(&(x + k2 * (0.5 * h)), u, p);
    let k4 = continuous(&(x + k3 * h), u, p);
    x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0)
}

/// [`rk4_step`] and its exact Jacobians `(x+, dx+/dx, dx+/du)` by the chain rule through the
/// four stages.
pub fn rk4_step_with_jacobians(
    x: &State,
    u: &Input,
    dt_s: f64,
    p: &BicycleParams,
) -> (State, StateJacobian, InputJacobian) {
    let h = dt_s;
    let eye = StateJacobian::identity();
    let k1 = continuous(x, u, p);
    let (a1, b1) = continuous_jacobians(x, u, p);
    let (dk1x, dk1u) = (a1, b1);

    let x2 = x + k1 * (0.5 * h);
    let k2 = continuous(&x2, u, p);
    let (a2, b2) = continuous_jacobians(&x2, u, p);
    let dk2x = a2 * (eye + dk1x * (0.5 * h));
    let dk2u = a2 * dk1u * (0.5 * h) + b2;

    let x3 = x + k2 * (0.5 * h);
    let k3 = continuous(&x3, u, p);
    let (a3, b3) = continuous_jacobians(&x3, u, p);
    let dk3x = a3 * (eye + dk2x * (0.5 * h));
    let dk3u = a3 * dk2u * (0.5 * h) + b3;

    let x4 = x + k3 * h;
    let k4 = continuous(&x4, u, p);
    let (a4, b4) = continuous_jacobians(&x4, u, p);
    let dk4x = a4 * (eye + dk3x * h);
    let dk4u = a4 * dk3u * h + b4;

    let next = x + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
    let jx = eye + (dk1x + dk2x * 2.0 + dk3x * 2.0 + dk4x) * (h / 6.0);
    let ju = (dk1u + dk2u * 2.0 + dk3u * 2.0 + dk4u) * (h / 6.0);
    (next, jx, ju)
}

/// Roll a sequence of inputs forward from `x0`: returns `x_0 .. x_N`.
pub fn rollout(x0: &State, inputs: &[Input], dt_s: f64, p: &BicycleParams) -> Vec<State> {
    let mut out = Vec::with_capacity(inputs.len() + 1);
    out.push(*x0);
    let mut x = *x0;
    for u in inputs {
        x = rk4_step(&x, u, dt_s, p);
        out.push(x);
    }
    out
}

/// Vector-Jacobian product `[dx+/dx, dx+/du]^T y` of [`rk4_step`] by one reverse sweep through
/// the four stages (cheaper than forming the Jacobians; used for the Lagrangian Hessian).
pub fn rk4_vjp(x: &State, u: &Input, dt_s: f64, p: &BicycleParams, y: &State) -> (State, Input) {
    let h = dt_s;
    let k1 = continuous(x, u, p);
    let x2 = x + k1 * (0.5 * h);
    let k2 = continuous(&x2, u, p);
    let x3 = x + k2 * (0.5 * h);
    let k3 = continuous(&x3, u, p);
    let x4 = x + k3 * h;
    let (a4, b4) = continuous_jacobians(&x4, u, p);
    let (a3, b3) = continuous_jacobians(&x3, u, p);
    let (a2, b2) = continuous_jacobians(&x2, u, p);
    let (a1, b1) = continuous_jacobians(x, u, p);
    let mut xb = *y;
    let k4b = y * (h / 6.0);
    let mut k3b = y * (h / 3.0);
    let mut k2b = y * (h / 3.0);
    let mut k1b = y * (h / 6.0);
    let x4b = a4.transpose() * k4b;
    let mut ub = b4.transpose() * k4b;
    xb += x4b;
    k3b += x4b * h;
    let x3b = a3.transpose() * k3b;
    ub += b3.transpose() * k3b;
    xb += x3b;
    k2b += x3b * (0.5 * h);
    let x2b = a2.transpose() * k2b;
    ub += b2.transpose() * k2b;
    xb += x2b;
    k1b += x2b * (0.5 * h);
    xb += a1.transpose() * k1b;
    ub += b1.transpose() * k1b;
    (xb, ub)
}
