//! The Hessian of the Lagrangian per stage block: exact (cost plus the curvature of the
//! dynamics and collision rows weighted by multipliers), its convexification for the QP (a
//! projection onto the PSD cone per block) and the upper-triangle triplets of the QP's `P`.

use nalgebra::{Matrix2, SMatrix, SVector, SymmetricEigen};

use super::super::constraints::distance_hessian;
use super::super::dynamics::{self, BicycleParams};
use super::super::problem::Problem;
use super::super::qp::Layout;
use super::super::settings::MpcSettings;
use super::super::{Input, State};
use super::iterate::{CurvatureMultipliers, Iterate, pos};
use crate::scenario::ConstraintSpec;

/// A stage block on `(x_k, u_k)`: positions 0..2, the rest of the state 2..7, inputs 7..9.
pub(super) type Block = SMatrix<f64, 9, 9>;

/// A stage block and whether it carries constraint curvature.
pub(super) type RawBlock = (Block, bool);

/// Smallest eigenvalue the convexification leaves in a curved block: negative and zero
/// eigenvalues are raised to it, so that the QP is strictly convex in every direction of
/// that block (a zero floor left directions without any curvature). Far below every cost
/// weight that the blocks carry, so it changes the QP's step by rounding only.
pub(super) const PSD_EIGENVALUE_FLOOR: f64 = 1e-8;

/// Adds `weight` times a row's Hessian in `p` to the position block of a stage Hessian block.
fn add_position_curvature(blk: &mut Block, hess: &Matrix2<f64>, weight: f64) {
    for a in 0..2 {
        for b in 0..2 {
            blk[(a, b)] += weight * hess[(a, b)];
        }
    }
}

macro_rules! psd_projection_fn {
    ($name:ident, $d:literal) => {
        /// Projection of a symmetric matrix onto the PSD cone, eigenvalues floored at
        /// [`PSD_EIGENVALUE_FLOOR`].
        pub(super) fn $name(m: &SMatrix<f64, $d, $d>) -> SMatrix<f64, $d, $d> {
            let mut e = SymmetricEigen::new(*m);
            for v in e.eigenvalues.iter_mut() {
                *v = v.max(PSD_EIGENVALUE_FLOOR);
            }
            let r = e.recompose();
            if r.iter().all(|v| v.is_finite()) {
                r
            } else {
                SMatrix::<f64, $d, $d>::zeros()
            }
        }
    };
}
psd_projection_fn!(psd_projection2, 2);
psd_projection_fn!(psd_projection7, 7);

/// `[A B]^T y` by the RK4 reverse sweep, as one 9-vector.
fn vjp9(
    x: &State,
    u: &Input,
    dt_s: f64,
    p: &BicycleParams,
    y: &SVector<f64, 7>,
) -> SVector<f64, 9> {
    let (xb, ub) = dynamics::rk4_vjp(x, u, dt_s, p, y);
    SVector::<f64, 9>::from_fn(|i, _| if i < 7 { xb[i] } else { ub[i - 7] })
}

/// The cost's Hessian on block `k` (exact: the cost is quadratic), without the input-rate term.
fn cost_block(s: &MpcSettings, n: usize, k: usize) -> Block {
    let w = &s.weights;
    let mut blk = Block::zeros();
    if k >= 1 {
        let scale = if k == n { w.terminal_scale } else { 1.0 };
        for i in 0..7 {
            blk[(i, i)] = 2.0 * scale * w.q[i];
        }
    }
    if k < n {
        for i in 0..2 {
            blk[(7 + i, 7 + i)] = 2.0 * w.r[i];
        }
    }
    blk
}

/// Adds the curvature of the dynamics rows of stage `k < N` weighted by `y`: a forward
/// difference of `J(w)^T y`. Returns whether it added any.
fn add_dynamics_curvature(
    blk: &mut Block,
    s: &MpcSettings,
    prob: &Problem,
    it: &Iterate,
    k: usize,
    yd: &[f64],
) -> bool {
    let bp = &s.bicycle;
    let y = SVector::<f64, 7>::from_fn(|i, _| yd[7 * k + i]);
    if !y.iter().any(|v| *v != 0.0) {
        return false;
    }
    let g0 = vjp9(&it.xs[k], &it.us[k], prob.dt_s, bp, &y);
    // F is linear in px, py: skip those directions.
    for j in 2..9 {
        if k == 0 && j < 7 {
            continue;
        }
        let mut x = it.xs[k];
        let mut u = it.us[k];
        let base = if j < 7 { x[j] } else { u[j - 7] };
        let h = 1e-7 * (1.0 + base.abs());
        if j < 7 {
            x[j] += h;
        } else {
            u[j - 7] += h;
        }
        let g1 = vjp9(&x, &u, prob.dt_s, bp, &y);
        for i in 0..9 {
            let v = -(g1[i] - g0[i]) / h;
            blk[(i, j)] += 0.5 * v;
            blk[(j, i)] += 0.5 * v;
        }
    }
    true
}

