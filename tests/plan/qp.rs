//! The QP wrapper's outcomes: clarabel's reduced-accuracy status is not taken as solved.
use clarabel::solver::SolverStatus;
use crowdspec::plan::MpcSettings;
use crowdspec::plan::qp::{Layout, QpOutcome, QpSolver};

/// Sparse-matrix triplets `(row, column, value)`.
type Triplets = Vec<(usize, usize, f64)>;

/// A one-step QP (N = 1, no pedestrians, no walls): `min 0.5 |z|^2 - 20 vx_1 - 5 F`, the
/// dynamics rows `x_1 = 0.4 (F, ddelta)` on `(vx, delta)` (the rest 0), and the planner's
/// input, `vx`, `delta` and slack bounds, with `vx <= 1.5` and `F <= 4` active.
fn one_step_qp() -> (Layout, Triplets, Triplets, Vec<f64>, Vec<f64>) {
    let l = Layout {
        n: 1,
        k: 0,
        h: 0,
        cbf: false,
    };
    let (nv, nr) = (l.num_vars(), l.num_rows());
    let mut a = Vec::new();
    for i in 0..7 {
        a.push((i, l.x(1, i), 1.0));
    }
    a.push((3, l.u(0, 0), -0.4));
    a.push((6, l.u(0, 1), -0.4));
    let mut b = vec![0.0; nr];
    let ub = l.ubound_row(0, 0);
    for (i, (col, sign, lim)) in [
        (l.u(0, 0), 1.0, 4.0),
        (l.u(0, 0), -1.0, 4.0),
        (l.u(0, 1), 1.0, 0.9),
        (l.u(0, 1), -1.0, 0.9),
    ]
    .into_iter()
    .enumerate()
    {
        a.push((ub + i, col, sign));
        b[ub + i] = lim;
    }
    let xb = l.xbound_row(1, 0);
    for (i, (col, sign, lim)) in [
        (l.x(1, 3), 1.0, 1.5),
        (l.x(1, 3), -1.0, 0.0),
        (l.x(1, 6), 1.0, 0.5),
        (l.x(1, 6), -1.0, 0.5),
    ]
    .into_iter()
    .enumerate()
    {
        a.push((xb + i, col, sign));
        b[xb + i] = lim;
    }
    a.push((l.slack_row(1), l.s(1), -1.0));
    let p: Vec<_> = (0..nv).map(|j| (j, j, 1.0)).collect();
    let mut q = vec![0.0; nv];
    q[l.x(1, 3)] = -20.0;
    q[l.u(0, 0)] = -5.0;
    q[l.s(1)] = 1e4;
    (l, a, p, q, b)
}

/// Cut clarabel off after `m` interior-point iterations for every `m` up to 30: where it
/// stops with `AlmostSolved` (reduced tolerances met, the requested ones not), the wrapper
/// reports `AlmostSolved`, never `Solved`; and such an `m` exists.
#[test]
fn almost_solved_is_not_solved() {
    let (l, a, p, q, b) = one_step_qp();
    let mut almost = 0;
    for m in 1..=30 {
        let s = MpcSettings {
            qp_max_iterations: m,
            ..MpcSettings::default()
        };
        let mut qp = QpSolver::new(l, &s, &a, &p, &q, &b).expect("solver");
        let (mut z, mut y) = (Vec::new(), Vec::new());
        let outcome = qp.solve_current(&mut z, &mut y);
        if qp.last_status() == SolverStatus::AlmostSolved {
            almost += 1;
            assert_ne!(outcome, QpOutcome::Solved, "max_iter {m}");
        }
    }
    assert!(almost > 0, "no iteration cap gave AlmostSolved");
}

/// The largest complementarity product `y_r (b_r - A_r z)` over the inequality rows (those
/// after the 7 N dynamics rows).
fn max_product(l: &Layout, a: &Triplets, b: &[f64], z: &[f64], y: &[f64]) -> f64 {
    let mut az = vec![0.0; b.len()];
    for &(r, c, v) in a {
        az[r] += v * z[c];
    }
    (l.num_dyn_rows()..b.len())
        .map(|r| y[r].max(0.0) * (b[r] - az[r]).max(0.0))
        .fold(0.0, f64::max)
}

/// A QP whose objective is of order 1e5 (a large linear price on the force, whose bound is
/// active): with the relative gap tolerance equal to the absolute one (1e-8), clarabel stops
/// on the relative gap and leaves complementarity products far above 1e-8; with the strict
/// relative tolerance the absolute gap decides.
#[test]
fn the_strict_tolerance_bounds_the_complementarity_products_absolutely() {
    let (l, a, p, mut q, b) = one_step_qp();
    q[l.u(0, 0)] = -1e5;
    let s = MpcSettings::default();
    let solve = |gap_rel: f64| {
        let mut qp = QpSolver::new(l, &s, &a, &p, &q, &b).expect("solver");
        assert!(qp.set_tolerances(s.qp_tol_strict, gap_rel));
        let (mut z, mut y) = (Vec::new(), Vec::new());
        assert_eq!(qp.solve_current(&mut z, &mut y), QpOutcome::Solved);
        max_product(&l, &a, &b, &z, &y)
    };
    let loose = solve(s.qp_tol_strict);
    let strict = solve(s.qp_gap_rel_strict);
    // measured: 1.7e-4 and 1.7e-8
    assert!(loose > 1e-5, "the relative gap lets {loose:.3e} stand");
    assert!(strict <= 10.0 * s.qp_tol_strict, "{strict:.3e}");
}
