//! A sampled phase-1 search for a constraint-respecting initial guess, tried when the
//! warm-started SQP (and the multi-start guesses, when on) ends with slack.
//!
//! Why: the SQP is a local method. In the head-on and following corridors it often stops at a
//! plan that brakes and backs away in a straight line with up to 0.5 m of collision slack,
//! while a plan that pulls over to the wall and lets the pedestrians pass meets every row (a
//! cross-entropy search over the input sequence found one for about half of those steps,
//! `book/src/planner.md#sampled-rescue`). A guess from that basin lets the same SQP converge to
//! a clean plan. This is the sampling-based initialisation of MPPI-style warm starts
//! (Williams et al. 2017) used as a globalisation for the gradient-based solve, as in
//! sampling-augmented MPC; the SQP still decides the plan.
//!
//! The search: the cross-entropy method (Rubinstein 1999) over `u_0 .. u_{N-1}` within the
//! input box, [`SampledSearch::samples`] rollouts per round for at most
//! [`SampledSearch::rounds`] rounds, ranked by the largest violation of the step's rows
//! (collision rows of every track, walls, the `vx` and steering-angle bounds) and then by the
//! cost. Each sampled input is projected so that the `vx` and steering-angle bounds hold
//! (they are met with equality by a thin set of inputs, e.g. `F = 0` once stopped, which
//! random samples never hit). The collision rows are conservative for the chance constraint (its back-off bounded by
//! the covariance's largest eigenvalue), exact for the hard constraint and the CBF, so a
//! rollout that meets them meets the problem's rows. It stops early once the elite set all
//! meet the rows. Seeded by [`SEED`]: the same problem gives the same guess on any thread.

use nalgebra::Vector2;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::super::constraints::{lambda_max, normal_quantile_upper};
use super::super::dynamics;
use super::super::problem::Problem;
use super::super::settings::MpcSettings;
use super::super::{Input, State};
use super::iterate::{Iterate, pos};
use super::merit;
use crate::scenario::ConstraintSpec;

/// Seed of the search's random stream (fixed: the guess depends on the problem alone).
pub const SEED: u64 = 0x5eed_cafe;

/// Share of each round's samples that sets the next round's distribution.
const ELITE_SHARE: f64 = 0.1;

/// Smallest standard deviation of an input, as a share of its bound (keeps the search alive).
const MIN_SPREAD: f64 = 1e-3;

/// The search's budget (from `MpcSettings::rescue_samples` and `rescue_rounds`).
#[derive(Debug, Clone, Copy)]
pub struct SampledSearch {
    pub samples: usize,
    pub rounds: usize,
}

/// One collision row's data at a horizon step: the mean and the inflated radius, for
/// `||p_k - mu_k|| - radius_k`.
#[derive(Debug, Clone, Copy)]
struct Disc {
    mu: Vector2<f64>,
    radius: f64,
}

/// The rows a rollout is measured against, precomputed once per search.
struct Rows {
    /// `discs[t][k]`, `k = 0..=N`.
    discs: Vec<Vec<Disc>>,
    /// CBF decay `1 - gamma` (none: the row is `h_k >= 0`).
    decay: Option<f64>,
}

impl Rows {
    fn new(s: &MpcSettings, prob: &Problem) -> Rows {
        let r = s.robot_radius_m;
        let (scale, decay) = match s.constraint {
            ConstraintSpec::Hard { sigma_multiple } => (sigma_multiple, None),
            ConstraintSpec::Chance { delta } => (normal_quantile_upper(delta).max(0.0), None),
            ConstraintSpec::Cbf { gamma } => (1.0, Some(1.0 - gamma)),
        };
        let discs = prob
            .tracks
            .iter()
            .map(|t| {
                (0..=prob.n)
                    .map(|k| Disc {
                        mu: t.mean_at(k),
                        radius: r + t.radius_m + scale * lambda_max(&t.cov_at(k)).sqrt(),
                    })
                    .collect()
            })
            .collect();
        Rows { discs, decay }
    }

    /// Largest violation of step `k`'s collision rows at `p` (`pm` at step `k - 1`).
    fn collision(&self, k: usize, p: &Vector2<f64>, pm: &Vector2<f64>) -> f64 {
        let mut worst = f64::NEG_INFINITY;
        for d in &self.discs {
            let h = (p - d[k].mu).norm() - d[k].radius;
            let g = match self.decay {
                Some(c) => h - c * ((pm - d[k - 1].mu).norm() - d[k - 1].radius),
                None => h,
            };
            worst = worst.max(-g);
        }
        worst
    }
}

/// The largest violation of `prob`'s rows by the rollout `xs` (0 or less: meets them all).
fn violation(s: &MpcSettings, prob: &Problem, rows: &Rows, xs: &[State]) -> f64 {
    let mut worst = f64::NEG_INFINITY;
    for k in 1..=prob.n {
        let x = &xs[k];
        let (p, pm) = (pos(x), pos(&xs[k - 1]));
        worst = worst
            .max(x[3] - prob.vx_hi[k - 1])
            .max(prob.vx_lo[k - 1] - x[3])
            .max(x[6] - prob.delta_hi[k - 1])
            .max(prob.delta_lo[k - 1] - x[6])
            .max(rows.collision(k, &p, &pm));
        for h in 0..prob.num_walls() {
            let w = prob.wall_row(s, h, k, &p, &pm);
            worst = worst.max(w.value(&p, &pm));
        }
    }
    worst
}

/// A scored rollout: `(violation clipped at 0, cost (infinite unless the violation is 0),
/// inputs)`; lower is better, violation first.
type Scored = (f64, f64, Vec<Input>);

