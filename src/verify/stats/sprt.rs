//! Wald's sequential probability ratio test (SPRT) for a Bernoulli event rate.
//!
//! # Hypotheses and the indifference region
//!
//! The claim is `p < δ` (e.g. the collision rate). The SPRT tests
//!
//! ```text
//! H0: p ≥ δ  (the claim is false)      against      H1: p ≤ p1 = ratio · δ  (0 < ratio < 1),
//! ```
//!
//! with error probabilities `α = P(accept H1 | p = δ)` (a false PASS) and
//! `β = P(accept H0 | p = p1)` (a missed PASS). Rates in the *indifference region* `(p1, δ)`
//! satisfy the claim but are too close to `δ` for the test to promise to show it: there it may
//! end either way, with `P(accept H1)` falling from `1 - β` at `p1` to `α` at `δ` (the operating
//! characteristic is monotone in `p`). For every `p ≥ δ`, `P(accept H1) ≤ P(accept H1 | δ)`.
//!
//! # The test
//!
//! After `n` runs with `k` events the log-likelihood ratio is
//! `Λ = k ln(p1/δ) + (n - k) ln((1-p1)/(1-δ))`, computed from `(n, k)` (no accumulated rounding).
//! Accept H1 (PASS) when `Λ ≥ a`, accept H0 (FAIL) when `Λ ≤ b`, otherwise continue. Two choices
//! of `(a, b)` ([`Boundaries`]):
//!
//! - [`Boundaries::Guaranteed`] (default): `a = ln(1/α)`, `b = ln β`. The likelihood ratio is a
//!   nonnegative martingale with mean 1 under `p = δ`, so by Ville's inequality
//!   `P(accept H1 | δ) ≤ P(sup_n Λ_n ≥ a) ≤ e^{-a} = α` exactly, and likewise `P(accept H0 | p1)
//!   ≤ β`. The false-pass guarantee is then as strict as that of the fixed-sample rule.
//! - [`Boundaries::Wald`]: Wald's `a = ln((1-β)/α)`, `b = ln(β/(1-α))`, whose errors are `≈ α, β`
//!   but only bounded by `α/(1-β)` and `β/(1-α)` (for `δ = 0.05`, `p1 = δ/2`, `α = 0.05`,
//!   `β = 0.1` the exact false-pass probability is 0.0505). Slightly fewer runs on average.
//!
//! # Truncation
//!
//! At `max_runs` runs without a decision the test stops as [`SprtState::Truncated`], verdict
//! INCONCLUSIVE. It never turns into a PASS, so truncation can only lower the false-pass
//! probability below that of the untruncated test. [`exact_characteristics`] computes the
//! truncated test's decision probabilities and expected sample size exactly;
//! [`wald_approximation`] gives Wald's classical approximations (boundaries hit exactly).
//!
//! The boundaries are fixed before the first run: running on after a decision, or restarting
//! until a PASS, is not offered ("rerun until it passes" is exactly what this avoids).

use super::{Decision, StatsError};

/// Settings of a Bernoulli SPRT; validated once by [`Sprt::new`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SprtSettings {
    /// `δ`: the claim is `p < δ`; H0 is `p ≥ δ`. In (0, 1). Default 0.05.
    pub delta: f64,
    /// `p1 = ratio · δ` is the alternative H1 `p ≤ p1`. In (0, 1). Default 0.5 (`p1 = δ/2`).
    pub ratio: f64,
    /// `α`: probability of accepting H1 (a false PASS) when `p = δ`: at most `α` with
    /// [`Boundaries::Guaranteed`], about `α` with [`Boundaries::Wald`]. In (0, 1). Default 0.05.
    pub alpha: f64,
    /// `β`: probability of accepting H0 (a FAIL) when `p = p1`, bounded like `α`. In (0, 1),
    /// `α + β < 1`. Default 0.1.
    pub beta: f64,
    /// Truncation: the test stops INCONCLUSIVE after this many runs. At least 1. Default 10 000.
    pub max_runs: u64,
}

