//! The sparse multiple-shooting QP of one SQP iteration, with a fixed sparsity pattern so
//! that one clarabel solver per episode is updated in place (`update_P/q/A/b`).
//!
//! Variables `z = [u_0, x_1, u_1, x_2, .., u_{N-1}, x_N, s_1 .. s_N, w_1 .. w_N]` (`x_0` is
//! fixed and eliminated; `s_k >= 0` is the slack of the collision rows of step `k`, `w_k >= 0`
//! that of its wall rows, present only when there are walls).
//! Rows: `7N` linearised dynamics (zero cone), then in the non-negative cone `K N` collision
//! rows, `H N` wall rows, `4N` input bounds, `4N` bounds on `vx` and `delta`, `N` slack signs,
//! and with walls `N` wall-slack signs.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus, SupportedConeT, ZeroConeT,
};

use super::settings::{MpcSettings, PlanError};

/// Index arithmetic of the QP.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Horizon N.
    pub n: usize,
    /// Collision rows per step (pedestrian slots).
    pub k: usize,
    /// Wall rows per step (fixed half-planes, then segments).
    pub h: usize,
    /// CBF rows couple steps k-1 and k.
    pub cbf: bool,
}

impl Layout {
    /// Whether the wall rows (and so the wall slacks) exist.
    pub fn has_walls(&self) -> bool {
        self.h > 0
    }
    fn wall_slacks(&self) -> usize {
        if self.has_walls() { self.n } else { 0 }
    }
    pub fn num_vars(&self) -> usize {
        10 * self.n + self.wall_slacks()
    }
    /// Column of input component `i` at step `k` (0..N).
    pub fn u(&self, k: usize, i: usize) -> usize {
        9 * k + i
    }
    /// Column of state component `i` at step `k` (1..=N).
    pub fn x(&self, k: usize, i: usize) -> usize {
        9 * (k - 1) + 2 + i
    }
    /// Column of the slack of step `k` (1..=N).
    pub fn s(&self, k: usize) -> usize {
        9 * self.n + k - 1
    }
    /// Column of the wall slack of step `k` (1..=N; only with walls).
    pub fn w(&self, k: usize) -> usize {
        10 * self.n + k - 1
    }
    pub fn num_dyn_rows(&self) -> usize {
        7 * self.n
    }
    pub fn coll_row(&self, k: usize, j: usize) -> usize {
        self.num_dyn_rows() + (k - 1) * self.k + j
    }
    pub fn wall_row(&self, k: usize, h: usize) -> usize {
        self.num_dyn_rows() + self.n * self.k + (k - 1) * self.h + h
    }
    pub fn ubound_row(&self, k: usize, i: usize) -> usize {
        self.num_dyn_rows() + self.n * (self.k + self.h) + 4 * k + i
    }
    pub fn xbound_row(&self, k: usize, i: usize) -> usize {
        self.num_dyn_rows() + self.n * (self.k + self.h + 4) + 4 * (k - 1) + i
    }
    pub fn slack_row(&self, k: usize) -> usize {
        self.num_dyn_rows() + self.n * (self.k + self.h + 8) + k - 1
    }
    /// Row of the sign of the wall slack of step `k` (1..=N; only with walls).
    pub fn wall_slack_row(&self, k: usize) -> usize {
        self.num_dyn_rows() + self.n * (self.k + self.h + 9) + k - 1
    }
    pub fn num_rows(&self) -> usize {
        self.num_dyn_rows() + self.n * (self.k + self.h + 9) + self.wall_slacks()
    }
}

/// A sparse matrix kept as triplets in a fixed order plus the permutation to CSC.
#[derive(Debug, Clone)]
pub struct Pattern {
    pub rows: usize,
    pub cols: usize,
    pub colptr: Vec<usize>,
    pub rowval: Vec<usize>,
    /// Triplet `t` goes to `nzval[perm[t]]`.
    pub perm: Vec<usize>,
    pub nzval: Vec<f64>,
}

