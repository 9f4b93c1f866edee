//! Classification of unsolved steps: a first-step infeasibility proof against known answers
//! (scenes where every input provably violates a first-step row, and scenes with a feasible
//! first input next to them), and its soundness on a grid of inputs.
use crowdspec::plan::classify::{first_step_infeasible, horizon_infeasible};
use crowdspec::plan::dynamics::rk4_step;
use crowdspec::plan::problem::Problem;
use crowdspec::plan::{
    HalfPlane, Input, Mpc, MpcSettings, Phase1Check, PlanRequest, Planner, SolveStatus, State,
    Unsolved,
};
use crowdspec::predict::Forecast;
use crowdspec::scenario::ConstraintSpec;
use nalgebra::{Matrix2, Vector2};

/// One pedestrian at `p` (at t = 0) walking at `v`, no covariance, on the planner's grid.
fn forecast(s: &MpcSettings, p: [f64; 2], v: [f64; 2]) -> Forecast {
    let n = s.horizon_steps;
    let mean = (1..=n)
        .map(|k| {
            let t = k as f64 * s.dt_s;
            Vector2::new(p[0] + v[0] * t, p[1] + v[1] * t)
        })
        .collect();
    Forecast::new(s.dt_s, n, vec![0], mean, vec![Matrix2::zeros(); n])
}

/// Robot at the origin heading along +x at `vx`.
fn robot(vx: f64) -> State {
    State::from([0.0, 0.0, 0.0, vx, 0.0, 0.0, 0.0])
}

/// The request of these tests: goal (10, 0), one pedestrian of radius 0.15 m, `walls`.
fn request<'a>(x0: State, f: &'a Forecast, walls: &'a [HalfPlane]) -> PlanRequest<'a> {
    PlanRequest {
        x0,
        goal: Vector2::new(10.0, 0.0),
        forecast: f,
        pedestrian_radius_m: &[0.15],
        half_planes: walls,
        wall_segments: &[],
    }
}

fn problem(s: &MpcSettings, x0: State, f: &Forecast, walls: &[HalfPlane]) -> Problem {
    Problem::new(&request(x0, f, walls), Input::zeros(), s)
}

/// Whether input `u` meets every first-step row within `violation_tol_m`.
fn meets(s: &MpcSettings, prob: &Problem, u: &Input) -> bool {
    let x1 = rk4_step(&prob.x0, u, prob.dt_s, &s.bicycle);
    let (p1, p0) = (
        Vector2::new(x1[0], x1[1]),
        Vector2::new(prob.x0[0], prob.x0[1]),
    );
    let ped = prob
        .tracks
        .iter()
        .all(|t| prob.collision_row(s, t, 1, &p1, &p0).value >= -s.violation_tol_m);
    let wall = (0..prob.num_walls()).all(|h| {
        let w = prob.wall_row(s, h, 1, &p1, &p0);
        w.value(&p1, &p0) - s.wall_margin_m <= s.violation_tol_m
    });
    ped && wall
}

/// The inputs of a 41 x 41 grid over the input box that meet every first-step row.
fn feasible_grid_inputs(s: &MpcSettings, prob: &Problem) -> usize {
    let b = &s.bicycle;
    let mut ok = 0;
    for i in 0..=40 {
        for j in 0..=40 {
            let f = -b.max_force_n + 2.0 * b.max_force_n * i as f64 / 40.0;
            let d = -b.max_steer_rate_rad_s + 2.0 * b.max_steer_rate_rad_s * j as f64 / 40.0;
            ok += usize::from(meets(s, prob, &Input::new(f, d)));
        }
    }
    ok
}

/// Where full braking, steering held, puts the robot after one step.
fn braked_x(s: &MpcSettings, vx: f64) -> f64 {
    rk4_step(
        &robot(vx),
        &Input::new(-s.bicycle.max_force_n, 0.0),
        s.dt_s,
        &s.bicycle,
    )[0]
}

