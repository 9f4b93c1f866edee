//! Known answers: unit conversion, defaults, minimum runs, sweeps, composition.

use std::f64::consts::PI;

use crowdspec::lang::check::min_runs;
use crowdspec::lang::{CompileOptions, compile_file, compile_str};
use crowdspec::scenario::*;

use super::scenario_with;

fn one(extra: &str) -> ScenarioPlan {
    let text = scenario_with(extra);
    let c = compile_str("t.crowd", &text, &CompileOptions::default())
        .unwrap_or_else(|d| panic!("{}", d.render(false)));
    assert_eq!(c.scenarios.len(), 1);
    c.scenarios.into_iter().next().expect("one")
}

fn fails(extra: &str) -> String {
    let text = scenario_with(extra);
    compile_str("t.crowd", &text, &CompileOptions::default())
        .expect_err("must fail")
        .render(false)
}

#[test]
fn defaults_are_filled_in() {
    let s = one("");
    assert_eq!(s.world.dt_s, 0.4);
    assert_eq!(s.world.time_limit_s, 30.0);
    assert_eq!(s.robot.goal_tolerance_m, 0.6);
    assert_eq!(s.robot.radius_m, 0.3);
    assert_eq!(s.robot.limits, RobotLimits::default());
    assert_eq!(s.planner.weights, Weights::default());
    assert_eq!(s.planner.constraint, ConstraintSpec::Cbf { gamma: 0.3 });
    assert_eq!(s.predictor.kind, PredictorKind::ConstantVelocity);
    assert_eq!(s.predictor.horizon_steps, 12);
    assert_eq!(
        s.runs,
        RunPlan {
            mode: RunMode::Fixed { count: 100 },
            master_seed: 0,
            paired: None
        }
    );
    assert_eq!(s.expectations[0].confidence, 0.95);
    assert!(!s.needs_data);
    assert_eq!(s.language_version, LANGUAGE_VERSION);
}

#[test]
fn degrees_percent_and_compound_units() {
    let text = "crowdspec 1\nscenario s {\n  world {\n    corridor { length 12 m; width 3 m }\n  }\n  robot {\n    start (1 m, 0 m)\n    heading 90 deg\n    goal (11 m, 0 m)\n    limits {\n      max_steer_rate 54 deg/s\n      max_force 3 N\n      mass 7 kg\n    }\n  }\n  noise n {\n    missed_detection 5 percent\n    heading 2 deg\n  }\n  pedestrian p {\n    waypoints [(1 m, 1 m, wait: 1.5 s), (3 m, -1 m)]\n    noise [n]\n  }\n  runs 100\n  confidence 99 percent\n  expect collision below 10 percent\n}\n";
    let c = compile_str("t.crowd", text, &CompileOptions::default())
        .unwrap_or_else(|d| panic!("{}", d.render(false)));
    let s = &c.scenarios[0];
    assert!(
        (match s.robot.start_heading_rad {
            Dist::Fixed { value } => value,
            _ => f64::NAN,
        } - PI / 2.0)
            .abs()
            < 1e-15
    );
    assert!((s.robot.limits.max_steer_rate_rad_s - 0.3 * PI).abs() < 1e-12);
    assert_eq!(s.robot.limits.max_force_n, 3.0);
    assert_eq!(s.robot.limits.mass_kg, 7.0);
    assert!((s.noise[0].missed_detection.unwrap_or(0.0) - 0.05).abs() < 1e-15);
    assert_eq!(s.expectations[0].confidence, 0.99);
    assert!(
        (match s.expectations[0].kind {
            ExpectationKind::CollisionProbability { below, .. } => below,
            _ => 0.0,
        } - 0.1)
            .abs()
            < 1e-15
    );
    let PedestrianSpec::Scripted(p) = &s.pedestrians[0] else {
        panic!("scripted")
    };
    assert_eq!(p.waypoints[0].wait_s, Dist::fixed(1.5));
    assert_eq!(p.waypoints[1].wait_s, Dist::fixed(0.0));
    assert_eq!(p.speed_m_s, Dist::fixed(1.3));
    assert_eq!(p.radius_m, Dist::fixed(0.15));
}

