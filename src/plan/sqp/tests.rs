//! Known-answer tests of the SQP's parts: the KKT stopping test on a one-step toy NLP, the
//! line search and the Newton acceptance on a free-space control step, and the Hessian's
//! convexification.

use nalgebra::{Matrix2, SMatrix, Vector2};

use super::super::PlanRequest;
use super::super::State;
use super::super::qp::{Layout, Pattern};
use super::super::settings::MpcSettings;
use super::assemble::Rows;
use super::hessian::{psd_projection2, psd_projection7};
use super::iterate::Iterate;
use super::step::StepState;
use super::{Memory, kkt, merit};
use crate::predict::Forecast;

/// A one-step layout: N = 1, one pedestrian slot, no walls.
fn one_step() -> Layout {
    Layout {
        n: 1,
        k: 1,
        h: 0,
        cbf: false,
    }
}

/// Slack penalty of the toy NLP (the planner's default).
const PENALTY: f64 = 1e4;

/// The toy NLP `min 0.5 (F - 1)^2 + PENALTY s` over the one-step layout, with the dynamics
/// rows fixing `x_1 = 0`, the collision row `F - s <= 0.5`, the slack sign `-s <= 0`, and
/// every other inequality row empty (`0 <= 1`). Its solution: `F = 0.5`, `s = 0`, collision
/// multiplier 0.5, slack-sign multiplier `PENALTY - 0.5`. Returns `(P, q, rows)`.
fn toy_nlp(l: &Layout) -> (Pattern, Vec<f64>, Rows) {
    let (nv, nr) = (l.num_vars(), l.num_rows());
    let mut trip = Vec::new();
    let mut b = vec![1.0; nr];
    for (i, bi) in b.iter_mut().enumerate().take(7) {
        trip.push((i, l.x(1, i), 1.0));
        *bi = 0.0;
    }
    let c = l.coll_row(1, 0);
    trip.push((c, l.u(0, 0), 1.0));
    trip.push((c, l.s(1), -1.0));
    b[c] = 0.5;
    let r = l.slack_row(1);
    trip.push((r, l.s(1), -1.0));
    b[r] = 0.0;
    let a = Pattern::from_triplets(nr, nv, &trip);
    let p = Pattern::from_triplets(nv, nv, &[(l.u(0, 0), l.u(0, 0), 1.0)]);
    let mut q = vec![0.0; nv];
    q[l.u(0, 0)] = -1.0;
    q[l.s(1)] = PENALTY;
    (p, q, Rows { trip, b, a })
}

/// `z` with `F` and `s` set (everything else 0), and the multipliers `(collision, slack sign)`.
fn toy_point(l: &Layout, f: f64, s: f64, yc: f64, ys: f64) -> (Vec<f64>, Vec<f64>) {
    let mut z = vec![0.0; l.num_vars()];
    z[l.u(0, 0)] = f;
    z[l.s(1)] = s;
    let mut y = vec![0.0; l.num_rows()];
    y[l.coll_row(1, 0)] = yc;
    y[l.slack_row(1)] = ys;
    (z, y)
}

#[test]
fn psd_projection_keeps_a_positive_floor() {
    let m2 = Matrix2::new(-1.0, 0.0, 0.0, 2.0);
    let p2 = psd_projection2(&m2);
    let e2 = p2.symmetric_eigen().eigenvalues;
    assert!(e2.min() > 0.0, "{e2}");
    assert!(e2.min() < 1e-6, "{e2}");
    let mut m7 = SMatrix::<f64, 7, 7>::identity();
    m7[(3, 3)] = -5.0;
    m7[(5, 5)] = 0.0;
    let e7 = psd_projection7(&m7).symmetric_eigen().eigenvalues;
    assert!(e7.min() > 0.0, "{e7}");
    // positive eigenvalues are kept
    assert!((e7.max() - 1.0).abs() < 1e-12, "{e7}");
}

#[test]
fn kkt_accepts_the_toy_solution() {
    let l = one_step();
    let (p, q, rows) = toy_nlp(&l);
    let (z, y) = toy_point(&l, 0.5, 0.0, 0.5, PENALTY - 0.5);
    let r = kkt::residual(&l, &p, &q, &rows, &z, &y, 1.0);
    assert!(kkt::accepts(&MpcSettings::default(), &r), "{r:?}");
}