#[test]
fn cbf_head_on_closing_too_fast_is_proved_infeasible() {
    let s = MpcSettings::default();
    // h_0 = 0.55 m; at step 1 the pedestrian is at x = 0.4, the robot at x >= 0.5
    let f = forecast(&s, [1.0, 0.0], [-1.5, 0.0]);
    let prob = problem(&s, robot(1.5), &f, &[]);
    assert!(first_step_infeasible(&s, &prob));
    assert_eq!(feasible_grid_inputs(&s, &prob), 0);
    // the same pedestrian 8 m away: nothing to prove
    let far = forecast(&s, [8.0, 0.0], [-1.5, 0.0]);
    let prob = problem(&s, robot(1.5), &far, &[]);
    assert!(!first_step_infeasible(&s, &prob));
}

#[test]
fn hard_constraint_threshold_is_bracketed_by_full_braking() {
    let s = MpcSettings {
        constraint: ConstraintSpec::Hard {
            sigma_multiple: 0.0,
        },
        ..MpcSettings::default()
    };
    let xb = braked_x(&s, 1.5);
    let radii = s.robot_radius_m + 0.15;
    // a standing pedestrian just beyond what full braking keeps clear of: feasible
    let f = forecast(&s, [xb + radii + 0.01, 0.0], [0.0, 0.0]);
    let prob = problem(&s, robot(1.5), &f, &[]);
    assert!(!first_step_infeasible(&s, &prob));
    assert!(meets(&s, &prob, &Input::new(-s.bicycle.max_force_n, 0.0)));
    // 0.2 m closer: braking leaves a 0.2 m deficit that steering within one step cannot close
    let f = forecast(&s, [xb + radii - 0.2, 0.0], [0.0, 0.0]);
    let prob = problem(&s, robot(1.5), &f, &[]);
    assert!(first_step_infeasible(&s, &prob));
    assert_eq!(feasible_grid_inputs(&s, &prob), 0);
}

#[test]
fn a_wall_ahead_too_close_to_stop_is_proved_infeasible() {
    let s = MpcSettings::default();
    let far = forecast(&s, [50.0, 50.0], [0.0, 0.0]);
    // wall x <= 0.3 on the centre (radius included): at 1.5 m/s the robot covers >= 0.5 m
    let wall = [HalfPlane {
        normal: Vector2::new(1.0, 0.0),
        offset: 0.3,
    }];
    let prob = problem(&s, robot(1.5), &far, &wall);
    assert!(first_step_infeasible(&s, &prob));
    assert_eq!(feasible_grid_inputs(&s, &prob), 0);
    let prob = problem(&s, robot(0.2), &far, &wall);
    assert!(!first_step_infeasible(&s, &prob));
    assert!(feasible_grid_inputs(&s, &prob) > 0);
}

#[test]
fn planner_marks_the_infeasible_step_and_leaves_solved_steps_unmarked() {
    let s = MpcSettings::default();
    let f = forecast(&s, [1.0, 0.0], [-1.5, 0.0]);
    let req = request(robot(1.5), &f, &[]);
    let mut mpc = Mpc::new(s.clone()).expect("valid settings");
    let out = mpc.step(&req);
    assert_ne!(out.status, SolveStatus::Solved);
    assert_eq!(out.unsolved, Some(Unsolved::Infeasible));
    let far = forecast(&s, [8.0, 3.0], [0.0, 0.0]);
    let req = PlanRequest {
        forecast: &far,
        x0: robot(0.5),
        ..req
    };
    let mut mpc = Mpc::new(s).expect("valid settings");
    let out = mpc.step(&req);
    assert_eq!(out.status, SolveStatus::Solved);
    assert_eq!(out.unsolved, None);
}

