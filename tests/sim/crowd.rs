//! Known answers for the crowd models (social force, ORCA) and the contact guard.

use crowdspec::sim::crowd::bench::contact_study;
use crowdspec::sim::crowd::{
    Agent, Behavior, OrcaParams, RobotDisc, SocialForceParams, step, tracking_velocity,
    waypoint_velocity,
};
use crowdspec::sim::geometry::Segment;
use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DT: f64 = 0.4;
const SPEED: f64 = 1.3;

fn sf() -> Behavior {
    Behavior::SocialForce(SocialForceParams::default())
}
fn orca() -> Behavior {
    Behavior::Orca(OrcaParams::default())
}

fn walker(b: Behavior, at: Vector2<f64>) -> Agent {
    Agent {
        position: at,
        velocity: Vector2::zeros(),
        radius_m: 0.25,
        preferred_velocity: Vector2::zeros(),
        max_speed_m_s: 2.0,
        behavior: Some(b),
        sees_robot: true,
        avoids_pedestrians: true,
        recorded: None,
    }
}

/// Walk `agents` to `goals` for `steps`; the smallest surface gap between any two agents
/// (and to the robot, if any) at any step.
fn walk(
    agents: &mut [Agent],
    goals: &[Vector2<f64>],
    robot: Option<&RobotDisc>,
    walls: &[Segment],
    steps: usize,
) -> f64 {
    let mut gap = f64::INFINITY;
    for _ in 0..steps {
        for (a, g) in agents.iter_mut().zip(goals) {
            a.preferred_velocity = waypoint_velocity(a.position, *g, SPEED, DT);
        }
        step(agents, robot, walls, DT);
        for i in 0..agents.len() {
            for j in i + 1..agents.len() {
                let d = (agents[i].position - agents[j].position).norm();
                gap = gap.min(d - agents[i].radius_m - agents[j].radius_m);
            }
            if let Some(r) = robot {
                let d = (agents[i].position - r.position).norm();
                gap = gap.min(d - agents[i].radius_m - r.radius_m);
            }
        }
    }
    gap
}

fn head_on(b: Behavior, offset_m: f64) -> (f64, Vec<Agent>) {
    let mut agents = vec![
        walker(b, Vector2::new(-5.0, 0.0)),
        walker(b, Vector2::new(5.0, offset_m)),
    ];
    let goals = [Vector2::new(5.0, 0.0), Vector2::new(-5.0, offset_m)];
    let gap = walk(&mut agents, &goals, None, &[], 60);
    (gap, agents)
}

#[test]
fn two_pedestrians_head_on_pass_without_contact() {
    for (name, b) in [("social force", sf()), ("orca", orca())] {
        for offset in [0.0, 0.05, 0.3] {
            let (gap, agents) = head_on(b, offset);
            assert!(gap >= 0.0, "{name}, offset {offset}: contact, gap {gap}");
            // Both passed and arrived (within 0.1 m of the goal) in 24 s.
            assert!(
                agents[0].position.x > 4.9,
                "{name} {offset}: {:?}",
                agents[0].position
            );
            assert!(
                agents[1].position.x < -4.9,
                "{name} {offset}: {:?}",
                agents[1].position
            );
        }
    }
}

#[test]
fn twenty_orca_agents_swap_across_a_circle_without_overlap() {
    let n = 20;
    let mut agents = Vec::new();
    let mut goals = Vec::new();
    for k in 0..n {
        let a = std::f64::consts::TAU * k as f64 / n as f64;
        let p = Vector2::new(a.cos(), a.sin()) * 6.0;
        agents.push(walker(orca(), p));
        goals.push(-p);
    }
    let gap = walk(&mut agents, &goals, None, &[], 150);
    assert!(gap >= 0.0, "overlap: gap {gap}");
    for (a, g) in agents.iter().zip(&goals) {
        assert!(
            (a.position - g).norm() < 0.1,
            "{:?} not at {g:?}",
            a.position
        );
    }
}

#[test]
fn a_social_force_pedestrian_at_rest_in_an_empty_world_stays_at_rest() {
    let start = Vector2::new(1.25, -3.5);
    let mut agents = vec![walker(sf(), start)];
    for _ in 0..100 {
        step(&mut agents, None, &[], DT);
    }
    assert_eq!(agents[0].position, start);
    assert_eq!(agents[0].velocity, Vector2::zeros());
}

#[test]
fn a_pedestrian_that_sees_the_robot_never_walks_into_it() {
    // 500 seeded draws toward a goal just behind a robot standing still, at 0.8-2.5 m/s
    // (without the guard the social force model overlaps the robot in about a quarter).
    for b in [sf(), orca()] {
        let r = contact_study(b, true, 7, 500, DT);
        assert_eq!(r.in_contact, 0, "{r:?}");
        assert!(r.min_gap_m >= -1e-9, "{r:?}");
        // Not by standing still: nearly every draw gets around the robot to its goal.
        assert!(r.arrived >= 475, "{r:?}");
    }
}