/// `F = 0.45` is 5 cm inside the collision row with multiplier 0.55 (stationary in `F`), so
/// the point is not optimal (the cost falls towards `F = 0.5`): complementarity is 0.0275.
/// Divided by the largest multiplier, the slack sign's 1e4, it was 2.7e-6 and passed.
#[test]
fn kkt_complementarity_is_not_scaled_by_the_slack_sign_multiplier() {
    let l = one_step();
    let (p, q, rows) = toy_nlp(&l);
    let (z, y) = toy_point(&l, 0.45, 0.0, 0.55, PENALTY - 0.55);
    let r = kkt::residual(&l, &p, &q, &rows, &z, &y, 1.0);
    assert!(r.complementarity > 1e-2, "{r:?}");
    assert!(!kkt::accepts(&MpcSettings::default(), &r), "{r:?}");
}

/// `F = 1`, `s = 0.5`, all multipliers 0: stationary in `F`, feasible, complementary, but the
/// slack's gradient is the penalty 1e4 (the optimum has `s = 0`). The test skipped the slack
/// columns and passed.
#[test]
fn kkt_stationarity_covers_the_slack_variables() {
    let l = one_step();
    let (p, q, rows) = toy_nlp(&l);
    let (z, y) = toy_point(&l, 1.0, 0.5, 0.0, 0.0);
    let r = kkt::residual(&l, &p, &q, &rows, &z, &y, 1.0);
    assert!(r.stationarity > 1.0, "{r:?}");
    assert!(!kkt::accepts(&MpcSettings::default(), &r), "{r:?}");
}

/// A robot at rest at the origin, goal (5, 0), one still pedestrian 50 m away.
fn free_step(s: &MpcSettings) -> StepState {
    let n = s.horizon_steps;
    let f = Forecast::new(
        s.dt_s,
        n,
        vec![0],
        vec![Vector2::new(50.0, 50.0); n],
        vec![Matrix2::zeros(); n],
    );
    let req = PlanRequest {
        x0: State::zeros(),
        goal: Vector2::new(5.0, 0.0),
        forecast: &f,
        pedestrian_radius_m: &[0.3],
        half_planes: &[],
        wall_segments: &[],
    };
    StepState::new(s, &req, &Memory::new(), None, &mut None, None)
}

/// A QP step along which the merit only rises (the first slack up by 1 m, priced at the
/// penalty): the line search must reject it and the iterate must stay where it is.
#[test]
fn a_rejected_line_search_takes_no_step() {
    let s = MpcSettings::default();
    let mut st = free_step(&s);
    let before = st.it.clone();
    let mut zq = st.z.clone();
    zq[st.layout.s(1)] += 1.0;
    let search = {
        let m = st.merit(&s);
        merit::line_search(&m, &st.it, &st.z, &zq, &st.rows, &st.merit_weights, None)
    };
    assert!(search.accepted.is_none());
    let y = vec![0.0; st.layout.num_rows()];
    st.accept(search, y);
    assert_eq!(st.it, before);
}

/// The terminal `px` moved towards the goal by `t`: the merit (weights 1) changes by
/// `-199 t + 20 t^2` (terminal cost `20 (px - 5)^2`, a dynamics defect of `t`), its
/// directional derivative is `-200 t`. Just below `t = 9.95` the merit falls by about 2e-4,
/// far less than the Armijo test's `1e-4 * 200 t` = 0.2: a Newton candidate there must be
/// rejected.
#[test]
fn a_newton_step_needs_sufficient_decrease() {
    let s = MpcSettings::default();
    let st = free_step(&s);
    let l = st.layout;
    let m = st.merit(&s);
    let w = &st.merit_weights;
    let base = m.base(&st.z, &st.it, w);
    let accepts = |t: f64| {
        let mut zn = st.z.clone();
        zn[l.x(l.n, 0)] += t;
        let trial = Iterate::from_z(&l, &zn, &st.prob.x0);
        let mut pz = vec![0.0; zn.len()];
        (
            m.value(&zn, &trial, w, &mut pz) - base.value,
            m.accepts_newton(&base, &st.z, &zn, &trial, w),
        )
    };
    let (dm, ok) = accepts(9.95 - 1e-6);
    assert!(dm < 0.0 && dm > -1e-3, "merit change {dm}");
    assert!(
        !ok,
        "a merit decrease of {dm} along a slope of -1990 was accepted"
    );
    // a good Newton step is still accepted
    let (dm, ok) = accepts(4.0);
    assert!(dm < -400.0 && ok, "merit change {dm}");
}