#[test]
fn dimension_errors() {
    // the issue's own examples
    let t = "crowdspec 1\nscenario s {\n  world {\n    corridor { length 12 m; width 3 }\n  }\n  robot { start (1 m, 0 m); goal (11 m, 0 m) }\n  runs 100\n  expect collision below 5 percent\n}\n";
    let d = compile_str("t.crowd", t, &CompileOptions::default())
        .expect_err("width 3")
        .render(false);
    assert!(d.contains("`width` needs a unit"), "{d}");
    let d = fails("  pedestrian p {\n    waypoints [(1 m, 0 m), (2 m, 0 m)]\n    speed 1.2 m\n  }");
    assert!(d.contains("wrong unit for `speed`"), "{d}");
    let d =
        fails("  pedestrian p {\n    waypoints [(1 m, 0 m), (2 m, 0 m)]\n    speed 1.2 m/s^2\n  }");
    assert!(d.contains("an acceleration"), "{d}");
    let d = fails("  confidence 95 m");
    assert!(d.contains("`confidence`"), "{d}");
    // angles are their own dimension
    let d = fails(
        "  noise n {\n    heading 2\n  }\n  pedestrian p {\n    waypoints [(1 m, 0 m), (2 m, 0 m)]\n    noise [n]\n  }",
    );
    assert!(d.contains("needs a unit"), "{d}");
}

#[test]
fn distributions_compile() {
    let s = one(
        "  pedestrian p {\n    waypoints [(uniform(1 m, 2 m), normal(0 m, 0.1 m)), (3 m, 0 m)]\n    speed truncated_normal(1.2 m/s, 0.1 m/s, 0.8 m/s, 1.6 m/s)\n    start_time choice((3, 0 s), (1, 2 s))\n  }",
    );
    let PedestrianSpec::Scripted(p) = &s.pedestrians[0] else {
        panic!("scripted")
    };
    assert_eq!(
        p.waypoints[0].x_m,
        Dist::Uniform {
            low: 1.0,
            high: 2.0
        }
    );
    assert_eq!(
        p.waypoints[0].y_m,
        Dist::Normal {
            mean: 0.0,
            std: 0.1
        }
    );
    assert_eq!(
        p.speed_m_s,
        Dist::TruncatedNormal {
            mean: 1.2,
            std: 0.1,
            low: 0.8,
            high: 1.6
        }
    );
    assert_eq!(
        p.start_time_s,
        Dist::Choice {
            options: vec![
                WeightedValue {
                    weight: 0.75,
                    value: 0.0
                },
                WeightedValue {
                    weight: 0.25,
                    value: 2.0
                }
            ]
        }
    );
}

#[test]
fn minimum_runs_known_answers() {
    let e = |kind, confidence| Expectation {
        id: "x".into(),
        kind,
        confidence,
    };
    // the numbers
    assert_eq!(
        min_runs(&e(
            ExpectationKind::CollisionProbability {
                below: 0.05,
                filter: Default::default()
            },
            0.95
        )),
        59
    );
    assert_eq!(
        min_runs(&e(
            ExpectationKind::CollisionProbability {
                below: 0.01,
                filter: Default::default()
            },
            0.95
        )),
        299
    );
    // ln(0.05)/ln(0.9) = 28.43
    assert_eq!(
        min_runs(&e(ExpectationKind::GoalReached { at_least: 0.9 }, 0.95)),
        29
    );
    // ln(0.01)/ln(0.95) = 89.78
    assert_eq!(
        min_runs(&e(
            ExpectationKind::TimeToGoalQuantile {
                quantile: 0.95,
                at_most_s: 9.0
            },
            0.99
        )),
        90
    );
    // closed form check: with n_min runs and k = 0 the upper bound is below delta, with one fewer it is not
    for (delta, conf) in [(0.05, 0.95), (0.01, 0.95), (0.1, 0.99), (0.2, 0.9)] {
        let n = min_runs(&e(
            ExpectationKind::CollisionProbability {
                below: delta,
                filter: Default::default(),
            },
            conf,
        )) as f64;
        let upper = |n: f64| 1.0 - (1.0 - conf).powf(1.0 / n);
        assert!(
            upper(n) < delta && upper(n - 1.0) >= delta,
            "{delta} {conf} {n}"
        );
    }
    // the compiler enforces it, for sequential plans on their maximum too
    assert!(fails("  override runs 58").contains("extends nothing"));
    let text = scenario_with("").replace("runs 100", "runs 58");
    let d = compile_str("t.crowd", &text, &CompileOptions::default())
        .expect_err("58 < 59")
        .render(false);
    assert!(d.contains("at least 59 are needed"), "{d}");
    // A sequential plan needs the SPRT's minimum (116 for 5 % at 95 %), not the fixed one.
    let text = scenario_with("").replace("runs 100", "runs sequential(max: 100)");
    let d = compile_str("t.crowd", &text, &CompileOptions::default())
        .expect_err("100 < 116")
        .render(false);
    assert!(d.contains("at least 116 are needed"), "{d}");
    let text = scenario_with("").replace("runs 100", "runs sequential(max: 400)");
    let c = compile_str("t.crowd", &text, &CompileOptions::default()).expect("ok");
    assert_eq!(c.scenarios[0].runs.mode, RunMode::Sequential { max: 400 });
}

