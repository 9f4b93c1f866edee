//! Classification of unsolved steps: a first-step infeasibility proof against known answers
//! (scenes where every input provably violates a first-step row, and scenes with a feasible
//! first input next to them), and its soundness on a grid of inputs.
use crowdspec::plan::classify::first_step_infeasible;
use crowdspec::plan::dynamics::rk4_step;
use crowdspec::plan::problem::Problem;
use crowdspec::plan::{
    HalfPlane, Input, Mpc, MpcSettings, PlanRequest, Planner, SolveStatus, State, Unsolved,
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

fn problem(s: &MpcSettings, x0: State, f: &Forecast, walls: &[HalfPlane]) -> Problem {
    let req = PlanRequest {
        x0,
        goal: Vector2::new(10.0, 0.0),
        forecast: f,
        pedestrian_radius_m: &[0.15],
        half_planes: walls,
        wall_segments: &[],
    };
    Problem::new(&req, Input::zeros(), s)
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
        let w = prob.wall_plane(s, h, &p1, &p0);
        w.normal.dot(&p1) - w.offset - s.wall_margin_m <= s.violation_tol_m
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
    let req = PlanRequest {
        x0: robot(1.5),
        goal: Vector2::new(10.0, 0.0),
        forecast: &f,
        pedestrian_radius_m: &[0.15],
        half_planes: &[],
        wall_segments: &[],
    };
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
