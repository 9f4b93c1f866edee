//! The verdict rule, its p-values, family decisions and quantile claims.
use super::assert_rel;
use crowdspec::verify::stats::{
    Claim, Decision, QuantileSide, decide, decide_family, decide_quantile, lower_bound,
    quantile_lower_bound, quantile_upper_bound, upper_bound,
};

#[test]
fn collision_claim_at_the_minimum_runs() {
    let claim = Claim::RateBelow { delta: 0.05 };
    // 59 clean runs pass (U = 1 - 0.05^(1/59) = 0.04950), 58 do not (U = 0.05035).
    let o = decide(claim, 0, 59, 0.95).unwrap();
    assert_eq!(o.decision, Decision::Pass);
    assert_rel("U", o.bound, 1.0 - 0.05_f64.powf(1.0 / 59.0), 1e-12);
    assert_rel("p_pass", o.p_pass, 0.95_f64.powi(59), 1e-9);
    assert_eq!(
        decide(claim, 0, 58, 0.95).unwrap().decision,
        Decision::Inconclusive
    );
    // One collision in 59 runs is not enough evidence either way.
    assert_eq!(
        decide(claim, 1, 59, 0.95).unwrap().decision,
        Decision::Inconclusive
    );
}

#[test]
fn fail_needs_the_lower_bound_above_delta() {
    let claim = Claim::RateBelow { delta: 0.05 };
    // n = 100: L(k) > 0.05 first at k = 10 (L(9, 100) = 0.0478, L(10, 100) = 0.0553).
    assert_eq!(
        decide(claim, 9, 100, 0.95).unwrap().decision,
        Decision::Inconclusive
    );
    let o = decide(claim, 10, 100, 0.95).unwrap();
    assert_eq!(o.decision, Decision::Fail);
    assert!(o.opposite_bound > 0.05 && o.p_fail < 0.05);
    // n = 100: U(k) < 0.05 up to k = 1 (U(1, 100) = 0.0466, U(2, 100) = 0.0616).
    assert_eq!(
        decide(claim, 1, 100, 0.95).unwrap().decision,
        Decision::Pass
    );
    assert_eq!(
        decide(claim, 2, 100, 0.95).unwrap().decision,
        Decision::Inconclusive
    );
}

#[test]
fn goal_claim_mirrors_collision_claim() {
    for n in [10_u64, 59, 100, 333] {
        for k in 0..=n {
            let below = decide(Claim::RateBelow { delta: 0.1 }, k, n, 0.9).unwrap();
            let at_least = decide(Claim::RateAtLeast { p0: 0.9 }, n - k, n, 0.9).unwrap();
            assert_eq!(below.decision, at_least.decision, "k = {k}, n = {n}");
            assert_rel("bound", 1.0 - at_least.bound, below.bound, 1e-7);
            assert_rel("p_pass", at_least.p_pass, below.p_pass, 1e-7);
        }
    }
}

/// PASS iff `p_pass < α`, FAIL iff `p_fail < α`, never both, over many `(k, n)`.
#[test]
fn bounds_and_p_values_agree() {
    for &(delta, c) in &[(0.05, 0.95), (0.01, 0.99), (0.2, 0.9), (0.5, 0.8)] {
        let alpha = 1.0 - c;
        for n in [1_u64, 5, 20, 59, 150, 400] {
            for k in 0..=n {
                for claim in [Claim::RateBelow { delta }, Claim::RateAtLeast { p0: delta }] {
                    let o = decide(claim, k, n, c).unwrap();
                    // At an exact tie (e.g. L(1, 1) = α = δ) rounding decides; skip those.
                    let tie = |p: f64| (p - alpha).abs() < 1e-12;
                    if tie(o.p_pass) || tie(o.p_fail) {
                        continue;
                    }
                    assert_eq!(o.decision == Decision::Pass, o.p_pass < alpha, "{o:?}");
                    assert_eq!(o.decision == Decision::Fail, o.p_fail < alpha, "{o:?}");
                    assert!(o.p_pass + o.p_fail >= 1.0 - 1e-12);
                    let (u, l) = (upper_bound(k, n, c).unwrap(), lower_bound(k, n, c).unwrap());
                    match claim {
                        Claim::RateBelow { .. } => assert_eq!((o.bound, o.opposite_bound), (u, l)),
                        Claim::RateAtLeast { .. } => {
                            assert_eq!((o.bound, o.opposite_bound), (l, u))
                        }
                    }
                }
            }
        }
    }
}