#[test]
fn sweeps_expand_in_order_with_names() {
    let s = scenario_with(
        "  sweep planner.constraint in [hard, chance(0.05), cbf(gamma: 0.3)]\n  sweep predictor.horizon in [4, 8]",
    );
    let c = compile_str("t.crowd", &s, &CompileOptions::default())
        .unwrap_or_else(|d| panic!("{}", d.render(false)));
    let names: Vec<&str> = c.scenarios.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "s[planner.constraint=hard,predictor.horizon=4]",
            "s[planner.constraint=hard,predictor.horizon=8]",
            "s[planner.constraint=chance(0.05),predictor.horizon=4]",
            "s[planner.constraint=chance(0.05),predictor.horizon=8]",
            "s[planner.constraint=cbf(gamma: 0.3),predictor.horizon=4]",
            "s[planner.constraint=cbf(gamma: 0.3),predictor.horizon=8]",
        ]
    );
    assert_eq!(
        c.scenarios[2].planner.constraint,
        ConstraintSpec::Chance { delta: 0.05 }
    );
    assert_eq!(c.scenarios[3].predictor.horizon_steps, 8);
    assert_eq!(
        c.scenarios[0].planner.constraint,
        ConstraintSpec::Hard {
            sigma_multiple: 1.0
        }
    );
    assert_eq!(
        c.scenarios[5].sweep,
        vec![
            SweepBinding {
                key: "planner.constraint".into(),
                value: "cbf(gamma: 0.3)".into()
            },
            SweepBinding {
                key: "predictor.horizon".into(),
                value: "8".into()
            },
        ]
    );
}

#[test]
fn extends_and_imports_compose() {
    // the shipped files: following extends base.corridor and overrides one expectation
    let c = compile_file(
        std::path::Path::new("scenarios/corridor_following.crowd"),
        &CompileOptions::default(),
    )
    .expect("compiles");
    let s = &c.scenarios[0];
    assert_eq!(s.name, "corridor_following");
    assert_eq!(s.source, "scenarios/corridor_following.crowd");
    assert_eq!(s.runs.mode, RunMode::Fixed { count: 150 });
    assert_eq!(s.noise.len(), 1);
    let t = s
        .expectations
        .iter()
        .find(|e| e.id == "time_to_goal")
        .expect("t2g");
    assert_eq!(
        t.kind,
        ExpectationKind::TimeToGoalQuantile {
            quantile: 0.9,
            at_most_s: 28.0
        }
    );
    assert_eq!(s.expectations.len(), 3);
    // crossing overrides the corridor inside the merged world block, keeping dt
    let c = compile_file(
        std::path::Path::new("scenarios/crossing.crowd"),
        &CompileOptions::default(),
    )
    .expect("compiles");
    let s = &c.scenarios[0];
    assert_eq!(
        s.world.shape,
        WorldShape::Corridor {
            length_m: 12.0,
            width_m: 8.0
        }
    );
    assert_eq!(
        s.predictor.kind,
        PredictorKind::Kalman {
            measurement_noise_m: Some(0.05)
        }
    );
    assert!(s.predictor.stochastic);
    // the base file compiles to no scenario
    let c = compile_file(
        std::path::Path::new("scenarios/base.crowd"),
        &CompileOptions::default(),
    )
    .expect("compiles");
    assert!(c.scenarios.is_empty());
}

