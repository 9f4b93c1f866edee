//! The warm start of a control step from the previous one: the shifted iterate, the
//! symmetry-breaking nudge, and the previous multipliers moved onto this step's rows.

use nalgebra::Vector2;

use super::super::constraints::hard_radius;
use super::super::dynamics;
use super::super::problem::Problem;
use super::super::qp::Layout;
use super::super::settings::MpcSettings;
use super::super::{Input, State};
use super::iterate::{CurvatureMultipliers, Iterate, pos};

/// The previous plan kept for the next step's warm start: states `x_0 .. x_N`, inputs.
pub(super) type PreviousPlan = (Vec<State>, Vec<Input>);

/// The warm start: the previous multiple-shooting iterate shifted by one step (the cold
/// roll-out when there is none or it is not finite).
pub(super) fn warm_start(s: &MpcSettings, warm: Option<&PreviousPlan>, x0: &State) -> Iterate {
    let n = s.horizon_steps;
    let bp = &s.bicycle;
    match warm {
        Some((xs, us)) if xs.len() == n + 1 && us.len() == n => {
            let mut nxs = Vec::with_capacity(n + 1);
            nxs.push(*x0);
            nxs.extend(xs.iter().skip(2).copied());
            let last_u = bp.clamp_input(&us[n - 1]);
            nxs.push(dynamics::rk4_step(&xs[n], &last_u, s.dt_s, bp));
            let mut nus: Vec<Input> = us.iter().skip(1).map(|u| bp.clamp_input(u)).collect();
            nus.push(last_u);
            let it = Iterate::without_slack(nxs, nus);
            if it.all_finite() {
                return it;
            }
            cold_start(s, x0)
        }
        _ => cold_start(s, x0),
    }
}

/// A warm start whose path passes through a thin wall (a segment) starts the SQP on the
/// wrong side of it: past the wall the segment's rows see a clear plan, only the crossing
/// move is pushed back, and the merit jumps wherever a trial step moves a crossing (the
/// failed line searches of the reactive HERMES corridor, `book/src/planner.md`). Such a
/// warm start is replaced by its own inputs rolled out from `x0`, else by braking, whichever
/// first crosses no segment; it is kept when both do.
pub(super) fn uncross(s: &MpcSettings, prob: &Problem, it: &mut Iterate) {
    let crosses = |xs: &[State]| {
        let points: Vec<Vector2<f64>> = xs.iter().map(pos).collect();
        prob.path_crosses_a_segment(&points)
    };
    if prob.segments.is_empty() || !crosses(&it.xs) {
        return;
    }
    let us: Vec<Input> = it.us.iter().map(|u| s.bicycle.clamp_input(u)).collect();
    let rolled = dynamics::rollout(&prob.x0, &us, s.dt_s, &s.bicycle);
    let (bxs, bus) = super::fallback::brake_plan(s, &prob.x0);
    for (xs, us) in [(rolled, us), (bxs, bus)] {
        if xs.iter().all(|x| x.iter().all(|v| v.is_finite())) && !crosses(&xs) {
            *it = Iterate::without_slack(xs, us);
            return;
        }
    }
}

/// Zero inputs rolled out from `x0`.
pub(super) fn cold_start(s: &MpcSettings, x0: &State) -> Iterate {
    let n = s.horizon_steps;
    let us = vec![Input::zeros(); n];
    let xs = dynamics::rollout(x0, &us, s.dt_s, &s.bicycle);
    Iterate::without_slack(xs, us)
}

/// Keep the warm start inside the (linear) state bounds: the merit function only measures
/// the nonlinear rows.
pub(super) fn clamp_to_bounds(prob: &Problem, it: &mut Iterate) {
    for k in 1..=prob.n {
        let x = &mut it.xs[k];
        x[3] = x[3].clamp(prob.vx_lo[k - 1], prob.vx_hi[k - 1]);
        x[6] = x[6].clamp(prob.delta_lo[k - 1], prob.delta_hi[k - 1]);
    }
}

/// How far outside a pedestrian's inflated disc an RTI warm-start position on the line to the
/// goal is still nudged (m). An RTI step is one QP, and its exact solution (the parametric
/// feedback of the `rti` module) keeps a plan that stops straight in front of a pedestrian
/// exactly symmetric, so the positions of such a plan are never inside the disc; with this
/// margin they are moved to its side as well. Before the parametric feedback the interior-point
/// QP's inexactness broke that symmetry by chance (test
/// `static_pedestrian_on_the_line_is_passed_at_the_margin`).
pub(super) const RTI_NUDGE_MARGIN_M: f64 = 0.3;

