//! The simulated world: wall and obstacle collisions with known answers (a robot driven
//! into each kind of wall by a fixed input), who caused a pedestrian collision, reactive
//! pedestrians in the episode loop, and replay windows.

use std::sync::Arc;

use crowdspec::plan::{Input, PlanRequest, Planner, SolveStatus, StepOutcome};
use crowdspec::scenario::*;
use crowdspec::sim::sample::{DataTrack, TrackSet};
use crowdspec::sim::{EndReason, EpisodeMetrics, ReplayData, Stack, run_episode};

use super::doubles::{Cv, prepared, unicycle};

/// Drives at a fixed acceleration and turn rate, whatever it sees (unicycle inputs).
struct Fixed(Input);

impl Planner for Fixed {
    fn step(&mut self, r: &PlanRequest<'_>) -> StepOutcome {
        StepOutcome {
            input: self.0,
            status: SolveStatus::Solved,
            sqp_iterations: 1,
            solve_time_s: 1e-6,
            feedback_time_s: 1e-6,
            qp_time_s: 0.0,
            plan: vec![r.x0],
            violations: vec![],
            wall_violation_m: 0.0,
            unsolved: None,
        }
    }
}

fn fixed_stack(acc: f64, turn: f64) -> Stack {
    Stack {
        predictor: Arc::new(Cv),
        planner: Arc::new(move || Ok(Box::new(Fixed(Input::new(acc, turn))) as Box<dyn Planner>)),
        dynamics: Arc::new(unicycle),
    }
}

/// The doubles' corridor plan without pedestrians, noise or assumptions, the robot at
/// `start` heading `heading`.
fn empty_plan(shape: WorldShape, start: [f64; 2], heading: f64, goal: [f64; 2]) -> ScenarioPlan {
    let mut p = prepared("world", 1, 1, 0.8).plan;
    p.world.shape = shape;
    p.pedestrians.clear();
    p.noise.clear();
    p.assumptions.clear();
    p.robot.start_x_m = Dist::fixed(start[0]);
    p.robot.start_y_m = Dist::fixed(start[1]);
    p.robot.start_heading_rad = Dist::fixed(heading);
    p.robot.goal_x_m = Dist::fixed(goal[0]);
    p.robot.goal_y_m = Dist::fixed(goal[1]);
    p
}

fn run(plan: &ScenarioPlan, stack: &Stack, replay: &ReplayData, index: u32) -> EpisodeMetrics {
    run_episode(plan, replay, stack, index, None).expect("episode runs")
}

fn assert_wall_collision(m: &EpisodeMetrics, what: &str) {
    assert_eq!(m.end, EndReason::Collision, "{what}: {m:?}");
    assert!(m.collision && !m.goal_reached, "{what}");
    assert_eq!(m.collision_with, Some(CollisionWith::Wall), "{what}");
    assert_eq!(m.collision_by, Some(CollisionBy::Robot), "{what}");
    assert_eq!(m.collision_pedestrian, None, "{what}");
}

const CORRIDOR: WorldShape = WorldShape::Corridor {
    length_m: 12.0,
    width_m: 3.0,
};

#[test]
fn driving_into_a_corridor_wall_is_a_wall_collision() {
    // Heading straight up at the wall y = 1.5 from y = 0: the disc (r = 0.3) touches it once
    // the centre passes y = 1.2, i.e. after 1.2 m.
    let p = empty_plan(
        CORRIDOR,
        [5.0, 0.0],
        std::f64::consts::FRAC_PI_2,
        [11.0, 0.0],
    );
    let m = run(&p, &fixed_stack(1.0, 0.0), &ReplayData::new(), 0);
    assert_wall_collision(&m, "corridor");
    // Unicycle: v = 0.4, 0.8, 1.2 m/s over 0.4 s steps -> y = 0.16, 0.48, 0.96, 1.44: the
    // contact is inside the fourth step, so the episode ends after 4 steps.
    assert_eq!(m.steps, 4);
    assert!(m.min_wall_clearance_m.unwrap() < 0.0);
    // Driving along the middle of the corridor is not a collision (clearance 1.2 m).
    let p = empty_plan(CORRIDOR, [1.0, 0.0], 0.0, [11.0, 0.0]);
    let m = run(&p, &fixed_stack(0.5, 0.0), &ReplayData::new(), 0);
    assert!(!m.collision, "{m:?}");
    assert!((m.min_wall_clearance_m.unwrap() - 1.2).abs() < 1e-9);
}

