//! Meta-simulation: the decision functions `check` uses, fed with seeded binomial samples of a
//! known rate, many replications. Each error rate the book and the spec state is compared with
//! its simulated frequency within its sampling error (4 standard errors: the seeds are fixed,
//! so each test is deterministic; a correct implementation would fail one with probability
//! about 6e-5), and, where it is computable, with its exact value.
//!
//! - fixed runs: `P(PASS | p = δ) ≤ α` and `P(FAIL | p = δ) ≤ α` (δ is the worst case of a
//!   false and of a true claim alike), exactly `P(Bin(n, δ) ≤ k*)`;
//! - Holm over a family of 12 claims at their boundary: `P(any PASS) ≤ α`, `P(any FAIL) ≤ α`;
//! - sequential (SPRT at `α/m`, β = 0.1, p1 = δ/2): `P(PASS | p = δ) ≤ α/m`,
//!   `P(FAIL | p = p1) ≤ β`, both equal to the exact operating characteristic; a FAIL of a
//!   true claim inside the indifference region is *not* bounded by `α` (the book says so);
//! - a family mixing fixed and sequential claims: `P(any PASS) ≤ α`.
use crowdspec::verify::sequential::{
    Member, SPRT_BETA, SequentialDecider, decide_members, settings,
};
use crowdspec::verify::stats::{
    Claim, ClaimOutcome, Decision, Sprt, SprtState, binomial, decide, exact_characteristics,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Binomial, Distribution};

const ALPHA: f64 = 0.05;
const CONFIDENCE: f64 = 0.95;
const DELTA: f64 = 0.05;

/// `observed` in `reps` replications agrees with the probability `exact` within 4 standard
/// errors (at least 4 / reps, for probabilities near 0).
#[track_caller]
fn agrees(what: &str, observed: u64, reps: u64, exact: f64) {
    let rate = observed as f64 / reps as f64;
    let se = (exact * (1.0 - exact) / reps as f64)
        .sqrt()
        .max(1.0 / reps as f64);
    assert!(
        (rate - exact).abs() <= 4.0 * se,
        "{what}: simulated {rate} ({observed} of {reps}), exact {exact}, 4 se = {}",
        4.0 * se
    );
}

/// `observed` of `reps` is at most `bound` up to 4 standard errors.
#[track_caller]
fn at_most(what: &str, observed: u64, reps: u64, bound: f64) {
    let rate = observed as f64 / reps as f64;
    let se = (bound * (1.0 - bound) / reps as f64).sqrt();
    assert!(
        rate <= bound + 4.0 * se,
        "{what}: simulated {rate} ({observed} of {reps}) above the stated {bound} (+4 se {})",
        4.0 * se
    );
}

fn outcome(k: u64, n: u64) -> ClaimOutcome {
    decide(Claim::RateBelow { delta: DELTA }, k, n, CONFIDENCE).unwrap()
}

/// Largest passing count and smallest failing count of `p < δ` with `n` runs.
fn cutoffs(n: u64) -> (Option<u64>, Option<u64>) {
    let pass = (0..=n)
        .take_while(|&k| outcome(k, n).decision == Decision::Pass)
        .last();
    let fail = (0..=n).find(|&k| outcome(k, n).decision == Decision::Fail);
    (pass, fail)
}

#[test]
fn fixed_runs_error_rates() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0001);
    let (n, reps) = (120_u64, 20_000_u64);
    let (k_pass, k_fail) = cutoffs(n);
    let (k_pass, k_fail) = (k_pass.unwrap(), k_fail.unwrap());
    let draw = Binomial::new(n, DELTA).unwrap();
    let (mut passes, mut fails) = (0, 0);
    for _ in 0..reps {
        match outcome(draw.sample(&mut rng), n).decision {
            Decision::Pass => passes += 1,
            Decision::Fail => fails += 1,
            Decision::Inconclusive => {}
        }
    }
    let exact_pass = binomial::cdf(k_pass, n, DELTA);
    let exact_fail = binomial::sf(k_fail, n, DELTA);
    assert!(exact_pass <= ALPHA && exact_fail <= ALPHA);
    agrees("fixed P(PASS | p = δ)", passes, reps, exact_pass);
    agrees("fixed P(FAIL | p = δ)", fails, reps, exact_fail);
    at_most("fixed false pass", passes, reps, ALPHA);
    at_most("fixed false fail", fails, reps, ALPHA);
}

#[test]
fn holm_family_error_rates() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0002);
    let (m, reps) = (12_usize, 4_000_u64);
    // Claims on 120 to 340 runs, every one at its boundary rate δ.
    let sizes: Vec<u64> = (0..m as u64).map(|i| 120 + 20 * i).collect();
    let (mut any_pass, mut any_fail) = (0, 0);
    for _ in 0..reps {
        let members: Vec<Member> = sizes
            .iter()
            .map(|&n| {
                Member::Fixed(outcome(
                    Binomial::new(n, DELTA).unwrap().sample(&mut rng),
                    n,
                ))
            })
            .collect();
        let d = decide_members(&members, ALPHA).unwrap();
        any_pass += u64::from(d.iter().any(|f| f.decision == Decision::Pass));
        any_fail += u64::from(d.iter().any(|f| f.decision == Decision::Fail));
    }
    at_most("Holm P(any false PASS)", any_pass, reps, ALPHA);
    at_most("Holm P(any FAIL of a true claim)", any_fail, reps, ALPHA);
}

