//! Closed intervals of reals with outward rounding, and the bicycle's RK4 step evaluated on
//! them: an enclosure of every state one step can reach from a fixed state (or a box of
//! states) when the input ranges over a box. Used by [`super::classify`] to prove that no
//! input meets the constraints.
//!
//! Hand-written rather than a crate (e.g. `inari`): the enclosure needs only `+`, `-`, `*`
//! and `sin`/`cos` on narrow intervals, and `inari` asks for specific CPU features. Every
//! `+`, `-`, `*` result is widened by one ulp each way (the rounded result is within half an
//! ulp of the exact one, so the exact result stays inside); `sin` and `cos` use the midpoint
//! value plus the half-width (both are 1-Lipschitz) plus `TRIG_ERROR`.

use std::ops::{Add, Mul, Neg, Sub};

use super::dynamics::BicycleParams;
use super::{Input, State};

/// Allowance for the libm error of one `sin` / `cos` evaluation (far above its < 1 ulp).
const TRIG_ERROR: f64 = 1e-15;

/// `[lo, hi]` with `lo <= hi` (both finite for the uses here).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
}

impl Interval {
    pub fn new(lo: f64, hi: f64) -> Interval {
        Interval {
            lo: lo.min(hi),
            hi: lo.max(hi),
        }
    }

    pub fn point(v: f64) -> Interval {
        Interval { lo: v, hi: v }
    }

    fn rounded(lo: f64, hi: f64) -> Interval {
        Interval {
            lo: lo.next_down(),
            hi: hi.next_up(),
        }
    }

    pub fn mid(&self) -> f64 {
        0.5 * (self.lo + self.hi)
    }

    pub fn width(&self) -> f64 {
        self.hi - self.lo
    }

    pub fn contains(&self, v: f64) -> bool {
        self.lo <= v && v <= self.hi
    }

    /// Enclosures of `sin` and `cos` over the interval.
    pub fn sin_cos(&self) -> (Interval, Interval) {
        let r = 0.5 * self.width() + TRIG_ERROR;
        let (s, c) = self.mid().sin_cos();
        let clip = |v: f64| Interval::rounded((v - r).max(-1.0), (v + r).min(1.0));
        (clip(s), clip(c))
    }

    /// The two halves.
    /// The part of the interval within `[lo, hi]`, None when they do not meet.
    pub fn intersect(&self, lo: f64, hi: f64) -> Option<Interval> {
        let (a, b) = (self.lo.max(lo), self.hi.min(hi));
        (a <= b).then_some(Interval { lo: a, hi: b })
    }

    pub fn split(&self) -> (Interval, Interval) {
        let m = self.mid();
        (Interval::new(self.lo, m), Interval::new(m, self.hi))
    }

    /// The largest `|v - c|` over the interval.
    pub fn max_abs_from(&self, c: f64) -> f64 {
        (self.lo - c).abs().max((self.hi - c).abs())
    }
}

impl Add for Interval {
    type Output = Interval;
    fn add(self, o: Interval) -> Interval {
        Interval::rounded(self.lo + o.lo, self.hi + o.hi)
    }
}

impl Sub for Interval {
    type Output = Interval;
    fn sub(self, o: Interval) -> Interval {
        Interval::rounded(self.lo - o.hi, self.hi - o.lo)
    }
}

impl Neg for Interval {
    type Output = Interval;
    fn neg(self) -> Interval {
        Interval {
            lo: -self.hi,
            hi: -self.lo,
        }
    }
}

impl Mul for Interval {
    type Output = Interval;
    fn mul(self, o: Interval) -> Interval {
        let p = [
            self.lo * o.lo,
            self.lo * o.hi,
            self.hi * o.lo,
            self.hi * o.hi,
        ];
        let lo = p.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = p.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Interval::rounded(lo, hi)
    }
}

impl Mul<f64> for Interval {
    type Output = Interval;
    fn mul(self, c: f64) -> Interval {
        self * Interval::point(c)
    }
}

/// A state enclosure, `[px, py, phi, vx, vy, r, delta]`.
pub type StateBox = [Interval; 7];

fn axpy(x: &StateBox, k: &StateBox, h: f64) -> StateBox {
    std::array::from_fn(|i| x[i] + k[i] * h)
}