/// Adds the curvature of the collision rows on `p_k` (`k >= 1`) weighted by `yc`: the rows of
/// step `k` and, for the CBF, the `-(1 - gamma) h_k(p_k)` term of the rows of step `k + 1`.
/// Returns whether a row of step `k` added any.
#[allow(clippy::too_many_arguments)]
fn add_collision_curvature(
    blk: &mut Block,
    s: &MpcSettings,
    l: &Layout,
    prob: &Problem,
    it: &Iterate,
    slots: &[usize],
    k: usize,
    yc: &[f64],
) -> bool {
    let mut curved = false;
    for (j, &tr) in slots.iter().enumerate() {
        let yv = yc[(k - 1) * l.k + j];
        if yv <= 0.0 {
            continue;
        }
        // g = |p_k - mu_k| - ... : Lagrangian term -y g, curvature -y H
        let hess = prob.collision_hessian(s, &prob.tracks[tr], k, &pos(&it.xs[k]));
        add_position_curvature(blk, &hess, -yv);
        curved = true;
    }
    // CBF: row k+1 holds -(1 - gamma) h_k(p_k), whose curvature on p_k is positive
    if l.cbf && k < l.n {
        let gamma = match s.constraint {
            ConstraintSpec::Cbf { gamma } => gamma,
            _ => 1.0,
        };
        for (j, &tr) in slots.iter().enumerate() {
            let yv = yc[k * l.k + j];
            if yv <= 0.0 {
                continue;
            }
            let hess = prob.collision_hessian(s, &prob.tracks[tr], k, &pos(&it.xs[k]));
            add_position_curvature(blk, &hess, (1.0 - gamma) * yv);
        }
    }
    curved
}

/// Adds the curvature of the segment wall rows on `p_k` weighted by `yw`: where the closest
/// point of a segment is an end point `e`, the row is `|p - e| - r >= 0` with curvature
/// `(I - kappa kappa^T) / |p - e|`; along a segment's interior it is linear. A row on a point
/// inside the move (`t < 1`, [`Problem::wall_row`]) curves in `p_{k-1}` and `p_k` jointly,
/// which the per-step blocks cannot hold: its curvature is left out (it is concave, so the
/// PSD projection would remove it from the QP anyway; the Newton phase is not exact there).
/// Returns whether it added any.
fn add_wall_curvature(
    s: &MpcSettings,
    blk: &mut Block,
    l: &Layout,
    prob: &Problem,
    it: &Iterate,
    k: usize,
    yw: &[f64],
) -> bool {
    let mut curved = false;
    let (p, pm) = (pos(&it.xs[k]), pos(&it.xs[k - 1]));
    for (g, seg) in prob.segments.iter().enumerate() {
        let h = prob.walls.len() + g;
        let yv = yw[(k - 1) * l.h + h];
        if yv <= 0.0 || prob.wall_row(s, h, k, &p, &pm).t < 1.0 {
            continue;
        }
        let c = seg.closest_point(&p);
        if (c == seg.a || c == seg.b) && (p - c).norm() > 1e-9 {
            add_position_curvature(blk, &distance_hessian(&p, &c), -yv);
            curved = true;
        }
    }
    curved
}