/// Initial-guess symmetry breaking: a warm-start position inside a pedestrian's inflated disc
/// (grown by `margin`) with the pedestrian (almost) straight ahead on the way to the goal is
/// moved to the disc's boundary on the right-hand side (the initial guess only; the NLP is
/// unchanged). Without it a pedestrian exactly on the straight line is a symmetric saddle at
/// which SQP stops the robot. SQP passes `margin` 0, RTI [`RTI_NUDGE_MARGIN_M`].
pub(super) fn nudge(
    s: &MpcSettings,
    prob: &Problem,
    slots: &[usize],
    margin: f64,
    it: &mut Iterate,
) {
    let p0 = pos(&prob.x0);
    let to_goal = prob.goal - p0;
    let dist = to_goal.norm();
    if !(dist.is_finite() && dist > 1e-9) {
        return;
    }
    let d = to_goal / dist;
    let right = Vector2::new(d[1], -d[0]);
    for k in 1..=prob.n {
        for &t in slots {
            let track = &prob.tracks[t];
            let mu = track.mean_at(k);
            let r = hard_radius(s.robot_radius_m, track.radius_m, &track.cov_at(k), 1.0);
            let p = pos(&it.xs[k]);
            let rel = p - mu;
            if rel.norm() >= r + margin {
                continue;
            }
            // pedestrian ahead of the robot and (almost) on the line: |lateral offset| small
            let lateral = rel.dot(&right);
            if lateral.abs() < 0.05 * r && (mu - p0).dot(&d) > 0.0 {
                let np = mu + right * (r + 1e-3) + d * rel.dot(&d);
                it.xs[k][0] = np[0];
                it.xs[k][1] = np[1];
            }
        }
    }
}

/// The multipliers `py` of the previous step (layout `l`, slot `j` holding forecast index
/// `ids[j]`) moved onto this step's rows, stage-indexed rows unshifted (a finite-horizon
/// costate is not shift-invariant: for a stationary plan, e.g. a robot parked at its goal, the
/// previous multipliers are the KKT multipliers of the warm start), collision rows following
/// their pedestrian (zero for a pedestrian that was not in the QP).
pub(super) fn carry_multipliers(
    l: &Layout,
    ids: &[usize],
    py: &[f64],
    prob: &Problem,
    slots: &[usize],
) -> Vec<f64> {
    let n = l.n;
    let mut y = vec![0.0; l.num_rows()];
    for k in 0..n {
        for i in 0..7 {
            y[7 * k + i] = py[7 * k + i];
        }
        for i in 0..4 {
            y[l.ubound_row(k, i)] = py[l.ubound_row(k, i)];
        }
    }
    for k in 1..=n {
        for (j, &t) in slots.iter().enumerate() {
            let id = prob.tracks[t].index;
            if let Some(jp) = ids.iter().position(|&v| v == id) {
                y[l.coll_row(k, j)] = py[l.coll_row(k, jp)];
            }
        }
        for h in 0..l.h {
            y[l.wall_row(k, h)] = py[l.wall_row(k, h)];
        }
        for i in 0..4 {
            y[l.xbound_row(k, i)] = py[l.xbound_row(k, i)];
        }
        y[l.slack_row(k)] = py[l.slack_row(k)];
        if l.has_walls() {
            y[l.wall_slack_row(k)] = py[l.wall_slack_row(k)];
        }
    }
    y
}

/// The multipliers for the first Hessian of a step: the previous step's dynamics multipliers
/// (`pd`, `7N`) and collision multipliers keyed by (forecast index, step) (`pc`), shifted by
/// one step (the last stage repeated), collision rows following their pedestrian.
pub(super) fn shifted_curvature(
    n: usize,
    pd: &[f64],
    pc: &[(usize, usize, f64)],
    prob: &Problem,
    slots: &[usize],
) -> CurvatureMultipliers {
    let kslots = slots.len();
    let dynamics = (pd.len() == 7 * n).then(|| {
        let mut v = vec![0.0; 7 * n];
        for k in 0..n {
            let src = (k + 1).min(n - 1);
            v[7 * k..7 * k + 7].copy_from_slice(&pd[7 * src..7 * src + 7]);
        }
        v
    });
    let mut c = vec![0.0; n * kslots];
    for k in 1..=n {
        for (j, &t) in slots.iter().enumerate() {
            let id = prob.tracks[t].index;
            let kk = (k + 1).min(n);
            if let Some(&(_, _, yv)) = pc.iter().find(|e| e.0 == id && e.1 == kk) {
                c[(k - 1) * kslots + j] = yv;
            }
        }
    }
    CurvatureMultipliers {
        dynamics,
        collision: Some(c),
        walls: None,
    }
}

/// The collision multipliers of a step keyed by (forecast index, step), for the next step's
/// [`shifted_curvature`].
pub(super) fn keyed_collision(
    n: usize,
    c: &[f64],
    prob: &Problem,
    slots: &[usize],
) -> Vec<(usize, usize, f64)> {
    let kslots = slots.len();
    let mut m = Vec::with_capacity(c.len());
    for k in 1..=n {
        for (j, &t) in slots.iter().enumerate() {
            m.push((prob.tracks[t].index, k, c[(k - 1) * kslots + j]));
        }
    }
    m
}