/// [`super::dynamics::continuous`] on intervals.
fn continuous(x: &StateBox, u: &[Interval; 2], p: &BicycleParams) -> StateBox {
    let (phi, vx, vy, r, delta) = (x[2], x[3], x[4], x[5], x[6]);
    let (f, dd) = (u[0], u[1]);
    let l = p.wheelbase_m();
    let (s, c) = phi.sin_cos();
    let ax = f * (1.0 / p.mass_kg);
    let w = dd * vx + delta * ax;
    [
        vx * c - vy * s,
        vx * s + vy * c,
        r,
        ax,
        w * (p.l_rear_m / l),
        w * (1.0 / l),
        dd,
    ]
}

/// An enclosure of [`super::dynamics::rk4_step`]`(x, u, dt_s)` over every `u` in the box `u`.
pub fn rk4_step(x: &State, u: &[Interval; 2], dt_s: f64, p: &BicycleParams) -> StateBox {
    let x0: StateBox = std::array::from_fn(|i| Interval::point(x[i]));
    rk4_step_box(&x0, u, dt_s, p)
}

/// An enclosure of [`super::dynamics::rk4_step`]`(x, u, dt_s)` over every `x` in the box
/// `x0` and every `u` in the box `u` (applied step after step, an enclosure of every state
/// an input sequence in the box reaches).
pub fn rk4_step_box(x0: &StateBox, u: &[Interval; 2], dt_s: f64, p: &BicycleParams) -> StateBox {
    let h = dt_s;
    let x0 = *x0;
    let k1 = continuous(&x0, u, p);
    let k2 = continuous(&axpy(&x0, &k1, 0.5 * h), u, p);
    let k3 = continuous(&axpy(&x0, &k2, 0.5 * h), u, p);
    let k4 = continuous(&axpy(&x0, &k3, h), u, p);
    std::array::from_fn(|i| x0[i] + (k1[i] + k2[i] * 2.0 + k3[i] * 2.0 + k4[i]) * (h / 6.0))
}

/// The box's centre as an input.
pub fn centre(u: &[Interval; 2]) -> Input {
    Input::new(u[0].mid(), u[1].mid())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plan::dynamics;

    #[test]
    fn rk4_enclosure_contains_every_sampled_step_and_is_tight_at_a_point() {
        let p = BicycleParams::default();
        let x = State::from([1.0, -0.5, 0.7, 1.1, 0.05, 0.2, 0.3]);
        let u = [Interval::new(-4.0, 2.0), Interval::new(-0.9, 0.4)];
        let e = rk4_step(&x, &u, 0.4, &p);
        for i in 0..=10 {
            for j in 0..=10 {
                let ui = Input::new(
                    u[0].lo + u[0].width() * i as f64 / 10.0,
                    u[1].lo + u[1].width() * j as f64 / 10.0,
                );
                let xn = dynamics::rk4_step(&x, &ui, 0.4, &p);
                for k in 0..7 {
                    assert!(
                        e[k].contains(xn[k]),
                        "state {k}: {} not in {:?}",
                        xn[k],
                        e[k]
                    );
                }
            }
        }
        // a point box gives the point step up to rounding
        let up = Input::new(1.5, -0.2);
        let pt = [Interval::point(up[0]), Interval::point(up[1])];
        let e = rk4_step(&x, &pt, 0.4, &p);
        let xn = dynamics::rk4_step(&x, &up, 0.4, &p);
        for k in 0..7 {
            assert!(e[k].contains(xn[k]) && e[k].width() < 1e-12, "{:?}", e[k]);
        }
    }

    #[test]
    fn arithmetic_encloses_the_exact_result() {
        let a = Interval::new(-1.0, 2.0);
        let b = Interval::new(3.0, 4.0);
        let m = a * b;
        assert!(m.lo <= -4.0 && m.hi >= 8.0 && m.lo > -4.0 - 1e-12 && m.hi < 8.0 + 1e-12);
        let d = a - b;
        assert!(d.lo <= -5.0 && d.hi >= -1.0);
        let (s, c) = Interval::new(0.1, 0.3).sin_cos();
        for t in [0.1, 0.2, 0.3] {
            let (st, ct) = f64::sin_cos(t);
            assert!(s.contains(st) && c.contains(ct));
        }
    }
}
