//! Never a panic, never a NaN: random scenes (robot inside discs, degenerate covariances,
//! short or long forecasts, odd half-planes), bad settings rejected, fallbacks, the bench report
//! and the OCP export.
use crowdspec::plan::bench::{
    BenchOptions, Episode, StepRecord, canonical_scene, run_bench, run_episode, summarize,
};
use crowdspec::plan::export::OcpInstance;
use crowdspec::plan::{
    HalfPlane, Mpc, MpcSettings, PlanError, PlanRequest, Planner, SolveStatus, State,
};
use crowdspec::predict::Forecast;
use crowdspec::scenario::{ConstraintSpec, SolverMode};
use nalgebra::{Matrix2, Vector2};
use proptest::prelude::*;

/// Start, velocity, covariance entries `[s_xx, s_xy, s_yy]`, radius.
type Ped = ([f64; 2], [f64; 2], [f64; 3], f64);

#[derive(Debug, Clone)]
struct Scene {
    x0: [f64; 7],
    goal: [f64; 2],
    steps: usize,
    peds: Vec<Ped>,
    walls: Vec<[f64; 3]>,
    constraint: u8,
    rti: bool,
    on_robot: bool,
}

fn scene() -> impl Strategy<Value = Scene> {
    (
        (
            -20.0..20.0f64,
            -20.0..20.0f64,
            -10.0..10.0f64,
            -0.5..2.5f64,
            -1.0..1.0f64,
            -2.0..2.0f64,
            -0.8..0.8f64,
        ),
        (-25.0..25.0f64, -25.0..25.0f64),
        1usize..16,
        prop::collection::vec(
            (
                (-20.0..20.0f64, -20.0..20.0f64),
                (-2.0..2.0f64, -2.0..2.0f64),
                (-0.5..2.0f64, -1.0..1.0f64, -0.5..2.0f64),
                -0.2..1.0f64,
            ),
            0..12,
        ),
        prop::collection::vec((-1.0..1.0f64, -1.0..1.0f64, -30.0..30.0f64), 0..3),
        0u8..3,
        any::<bool>(),
        any::<bool>(),
    )
        .prop_map(
            |(x, g, steps, peds, walls, constraint, rti, on_robot)| Scene {
                x0: [x.0, x.1, x.2, x.3, x.4, x.5, x.6],
                goal: [g.0, g.1],
                steps,
                peds: peds
                    .into_iter()
                    .map(|(p, v, c, r)| ([p.0, p.1], [v.0, v.1], [c.0, c.1, c.2], r))
                    .collect(),
                walls: walls.into_iter().map(|w| [w.0, w.1, w.2]).collect(),
                constraint,
                rti,
                on_robot,
            },
        )
}

fn forecast_of(s: &Scene) -> Forecast {
    let mut mean = Vec::new();
    let mut cov = Vec::new();
    for (i, (p, v, c, _)) in s.peds.iter().enumerate() {
        let start = if s.on_robot && i == 0 {
            [s.x0[0], s.x0[1]]
        } else {
            *p
        };
        for k in 1..=s.steps {
            let t = k as f64 * 0.4;
            mean.push(Vector2::new(start[0] + v[0] * t, start[1] + v[1] * t));
            // not necessarily PSD: the planner must cope
            cov.push(Matrix2::new(c[0], c[1], c[1], c[2]) * (t * 0.1));
        }
    }
    Forecast::new(0.4, s.steps, (0..s.peds.len() as u64).collect(), mean, cov)
}

fn settings_of(s: &Scene) -> MpcSettings {
    MpcSettings {
        constraint: match s.constraint {
            0 => ConstraintSpec::Hard {
                sigma_multiple: 1.0,
            },
            1 => ConstraintSpec::Chance { delta: 0.05 },
            _ => ConstraintSpec::Cbf { gamma: 0.3 },
        },
        mode: if s.rti {
            SolverMode::Rti
        } else {
            SolverMode::Sqp
        },
        max_sqp_iterations: 6,
        ..MpcSettings::default()
    }
}

