//! `replay --export`: the OCP instances of one closed-loop run, in the schema of
//! `bench planner --export` (`book/src/ocp-export.md`).

use std::process::Command;

use crowdspec::plan::export::{EXPORT_SCHEMA_VERSION, OcpExport, OcpInstance};
use crowdspec::plan::{SolveStatus, State, dynamics};

/// A corridor with one oncoming pedestrian (walls: two half-planes; one QP slot).
fn scenario(dir: &std::path::Path) -> String {
    let path = dir.join("head_on.crowd");
    let ped = "  pedestrian oncoming {\n    waypoints [(11.5 m, 0.3 m), (0 m, 0.3 m)]\n    \
               speed 1.2 m/s\n  }\n";
    std::fs::write(&path, crate::lang::scenario_with(ped)).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn replay_exports_every_step_of_the_run_and_each_cost_recomputes() {
    let dir = tempfile::tempdir().unwrap();
    let f = scenario(dir.path());
    let file = dir.path().join("ocp.json");
    let pics = dir.path().join("pics");
    let out = Command::new(env!("CARGO_BIN_EXE_crowdspec"))
        .args(["replay", &f, "--run", "0", "--out"])
        .arg(&pics)
        .arg("--export")
        .arg(&file)
        .output()
        .expect("run crowdspec");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    let steps: usize = stdout
        .lines()
        .find_map(|l| l.trim().strip_prefix("\"steps\": "))
        .and_then(|v| v.trim_end_matches(',').parse().ok())
        .expect("the run's metrics name its steps");
    let text = std::fs::read_to_string(&file).expect("export written");
    let export: OcpExport = serde_json::from_str(&text).expect("the export parses");
    assert_eq!(export.schema_version, EXPORT_SCHEMA_VERSION);
    assert_eq!(export.episodes.len(), 1);
    let ep = &export.episodes[0];
    assert_eq!(ep.name, "s/run0");
    assert_eq!(ep.instances.len(), steps, "one instance per control step");
    let mut with_pedestrian = 0;
    for (i, inst) in ep.instances.iter().enumerate() {
        assert_eq!(inst.step, i);
        assert_eq!(inst.half_planes.len(), 2, "the corridor's walls");
        with_pedestrian += usize::from(!inst.selected.is_empty());
        // serde round trip
        let again: OcpInstance =
            serde_json::from_str(&serde_json::to_string(inst).unwrap()).expect("re-parse");
        assert_eq!(again.solution.states.len(), inst.settings.horizon_steps + 1);
        assert_eq!(again.selected, inst.selected);
        assert_eq!(again.solution.status, inst.solution.status);
        // the exported cost is the objective at the exported states and inputs
        let sol = &inst.solution;
        let c = inst.cost_of(&sol.states, &sol.inputs);
        assert!(
            (c - sol.cost).abs() <= 1e-9 * sol.cost.abs().max(1e-300),
            "step {i}: recomputed {c} vs exported {}",
            sol.cost
        );
        // the defects are those of our RK4 at the exported states
        let s = &inst.settings;
        for (k, d) in sol.defects.iter().enumerate() {
            let x = State::from(sol.states[k]);
            let u = crowdspec::plan::Input::from(sol.inputs[k]);
            let next = dynamics::rk4_step(&x, &u, s.dt_s, &s.bicycle);
            for j in 0..7 {
                assert_eq!(d[j], sol.states[k + 1][j] - next[j], "step {i} defect {k}");
            }
        }
        // what a reference needs: our solve time, the multipliers, the initial guess
        assert!(sol.timing.solve_time_s > 0.0);
        let guess = inst.initial_guess.as_ref().expect("initial guess");
        assert_eq!(guess.inputs.len(), s.horizon_steps);
        if sol.status != SolveStatus::Fallback {
            let m = sol.multipliers.as_ref().expect("multipliers");
            assert_eq!(m.dynamics.len(), s.horizon_steps);
            assert!(m.collision.iter().all(|r| r.len() == inst.selected.len()));
            assert!(m.walls.iter().all(|r| r.len() == 2));
            let y_min = m
                .collision
                .iter()
                .chain(&m.walls)
                .flatten()
                .fold(0.0f64, |a, &b| a.min(b));
            assert!(y_min >= -1e-6, "inequality multipliers are >= 0: {y_min}");
        }
    }
    assert!(with_pedestrian > 0, "the pedestrian was in some QP");
}

#[test]
fn schema_2_instances_still_parse() {
    let dir = tempfile::tempdir().unwrap();
    let f = scenario(dir.path());
    let file = dir.path().join("ocp.json");
    let out = Command::new(env!("CARGO_BIN_EXE_crowdspec"))
        .args(["replay", &f, "--run", "0", "--out"])
        .arg(dir.path().join("pics"))
        .arg("--export")
        .arg(&file)
        .output()
        .expect("run crowdspec");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&file).unwrap()).unwrap();
    // what schema 2 wrote: no timing, multipliers, defects or initial guess
    v["schema_version"] = 2.into();
    for inst in v["episodes"][0]["instances"].as_array_mut().unwrap() {
        inst.as_object_mut().unwrap().remove("initial_guess");
        let sol = inst["solution"].as_object_mut().unwrap();
        for key in ["timing", "multipliers", "defects"] {
            sol.remove(key);
        }
    }
    let old: OcpExport = serde_json::from_value(v).expect("a schema-2 file parses");
    let inst = &old.episodes[0].instances[0];
    assert!(inst.initial_guess.is_none() && inst.solution.multipliers.is_none());
    assert_eq!(inst.solution.timing.solve_time_s, 0.0);
    assert!(inst.solution.defects.is_empty());
}
