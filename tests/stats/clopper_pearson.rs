//! Clopper-Pearson bounds against closed forms and published values.
use super::assert_rel;
use crowdspec::verify::stats::{
    StatsError, lower_bound, min_runs_all_success, min_runs_zero_failures, two_sided, upper_bound,
};

/// Two-sided 95 % intervals as printed by R's `binom.test(k, n)` (Clopper-Pearson, 7 significant
/// digits), each confirmed with mpmath at 40 digits; the last row is the `binom.test(682, 925)`
/// example of R's documentation.
const PUBLISHED_TWO_SIDED_95: &[(u64, u64, f64, f64)] = &[
    (0, 10, 0.0, 0.308_497_1),
    (1, 10, 0.002_528_579, 0.445_016_1),
    (3, 10, 0.066_739_51, 0.652_452_9),
    (5, 10, 0.187_086_0, 0.812_914_0),
    (9, 10, 0.554_983_9, 0.997_471_4),
    (10, 10, 0.691_502_9, 1.0),
    (682, 925, 0.707_668_3, 0.765_406_6),
];

#[test]
fn two_sided_matches_published_values() {
    for &(k, n, lower, upper) in PUBLISHED_TWO_SIDED_95 {
        let i = two_sided(k, n, 0.95).expect("valid input");
        // Published to 7 significant digits.
        assert!(
            (i.lower - lower).abs() < 1e-7,
            "({k}, {n}) lower {}",
            i.lower
        );
        assert!(
            (i.upper - upper).abs() < 1e-7,
            "({k}, {n}) upper {}",
            i.upper
        );
    }
}

/// One-sided 95 % bounds computed to 10 digits with mpmath (40-digit arithmetic, bisection on
/// the regularized incomplete beta function).
#[test]
fn one_sided_matches_high_precision_values() {
    let cases: &[(u64, u64, f64, f64)] = &[
        (1, 10, 0.005_116_196_892, 0.394_163_302_4),
        (3, 10, 0.087_264_433_91, 0.606_624_216_1),
        (5, 10, 0.222_441_101, 0.777_558_899),
        (9, 10, 0.605_836_697_6, 0.994_883_803_1),
        (1, 20, 0.002_561_378_777, 0.216_106_164_2),
        (7, 30, 0.114_986_895_6, 0.393_947_422_5),
        (682, 925, 0.712_412_924_4, 0.761_055_274_7),
    ];
    for &(k, n, lower, upper) in cases {
        assert_rel(
            "lower",
            lower_bound(k, n, 0.95).expect("valid"),
            lower,
            1e-9,
        );
        assert_rel(
            "upper",
            upper_bound(k, n, 0.95).expect("valid"),
            upper,
            1e-9,
        );
    }
}

#[test]
fn zero_and_all_events_are_closed_form() {
    for n in [1_u64, 2, 7, 59, 299, 1000, 1_000_000] {
        for c in [0.5, 0.9, 0.95, 0.99, 0.999] {
            let a = 1.0 - c;
            let nf = n as f64;
            let u = upper_bound(0, n, c).unwrap();
            // (1 - U)^n = α, checked in logarithms (1 - α^(1/n) itself cancels at large n).
            assert_rel("n ln(1 - U(0, n))", nf * (-u).ln_1p(), a.ln(), 1e-12);
            assert!(
                (u - (1.0 - a.powf(1.0 / nf))).abs() < 1e-15,
                "U(0, {n}) = {u}"
            );
            assert_eq!(lower_bound(0, n, c).unwrap(), 0.0);
            assert_eq!(upper_bound(n, n, c).unwrap(), 1.0);
            assert_rel(
                "L(n, n)",
                lower_bound(n, n, c).unwrap(),
                a.powf(1.0 / nf),
                1e-12,
            );
            let i = two_sided(0, n, c).unwrap();
            assert_eq!(i.lower, 0.0);
            assert_rel(
                "two-sided U(0, n)",
                nf * (-i.upper).ln_1p(),
                (a / 2.0).ln(),
                1e-12,
            );
            let i = two_sided(n, n, c).unwrap();
            assert_eq!(i.upper, 1.0);
            assert_rel(
                "two-sided L(n, n)",
                i.lower,
                (a / 2.0).powf(1.0 / nf),
                1e-12,
            );
        }
    }
}