#[test]
fn leaving_a_room_is_a_wall_collision() {
    let room = WorldShape::Room {
        vertices: vec![[0.0, 0.0], [6.0, 0.0], [6.0, 4.0], [0.0, 4.0]],
    };
    // Heading -x from (2, 2): the disc touches the edge x = 0 when the centre passes 0.3.
    let p = empty_plan(room, [2.0, 2.0], std::f64::consts::PI, [5.0, 2.0]);
    let m = run(&p, &fixed_stack(1.0, 0.0), &ReplayData::new(), 0);
    assert_wall_collision(&m, "room");
}

#[test]
fn hitting_an_obstacle_segment_or_polygon_is_a_wall_collision() {
    let segment = Obstacle::Segment {
        a: [4.0, -1.0],
        b: [4.0, 1.0],
    };
    let polygon = Obstacle::Polygon {
        vertices: vec![[4.0, -0.5], [5.0, -0.5], [5.0, 0.5], [4.0, 0.5]],
    };
    for (what, o) in [("segment", segment), ("polygon", polygon)] {
        let mut p = empty_plan(CORRIDOR, [1.0, 0.0], 0.0, [11.0, 0.0]);
        p.world.obstacles = vec![o];
        let m = run(&p, &fixed_stack(1.0, 0.0), &ReplayData::new(), 0);
        assert_wall_collision(&m, what);
    }
}

#[test]
fn a_thin_wall_crossed_between_two_steps_is_still_a_collision() {
    // dt = 2 s at 1.2 m/s: the centre jumps 2.4 m per step, from one side of a zero-thickness
    // segment to the other without any step position near it.
    let mut p = empty_plan(CORRIDOR, [1.0, 0.0], 0.0, [11.0, 0.0]);
    p.world.dt_s = 2.0;
    p.world.obstacles = vec![Obstacle::Segment {
        a: [3.9, -1.0],
        b: [3.9, 1.0],
    }];
    let m = run(&p, &fixed_stack(1.0, 0.0), &ReplayData::new(), 0);
    assert_wall_collision(&m, "tunnelling");
    // and the recorded clearance is measured along the move, not only at the step positions
    let c = m.min_wall_clearance_m.expect("a clearance");
    assert!(
        c <= -0.3,
        "the disc's centre crossed the wall: clearance {c}"
    );
}

#[test]
fn segment_distances_are_known_answers() {
    use crowdspec::sim::geometry::Segment;
    use nalgebra::Vector2;
    let s = |a: [f64; 2], b: [f64; 2]| Segment {
        a: Vector2::new(a[0], a[1]),
        b: Vector2::new(b[0], b[1]),
    };
    let wall = s([0.0, 0.0], [0.0, 4.0]);
    // crossing: 0; parallel at 0.5 m: 0.5; past the wall's end, diagonally: 0.5 * sqrt(2)
    assert_eq!(wall.distance_to_segment(&s([-1.0, 1.0], [1.0, 1.0])), 0.0);
    assert!((wall.distance_to_segment(&s([0.5, 1.0], [0.5, 3.0])) - 0.5).abs() < 1e-12);
    let beyond = wall.distance_to_segment(&s([0.5, 4.5], [0.5, 6.0]));
    assert!((beyond - 0.5f64.hypot(0.5)).abs() < 1e-12, "{beyond}");
    // a move that passes the wall's end: its closest point to the wall is the end (0, 4), 1 / sqrt(5) away
    let corner = wall.distance_to_segment(&s([-1.0, 5.0], [1.0, 4.0]));
    let expect = s([-1.0, 5.0], [1.0, 4.0]).distance(&wall.b);
    assert!(
        (corner - expect).abs() < 1e-12 && expect < 0.5,
        "{corner} {expect}"
    );
}

