//! Walls as constraints of every horizon step: known scenes in which a wall-respecting plan
//! exists, so that no planned state and no executed step may put the robot's disc into a wall.
use crowdspec::plan::bench::{BenchPedestrian, BenchScene};
use crowdspec::plan::dynamics::rk4_step;
use crowdspec::plan::{HalfPlane, Mpc, MpcSettings, PlanRequest, Planner, State};
use crowdspec::predict::Forecast;
use crowdspec::scenario::SolverMode;
use crowdspec::sim::geometry::Segment;
use nalgebra::Vector2;

/// What a wall check tolerates (m): nothing (the planner keeps `wall_margin_m` = 1e-4 m more).
const TOL_M: f64 = 0.0;

fn v(x: f64, y: f64) -> Vector2<f64> {
    Vector2::new(x, y)
}

/// Closed polygon edges.
fn edges(vertices: &[Vector2<f64>]) -> Vec<Segment> {
    (0..vertices.len())
        .map(|i| Segment {
            a: vertices[i],
            b: vertices[(i + 1) % vertices.len()],
        })
        .collect()
}

/// Even-odd point-in-polygon test.
fn inside(vertices: &[Vector2<f64>], p: &Vector2<f64>) -> bool {
    let mut c = false;
    let n = vertices.len();
    for i in 0..n {
        let (a, b) = (vertices[i], vertices[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                c = !c;
            }
        }
    }
    c
}

/// The L-shaped room: a 2 m wide leg along x from x = -1 to 5, then a 2 m wide leg up to
/// y = 5 at x in [3, 5]. The inner corner is (3, 1).
fn l_room() -> Vec<Vector2<f64>> {
    vec![
        v(-1.0, -1.0),
        v(5.0, -1.0),
        v(5.0, 5.0),
        v(3.0, 5.0),
        v(3.0, 1.0),
        v(-1.0, 1.0),
    ]
}

/// Smallest clearance of the robot disc (radius `r`) from the room's walls over the states,
/// negative when a state's disc overlaps a wall or its centre is outside the room.
fn room_clearance(room: &[Vector2<f64>], xs: &[State], r: f64) -> f64 {
    let segs = edges(room);
    xs.iter()
        .map(|x| {
            let p = v(x[0], x[1]);
            let d = segs
                .iter()
                .map(|s| s.distance(&p))
                .fold(f64::INFINITY, f64::min);
            if inside(room, &p) { d - r } else { -d - r }
        })
        .fold(f64::INFINITY, f64::min)
}

fn empty_forecast(s: &MpcSettings) -> Forecast {
    Forecast::new(s.dt_s, s.horizon_steps, vec![], vec![], vec![])
}

/// Closed loop in the pedestrian-free L-shaped room from (0, 0) to (4, 4). Returns the
/// smallest clearance over every planned and executed state and whether the goal was reached.
fn l_room_run(mode: SolverMode) -> (f64, bool) {
    let s = MpcSettings {
        mode,
        ..MpcSettings::default()
    };
    let room = l_room();
    let segs = edges(&room);
    let goal = v(4.0, 4.0);
    let f = empty_forecast(&s);
    let mut mpc = Mpc::new(s.clone()).expect("settings");
    let mut x = State::zeros();
    let mut clearance = f64::INFINITY;
    for _ in 0..80 {
        let req = PlanRequest {
            x0: x,
            goal,
            forecast: &f,
            pedestrian_radius_m: &[],
            half_planes: &[],
            wall_segments: &segs,
        };
        let out = mpc.step(&req);
        clearance = clearance.min(room_clearance(&room, &out.plan, s.robot_radius_m));
        assert!(
            out.wall_violation_m <= TOL_M,
            "reported {}",
            out.wall_violation_m
        );
        x = rk4_step(&x, &out.input, s.dt_s, &s.bicycle);
        clearance = clearance.min(room_clearance(&room, &[x], s.robot_radius_m));
        if (v(x[0], x[1]) - goal).norm() <= 0.6 {
            return (clearance, true);
        }
    }
    (clearance, false)
}

#[test]
fn l_room_sqp_turns_the_inner_corner_without_touching_a_wall() {
    let (clearance, reached) = l_room_run(SolverMode::Sqp);
    assert!(clearance >= -TOL_M, "disc into a wall by {}", -clearance);
    assert!(reached, "goal not reached");
}

#[test]
fn l_room_rti_turns_the_inner_corner_without_touching_a_wall() {
    let (clearance, reached) = l_room_run(SolverMode::Rti);
    assert!(clearance >= -TOL_M, "disc into a wall by {}", -clearance);
    assert!(reached, "goal not reached");
}

/// A corridor `|y| <= 1.2` and a pedestrian walking head-on at y = 0.55, too close to the
/// upper wall for the robot to pass there (its centre would need y >= 1.0 > 0.9), with room
/// below. Under the default CBF no planned state and no executed step may leave `|y| <= 0.9`.
#[test]
fn corridor_head_on_plans_stay_between_the_walls() {
    let s = MpcSettings::default();
    let half = 1.2 - s.robot_radius_m;
    let walls = [
        HalfPlane {
            normal: v(0.0, 1.0),
            offset: half,
        },
        HalfPlane {
            normal: v(0.0, -1.0),
            offset: half,
        },
    ];
    let sc = BenchScene {
        robot_start: [0.0, 0.0, 0.0],
        goal: [16.0, 0.0],
        pedestrians: vec![BenchPedestrian {
            start: [9.0, 0.55],
            velocity: [-1.3, 0.0],
            radius_m: 0.15,
        }],
        sigma0_m: 0.05,
        sigma_rate_along_m_s: 0.1,
        sigma_rate_across_m_s: 0.05,
    };
    let mut mpc = Mpc::new(s.clone()).expect("settings");
    let mut x = State::zeros();
    let mut worst: f64 = 0.0;
    for step in 0..40 {
        let f = sc.forecast(step as f64 * s.dt_s, s.horizon_steps, s.dt_s);
        let req = PlanRequest {
            x0: x,
            goal: v(16.0, 0.0),
            forecast: &f,
            pedestrian_radius_m: &[0.15],
            half_planes: &walls,
            wall_segments: &[],
        };
        let out = mpc.step(&req);
        for p in &out.plan {
            worst = worst.max(p[1].abs() - half);
        }
        assert!(
            out.wall_violation_m <= TOL_M,
            "step {step}: reported {}",
            out.wall_violation_m
        );
        x = rk4_step(&x, &out.input, s.dt_s, &s.bicycle);
        worst = worst.max(x[1].abs() - half);
    }
    assert!(worst <= TOL_M, "a state's disc is {worst} m into a wall");
    assert!(
        x[0] > 9.0,
        "the robot did not pass the pedestrian: x = {}",
        x[0]
    );
}