/// A small deterministic generator for the soundness checks (xorshift64*).
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
    /// An input in the box: a corner half the time (where extreme plans live), else uniform.
    fn input(&mut self, s: &MpcSettings) -> Input {
        let (f, d) = (s.bicycle.max_force_n, s.bicycle.max_steer_rate_rad_s);
        if self.unit() < 0.5 {
            let sign = |r: &mut Rng| if r.unit() < 0.5 { -1.0 } else { 1.0 };
            Input::new(sign(self) * f, sign(self) * d)
        } else {
            Input::new(self.range(-f, f), self.range(-d, d))
        }
    }
}

/// Whether a state of step `k` meets the step's speed and steering-angle bounds.
fn within_bounds(prob: &Problem, k: usize, x: &State) -> bool {
    (prob.vx_lo[k - 1]..=prob.vx_hi[k - 1]).contains(&x[3])
        && (prob.delta_lo[k - 1]..=prob.delta_hi[k - 1]).contains(&x[6])
}

/// A random plan: per step a random input, drawn again (up to 20 times, then the input that
/// holds speed and steering) while the next state breaks the step's bounds.
fn random_plan(s: &MpcSettings, prob: &Problem, rng: &mut Rng) -> Vec<Input> {
    let mut x = prob.x0;
    (1..=prob.n)
        .map(|k| {
            let u = (0..20)
                .map(|_| rng.input(s))
                .find(|u| within_bounds(prob, k, &rk4_step(&x, u, prob.dt_s, &s.bicycle)))
                .unwrap_or_else(Input::zeros);
            x = rk4_step(&x, &u, prob.dt_s, &s.bicycle);
            u
        })
        .collect()
}

/// Whether the input sequence `us` is a plan (every state within its step's bounds) meeting
/// every row of every horizon step within `violation_tol_m`.
fn sequence_meets(s: &MpcSettings, prob: &Problem, us: &[Input]) -> bool {
    let tol = s.violation_tol_m;
    let mut x = prob.x0;
    let mut prev = Vector2::new(x[0], x[1]);
    for (k, u) in (1..=prob.n).zip(us) {
        x = rk4_step(&x, u, prob.dt_s, &s.bicycle);
        if !within_bounds(prob, k, &x) {
            return false;
        }
        let p = Vector2::new(x[0], x[1]);
        if !prob
            .tracks
            .iter()
            .all(|t| prob.collision_row(s, t, k, &p, &prev).value >= -tol)
        {
            return false;
        }
        if !(0..prob.num_walls()).all(|h| {
            let w = prob.wall_row(s, h, k, &p, &prev);
            w.value(&p, &prev) - s.wall_margin_m <= tol
        }) {
            return false;
        }
        prev = p;
    }
    true
}

/// How many of `tries` random input sequences meet every row of the horizon.
fn feasible_sequences(s: &MpcSettings, prob: &Problem, rng: &mut Rng, tries: usize) -> usize {
    (0..tries)
        .filter(|_| {
            let us = random_plan(s, prob, rng);
            sequence_meets(s, prob, &us)
        })
        .count()
}

/// A pedestrian running at a standing robot: every first input is fine (the first step's
/// CBF row holds), but no plan keeps `h_k >= (1 - gamma)^k h_0` once the pedestrian arrives,
/// and the horizon proof says so; a slower one is not claimed.
#[test]
fn cbf_infeasible_later_in_the_horizon_is_proved() {
    let s = MpcSettings::default();
    let mut rng = Rng(7);
    let speeds = [0.5, 1.0, 1.5, 2.0, 2.5, 3.0];
    let head_on = |v: f64| problem(&s, robot(0.0), &forecast(&s, [3.0, 0.0], [-v, 0.0]), &[]);
    // speeds whose first step is fine but whose horizon is proved infeasible
    let proved: Vec<f64> = speeds
        .into_iter()
        .filter(|&v| !first_step_infeasible(&s, &head_on(v)) && horizon_infeasible(&s, &head_on(v)))
        .collect();
    assert!(
        !proved.is_empty(),
        "no speed proved only later in the horizon"
    );
    assert!(
        !horizon_infeasible(&s, &head_on(0.5)),
        "a slow walker is not claimed"
    );
    for v in proved {
        assert_eq!(
            feasible_sequences(&s, &head_on(v), &mut rng, 3000),
            0,
            "speed {v}"
        );
    }
    // nobody near: nothing proved, and standing still meets every row
    let far = forecast(&s, [30.0, 5.0], [0.0, 0.0]);
    let prob = problem(&s, robot(0.0), &far, &[]);
    assert!(!horizon_infeasible(&s, &prob));
    assert!(sequence_meets(&s, &prob, &vec![Input::zeros(); prob.n]));
}

