use crowdspec::plan::bench::canonical_scene;
use crowdspec::plan::{Mpc, MpcSettings, PlanRequest, Planner, State};
use crowdspec::scenario::{ConstraintSpec, SolverMode};
use nalgebra::Vector2;

#[test]
fn quick_probe() {
    let c = ConstraintSpec::Cbf { gamma: 0.3 };
    let s = MpcSettings {
        constraint: c.clone(),
        mode: SolverMode::Sqp,
        ..MpcSettings::default()
    };
    let npeds: usize = std::env::var("NPEDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(20);
    let goal: f64 = std::env::var("GOAL")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(18.0);
    let goaly: f64 = std::env::var("GOALY")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    let scene = canonical_scene(npeds, 1);
    let mut mpc = Mpc::new(s.clone()).unwrap();
    let mut x = State::zeros();
    let radii = vec![0.15; npeds];
    for step in 0..8 {
        let f = scene.forecast(step as f64 * 0.4, 12, 0.4);
        let req = PlanRequest {
            x0: x,
            goal: Vector2::new(goal, goaly),
            forecast: &f,
            pedestrian_radius_m: &radii,
            half_planes: &[],
        };
        let out = mpc.step(&req);
        let r = mpc.last_report().unwrap();
        println!(
            "step {step} {:?} it {} cost {:.4} kkt {:?}",
            out.status, out.sqp_iterations, r.cost, r.kkt
        );
        for (k, a) in &r.trace {
            println!(
                "   stat {:.2e} prim {:.2e} compl {:.2e} alpha {a}",
                k.stationarity, k.primal, k.complementarity
            );
        }
        x = crowdspec::plan::dynamics::rk4_step(&x, &out.input, 0.4, &s.bicycle);
    }
}

#[test]
fn quick_loop() {
    use crowdspec::plan::bench::run_episode;
    for c in [
        ConstraintSpec::Hard {
            sigma_multiple: 1.0,
        },
        ConstraintSpec::Chance { delta: 0.05 },
        ConstraintSpec::Cbf { gamma: 0.3 },
    ] {
        for mode in [SolverMode::Sqp, SolverMode::Rti] {
            let s = MpcSettings {
                constraint: c.clone(),
                mode,
                ..MpcSettings::default()
            };
            let scene = canonical_scene(20, 1);
            let e = run_episode(&s, &scene, 75, 0.6, None).unwrap();
            let mut t: Vec<f64> = e.steps.iter().map(|s| s.solve_time_s * 1e3).collect();
            t.sort_by(f64::total_cmp);
            let it: f64 =
                e.steps.iter().map(|s| s.sqp_iterations as f64).sum::<f64>() / e.steps.len() as f64;
            let mut st = std::collections::BTreeMap::new();
            for s in &e.steps {
                *st.entry(format!("{:?}", s.status)).or_insert(0) += 1;
            }
            println!(
                "{c:?} {mode:?}: steps {} goal {} mind {:.3} med {:.2}ms max {:.2} it {:.2} {:?}",
                e.steps.len(),
                e.goal_reached,
                e.min_distance_m,
                t[t.len() / 2],
                t[t.len() - 1],
                it,
                st
            );
        }
    }
}
