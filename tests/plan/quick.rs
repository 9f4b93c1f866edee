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

#[test]
fn quick_ipm() {
    use crowdspec::plan::dynamics::rk4_step_with_jacobians;
    let p = crowdspec::plan::BicycleParams::default();
    let mut mask = [[false; 9]; 7];
    for (i, x) in [
        [0.3, -1.0, 0.7, 1.1, 0.2, 0.3, 0.1],
        [1.0, 2.0, -2.1, 0.4, -0.1, -0.5, -0.3],
    ]
    .iter()
    .enumerate()
    {
        let u = if i == 0 {
            crowdspec::plan::Input::new(1.3, 0.2)
        } else {
            crowdspec::plan::Input::new(-2.0, -0.7)
        };
        let (_, a, b) = rk4_step_with_jacobians(&State::from(*x), &u, 0.4, &p);
        for r in 0..7 {
            for c in 0..9 {
                let v = if c < 7 { a[(r, c)] } else { b[(r, c - 7)] };
                if v != 0.0 {
                    mask[r][c] = true;
                }
            }
        }
    }
    for r in mask {
        println!("{:?}", r.iter().map(|&b| b as u8).collect::<Vec<_>>());
    }
    let s = MpcSettings::default();
    let scene = canonical_scene(20, 1);
    let mut mpc = Mpc::new(s.clone()).unwrap();
    let mut x = State::zeros();
    let radii = vec![0.15; 20];
    for step in 0..30 {
        let f = scene.forecast(step as f64 * 0.4, 12, 0.4);
        let req = PlanRequest {
            x0: x,
            goal: Vector2::new(24.0, 0.0),
            forecast: &f,
            pedestrian_radius_m: &radii,
            half_planes: &[],
        };
        let out = mpc.step(&req);
        x = crowdspec::plan::dynamics::rk4_step(&x, &out.input, 0.4, &s.bicycle);
    }
    let (n, it) = mpc.qp_counters();
    println!(
        "qp solves {n} ipm iterations {it} mean {:.2}",
        it as f64 / n as f64
    );
}

#[test]
fn quick_iters() {
    let s = MpcSettings::default();
    let scene = canonical_scene(20, 1);
    let mut mpc = Mpc::new(s.clone()).unwrap();
    let mut x = State::zeros();
    let radii = vec![0.15; 20];
    for step in 0..56 {
        let f = scene.forecast(step as f64 * 0.4, 12, 0.4);
        let req = PlanRequest {
            x0: x,
            goal: Vector2::new(24.0, 0.0),
            forecast: &f,
            pedestrian_radius_m: &radii,
            half_planes: &[],
        };
        let out = mpc.step(&req);
        let r = mpc.last_report().unwrap();
        if out.sqp_iterations > 3 {
            println!(
                "step {step} {:?} it {} kkt {:.1e} {:.1e} {:.1e} alphas {:?}",
                out.status,
                out.sqp_iterations,
                r.kkt.stationarity,
                r.kkt.primal,
                r.kkt.complementarity,
                r.trace
                    .iter()
                    .map(|t| (t.1 * 100.0).round() / 100.0)
                    .collect::<Vec<_>>()
            );
        } else {
            println!("step {step} it {}", out.sqp_iterations);
        }
        x = crowdspec::plan::dynamics::rk4_step(&x, &out.input, 0.4, &s.bicycle);
    }
}