#[test]
fn content_hash_is_sha256_of_the_scenarios_json() {
    use sha2::Digest;
    let c = compile_file(
        std::path::Path::new("scenarios/overtaking.crowd"),
        &CompileOptions::default(),
    )
    .expect("compiles");
    let json = serde_json::to_string(&c.scenarios).expect("json");
    assert_eq!(
        c.content_hash,
        hex::encode(sha2::Sha256::digest(json.as_bytes()))
    );
    assert_eq!(c.content_hash.len(), 64);
    // stable across compiles, changes with content
    let c2 = compile_file(
        std::path::Path::new("scenarios/overtaking.crowd"),
        &CompileOptions::default(),
    )
    .expect("compiles");
    assert_eq!(c.content_hash, c2.content_hash);
    let c3 = compile_file(
        std::path::Path::new("scenarios/crossing.crowd"),
        &CompileOptions::default(),
    )
    .expect("compiles");
    assert_ne!(c.content_hash, c3.content_hash);
    // key order of the plan is the declaration order
    let v = serde_json::to_value(&c).expect("value");
    let keys: Vec<&String> = v.as_object().expect("object").keys().collect();
    assert_eq!(keys, ["language_version", "content_hash", "scenarios"]);
}

#[test]
fn data_sources_resolve_against_the_data_directory() {
    let Some(dir) = std::env::var_os("CROWDSPEC_DATA") else {
        println!("note: CROWDSPEC_DATA unset, skipping the data-directory resolution test");
        return;
    };
    let opts = CompileOptions {
        data_dir: Some(dir.into()),
    };
    let c = compile_file(
        std::path::Path::new("scenarios/data/eth_ucy_crowd.crowd"),
        &opts,
    )
    .unwrap_or_else(|d| panic!("{}", d.render(false)));
    let s = &c.scenarios[0];
    assert!(s.needs_data);
    let PedestrianSpec::Replay(r) = &s.pedestrians[0] else {
        panic!("replay")
    };
    assert_eq!(
        r.source,
        DatasetSource::EthUcy {
            scene: "zara1".into(),
            file: "crowds_zara01".into()
        }
    );
    assert_eq!(r.max_count, Some(20));
    let text = std::fs::read_to_string("scenarios/data/eth_ucy_crowd.crowd")
        .expect("read")
        .replace("zara1", "zara2")
        .replace(
            "ethucy(scene: zara2)",
            "ethucy(scene: zara2, file: \"nope\")",
        );
    let d = compile_str("scenarios/data/x.crowd", &text, &opts)
        .expect_err("no such file")
        .render(false);
    assert!(
        d.contains("data file `ethucy/raw/all_data/nope.txt` not found"),
        "{d}"
    );
}

#[test]
fn generic_files_resolve_relative_to_the_scenario_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::create_dir_all(dir.path().join("sub")).expect("mkdir");
    std::fs::write(dir.path().join("sub/peds.txt"), "0 1 0.0 0.0\n").expect("write");
    let text =
        scenario_with("  replay r {\n    source file(\"peds.txt\", dt: 0.4 s, unit: 1 m)\n  }");
    let p = dir.path().join("sub/s.crowd");
    std::fs::write(&p, &text).expect("write");
    let c = compile_file(&p, &CompileOptions::default())
        .unwrap_or_else(|d| panic!("{}", d.render(false)));
    let PedestrianSpec::Replay(r) = &c.scenarios[0].pedestrians[0] else {
        panic!("replay")
    };
    let DatasetSource::Generic { path, dt_s, unit_m } = &r.source else {
        panic!("generic")
    };
    assert!(path.ends_with("sub/peds.txt"), "{path}");
    assert_eq!((*dt_s, *unit_m), (0.4, 1.0));
    assert!(!c.scenarios[0].needs_data);
    // the same text elsewhere does not find it
    let p2 = dir.path().join("s.crowd");
    std::fs::write(&p2, &text).expect("write");
    assert!(compile_file(&p2, &CompileOptions::default()).is_err());
}