/// The SPRT's stopping boundaries on the log-likelihood ratio (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Boundaries {
    /// `a = ln(1/α)`, `b = ln β`: error probabilities at most `α` and `β` (Ville's inequality).
    #[default]
    Guaranteed,
    /// Wald's `a = ln((1-β)/α)`, `b = ln(β/(1-α))`: errors approximately `α` and `β`.
    Wald,
}

impl Default for SprtSettings {
    fn default() -> Self {
        Self {
            delta: 0.05,
            ratio: 0.5,
            alpha: 0.05,
            beta: 0.1,
            max_runs: 10_000,
        }
    }
}

/// The state of an SPRT after the runs seen so far.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SprtState {
    /// No decision yet: run once more.
    Continue,
    /// `Λ ≤ b`: the rate is not shown to be below `δ` (FAIL).
    AcceptH0,
    /// `Λ ≥ a`: the rate is below `δ` (PASS).
    AcceptH1,
    /// `max_runs` reached without a decision (INCONCLUSIVE).
    Truncated,
}

impl SprtState {
    /// The verdict, once the test has stopped (`None` while it continues).
    pub fn decision(self) -> Option<Decision> {
        match self {
            SprtState::Continue => None,
            SprtState::AcceptH0 => Some(Decision::Fail),
            SprtState::AcceptH1 => Some(Decision::Pass),
            SprtState::Truncated => Some(Decision::Inconclusive),
        }
    }
}

/// A running Bernoulli SPRT.
#[derive(Debug, Clone, PartialEq)]
pub struct Sprt {
    settings: SprtSettings,
    boundaries: Boundaries,
    /// `ln(p1/δ) < 0`: the LLR step of an event.
    step_event: f64,
    /// `ln((1-p1)/(1-δ)) > 0`: the LLR step of a run without the event.
    step_clean: f64,
    /// Upper boundary `a`.
    upper: f64,
    /// Lower boundary `b`.
    lower: f64,
    runs: u64,
    events: u64,
    /// Largest log-likelihood ratio seen so far (0 before the first run: `Λ_0 = 1`).
    max_llr: f64,
    state: SprtState,
}

impl Sprt {
    /// Validates `settings` and starts a test with no runs, with [`Boundaries::Guaranteed`].
    pub fn new(settings: SprtSettings) -> Result<Self, StatsError> {
        Self::with_boundaries(settings, Boundaries::Guaranteed)
    }

    /// Validates `settings` and starts a test with no runs and the given boundaries.
    pub fn with_boundaries(
        settings: SprtSettings,
        boundaries: Boundaries,
    ) -> Result<Self, StatsError> {
        let s = settings;
        let open = |v: f64| v > 0.0 && v < 1.0;
        if !open(s.delta) {
            return Err(StatsError::Sprt("delta must lie in (0, 1)"));
        }
        if !open(s.ratio) {
            return Err(StatsError::Sprt("ratio must lie in (0, 1)"));
        }
        if !open(s.alpha) || !open(s.beta) || s.alpha + s.beta >= 1.0 {
            return Err(StatsError::Sprt(
                "alpha and beta must lie in (0, 1) with alpha + beta < 1",
            ));
        }
        if s.max_runs == 0 {
            return Err(StatsError::Sprt("max_runs must be at least 1"));
        }
        let p1 = s.ratio * s.delta;
        Ok(Self {
            settings,
            boundaries,
            step_event: (p1 / s.delta).ln(),
            step_clean: ((-p1).ln_1p() - (-s.delta).ln_1p()),
            upper: match boundaries {
                Boundaries::Guaranteed => -s.alpha.ln(),
                Boundaries::Wald => ((1.0 - s.beta) / s.alpha).ln(),
            },
            lower: match boundaries {
                Boundaries::Guaranteed => s.beta.ln(),
                Boundaries::Wald => (s.beta / (1.0 - s.alpha)).ln(),
            },
            runs: 0,
            events: 0,
            max_llr: 0.0,
            state: SprtState::Continue,
        })
    }

