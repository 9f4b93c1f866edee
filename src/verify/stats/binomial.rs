//! The regularized incomplete beta function and exact binomial tails.
//!
//! For `X ~ Bin(n, p)` and `0 ≤ k < n`,
//!
//! ```text
//! P(X ≤ k) = I_{1-p}(n - k, k + 1),      P(X ≥ k) = I_p(k, n - k + 1)   (k ≥ 1),
//! ```
//!
//! where `I_x(a, b) = B(x; a, b) / B(a, b)` is the regularized incomplete beta function.
//! `I_x(a, b)` is evaluated by its continued fraction (modified Lentz), on the side of the
//! symmetry `I_x(a, b) = 1 - I_{1-x}(b, a)` where the fraction converges fast, with a prefactor
//! `x^a (1-x)^b / (a B(a, b))` computed in logarithms. Both `I` and `1 - I` are returned, each
//! computed directly where it is the small one, so tail probabilities far below `1e-16` keep
//! their relative accuracy. The fraction needs `O(sqrt(max(a, b)))` terms; the iteration limit
//! grows with that, so `n` up to and beyond 10^6 converges (statrs' own `beta_reg` stops at 140
//! terms, too few for large `n`). Accuracy is limited by `ln Γ` at large arguments: about
//! `1e-9` relative at `n = 10^6`, far below anything a verdict depends on.

use statrs::function::beta::ln_beta;
use statrs::function::factorial::ln_binomial;

/// Relative tolerance of one continued-fraction step.
const CF_EPS: f64 = 1e-15;
/// Smallest magnitude allowed in the Lentz recursion (avoids division by zero).
const CF_TINY: f64 = 1e-300;

/// `(I_x(a, b), 1 - I_x(a, b))` given `x` and `y = 1 - x` separately (so that a tiny `y` keeps
/// its precision). Requires `a > 0`, `b > 0`, `x, y ∈ [0, 1]`; never NaN for such input.
pub fn beta_reg_pair(a: f64, b: f64, x: f64, y: f64) -> (f64, f64) {
    if x <= 0.0 {
        return (0.0, 1.0);
    }
    if y <= 0.0 {
        return (1.0, 0.0);
    }
    let ln_x = if x < 0.5 { x.ln() } else { (-y).ln_1p() };
    let ln_y = if y < 0.5 { y.ln() } else { (-x).ln_1p() };
    let ln_front = a * ln_x + b * ln_y - ln_beta(a, b);
    if x < (a + 1.0) / (a + b + 2.0) {
        let i = (ln_front.exp() * continued_fraction(a, b, x) / a).clamp(0.0, 1.0);
        (i, 1.0 - i)
    } else {
        let j = (ln_front.exp() * continued_fraction(b, a, y) / b).clamp(0.0, 1.0);
        (1.0 - j, j)
    }
}

/// The continued fraction of `I_x(a, b)` (Numerical Recipes `betacf`, modified Lentz); converges
/// quickly for `x < (a + 1) / (a + b + 2)`.
fn continued_fraction(a: f64, b: f64, x: f64) -> f64 {
    let max_terms = 200 + (20.0 * a.max(b).sqrt()) as usize;
    let qab = a + b;
    let qap = a + 1.0;
    let qam = a - 1.0;
    let guard = |v: f64| if v.abs() < CF_TINY { CF_TINY } else { v };
    let mut c = 1.0;
    let mut d = 1.0 / guard(1.0 - qab * x / qap);
    let mut h = d;
    for m in 1..=max_terms {
        let m = m as f64;
        let m2 = 2.0 * m;
        let aa = m * (b - m) * x / ((qam + m2) * (a + m2));
        d = 1.0 / guard(1.0 + aa * d);
        c = guard(1.0 + aa / c);
        h *= d * c;
        let aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2));
        d = 1.0 / guard(1.0 + aa * d);
        c = guard(1.0 + aa / c);
        let del = d * c;
        h *= del;
        if (del - 1.0).abs() < CF_EPS {
            break;
        }
    }
    h
}

/// `P(X ≤ k)` for `X ~ Bin(n, p)`; `p` is clamped to `[0, 1]`, a NaN `p` counts as 0.
pub fn cdf(k: u64, n: u64, p: f64) -> f64 {
    let p = clamp_probability(p);
    if k >= n {
        return 1.0;
    }
    if p <= 0.0 {
        return 1.0;
    }
    if p >= 1.0 {
        return 0.0;
    }
    beta_reg_pair((n - k) as f64, k as f64 + 1.0, 1.0 - p, p).0
}

/// `P(X ≥ k)` for `X ~ Bin(n, p)`; `p` is clamped to `[0, 1]`, a NaN `p` counts as 0.
pub fn sf(k: u64, n: u64, p: f64) -> f64 {
    let p = clamp_probability(p);
    if k == 0 {
        return 1.0;
    }
    if k > n {
        return 0.0;
    }
    if p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return 1.0;
    }
    beta_reg_pair(k as f64, (n - k + 1) as f64, p, 1.0 - p).0
}

/// `P(X = k)` for `X ~ Bin(n, p)`, computed in logarithms.
pub fn pmf(k: u64, n: u64, p: f64) -> f64 {
    let p = clamp_probability(p);
    if k > n {
        return 0.0;
    }
    if p <= 0.0 {
        return if k == 0 { 1.0 } else { 0.0 };
    }
    if p >= 1.0 {
        return if k == n { 1.0 } else { 0.0 };
    }
    (ln_binomial(n, k) + k as f64 * p.ln() + (n - k) as f64 * (-p).ln_1p()).exp()
}

fn clamp_probability(p: f64) -> f64 {
    if p.is_nan() { 0.0 } else { p.clamp(0.0, 1.0) }
}

/// Solves `f(p) = target` for a monotone `f` on `[0, 1]` by bisection to adjacent floats.
/// `increasing` says which way `f` goes. Returns the bracket `(lo, hi)`; callers pick the end
/// that is conservative for them.
pub(crate) fn bisect(f: impl Fn(f64) -> f64, target: f64, increasing: bool) -> (f64, f64) {
    let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
    // 1100 halvings reach adjacent floats anywhere in [0, 1], subnormals included.
    for _ in 0..1100 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        let below_root = if increasing {
            f(mid) < target
        } else {
            f(mid) > target
        };
        if below_root {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    (lo, hi)
}
