//! The active-set Newton step: an equality-constrained QP with the exact, unprojected Hessian
//! of the Lagrangian on a working set `W` of rows,
//! `[H A_W'; A_W 0] [d; y_W] = [-grad f; b_W - A_W z]`, solved by a sparse LDL'
//! factorisation (clarabel's QDLDL, static regularisation 1e-8, iterative refinement against
//! the unregularised matrix).

use clarabel::algebra::CscMatrix;
use clarabel::qdldl::{QDLDLFactorisation, QDLDLSettingsBuilder};

use super::super::problem::Problem;
use super::super::qp::{Layout, Pattern};
use super::super::settings::MpcSettings;
use super::assemble::{Rows, nonlinear_rows};
use super::hessian::{Block, RawBlock, block_triplets};
use super::iterate::Iterate;
use super::kkt;

/// Active-set Newton attempts per control step, and rejected attempts after which a control
/// step goes on with QPs only.
pub(super) const MAX_NEWTON_TRIES: u32 = 10;
pub(super) const MAX_NEWTON_REJECTS: u32 = 2;
/// Working-set corrections within one active-set Newton attempt.
const NEWTON_WORKING_SET_ROUNDS: usize = 4;
/// A row the last QP made active enters the first working set when its multiplier exceeds
/// this times [`kkt::multiplier_scale`] and its residual is below [`ACTIVE_RESIDUAL`] (m).
/// (Before, the scale was `1 + |y|_inf`, about 1e4 from the slack signs: 1e-2 absolute.)
pub(super) const ACTIVE_MULTIPLIER: f64 = 1e-6;
pub(super) const ACTIVE_RESIDUAL: f64 = 1e-4;
/// A working row leaves when its new multiplier is below minus this times
/// [`kkt::multiplier_scale`].
const LEAVING_MULTIPLIER: f64 = 1e-8;

/// Triplets of a symmetric matrix's upper triangle.
type Triplets = Vec<(usize, usize, f64)>;

/// What a Newton attempt works on: the current iterate and its QP data.
pub(super) struct NewtonInput<'a> {
    pub s: &'a MpcSettings,
    pub l: &'a Layout,
    pub prob: &'a Problem,
    pub it: &'a Iterate,
    pub slots: &'a [usize],
    pub cost_p: &'a Pattern,
    pub q: &'a [f64],
    /// Constraint rows assembled at `z`.
    pub rows: &'a Rows,
    pub z: &'a [f64],
    /// The last multipliers (all rows).
    pub y: &'a [f64],
    /// The exact stage blocks of the Hessian at `z`.
    pub raw: &'a [RawBlock],
}

/// The exact Hessian's upper triangle (rows <= columns), or none when an entry is not finite.
fn exact_hessian(s: &MpcSettings, l: &Layout, raw: &[RawBlock]) -> Option<Triplets> {
    let blocks: Vec<Block> = raw.iter().map(|b| b.0).collect();
    let hess: Triplets = block_triplets(s, l, &blocks)
        .into_iter()
        .map(|(r, c, v)| (r.min(c), r.max(c), v))
        .collect();
    hess.iter().all(|e| e.2.is_finite()).then_some(hess)
}

/// `A v` from the triplets (in triplet order).
fn a_mul(trip: &[(usize, usize, f64)], nr: usize, v: &[f64]) -> Vec<f64> {
    let mut av = vec![0.0; nr];
    for &(r, c, x) in trip {
        av[r] += x * v[c];
    }
    av
}

/// The factorised KKT matrix of one working set, with its unregularised upper triangle.
pub(super) struct Factored {
    exact: Triplets,
    fact: QDLDLFactorisation,
}

impl Factored {
    /// Build and factorise; none unless the inertia shows the reduced Hessian positive definite.
    pub(super) fn new(
        hess: &[(usize, usize, f64)],
        trip: &[(usize, usize, f64)],
        widx: &[usize],
        nv: usize,
        dim: usize,
    ) -> Option<Self> {
        let mut exact = hess.to_vec();
        for &(r, c, v) in trip {
            if widx[r] != usize::MAX {
                exact.push((c, nv + widx[r], v));
            }
        }
        let mut ii: Vec<usize> = exact.iter().map(|e| e.0).collect();
        let mut jj: Vec<usize> = exact.iter().map(|e| e.1).collect();
        let mut vv: Vec<f64> = exact.iter().map(|e| e.2).collect();
        for d in 0..dim {
            ii.push(d);
            jj.push(d);
            vv.push(if d < nv { 1e-8 } else { -1e-8 });
        }
        let kmat = CscMatrix::new_from_triplets(dim, dim, ii, jj, vv);
        let opts = QDLDLSettingsBuilder::default()
            .regularize_enable(false)
            .build()
            .ok()?;
        let fact = QDLDLFactorisation::new(&kmat, Some(opts)).ok()?;
        (fact.positive_inertia() == nv).then_some(Factored { exact, fact })
    }