/// The full step is uphill (rejected), so the second-order correction is tried; it returns a
/// better point (the terminal `px` 1 m towards the goal: merit -179) with 5 cm of slack that
/// no row needs (+500 at the penalty 1e4). Tightened like every QP solution, it is accepted
/// with zero slack.
#[test]
fn a_second_order_correction_has_its_slack_tightened() {
    let s = MpcSettings::default();
    let st = free_step(&s);
    let l = st.layout;
    let mut zq = st.z.clone();
    zq[l.s(1)] += 1.0;
    let mut zs = st.z.clone();
    zs[l.x(l.n, 0)] += 1.0;
    zs[l.s(1)] = 0.05;
    let ys = vec![0.0; l.num_rows()];
    let mut soc = |_: &[f64]| Some((zs.clone(), ys.clone()));
    let search = {
        let m = st.merit(&s);
        merit::line_search(
            &m,
            &st.it,
            &st.z,
            &zq,
            &st.rows,
            &st.merit_weights,
            Some(&mut soc),
        )
    };
    let it = search
        .accepted
        .expect("the tightened correction lowers the merit");
    assert_eq!(it.slack[0], 0.0);
    assert!((it.xs[l.n][0] - st.it.xs[l.n][0] - 1.0).abs() < 1e-12);
}

/// The toy point of `kkt_complementarity_is_not_scaled_by_the_slack_sign_multiplier` fails on
/// complementarity only (the step then solves its next QPs to `qp_tol_strict`); the one of
/// `kkt_stationarity_covers_the_slack_variables` fails on stationarity.
#[test]
fn only_complementarity_failing_is_told_apart() {
    let l = one_step();
    let (p, q, rows) = toy_nlp(&l);
    let s = MpcSettings::default();
    let (z, y) = toy_point(&l, 0.45, 0.0, 0.55, PENALTY - 0.55);
    let r = kkt::residual(&l, &p, &q, &rows, &z, &y, 1.0);
    assert!(kkt::only_complementarity_fails(&s, &r), "{r:?}");
    let (z, y) = toy_point(&l, 1.0, 0.5, 0.0, 0.0);
    let r = kkt::residual(&l, &p, &q, &rows, &z, &y, 1.0);
    assert!(!kkt::only_complementarity_fails(&s, &r), "{r:?}");
}

/// A corridor (centre `|y| <= 1.2`) with one pedestrian standing 3 m ahead of the robot (at
/// 0.8 m/s, heading +x), 0.3 m to its left, its covariance growing 0.01 m^2 per step: the
/// problem of one control step. (Standing: the CBF row `h_k >= (1 - gamma) h_{k-1}` cannot
/// be met by a robot that cannot back away from a pedestrian walking at it at `v` once
/// `h < v dt / gamma`, 1.47 m at 1.1 m/s.)
fn oncoming(s: &MpcSettings) -> super::super::problem::Problem {
    let n = s.horizon_steps;
    let mean = (1..=n).map(|_| Vector2::new(3.0, 0.3)).collect();
    let cov = (1..=n)
        .map(|k| Matrix2::identity() * (0.01 * k as f64))
        .collect();
    let f = Forecast::new(s.dt_s, n, vec![0], mean, cov);
    let walls = [
        super::super::HalfPlane {
            normal: Vector2::new(0.0, 1.0),
            offset: 1.2,
        },
        super::super::HalfPlane {
            normal: Vector2::new(0.0, -1.0),
            offset: 1.2,
        },
    ];
    let req = PlanRequest {
        x0: State::from([0.0, 0.0, 0.0, 0.8, 0.0, 0.0, 0.0]),
        goal: Vector2::new(10.0, 0.0),
        forecast: &f,
        pedestrian_radius_m: &[0.3],
        half_planes: &walls,
        wall_segments: &[],
    };
    super::super::problem::Problem::new(&req, super::super::Input::zeros(), s)
}

/// The largest violation of `prob`'s rows by `it`'s states, with the problem's own rows
/// ([`super::super::problem::Problem::collision_row`], `wall_row`) and bounds.
fn worst_row(s: &MpcSettings, prob: &super::super::problem::Problem, it: &Iterate) -> f64 {
    let mut worst = f64::NEG_INFINITY;
    for k in 1..=prob.n {
        let (x, xm) = (&it.xs[k], &it.xs[k - 1]);
        let (p, pm) = (Vector2::new(x[0], x[1]), Vector2::new(xm[0], xm[1]));
        for t in &prob.tracks {
            worst = worst.max(-prob.collision_row(s, t, k, &p, &pm).value);
        }
        for h in 0..prob.num_walls() {
            let w = prob.wall_row(s, h, k, &p, &pm);
            worst = worst.max(w.value(&p, &pm));
        }
        worst = worst
            .max(x[3] - prob.vx_hi[k - 1])
            .max(prob.vx_lo[k - 1] - x[3])
            .max(x[6] - prob.delta_hi[k - 1])
            .max(prob.delta_lo[k - 1] - x[6]);
    }
    worst
}