/// The rule of three: `U(0, n) ≈ 3/n` at 95 %, better and better as `n` grows.
#[test]
fn rule_of_three() {
    let u = upper_bound(0, 1_000_000, 0.95).unwrap();
    assert_rel("U(0, 1e6)", u, -(0.05_f64.ln()) / 1e6, 2e-6);
}

/// `k = 1` has a closed-form tail, `(1 - p)^n + n p (1 - p)^(n-1)`: at `n = 10^6` the upper bound
/// solves it equal to 0.05 (mpmath: 4.7438556382068105e-6, close to the Poisson value 4.7439e-6),
/// and the lower bound solves `1 - (1 - p)^n = 0.05`.
#[test]
fn large_n_one_event() {
    let n = 1_000_000;
    assert_rel(
        "U(1, 1e6)",
        upper_bound(1, n, 0.95).unwrap(),
        4.743_855_638_206_810_5e-6,
        1e-8,
    );
    assert_rel(
        "L(1, 1e6)",
        lower_bound(1, n, 0.95).unwrap(),
        5.129_329_307_204_953e-8,
        1e-8,
    );
    // Symmetry: L(k, n) = 1 - U(n - k, n).
    let l = lower_bound(n - 1, n, 0.95).unwrap();
    assert_rel("1 - L(n-1, n)", 1.0 - l, 4.743_855_638_206_810_5e-6, 1e-6);
}

/// At `n = 10^6` and `k = n/2` the exact bounds agree with the normal approximation
/// `1/2 ± z sqrt(1/(4n))` to `O(1/n)`.
#[test]
fn large_n_half() {
    let n = 1_000_000_u64;
    let z = 1.644_853_626_951_472_2; // standard normal 0.95 quantile
    let half_width = z * (0.25 / n as f64).sqrt();
    let u = upper_bound(n / 2, n, 0.95).unwrap();
    let l = lower_bound(n / 2, n, 0.95).unwrap();
    assert!((u - (0.5 + half_width)).abs() < 3e-6, "U = {u}");
    assert!((l - (0.5 - half_width)).abs() < 3e-6, "L = {l}");
    assert!((u - 0.5 - (0.5 - l)).abs() < 1e-9, "symmetric: {l} {u}");
    // mpmath, 30 digits, summing the 12 001 binomial terms within 24 standard deviations below
    // k and bisecting: U(5e5, 1e6) = 0.500822926050523.
    assert_rel("U(5e5, 1e6)", u, 0.500_822_926_050_523, 1e-12);
}

#[test]
fn bounds_are_finite_ordered_and_monotone() {
    for &n in &[1_u64, 2, 3, 10, 37, 200, 1001, 20_000, 1_000_000] {
        let ks: Vec<u64> = if n <= 200 {
            (0..=n).collect()
        } else {
            let mut v = vec![0, 1, 2, 3, n / 1000, n / 10, n / 3, n / 2, n - 3, n - 1, n];
            v.sort_unstable();
            v.dedup();
            v
        };
        let mut previous = (-1.0_f64, -1.0_f64);
        for &k in &ks {
            let u = upper_bound(k, n, 0.95).unwrap();
            let l = lower_bound(k, n, 0.95).unwrap();
            let i = two_sided(k, n, 0.95).unwrap();
            for v in [u, l, i.lower, i.upper] {
                assert!(v.is_finite() && (0.0..=1.0).contains(&v), "({k}, {n}): {v}");
            }
            let p_hat = k as f64 / n as f64;
            assert!(l <= p_hat && p_hat <= u, "({k}, {n}): {l} {p_hat} {u}");
            assert!(
                i.lower <= l && u <= i.upper,
                "({k}, {n}): two-sided is wider"
            );
            assert!(
                u > previous.1 && l > previous.0,
                "({k}, {n}): monotone in k"
            );
            previous = (l, u);
            if k < n {
                // One more run without an event lowers both bounds.
                assert!(
                    upper_bound(k, n + 1, 0.95).unwrap() < u,
                    "({k}, {n}): U in n"
                );
                assert!(
                    lower_bound(k, n + 1, 0.95).unwrap() <= l,
                    "({k}, {n}): L in n"
                );
            }
        }
    }
}

