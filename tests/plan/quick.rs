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
    let scene = canonical_scene(20, 1);
    let mut mpc = Mpc::new(s.clone()).unwrap();
    let mut x = State::zeros();
    let radii = vec![0.15; 20];
    for step in 0..12 {
        let f = scene.forecast(step as f64 * 0.4, 12, 0.4);
        let req = PlanRequest {
            x0: x,
            goal: Vector2::new(18.0, 0.0),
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
