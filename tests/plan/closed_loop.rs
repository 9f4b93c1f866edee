//! Closed-loop known answers: goal without pedestrians, a static pedestrian passed at the margin,
//! a head-on encounter under the CBF, zero slack whenever a feasible plan exists.
use crowdspec::plan::bench::{BenchPedestrian, BenchScene};
use crowdspec::plan::dynamics::rk4_step;
use crowdspec::plan::{
    Mpc, MpcSettings, PlanRequest, Planner, SolveReport, SolveStatus, State, StepOutcome,
};
use crowdspec::predict::Forecast;
use crowdspec::scenario::{ConstraintSpec, SolverMode};
use nalgebra::Vector2;

struct Trace {
    positions: Vec<Vector2<f64>>,
    /// `vx` after each step.
    speeds: Vec<f64>,
    statuses: Vec<SolveStatus>,
    /// SQP iterations (QPs) of each step.
    iterations: Vec<u32>,
    max_slack: f64,
    kkt_ok: bool,
}

fn run(settings: &MpcSettings, scene: &BenchScene, steps: usize) -> Trace {
    let start = Vector2::new(scene.robot_start[0], scene.robot_start[1]);
    let mut t = Trace {
        positions: vec![start],
        speeds: Vec::new(),
        statuses: Vec::new(),
        iterations: Vec::new(),
        max_slack: 0.0,
        kkt_ok: true,
    };
    let seen = |out: &StepOutcome, r: &SolveReport| {
        t.max_slack = t.max_slack.max(r.max_slack_m);
        if settings.mode == SolverMode::Sqp {
            t.kkt_ok &= r.kkt.stationarity <= settings.kkt_stationarity_tol
                && r.kkt.primal <= settings.kkt_primal_tol
                && r.kkt.complementarity <= settings.kkt_complementarity_tol;
        }
        t.statuses.push(out.status);
        t.iterations.push(out.sqp_iterations);
    };
    let mut states = Vec::new();
    scene_loop(settings, scene, steps, seen, |x| states.push(*x));
    for x in states {
        t.positions.push(Vector2::new(x[0], x[1]));
        t.speeds.push(x[3]);
    }
    t
}

/// The request of a wall-free bench scene at state `x0`.
fn open_request<'a>(
    x0: State,
    goal: Vector2<f64>,
    forecast: &'a Forecast,
    radii: &'a [f64],
) -> PlanRequest<'a> {
    PlanRequest {
        x0,
        goal,
        forecast,
        pedestrian_radius_m: radii,
        half_planes: &[],
        wall_segments: &[],
    }
}

/// The closed loop of `scene` for `steps` steps with settings `s`, the robot moving by the
/// planner's own model: `seen` gets each step's outcome and report, `plant` the state after the
/// model's step (and may move it: a plant off the model).
fn scene_loop(
    s: &MpcSettings,
    scene: &BenchScene,
    steps: usize,
    mut seen: impl FnMut(&StepOutcome, &SolveReport),
    mut plant: impl FnMut(&mut State),
) {
    let radii: Vec<f64> = scene.pedestrians.iter().map(|p| p.radius_m).collect();
    let goal = Vector2::new(scene.goal[0], scene.goal[1]);
    let mut mpc = Mpc::new(s.clone()).expect("valid settings");
    let mut x = State::zeros();
    x[0] = scene.robot_start[0];
    x[1] = scene.robot_start[1];
    x[2] = scene.robot_start[2];
    for step in 0..steps {
        let f = scene.forecast(step as f64 * s.dt_s, s.horizon_steps, s.dt_s);
        let req = open_request(x, goal, &f, &radii);
        let out = mpc.step(&req);
        seen(&out, mpc.last_report().expect("report"));
        x = rk4_step(&x, &out.input, s.dt_s, &s.bicycle);
        plant(&mut x);
    }
}

fn scene(goal: [f64; 2], peds: Vec<BenchPedestrian>, sigma: f64) -> BenchScene {
    BenchScene {
        robot_start: [0.0, 0.0, 0.0],
        goal,
        pedestrians: peds,
        sigma0_m: sigma,
        sigma_rate_along_m_s: sigma,
        sigma_rate_across_m_s: sigma,
    }
}

#[test]
fn no_pedestrians_goal_reached_with_small_kkt_residual() {
    let s = MpcSettings::default();
    let sc = scene([6.0, 2.0], vec![], 0.0);
    let t = run(&s, &sc, 30);
    let last = t.positions.last().copied().unwrap_or_default();
    assert!(
        (last - Vector2::new(6.0, 2.0)).norm() < 0.6,
        "ended at {last:?}"
    );
    assert!(
        t.statuses.iter().all(|s| *s == SolveStatus::Solved),
        "{:?}",
        t.statuses
    );
    assert!(t.kkt_ok, "KKT residual above tolerance at some step");
    assert!(t.max_slack <= s.slack_tol_m);
}