fn check_outcome(
    st: &MpcSettings,
    out: &crowdspec::plan::StepOutcome,
) -> Result<(), TestCaseError> {
    let b = &st.bicycle;
    prop_assert!(out.input.iter().all(|v| v.is_finite()));
    prop_assert!(out.input[0].abs() <= b.max_force_n + 1e-9);
    prop_assert!(out.input[1].abs() <= b.max_steer_rate_rad_s + 1e-9);
    prop_assert!(out.plan.iter().all(|x| x.iter().all(|v| v.is_finite())));
    prop_assert!(out.solve_time_s.is_finite() && out.qp_time_s.is_finite());
    for v in &out.violations {
        prop_assert!(v.amount_m.is_finite() && v.amount_m > 0.0);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 40, .. ProptestConfig::default() })]
    #[test]
    fn planner_never_panics_or_returns_nan(s in scene()) {
        let st = settings_of(&s);
        let mut mpc = Mpc::new(st.clone()).expect("settings");
        let f = forecast_of(&s);
        let radii: Vec<f64> = s.peds.iter().map(|p| p.3).collect();
        let walls: Vec<HalfPlane> = s
            .walls
            .iter()
            .map(|w| HalfPlane { normal: Vector2::new(w[0], w[1]), offset: w[2] })
            .collect();
        let mut x = State::from(s.x0);
        for _ in 0..2 {
            let req = PlanRequest {
                x0: x,
                goal: Vector2::new(s.goal[0], s.goal[1]),
                forecast: &f,
                pedestrian_radius_m: &radii,
                half_planes: &walls,
                wall_segments: &[],
            };
            let out = mpc.step(&req);
            check_outcome(&st, &out)?;
            x = crowdspec::plan::dynamics::rk4_step(&x, &out.input, 0.4, &st.bicycle);
        }
    }
}

#[test]
fn non_finite_input_gives_braking_not_nan() {
    let st = MpcSettings::default();
    let mut mpc = Mpc::new(st.clone()).expect("settings");
    let f = Forecast::new(
        0.4,
        2,
        vec![0, 1],
        vec![
            Vector2::new(f64::NAN, 0.0),
            Vector2::new(1.0, 0.0),
            Vector2::new(1.0, 1.0),
            Vector2::new(1.0, 1.0),
        ],
        vec![Matrix2::new(f64::INFINITY, 0.0, 0.0, 1.0); 4],
    );
    let mut x = State::zeros();
    x[3] = 1.0;
    let req = PlanRequest {
        x0: x,
        goal: Vector2::new(f64::NAN, 3.0),
        forecast: &f,
        pedestrian_radius_m: &[f64::NAN],
        half_planes: &[HalfPlane {
            normal: Vector2::zeros(),
            offset: 1.0,
        }],
        wall_segments: &[crowdspec::sim::geometry::Segment {
            a: Vector2::new(f64::NAN, 0.0),
            b: Vector2::new(1.0, f64::INFINITY),
        }],
    };
    let out = mpc.step(&req);
    assert!(out.input.iter().all(|v| v.is_finite()));
    x[0] = f64::NAN;
    let out = mpc.step(&PlanRequest {
        x0: x,
        ..req.clone()
    });
    assert_eq!(out.status, SolveStatus::NumericalError);
    assert!(out.input.iter().all(|v| v.is_finite()));
    // maximum braking: F = -min(F_max, m vx / dt) with vx = 1 -> -4 N here (m vx / dt = 12.5)
    assert_eq!(out.input[0], -st.bicycle.max_force_n);
}