    /// Solve with iterative refinement until the residual stops shrinking (it reaches rounding
    /// level within a few sweeps, the regularisation being tiny); none unless it is small.
    pub(super) fn solve(&mut self, rhs0: &[f64]) -> Option<Vec<f64>> {
        let mut x = rhs0.to_vec();
        self.fact.solve(&mut x);
        let scale = 1.0 + rhs0.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut last = f64::INFINITY;
        let mut now = f64::INFINITY;
        for _ in 0..10 {
            let mut res = rhs0.to_vec();
            for &(r, c, v) in &self.exact {
                res[r] -= v * x[c];
                if r != c {
                    res[c] -= v * x[r];
                }
            }
            let rn = res.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if !rn.is_finite() {
                return None;
            }
            now = rn;
            if rn > 0.5 * last || rn <= 1e-15 * scale {
                break;
            }
            last = rn;
            self.fact.solve(&mut res);
            for (a, r) in x.iter_mut().zip(&res) {
                *a += r;
            }
        }
        (now <= 1e-9 * scale).then_some(x)
    }
}

/// A working set: membership per row, and the members in row order with their positions.
struct WorkingSet {
    in_w: Vec<bool>,
    /// Position of row `r` among the members (`usize::MAX` for a non-member).
    widx: Vec<usize>,
    rows: Vec<usize>,
    /// Rows before this are dynamics rows (always members).
    nd: usize,
    /// The scale of the multiplier-sign tests ([`kkt::multiplier_scale`] of the QP's
    /// multipliers, the divisor of the stopping test's complementarity).
    yscale: f64,
    /// Violation above which a non-member row must enter (m).
    primal_tol: f64,
}

impl WorkingSet {
    fn index(&mut self) {
        self.widx = vec![usize::MAX; self.in_w.len()];
        self.rows.clear();
        for r in (0..self.in_w.len()).filter(|&r| self.in_w[r]) {
            self.widx[r] = self.rows.len();
            self.rows.push(r);
        }
    }

    /// An inequality row is misplaced when it is in W with a negative multiplier, or out of W
    /// and violated at the linearisation by the solution `sol` (with `A z_new` = `az_new`).
    fn misplaced(&self, r: usize, nv: usize, sol: &[f64], az_new: &[f64], b: &[f64]) -> bool {
        if self.in_w[r] {
            sol[nv + self.widx[r]] < -LEAVING_MULTIPLIER * self.yscale
        } else {
            az_new[r] - b[r] > self.primal_tol
        }
    }

    fn all_placed(&self, nv: usize, sol: &[f64], az_new: &[f64], b: &[f64]) -> bool {
        (self.nd..self.in_w.len()).all(|r| !self.misplaced(r, nv, sol, az_new, b))
    }

    /// Put every slack whose sign row is in W exactly on its bound, 0. The factorisation's
    /// regularisation leaves it about 1e-10 off, and at the sign row's multiplier (the slack
    /// penalty, 1e4 or 1e6) that alone is a complementarity product of 1e-6 to 1e-4, above
    /// `kkt_complementarity_tol`, which no later QP step could lower enough for the line
    /// search to see it.
    fn snap_slacks(&self, l: &Layout, z: &mut [f64]) {
        for k in 1..=l.n {
            if self.in_w[l.slack_row(k)] {
                z[l.s(k)] = 0.0;
            }
            if l.has_walls() && self.in_w[l.wall_slack_row(k)] {
                z[l.w(k)] = 0.0;
            }
        }
    }

    /// The multipliers of all rows from a KKT solution (inequality ones clipped at 0).
    fn multipliers(&self, nv: usize, sol: &[f64]) -> Vec<f64> {
        let mut yn = vec![0.0; self.in_w.len()];
        for (w, &r) in self.rows.iter().enumerate() {
            yn[r] = if r >= self.nd {
                sol[nv + w].max(0.0)
            } else {
                sol[nv + w]
            };
        }
        yn
    }
}