/// The kitchen-sink fixture: every construct, with known compiled values.
#[test]
fn every_construct_compiles_to_known_values() {
    let path = std::path::Path::new("tests/lang/fixtures/valid/everything.crowd");
    let c = compile_file(path, &CompileOptions::default())
        .unwrap_or_else(|d| panic!("{}", d.render(false)));
    let names: Vec<&str> = c.scenarios.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names.len(), 5);
    assert_eq!(names[0], "hall_cbf");
    let s = &c.scenarios[0];
    assert_eq!(s.world.dt_s, 0.2);
    assert_eq!(s.world.obstacles.len(), 2);
    assert!(matches!(s.world.shape, WorldShape::Room { ref vertices } if vertices.len() == 4));
    assert_eq!(
        s.robot.start_y_m,
        Dist::Normal {
            mean: 1.0,
            std: 0.05
        }
    );
    assert_eq!(
        s.robot.start_heading_rad,
        Dist::Uniform {
            low: -10f64.to_radians(),
            high: 10f64.to_radians()
        }
    );
    assert!((s.robot.limits.max_steer_rate_rad_s - 45f64.to_radians()).abs() < 1e-15);
    assert_eq!(s.robot.limits.max_reverse_speed_m_s, 0.2);
    assert_eq!(s.noise.len(), 2);
    assert_eq!(s.noise[0].heading_rad, Some(Dist::fixed(3f64.to_radians())));
    assert_eq!(s.noise[1].missed_detection, Some(0.01));
    let PedestrianSpec::Scripted(g) = &s.pedestrians[0] else {
        panic!("scripted")
    };
    assert_eq!((g.count, g.spacing_m), (3, [0.0, 0.8]));
    assert_eq!(
        g.waypoints[1].wait_s,
        Dist::Uniform {
            low: 0.0,
            high: 2.0
        }
    );
    assert_eq!(g.noise, ["walk", "eyes"]);
    let PedestrianSpec::Replay(r) = &s.pedestrians[1] else {
        panic!("replay")
    };
    assert_eq!(r.offset_m, [2.0, 2.0]);
    assert_eq!(r.window_duration_s, 8.0);
    assert!(
        matches!(&r.source, DatasetSource::Generic { path, .. } if path == "tests/lang/fixtures/valid/peds.txt")
    );
    assert_eq!(
        s.predictor,
        PredictorSpec {
            kind: PredictorKind::Kalman {
                measurement_noise_m: None
            },
            stochastic: false,
            horizon_steps: 8,
            calibrated: false
        }
    );
    // the base's chance(2 percent) is overridden inside the merged planner block
    assert_eq!(s.planner.constraint, ConstraintSpec::Cbf { gamma: 0.5 });
    assert_eq!(s.planner.mode, SolverMode::Rti);
    assert_eq!(s.planner.weights.r, [0.02, 0.02]);
    assert_eq!(s.planner.weights.terminal_scale, 5.0);
    assert_eq!(
        s.runs,
        RunPlan {
            mode: RunMode::Sequential { max: 500 },
            master_seed: u64::MAX,
            paired: None
        }
    );
    assert_eq!(s.assumptions.len(), 3);
    let conf: Vec<f64> = s.expectations.iter().map(|e| e.confidence).collect();
    assert_eq!(conf, [0.99, 0.9, 0.9, 0.9]);
    assert_eq!(
        s.expectations[2].kind,
        ExpectationKind::MinDistance {
            distance_m: 0.1,
            fraction: 0.9
        }
    );
    // the sweep over a labelled entry's field
    let f = &c.scenarios[4];
    let PedestrianSpec::Scripted(g) = &f.pedestrians[0] else {
        panic!("scripted")
    };
    assert_eq!(
        g.speed_m_s,
        Dist::Uniform {
            low: 1.0,
            high: 1.5
        }
    );
    assert_eq!(f.planner.constraint, ConstraintSpec::Cbf { gamma: 1.0 });
    assert_eq!(
        c.scenarios[1].planner.constraint,
        ConstraintSpec::Hard {
            sigma_multiple: 2.0
        }
    );
    assert_eq!(
        f.description.as_deref(),
        Some("The hall under two constraints and two pedestrian speeds.")
    );
    let json = serde_json::to_string_pretty(&c).expect("json");
    insta::assert_snapshot!("everything_plan", json);
}

