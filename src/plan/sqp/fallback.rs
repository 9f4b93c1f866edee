//! What a control step applies when the solve did not give a usable plan: the previous plan
//! shifted by one step when it is feasible, else braking; and the feasibility check of a
//! rolled-out plan.

use super::super::dynamics;
use super::super::problem::Problem;
use super::super::settings::MpcSettings;
use super::super::{Input, SolveStatus, State, Violation};
use super::iterate::{Iterate, pos};
use super::warm::PreviousPlan;
use nalgebra::Vector2;

/// The input that brakes towards standstill within one step (bounded), steering held.
pub(super) fn brake_input(s: &MpcSettings, x: &State) -> Input {
    let b = &s.bicycle;
    let vx = if x[3].is_finite() { x[3] } else { 0.0 };
    let f = (-b.mass_kg * vx / s.dt_s).clamp(-b.max_force_n, b.max_force_n);
    b.clamp_input(&Input::new(f, 0.0))
}

/// Braking over the horizon from `x0`.
pub(super) fn brake_plan(s: &MpcSettings, x0: &State) -> PreviousPlan {
    let mut xs = vec![*x0];
    let mut us = Vec::new();
    let mut x = *x0;
    for _ in 0..s.horizon_steps {
        let u = brake_input(s, &x);
        x = dynamics::rk4_step(&x, &u, s.dt_s, &s.bicycle);
        us.push(u);
        xs.push(x);
    }
    (xs, us)
}

/// The previous solution shifted by one step (inputs), rolled out from `x0`.
pub(super) fn shifted_previous(
    s: &MpcSettings,
    warm: Option<&PreviousPlan>,
    x0: &State,
) -> Option<PreviousPlan> {
    let (_, us) = warm?;
    let n = s.horizon_steps;
    let mut shifted: Vec<Input> = us.iter().skip(1).copied().collect();
    let last = us.last().copied().unwrap_or_else(Input::zeros);
    while shifted.len() < n {
        shifted.push(last);
    }
    let shifted: Vec<Input> = shifted.iter().map(|u| s.bicycle.clamp_input(u)).collect();
    let xs = dynamics::rollout(x0, &shifted, s.dt_s, &s.bicycle);
    Some((xs, shifted))
}

/// Violated constraints of a rolled-out plan, over every pedestrian and step, and the largest
/// penetration of the robot's disc into a wall (m; 0 when the plan keeps clear).
pub(super) fn violations(s: &MpcSettings, prob: &Problem, xs: &[State]) -> (Vec<Violation>, f64) {
    let mut out = Vec::new();
    let mut wall_violation: f64 = 0.0;
    for k in 1..=prob.n {
        let pk = pos(&xs[k]);
        let pkm1 = pos(&xs[k - 1]);
        for t in &prob.tracks {
            let r = prob.collision_row(s, t, k, &pk, &pkm1);
            if r.value < -s.violation_tol_m {
                out.push(Violation {
                    pedestrian: t.index,
                    step: k,
                    amount_m: -r.value,
                });
            }
        }
        wall_violation = wall_violation.max(step_wall_violation(s, prob, k, &pk, &pkm1));
    }
    (out, wall_violation)
}

/// The largest penetration (m) of the robot's disc into a wall along the move
/// `p_{k-1} -> p_k` of horizon step `k` (negative: the clearance left).
fn step_wall_violation(
    s: &MpcSettings,
    prob: &Problem,
    k: usize,
    pk: &Vector2<f64>,
    pkm1: &Vector2<f64>,
) -> f64 {
    let mut v = f64::NEG_INFINITY;
    for h in 0..prob.num_walls() {
        let w = prob.wall_row(s, h, k, pk, pkm1);
        // the rows keep `wall_margin_m` more: the disc's penetration is the rest
        v = v.max(w.value(pk, pkm1) - s.wall_margin_m);
    }
    v
}

/// The largest penetration (m) of the robot's disc into a wall along a rolled-out plan
/// (0 when it keeps clear).
pub(super) fn wall_violation(s: &MpcSettings, prob: &Problem, xs: &[State]) -> f64 {
    (1..xs.len().min(prob.n + 1)).fold(0.0, |acc: f64, k| {
        acc.max(step_wall_violation(
            s,
            prob,
            k,
            &pos(&xs[k]),
            &pos(&xs[k - 1]),
        ))
    })
}

/// The plan's first input, then braking ([`brake_input`]) for the rest of the horizon,
/// rolled out from `x0`: where the robot ends up if it applies this step and the next steps
/// find nothing better than stopping.
fn first_then_brake(s: &MpcSettings, x0: &State, u0: &Input) -> Vec<State> {
    let mut x = dynamics::rk4_step(x0, &s.bicycle.clamp_input(u0), s.dt_s, &s.bicycle);
    let mut xs = vec![*x0, x];
    for _ in 1..s.horizon_steps {
        x = dynamics::rk4_step(&x, &brake_input(s, &x), s.dt_s, &s.bicycle);
        xs.push(x);
    }
    xs
}

/// How far (m) a plan's disc goes into a wall: along its own roll-out, and along its first
/// input followed by braking ([`first_then_brake`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct WallCheck {
    pub own: f64,
    pub brake: f64,
}

impl WallCheck {
    pub fn of(s: &MpcSettings, prob: &Problem, xs: &[State], us: &[Input]) -> WallCheck {
        let own = wall_violation(s, prob, xs);
        let brake = us.first().map_or(own, |u0| {
            wall_violation(s, prob, &first_then_brake(s, &prob.x0, u0))
        });
        WallCheck { own, brake }
    }