/// The exact per-stage blocks of the Lagrangian's Hessian before the input-rate term: the
/// cost's Hessian plus the curvature of the constraints weighted by the multipliers `y`
/// (dynamics rows, `7N`; collision rows, `K N`). Block `k` is on `(x_k, u_k)` (rows and
/// columns of variables that do not exist, `x_0` and `u_N`, are zero), symmetrised, each with
/// whether it carries constraint curvature (only those are projected onto the PSD cone by
/// [`project_blocks`]; [`block_triplets`] adds the input-rate term, PSD by itself, and gives
/// the upper triangle of the QP's `P`).
pub(super) fn hessian_blocks(
    s: &MpcSettings,
    l: &Layout,
    prob: &Problem,
    it: &Iterate,
    slots: &[usize],
    y: &CurvatureMultipliers,
) -> Vec<RawBlock> {
    let n = l.n;
    let mut out = Vec::with_capacity(n + 1);
    for k in 0..=n {
        // block variables: k = 0: u_0; 1 <= k < N: (x_k, u_k); k = N: x_N
        let mut blk = cost_block(s, n, k);
        let mut curved = false;
        if let (Some(yd), true) = (y.dynamics.as_deref(), k < n) {
            curved |= add_dynamics_curvature(&mut blk, s, prob, it, k, yd);
        }
        if let (Some(yc), true) = (y.collision.as_deref(), k >= 1) {
            curved |= add_collision_curvature(&mut blk, s, l, prob, it, slots, k, yc);
        }
        if let (Some(yw), true) = (y.walls.as_deref(), k >= 1) {
            curved |= add_wall_curvature(s, &mut blk, l, prob, it, k, yw);
        }
        if k == 0 {
            for a in 0..9 {
                for b in 0..9 {
                    if a < 7 || b < 7 {
                        blk[(a, b)] = 0.0;
                    }
                }
            }
        }
        if curved {
            blk = (blk + blk.transpose()) * 0.5;
        }
        out.push((blk, curved));
    }
    out
}

/// The QP's convexification of [`hessian_blocks`]: per curved block, the position part and
/// the rest are projected onto the PSD cone (they are decoupled); a block with a non-finite
/// entry falls back to the cost's curvature.
pub(super) fn project_blocks(s: &MpcSettings, l: &Layout, raw: &[RawBlock]) -> Vec<Block> {
    let w = &s.weights;
    let n = l.n;
    raw.iter()
        .enumerate()
        .map(|(k, &(sym, curved))| {
            if !curved {
                return sym;
            }
            let mut blk = Block::zeros();
            if sym.iter().all(|v| v.is_finite()) {
                let pos_blk = psd_projection2(&sym.fixed_view::<2, 2>(0, 0).into_owned());
                let rest = psd_projection7(&sym.fixed_view::<7, 7>(2, 2).into_owned());
                blk.fixed_view_mut::<2, 2>(0, 0).copy_from(&pos_blk);
                blk.fixed_view_mut::<7, 7>(2, 2).copy_from(&rest);
            } else {
                let scale = if k == n { w.terminal_scale } else { 1.0 };
                for i in 0..7 {
                    blk[(i, i)] = if k >= 1 { 2.0 * scale * w.q[i] } else { 0.0 };
                }
                for i in 0..2 {
                    blk[(7 + i, 7 + i)] = if k < n { 2.0 * w.r[i] } else { 0.0 };
                }
            }
            blk
        })
        .collect()
}

/// Upper-triangle triplets (fixed order) of the QP Hessian from per-stage blocks, with the
/// input-rate term (PSD by itself) added.
pub(super) fn block_triplets(
    s: &MpcSettings,
    l: &Layout,
    blocks: &[Block],
) -> Vec<(usize, usize, f64)> {
    let w = &s.weights;
    let n = l.n;
    let mut t = Vec::with_capacity(3 + 45 * n + 28 + 2 * n);
    for (k, b) in blocks.iter().enumerate().take(n + 1) {
        let mut blk = *b;
        if k < n {
            for i in 0..2 {
                let rate_terms = if k + 1 < n { 2.0 } else { 1.0 };
                blk[(7 + i, 7 + i)] += 2.0 * w.s[i] * rate_terms;
            }
        }
        // emit the upper triangle in a fixed order
        let col = |i: usize| if i < 7 { l.x(k, i) } else { l.u(k, i - 7) };
        let lo = if k == 0 { 7 } else { 0 };
        let hi = if k == n { 7 } else { 9 };
        for c in lo..hi {
            for r in lo..=c {
                // positions couple only with each other (their curvature comes from the
                // collision rows; the dynamics are linear in px, py)
                if (r < 2) != (c < 2) {
                    continue;
                }
                t.push((col(r), col(c), blk[(r, c)]));
            }
        }
        if k + 1 < n {
            for i in 0..2 {
                t.push((l.u(k, i), l.u(k + 1, i), -2.0 * w.s[i]));
            }
        }
    }
    t
}

/// The QP's `P` triplets at an iterate: the convexified blocks with the input-rate term.
pub(super) fn qp_hessian(
    s: &MpcSettings,
    l: &Layout,
    raw: &[RawBlock],
) -> Vec<(usize, usize, f64)> {
    block_triplets(s, l, &project_blocks(s, l, raw))
}
