//! RTI's feedback phase as a parametric QP solve. The preparation solves the QP at the state the
//! last step predicted and factorises the QP's KKT matrix on the rows that solution makes active;
//! the feedback, once the measured state is in the rows' right-hand side, is one solve with that
//! factorisation. Its result is kept only when the active set is still right (no inactive row
//! violated, no active row's multiplier negative): it is then the QP's exact solution at the
//! measured state (a KKT point of a convex QP). Otherwise the QP is solved in full, as before.
//! This is the initial-value embedding of real-time iteration (Diehl, Bock and Schloeder 2005)
//! with the active set kept from the preparation, the first step of qpOASES's online active-set
//! strategy (Ferreau, Bock and Diehl 2008) without its homotopy: when the set changes, clarabel
//! solves the QP instead.

use super::super::qp::Layout;
use super::assemble::Rows;
use super::kkt;
use super::newton::{ACTIVE_MULTIPLIER, ACTIVE_RESIDUAL, Factored};

/// A prepared solution is kept when every inactive row is violated by at most the settings'
/// `kkt_primal_tol` at the feedback's solution (`Parametric::inactive_tol`), and every active
/// inequality row's multiplier is at least minus this times [`kkt::multiplier_scale`].
const NEGATIVE_MULTIPLIER_TOL: f64 = 1e-8;

/// The prepared QP's active rows and its factorised KKT matrix on them.
pub(super) struct Parametric {
    fact: Factored,
    /// Position of row `r` among the active rows (`usize::MAX` when inactive).
    widx: Vec<usize>,
    /// The active rows in order.
    rows: Vec<usize>,
    yscale: f64,
    /// Largest violation of an inactive row the feedback accepts (`kkt_primal_tol`, m).
    inactive_tol: f64,
}

/// Rounds of active-set corrections in the preparation (rows the solve violates enter, rows
/// with a negative multiplier leave), as in the Newton phase's working set.
const PREPARE_ROUNDS: usize = 4;

impl Parametric {
    /// The active set of the prepared solution `(z, y)` of the QP with Hessian `p_trip` (upper
    /// triangle), linear cost `q` and rows `rows`, factorised. The rows the solution makes
    /// active start the set; it is corrected until the solve on it is right at the prepared
    /// right-hand side (an interior-point solution leaves weakly active rows with multipliers
    /// near 0 that a threshold misses). None when that does not settle within
    /// [`PREPARE_ROUNDS`], or the reduced Hessian is not positive definite or the rows dependent
    /// (the factorisation's inertia). `inactive_tol`: see [`Parametric::inactive_tol`].
    pub fn prepare(
        l: &Layout,
        p_trip: &[(usize, usize, f64)],
        q: &[f64],
        rows: &Rows,
        (z, y): (&[f64], &[f64]),
        inactive_tol: f64,
    ) -> Option<Parametric> {
        let (nv, nr, nd) = (l.num_vars(), l.num_rows(), l.num_dyn_rows());
        if z.len() != nv || y.len() != nr {
            return None;
        }
        let az = rows.a_times(z);
        let yscale = kkt::multiplier_scale(l, y);
        let mut in_w: Vec<bool> = (0..nr)
            .map(|r| {
                r < nd || (y[r] > ACTIVE_MULTIPLIER * yscale && rows.b[r] - az[r] < ACTIVE_RESIDUAL)
            })
            .collect();
        let hess: Vec<(usize, usize, f64)> = p_trip
            .iter()
            .map(|&(r, c, v)| (r.min(c), r.max(c), v))
            .collect();
        for _ in 0..PREPARE_ROUNDS {
            let mut p = Parametric::factor(l, &hess, rows, &in_w, yscale)?;
            p.inactive_tol = inactive_tol;
            let (zs, ys) = p.solve(l, q, rows)?;
            let misplaced = p.misplaced(l, rows, &zs, &ys);
            if misplaced.is_empty() {
                return Some(p);
            }
            for r in misplaced {
                in_w[r] = !in_w[r];
            }
        }
        None
    }

    /// The KKT matrix of the QP on the rows `in_w`, factorised.
    fn factor(
        l: &Layout,
        hess: &[(usize, usize, f64)],
        rows: &Rows,
        in_w: &[bool],
        yscale: f64,
    ) -> Option<Parametric> {
        let nv = l.num_vars();
        let mut widx = vec![usize::MAX; in_w.len()];
        let mut members = Vec::new();
        for r in (0..in_w.len()).filter(|&r| in_w[r]) {
            widx[r] = members.len();
            members.push(r);
        }
        let fact = Factored::new(hess, &rows.trip, &widx, nv, nv + members.len())?;
        Some(Parametric {
            fact,
            widx,
            rows: members,
            yscale,
            inactive_tol: 0.0,
        })
    }

    /// The solve on the active set: `(z, y)`, `y` zero off the set.
    fn solve(&mut self, l: &Layout, q: &[f64], rows: &Rows) -> Option<(Vec<f64>, Vec<f64>)> {
        let nv = l.num_vars();
        let mut rhs = vec![0.0; nv + self.rows.len()];
        for j in 0..nv {
            rhs[j] = -q[j];
        }
        for (w, &r) in self.rows.iter().enumerate() {
            rhs[nv + w] = rows.b[r];
        }
        let sol = self.fact.solve(&rhs)?;
        let mut y = vec![0.0; l.num_rows()];
        for (w, &r) in self.rows.iter().enumerate() {
            y[r] = sol[nv + w];
        }
        Some((sol[..nv].to_vec(), y))
    }

    /// The inequality rows on the wrong side: out of the set and violated by more than
    /// [`Parametric::inactive_tol`], or in it with a multiplier below minus [`NEGATIVE_MULTIPLIER_TOL`]
    /// times the multiplier scale.
    fn misplaced(&self, l: &Layout, rows: &Rows, z: &[f64], y: &[f64]) -> Vec<usize> {
        let az = rows.a_times(z);
        (l.num_dyn_rows()..l.num_rows())
            .filter(|&r| {
                if self.widx[r] == usize::MAX {
                    az[r] - rows.b[r] > self.inactive_tol
                } else {
                    y[r] < -NEGATIVE_MULTIPLIER_TOL * self.yscale
                }
            })
            .collect()
    }

    /// The QP's solution `(z, y)` for the linear cost `q` and the rows `rows` (the prepared
    /// matrix, the right-hand side with the measured state) on the prepared active set; none
    /// when the solve fails or the active set is no longer right.
    pub fn feedback(&mut self, l: &Layout, q: &[f64], rows: &Rows) -> Option<(Vec<f64>, Vec<f64>)> {
        let (z, mut y) = self.solve(l, q, rows)?;
        if !self.misplaced(l, rows, &z, &y).is_empty() {
            return None;
        }
        for v in &mut y[l.num_dyn_rows()..] {
            *v = v.max(0.0);
        }
        Some((z, y))
    }
}