/// The cause of the last hits of a standing robot in reactive HERMES replays (issue 13):
/// a pedestrian walking into the robot from behind was stopped by the guard in exact
/// contact with the robot's position at the start of the step, and the robot's residual
/// drift within that step (10^-12 m toward the pedestrian, the planner's) made the discs
/// overlap by 5 * 10^-13 m, a collision. Here the robot drifts toward a replayed pedestrian
/// whose recording goes through it by a picometre per step (as in the HERMES hits) and by a
/// micrometre (60 um in all, within the guard's 1 mm clearance); contacts are measured as the
/// episode does (discs moving straight within a step). A robot that keeps driving into a
/// pedestrian pinned against it does hit it in the end: that is the robot's motion.
#[test]
fn issue_13_a_drifting_standing_robot_is_not_walked_into() {
    use crowdspec::sim::geometry::first_overlap;
    // The pull of a replay's recording can beat the repulsion of a standing robot (it did
    // in the HERMES hits); with no repulsion at all only the guard keeps it off.
    let pressing = Behavior::SocialForce(SocialForceParams {
        a_m_s2: 0.0,
        ..SocialForceParams::default()
    });
    for b in [pressing, orca()] {
        for drift_m_s in [1e-12 / DT, 1e-6 / DT] {
            let mut robot = RobotDisc {
                position: Vector2::zeros(),
                velocity: Vector2::new(0.0, -drift_m_s),
                radius_m: 0.3,
            };
            // A replayed pedestrian (as a reactive HERMES replay sets it up) whose recording
            // walks up the y axis straight through the robot's back.
            let recorded = |k: usize| Vector2::new(0.0, -3.0 + SPEED * DT * k as f64);
            let mut agents = [walker(b, recorded(0))];
            agents[0].radius_m = 0.15;
            agents[0].max_speed_m_s = 3.0;
            agents[0].avoids_pedestrians = false;
            let sum_r = 0.45;
            let mut closest = f64::INFINITY;
            for k in 0..60 {
                let q = agents[0].position;
                agents[0].preferred_velocity =
                    tracking_velocity(q, recorded(k), recorded(k + 1), DT);
                let (p0, q0) = (robot.position, agents[0].position);
                step(&mut agents, Some(&robot), &[], DT);
                robot.position += robot.velocity * DT;
                let (d0, d1) = (q0 - p0, agents[0].position - robot.position);
                assert_eq!(
                    first_overlap(&d0, &d1, sum_r),
                    None,
                    "{b:?}, drift {drift_m_s} m/s: contact in step {k}"
                );
                closest = closest.min(d1.norm() - sum_r);
            }
            // It did come close: the guard, not a detour far away, kept it off.
            assert!(closest < 0.05, "{b:?}: closest {closest}");
        }
    }
}

#[test]
fn reactive_pedestrians_stay_out_of_walls() {
    // A 2 m corridor along x; pedestrians aim at goals beyond the wall.
    let walls = [
        Segment {
            a: Vector2::new(-20.0, 1.0),
            b: Vector2::new(20.0, 1.0),
        },
        Segment {
            a: Vector2::new(-20.0, -1.0),
            b: Vector2::new(20.0, -1.0),
        },
    ];
    for (name, b) in [("social force", sf()), ("orca", orca())] {
        let mut agents: Vec<Agent> = (0..6)
            .map(|k| walker(b, Vector2::new(k as f64 - 3.0, 0.0)))
            .collect();
        let goals: Vec<Vector2<f64>> = (0..6)
            .map(|k| Vector2::new(3.0 - k as f64, if k % 2 == 0 { 4.0 } else { -4.0 }))
            .collect();
        walk(&mut agents, &goals, None, &walls, 40);
        for a in &agents {
            let clear = walls
                .iter()
                .map(|w| w.distance(&a.position))
                .fold(f64::INFINITY, f64::min);
            assert!(
                clear >= a.radius_m - 1e-9,
                "{name}: {:?} in a wall",
                a.position
            );
        }
    }
}

fn crowd(seed: u64) -> (Vec<Agent>, Vec<Vector2<f64>>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut agents = Vec::new();
    let mut goals = Vec::new();
    for k in 0..30 {
        let b = match k % 3 {
            0 => Some(sf()),
            1 => Some(orca()),
            _ => None,
        };
        let p = Vector2::new(rng.random_range(-5.0..5.0), rng.random_range(-1.2..1.2));
        let mut a = walker(sf(), p);
        a.behavior = b;
        a.velocity = Vector2::new(rng.random_range(-1.0..1.0), 0.0);
        agents.push(a);
        goals.push(Vector2::new(-p.x, p.y));
    }
    (agents, goals)
}

#[test]
fn the_same_inputs_give_the_same_bits() {
    let walls = [Segment {
        a: Vector2::new(-10.0, 1.5),
        b: Vector2::new(10.0, 1.5),
    }];
    let robot = RobotDisc {
        position: Vector2::new(0.0, -0.5),
        velocity: Vector2::new(0.3, 0.1),
        radius_m: 0.3,
    };
    let run = || {
        let (mut agents, goals) = crowd(11);
        walk(&mut agents, &goals, Some(&robot), &walls, 30);
        agents
            .iter()
            .flat_map(|a| [a.position.x, a.position.y, a.velocity.x, a.velocity.y])
            .map(f64::to_bits)
            .collect::<Vec<u64>>()
    };
    let first = run();
    assert_eq!(first, run());
    // And something moved: the comparison is not between two untouched scenes.
    let (start, _) = crowd(11);
    assert_ne!(start[0].position.x.to_bits(), first[0]);
}
