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

/// A pedestrian-free closed loop among `segs` from `x0` to within `reach_m` of `goal`, at most
/// `steps` control steps. `clearance(from, states)` measures each plan and each executed step
/// (`from` the state the move starts at); every step must report no wall violation. Returns
/// the smallest clearance measured and whether the goal was reached.
fn drive(
    mode: SolverMode,
    segs: &[Segment],
    x0: State,
    (goal, reach_m): (Vector2<f64>, f64),
    steps: usize,
    clearance: impl Fn(&State, &[State]) -> f64,
) -> (f64, bool) {
    let s = MpcSettings {
        mode,
        ..MpcSettings::default()
    };
    let f = empty_forecast(&s);
    let mut mpc = Mpc::new(s.clone()).expect("settings");
    let mut x = x0;
    let mut worst = f64::INFINITY;
    for _ in 0..steps {
        let req = PlanRequest {
            x0: x,
            goal,
            forecast: &f,
            pedestrian_radius_m: &[],
            half_planes: &[],
            wall_segments: segs,
        };
        let out = mpc.step(&req);
        worst = worst.min(clearance(&x, &out.plan));
        assert!(
            out.wall_violation_m <= TOL_M,
            "reported {}",
            out.wall_violation_m
        );
        let next = rk4_step(&x, &out.input, s.dt_s, &s.bicycle);
        worst = worst.min(clearance(&x, &[next]));
        x = next;
        if (v(x[0], x[1]) - goal).norm() <= reach_m {
            return (worst, true);
        }
    }
    (worst, false)
}