#[test]
fn the_sampled_search_finds_a_plan_that_meets_every_row_and_repeats_itself() {
    for constraint in [
        crate::scenario::ConstraintSpec::Cbf { gamma: 0.3 },
        crate::scenario::ConstraintSpec::Hard {
            sigma_multiple: 1.0,
        },
        crate::scenario::ConstraintSpec::Chance { delta: 0.05 },
    ] {
        let s = MpcSettings {
            constraint: constraint.clone(),
            ..MpcSettings::default()
        };
        let prob = oncoming(&s);
        // straight ahead at full force: the seed itself runs into the pedestrian
        let seed = vec![super::super::Input::new(s.bicycle.max_force_n, 0.0); prob.n];
        let straight = super::super::dynamics::rollout(&prob.x0, &seed, prob.dt_s, &s.bicycle);
        let straight = Iterate::without_slack(straight, seed.clone());
        assert!(worst_row(&s, &prob, &straight) > 0.1, "{constraint:?}");
        let budget = super::sampled::SampledSearch {
            samples: 400,
            rounds: 20,
        };
        let (v, it) = super::sampled::search(&s, &prob, &seed, budget);
        assert_eq!(v, 0.0, "{constraint:?}");
        // the rollout meets the problem's own rows (the search's chance rows are conservative)
        assert!(worst_row(&s, &prob, &it) <= 1e-12, "{constraint:?}");
        let again = super::sampled::search(&s, &prob, &seed, budget);
        assert_eq!(again.1, it, "seeded: the same problem gives the same guess");
    }
}

#[test]
fn the_sampled_search_reports_what_it_could_not_meet() {
    // at 1.5 m/s, 0.9 m behind a standing pedestrian's hard disc (0.6 m): no plan exists
    let s = MpcSettings {
        constraint: crate::scenario::ConstraintSpec::Hard {
            sigma_multiple: 1.0,
        },
        ..MpcSettings::default()
    };
    let n = s.horizon_steps;
    let f = Forecast::new(
        s.dt_s,
        n,
        vec![0],
        vec![Vector2::new(0.9, 0.0); n],
        vec![Matrix2::zeros(); n],
    );
    let req = PlanRequest {
        x0: State::from([0.0, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0]),
        goal: Vector2::new(10.0, 0.0),
        forecast: &f,
        pedestrian_radius_m: &[0.3],
        half_planes: &[],
        wall_segments: &[],
    };
    let prob = super::super::problem::Problem::new(&req, super::super::Input::zeros(), &s);
    let budget = super::sampled::SampledSearch {
        samples: 200,
        rounds: 10,
    };
    let (v, it) = super::sampled::search(&s, &prob, &[], budget);
    assert!(v > 0.0);
    assert!(
        (worst_row(&s, &prob, &it) - v).abs() < 1e-9,
        "the same measure for hard rows"
    );
}