#[test]
fn robot_inside_a_disc_is_reported_and_escapes() {
    let st = MpcSettings {
        constraint: ConstraintSpec::Hard {
            sigma_multiple: 1.0,
        },
        ..MpcSettings::default()
    };
    let mut mpc = Mpc::new(st).expect("settings");
    let f = Forecast::new(
        0.4,
        12,
        vec![3],
        vec![Vector2::new(0.05, 0.0); 12],
        vec![Matrix2::identity() * 0.01; 12],
    );
    let req = PlanRequest {
        x0: State::zeros(),
        goal: Vector2::new(5.0, 0.0),
        forecast: &f,
        pedestrian_radius_m: &[0.15],
        half_planes: &[],
        wall_segments: &[],
    };
    let out = mpc.step(&req);
    assert_eq!(out.status, SolveStatus::SolvedWithSlack);
    assert!(!out.violations.is_empty());
    assert!(
        out.violations
            .iter()
            .all(|v| v.pedestrian == 0 && v.step >= 1 && v.amount_m > 0.0)
    );
    assert!(out.input.iter().all(|v| v.is_finite()));
}

#[test]
fn bad_settings_are_rejected_once() {
    let cases = [
        MpcSettings {
            horizon_steps: 0,
            ..MpcSettings::default()
        },
        MpcSettings {
            dt_s: -0.4,
            ..MpcSettings::default()
        },
        MpcSettings {
            constraint: ConstraintSpec::Chance { delta: 1.5 },
            ..MpcSettings::default()
        },
        MpcSettings {
            constraint: ConstraintSpec::Cbf { gamma: 0.0 },
            ..MpcSettings::default()
        },
        MpcSettings {
            slack_penalty: f64::NAN,
            ..MpcSettings::default()
        },
    ];
    for s in cases {
        match Mpc::new(s) {
            Err(PlanError::InvalidSetting { .. }) => {}
            other => panic!("expected InvalidSetting, got {:?}", other.map(|_| ())),
        }
    }
    let robot = crowdspec::scenario::Robot {
        start_x_m: crowdspec::scenario::Dist::fixed(0.0),
        start_y_m: crowdspec::scenario::Dist::fixed(0.0),
        start_heading_rad: crowdspec::scenario::Dist::fixed(0.0),
        goal_x_m: crowdspec::scenario::Dist::fixed(1.0),
        goal_y_m: crowdspec::scenario::Dist::fixed(0.0),
        goal_tolerance_m: 0.6,
        radius_m: 0.3,
        limits: Default::default(),
    };
    let spec = crowdspec::scenario::PlannerSpec {
        constraint: ConstraintSpec::Cbf { gamma: 0.3 },
        horizon_steps: 8,
        mode: SolverMode::Rti,
        max_pedestrians: 4,
        weights: Default::default(),
    };
    let s = MpcSettings::from_scenario(&spec, &robot, 0.4).expect("valid");
    assert_eq!(
        (s.horizon_steps, s.max_pedestrians, s.mode),
        (8, 4, SolverMode::Rti)
    );
    assert!(MpcSettings::from_scenario(&spec, &robot, 0.0).is_err());
}

fn step(ms: f64, qps: u32) -> StepRecord {
    StepRecord {
        solve_time_s: ms * 1e-3,
        qp_time_s: 0.5 * ms * 1e-3,
        feedback_time_s: 0.25 * ms * 1e-3,
        sqp_iterations: qps,
        newton_steps: qps / 2,
        qp_solves: qps + u32::from(qps > 1),
        ipm_iterations: 10 * qps,
        status: SolveStatus::Solved,
        min_distance_m: 1.0,
    }
}