#[test]
fn static_pedestrian_on_the_line_is_passed_at_the_margin() {
    for mode in [SolverMode::Sqp, SolverMode::Rti] {
        let s = MpcSettings {
            constraint: ConstraintSpec::Hard {
                sigma_multiple: 1.0,
            },
            mode,
            ..MpcSettings::default()
        };
        let ped = BenchPedestrian {
            start: [4.0, 0.0],
            velocity: [0.0, 0.0],
            radius_m: 0.15,
        };
        // forecast std 0.05 + 0.05 t: one step ahead (where the robot actually arrives) it is 0.07
        let sc = scene([8.0, 0.0], vec![ped], 0.05);
        let margin = 0.3 + 0.15 + 0.07;
        let t = run(&s, &sc, 30);
        let last = *t.positions.last().unwrap_or(&Vector2::zeros());
        assert!(
            (last - Vector2::new(8.0, 0.0)).norm() < 0.6,
            "{mode:?}: ended at {last:?}"
        );
        // the robot moves to step 1 of each plan, which respects r_robot + a0 + sqrt(lambda_max)
        let min_center = t
            .positions
            .iter()
            .map(|p| (p - Vector2::new(4.0, 0.0)).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(
            min_center >= margin - 1e-3,
            "{mode:?}: closest approach {min_center}"
        );
        assert!(
            t.max_slack <= s.slack_tol_m,
            "{mode:?}: slack {}",
            t.max_slack
        );
        assert!(!t.statuses.contains(&SolveStatus::SolvedWithSlack));
    }
}

#[test]
fn cbf_keeps_h_nonnegative_head_on() {
    let s = MpcSettings {
        constraint: ConstraintSpec::Cbf { gamma: 0.3 },
        ..MpcSettings::default()
    };
    let ped = BenchPedestrian {
        start: [10.0, 0.05],
        velocity: [-1.0, 0.0],
        radius_m: 0.15,
    };
    let sc = scene([10.0, 0.0], vec![ped.clone()], 0.02);
    let t = run(&s, &sc, 35);
    for (k, p) in t.positions.iter().enumerate() {
        let mu = sc.position(0, k as f64 * s.dt_s);
        let h = (p - mu).norm() - (s.robot_radius_m + ped.radius_m);
        assert!(h >= -1e-3, "step {k}: h = {h}");
    }
    let last = *t.positions.last().unwrap_or(&Vector2::zeros());
    assert!(
        (last - Vector2::new(10.0, 0.0)).norm() < 0.6,
        "ended at {last:?}"
    );
    assert!(t.max_slack <= s.slack_tol_m, "slack {}", t.max_slack);
}

#[test]
fn chance_constraint_passes_crossing_pedestrian_without_slack() {
    let s = MpcSettings {
        constraint: ConstraintSpec::Chance { delta: 0.05 },
        ..MpcSettings::default()
    };
    let ped = BenchPedestrian {
        start: [4.0, -4.0],
        velocity: [0.0, 1.0],
        radius_m: 0.15,
    };
    let sc = scene([8.0, 0.0], vec![ped], 0.05);
    let t = run(&s, &sc, 30);
    let mind = t
        .positions
        .iter()
        .enumerate()
        .map(|(k, p)| (p - sc.position(0, k as f64 * s.dt_s)).norm() - 0.45)
        .fold(f64::INFINITY, f64::min);
    assert!(mind >= -1e-3, "overlap {mind}");
    assert!(t.max_slack <= s.slack_tol_m);
}

#[test]
fn corridor_walls_are_respected_while_passing_a_pedestrian() {
    use crowdspec::plan::HalfPlane;
    let s = MpcSettings {
        constraint: ConstraintSpec::Hard {
            sigma_multiple: 1.0,
        },
        ..MpcSettings::default()
    };
    // corridor |y| <= 1 m, robot radius included: |y| <= 0.7
    let walls = [
        HalfPlane {
            normal: Vector2::new(0.0, 1.0),
            offset: 0.7,
        },
        HalfPlane {
            normal: Vector2::new(0.0, -1.0),
            offset: 0.7,
        },
    ];
    let ped = BenchPedestrian {
        start: [4.0, 0.0],
        velocity: [0.0, 0.0],
        radius_m: 0.15,
    };
    let sc = scene([8.0, 0.0], vec![ped], 0.02);
    let mut mpc = Mpc::new(s.clone()).expect("settings");
    let mut x = State::zeros();
    let mut closest = f64::INFINITY;
    for step in 0..30 {
        let f = sc.forecast(step as f64 * s.dt_s, s.horizon_steps, s.dt_s);
        let req = PlanRequest {
            x0: x,
            goal: Vector2::new(8.0, 0.0),
            forecast: &f,
            pedestrian_radius_m: &[0.15],
            half_planes: &walls,
            wall_segments: &[],
        };
        let out = mpc.step(&req);
        assert_ne!(out.status, SolveStatus::SolvedWithSlack, "step {step}");
        x = rk4_step(&x, &out.input, s.dt_s, &s.bicycle);
        assert!(x[1].abs() <= 0.7 + 1e-4, "step {step}: y = {}", x[1]);
        closest = closest.min((Vector2::new(x[0], x[1]) - Vector2::new(4.0, 0.0)).norm());
    }
    assert!(closest >= 0.45 - 1e-3, "closest approach {closest}");
    assert!((Vector2::new(x[0], x[1]) - Vector2::new(8.0, 0.0)).norm() < 0.6);
}

#[test]
fn parked_robot_is_a_kkt_point_without_a_qp() {
    // The robot drives 2 m to its goal and parks there. Once parked, the warm start (the
    // previous plan, shifted) with the previous multipliers passes the KKT test, so no QP is
    // solved; every step must still be `Solved` with the KKT residual below tolerance and the
    // robot must stay at the goal.
    let s = MpcSettings::default();
    let goal = Vector2::new(2.0, 0.0);
    let t = run(&s, &scene([goal[0], goal[1]], vec![], 0.0), 40);
    assert!(
        t.statuses.iter().all(|st| *st == SolveStatus::Solved),
        "{:?}",
        t.statuses
    );
    assert!(t.kkt_ok, "KKT residual above tolerance at some step");
    let last = *t.positions.last().unwrap_or(&Vector2::zeros());
    assert!((last - goal).norm() < 0.1, "ended at {last:?}");
    let vx = *t.speeds.last().unwrap_or(&f64::NAN);
    assert!(vx.abs() < 1e-3, "still moving: vx = {vx}");
    // (an occasional step still takes QPs when the heading reference wobbles at the goal)
    let steps_without_qp = t.iterations[30..].iter().filter(|&&i| i == 0).count();
    assert!(
        steps_without_qp >= 8,
        "only {steps_without_qp} of 10 parked steps without a QP"
    );
}

#[test]
fn robot_starting_at_rest_on_its_goal_stays_there_and_converges() {
    let s = MpcSettings::default();
    let t = run(&s, &scene([0.0, 0.0], vec![], 0.0), 5);
    // (an earlier version hit the iteration cap on the first step here)
    assert!(
        t.statuses.iter().all(|st| *st == SolveStatus::Solved),
        "{:?}",
        t.statuses
    );
    assert!(
        t.iterations.iter().all(|&i| i < s.max_sqp_iterations),
        "{:?}",
        t.iterations
    );
    assert!(t.kkt_ok, "KKT residual above tolerance at some step");
    for (step, (p, vx)) in t.positions[1..].iter().zip(&t.speeds).enumerate() {
        assert!(
            p.norm() < 1e-3 && vx.abs() < 1e-3,
            "step {step}: moved to {p:?}, vx = {vx}"
        );
    }
}

#[test]
fn active_set_newton_reaches_the_same_kkt_points_with_fewer_qps() {
    // Two planners see the same sequence of problems (the states of the first one's closed
    // loop in the canonical 20-pedestrian crossing): one with the active-set Newton phase, one
    // with QPs only. Wherever both converge, they must report the same local optimum (cost
    // within 1e-4 relative), and the Newton phase must take over some steps and save QPs.
    let scene = crowdspec::plan::bench::canonical_scene(20, 1);
    let radii: Vec<f64> = scene.pedestrians.iter().map(|p| p.radius_m).collect();
    let goal = Vector2::new(scene.goal[0], scene.goal[1]);
    for (name, constraint) in crowdspec::plan::bench::bench_constraints() {
        let on = MpcSettings {
            constraint: constraint.clone(),
            ..MpcSettings::default()
        };
        let off = MpcSettings {
            active_set_newton: false,
            ..on.clone()
        };
        let mut a = Mpc::new(on.clone()).expect("valid settings");
        let mut b = Mpc::new(off).expect("valid settings");
        let mut x = State::zeros();
        let (mut qps_on, mut qps_off, mut newton, mut compared) = (0u32, 0u32, 0u32, 0u32);
        for step in 0..40 {
            let f = scene.forecast(step as f64 * on.dt_s, on.horizon_steps, on.dt_s);
            let req = open_request(x, goal, &f, &radii);
            let oa = a.step(&req);
            let ob = b.step(&req);
            qps_on += oa.sqp_iterations;
            qps_off += ob.sqp_iterations;
            let ra = a.last_report().expect("report");
            let rb = b.last_report().expect("report");
            newton += ra.newton_steps;
            assert_eq!(
                rb.newton_steps, 0,
                "{name}: Newton steps although switched off"
            );
            if oa.status == SolveStatus::Solved && ob.status == SolveStatus::Solved {
                compared += 1;
                let rel = (ra.cost - rb.cost).abs() / (1.0 + rb.cost.abs());
                assert!(
                    rel <= 1e-4,
                    "{name} step {step}: cost {} with Newton, {} without",
                    ra.cost,
                    rb.cost
                );
            }
            x = rk4_step(&x, &oa.input, on.dt_s, &on.bicycle);
        }
        assert!(compared >= 30, "{name}: only {compared} steps compared");
        assert!(newton > 0, "{name}: no Newton step accepted");
        assert!(
            qps_on < qps_off,
            "{name}: {qps_on} QPs with the Newton phase, {qps_off} without"
        );
    }
}

/// The canonical 20-pedestrian closed loop for 40 steps ([`scene_loop`]).
fn canonical_loop(
    s: &MpcSettings,
    seen: impl FnMut(&StepOutcome, &SolveReport),
    plant: impl FnMut(&mut State),
) {
    let scene = crowdspec::plan::bench::canonical_scene(20, 1);
    scene_loop(s, &scene, 40, seen, plant);
}

/// The KKT test accepts stationarity up to 1e-3 (relative), but a converged step gets one
/// polishing Newton step, so that converged plans sit at their basin's optimum: in the
/// canonical 20-pedestrian closed loop, every converged hard and chance step ends with
/// stationarity at most 1e-6, and the CBF's (whose reduced Hessian is often indefinite, so the
/// Newton step is refused) at most 1e-4, above 1e-6 in at most a fifth. Without the polish:
/// 6, 7 and 18 converged steps above 1e-6, the worst 9e-5, 6e-5 and 6e-4.
#[test]
fn converged_steps_are_polished_to_a_small_stationarity() {
    for (name, constraint) in crowdspec::plan::bench::bench_constraints() {
        let s = MpcSettings {
            constraint,
            ..MpcSettings::default()
        };
        let (mut converged, mut above, mut worst) = (0, 0, 0.0f64);
        let seen = |out: &StepOutcome, r: &SolveReport| {
            if out.status == SolveStatus::Solved {
                converged += 1;
                above += usize::from(r.kkt.stationarity > 1e-6);
                worst = worst.max(r.kkt.stationarity);
            }
        };
        canonical_loop(&s, seen, |_| {});
        assert!(converged >= 30, "{name}: {converged} converged steps");
        if name == "cbf" {
            assert!(
                above * 5 <= converged,
                "{name}: {above} of {converged} above 1e-6"
            );
            assert!(worst <= 1e-4, "{name}: worst stationarity {worst:e}");
        } else {
            assert_eq!(above, 0, "{name}: worst stationarity {worst:e}");
        }
    }
}

/// RTI's feedback is one solve with the KKT factorisation prepared at the predicted state
/// (`plan::sqp`'s `rti` module), falling back to a full QP solve when the active set changed.
/// In the canonical 20-pedestrian closed loop with the measured state off the prediction by up
/// to 1 cm and 1 cm/s at every step, most feedbacks need no QP (an RTI step then counts one
/// QP, the preparation's): measured 38, 37 and 36 of 40 (hard, chance, CBF); with 5 cm, 37,
/// 27 and 22.
#[test]
fn rti_feedback_keeps_the_prepared_active_set_under_small_state_errors() {
    for (name, constraint) in crowdspec::plan::bench::bench_constraints() {
        let s = MpcSettings {
            constraint,
            mode: SolverMode::Rti,
            ..MpcSettings::default()
        };
        let (mut parametric, mut seed) = (0, 12345u64);
        let seen = |out: &StepOutcome, _: &SolveReport| {
            parametric += usize::from(out.sqp_iterations == 1);
        };
        // the plant is off the model: px, py and vx by up to 1 cm (1 cm/s) per step
        let plant = |x: &mut State| {
            for i in [0usize, 1, 3] {
                seed = seed
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                let u = ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0;
                x[i] += 1e-2 * u;
            }
        };
        canonical_loop(&s, seen, plant);
        assert!(
            parametric >= 32,
            "{name}: {parametric} of 40 feedbacks without a QP"
        );
    }
}