/// Where [`random_scene`] draws a pedestrian's start `p` and velocity `v` (x and y ranges) and
/// the robot's speed.
struct SceneRanges {
    p: [(f64, f64); 2],
    v: [(f64, f64); 2],
    robot_vx: (f64, f64),
}

/// Scene `scene` of a random family: the constraint cycles hard / chance / CBF; one pedestrian
/// walking straight with an isotropic covariance growing linearly (up to 0.02 m^2 per step);
/// the robot at the origin heading along +x.
fn random_scene(rng: &mut Rng, scene: usize, r: &SceneRanges) -> (MpcSettings, Forecast, State) {
    let constraint = match scene % 3 {
        0 => ConstraintSpec::Hard {
            sigma_multiple: 1.0,
        },
        1 => ConstraintSpec::Chance { delta: 0.05 },
        _ => ConstraintSpec::Cbf { gamma: 0.3 },
    };
    let s = MpcSettings {
        constraint,
        ..MpcSettings::default()
    };
    let n = s.horizon_steps;
    let mut draw = |(lo, hi): (f64, f64)| rng.range(lo, hi);
    let (p, v) = ([draw(r.p[0]), draw(r.p[1])], [draw(r.v[0]), draw(r.v[1])]);
    let var = draw((0.0, 0.02));
    let mean = (1..=n)
        .map(|k| {
            let t = k as f64 * s.dt_s;
            Vector2::new(p[0] + v[0] * t, p[1] + v[1] * t)
        })
        .collect();
    let covs = (1..=n)
        .map(|k| Matrix2::identity() * var * k as f64)
        .collect();
    let f = Forecast::new(s.dt_s, n, vec![0], mean, covs);
    let x0 = robot(draw(r.robot_vx));
    (s, f, x0)
}

/// Soundness on random scenes of every constraint family: wherever the horizon proof claims
/// infeasibility, none of 400 random input sequences meets every row; and it claims it in
/// some scenes (the check is not vacuous).
#[test]
fn horizon_proof_is_sound_on_random_scenes() {
    let mut rng = Rng(0x5eed);
    let mut proved = 0;
    for scene in 0..240 {
        let ranges = SceneRanges {
            p: [(0.8, 6.0), (-2.0, 2.0)],
            v: [(-3.0, 1.0), (-1.0, 1.0)],
            robot_vx: (0.0, 2.0),
        };
        let (s, f, x0) = random_scene(&mut rng, scene, &ranges);
        let prob = problem(&s, x0, &f, &[]);
        if horizon_infeasible(&s, &prob) {
            proved += 1;
            assert_eq!(
                feasible_sequences(&s, &prob, &mut rng, 400),
                0,
                "scene {scene}: {:?} {f:?}",
                s.constraint
            );
        }
    }
    assert!(proved >= 5, "only {proved} scenes proved");
}

/// A standing pedestrian 2 m ahead of a robot driving at it, with a slack penalty so low
/// that violating the hard row is cheaper than going around: the SQP converges with slack,
/// but the problem is feasible (braking or swerving meets every row).
fn cheap_slack_scene(s: &MpcSettings) -> (Forecast, State) {
    (forecast(s, [2.0, 0.0], [0.0, 0.0]), robot(1.0))
}

