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

/// The penetration (m) of the robot's disc into a wall the wall check ([`WallCheck::passes`])
/// allows: none. The rows keep `wall_margin_m` (1e-4 m) more, so a plan that meets them to the
/// stopping test's primal tolerance passes with room; `violation_tol_m` (1e-4 m) would let an
/// applied plan end 0.04 mm inside a wall (`hermes_react`, `chance` with cv, run 56).
const WALL_CHECK_PENETRATION_M: f64 = 0.0;

/// The input that brakes towards standstill within one step (bounded), steering held.
pub(super) fn brake_input(s: &MpcSettings, x: &State) -> Input {
    let b = &s.bicycle;
    let vx = if x[3].is_finite() { x[3] } else { 0.0 };
    let f = (-b.mass_kg * vx / s.dt_s).clamp(-b.max_force_n, b.max_force_n);
    b.clamp_input(&Input::new(f, 0.0))
}

/// Braking over the horizon from `x0`, steering held.
pub(super) fn brake_plan(s: &MpcSettings, x0: &State) -> PreviousPlan {
    brake_rollout(s, x0, None, BrakeSteer::Held)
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

/// Where braking steers: the steering angle held ([`brake_input`]), or driven at the rate
/// bound towards straight, full left or full right. The wall certificate tries each.
#[derive(Debug, Clone, Copy, PartialEq)]
enum BrakeSteer {
    Held,
    Towards(f64),
}

/// The steering laws of braking the wall certificate tries, the held one first.
fn brake_steers(s: &MpcSettings) -> [BrakeSteer; 4] {
    let d = s.bicycle.max_steer_rad;
    [
        BrakeSteer::Held,
        BrakeSteer::Towards(0.0),
        BrakeSteer::Towards(d),
        BrakeSteer::Towards(-d),
    ]
}

/// [`brake_input`] with the steering rate of `steer`.
fn brake_input_steering(s: &MpcSettings, x: &State, steer: BrakeSteer) -> Input {
    let u = brake_input(s, x);
    match steer {
        BrakeSteer::Held => u,
        BrakeSteer::Towards(target) => {
            let delta = if x[6].is_finite() { x[6] } else { target };
            s.bicycle
                .clamp_input(&Input::new(u[0], (target - delta) / s.dt_s))
        }
    }
}

/// `first` (when given) then braking with `steer` until the horizon is full, rolled out from
/// `x0`: where the robot ends up if it applies `first` and the next steps find nothing better
/// than stopping.
fn brake_rollout(
    s: &MpcSettings,
    x0: &State,
    first: Option<&Input>,
    steer: BrakeSteer,
) -> PreviousPlan {
    let mut xs = vec![*x0];
    let mut us = Vec::with_capacity(s.horizon_steps);
    let mut x = *x0;
    for k in 0..s.horizon_steps {
        let u = match first {
            Some(u0) if k == 0 => s.bicycle.clamp_input(u0),
            _ => brake_input_steering(s, &x, steer),
        };
        x = dynamics::rk4_step(&x, &u, s.dt_s, &s.bicycle);
        us.push(u);
        xs.push(x);
    }
    (xs, us)
}

/// How far (m) a plan's disc goes into a wall: along its own roll-out, along its first input
/// followed by braking, and along braking from its last state (each braking the least over
/// the [`brake_steers`]).
#[derive(Debug, Clone, Copy)]
pub(super) struct WallCheck {
    pub own: f64,
    pub brake: f64,
    pub tail: f64,
}

impl WallCheck {
    pub fn of(s: &MpcSettings, prob: &Problem, xs: &[State], us: &[Input]) -> WallCheck {
        let own = wall_violation(s, prob, xs);
        let least = |x: &State, first: Option<&Input>| {
            brake_steers(s)
                .into_iter()
                .map(|st| wall_violation(s, prob, &brake_rollout(s, x, first, st).0))
                .fold(f64::INFINITY, f64::min)
        };
        let brake = us.first().map_or(own, |u0| least(&prob.x0, Some(u0)));
        // past the horizon the first-step relaxation of the rows does not apply
        let tail = xs.last().map_or(own, |xn| {
            brake_steers(s)
                .into_iter()
                .map(|st| {
                    let (txs, _) = brake_rollout(s, xn, None, st);
                    txs.windows(2).fold(0.0, |acc: f64, w| {
                        acc.max(step_wall_violation(s, prob, 2, &pos(&w[1]), &pos(&w[0])))
                    })
                })
                .fold(f64::INFINITY, f64::min)
        });
        WallCheck { own, brake, tail }
    }

    /// Whether applying the plan leaves the robot a way to stay clear of every wall (passive
    /// safety, Fraichard and Asama 2004): braking after its first input keeps clear, or the
    /// plan itself does and, unless it is converged (`solved`), so does braking from its last
    /// state. An unsolved plan that is clear over its horizon may end heading into a wall too
    /// fast to turn or stop; the next step's shifted plan then goes into it.
    pub fn passes(&self, solved: bool) -> bool {
        let tol = WALL_CHECK_PENETRATION_M;
        self.brake <= tol || self.own <= tol && (solved || self.tail <= tol)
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
/// ([`WallCheck::passes`]) while the shifted previous plan or braking (one of the
/// [`brake_steers`]) does: then the first of those that does (status
/// [`SolveStatus::Fallback`]). When none does, `applied` if it keeps clear over its horizon,
/// else whichever of `applied` and those candidates goes least far into a wall. A
/// converged plan that keeps clear of every wall is never replaced; a scene without walls is
/// never touched.
fn wall_safe(
    s: &MpcSettings,
    prob: &Problem,
    warm: Option<&PreviousPlan>,
    applied: Applied,
) -> Applied {
    let solved = applied.status == SolveStatus::Solved;
    // the common case first: no walls, or a converged plan clear of them (then the check's
    // braking roll-outs are not needed: such a plan passes)
    if prob.num_walls() == 0
        || solved && wall_violation(s, prob, &applied.xs) <= WALL_CHECK_PENETRATION_M
    {
        return applied;
    }
    let check = WallCheck::of(s, prob, &applied.xs, &applied.us);
    if check.passes(solved) {
        return applied;
    }
    let x0 = prob.x0;
    let finite = |p: &PreviousPlan| p.0.iter().all(|x| x.iter().all(|v| v.is_finite()));
    let brakes = brake_steers(s).map(|st| Some(brake_rollout(s, &x0, None, st)));
    let shifted = [shifted_previous(s, warm, &x0).filter(finite)];
    let mut best: Option<(f64, PreviousPlan)> = None;
    for p in shifted.into_iter().chain(brakes).flatten() {
        let c = WallCheck::of(s, prob, &p.0, &p.1);
        if c.passes(false) {
            return Applied::of_plan(SolveStatus::Fallback, p);
        }
        if c.least() < best.as_ref().map_or(check.least(), |b| b.0) {
            best = Some((c.least(), p));
        }
    }
    match best {
        Some((_, p)) if check.own > WALL_CHECK_PENETRATION_M => {
            Applied::of_plan(SolveStatus::Fallback, p)
        }
        _ => applied,
    }
}