#[test]
fn no_runs_gives_the_unit_interval() {
    assert_eq!(upper_bound(0, 0, 0.95).unwrap(), 1.0);
    assert_eq!(lower_bound(0, 0, 0.95).unwrap(), 0.0);
    let i = two_sided(0, 0, 0.95).unwrap();
    assert_eq!((i.lower, i.upper), (0.0, 1.0));
}

#[test]
fn bad_input_is_an_error() {
    assert_eq!(
        upper_bound(3, 2, 0.95),
        Err(StatsError::CountExceedsRuns { k: 3, n: 2 })
    );
    for c in [0.0, 1.0, -0.1, 1.5, f64::NAN] {
        assert!(matches!(
            lower_bound(1, 2, c),
            Err(StatsError::Confidence(_))
        ));
    }
    assert!(min_runs_zero_failures(0.0, 0.95).is_err());
    assert!(min_runs_zero_failures(1.0, 0.95).is_err());
    assert!(min_runs_all_success(f64::NAN, 0.95).is_err());
    assert!(
        min_runs_zero_failures(1e-300, 0.95).is_err(),
        "more than 2^53 runs"
    );
}

#[test]
fn minimum_runs_known_answers() {
    // The examples: 59 runs for δ = 0.05 and 299 for δ = 0.01 at 95 %.
    assert_eq!(min_runs_zero_failures(0.05, 0.95).unwrap(), 59);
    assert_eq!(min_runs_zero_failures(0.01, 0.95).unwrap(), 299);
    // ln(0.01)/ln(0.95) = 89.78, ln(0.05)/ln(0.999) = 2994.2, ln(0.001)/ln(0.99) = 687.3.
    assert_eq!(min_runs_zero_failures(0.05, 0.99).unwrap(), 90);
    assert_eq!(min_runs_zero_failures(0.001, 0.95).unwrap(), 2995);
    assert_eq!(min_runs_zero_failures(0.01, 0.999).unwrap(), 688);
    assert_eq!(min_runs_all_success(0.95, 0.95).unwrap(), 59);
    assert_eq!(min_runs_all_success(0.99, 0.95).unwrap(), 299);
    // A loose claim needs a single run: U(0, 1) = 0.05 < 0.5.
    assert_eq!(min_runs_zero_failures(0.5, 0.95).unwrap(), 5);
    assert_eq!(min_runs_zero_failures(0.96, 0.95).unwrap(), 1);
}

/// The minimum is exact: at `n` zero events pass, at `n - 1` they do not.
#[test]
fn minimum_runs_is_the_boundary() {
    for delta in [0.2, 0.1, 0.05, 0.02, 0.01, 0.005, 0.001] {
        for c in [0.9, 0.95, 0.99] {
            let n = min_runs_zero_failures(delta, c).unwrap();
            assert!(upper_bound(0, n, c).unwrap() < delta, "{delta} {c} {n}");
            assert!(
                upper_bound(0, n - 1, c).unwrap() >= delta,
                "{delta} {c} {n}"
            );
            let n = min_runs_all_success(1.0 - delta, c).unwrap();
            assert!(lower_bound(n, n, c).unwrap() > 1.0 - delta);
            assert!(lower_bound(n - 1, n - 1, c).unwrap() <= 1.0 - delta);
        }
    }
}