/// The rollout of `us` from `x0` with each input first moved, within the input box, to the
/// nearest one that keeps the next step's `vx` and steering angle within their bounds. The
/// model makes that exact: `vx' = F / m` and `delta' = ddelta` with the input held over the
/// step, so `vx` and `delta` move by `F dt / m` and `ddelta dt`. Returns the states and the
/// inputs used.
fn projected_rollout(s: &MpcSettings, prob: &Problem, us: &[Input]) -> (Vec<State>, Vec<Input>) {
    let b = &s.bicycle;
    let dt = prob.dt_s;
    let mut xs = Vec::with_capacity(us.len() + 1);
    let mut used = Vec::with_capacity(us.len());
    let mut x = prob.x0;
    xs.push(x);
    for (k, u) in us.iter().enumerate() {
        let within = |v: f64, lo: f64, hi: f64, bound: f64| {
            let (lo, hi) = (lo.max(-bound), hi.min(bound));
            if lo <= hi {
                v.clamp(lo, hi)
            } else {
                v.clamp(-bound, bound)
            }
        };
        let f = within(
            u[0],
            b.mass_kg * (prob.vx_lo[k] - x[3]) / dt,
            b.mass_kg * (prob.vx_hi[k] - x[3]) / dt,
            b.max_force_n,
        );
        let dd = within(
            u[1],
            (prob.delta_lo[k] - x[6]) / dt,
            (prob.delta_hi[k] - x[6]) / dt,
            b.max_steer_rate_rad_s,
        );
        let u = Input::new(f, dd);
        x = dynamics::rk4_step(&x, &u, dt, b);
        xs.push(x);
        used.push(u);
    }
    (xs, used)
}

fn score(s: &MpcSettings, prob: &Problem, rows: &Rows, us: Vec<Input>) -> Scored {
    let (xs, us) = projected_rollout(s, prob, &us);
    let v = violation(s, prob, rows, &xs);
    let v = if v.is_finite() {
        v.max(0.0)
    } else {
        f64::INFINITY
    };
    // the cost only ranks rollouts that meet every row (violation 0): the others are ranked
    // by their violation, so their cost is not computed
    let c = if v == 0.0 {
        merit::cost(s, prob, &xs, &us)
    } else {
        f64::INFINITY
    };
    (v, if c.is_finite() { c } else { f64::INFINITY }, us)
}

/// The best rollout the search finds, started around `seed_inputs` (the warm start's), as an
/// iterate without slack, with its largest row violation (0: it meets every row).
pub(super) fn search(
    s: &MpcSettings,
    prob: &Problem,
    seed_inputs: &[Input],
    budget: SampledSearch,
) -> (f64, Iterate) {
    let b = &s.bicycle;
    let n = prob.n;
    let rows = Rows::new(s, prob);
    let bound = [b.max_force_n, b.max_steer_rate_rad_s];
    let mut rng = ChaCha8Rng::seed_from_u64(SEED);
    let mut mean: Vec<[f64; 2]> = (0..n)
        .map(|k| seed_inputs.get(k).map_or([0.0; 2], |u| [u[0], u[1]]))
        .collect();
    let mut spread: Vec<[f64; 2]> = vec![[bound[0] * 0.5, bound[1] * 0.5]; n];
    let elites = ((budget.samples as f64 * ELITE_SHARE).ceil() as usize).clamp(1, budget.samples);
    // the seed itself, the zero input and full braking (to a stop, by the projection)
    // compete from the start
    let mut best = [
        mean.iter().map(|m| Input::new(m[0], m[1])).collect(),
        vec![Input::zeros(); n],
        vec![Input::new(-b.max_force_n, 0.0); n],
    ]
    .into_iter()
    .map(|us| score(s, prob, &rows, us))
    .min_by(|a, c| a.0.total_cmp(&c.0).then(a.1.total_cmp(&c.1)))
    .expect("three candidates");
    for _ in 0..budget.rounds {
        let mut pop: Vec<Scored> = (0..budget.samples)
            .map(|_| {
                let us = (0..n)
                    .map(|k| {
                        let draw = |j: usize, rng: &mut ChaCha8Rng| {
                            mean[k][j] + spread[k][j] * (rng.random::<f64>() * 2.0 - 1.0) * 1.7
                        };
                        let f = draw(0, &mut rng);
                        let d = draw(1, &mut rng);
                        b.clamp_input(&Input::new(f, d))
                    })
                    .collect();
                score(s, prob, &rows, us)
            })
            .collect();
        pop.sort_by(|a, c| a.0.total_cmp(&c.0).then(a.1.total_cmp(&c.1)));
        if (pop[0].0, pop[0].1) < (best.0, best.1) {
            best = pop[0].clone();
        }
        let elite = &pop[..elites];
        refit(&mut mean, &mut spread, elite, bound);
        if elite.iter().all(|e| e.0 <= 0.0) {
            break;
        }
    }
    let (xs, us) = projected_rollout(s, prob, &best.2);
    (best.0, Iterate::without_slack(xs, us))
}

/// The elite's per-input mean and standard deviation (floored at [`MIN_SPREAD`] of the bound).
fn refit(mean: &mut [[f64; 2]], spread: &mut [[f64; 2]], elite: &[Scored], bound: [f64; 2]) {
    let m = elite.len() as f64;
    for k in 0..mean.len() {
        for j in 0..2 {
            let mu = elite.iter().map(|e| e.2[k][j]).sum::<f64>() / m;
            let var = elite.iter().map(|e| (e.2[k][j] - mu).powi(2)).sum::<f64>() / m;
            mean[k][j] = mu;
            spread[k][j] = var.sqrt().max(MIN_SPREAD * bound[j]);
        }
    }
}