#[test]
fn a_feasible_step_with_an_inexact_slack_penalty_is_not_called_infeasible() {
    let s = MpcSettings {
        constraint: ConstraintSpec::Hard {
            sigma_multiple: 1.0,
        },
        slack_penalty: 1e-2,
        ..MpcSettings::default()
    };
    let (f, x0) = cheap_slack_scene(&s);
    let req = request(x0, &f, &[]);
    let prob = problem(&s, x0, &f, &[]);
    let mut rng = Rng(11);
    assert!(
        feasible_sequences(&s, &prob, &mut rng, 3000) > 0,
        "the scene must be feasible for this test to mean anything"
    );
    let mut mpc = Mpc::new(s).expect("valid settings");
    let out = mpc.step(&req);
    assert_eq!(out.status, SolveStatus::SolvedWithSlack);
    let report = mpc.last_report().expect("a report");
    assert!(
        !report.locally_infeasible,
        "phase 1 must find the feasible plan"
    );
    assert_eq!(out.unsolved, Some(Unsolved::NotConverged));
}

#[test]
fn a_proved_infeasible_step_gets_the_phase_one_certificate_when_asked() {
    // a robot at full speed 0.9 m behind a standing pedestrian's hard disc (0.45 m): no plan
    // exists, so a phase-1 solve that converges must end with slack
    for (name, constraint) in [
        (
            "hard",
            ConstraintSpec::Hard {
                sigma_multiple: 1.0,
            },
        ),
        ("cbf", ConstraintSpec::Cbf { gamma: 0.3 }),
        ("chance", ConstraintSpec::Chance { delta: 0.05 }),
    ] {
        let s = MpcSettings {
            constraint,
            phase1_check: Phase1Check::Always,
            ..MpcSettings::default()
        };
        let f = forecast(&s, [0.9, 0.0], [0.0, 0.0]);
        let req = request(robot(1.5), &f, &[]);
        let mut mpc = Mpc::new(s).expect("valid settings");
        let out = mpc.step(&req);
        assert_eq!(
            out.unsolved,
            Some(Unsolved::Infeasible),
            "{name}: the proof comes first"
        );
        let report = mpc.last_report().expect("a report");
        assert!(
            report.locally_infeasible,
            "{name}: phase 1 converges with slack"
        );
        assert!(report.max_slack_m > s_tol(), "{name}");
    }
}

fn s_tol() -> f64 {
    MpcSettings::default().slack_tol_m
}

#[test]
fn the_phase_one_certificate_is_classified_only_when_no_proof_holds() {
    use crowdspec::plan::classify::classify;
    let s = MpcSettings::default();
    let far = forecast(&s, [8.0, 3.0], [0.0, 0.0]);
    let prob = problem(&s, robot(0.5), &far, &[]);
    let st = SolveStatus::SolvedWithSlack;
    assert_eq!(
        classify(&s, &prob, st, true),
        Some(Unsolved::LocallyInfeasible)
    );
    assert_eq!(classify(&s, &prob, st, false), Some(Unsolved::NotConverged));
    assert_eq!(classify(&s, &prob, SolveStatus::Solved, true), None);
    let f = forecast(&s, [1.0, 0.0], [-1.5, 0.0]);
    let proved = problem(&s, robot(1.5), &f, &[]);
    assert_eq!(classify(&s, &proved, st, false), Some(Unsolved::Infeasible));
}

