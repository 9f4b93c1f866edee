//! Converged SQP against an independent NLP solver on a tiny problem: single shooting over the
//! six inputs, augmented Lagrangian for every constraint, BFGS with central-difference gradients
//! for the inner problems, solved to high accuracy. The costs must agree to 1e-4 relative.
use crowdspec::plan::dynamics::rk4_step;
use crowdspec::plan::{BicycleParams, Input, Mpc, MpcSettings, PlanRequest, Planner, State};
use crowdspec::predict::Forecast;
use crowdspec::scenario::ConstraintSpec;
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

const N: usize = 3;
const DT: f64 = 0.4;
const PED: [f64; 2] = [1.0, 0.2];
const RADIUS: f64 = 0.45; // r_robot + a0, zero covariance

fn x0() -> State {
    State::from([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
}

fn rollout(u: &[f64], p: &BicycleParams) -> Vec<State> {
    let mut xs = vec![x0()];
    for k in 0..N {
        let next = rk4_step(&xs[k], &Input::new(u[2 * k], u[2 * k + 1]), DT, p);
        xs.push(next);
    }
    xs
}

/// The study's cost written out independently: sum_k (x_k - xr)'Q(x_k - xr) + terminal P = 10 Q,
/// u'Ru + (u_k - u_{k-1})'S(u_k - u_{k-1}) with u_{-1} = 0.
fn cost(u: &[f64], p: &BicycleParams) -> f64 {
    let q = [2.0, 2.0, 1.0, 1.0, 1.0, 1e-5, 1e-5];
    let xr = [4.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let xs = rollout(u, p);
    let mut c = 0.0;
    for (k, x) in xs.iter().enumerate() {
        let scale = if k == N { 10.0 } else { 1.0 };
        for i in 0..7 {
            c += scale * q[i] * (x[i] - xr[i]).powi(2);
        }
    }
    let mut prev = [0.0, 0.0];
    for k in 0..N {
        for i in 0..2 {
            let v = u[2 * k + i];
            c += 0.01 * v * v + 1.0 * (v - prev[i]).powi(2);
            prev[i] = v;
        }
    }
    c
}

/// Every constraint as c_i(u) >= 0.
fn constraints(u: &[f64], p: &BicycleParams) -> Vec<f64> {
    let xs = rollout(u, p);
    let mut c = Vec::new();
    for x in xs.iter().skip(1) {
        let d = Vector2::new(x[0] - PED[0], x[1] - PED[1]).norm();
        c.push(d - RADIUS);
        c.push(1.5 - x[3]);
        c.push(x[3]);
        c.push(0.5 - x[6]);
        c.push(0.5 + x[6]);
    }
    for k in 0..N {
        c.push(4.0 - u[2 * k]);
        c.push(4.0 + u[2 * k]);
        c.push(0.3 * std::f64::consts::PI - u[2 * k + 1]);
        c.push(0.3 * std::f64::consts::PI + u[2 * k + 1]);
    }
    c
}

fn augmented(u: &[f64], lam: &[f64], rho: f64, p: &BicycleParams) -> f64 {
    let mut v = cost(u, p);
    for (ci, li) in constraints(u, p).iter().zip(lam) {
        let t = (li - rho * ci).max(0.0);
        v += (t * t - li * li) / (2.0 * rho);
    }
    v
}

fn grad(f: &dyn Fn(&[f64]) -> f64, u: &[f64]) -> DVector<f64> {
    let h = 1e-7;
    DVector::from_fn(u.len(), |i, _| {
        let mut a = u.to_vec();
        let mut b = u.to_vec();
        a[i] += h;
        b[i] -= h;
        (f(&a) - f(&b)) / (2.0 * h)
    })
}

fn bfgs(f: &dyn Fn(&[f64]) -> f64, u0: &[f64]) -> Vec<f64> {
    let n = u0.len();
    let mut u = DVector::from_column_slice(u0);
    let mut hinv = DMatrix::<f64>::identity(n, n) * 0.01;
    let mut g = grad(f, u.as_slice());
    for _ in 0..500 {
        if g.norm() < 1e-9 {
            break;
        }
        let d = -(&hinv * &g);
        let f0 = f(u.as_slice());
        let slope = g.dot(&d);
        let d = if slope >= 0.0 { -g.clone() * 0.01 } else { d };
        let slope = g.dot(&d);
        let mut a = 1.0;
        let mut un = &u + &d * a;
        while f(un.as_slice()) > f0 + 1e-4 * a * slope && a > 1e-12 {
            a *= 0.5;
            un = &u + &d * a;
        }
        let gn = grad(f, un.as_slice());
        let s = &un - &u;
        let y = &gn - &g;
        let sy = s.dot(&y);
        if sy > 1e-14 {
            let rho = 1.0 / sy;
            let i = DMatrix::<f64>::identity(n, n);
            let left = &i - (&s * y.transpose()) * rho;
            let right = &i - (&y * s.transpose()) * rho;
            hinv = &left * &hinv * &right + (&s * s.transpose()) * rho;
        }
        u = un;
        g = gn;
    }
    u.as_slice().to_vec()
}

fn reference_solution(p: &BicycleParams) -> (Vec<f64>, f64) {
    let mut u = vec![0.0; 2 * N];
    let mut lam = vec![0.0; constraints(&u, p).len()];
    let mut rho = 10.0;
    for _ in 0..40 {
        let l = lam.clone();
        u = bfgs(&|v: &[f64]| augmented(v, &l, rho, p), &u);
        let c = constraints(&u, p);
        for (li, ci) in lam.iter_mut().zip(&c) {
            *li = (*li - rho * ci).max(0.0);
        }
        let viol = c.iter().map(|v| (-v).max(0.0)).fold(0.0, f64::max);
        if viol < 1e-10 && rho > 1e4 {
            break;
        }
        rho = (rho * 3.0).min(1e7);
    }
    let c = cost(&u, p);
    (u, c)
}

#[test]
fn converged_sqp_matches_independent_nlp_solver() {
    let s = MpcSettings {
        horizon_steps: N,
        constraint: ConstraintSpec::Hard {
            sigma_multiple: 1.0,
        },
        max_pedestrians: 1,
        kkt_stationarity_tol: 1e-9,
        kkt_primal_tol: 1e-10,
        kkt_complementarity_tol: 1e-10,
        qp_tol: 1e-10,
        max_sqp_iterations: 200,
        heading_reference_radius_m: 0.0,
        ..MpcSettings::default()
    };
    let p = s.bicycle.clone();
    let (u_ref, c_ref) = reference_solution(&p);
    let viol = constraints(&u_ref, &p)
        .iter()
        .map(|v| (-v).max(0.0))
        .fold(0.0, f64::max);
    assert!(viol < 1e-6, "reference infeasible by {viol}");
    // the collision constraint is active at the reference: the problem is a real NLP
    let dmin = constraints(&u_ref, &p)
        .iter()
        .step_by(5)
        .cloned()
        .fold(f64::INFINITY, f64::min);
    assert!(dmin < 1e-4, "collision constraint not active ({dmin})");

    let forecast = Forecast::new(
        DT,
        N,
        vec![7],
        vec![Vector2::new(PED[0], PED[1]); N],
        vec![Matrix2::zeros(); N],
    );
    let mut mpc = Mpc::new(s).expect("settings");
    let req = PlanRequest {
        x0: x0(),
        goal: Vector2::new(4.0, 0.0),
        forecast: &forecast,
        pedestrian_radius_m: &[0.15],
        half_planes: &[],
        wall_segments: &[],
    };
    let _ = mpc.step(&req);
    let rep = mpc.last_report().expect("report");
    assert!(rep.converged, "SQP did not converge: {:?}", rep.kkt);
    let us: Vec<f64> = rep.iterate.us.iter().flat_map(|u| [u[0], u[1]]).collect();
    let c_sqp = cost(&us, &p);
    assert!(
        (rep.cost - c_sqp).abs() <= 1e-9 * c_sqp.abs(),
        "cost bookkeeping {} vs {}",
        rep.cost,
        c_sqp
    );
    let rel = (c_sqp - c_ref).abs() / c_ref.abs();
    assert!(
        rel < 1e-4,
        "SQP cost {c_sqp} vs reference {c_ref} (relative {rel:.2e}); u_sqp {us:?} u_ref {u_ref:?}"
    );
}