/// Leave-one-scene-out: replaying an ETH/UCY scene with an ensemble trained for another split
/// (whose training data holds that scene) is refused at the `source`; its own scene is fine.
#[test]
fn an_ensemble_replayed_on_a_scene_it_was_trained_on_is_refused() {
    let data = tempfile::tempdir().expect("tempdir");
    let all = data.path().join("ethucy/raw/all_data");
    std::fs::create_dir_all(&all).expect("mkdir");
    for f in ["biwi_hotel", "crowds_zara01"] {
        std::fs::write(all.join(format!("{f}.txt")), "0\t1\t0.0\t0.0\n").expect("write");
    }
    // the shipped zara1 model's metadata (the check reads only `model.json`)
    let model = tempfile::tempdir().expect("tempdir");
    std::fs::copy("models/zara1/model.json", model.path().join("model.json")).expect("copy");
    let opts = CompileOptions {
        data_dir: Some(data.path().to_path_buf()),
    };
    let text = |scene: &str| {
        scenario_with(&format!(
            "  replay crowd {{\n    source ethucy(scene: {scene})\n  }}\n  predictor {{\n    kind ensemble(model: \"{}\")\n  }}",
            model.path().display()
        ))
    };
    compile_str("s.crowd", &text("zara1"), &opts)
        .unwrap_or_else(|d| panic!("its own scene: {}", d.render(false)));
    let d = compile_str("s.crowd", &text("hotel"), &opts)
        .expect_err("hotel is in the zara1 split's training data");
    assert_eq!(d.iter().count(), 1);
    let x = d.iter().next().expect("one");
    assert!(
        x.message
            .contains("was trained for split `zara1`, whose training data holds the `hotel` scene"),
        "{}",
        x.message
    );
    assert_eq!(x.line, 13, "at the source");
}

#[test]
fn pedestrian_behaviours_compile_with_their_defaults_and_values() {
    use crowdspec::sim::crowd::{OrcaParams, SocialForceParams};
    let s = one(
        "  pedestrian a {\n    waypoints [(10 m, 0.5 m), (0 m, 0.5 m)]\n    behavior social_force {\n      tau 0.4 s\n      anisotropy uniform(0.2, 0.5)\n    }\n  }\n  pedestrian b {\n    waypoints [(10 m, -0.5 m), (0 m, -0.5 m)]\n    behavior orca\n    sees_robot false\n  }\n  pedestrian c {\n    waypoints [(10 m, 1 m), (0 m, 1 m)]\n    behavior scripted\n  }",
    );
    let behaviour = |i: usize| match &s.pedestrians[i] {
        PedestrianSpec::Scripted(p) => p.behavior.clone(),
        other => panic!("{other:?}"),
    };
    let d = SocialForceParams::default();
    let Behavior::Reactive(a) = behaviour(0) else {
        panic!("a is reactive")
    };
    assert!(a.sees_robot && a.avoids_pedestrians);
    assert_eq!(
        a.model,
        CrowdModel::SocialForce {
            tau_s: Dist::fixed(0.4),
            a_m_s2: Dist::fixed(d.a_m_s2),
            b_m: Dist::fixed(d.b_m),
            lambda: Dist::Uniform {
                low: 0.2,
                high: 0.5
            },
            wall_a_m_s2: Dist::fixed(d.wall_a_m_s2),
            wall_b_m: Dist::fixed(d.wall_b_m),
        }
    );
    let o = OrcaParams::default();
    let Behavior::Reactive(b) = behaviour(1) else {
        panic!("b is reactive")
    };
    assert!(!b.sees_robot);
    assert_eq!(
        b.model,
        CrowdModel::Orca {
            time_horizon_s: Dist::fixed(o.time_horizon_s),
            wall_time_horizon_s: Dist::fixed(o.wall_time_horizon_s),
            neighbour_distance_m: Dist::fixed(o.neighbour_distance_m),
        }
    );
    assert_eq!(behaviour(2), Behavior::Scripted);
}