/// On random scenes of every constraint family that the horizon proof shows infeasible (no
/// plan meets every row, so a phase-1 solve can only end with slack), the phase-1 solve must
/// also converge, or the certificate says nothing. With its KKT test absolute (the NLP's
/// divisors come from the cost, which phase 1 scales to almost nothing) it converged in 17
/// of 93 such scenes; relative to the slack penalty, in 78; with twice the QPs, in 91.
#[test]
fn the_phase_one_solve_converges_on_proved_infeasible_scenes() {
    let mut rng = Rng(0xfea5);
    let (mut proved, mut certified, mut skipped_qps) = (0, 0, 0);
    for scene in 0..300 {
        let ranges = SceneRanges {
            p: [(0.8, 3.5), (-1.0, 1.0)],
            v: [(-3.0, 0.0), (-0.5, 0.5)],
            robot_vx: (0.5, 2.0),
        };
        let (s, f, x0) = random_scene(&mut rng, scene, &ranges);
        if !horizon_infeasible(&s, &problem(&s, x0, &f, &[])) {
            continue;
        }
        proved += 1;
        let req = request(x0, &f, &[]);
        let always = MpcSettings {
            phase1_check: Phase1Check::Always,
            ..s.clone()
        };
        let mut mpc = Mpc::new(always).expect("valid settings");
        let out = mpc.step(&req);
        assert_eq!(out.unsolved, Some(Unsolved::Infeasible), "scene {scene}");
        certified += usize::from(mpc.last_report().expect("a report").locally_infeasible);
        // by default a proved step skips the certificate, and keeps its plan and class
        let mut skip = Mpc::new(s).expect("valid settings");
        let lean = skip.step(&req);
        assert_eq!(lean.unsolved, Some(Unsolved::Infeasible), "scene {scene}");
        assert_eq!(lean.input, out.input, "scene {scene}");
        let report = skip.last_report().expect("a report");
        assert!(!report.locally_infeasible, "scene {scene}");
        skipped_qps += out.sqp_iterations - lean.sqp_iterations;
    }
    assert!(proved >= 50, "only {proved} scenes proved");
    assert!(
        certified * 20 >= proved * 19,
        "{certified} of {proved} certified"
    );
    eprintln!("{certified} of {proved} certified; the default skipped {skipped_qps} QPs");
    assert!(skipped_qps as usize >= proved, "{skipped_qps} QPs skipped");
}

/// The same scene with a penalty of 10: too low to be exact (the solve ends with 0.25 m of
/// slack), but phase 1 finds a plan meeting every row, and the NLP solved again from it with
/// the penalty raised 100-fold (feasibility restoration) converges without slack. Before the
/// restoration the step ended `SolvedWithSlack`, as it still does without phase 1.
#[test]
fn a_feasible_step_with_an_inexact_slack_penalty_is_restored_to_a_plan_without_slack() {
    let s = MpcSettings {
        constraint: ConstraintSpec::Hard {
            sigma_multiple: 1.0,
        },
        slack_penalty: 10.0,
        ..MpcSettings::default()
    };
    let f = forecast(&s, [2.0, 0.0], [0.0, 0.0]);
    let req = request(robot(1.5), &f, &[]);
    let without = MpcSettings {
        phase1_check: Phase1Check::Off,
        ..s.clone()
    };
    let mut plain = Mpc::new(without).expect("valid settings");
    let first = plain.step(&req);
    assert_eq!(first.status, SolveStatus::SolvedWithSlack);
    assert!(plain.last_report().expect("a report").max_slack_m > 0.1);

    let mut mpc = Mpc::new(s.clone()).expect("valid settings");
    let out = mpc.step(&req);
    assert_eq!(out.status, SolveStatus::Solved);
    assert_eq!(out.unsolved, None);
    assert!(out.violations.is_empty(), "{:?}", out.violations);
    let report = mpc.last_report().expect("a report");
    assert!(report.max_slack_m <= s_tol());
    let raised = s.slack_penalty * crowdspec::plan::sqp::RESTORATION_PENALTY_FACTOR;
    assert_eq!(report.slack_penalty, raised);
    // the export states the problem the plan and its multipliers solve
    let inst = crowdspec::plan::export::OcpInstance::from_step(0, &s, &out, report);
    assert_eq!(inst.settings.slack_penalty, raised);
}