/// Runs one sequential scenario of one claim at rate `p`: (state, runs used).
fn sprt_run(rng: &mut ChaCha8Rng, p: f64, alpha_each: f64, max: u32) -> SprtState {
    let mut d = SequentialDecider::new(&[DELTA], alpha_each, max).unwrap();
    while !d.feed(Some(&[rng.random_bool(p)])) {}
    d.outcomes()[0].state
}

#[test]
fn sequential_error_rates() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0003);
    // A family of m = 3 claims: each SPRT at α/3.
    let (alpha_each, max, reps) = (ALPHA / 3.0, 1_000_u32, 3_000_u64);
    let test = Sprt::new(settings(DELTA, alpha_each, max)).unwrap();
    let count = |rng: &mut ChaCha8Rng, p: f64, want: SprtState| {
        (0..reps)
            .filter(|_| sprt_run(rng, p, alpha_each, max) == want)
            .count() as u64
    };
    // False pass at the boundary.
    let pass = count(&mut rng, DELTA, SprtState::AcceptH1);
    let exact = exact_characteristics(&test, DELTA).unwrap();
    assert!(exact.accept_h1 <= alpha_each);
    agrees("SPRT P(PASS | p = δ)", pass, reps, exact.accept_h1);
    at_most("SPRT false pass", pass, reps, alpha_each);
    // FAIL at p1 is bounded by β.
    let p1 = test.p1();
    let fail = count(&mut rng, p1, SprtState::AcceptH0);
    let exact = exact_characteristics(&test, p1).unwrap();
    assert!(exact.accept_h0 <= SPRT_BETA);
    agrees("SPRT P(FAIL | p = p1)", fail, reps, exact.accept_h0);
    at_most("SPRT FAIL at p1", fail, reps, SPRT_BETA);
    // Inside the indifference region a true claim FAILs far more often than α: the bound
    // the book states for FAIL is β at p1, not α.
    let p = 0.8 * DELTA;
    let fail = count(&mut rng, p, SprtState::AcceptH0);
    let exact = exact_characteristics(&test, p).unwrap();
    agrees("SPRT P(FAIL | p = 0.8 δ)", fail, reps, exact.accept_h0);
    assert!(exact.accept_h0 > 0.5, "{}", exact.accept_h0);
}

/// Two fixed and two sequential claims, all at their boundary rate, decided together as
/// `check` does: the family-wise false-pass rate stays at most α.
#[test]
fn mixed_family_false_pass_rate() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x5eed_0004);
    let (m, reps, n) = (4_usize, 3_000_u64, 150_u64);
    let alpha_each = ALPHA / m as f64;
    let mut any_pass = 0;
    for _ in 0..reps {
        let mut members: Vec<Member> = (0..2)
            .map(|_| {
                Member::Fixed(outcome(
                    Binomial::new(n, DELTA).unwrap().sample(&mut rng),
                    n,
                ))
            })
            .collect();
        for _ in 0..2 {
            let mut d = SequentialDecider::new(&[DELTA], alpha_each, 600).unwrap();
            while !d.feed(Some(&[rng.random_bool(DELTA)])) {}
            let o = &d.outcomes()[0];
            assert!(
                (o.state == SprtState::AcceptH1) == (o.p_value <= alpha_each),
                "the SPRT passes exactly when its anytime p-value is at most α/m"
            );
            members.push(Member::Sequential {
                state: o.state,
                p_value: o.p_value,
            });
        }
        let d = decide_members(&members, ALPHA).unwrap();
        any_pass += u64::from(d.iter().any(|f| f.decision == Decision::Pass));
    }
    at_most("mixed family P(any false PASS)", any_pass, reps, ALPHA);
}

/// The operating characteristic the book quotes for sequential mode (exact, by dynamic
/// programming; print it with `-- --nocapture`): P(FAIL) rises with the rate, is at most β at
/// `p1` and far above α inside the indifference region.
#[test]
fn sequential_fail_probability_table() {
    for m in [1_usize, 12] {
        let alpha_each = ALPHA / m as f64;
        let test = Sprt::new(settings(DELTA, alpha_each, 1_000)).unwrap();
        let mut last_fail = 0.0;
        for p in [0.0, 0.0125, 0.025, 0.03, 0.035, 0.04, 0.045, 0.05] {
            let c = exact_characteristics(&test, p).unwrap();
            eprintln!(
                "m = {m:2} (alpha/m = {alpha_each:.5}), p = {p:.4}: P(PASS) = {:.4}, P(FAIL) = {:.4}, P(INCONCLUSIVE) = {:.4}, E[runs] = {:.0}",
                c.accept_h1, c.accept_h0, c.truncated, c.expected_runs
            );
            assert!(c.accept_h0 >= last_fail - 1e-12, "P(FAIL) rises with p");
            last_fail = c.accept_h0;
            if p <= test.p1() {
                assert!(c.accept_h0 <= SPRT_BETA);
            }
            if p == DELTA {
                assert!(c.accept_h1 <= alpha_each);
            }
        }
    }
}