#[test]
fn kalman_measurement_noise_is_a_non_negative_length() {
    let s = one("  predictor {\n    kind kalman(measurement_noise: 0.05 m)\n  }");
    assert_eq!(
        s.predictor.kind,
        PredictorKind::Kalman {
            measurement_noise_m: Some(0.05)
        }
    );
    let e = fails("  predictor {\n    kind kalman(measurement_noise: -1 m)\n  }");
    assert!(e.contains("must be at least 0 m"), "{e}");
    let e = fails("  predictor {\n    kind kalman(measurement_noise: 2 s)\n  }");
    assert!(e.contains("measurement_noise"), "{e}");
    let e = fails("  predictor {\n    kind kalman(noise: 1 m)\n  }");
    assert!(e.contains("unknown argument `noise` of `kalman`"), "{e}");
}

#[test]
fn behaviour_mistakes_are_located_errors_with_hints() {
    let e = fails(
        "  pedestrian a {\n    waypoints [(10 m, 0 m), (0 m, 0 m)]\n    behavior social_forc\n  }",
    );
    assert!(
        e.contains("unknown pedestrian behaviour `social_forc`"),
        "{e}"
    );
    assert!(e.contains("social_force"), "{e}");
    let e = fails(
        "  pedestrian a {\n    waypoints [(10 m, 0 m), (0 m, 0 m)]\n    sees_robot true\n  }",
    );
    assert!(
        e.contains("`sees_robot` needs a reactive pedestrian"),
        "{e}"
    );
    let e = fails(
        "  pedestrian a {\n    waypoints [(10 m, 0 m), (0 m, 0 m)]\n    behavior social_force { anisotropy 1.5 }\n  }",
    );
    assert!(e.contains("`anisotropy` must lie in [0, 1]"), "{e}");
    let e = fails(
        "  pedestrian a {\n    waypoints [(10 m, 0 m), (0 m, 0 m)]\n    behavior orca { time_horizon -1 s }\n  }",
    );
    assert!(e.contains("time_horizon"), "{e}");
    let e = fails(
        "  pedestrian a {\n    waypoints [(10 m, 0 m), (0 m, 0 m)]\n    behavior social_force { tau 0.5 m }\n  }",
    );
    assert!(e.contains("tau"), "{e}");
    let e = fails(
        "  pedestrian a {\n    waypoints [(10 m, 0 m), (0 m, 0 m)]\n    behavior orca { wobble 1 }\n  }",
    );
    assert!(e.contains("wobble"), "{e}");
}

#[test]
fn collision_expectations_name_a_kind_and_a_cause() {
    let s = one(
        "  expect collision(with: wall) below 5 percent\n  expect collision(by: robot) below 6 percent\n  expect collision(with: pedestrian, by: pedestrian) below 7 percent",
    );
    let ids: Vec<&str> = s.expectations.iter().map(|x| x.id.as_str()).collect();
    assert_eq!(
        ids,
        [
            "collision",
            "collision_with_wall",
            "collision_by_robot",
            "collision_with_pedestrian_by_pedestrian"
        ]
    );
    assert_eq!(
        s.expectations[1].kind,
        ExpectationKind::CollisionProbability {
            below: 0.05,
            filter: CollisionFilter {
                with: Some(CollisionWith::Wall),
                by: None
            }
        }
    );
    let e = fails("  expect collision(with: walls) below 1 percent");
    assert!(
        e.contains("unknown `with` value") && e.contains("wall"),
        "{e}"
    );
    let e = fails("  expect collision(with: wall, by: pedestrian) below 1 percent");
    assert!(e.contains("a wall collision is always the robot's"), "{e}");
    let e = fails("  expect collision() below 1 percent");
    assert!(e.contains("names no kind of collision"), "{e}");
    let e = fails(
        "  expect collision(by: robot) below 1 percent\n  expect collision(by: robot) below 2 percent",
    );
    assert!(e.contains("duplicate `expect collision(by: robot)`"), "{e}");
}