    /// The validated settings.
    pub fn settings(&self) -> &SprtSettings {
        &self.settings
    }

    /// The boundaries' kind.
    pub fn boundary_kind(&self) -> Boundaries {
        self.boundaries
    }

    /// `p1 = ratio · δ`.
    pub fn p1(&self) -> f64 {
        self.settings.ratio * self.settings.delta
    }

    /// Wald's boundaries `(b, a)` on the log-likelihood ratio.
    pub fn boundaries(&self) -> (f64, f64) {
        (self.lower, self.upper)
    }

    /// Runs and events seen so far.
    pub fn counts(&self) -> (u64, u64) {
        (self.runs, self.events)
    }

    /// The log-likelihood ratio `ln(L1/L0)` of the runs seen so far.
    pub fn log_likelihood_ratio(&self) -> f64 {
        llr(self.events, self.runs, self.step_event, self.step_clean)
    }

    /// The current state.
    pub fn state(&self) -> SprtState {
        self.state
    }

    /// Adds one run (`event`: the counted event happened, e.g. a collision) and returns the new
    /// state. Once stopped, further runs are ignored and the final state is returned.
    pub fn update(&mut self, event: bool) -> SprtState {
        if self.state != SprtState::Continue {
            return self.state;
        }
        self.runs += 1;
        self.events += u64::from(event);
        let value = llr(self.events, self.runs, self.step_event, self.step_clean);
        self.max_llr = self.max_llr.max(value);
        self.state = classify(
            value,
            self.lower,
            self.upper,
            self.runs >= self.settings.max_runs,
        );
        self.state
    }

    /// The anytime-valid p-value of H0 (`p ≥ δ`) after the runs seen so far:
    /// `min(1, 1 / max_{n' ≤ n} Λ_{n'})`. Under H0 the likelihood ratio is a nonnegative
    /// supermartingale with `Λ_0 = 1`, so by Ville's inequality `P(p-value ≤ t) ≤ t` for every
    /// `t`, whatever the stopping rule: it can enter Holm's correction next to fixed-sample
    /// p-values. It is at most `α` exactly when the test accepted H1 (with the default
    /// [`Boundaries::Guaranteed`]).
    pub fn p_value(&self) -> f64 {
        (-self.max_llr).exp().min(1.0)
    }

    /// The fewest runs after which this test can accept H1 (PASS): that many runs without
    /// the event, the most favourable outcome. It ignores `max_runs`, so a caller can compare
    /// the two (a `max_runs` below it can never PASS).
    /// `u64::MAX` when no run count a `u64` holds would do (a rate so small, e.g. `delta`
    /// 1e-20, that each clean run moves the likelihood ratio by about 1e-20).
    pub fn min_runs_to_pass(&self) -> u64 {
        // n · step_clean ≥ a, evaluated with the same arithmetic as `update`.
        let guess = (self.upper / self.step_clean).ceil().max(1.0);
        // beyond 2^53 the count is no longer exact in an f64, and far beyond any run budget
        if guess.is_nan() || guess >= 2f64.powi(53) {
            return u64::MAX;
        }
        let passes = |n: u64| llr(0, n, self.step_event, self.step_clean) >= self.upper;
        let mut n = (guess as u64).saturating_sub(2).max(1);
        while !passes(n) {
            match n.checked_add(1) {
                Some(next) => n = next,
                None => return u64::MAX,
            }
        }
        n
    }
}

fn llr(events: u64, runs: u64, step_event: f64, step_clean: f64) -> f64 {
    events as f64 * step_event + (runs - events) as f64 * step_clean
}

fn classify(llr: f64, lower: f64, upper: f64, at_max: bool) -> SprtState {
    if llr >= upper {
        SprtState::AcceptH1
    } else if llr <= lower {
        SprtState::AcceptH0
    } else if at_max {
        SprtState::Truncated
    } else {
        SprtState::Continue
    }
}