/// A robot at `(x, 0)` driving at 1 m/s straight at a wall segment on `x = 3`, no
/// pedestrian: the problem of one control step.
fn towards_a_wall(s: &MpcSettings, x: f64) -> super::super::problem::Problem {
    let f = Forecast::new(s.dt_s, s.horizon_steps, vec![], vec![], vec![]);
    let wall = [crate::sim::geometry::Segment {
        a: Vector2::new(3.0, -6.0),
        b: Vector2::new(3.0, 6.0),
    }];
    let req = PlanRequest {
        x0: State::from([x, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),
        goal: Vector2::new(10.0, 0.0),
        forecast: &f,
        pedestrian_radius_m: &[],
        half_planes: &[],
        wall_segments: &wall,
    };
    super::super::problem::Problem::new(&req, super::super::Input::zeros(), s)
}

/// Full throttle, steering straight, over the horizon from the problem's state.
fn full_throttle(s: &MpcSettings, prob: &super::super::problem::Problem) -> Iterate {
    let us = vec![super::super::Input::new(s.bicycle.max_force_n, 0.0); s.horizon_steps];
    let xs = super::super::dynamics::rollout(&prob.x0, &us, s.dt_s, &s.bicycle);
    Iterate::without_slack(xs, us)
}

#[test]
fn an_unsolved_plan_that_leaves_no_way_to_stop_clear_of_a_wall_is_replaced_by_braking() {
    let s = MpcSettings::default();
    // from 1.7 m: one step at full throttle (1.32 m/s) and braking at 0.8 m/s^2 ends 0.25 m
    // into the wall; braking now stops the disc 0.075 m short of it
    let prob = towards_a_wall(&s, 1.7);
    let it = full_throttle(&s, &prob);
    assert!(super::fallback::wall_violation(&s, &prob, &it.xs) > 0.3);
    let a = super::fallback::decide(&s, &prob, None, it, false, false);
    assert_eq!(a.status, super::super::SolveStatus::Fallback);
    assert!(a.us[0][0] < 0.0, "it brakes: {:?}", a.us[0]);
    let v = super::fallback::wall_violation(&s, &prob, &a.xs);
    assert!(v <= s.violation_tol_m, "the applied plan keeps clear: {v}");
}

#[test]
fn an_unsolved_plan_the_robot_can_still_stop_clear_after_is_kept() {
    let s = MpcSettings::default();
    // from 0.5 m: the plan itself hits the wall, but after its first step braking stops the
    // disc 0.65 m short of it, and the next step plans again
    let prob = towards_a_wall(&s, 0.5);
    let it = full_throttle(&s, &prob);
    assert!(super::fallback::wall_violation(&s, &prob, &it.xs) > 0.3);
    let a = super::fallback::decide(&s, &prob, None, it, false, false);
    assert_eq!(a.status, super::super::SolveStatus::IterationLimit);
    assert_eq!(a.us[0][0], s.bicycle.max_force_n);
}

/// The positions of a plan's states.
fn positions(xs: &[State]) -> Vec<Vector2<f64>> {
    xs.iter().map(|x| Vector2::new(x[0], x[1])).collect()
}

#[test]
fn a_warm_start_through_a_thin_wall_is_replaced_by_one_that_stays_on_its_side() {
    let s = MpcSettings::default();
    let prob = towards_a_wall(&s, 1.7);
    // its own inputs cross the wall too: braking
    let mut it = full_throttle(&s, &prob);
    assert!(prob.path_crosses_a_segment(&positions(&it.xs)));
    super::warm::uncross(&s, &prob, &mut it);
    assert!(!prob.path_crosses_a_segment(&positions(&it.xs)));
    assert!(it.us[0][0] < 0.0, "braking: {:?}", it.us[0]);
    // states past the wall (a defect) whose inputs brake: the roll-out of its inputs
    let brake = -s.bicycle.max_force_n;
    let us = vec![super::super::Input::new(brake, 0.0); s.horizon_steps];
    let mut xs = super::super::dynamics::rollout(&prob.x0, &us, s.dt_s, &s.bicycle);
    xs[3][0] = 3.5;
    let mut it = Iterate::without_slack(xs, us.clone());
    assert!(prob.path_crosses_a_segment(&positions(&it.xs)));
    super::warm::uncross(&s, &prob, &mut it);
    let rolled = super::super::dynamics::rollout(&prob.x0, &us, s.dt_s, &s.bicycle);
    assert_eq!(it.xs, rolled);
    // a warm start on its side is kept as it is
    let before = Iterate::without_slack(rolled.clone(), us);
    let mut it = before.clone();
    super::warm::uncross(&s, &prob, &mut it);
    assert_eq!(it.xs, before.xs);
    assert_eq!(it.us, before.us);
}

#[test]
fn the_wall_check_measures_the_plan_braking_after_its_first_input_and_braking_at_its_end() {
    let s = MpcSettings::default();
    // coasting at full speed at the wall on x = 3, from 7.5 m (contact) away: the plan ends
    // 0.3 m short of contact at 1.5 m/s, 1.4 m from a standstill
    let mut prob = towards_a_wall(&s, 0.0);
    prob.x0 = State::from([3.0 - 0.3 - 7.5, 0.0, 0.0, 1.5, 0.0, 0.0, 0.0]);
    let us = vec![super::super::Input::zeros(); s.horizon_steps];
    let xs = super::super::dynamics::rollout(&prob.x0, &us, s.dt_s, &s.bicycle);
    let c = super::fallback::WallCheck::of(&s, &prob, &xs, &us);
    assert!(c.own <= s.violation_tol_m, "{c:?}");
    assert!(
        c.brake <= s.violation_tol_m,
        "braking now stops far short: {c:?}"
    );
    assert!(
        c.tail > 0.3,
        "braking from the plan's end cannot stop nor turn: {c:?}"
    );
    // which certificate a plan needs: a converged plan its own roll-out, an unsolved one
    // also braking from its end, unless braking after its first input keeps clear
    let w = |own: f64, brake: f64, tail: f64| super::fallback::WallCheck { own, brake, tail };
    assert!(w(0.0, 0.0, 1.0).passes(false));
    assert!(w(1.0, 0.0, 1.0).passes(false));
    assert!(w(0.0, 1.0, 0.0).passes(false));
    assert!(!w(0.0, 1.0, 1.0).passes(false));
    assert!(w(0.0, 1.0, 1.0).passes(true));
    assert!(!w(1.0, 1.0, 0.0).passes(true));
}

/// After one QP of a free-space step every slack sign is active (multiplier about the
/// penalty, 1e4), so the active-set Newton step's working set holds them. Its candidates put
/// each of those slacks exactly on 0. Without that the factorisation's regularisation (1e-8)
/// leaves it off: here by -5e-20, in corridor steps by up to +7e-10 m, a complementarity
/// product of 7e-6 at 1e4 (7e-4 at the wall penalty 1e6), above `kkt_complementarity_tol`,
/// which left Newton points with stationarity 1e-9 unconverged after two failed line
/// searches.
#[test]
fn a_newton_step_puts_its_working_slacks_exactly_on_their_bound() {
    let s = MpcSettings {
        max_sqp_iterations: 1,
        active_set_newton: false,
        ..MpcSettings::default()
    };
    let mut st = free_step(&s);
    st.solve(&s, &mut None);
    let y = st.y.clone().expect("the QP's multipliers");
    let l = st.layout;
    assert!(
        (1..=l.n).all(|k| y[l.slack_row(k)] > 1e3),
        "slack signs active"
    );
    let raw = super::hessian::hessian_blocks(&s, &l, &st.prob, &st.it, &st.slots, &st.curvature);
    let cands = super::newton::candidates(&super::newton::NewtonInput {
        s: &s,
        l: &l,
        prob: &st.prob,
        it: &st.it,
        slots: &st.slots,
        cost_p: &st.cost_p,
        q: &st.q,
        rows: &st.rows,
        z: &st.z,
        y: &y,
        raw: &raw,
    });
    assert!(!cands.is_empty(), "the working set settles");
    for (zn, yn) in &cands {
        for k in 1..=l.n {
            assert_eq!(zn[l.s(k)], 0.0, "slack {k}");
        }
        let r = kkt::residual(&l, &st.cost_p, &st.q, &st.rows, zn, yn, 1.0);
        assert!(r.complementarity <= 1e-12, "{r:?}");
    }
}

/// RTI's parametric feedback on the toy NLP's QP (with the steering rate given a unit cost so
/// that the QP is strictly convex): prepared at its solution (`F = 0.5` on the collision row),
/// a new right-hand side that keeps the row active moves `F` with it exactly (`b = 0.6`: `F =
/// 0.6`, multiplier 0.4), and one that makes the row inactive (`b = 1.5`: the unconstrained
/// `F = 1`) is refused (the kept active set would give the row a negative multiplier), so the
/// QP is solved in full instead.
#[test]
fn the_parametric_rti_feedback_is_the_qp_solution_while_its_active_set_holds() {
    let l = one_step();
    let (_, q, mut rows) = toy_nlp(&l);
    let p_trip = vec![(l.u(0, 0), l.u(0, 0), 1.0), (l.u(0, 1), l.u(0, 1), 1.0)];
    let (z, y) = toy_point(&l, 0.5, 0.0, 0.5, PENALTY - 0.5);
    let mut p = super::rti::Parametric::prepare(&l, &p_trip, &q, &rows, (&z, &y), 1e-5)
        .expect("the toy's active set factorises");
    let c = l.coll_row(1, 0);
    rows.b[c] = 0.6;
    let (zf, yf) = p.feedback(&l, &q, &rows).expect("the active set holds");
    assert!((zf[l.u(0, 0)] - 0.6).abs() < 1e-9, "F = {}", zf[l.u(0, 0)]);
    assert!(zf[l.s(1)].abs() < 1e-9);
    assert!((yf[c] - 0.4).abs() < 1e-9, "collision multiplier {}", yf[c]);
    assert!((yf[l.slack_row(1)] - (PENALTY - 0.4)).abs() < 1e-6);
    rows.b[c] = 1.5;
    assert!(p.feedback(&l, &q, &rows).is_none());
}