/// Closed loop in the pedestrian-free L-shaped room from (0, 0) to (4, 4). Returns the
/// smallest clearance over every planned and executed state and move (the inner corner is
/// a convex corner a move can cut) and whether the goal was reached.
fn l_room_run(mode: SolverMode) -> (f64, bool) {
    let room = l_room();
    let segs = edges(&room);
    let r = MpcSettings::default().robot_radius_m;
    let clearance = |from: &State, xs: &[State]| {
        room_clearance(&room, xs, r).min(swept_clearance(&segs, from, xs, r))
    };
    drive(
        mode,
        &segs,
        State::zeros(),
        (v(4.0, 4.0), 0.6),
        80,
        clearance,
    )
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

/// The smallest clearance of the robot disc (radius `r`) from `segs` along the straight moves
/// between consecutive positions (negative: the disc overlaps a segment somewhere on a move).
fn swept_clearance(segs: &[Segment], from: &State, xs: &[State], r: f64) -> f64 {
    let mut prev = v(from[0], from[1]);
    let mut worst = f64::INFINITY;
    for x in xs {
        let p = v(x[0], x[1]);
        let mv = Segment { a: prev, b: p };
        for g in segs {
            worst = worst.min(mv.distance_to_segment(g) - r);
        }
        prev = p;
    }
    worst
}

/// The end of a wall, `(-6, 0.5)` to `(2, 0.5)`, with the goal up and round it at `(4, 3)`:
/// the shortest path hugs the wall's end point `(2, 0.5)`. Plans whose rows hold only at the
/// 0.4 s instants put two states on either side of that corner with the move between them
/// cutting it. Returns the smallest clearance along every planned and executed move and
/// whether the goal was reached.
fn wall_end_run(mode: SolverMode) -> (f64, bool) {
    let segs = [Segment {
        a: v(-6.0, 0.5),
        b: v(2.0, 0.5),
    }];
    let r = MpcSettings::default().robot_radius_m;
    let mut x0 = State::zeros();
    x0[1] = -0.2;
    let clearance = |from: &State, xs: &[State]| swept_clearance(&segs, from, xs, r);
    drive(mode, &segs, x0, (v(4.0, 3.0), 0.3), 60, clearance)
}

#[test]
fn sqp_moves_past_a_wall_end_keep_the_disc_clear_between_the_instants() {
    let (clearance, reached) = wall_end_run(SolverMode::Sqp);
    assert!(
        clearance >= -TOL_M,
        "a move cuts the wall's end by {}",
        -clearance
    );
    assert!(reached, "goal not reached");
}

#[test]
fn rti_moves_past_a_wall_end_keep_the_disc_clear_between_the_instants() {
    let (clearance, reached) = wall_end_run(SolverMode::Rti);
    assert!(
        clearance >= -TOL_M,
        "a move cuts the wall's end by {}",
        -clearance
    );
    assert!(reached, "goal not reached");
}

/// The least distance from the move `p_prev -> p` to `g`, by a fine sampling of the move.
fn sampled_move_distance(g: &Segment, p: &Vector2<f64>, p_prev: &Vector2<f64>) -> f64 {
    (0..=20_000)
        .map(|i| {
            let t = i as f64 / 20_000.0;
            g.distance(&(p_prev * (1.0 - t) + p * t))
        })
        .fold(f64::INFINITY, f64::min)
}

/// A segment row is the linearisation of `dist(move, g) >= r` at the move's closest pair:
/// its value is `r - dist(move, g)` (to the sampling's resolution), and its gradient in
/// `(p_prev, p)` is the distance's (central differences), both for a move passing the
/// segment's end (a row inside the move, `0 < t < 1`) and for one whose end is nearest.
#[test]
fn a_segment_row_is_the_distance_of_the_move_and_its_gradient() {
    use crowdspec::plan::problem::segment_row;
    let g = Segment {
        a: v(-6.0, 0.5),
        b: v(2.0, 0.5),
    };
    let r = 0.3;
    let cases = [
        (v(1.8, 0.1), v(2.4, 0.6), true),  // passes the end (2, 0.5)
        (v(0.0, 0.0), v(0.5, 0.1), false), // nearest at p, under the segment
    ];
    for (p_prev, p, inside) in cases {
        let row = segment_row(&g, &p, &p_prev, r, false);
        assert_eq!(row.t < 1.0, inside, "t = {}", row.t);
        let dist = sampled_move_distance(&g, &p, &p_prev);
        assert!((row.value(&p, &p_prev) - (r - dist)).abs() < 1e-6);
        let h = 1e-6;
        for (i, e) in [v(1.0, 0.0), v(0.0, 1.0)].iter().enumerate() {
            let fd_p = (segment_row(&g, &(p + e * h), &p_prev, r, false)
                .value(&(p + e * h), &p_prev)
                - segment_row(&g, &(p - e * h), &p_prev, r, false).value(&(p - e * h), &p_prev))
                / (2.0 * h);
            let fd_prev = (segment_row(&g, &p, &(p_prev + e * h), r, false)
                .value(&p, &(p_prev + e * h))
                - segment_row(&g, &p, &(p_prev - e * h), r, false).value(&p, &(p_prev - e * h)))
                / (2.0 * h);
            assert!((row.normal[i] * row.t - fd_p).abs() < 1e-6, "d/dp{i}");
            assert!(
                (row.normal[i] * (1.0 - row.t) - fd_prev).abs() < 1e-6,
                "d/dp_prev{i}"
            );
        }
    }
}

/// At the first step the move starts at the measured state, which is data: for a robot
/// already closer to a wall's end than the radius, the row of a move passing the end asks
/// for no more than the distance it stands at (a row with `r` would be violated by every
/// plan, the move's start being fixed); later steps keep `r`.
#[test]
fn a_first_step_row_past_a_wall_end_asks_no_more_than_the_start_distance() {
    use crowdspec::plan::problem::segment_row;
    let g = Segment {
        a: v(-6.0, 0.5),
        b: v(2.0, 0.5),
    };
    let (p0, p1) = (v(1.9, 0.3), v(2.5, 0.3)); // p0 0.2 m under the wall, inside r = 0.3
    let d0 = g.distance(&p0);
    let swept = sampled_move_distance(&g, &p1, &p0);
    let first = segment_row(&g, &p1, &p0, 0.3, true);
    assert!(first.t > 0.0 && first.t < 1.0, "t = {}", first.t);
    assert!((first.value(&p1, &p0) - (d0 - swept)).abs() < 1e-6);
    let later = segment_row(&g, &p1, &p0, 0.3, false);
    assert!((later.value(&p1, &p0) - (0.3 - swept)).abs() < 1e-6);
}
