//! Why a control step is unsolved: [`Unsolved::Infeasible`] when it is proved that no input
//! meets the first horizon step's constraints ([`first_step_infeasible`]) or that no input
//! sequence meets the rows of some later horizon step ([`horizon_infeasible`]), else
//! [`Unsolved::NotConverged`].
//!
//! What the first-step proof proves: for every input `u_0` in the box `|F| <= max_force_n`,
//! `|ddelta| <= max_steer_rate_rad_s`, the RK4 step from the (fixed) current state gives a
//! robot position `p_1` at which some row of horizon step 1 is violated by more than
//! `violation_tol_m`: a pedestrian's collision row (hard, chance or CBF
//! `h_1(p_1) - (1 - gamma) h_0(p_0)`, every pedestrian of the step's problem, not only the K
//! in the QP) or a wall row (the disc's penetration into a fixed half-plane or a segment).
//! Step 1's rows depend on `u_0` alone, so then every plan violates one of them by more than
//! the tolerance the planner reports violations with, whatever the solver does. The proof
//! splits the input box until the interval enclosure of `p_1` over each piece
//! ([`super::interval`]) lies where one row is violated; it fails (not proved) as soon as the
//! centre of a piece meets every row (a feasible first input exists), or after
//! [`MAX_BOXES`] pieces. The vx and steering-angle bounds of step 1 are left out (the
//! enclosure then covers more positions than the problem allows, so the proof stays sound).

use nalgebra::Vector2;

use super::constraints::{self, hard_radius, lambda_max};
use super::dynamics;
use super::interval::{self, Interval};
use super::problem::{Problem, Track};
use super::settings::MpcSettings;
use super::{Input, SolveStatus, Unsolved};
use crate::scenario::ConstraintSpec;

/// Input-box pieces the proof may examine before it gives up (not proved).
pub const MAX_BOXES: usize = 4096;

/// The class of a step with `status` (none when it is `Solved`); `locally_infeasible`: the
/// step's phase-1 solve converged with slack (used only when no proof holds).
pub fn classify(
    s: &MpcSettings,
    prob: &Problem,
    status: SolveStatus,
    locally_infeasible: bool,
) -> Option<Unsolved> {
    classify_with(status, locally_infeasible, || proved_infeasible(s, prob))
}

/// [`classify`] with the proof given as `proved` (called only for an unsolved step), for a
/// caller that may already have run [`proved_infeasible`] on the step's problem.
pub fn classify_with(
    status: SolveStatus,
    locally_infeasible: bool,
    proved: impl FnOnce() -> bool,
) -> Option<Unsolved> {
    match status {
        SolveStatus::Solved => None,
        _ if proved() => Some(Unsolved::Infeasible),
        _ if locally_infeasible => Some(Unsolved::LocallyInfeasible),
        _ => Some(Unsolved::NotConverged),
    }
}

/// Whether it is proved that no plan meets every row: at the first step
/// ([`first_step_infeasible`]) or at a later one ([`horizon_infeasible`]).
pub fn proved_infeasible(s: &MpcSettings, prob: &Problem) -> bool {
    first_step_infeasible(s, prob) || horizon_infeasible(s, prob)
}

/// Whether it is proved that every plan violates some row of some horizon step `k` by more
/// than `violation_tol_m`, from an enclosure of every position an input sequence in the input
/// box reaches at step `k` (the interval RK4 step applied `k` times to the box, with no
/// splitting, each step's box cut to that step's speed and steering-angle bounds, which every
/// plan meets: the enclosure still holds every plan's position, so the proof is sound). A pedestrian's hard or chance row of step `k` depends on `p_k` alone.
/// For the CBF, rows `1..=k` all met within the tolerance give
/// `h_k(p_k) >= (1 - gamma)^k h_0 - tol * sum_{i<k} (1 - gamma)^i` (unrolled), so a bound of
/// `h_k` over the enclosure below that proves a violation. Wall rows are those of
/// [`first_step_infeasible`], at step `k`.
pub fn horizon_infeasible(s: &MpcSettings, prob: &Problem) -> bool {
    if prob.n == 0 || !prob.x0.iter().all(|v| v.is_finite()) {
        return false;
    }
    let b = &s.bicycle;
    let u = [
        Interval::new(-b.max_force_n, b.max_force_n),
        Interval::new(-b.max_steer_rate_rad_s, b.max_steer_rate_rad_s),
    ];
    let mut x: interval::StateBox = std::array::from_fn(|i| Interval::point(prob.x0[i]));
    for k in 1..=prob.n {
        x = interval::rk4_step_box(&x, &u, prob.dt_s, b);
        // every plan meets the step's speed and steering bounds (hard bounds of the QP)
        let (Some(vx), Some(delta)) = (
            x[3].intersect(prob.vx_lo[k - 1], prob.vx_hi[k - 1]),
            x[6].intersect(prob.delta_lo[k - 1], prob.delta_hi[k - 1]),
        ) else {
            return false;
        };
        (x[3], x[6]) = (vx, delta);
        if !x.iter().all(|i| i.lo.is_finite() && i.hi.is_finite()) {
            return false;
        }
        if violated_over(s, prob, k, &x[0], &x[1]) {
            return true;
        }
    }
    false
}