/// `window_start` counts from the recording's first frame: a window that starts past its
/// last frame is an error at the value, and `react` needs two frames of one pedestrian.
#[test]
fn replay_windows_and_react_are_checked_against_the_recording() {
    let dir = tempfile::tempdir().expect("tempdir");
    // Frames 100 .. 120, 0.4 s per 10-frame grid step: 0.8 s from its first frame to its last.
    std::fs::write(
        dir.path().join("peds.txt"),
        "100 1 0.0 0.0\n110 1 0.4 0.0\n120 1 0.8 0.0\n",
    )
    .expect("write");
    std::fs::write(dir.path().join("one.txt"), "0 1 0.0 0.0\n0 2 1.0 0.0\n").expect("write");
    let compile = |body: &str| {
        let p = dir.path().join("s.crowd");
        std::fs::write(&p, scenario_with(body)).expect("write");
        compile_file(&p, &CompileOptions::default())
    };
    let ok = "  replay r {\n    source file(\"peds.txt\", dt: 0.4 s)\n    window_start 0.5 s\n    react social_force\n    avoid_pedestrians true\n  }";
    let c = compile(ok).unwrap_or_else(|d| panic!("{}", d.render(false)));
    let PedestrianSpec::Replay(r) = &c.scenarios[0].pedestrians[0] else {
        panic!("replay")
    };
    let Behavior::Reactive(re) = &r.behavior else {
        panic!("reactive")
    };
    assert!(re.sees_robot && re.avoids_pedestrians);
    let e = compile("  replay r {\n    source file(\"peds.txt\", dt: 0.4 s)\n    window_start uniform(2 s, 3 s)\n  }")
        .expect_err("past the end")
        .render(false);
    assert!(
        e.contains("`window_start` lies past the end of the recording (0.8 s"),
        "{e}"
    );
    let e = compile("  replay r {\n    source file(\"one.txt\", dt: 0.4 s)\n    react orca\n  }")
        .expect_err("one frame")
        .render(false);
    assert!(
        e.contains("`react` needs a recording with at least two frames"),
        "{e}"
    );
    let e =
        compile("  replay r {\n    source file(\"peds.txt\", dt: 0.4 s)\n    react scripted\n  }")
            .expect_err("scripted is no reaction")
            .render(false);
    assert!(e.contains("unknown pedestrian behaviour `scripted`"), "{e}");
    let e = compile(
        "  replay r {\n    source file(\"peds.txt\", dt: 0.4 s)\n    avoid_pedestrians true\n  }",
    )
    .expect_err("plain replay")
    .render(false);
    assert!(
        e.contains("`avoid_pedestrians` needs a reactive pedestrian"),
        "{e}"
    );
}

/// Each malformed sweep is reported at its place with its own message, and nothing expands.
#[test]
fn malformed_sweeps_are_located_errors() {
    let cases = [
        (
            "  sweep planner.horizon in []",
            "a sweep needs at least one value",
            "[]",
        ),
        ("  sweep planner.horizon in 4", "malformed sweep", "sweep"),
        ("  sweep planner.horizon [4, 8]", "malformed sweep", "sweep"),
        ("  sweep 3 in [4, 8]", "malformed sweep", "sweep"),
        (
            "  sweep world in [4]",
            "`world` is a block; sweep one of its entries",
            "sweep",
        ),
        (
            "  sweep runs.count in [4]",
            "`runs` has no block to sweep into",
            "sweep",
        ),
    ];
    for (extra, msg, at) in cases {
        let text = scenario_with(extra);
        let d = compile_str("t.crowd", &text, &CompileOptions::default())
            .expect_err(extra)
            .render(false);
        assert!(d.contains(msg), "{extra}: {d}");
        let col = text.lines().nth(11).and_then(|l| l.find(at)).expect(at) + 1;
        assert!(
            d.contains(&format!("t.crowd:12:{col}")),
            "{extra} at {col}: {d}"
        );
    }
}
