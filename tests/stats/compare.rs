//! Exact McNemar and Fisher tests against hand computations and statrs.
use super::assert_rel;
use crowdspec::verify::stats::{
    ChangeTest, fisher_exact, mcnemar_exact, paired_change, unpaired_change,
};
use statrs::stats_tests::{Alternative, fishers_exact};

/// Hand computations: `p = 2 · Σ_{i ≤ min(b, c)} C(b+c, i) / 2^(b+c)`, capped at 1.
#[test]
fn mcnemar_by_hand() {
    // b = 1, c = 9: 2 · (1 + 10) / 1024 = 0.021484375.
    assert_rel("1, 9", mcnemar_exact(1, 9), 22.0 / 1024.0, 1e-12);
    assert_rel("9, 1", mcnemar_exact(9, 1), 22.0 / 1024.0, 1e-12);
    // b = 0, c = 5: 2 / 32 = 0.0625 (five discordant pairs can never be significant at 5 %).
    assert_rel("0, 5", mcnemar_exact(0, 5), 0.0625, 1e-12);
    // b = 2, c = 12: 2 · (1 + 14 + 91) / 16384 = 0.012939453125.
    assert_rel("2, 12", mcnemar_exact(2, 12), 212.0 / 16384.0, 1e-12);
    // b = 10, c = 25 (mpmath, 30 digits): 0.0166738478001.
    assert_rel("10, 25", mcnemar_exact(10, 25), 0.016_673_847_800_1, 1e-9);
    assert_eq!(mcnemar_exact(3, 3), 1.0);
    assert_eq!(mcnemar_exact(0, 0), 1.0);
}

/// Hand computations of the two-sided test (sum of the hypergeometric probabilities of all tables
/// at most as likely as the observed one).
#[test]
fn fisher_by_hand() {
    // Fisher's tea tasting, [[3, 1], [1, 3]]: probabilities (1, 16, 36, 16, 1)/70; tables no more
    // likely than 16/70 sum to 34/70.
    assert_rel("tea", fisher_exact([[3, 1], [1, 3]]), 34.0 / 70.0, 1e-12);
    // [[1, 9], [11, 3]] (Wikipedia "Fisher's exact test"): 0.002759.
    assert_rel(
        "wikipedia",
        fisher_exact([[1, 9], [11, 3]]),
        0.002_759_456_185_22,
        1e-9,
    );
    // [[0, 10], [5, 5]]: C(15,5)... = (C(10,0)C(10,5) + C(10,5)C(10,0)) / C(20,5) = 504/15504.
    assert_rel(
        "zeros",
        fisher_exact([[0, 10], [5, 5]]),
        504.0 / 15504.0,
        1e-12,
    );
    // Larger tables, mpmath with 40 digits.
    assert_rel(
        "2/100 vs 10/100",
        fisher_exact([[2, 98], [10, 90]]),
        0.033_040_109_324_2,
        1e-8,
    );
    assert_rel(
        "12/200 vs 3/200",
        fisher_exact([[12, 188], [3, 197]]),
        0.031_867_041_512_5,
        1e-8,
    );
    // Degenerate margins.
    assert_eq!(fisher_exact([[0, 0], [3, 4]]), 1.0);
    assert_eq!(fisher_exact([[0, 5], [0, 4]]), 1.0);
}

/// statrs' `fishers_exact` (a port of scipy's) agrees on a grid of tables.
#[test]
fn fisher_agrees_with_statrs() {
    for a in 0..8_u64 {
        for b in 0..8_u64 {
            for c in 0..8_u64 {
                for d in [0_u64, 1, 4, 9] {
                    let ours = fisher_exact([[a, b], [c, d]]);
                    let theirs = fishers_exact(&[a, b, c, d], Alternative::TwoSided).unwrap();
                    assert!(
                        (ours - theirs).abs() <= 1e-9 * theirs.max(1e-300) + 1e-12,
                        "[[{a}, {b}], [{c}, {d}]]: {ours} vs statrs {theirs}"
                    );
                }
            }
        }
    }
}

#[test]
fn paired_and_unpaired_changes() {
    // Paired: 100 seeds, 3 collisions before on seeds 0..3, 15 after on seeds 2..17:
    // discordant b = 2 (seeds 0, 1), c = 14 (seeds 3..17).
    let before: Vec<bool> = (0..100).map(|i| i < 3).collect();
    let after: Vec<bool> = (0..100).map(|i| (2..17).contains(&i)).collect();
    let c = paired_change(&before, &after, 0.05).unwrap();
    assert_eq!(c.test, ChangeTest::McNemar);
    assert_rel("p", c.p_value, mcnemar_exact(2, 14), 1e-15);
    assert!(c.significant);
    assert_eq!((c.before, c.after), (0.03, 0.15));
    assert!(paired_change(&before, &after[..99], 0.05).is_err());
    // Unpaired: 2/100 vs 10/100 is significant at 5 %, 3/100 vs 5/100 is noise.
    let c = unpaired_change(2, 100, 10, 100, 0.05).unwrap();
    assert!(c.significant && c.test == ChangeTest::Fisher);
    assert!(!unpaired_change(3, 100, 5, 100, 0.05).unwrap().significant);
    assert!(unpaired_change(101, 100, 5, 100, 0.05).is_err());
}

/// The sign test by hand: 8 rises and 1 fall (one tie dropped) give
/// `p = 2 (C(9,0) + C(9,1)) / 2^9 = 20/512`; the effect sizes are the median and mean change.
#[test]
fn sign_test_by_hand() {
    use crowdspec::verify::stats::sign_test;
    let mut pairs: Vec<(f64, f64)> = (0..8).map(|i| (1.0, 1.5 + f64::from(i))).collect();
    pairs.push((2.0, 1.0));
    pairs.push((3.0, 3.0));
    let t = sign_test(&pairs);
    assert_eq!((t.pairs, t.increased, t.decreased), (10, 8, 1));
    assert_rel("sign test p", t.p_value, 20.0 / 512.0, 1e-12);
    // Changes: -1, 0, 0.5, 1.5, ..., 7.5; median of ten = (2.5 + 3.5) / 2.
    assert_rel("median change", t.median_change, 3.0, 1e-12);
    assert_rel("mean change", t.mean_change, (32.0 - 1.0) / 10.0, 1e-12);
    let none = sign_test(&[]);
    assert_eq!(
        (none.pairs, none.p_value, none.median_change),
        (0, 1.0, 0.0)
    );
}