impl Pattern {
    /// Build from triplets (no duplicates).
    pub fn from_triplets(rows: usize, cols: usize, trip: &[(usize, usize, f64)]) -> Pattern {
        let mut order: Vec<usize> = (0..trip.len()).collect();
        order.sort_by_key(|&t| (trip[t].1, trip[t].0));
        let mut perm = vec![0; trip.len()];
        let mut rowval = Vec::with_capacity(trip.len());
        let mut nzval = Vec::with_capacity(trip.len());
        let mut colptr = vec![0; cols + 1];
        for (pos, &t) in order.iter().enumerate() {
            perm[t] = pos;
            rowval.push(trip[t].0);
            nzval.push(trip[t].2);
            colptr[trip[t].1 + 1] += 1;
        }
        for c in 0..cols {
            colptr[c + 1] += colptr[c];
        }
        Pattern {
            rows,
            cols,
            colptr,
            rowval,
            perm,
            nzval,
        }
    }

    /// Overwrite the values from triplets in the same order as at construction.
    pub fn set_values(&mut self, trip: &[(usize, usize, f64)]) {
        for (t, &(_, _, v)) in trip.iter().enumerate() {
            self.nzval[self.perm[t]] = v;
        }
    }

    pub fn to_csc(&self) -> CscMatrix<f64> {
        CscMatrix::new(
            self.rows,
            self.cols,
            self.colptr.clone(),
            self.rowval.clone(),
            self.nzval.clone(),
        )
    }

    /// `y = M x`.
    #[allow(clippy::needless_range_loop)]
    pub fn mul(&self, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..self.cols {
            for idx in self.colptr[c]..self.colptr[c + 1] {
                y[self.rowval[idx]] += self.nzval[idx] * x[c];
            }
        }
    }

    /// `y = M^T x`.
    #[allow(clippy::needless_range_loop)]
    pub fn mul_t(&self, x: &[f64], y: &mut [f64]) {
        for c in 0..self.cols {
            let mut acc = 0.0;
            for idx in self.colptr[c]..self.colptr[c + 1] {
                acc += self.nzval[idx] * x[self.rowval[idx]];
            }
            y[c] = acc;
        }
    }

    /// `y = M x` for `M` symmetric stored as its upper triangle.
    #[allow(clippy::needless_range_loop)]
    pub fn mul_sym_upper(&self, x: &[f64], y: &mut [f64]) {
        y.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..self.cols {
            for idx in self.colptr[c]..self.colptr[c + 1] {
                let r = self.rowval[idx];
                let v = self.nzval[idx];
                y[r] += v * x[c];
                if r != c {
                    y[c] += v * x[r];
                }
            }
        }
    }
}

/// What a QP solve returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum QpOutcome {
    Solved,
    /// Clarabel stopped with only its reduced tolerances met (its `AlmostSolved`): the
    /// solution is a usable direction, not a solution to the tolerance asked for.
    AlmostSolved,
    Failed(SolverStatus),
}

/// One clarabel solver with a fixed structure, updated in place between solves.
pub struct QpSolver {
    pub layout: Layout,
    pub a: Pattern,
    pub p: Pattern,
    solver: DefaultSolver<f64>,
    qbuf: Vec<f64>,
    bbuf: Vec<f64>,
    /// The gap (absolute, relative) tolerances now set.
    tol: (f64, f64),
    /// Interior-point iterations over all solves.
    pub ipm_iterations: u64,
    /// Number of solves.
    pub solves: u64,
}

impl std::fmt::Debug for QpSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpSolver")
            .field("layout", &self.layout)
            .finish_non_exhaustive()
    }
}

fn clarabel_settings(s: &MpcSettings) -> Result<DefaultSettings<f64>, PlanError> {
    let tol = match s.mode {
        crate::scenario::SolverMode::Sqp => s.qp_tol,
        crate::scenario::SolverMode::Rti => s.rti_qp_tol,
    };
    DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(s.qp_max_iterations)
        .tol_gap_abs(tol)
        .tol_gap_rel(tol)
        .tol_feas(tol)
        .tol_ktratio(tol)
        .iterative_refinement_enable(false)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_threads(1)
        .build()
        .map_err(|e| PlanError::Solver(e.to_string()))
}