#[test]
fn no_runs_is_inconclusive() {
    let o = decide(Claim::RateBelow { delta: 0.05 }, 0, 0, 0.95).unwrap();
    assert_eq!(o.decision, Decision::Inconclusive);
    assert_eq!((o.p_pass, o.p_fail), (1.0, 1.0));
}

#[test]
fn invalid_claims_are_errors() {
    assert!(decide(Claim::RateBelow { delta: 0.0 }, 0, 10, 0.95).is_err());
    assert!(decide(Claim::RateAtLeast { p0: 1.0 }, 0, 10, 0.95).is_err());
    assert!(decide(Claim::RateBelow { delta: 0.1 }, 11, 10, 0.95).is_err());
    assert!(decide(Claim::RateBelow { delta: 0.1 }, 1, 10, 1.0).is_err());
}

#[test]
fn family_of_one_is_the_single_decision() {
    for k in 0..=20 {
        let o = decide(Claim::RateBelow { delta: 0.1 }, k, 100, 0.95).unwrap();
        let f = decide_family(&[o], 0.05).unwrap();
        assert_eq!(f[0].decision, o.decision, "k = {k}");
        assert_eq!(f[0].adjusted_p_pass, o.p_pass);
    }
}

/// Three expectations on the same 100 runs: collisions 0/100 against 0.05 (`p_pass = 0.95^100
/// = 0.00592`), goal 96/100 against 0.9 (`p_pass = P(Bin(100, 0.9) ≥ 96) = 0.0237`), goal 93/100
/// against 0.85 (`p_pass = P(Bin(100, 0.85) ≥ 93) = 0.0122`). Alone each passes at 95 %. Holm
/// sorts them (0.00592, 0.0122, 0.0237) and adjusts to (0.0178, 0.0243, max(0.0243, 0.0237)).
#[test]
fn family_is_corrected_with_holm() {
    let outcomes = [
        decide(Claim::RateBelow { delta: 0.05 }, 0, 100, 0.95).unwrap(),
        decide(Claim::RateAtLeast { p0: 0.9 }, 96, 100, 0.95).unwrap(),
        decide(Claim::RateAtLeast { p0: 0.85 }, 93, 100, 0.95).unwrap(),
    ];
    assert_rel("p collision", outcomes[0].p_pass, 0.95_f64.powi(100), 1e-9);
    assert_rel(
        "p goal 0.9",
        outcomes[1].p_pass,
        0.023_711_082_663_476_76,
        1e-9,
    );
    assert_rel(
        "p goal 0.85",
        outcomes[2].p_pass,
        0.012_165_191_906_167_08,
        1e-9,
    );
    assert!(outcomes.iter().all(|o| o.decision == Decision::Pass));
    let family = decide_family(&outcomes, 0.05).unwrap();
    assert!(family.iter().all(|f| f.decision == Decision::Pass));
    assert_rel(
        "adjusted 0",
        family[0].adjusted_p_pass,
        3.0 * outcomes[0].p_pass,
        1e-12,
    );
    assert_rel(
        "adjusted 2",
        family[2].adjusted_p_pass,
        2.0 * outcomes[2].p_pass,
        1e-12,
    );
    assert_rel(
        "adjusted 1",
        family[1].adjusted_p_pass,
        2.0 * outcomes[2].p_pass,
        1e-12,
    );
    // At family level 0.02 the step-down stops at the second smallest (0.0243 ≥ 0.02).
    let family = decide_family(&outcomes, 0.02).unwrap();
    let decisions: Vec<Decision> = family.iter().map(|f| f.decision).collect();
    assert_eq!(
        decisions,
        [
            Decision::Pass,
            Decision::Inconclusive,
            Decision::Inconclusive
        ]
    );
}