    /// Whether applying the plan leaves the robot a way to stay clear of every wall (passive
    /// safety, Fraichard and Asama 2004): braking after its first input keeps clear, or, for a
    /// converged plan (`solved`), the plan itself does. An unsolved plan that keeps clear over
    /// its horizon may still end heading into a wall too fast to turn or stop, so only the
    /// braking certificate counts for it.
    pub fn passes(&self, s: &MpcSettings, solved: bool) -> bool {
        self.brake <= s.violation_tol_m || solved && self.own <= s.violation_tol_m
    }

    /// The least of the two violations.
    fn least(&self) -> f64 {
        self.own.min(self.brake)
    }
}

/// The largest wall violation (m) of the plan the iterate's inputs give (clamped, rolled out
/// from `x0`).
pub(super) fn rollout_wall_violation(s: &MpcSettings, prob: &Problem, it: &Iterate) -> f64 {
    let us: Vec<Input> = it.us.iter().map(|u| s.bicycle.clamp_input(u)).collect();
    let xs = dynamics::rollout(&prob.x0, &us, s.dt_s, &s.bicycle);
    violations(s, prob, &xs).1
}

/// No constraint of the rolled-out plan is violated beyond the tolerance.
pub(super) fn feasible(s: &MpcSettings, prob: &Problem, xs: &[State]) -> bool {
    let (v, w) = violations(s, prob, xs);
    v.is_empty() && w <= s.violation_tol_m
}

/// The plan a control step applies, with its status.
pub(super) struct Applied {
    pub status: SolveStatus,
    /// The iterate kept for the warm start and the report.
    pub it: Iterate,
    /// The applied plan (rolled out with clamped inputs).
    pub xs: Vec<State>,
    pub us: Vec<Input>,
}

impl Applied {
    fn of_plan(status: SolveStatus, (xs, us): PreviousPlan) -> Applied {
        Applied {
            status,
            it: Iterate::without_slack(xs.clone(), us.clone()),
            xs,
            us,
        }
    }
}

/// The plan to apply after the solve ended with `it`: the shifted previous plan when the solve
/// failed (braking when that is not finite either); else the solution rolled out with clamped
/// inputs, replaced by the shifted previous plan when it needed slack or hit the iteration
/// limit infeasible and the previous plan is feasible.
pub(super) fn decide(
    s: &MpcSettings,
    prob: &Problem,
    warm: Option<&PreviousPlan>,
    it: Iterate,
    converged: bool,
    failed: bool,
) -> Applied {
    let x0 = prob.x0;
    if failed || !it.all_finite() {
        return match shifted_previous(s, warm, &x0) {
            Some(p) if p.0.iter().all(|x| x.iter().all(|v| v.is_finite())) => {
                Applied::of_plan(SolveStatus::Fallback, p)
            }
            _ => Applied::of_plan(SolveStatus::NumericalError, brake_plan(s, &x0)),
        };
    }
    let us: Vec<Input> = it.us.iter().map(|u| s.bicycle.clamp_input(u)).collect();
    let xs = dynamics::rollout(&x0, &us, s.dt_s, &s.bicycle);
    let status = if !converged {
        SolveStatus::IterationLimit
    } else if it.max_slack() > s.slack_tol_m || it.max_wall_slack() > s.slack_tol_m {
        SolveStatus::SolvedWithSlack
    } else {
        SolveStatus::Solved
    };
    let needs_fallback = status == SolveStatus::SolvedWithSlack
        || (status == SolveStatus::IterationLimit && !feasible(s, prob, &xs));
    let fallback = needs_fallback
        .then(|| shifted_previous(s, warm, &x0).filter(|(pxs, _)| feasible(s, prob, pxs)))
        .flatten();
    let applied = match fallback {
        Some(p) => Applied::of_plan(SolveStatus::Fallback, p),
        None => Applied { status, it, xs, us },
    };
    wall_safe(s, prob, warm, applied)
}

/// `applied`, unless applying it leaves the robot no way to stay clear of a wall
/// ([`WallCheck::passes`]) while the shifted previous plan or braking does: then the first of
/// those that does (status [`SolveStatus::Fallback`]). When none does, `applied` if it keeps
/// clear over its horizon, else the one of the three that goes least far into a wall. A
/// converged plan that keeps clear of every wall is never replaced; a scene without walls is
/// never touched.
fn wall_safe(
    s: &MpcSettings,
    prob: &Problem,
    warm: Option<&PreviousPlan>,
    applied: Applied,
) -> Applied {
    if prob.num_walls() == 0 {
        return applied;
    }
    let check = WallCheck::of(s, prob, &applied.xs, &applied.us);
    if check.passes(s, applied.status == SolveStatus::Solved) {
        return applied;
    }
    let x0 = prob.x0;
    let finite = |p: &PreviousPlan| p.0.iter().all(|x| x.iter().all(|v| v.is_finite()));
    let others = [
        shifted_previous(s, warm, &x0).filter(finite),
        Some(brake_plan(s, &x0)),
    ];
    let mut best: Option<(f64, PreviousPlan)> = None;
    for p in others.into_iter().flatten() {
        let c = WallCheck::of(s, prob, &p.0, &p.1);
        if c.passes(s, false) {
            return Applied::of_plan(SolveStatus::Fallback, p);
        }
        if c.least() < best.as_ref().map_or(check.least(), |b| b.0) {
            best = Some((c.least(), p));
        }
    }
    match best {
        Some((_, p)) if check.own > s.violation_tol_m => Applied::of_plan(SolveStatus::Fallback, p),
        _ => applied,
    }
}