/// Candidates of one active-set Newton step. `W` starts as the rows the last QP made active
/// (all dynamics rows, and the inequality rows with a positive multiplier and a residual below
/// 1e-4); for up to [`NEWTON_WORKING_SET_ROUNDS`] rounds, rows whose new multiplier is negative
/// leave it and rows the step would violate (at the linearisation) enter it. Returns no
/// candidate unless the factorisation's inertia shows the reduced Hessian positive definite and
/// the working set settles; then the candidates `(z + d, y)`: the Newton step, and the same
/// step with a second-order correction (the working rows shifted by their nonlinear error at
/// `z + d`).
pub(super) fn candidates(inp: &NewtonInput<'_>) -> Vec<(Vec<f64>, Vec<f64>)> {
    let (l, z, y) = (inp.l, inp.z, inp.y);
    let (nv, nr, nd) = (l.num_vars(), l.num_rows(), l.num_dyn_rows());
    let (b, trip) = (&inp.rows.b, &inp.rows.trip);
    if y.len() != nr || b.len() != nr || z.len() != nv {
        return Vec::new();
    }
    let az = a_mul(trip, nr, z);
    let yscale = kkt::multiplier_scale(l, y);
    let mut ws = WorkingSet {
        in_w: (0..nr)
            .map(|r| {
                r < nd || (y[r] > ACTIVE_MULTIPLIER * yscale && b[r] - az[r] < ACTIVE_RESIDUAL)
            })
            .collect(),
        widx: Vec::new(),
        rows: Vec::new(),
        nd,
        yscale,
        primal_tol: inp.s.kkt_primal_tol,
    };
    let Some(hess) = exact_hessian(inp.s, l, inp.raw) else {
        return Vec::new();
    };
    let mut grad = vec![0.0; nv];
    inp.cost_p.mul_sym_upper(z, &mut grad);
    for (g, qi) in grad.iter_mut().zip(inp.q) {
        *g += qi;
    }
    for _ in 0..NEWTON_WORKING_SET_ROUNDS {
        ws.index();
        let dim = nv + ws.rows.len();
        let Some(mut kkt) = Factored::new(&hess, trip, &ws.widx, nv, dim) else {
            return Vec::new();
        };
        let mut rhs = vec![0.0; dim];
        for j in 0..nv {
            rhs[j] = -grad[j];
        }
        for (w, &r) in ws.rows.iter().enumerate() {
            rhs[nv + w] = b[r] - az[r];
        }
        let Some(sol) = kkt.solve(&rhs) else {
            return Vec::new();
        };
        // working-set changes: misplaced rows switch sides
        let zn: Vec<f64> = (0..nv).map(|j| z[j] + sol[j]).collect();
        let azn = a_mul(trip, nr, &zn);
        let flip: Vec<usize> = (nd..nr)
            .filter(|&r| ws.misplaced(r, nv, &sol, &azn, b))
            .collect();
        if flip.is_empty() {
            return settled(inp, &ws, &mut kkt, rhs, &sol, zn, &azn);
        }
        for r in flip {
            ws.in_w[r] = !ws.in_w[r];
        }
    }
    Vec::new()
}

/// The candidates once the working set has settled: the Newton step `zn` (solution `sol` of
/// the KKT system with right-hand side `rhs`), and the step with a second-order correction:
/// each working nonlinear row shifted by its error at `zn`.
fn settled(
    inp: &NewtonInput<'_>,
    ws: &WorkingSet,
    kkt: &mut Factored,
    rhs: Vec<f64>,
    sol: &[f64],
    zn: Vec<f64>,
    azn: &[f64],
) -> Vec<(Vec<f64>, Vec<f64>)> {
    let (l, z, b) = (inp.l, inp.z, &inp.rows.b);
    let (nv, nr) = (l.num_vars(), l.num_rows());
    let mut zn = zn;
    ws.snap_slacks(l, &mut zn);
    let trial = Iterate::from_z(l, &zn, &inp.it.xs[0]);
    let mut rhs2 = rhs;
    for (r, v) in nonlinear_rows(inp.s, l, inp.prob, inp.slots, &trial) {
        if ws.widx[r] != usize::MAX {
            rhs2[nv + ws.widx[r]] -= v - (azn[r] - b[r]);
        }
    }
    let mut out = vec![(zn, ws.multipliers(nv, sol))];
    if let Some(s2) = kkt.solve(&rhs2) {
        let mut zs: Vec<f64> = (0..nv).map(|j| z[j] + s2[j]).collect();
        ws.snap_slacks(l, &mut zs);
        let azs = a_mul(&inp.rows.trip, nr, &zs);
        if ws.all_placed(nv, &s2, &azs, b) {
            out.push((zs, ws.multipliers(nv, &s2)));
        }
    }
    out
}
