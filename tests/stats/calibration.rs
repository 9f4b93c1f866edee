//! Calibration: a simulated planner with a known collision probability, judged many times.
//!
//! Each "check" runs `n` seeded Bernoulli episodes (collision with probability `p`) and decides
//! the claim `p < δ` at 95 %. The exact probability of a PASS is `P(Bin(n, p) ≤ k*)` with `k*`
//! the largest passing count; the simulation must agree with it, and the false-pass rate for
//! `p ≥ δ` must stay below `α`.
use crowdspec::verify::stats::binomial;
use crowdspec::verify::stats::{Claim, Decision, decide, decide_family};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DELTA: f64 = 0.05;
const CONFIDENCE: f64 = 0.95;
const ALPHA: f64 = 0.05;

/// A planner whose episodes collide independently with probability `p`; episode `run` of check
/// `check` has its own seed, as the Monte Carlo seeds (scenario, run index).
fn collisions(p: f64, check: u64, n: u64) -> u64 {
    (0..n)
        .filter(|&run| {
            let mut rng = ChaCha8Rng::seed_from_u64((check << 32) ^ run ^ 0xC011_1510);
            rng.random_bool(p)
        })
        .count() as u64
}

/// The largest collision count that passes with `n` runs (`None` if even zero does not).
fn largest_passing(n: u64) -> Option<u64> {
    (0..=n)
        .take_while(|&k| {
            decide(Claim::RateBelow { delta: DELTA }, k, n, CONFIDENCE)
                .unwrap()
                .decision
                == Decision::Pass
        })
        .last()
}

/// The exact false-pass probability at the worst case `p = δ` stays below α for every `n` up to
/// 600: the Clopper-Pearson rule is valid, not just asymptotically.
#[test]
fn exact_false_pass_rate_below_alpha_for_every_n() {
    for n in 1..=600 {
        let false_pass = largest_passing(n).map_or(0.0, |k| binomial::cdf(k, n, DELTA));
        assert!(
            false_pass < ALPHA,
            "n = {n}: P(PASS | p = δ) = {false_pass}"
        );
        if n < 59 {
            assert_eq!(false_pass, 0.0, "n = {n} is below the minimum runs");
        }
    }
}

#[test]
fn simulated_planner_is_judged_correctly() {
    let n = 300;
    let checks = 1000_u64;
    let k_star = largest_passing(n).expect("300 runs can pass");
    for (p, label) in [(DELTA, "at δ"), (0.08, "above δ"), (0.01, "well below δ")] {
        let passes = (0..checks)
            .filter(|&c| {
                decide(
                    Claim::RateBelow { delta: DELTA },
                    collisions(p, c, n),
                    n,
                    CONFIDENCE,
                )
                .unwrap()
                .decision
                    == Decision::Pass
            })
            .count() as f64;
        let rate = passes / checks as f64;
        let exact = binomial::cdf(k_star, n, p);
        let se = (exact * (1.0 - exact) / checks as f64)
            .sqrt()
            .max(1.0 / checks as f64);
        // 4 standard errors: the seeds are fixed, so this is deterministic, and a correct
        // implementation would fail it with probability about 6e-5.
        assert!(
            (rate - exact).abs() <= 4.0 * se,
            "{label}: pass rate {rate} vs exact {exact}"
        );
        if p >= DELTA {
            assert!(rate < ALPHA, "{label}: false-pass rate {rate}");
        } else {
            assert!(rate > 0.95, "{label}: pass rate {rate}");
        }
    }
}

/// Two false claims checked together on the same runs (collisions against 0.05 and "time below
/// the safety distance" events against 0.05, both at their boundary rate) with Holm at family
/// level 0.05: the probability that *any* of them passes stays below 0.05.
#[test]
fn family_false_pass_rate_below_alpha() {
    let n = 200;
    let checks = 1000_u64;
    let mut any_pass = 0;
    for c in 0..checks {
        let outcomes = [
            decide(
                Claim::RateBelow { delta: DELTA },
                collisions(DELTA, c, n),
                n,
                CONFIDENCE,
            ),
            decide(
                Claim::RateBelow { delta: DELTA },
                collisions(DELTA, c + 1_000_000, n),
                n,
                CONFIDENCE,
            ),
        ]
        .map(Result::unwrap);
        let family = decide_family(&outcomes, ALPHA).unwrap();
        if family.iter().any(|f| f.decision == Decision::Pass) {
            any_pass += 1;
        }
    }
    // Exact: P(any) ≤ 2 · P(Bin(200, 0.05) ≤ k*(α/2)); observed must stay below α.
    assert!(
        f64::from(any_pass) / (checks as f64) < ALPHA,
        "{any_pass} of {checks}"
    );
}