#[test]
fn bench_summary_takes_per_step_minima_and_times_per_qp() {
    let ep = |steps: Vec<StepRecord>| Episode {
        steps,
        goal_reached: true,
        final_distance_to_goal_m: 0.1,
        min_distance_m: 1.0,
    };
    // two repeats of a four-step episode; the third step solved no QP (a KKT point already)
    let a = ep(vec![step(2.0, 2), step(9.0, 6), step(0.1, 0), step(1.0, 1)]);
    let b = ep(vec![step(3.0, 2), step(6.0, 6), step(0.2, 0), step(1.5, 1)]);
    let r = summarize("cbf", "sqp", 20, 12, &[a, b]);
    // per-step minima 2, 6, 0.1, 1 ms: sorted 0.1, 1, 2, 6
    assert_eq!(r.max_ms, 6.0);
    assert_eq!(r.median_ms, 2.0); // index round(3 * 0.5) = 2
    // the feedback times are a quarter of each step's: per-step minima 0.5, 1.5, 0.025, 0.25
    assert_eq!(r.feedback_median_ms, 0.5);
    assert_eq!(r.feedback_p95_ms, 1.5);
    assert!((r.iterations_mean - 9.0 / 4.0).abs() < 1e-12);
    // Newton steps 1 + 3 + 0 + 0 over four steps
    assert!((r.newton_mean - 1.0).abs() < 1e-12, "{}", r.newton_mean);
    // (2 + 6 + 1) ms over 2 + 6 + 1 QPs; the step without a QP is left out
    assert!((r.ms_per_qp - 1.0).abs() < 1e-12, "{}", r.ms_per_qp);
    assert!((r.qp_share - 0.5).abs() < 1e-12);
    // solves 3 + 7 + 0 + 1 = 11 (a second-order correction in the first two steps), 90
    // interior-point iterations; QP time: per-step minima 1 + 3 + 0.05 + 0.5 ms over them
    assert!(
        (r.ipm_per_qp - 90.0 / 11.0).abs() < 1e-12,
        "{}",
        r.ipm_per_qp
    );
    assert!(
        (r.us_per_ipm - 4550.0 / 90.0).abs() < 1e-9,
        "{}",
        r.us_per_ipm
    );
    assert_eq!((r.failures, r.fallbacks, r.steps), (0, 0, 4));
}

#[test]
fn bench_report_and_export_have_the_documented_shape() {
    let opts = BenchOptions {
        repeats: 1,
        max_steps: 3,
        scaling: false,
        export: true,
        ..BenchOptions::default()
    };
    let r = run_bench("test machine".into(), &opts).expect("bench");
    assert_eq!(r.results.len(), 6);
    let v = serde_json::to_value(&r).expect("json");
    assert_eq!(v["machine"], "test machine");
    let first = &v["results"][0];
    for key in [
        "constraint",
        "mode",
        "median_ms",
        "p95_ms",
        "max_ms",
        "feedback_median_ms",
        "feedback_p95_ms",
        "iterations_mean",
        "newton_mean",
        "ms_per_qp",
        "ipm_per_qp",
        "us_per_ipm",
        "failures",
        "fallbacks",
        "steps",
        "goal_reached",
    ] {
        assert!(first.get(key).is_some(), "missing {key}");
    }
    let names: Vec<(String, String)> = r
        .results
        .iter()
        .map(|x| (x.constraint.clone(), x.mode.clone()))
        .collect();
    assert!(names.contains(&("chance".into(), "rti".into())));
    // export: one episode per configuration, instances round-trip through JSON
    assert_eq!(r.export.len(), 6);
    let inst = &r.export[0].instances[0];
    assert_eq!(inst.solution.states.len(), inst.settings.horizon_steps + 1);
    assert_eq!(
        inst.pedestrians[0].mean.len(),
        inst.settings.horizon_steps + 1
    );
    let text = serde_json::to_string(inst).expect("json");
    let back: OcpInstance = serde_json::from_str(&text).expect("parse");
    assert_eq!(back.solution.inputs.len(), inst.solution.inputs.len());
    assert_eq!(back.selected, inst.selected);
    // every instance's `cost` is the objective at its own states and inputs (what a reference
    // solver recomputes; RTI iterates have large dynamics defects, so the cost of the rolled-out
    // plan differs), and its times are those of the benchmark rows (the per-step minimum)
    for e in &r.export {
        for inst in &e.instances {
            let sol = &inst.solution;
            let c = inst.cost_of(&sol.states, &sol.inputs);
            assert!(
                (c - sol.cost).abs() <= 1e-9 * sol.cost.abs(),
                "{} step {}: recomputed {c} vs exported {}",
                e.name,
                inst.step,
                sol.cost
            );
            assert!(
                sol.timing.solve_time_s > 0.0 && sol.timing.qp_time_s <= sol.timing.solve_time_s
            );
            assert_eq!(sol.defects.len(), inst.settings.horizon_steps);
            assert!(inst.initial_guess.is_some());
        }
    }
}

