//! Episodes and scene sampling: known answers and invariants.

use crowdspec::scenario::{Assumption, Dist, PedestrianSpec};
use crowdspec::sim::{EndReason, run_episode, sample_scene};
use nalgebra::Vector2;

use super::doubles::prepared;

#[test]
fn scenes_depend_only_on_the_run_index() {
    let p = prepared("s", 10, 3, 0.8);
    let a = sample_scene(&p.plan, &p.replay, 4).unwrap();
    let b = sample_scene(&p.plan, &p.replay, 4).unwrap();
    let c = sample_scene(&p.plan, &p.replay, 5).unwrap();
    assert_eq!(a, b);
    assert_ne!(a, c);
    // The group of two crossers keeps its spacing at entry (same waypoints, offset by 1 m),
    // up to the initial-position noise (std 0.2 m per axis).
    let crossers: Vec<_> = a
        .pedestrians
        .iter()
        .filter(|p| p.group == "crossers")
        .collect();
    assert_eq!(crossers.len(), 2);
    assert_eq!(crossers[0].first_step, crossers[1].first_step);
    let d = crossers[1].positions[0] - crossers[0].positions[0];
    assert!((d.x - 1.0).abs() < 1.5, "{d:?}");
}

#[test]
fn assumptions_redraw_and_are_then_satisfied() {
    let mut p = prepared("s", 10, 3, 0.8);
    // The oncoming pedestrian enters near (11.5, 0.2) with 0.2 m of position noise, about
    // 0.55 m from the goal at (11, 0): demanding 0.6 m rejects a good share of the draws.
    p.plan.assumptions = vec![Assumption::MinGoalClearance { distance_m: 0.6 }];
    let goal = Vector2::new(11.0, 0.0);
    let mut redrawn = 0;
    for run in 0..20 {
        let s = sample_scene(&p.plan, &p.replay, run).unwrap();
        if s.attempts > 1 {
            redrawn += 1;
        }
        for ped in &s.pedestrians {
            assert!((ped.positions[0] - goal).norm() >= 0.6);
        }
    }
    assert!(redrawn > 0, "the assumption rejected some draws");
    // An impossible assumption is an error, never an endless loop or a silent accept.
    p.plan.assumptions = vec![Assumption::MinGoalClearance { distance_m: 1e9 }];
    let err = run_episode(&p.plan, &p.replay, &p.stack, 0, None).unwrap_err();
    assert!(err.to_string().contains("rejected"), "{err}");
}

#[test]
fn an_empty_corridor_is_driven_straight_to_the_goal() {
    let mut p = prepared("empty", 1, 3, 0.8);
    p.plan.pedestrians.clear();
    p.plan.robot.start_y_m = Dist::fixed(0.0);
    let m = run_episode(&p.plan, &p.replay, &p.stack, 0, None).unwrap();
    assert_eq!(m.end, EndReason::Goal);
    assert!(m.goal_reached && !m.collision && m.success);
    assert_eq!(m.min_distance_m, None);
    // Start at x = 0.5, goal at 11 with 0.6 m tolerance: the straight line is 9.9 m.
    assert!(
        m.path_length_m >= 9.9 - 1e-9 && m.path_length_m < 10.5,
        "{}",
        m.path_length_m
    );
    let t = m.time_to_goal_s.unwrap();
    assert!((t - f64::from(m.steps) * 0.4).abs() < 1e-9);
    // The corridor is 3 m wide; driving down the middle keeps 1.2 m from each wall.
    assert!((m.min_wall_clearance_m.unwrap() - 1.2).abs() < 1e-6);
}

#[test]
fn a_pedestrian_standing_on_the_path_is_a_collision() {
    let mut p = prepared("wall", 1, 3, 0.0);
    p.plan.assumptions.clear();
    p.plan.noise.clear();
    p.plan.robot.start_y_m = Dist::fixed(0.0);
    p.plan.pedestrians.truncate(1);
    if let PedestrianSpec::Scripted(s) = &mut p.plan.pedestrians[0] {
        s.noise.clear();
        s.start_time_s = Dist::fixed(0.0);
        // Stands at x = 5 for 100 s.
        s.waypoints.truncate(1);
        s.waypoints[0].x_m = Dist::fixed(5.0);
        s.waypoints[0].y_m = Dist::fixed(0.0);
        s.waypoints[0].wait_s = Dist::fixed(100.0);
    }
    let m = run_episode(&p.plan, &p.replay, &p.stack, 0, None).unwrap();
    assert_eq!(m.end, EndReason::Collision);
    assert!(m.collision && !m.goal_reached && !m.success);
    assert!(m.min_distance_m.unwrap() < 0.0);
    assert!(m.time_below_safety_s > 0.0 && m.time_intimate_s >= m.time_below_safety_s);
    assert!(m.time_personal_s >= m.time_intimate_s);
}

/// The verdicts are conditional on the assumptions, and every output says so: the scene
/// acceptance rate counts every draw, including the 1000 of a run that errored because no
/// draw was accepted; below the documented level it is a warning in the text and JUnit.
#[test]
fn acceptance_rate_counts_every_draw_and_warns_when_low() {
    use crowdspec::report::{JunitOptions, check_text, junit};
    use crowdspec::verify::result::LOW_ACCEPTANCE_RATE;
    use crowdspec::verify::{CheckOptions, CheckOutput, check};
    let run = |p: crowdspec::verify::Prepared| match check(&[p], &CheckOptions::default()).unwrap()
    {
        CheckOutput::Complete(r) => r,
        CheckOutput::Shard { .. } => unreachable!(),
    };
    let mut p = prepared("cond", 12, 3, 0.8);
    p.plan.assumptions = vec![Assumption::MinGoalClearance { distance_m: 0.6 }];
    let r = run(p);
    let m = &r.scenarios[0].metrics;
    assert_eq!(m.scenes_accepted, 12);
    assert!(
        m.scene_draws > 12,
        "some draws were rejected: {}",
        m.scene_draws
    );
    assert_eq!(m.acceptance_rate, 12.0 / m.scene_draws as f64);
    assert!(check_text(&r, false).contains("verdicts conditional on the assumptions"));
    // Every draw rejected: each run errors after 1000 draws, and the rate says 0 of 3000.
    let mut p = prepared("never", 3, 3, 0.8);
    p.plan.assumptions = vec![Assumption::MinGoalClearance { distance_m: 1e9 }];
    let r = run(p);
    let s = &r.scenarios[0];
    assert_eq!(
        (s.metrics.scenes_accepted, s.metrics.scene_draws),
        (0, 3000)
    );
    assert!(s.metrics.acceptance_rate < LOW_ACCEPTANCE_RATE);
    assert_eq!(s.warnings.len(), 1, "{:?}", s.warnings);
    let text = check_text(&r, false);
    assert!(
        text.contains("WARNING: the assumptions accepted only 0 of 3000"),
        "{text}"
    );
    let xml = junit(&r, JunitOptions::default());
    assert!(
        xml.contains("<system-err>WARNING: the assumptions accepted only 0 of 3000"),
        "{xml}"
    );
    assert!(xml.contains("<property name=\"scene_acceptance\" value=\"0.000\"/>"));
}