fn standing_pedestrian(at: [f64; 2], start_time: f64, to: [f64; 2], speed: f64) -> PedestrianSpec {
    let wp = |x: f64, y: f64, wait: f64| Waypoint {
        x_m: Dist::fixed(x),
        y_m: Dist::fixed(y),
        wait_s: Dist::fixed(wait),
    };
    PedestrianSpec::Scripted(ScriptedPedestrians {
        name: "p".into(),
        count: 1,
        spacing_m: [0.0, 0.0],
        radius_m: Dist::fixed(0.15),
        start_time_s: Dist::fixed(start_time),
        speed_m_s: Dist::fixed(speed),
        // It stays at its last waypoint for the rest of any episode.
        waypoints: vec![wp(at[0], at[1], 0.0), wp(to[0], to[1], 100.0)],
        noise: vec![],
        behavior: Behavior::Scripted,
    })
}

#[test]
fn collisions_are_attributed_to_who_moved_into_whom() {
    // The robot drives into a pedestrian standing still (walking at 0.05 m/s, the slowest
    // a script allows, away from the robot): the robot's fault.
    let mut p = empty_plan(CORRIDOR, [1.0, 0.0], 0.0, [11.0, 0.0]);
    p.pedestrians = vec![standing_pedestrian([4.0, 0.0], 0.0, [4.0, 0.05], 0.05)];
    let m = run(&p, &fixed_stack(1.0, 0.0), &ReplayData::new(), 0);
    assert_eq!(m.collision_with, Some(CollisionWith::Pedestrian), "{m:?}");
    assert_eq!(m.collision_by, Some(CollisionBy::Robot));
    assert_eq!(m.collision_pedestrian, Some(0));
    // A pedestrian walks into a standing robot from behind: the pedestrian's fault.
    let mut p = empty_plan(CORRIDOR, [5.0, 0.0], 0.0, [11.0, 0.0]);
    p.pedestrians = vec![standing_pedestrian([1.0, 0.0], 0.0, [9.0, 0.0], 1.2)];
    let m = run(&p, &fixed_stack(0.0, 0.0), &ReplayData::new(), 0);
    assert_eq!(m.collision_with, Some(CollisionWith::Pedestrian), "{m:?}");
    assert_eq!(m.collision_by, Some(CollisionBy::Pedestrian));
}

#[test]
fn collision_expectations_count_their_kind_only() {
    let wall = EpisodeMetrics {
        collision: true,
        collision_with: Some(CollisionWith::Wall),
        collision_by: Some(CollisionBy::Robot),
        ..run(
            &empty_plan(CORRIDOR, [1.0, 0.0], 0.0, [11.0, 0.0]),
            &fixed_stack(0.0, 0.0),
            &ReplayData::new(),
            0,
        )
    };
    let f = |with, by| CollisionFilter { with, by };
    assert!(wall.collided(&CollisionFilter::default()));
    assert!(wall.collided(&f(Some(CollisionWith::Wall), None)));
    assert!(!wall.collided(&f(Some(CollisionWith::Pedestrian), None)));
    assert!(wall.collided(&f(None, Some(CollisionBy::Robot))));
    assert!(!wall.collided(&f(None, Some(CollisionBy::Pedestrian))));
    let clear = EpisodeMetrics {
        collision: false,
        collision_with: None,
        collision_by: None,
        ..wall.clone()
    };
    assert!(!clear.collided(&CollisionFilter::default()));
}

fn reactive(model: CrowdModel, sees_robot: bool) -> Behavior {
    Behavior::Reactive(Reaction {
        model,
        sees_robot,
        avoids_pedestrians: true,
    })
}

fn social_force() -> CrowdModel {
    match crowdspec::verify::bench::default_behavior("social_force") {
        Some(Behavior::Reactive(r)) => r.model,
        other => panic!("{other:?}"),
    }
}