/// Whether it is proved that every input violates some row of horizon step 1 by more than
/// `violation_tol_m` (see the module documentation).
pub fn first_step_infeasible(s: &MpcSettings, prob: &Problem) -> bool {
    if prob.n == 0 || !prob.x0.iter().all(|v| v.is_finite()) {
        return false;
    }
    let b = &s.bicycle;
    let (fmax, dmax) = (b.max_force_n, b.max_steer_rate_rad_s);
    let mut stack = vec![[Interval::new(-fmax, fmax), Interval::new(-dmax, dmax)]];
    let mut examined = 0;
    while let Some(u) = stack.pop() {
        examined += 1;
        if examined > MAX_BOXES || meets_step_one(s, prob, &interval::centre(&u)) {
            return false;
        }
        let e = interval::rk4_step(&prob.x0, &u, prob.dt_s, b);
        if violated_over(s, prob, 1, &e[0], &e[1]) {
            continue;
        }
        // split the side that is wider relative to the whole box
        let (i, j) = if u[0].width() / fmax >= u[1].width() / dmax {
            (0, 1)
        } else {
            (1, 0)
        };
        let (lo, hi) = u[i].split();
        let mut a = u;
        let mut c = u;
        a[i] = lo;
        c[i] = hi;
        debug_assert_eq!(a[j], c[j]);
        stack.push(a);
        stack.push(c);
    }
    true
}

fn pos(x: &super::State) -> Vector2<f64> {
    Vector2::new(x[0], x[1])
}

/// Whether the input `u` meets every row of step 1 within `violation_tol_m` (the rows as the
/// planner reports violations: [`Problem::collision_row`], the walls' penetration).
fn meets_step_one(s: &MpcSettings, prob: &Problem, u: &Input) -> bool {
    let x1 = dynamics::rk4_step(&prob.x0, u, prob.dt_s, &s.bicycle);
    let (p1, p0) = (pos(&x1), pos(&prob.x0));
    let tol = s.violation_tol_m;
    prob.tracks
        .iter()
        .all(|t| prob.collision_row(s, t, 1, &p1, &p0).value >= -tol)
        && (0..prob.num_walls()).all(|h| {
            let w = prob.wall_row(s, h, 1, &p1, &p0);
            w.value(&p1, &p0) - s.wall_margin_m <= tol
        })
}

/// The largest distance from `mu` to a point of the box `px x py`.
fn max_distance(px: &Interval, py: &Interval, mu: &Vector2<f64>) -> f64 {
    px.max_abs_from(mu[0]).hypot(py.max_abs_from(mu[1]))
}

/// An upper bound over every `p_k` in the box of what the rows of track `t` up to step `k`
/// need to be at least `-violation_tol_m`: the step-`k` row for the hard and chance
/// constraints; for the CBF, `h_k(p_k)` less the least value rows `1..=k` met within the
/// tolerance allow it, `(1 - gamma)^k h_0 - tol * sum_{i<k} (1 - gamma)^i`, less `tol` (for
/// `k = 1`: the step-1 row).
fn collision_upper_bound(
    s: &MpcSettings,
    prob: &Problem,
    t: &Track,
    k: usize,
    px: &Interval,
    py: &Interval,
) -> f64 {
    let (mu, cov) = (t.mean_at(k), t.cov_at(k));
    let d = max_distance(px, py, &mu);
    let (r, a0) = (s.robot_radius_m, t.radius_m);
    match s.constraint {
        ConstraintSpec::Hard { sigma_multiple } => d - hard_radius(r, a0, &cov, sigma_multiple),
        ConstraintSpec::Chance { delta } => {
            // kappa' Sigma kappa lies between the covariance's eigenvalues
            let z = constraints::normal_quantile_upper(delta);
            let sym = 0.5 * (cov + cov.transpose());
            let lmax = lambda_max(&sym);
            let lmin = (sym[(0, 0)] + sym[(1, 1)] - lmax).max(0.0);
            let var = if z >= 0.0 { lmin } else { lmax };
            d - var.sqrt() * z - (r + a0)
        }
        ConstraintSpec::Cbf { gamma } => {
            let h0 = constraints::barrier(&pos(&prob.x0), &t.mean_at(0), &t.cov_at(0), r, a0).0;
            // (1 - gamma)^k and sum_{i<k} (1 - gamma)^i = (1 - (1 - gamma)^k) / gamma (gamma > 0
            // is validated)
            let factor = (1.0 - gamma).powi(k as i32);
            let slack_sum = (1.0 - factor) / gamma;
            let tol = s.violation_tol_m;
            d - hard_radius(r, a0, &cov, 1.0) - (factor * h0 - tol * slack_sum) - tol
        }
    }
}

/// Whether some row up to step `k` is violated by more than `violation_tol_m` for every
/// `p_k` in the box `px x py` (see [`collision_upper_bound`]).
fn violated_over(s: &MpcSettings, prob: &Problem, k: usize, px: &Interval, py: &Interval) -> bool {
    let tol = s.violation_tol_m;
    let below = |v: f64| v.is_finite() && v < -tol;
    if prob
        .tracks
        .iter()
        .any(|t| below(collision_upper_bound(s, prob, t, k, px, py)))
    {
        return true;
    }
    // a fixed half-plane: the smallest penetration `n . p - offset` over the box
    let plane = prob.walls.iter().any(|w| {
        let lo = |n: f64, i: &Interval| if n >= 0.0 { n * i.lo } else { n * i.hi };
        below(-(lo(w.normal[0], px) + lo(w.normal[1], py) - w.offset))
    });
    // a segment: the distance is 1-Lipschitz, so it is at most the centre's plus the
    // half-diagonal everywhere in the box
    let centre = Vector2::new(px.mid(), py.mid());
    let half_diagonal = 0.5 * px.width().hypot(py.width());
    plane
        || prob
            .segments
            .iter()
            .any(|g| below(g.distance(&centre) + half_diagonal - s.robot_radius_m))
}