#[test]
fn extreme_finite_inputs_stay_finite() {
    let st = MpcSettings {
        max_sqp_iterations: 5,
        ..MpcSettings::default()
    };
    /// Robot state, goal, pedestrian mean, covariance scale.
    type Case = ([f64; 7], [f64; 2], [f64; 2], f64);
    let cases: [Case; 5] = [
        (
            [1e8, -1e8, 1e10, 1e5, -1e3, 1e4, 10.0],
            [1e9, 1e9],
            [1e8, -1e8],
            1e6,
        ),
        (
            [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            [1e12, 0.0],
            [0.0, 0.0],
            0.0,
        ),
        (
            [1e-300, 1e-300, 0.0, 1e-300, 0.0, 0.0, 0.0],
            [1e-300, 0.0],
            [1e-300, 1e-300],
            1e-300,
        ),
        (
            [5.0, 5.0, -3.0, -50.0, 0.0, 0.0, -2.0],
            [5.0, 5.0],
            [5.0, 5.0],
            1e3,
        ),
        (
            [0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0],
            [3.0, 0.0],
            [1e15, -1e15],
            1e12,
        ),
    ];
    for (x0, goal, ped, cov) in cases {
        for mode in [SolverMode::Sqp, SolverMode::Rti] {
            let s = MpcSettings { mode, ..st.clone() };
            let mut mpc = Mpc::new(s.clone()).expect("settings");
            let f = Forecast::new(
                0.4,
                4,
                vec![0],
                vec![Vector2::new(ped[0], ped[1]); 4],
                vec![Matrix2::identity() * cov; 4],
            );
            let req = PlanRequest {
                x0: State::from(x0),
                goal: Vector2::new(goal[0], goal[1]),
                forecast: &f,
                pedestrian_radius_m: &[1e9],
                half_planes: &[HalfPlane {
                    normal: Vector2::new(1e-300, 1e300),
                    offset: 1e300,
                }],
                wall_segments: &[crowdspec::sim::geometry::Segment {
                    a: Vector2::new(-1e300, 1e-300),
                    b: Vector2::new(1e300, 1e300),
                }],
            };
            for _ in 0..2 {
                let out = mpc.step(&req);
                assert!(
                    out.input.iter().all(|v| v.is_finite()),
                    "{x0:?}: {:?}",
                    out.input
                );
                assert!(out.input[0].abs() <= s.bicycle.max_force_n);
                assert!(
                    out.plan.iter().all(|x| x.iter().all(|v| v.is_finite())),
                    "{x0:?} {mode:?}"
                );
                assert!(out.violations.iter().all(|v| v.amount_m.is_finite()));
            }
        }
    }
}

#[test]
fn settings_missing_a_field_take_its_default() {
    // an export written before `qp_tol_strict` existed must still parse
    let s = crowdspec::plan::MpcSettings {
        horizon_steps: 7,
        ..crowdspec::plan::MpcSettings::default()
    };
    let mut v = serde_json::to_value(&s).expect("serialise");
    let removed = v
        .as_object_mut()
        .and_then(|m| m.remove("qp_tol_strict"))
        .is_some();
    assert!(removed, "field not serialised");
    let back: crowdspec::plan::MpcSettings = serde_json::from_value(v).expect("parse");
    assert_eq!(back, s);
}

#[test]
fn bench_can_switch_the_newton_phase_off() {
    // the comparison in book/src/planner-bench.md: with `--no-newton` no row takes a Newton
    // step; with the default the canonical CBF/SQP row takes some within its first 8 steps
    let run = |on: bool| {
        let opts = BenchOptions {
            repeats: 1,
            max_steps: 8,
            scaling: false,
            active_set_newton: on,
            ..BenchOptions::default()
        };
        run_bench("test machine".into(), &opts).expect("bench")
    };
    let off = run(false);
    assert!(off.results.iter().all(|r| r.newton_mean == 0.0));
    let on = run(true);
    let cbf = on
        .results
        .iter()
        .find(|r| r.constraint == "cbf" && r.mode == "sqp")
        .expect("cbf/sqp row");
    assert!(cbf.newton_mean > 0.0, "{cbf:?}");
    let rti_newton: f64 = on
        .results
        .iter()
        .filter(|r| r.mode == "rti")
        .map(|r| r.newton_mean)
        .sum();
    assert_eq!(rti_newton, 0.0, "RTI never takes Newton steps");
}

#[test]
fn bench_counts_every_clarabel_solve_and_its_interior_point_iterations() {
    // per step: one solve per QP, plus at most one second-order-correction re-solve per QP;
    // RTI solves exactly one QP per step; every solve takes at least one and at most
    // `qp_max_iterations` interior-point iterations
    let scene = canonical_scene(20, 1);
    for mode in [SolverMode::Sqp, SolverMode::Rti] {
        let settings = MpcSettings {
            constraint: ConstraintSpec::Cbf { gamma: 0.3 },
            mode,
            ..MpcSettings::default()
        };
        let ep = run_episode(&settings, &scene, 12, 0.6, None, None).expect("episode");
        let mut solves = 0;
        for s in &ep.steps {
            assert!(
                s.qp_solves >= s.sqp_iterations && s.qp_solves <= 2 * s.sqp_iterations,
                "{s:?}"
            );
            assert!(s.ipm_iterations >= s.qp_solves, "{s:?}");
            assert!(
                s.ipm_iterations <= s.qp_solves * settings.qp_max_iterations,
                "{s:?}"
            );
            if mode == SolverMode::Rti {
                assert_eq!(s.qp_solves, 1, "{s:?}");
            }
            solves += s.qp_solves;
        }
        assert!(solves > 0);
        let r = summarize("cbf", "x", 20, 12, std::slice::from_ref(&ep));
        assert!(r.ipm_per_qp >= 1.0 && r.us_per_ipm > 0.0, "{r:?}");
    }
}

/// `bench planner --state-noise`: with the plant off the model by up to 1 cm (1 cm/s) per step,
/// RTI's feedback keeps the prepared active set on most steps of the canonical CBF closed loop
/// (`feedback_without_qp`), on fewer with 5 cm; amplitude 0 is the noise-free loop to the bit,
/// and an SQP row counts none.
#[test]
fn the_bench_planners_state_noise_is_what_rtis_feedback_absorbs() {
    use crowdspec::plan::bench::StateNoise;
    let scene = canonical_scene(20, 1);
    let settings = |mode| MpcSettings {
        constraint: ConstraintSpec::Cbf { gamma: 0.3 },
        mode,
        ..MpcSettings::default()
    };
    let run = |mode, a: Option<f64>| {
        let noise = a.map(|amplitude| StateNoise { amplitude, seed: 7 });
        let ep = run_episode(&settings(mode), &scene, 40, 0.6, noise, None).expect("episode");
        summarize(
            "cbf",
            if mode == SolverMode::Rti {
                "rti"
            } else {
                "sqp"
            },
            20,
            12,
            &[ep],
        )
    };
    let clean = run_episode(&settings(SolverMode::Rti), &scene, 40, 0.6, None, None).unwrap();
    let zero = run_episode(
        &settings(SolverMode::Rti),
        &scene,
        40,
        0.6,
        Some(StateNoise {
            amplitude: 0.0,
            seed: 7,
        }),
        None,
    )
    .unwrap();
    assert_eq!(
        clean.final_distance_to_goal_m,
        zero.final_distance_to_goal_m
    );
    let (cm1, cm5) = (
        run(SolverMode::Rti, Some(0.01)),
        run(SolverMode::Rti, Some(0.05)),
    );
    assert!(
        cm1.feedback_without_qp * 10 >= cm1.steps * 8,
        "1 cm: {} of {}",
        cm1.feedback_without_qp,
        cm1.steps
    );
    assert!(cm5.feedback_without_qp < cm1.feedback_without_qp, "{cm5:?}");
    assert_eq!(run(SolverMode::Sqp, Some(0.01)).feedback_without_qp, 0);
}
