//! The SQP's iterate and multiplier types, and their mapping to and from the QP's variable
//! vector `z` ([`Layout`]).

use nalgebra::Vector2;

use super::super::qp::Layout;
use super::super::{Input, State};

/// The SQP iterate: `x_0 .. x_N` (`x_0` fixed), `u_0 .. u_{N-1}`, collision slacks
/// `s_1 .. s_N` and wall slacks `w_1 .. w_N` (zero when there are no walls).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Iterate {
    pub xs: Vec<State>,
    pub us: Vec<Input>,
    pub slack: Vec<f64>,
    pub wall_slack: Vec<f64>,
}

impl Iterate {
    /// The QP's variable vector `z` of this iterate (`x_0` is not a variable).
    pub(super) fn to_z(&self, l: &Layout) -> Vec<f64> {
        let mut z = vec![0.0; l.num_vars()];
        for k in 0..l.n {
            z[l.u(k, 0)] = self.us[k][0];
            z[l.u(k, 1)] = self.us[k][1];
            for i in 0..7 {
                z[l.x(k + 1, i)] = self.xs[k + 1][i];
            }
            z[l.s(k + 1)] = self.slack[k];
            if l.has_walls() {
                z[l.w(k + 1)] = self.wall_slack[k];
            }
        }
        z
    }

    /// Inputs and states with zero slacks.
    pub(super) fn without_slack(xs: Vec<State>, us: Vec<Input>) -> Iterate {
        let n = us.len();
        Iterate {
            xs,
            us,
            slack: vec![0.0; n],
            wall_slack: vec![0.0; n],
        }
    }

    /// The iterate of a QP variable vector `z`, starting at `x0`.
    pub(super) fn from_z(l: &Layout, z: &[f64], x0: &State) -> Iterate {
        let mut xs = Vec::with_capacity(l.n + 1);
        xs.push(*x0);
        let mut us = Vec::with_capacity(l.n);
        let mut slack = Vec::with_capacity(l.n);
        let mut wall_slack = Vec::with_capacity(l.n);
        for k in 0..l.n {
            us.push(Input::new(z[l.u(k, 0)], z[l.u(k, 1)]));
            xs.push(State::from_fn(|i, _| z[l.x(k + 1, i)]));
            slack.push(z[l.s(k + 1)]);
            wall_slack.push(if l.has_walls() { z[l.w(k + 1)] } else { 0.0 });
        }
        Iterate {
            xs,
            us,
            slack,
            wall_slack,
        }
    }

    /// Every state, input and slack is finite.
    pub(super) fn all_finite(&self) -> bool {
        self.xs.iter().all(|x| x.iter().all(|v| v.is_finite()))
            && self.us.iter().all(|u| u.iter().all(|v| v.is_finite()))
            && self.slack.iter().all(|v| v.is_finite())
            && self.wall_slack.iter().all(|v| v.is_finite())
    }

    /// Largest collision slack (m), 0 when there is none.
    pub(super) fn max_slack(&self) -> f64 {
        self.slack.iter().fold(0.0f64, |m, v| m.max(*v))
    }

    /// Largest wall slack (m), 0 when there is none.
    pub(super) fn max_wall_slack(&self) -> f64 {
        self.wall_slack.iter().fold(0.0f64, |m, v| m.max(*v))
    }
}

/// The robot position `(px, py)` of a state.
pub(super) fn pos(x: &State) -> Vector2<f64> {
    Vector2::new(x[0], x[1])
}

/// KKT residuals of the NLP at an iterate with the last QP's multipliers.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct KktResidual {
    /// `|grad_z L|_inf / (1 + |grad_(u,x) f|_inf)` over every variable, slacks included.
    pub stationarity: f64,
    /// Largest dynamics defect or constraint violation.
    pub primal: f64,
    /// `max_i y_i g_i / s_c` over the inequality rows, `s_c` IPOPT's scale of the mean
    /// multiplier of the rows that are not slack signs (1 for multipliers up to 100).
    pub complementarity: f64,
}

/// The multipliers that weight the constraint curvature in the Hessian: dynamics rows (`7N`,
/// stage-major), collision rows (`K N`, step-major) and wall rows (`H N`, step-major). Any part
/// may be unknown (no curvature from it), e.g. at the first step of an episode.
#[derive(Debug, Clone, Default, PartialEq)]
pub(super) struct CurvatureMultipliers {
    pub dynamics: Option<Vec<f64>>,
    pub collision: Option<Vec<f64>>,
    pub walls: Option<Vec<f64>>,
}

impl CurvatureMultipliers {
    /// The dynamics and collision parts of a full QP multiplier vector (rows in [`Layout`]
    /// order): the only place where a multiplier vector is split.
    pub fn of_qp(l: &Layout, y: &[f64]) -> Self {
        let nd = l.num_dyn_rows();
        let nc = nd + l.n * l.k;
        CurvatureMultipliers {
            dynamics: Some(y[..nd].to_vec()),
            collision: Some(y[nd..nc].to_vec()),
            walls: l.has_walls().then(|| y[nc..nc + l.n * l.h].to_vec()),
        }
    }
}

/// Collision multipliers keyed by (forecast index, step): `(index, k, y)`.
pub(super) type KeyedCollision = Vec<(usize, usize, f64)>;

/// The multipliers a control step leaves for the next one.
#[derive(Debug, Clone, Default)]
pub(super) struct PreviousMultipliers {
    /// Dynamics multipliers (`7N`) and collision multipliers keyed by (forecast index, step),
    /// for the first Hessian of the next step.
    pub curvature: Option<(Vec<f64>, KeyedCollision)>,
    /// All final multipliers with their layout and the forecast indices of the pedestrian
    /// slots, for the KKT test at the next step's warm start.
    pub full: Option<(Layout, Vec<usize>, Vec<f64>)>,
}