impl QpSolver {
    /// Set up with the first data; later solves only update values.
    pub fn new(
        layout: Layout,
        s: &MpcSettings,
        a_trip: &[(usize, usize, f64)],
        p_trip: &[(usize, usize, f64)],
        q: &[f64],
        b: &[f64],
    ) -> Result<QpSolver, PlanError> {
        let nv = layout.num_vars();
        let m = layout.num_rows();
        let a = Pattern::from_triplets(m, nv, a_trip);
        let p = Pattern::from_triplets(nv, nv, p_trip);
        let cones: [SupportedConeT<f64>; 2] = [
            ZeroConeT(layout.num_dyn_rows()),
            NonnegativeConeT(m - layout.num_dyn_rows()),
        ];
        let solver = DefaultSolver::new(
            &p.to_csc(),
            q,
            &a.to_csc(),
            b,
            &cones,
            clarabel_settings(s)?,
        )
        .map_err(|e| PlanError::Solver(e.to_string()))?;
        if !solver.is_data_update_allowed() {
            return Err(PlanError::Solver(
                "clarabel does not allow data updates with these settings".into(),
            ));
        }
        Ok(QpSolver {
            layout,
            a,
            p,
            solver,
            tol: match s.mode {
                crate::scenario::SolverMode::Sqp => (s.qp_tol, s.qp_tol),
                crate::scenario::SolverMode::Rti => (s.rti_qp_tol, s.rti_qp_tol),
            },
            qbuf: q.to_vec(),
            bbuf: b.to_vec(),
            ipm_iterations: 0,
            solves: 0,
        })
    }

    /// Replace `A`, `q`, `b` (same pattern) and solve. Returns the outcome; the primal and
    /// dual solutions are copied into `z` and `y`.
    pub fn solve(
        &mut self,
        a_trip: &[(usize, usize, f64)],
        p_trip: &[(usize, usize, f64)],
        q: &[f64],
        b: &[f64],
        z: &mut Vec<f64>,
        y: &mut Vec<f64>,
    ) -> QpOutcome {
        self.a.set_values(a_trip);
        self.qbuf.clear();
        self.qbuf.extend_from_slice(q);
        self.bbuf.clear();
        self.bbuf.extend_from_slice(b);
        self.p.set_values(p_trip);
        let upd = self
            .solver
            .update_P(&self.p.nzval)
            .and_then(|_| self.solver.update_A(&self.a.nzval))
            .and_then(|_| self.solver.update_q(&self.qbuf))
            .and_then(|_| self.solver.update_b(&self.bbuf));
        if upd.is_err() {
            return QpOutcome::Failed(SolverStatus::NumericalError);
        }
        self.solve_current(z, y)
    }

    /// Set clarabel's absolute gap, feasibility and KKT-ratio tolerances to `tol` and its
    /// relative gap tolerance to `gap_rel` for the next solves (no-op when unchanged). Returns
    /// false if clarabel rejected the update (the old ones stay). Clarabel stops
    /// when the absolute OR the relative duality gap is below its tolerance, and the QP's
    /// objective carries large constant-like terms (the cost around the reference, the slack
    /// penalties), so a relative gap of `tol` can leave single complementarity products far
    /// above `tol`; a tiny `gap_rel` lets the absolute gap decide.
    pub fn set_tolerances(&mut self, tol: f64, gap_rel: f64) -> bool {
        if self.tol == (tol, gap_rel) {
            return true;
        }
        let mut st = self.solver.settings().clone();
        st.tol_gap_abs = tol;
        st.tol_gap_rel = gap_rel;
        st.tol_feas = tol;
        st.tol_ktratio = tol;
        let ok = self.solver.update_settings(st).is_ok();
        if ok {
            self.tol = (tol, gap_rel);
        }
        ok
    }

    /// Clarabel's status of the last solve.
    pub fn last_status(&self) -> SolverStatus {
        self.solver.solution.status
    }

    /// Solve with the data given at construction.
    pub fn solve_current(&mut self, z: &mut Vec<f64>, y: &mut Vec<f64>) -> QpOutcome {
        self.solver.solve();
        let sol = &self.solver.solution;
        self.ipm_iterations += u64::from(sol.iterations);
        self.solves += 1;
        let finite = sol.x.iter().all(|v| v.is_finite()) && sol.z.iter().all(|v| v.is_finite());
        let outcome = match sol.status {
            SolverStatus::Solved if finite => QpOutcome::Solved,
            SolverStatus::AlmostSolved if finite => QpOutcome::AlmostSolved,
            status => return QpOutcome::Failed(status),
        };
        z.clear();
        z.extend_from_slice(&sol.x);
        y.clear();
        y.extend_from_slice(&sol.z);
        outcome
    }
}