#[test]
fn order_statistic_bounds_known_ranks() {
    // n = 59, q = 0.95, 95 %: P(Bin(59, 0.95) ≥ 59) = 0.95^59 = 0.0485 < 0.05, so the upper bound
    // of the 95 % quantile is the sample maximum; with 58 runs there is none (0.95^58 = 0.0510).
    let sample: Vec<f64> = (1..=59).map(f64::from).collect();
    let b = quantile_upper_bound(&sample, 0.95, 0.95).unwrap();
    assert_eq!((b.rank, b.value), (Some(59), Some(59.0)));
    let b = quantile_upper_bound(&sample[..58], 0.95, 0.95).unwrap();
    assert_eq!((b.rank, b.value), (None, None));
    // Median of n = 20 at 95 %: P(Bin(20, 1/2) ≥ 15) = 0.0207 < 0.05 ≤ P(≥ 14) = 0.0577, so the
    // upper bound is X_(15); by symmetry the lower bound is X_(6) (P(≤ 5) = 0.0207).
    let sample: Vec<f64> = (1..=20).rev().map(|i| f64::from(i) * 0.5).collect();
    let b = quantile_upper_bound(&sample, 0.5, 0.95).unwrap();
    assert_eq!((b.rank, b.value), (Some(15), Some(7.5)));
    let b = quantile_lower_bound(&sample, 0.5, 0.95).unwrap();
    assert_eq!((b.rank, b.value), (Some(6), Some(3.0)));
    assert!(quantile_upper_bound(&[1.0, f64::NAN], 0.5, 0.95).is_err());
}

/// The margin's sign is the verdict: the order-statistic bound lies on the claim's side of `t`
/// exactly when the binomial claim on the indicator passes, including ties at `t`.
#[test]
fn quantile_margin_agrees_with_verdict() {
    let sample: Vec<f64> = (0..200).map(|i| f64::from((i * 37) % 101) / 10.0).collect();
    for &q in &[0.05, 0.5, 0.9, 0.95] {
        for ti in 0..=110 {
            let t = f64::from(ti) / 10.0;
            for side in [QuantileSide::AtMost, QuantileSide::AtLeast] {
                let o = decide_quantile(&sample, side, q, t, 0.95).unwrap();
                let passes = o.outcome.decision == Decision::Pass;
                match o.margin {
                    Some(m) => assert_eq!(passes, m >= 0.0, "q {q} t {t} {side:?}: {o:?}"),
                    None => assert!(!passes),
                }
            }
        }
    }
}

#[test]
fn quantile_claim_counts_the_indicator() {
    // Times to goal 1..=100 s; "the 90 % quantile is at most 95 s": 95 of 100 runs are ≤ 95 s,
    // P(Bin(100, 0.9) ≥ 95) = 0.0576 > 0.05, inconclusive; at most 97 s: 97 runs,
    // P(Bin(100, 0.9) ≥ 97) = 0.0078 < 0.05, pass.
    let times: Vec<f64> = (1..=100).map(f64::from).collect();
    let o = decide_quantile(&times, QuantileSide::AtMost, 0.9, 95.0, 0.95).unwrap();
    assert_eq!(
        (o.outcome.k, o.outcome.decision),
        (95, Decision::Inconclusive)
    );
    assert_eq!(o.empirical, Some(90.0));
    let o = decide_quantile(&times, QuantileSide::AtMost, 0.9, 97.0, 0.95).unwrap();
    assert_eq!((o.outcome.k, o.outcome.decision), (97, Decision::Pass));
    // The bound is X_(r) with r the smallest rank with P(Bin(100, 0.9) ≥ r) < 0.05: r = 95 + 1.
    assert_eq!(o.bound.rank, Some(96));
    assert_eq!(o.margin, Some(97.0 - 96.0));
    // "The 5 % quantile of the minimum distance is at least 0.3 m": claim P(D < 0.3) ≤ 0.05.
    let distances: Vec<f64> = (0..100).map(|i| 0.31 + f64::from(i) * 0.01).collect();
    let o = decide_quantile(&distances, QuantileSide::AtLeast, 0.05, 0.3, 0.95).unwrap();
    assert_eq!((o.outcome.k, o.outcome.decision), (0, Decision::Pass));
    assert!(o.margin.unwrap() > 0.0);
}