/// Exact operating characteristic and expected sample size of the truncated test at rate `p`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SprtCharacteristics {
    /// The true event rate.
    pub p: f64,
    /// `P(accept H1)` (PASS).
    pub accept_h1: f64,
    /// `P(accept H0)` (FAIL).
    pub accept_h0: f64,
    /// `P(truncated)` (INCONCLUSIVE).
    pub truncated: f64,
    /// `E[N]`, the expected number of runs until the test stops.
    pub expected_runs: f64,
    /// Standard deviation of `N`.
    pub sd_runs: f64,
    /// `E[Λ_N]`, the expected log-likelihood ratio when the test stops.
    pub expected_llr: f64,
}

/// Computes [`SprtCharacteristics`] of `test` (its settings and boundaries; the runs it has seen
/// are ignored) exactly by propagating the distribution of the event count
/// among the paths that have not stopped, run by run, up to `max_runs`. Only the band of event
/// counts between the boundaries is kept, so the cost is `O(max_runs · (a - b) / (z0 - z1))`.
pub fn exact_characteristics(test: &Sprt, p: f64) -> Result<SprtCharacteristics, StatsError> {
    let settings = test.settings;
    if !(0.0..=1.0).contains(&p) {
        return Err(StatsError::Threshold {
            name: "p",
            value: p,
        });
    }
    let mut out = SprtCharacteristics {
        p,
        accept_h1: 0.0,
        accept_h0: 0.0,
        truncated: 0.0,
        expected_runs: 0.0,
        sd_runs: 0.0,
        expected_llr: 0.0,
    };
    let mut second_moment = 0.0;
    // alive[i] = P(still running after `runs` runs with `offset + i` events).
    let mut offset = 0_u64;
    let mut alive: Vec<f64> = vec![1.0];
    let mut next: Vec<f64> = Vec::new();
    for runs in 1..=settings.max_runs {
        next.clear();
        next.resize(alive.len() + 1, 0.0);
        for (i, &mass) in alive.iter().enumerate() {
            next[i] += mass * (1.0 - p);
            next[i + 1] += mass * p;
        }
        let at_max = runs >= settings.max_runs;
        for (i, mass) in next.iter_mut().enumerate() {
            if *mass == 0.0 {
                continue;
            }
            let k = offset + i as u64;
            let value = llr(k, runs, test.step_event, test.step_clean);
            let slot = match classify(value, test.lower, test.upper, at_max) {
                SprtState::Continue => continue,
                SprtState::AcceptH1 => &mut out.accept_h1,
                SprtState::AcceptH0 => &mut out.accept_h0,
                SprtState::Truncated => &mut out.truncated,
            };
            *slot += *mass;
            out.expected_runs += *mass * runs as f64;
            second_moment += *mass * (runs as f64).powi(2);
            out.expected_llr += *mass * value;
            *mass = 0.0;
        }
        // Keep only the band of live event counts.
        let first = next.iter().position(|&m| m != 0.0);
        let Some(first) = first else { break };
        let last = next.iter().rposition(|&m| m != 0.0).unwrap_or(first);
        alive.clear();
        alive.extend_from_slice(&next[first..=last]);
        offset += first as u64;
    }
    out.sd_runs = (second_moment - out.expected_runs.powi(2)).max(0.0).sqrt();
    Ok(out)
}

/// Wald's approximate operating characteristic and average sample number at a rate `p`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WaldApproximation {
    /// The true event rate.
    pub p: f64,
    /// Wald's parameter `h(p)`: the nonzero root of `E_p[(f1/f0)^h] = 1`
    /// (`h(δ) = 1`, `h(p1) = -1`; 0 where the LLR step has mean zero).
    pub h: f64,
    /// `L(p) ≈ (A^h - 1) / (A^h - B^h)`: the probability of accepting H0 (FAIL), with
    /// `A = e^a`, `B = e^b` the boundaries (Wald's `A = (1-β)/α`, `B = β/(1-α)`).
    pub accept_h0: f64,
    /// `E_p[N] ≈ (L ln B + (1 - L) ln A) / E_p[z]` with `z` the LLR step of one run
    /// (`-ln A ln B / E_p[z²]` where `E_p[z] = 0`). Ignores truncation and overshoot.
    pub expected_runs: f64,
}

