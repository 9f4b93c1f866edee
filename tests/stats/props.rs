//! Invariants, by proptest.
use crowdspec::verify::stats::binomial;
use crowdspec::verify::stats::{holm, lower_bound, round_down, round_up, two_sided, upper_bound};
use proptest::prelude::*;

fn counts() -> impl Strategy<Value = (u64, u64)> {
    (1_u64..2_000_000).prop_flat_map(|n| (0..=n, Just(n)))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Bounds are finite, ordered around `k/n`, nested in the two-sided interval, and solve
    /// their defining equations `P(X ≤ k | U) = α`, `P(X ≥ k | L) = α`.
    #[test]
    fn bounds_are_valid((k, n) in counts(), c in 0.5_f64..0.9999) {
        let alpha = 1.0 - c;
        let u = upper_bound(k, n, c).unwrap();
        let l = lower_bound(k, n, c).unwrap();
        let i = two_sided(k, n, c).unwrap();
        let p_hat = k as f64 / n as f64;
        prop_assert!(u.is_finite() && l.is_finite());
        prop_assert!(0.0 <= i.lower && i.lower <= l && l <= p_hat);
        prop_assert!(p_hat <= u && u <= i.upper && i.upper <= 1.0);
        if k < n {
            let tail = binomial::cdf(k, n, u);
            prop_assert!((tail - alpha).abs() <= 1e-6 * alpha, "P(X ≤ k | U) = {}", tail);
            prop_assert!(upper_bound(k + 1, n, c).unwrap() > u);
        }
        if k > 0 {
            let tail = binomial::sf(k, n, l);
            prop_assert!((tail - alpha).abs() <= 1e-6 * alpha, "P(X ≥ k | L) = {}", tail);
        }
    }

    /// The two tails and the point probability are consistent: `P(X ≤ k) + P(X ≥ k + 1) = 1`.
    #[test]
    fn tails_are_complementary((k, n) in (1_u64..5000).prop_flat_map(|n| (0..n, Just(n))),
                               p in 0.0_f64..1.0) {
        let total = binomial::cdf(k, n, p) + binomial::sf(k + 1, n, p);
        prop_assert!((total - 1.0).abs() < 1e-10, "{}", total);
        let pmf = binomial::pmf(k, n, p);
        let diff = binomial::cdf(k, n, p) - if k == 0 { 0.0 } else { binomial::cdf(k - 1, n, p) };
        prop_assert!((pmf - diff).abs() < 1e-10, "{} vs {}", pmf, diff);
    }

    #[test]
    fn safe_rounding(x in -1e6_f64..1e6, d in 0_usize..10) {
        let (up, down) = (round_up(x, d), round_down(x, d));
        prop_assert!(down <= x && x <= up);
        prop_assert!(up - down <= 10_f64.powi(-(d as i32)) + 1e-9 * x.abs());
    }

    /// Holm's rejections equal the naive step-down definition.
    #[test]
    fn holm_is_the_step_down(p in proptest::collection::vec(0.0_f64..0.2, 0..12),
                             alpha in 0.01_f64..0.2) {
        let r = holm(&p, alpha).unwrap();
        let mut sorted: Vec<f64> = p.clone();
        sorted.sort_by(f64::total_cmp);
        let m = p.len();
        let rejected = sorted
            .iter()
            .enumerate()
            .take_while(|&(j, &pj)| (m - j) as f64 * pj < alpha)
            .count();
        prop_assert_eq!(r.rejected.iter().filter(|&&x| x).count(), rejected);
        for (i, &pi) in p.iter().enumerate() {
            prop_assert!(r.adjusted[i] >= pi && r.adjusted[i] <= 1.0);
            prop_assert_eq!(r.rejected[i], r.adjusted[i] < alpha);
        }
    }
}