fn orca() -> CrowdModel {
    match crowdspec::verify::bench::default_behavior("orca") {
        Some(Behavior::Reactive(r)) => r.model,
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_pedestrian_that_sees_the_robot_never_walks_into_it_standing_still() {
    // Open space; the robot stands at the origin; a pedestrian walks from a random point on
    // a 6 m circle through the robot's position to the opposite point. Over 60 seeded runs
    // and both models it never touches the robot; a blind one walks right into it.
    for model in [social_force(), orca()] {
        let mut p = empty_plan(WorldShape::Open, [0.0, 0.0], 0.0, [50.0, 0.0]);
        p.world.time_limit_s = 12.0;
        let u = |lo: f64, hi: f64| Dist::Uniform { low: lo, high: hi };
        let mut ped = standing_pedestrian([-6.0, 0.0], 0.0, [6.0, 0.0], 1.3);
        if let PedestrianSpec::Scripted(s) = &mut ped {
            s.waypoints[0].y_m = u(-0.2, 0.2);
            s.waypoints[1].y_m = u(-0.2, 0.2);
            s.speed_m_s = u(0.8, 1.5);
            s.behavior = reactive(model.clone(), true);
        }
        p.pedestrians = vec![ped.clone()];
        let stack = fixed_stack(0.0, 0.0);
        for i in 0..60 {
            let m = run(&p, &stack, &ReplayData::new(), i);
            assert!(!m.collision, "{model:?} run {i}: {m:?}");
        }
        if let PedestrianSpec::Scripted(s) = &mut ped {
            s.behavior = reactive(model.clone(), false);
            s.waypoints[0].y_m = Dist::fixed(0.0);
            s.waypoints[1].y_m = Dist::fixed(0.0);
        }
        p.pedestrians = vec![ped];
        let m = run(&p, &stack, &ReplayData::new(), 0);
        assert_eq!(
            m.collision_by,
            Some(CollisionBy::Pedestrian),
            "blind {model:?}"
        );
    }
}

fn one_track_replay(start_step: usize, steps: usize) -> (ReplayData, ReplayPedestrians) {
    let set = TrackSet {
        dt_s: 0.4,
        tracks: vec![DataTrack {
            id: 7,
            start_step,
            positions: (0..steps).map(|k| [20.0 - 0.5 * k as f64, 0.0]).collect(),
        }],
    };
    let mut replay = ReplayData::new();
    replay.insert(0, Arc::new(set));
    let spec = ReplayPedestrians {
        name: "rec".into(),
        source: DatasetSource::Hermes {
            file: "synthetic".into(),
        },
        window_start_s: Dist::fixed(0.0),
        window_duration_s: 10.0,
        max_count: None,
        offset_m: [0.0, 0.0],
        radius_m: Dist::fixed(0.15),
        noise: vec![],
        behavior: Behavior::Scripted,
    };
    (replay, spec)
}

#[test]
fn window_start_counts_from_the_recordings_first_frame() {
    // The only track starts at data step 100 (40 s after frame 0): a window starting at 0 s
    // holds it from its first position on.
    let (replay, spec) = one_track_replay(100, 30);
    let mut p = empty_plan(WorldShape::Open, [0.0, 5.0], 0.0, [50.0, 5.0]);
    p.pedestrians = vec![PedestrianSpec::Replay(spec)];
    let scene = crowdspec::sim::sample_scene(&p, &replay, 0).unwrap();
    assert_eq!(scene.pedestrians.len(), 1);
    assert_eq!(scene.pedestrians[0].first_step, 0);
    assert!((scene.pedestrians[0].positions[0].x - 20.0).abs() < 1e-12);
}

#[test]
fn a_window_without_pedestrians_is_a_run_error_naming_it() {
    let (replay, mut spec) = one_track_replay(0, 30);
    // The recording spans 0 .. 11.6 s; a window from 20 s holds nobody.
    spec.window_start_s = Dist::fixed(20.0);
    let mut p = empty_plan(WorldShape::Open, [0.0, 5.0], 0.0, [50.0, 5.0]);
    p.pedestrians = vec![PedestrianSpec::Replay(spec)];
    let e = run_episode(&p, &replay, &fixed_stack(0.0, 0.0), 0, None).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("hermes/synthetic"), "{msg}");
    assert!(msg.contains("holds no pedestrian"), "{msg}");
    assert!(msg.contains("11.6 s"), "{msg}");
}

#[test]
fn a_reactive_replay_without_a_robot_nearby_follows_its_recording() {
    // The robot stands 5 m to the side of the recorded walk: a reactive replay reproduces it.
    let (replay, mut spec) = one_track_replay(0, 30);
    spec.behavior = Behavior::Reactive(Reaction {
        model: social_force(),
        sees_robot: true,
        avoids_pedestrians: false,
    });
    let mut p = empty_plan(WorldShape::Open, [10.0, 5.0], 0.0, [50.0, 5.0]);
    p.pedestrians = vec![PedestrianSpec::Replay(spec)];
    let stack = fixed_stack(0.0, 0.0);
    let mut trace = crowdspec::sim::Trace::default();
    let m = run_episode(&p, &replay, &stack, 0, Some(&mut trace)).unwrap();
    assert!(!m.collision);
    let mut worst: f64 = 0.0;
    for (k, peds) in trace.pedestrians.iter().enumerate() {
        for (_, q, _) in peds {
            let recorded = 20.0 - 0.5 * k as f64;
            worst = worst.max((q.x - recorded).abs().max(q.y.abs()));
        }
    }
    assert!(
        worst < 0.10,
        "largest displacement from the recording {worst} m"
    );
}

/// The route round a wall's end (`Walls::route_goal`), known answers in HERMES's corridor
/// (walls x = 0 and x = 3 from y = -5 to 5, waypoints 0.55 m beyond and beside each end):
/// from outside the left wall, with the line to the goal crossing it, the first waypoint is
/// the one beyond the wall's top end on the robot's side, (-0.55, 5.55); with the line clear
/// (from above the wall's end) and inside the corridor the goal itself; in a corridor, whose
/// walls are half-planes, always the goal; and the goal when no route exists (a goal inside a
/// closed box).
#[test]
fn a_goal_behind_a_wall_is_steered_at_round_the_walls_end() {
    use crowdspec::sim::geometry::Walls;
    use nalgebra::Vector2;
    let wall = |x: f64| Obstacle::Segment {
        a: [x, -5.0],
        b: [x, 5.0],
    };
    let world = |obstacles: Vec<Obstacle>, shape: WorldShape| World {
        shape,
        obstacles,
        dt_s: 0.4,
        time_limit_s: 30.0,
    };
    let w = Walls::new(&world(vec![wall(0.0), wall(3.0)], WorldShape::Open), 0.25);
    let goal = Vector2::new(1.5, 4.0);
    let c = 0.55;
    let first = w.route_goal(Vector2::new(-1.0, 3.0), goal, c);
    assert!(
        (first - Vector2::new(-0.55, 5.55)).norm() < 1e-12,
        "{first}"
    );
    // a start further down the wall: still round the top end (shorter than the bottom one)
    let low = w.route_goal(Vector2::new(-1.0, -1.0), goal, c);
    assert!((low - Vector2::new(-0.55, 5.55)).norm() < 1e-12, "{low}");
    // near the bottom end the bottom route is shorter, and the line to the waypoint on the far
    // side, (0.55, -5.55), already clears the end (it crosses x = 0 at y = -5.18)
    let bottom = w.route_goal(Vector2::new(-1.0, -4.5), Vector2::new(1.5, -3.0), c);
    assert!(
        (bottom - Vector2::new(0.55, -5.55)).norm() < 1e-12,
        "{bottom}"
    );
    for p in [Vector2::new(-1.0, 6.0), Vector2::new(1.0, -4.0)] {
        assert_eq!(w.route_goal(p, goal, c), goal, "visible from {p}");
    }
    let corridor = Walls::new(&world(vec![], CORRIDOR), 0.25);
    assert_eq!(corridor.route_goal(Vector2::new(1.0, 0.5), goal, c), goal);
    let boxed = Walls::new(
        &world(
            vec![Obstacle::Polygon {
                vertices: vec![[1.0, 3.0], [2.0, 3.0], [2.0, 5.0], [1.0, 5.0]],
            }],
            WorldShape::Open,
        ),
        0.25,
    );
    assert_eq!(
        boxed.route_goal(Vector2::new(-1.0, 4.0), goal, c),
        goal,
        "no route into a box"
    );
}

/// The shipped scene `scenarios/world/behind_wall.crowd`: a robot starting behind the left
/// wall of HERMES's corridor reaches the goal inside it in every run of both modes (before the
/// route, 0 of 30 did: the plans stayed in front of the wall), with no wall collision.
#[test]
fn a_robot_behind_a_walls_end_goes_round_it_in_both_modes() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_crowdspec"))
        .args(["check", "--format", "json"])
        .arg(root.join("scenarios/world/behind_wall.crowd"))
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let cells = r["scenarios"].as_array().expect("scenarios");
    assert_eq!(cells.len(), 2);
    for s in cells {
        let m = &s["metrics"];
        assert_eq!(m["goal_rate"].as_f64(), Some(1.0), "{}", s["name"]);
        assert_eq!(m["collisions_wall"].as_u64(), Some(0), "{}", s["name"]);
    }
}