/// Wald's approximations (boundaries hit exactly, no truncation) for `test`'s settings and
/// boundaries at rate `p`.
///
/// With `r1 = p1/δ` and `r0 = (1-p1)/(1-δ)`, the parametric form of the OC curve is
/// `p(h) = (1 - r0^h) / (r1^h - r0^h)`, increasing from 0 to 1 as `h` runs over the reals; `h` is
/// found by bisection on it.
pub fn wald_approximation(test: &Sprt, p: f64) -> Result<WaldApproximation, StatsError> {
    if !(0.0..=1.0).contains(&p) {
        return Err(StatsError::Threshold {
            name: "p",
            value: p,
        });
    }
    let (z1, z0) = (test.step_event, test.step_clean);
    let (ln_a, ln_b) = (test.upper, test.lower);
    let mean = p * z1 + (1.0 - p) * z0;
    if p == 0.0 || p == 1.0 {
        // Deterministic walk: every step is z0 (p = 0) or z1 (p = 1).
        let (accept_h0, target) = if p == 0.0 { (0.0, ln_a) } else { (1.0, ln_b) };
        return Ok(WaldApproximation {
            p,
            h: if p == 0.0 {
                f64::NEG_INFINITY
            } else {
                f64::INFINITY
            },
            accept_h0,
            expected_runs: target / mean,
        });
    }
    let p_of_h = |h: f64| oc_probability(h, z1, z0);
    let h = if (p - p_of_h(0.0)).abs() < 1e-15 {
        0.0
    } else {
        let mut span = 1.0_f64;
        while span < 1e9 && !(p_of_h(-span) < p && p < p_of_h(span)) {
            span *= 2.0;
        }
        let (mut lo, mut hi) = (-span, span);
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if p_of_h(mid) < p {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        0.5 * (lo + hi)
    };
    let accept_h0 = oc_accept_h0(h, ln_a, ln_b);
    // Near the drift-free rate both numerator and denominator vanish: use the limit there.
    let expected_runs = if h.abs() > 1e-6 {
        (accept_h0 * ln_b + (1.0 - accept_h0) * ln_a) / mean
    } else {
        -ln_a * ln_b / (p * z1 * z1 + (1.0 - p) * z0 * z0)
    };
    Ok(WaldApproximation {
        p,
        h,
        accept_h0,
        expected_runs,
    })
}

/// `p(h) = (1 - r0^h) / (r1^h - r0^h)` with `ln r1 = z1 < 0 < z0 = ln r0`, in a form that
/// neither overflows nor cancels for large `|h|`.
fn oc_probability(h: f64, z1: f64, z0: f64) -> f64 {
    let (a, b) = (h * z1, h * z0);
    if h > 0.0 {
        // Divide numerator and denominator by e^b.
        (-(-b).exp_m1()) / (-(a - b).exp_m1())
    } else if h < 0.0 {
        // Divide by e^a.
        (-b.exp_m1()) * (-a).exp() / (-(b - a).exp_m1())
    } else {
        z0 / (z0 - z1)
    }
}

/// `L(h) = (A^h - 1) / (A^h - B^h)` with `u = h ln A`, `v = h ln B`, stably.
fn oc_accept_h0(h: f64, ln_a: f64, ln_b: f64) -> f64 {
    let (u, v) = (h * ln_a, h * ln_b);
    if h > 0.0 {
        (-(-u).exp_m1()) / (-(v - u).exp_m1())
    } else if h < 0.0 {
        (-u.exp_m1()) * (-v).exp() / (-(u - v).exp_m1())
    } else {
        ln_a / (ln_a - ln_b)
    }
}
