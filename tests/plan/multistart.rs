//! Multi-start: on single steps of head-on corridor scenes, a step whose warm-started solve
//! ends without slack is untouched by the other guesses (bit for bit), and a step they change
//! is a clean solve whose plan violates nothing.
use crowdspec::plan::settings::MULTI_START_ALL;
use crowdspec::plan::{
    HalfPlane, Mpc, MpcSettings, PlanRequest, Planner, SolveStatus, State, StepOutcome,
};
use crowdspec::predict::Forecast;
use nalgebra::{Matrix2, Vector2};

/// One pedestrian at `p` walking at `v`, covariance growing with time (0.01 m^2/s).
fn forecast(s: &MpcSettings, p: [f64; 2], v: [f64; 2]) -> Forecast {
    let n = s.horizon_steps;
    let t = |k: usize| k as f64 * s.dt_s;
    let mean = (1..=n)
        .map(|k| Vector2::new(p[0] + v[0] * t(k), p[1] + v[1] * t(k)))
        .collect();
    let cov = (1..=n)
        .map(|k| Matrix2::identity() * (0.01 * t(k)))
        .collect();
    Forecast::new(s.dt_s, n, vec![0], mean, cov)
}

/// The 3 m corridor's walls on the robot centre (radius 0.3 m included).
fn walls() -> [HalfPlane; 2] {
    [
        HalfPlane {
            normal: Vector2::new(0.0, 1.0),
            offset: 1.2,
        },
        HalfPlane {
            normal: Vector2::new(0.0, -1.0),
            offset: 1.2,
        },
    ]
}

/// One step of a fresh planner and the largest slack of its solve.
fn step(s: &MpcSettings, x0: State, f: &Forecast) -> (StepOutcome, f64) {
    let w = walls();
    let req = PlanRequest {
        x0,
        goal: Vector2::new(10.0, 0.0),
        forecast: f,
        pedestrian_radius_m: &[0.15],
        half_planes: &w,
        wall_segments: &[],
    };
    let mut mpc = Mpc::new(s.clone()).expect("valid settings");
    let out = mpc.step(&req);
    let r = mpc.last_report().expect("a finite state is planned");
    (out, r.max_slack_m.max(r.max_wall_slack_m))
}

#[test]
fn multi_start_changes_only_steps_with_slack_and_only_to_clean_plans() {
    let off = MpcSettings::default();
    assert_eq!(off.multi_start_max, 0, "off by default");
    let on = MpcSettings {
        multi_start_max: MULTI_START_ALL,
        ..off.clone()
    };
    let (mut with_slack, mut rescued) = (0, 0);
    for vx in [0.6, 1.2] {
        for px in [1.6, 2.4, 3.2] {
            for py in [-0.3, 0.0, 0.25] {
                let x0 = State::from([0.0, 0.0, 0.0, vx, 0.0, 0.0, 0.0]);
                let f = forecast(&on, [px, py], [-1.2, 0.0]);
                let (a, slack) = step(&off, x0, &f);
                let (b, _) = step(&on, x0, &f);
                if slack <= on.slack_tol_m {
                    assert_eq!((a.status, a.input, &a.plan), (b.status, b.input, &b.plan));
                    continue;
                }
                with_slack += 1;
                if b.input != a.input {
                    rescued += 1;
                    assert_eq!(b.status, SolveStatus::Solved, "vx {vx} px {px} py {py}");
                    assert!(b.violations.is_empty() && b.wall_violation_m == 0.0);
                    assert!(b.sqp_iterations > a.sqp_iterations);
                } else {
                    assert_eq!(b.status, a.status);
                }
                assert!(b.input.iter().all(|v| v.is_finite()));
            }
        }
    }
    eprintln!("steps with slack {with_slack}, changed by multi-start {rescued}");
    assert!(with_slack > 0, "the scenes must include steps with slack");
}
