//! Holm-Bonferroni against worked examples.
use super::assert_rel;
use crowdspec::verify::stats::holm;

/// The worked example of the Wikipedia article "Holm–Bonferroni method": four hypotheses with
/// p-values 0.01, 0.04, 0.03, 0.005 at α = 0.05. Sorted: 0.005 < 0.05/4, 0.01 < 0.05/3,
/// 0.03 ≥ 0.05/2: H4 and H1 are rejected, H3 and H2 are not. Adjusted p-values (as R's
/// `p.adjust(c(0.01, 0.04, 0.03, 0.005), "holm")`): 0.03, 0.06, 0.06, 0.02.
#[test]
fn wikipedia_worked_example() {
    let r = holm(&[0.01, 0.04, 0.03, 0.005], 0.05).unwrap();
    assert_eq!(r.rejected, [true, false, false, true]);
    for (got, want) in r.adjusted.iter().zip([0.03, 0.06, 0.06, 0.02]) {
        assert_rel("adjusted", *got, want, 1e-12);
    }
}

/// Five p-values: the step-down stops at the first p-value above
/// its threshold even when a later one would pass on its own threshold.
#[test]
fn step_down_stops_at_first_failure() {
    // Sorted thresholds at α = 0.05 with m = 5: 0.01, 0.0125, 0.0167, 0.025, 0.05.
    let p = [0.04, 0.001, 0.013, 0.011, 0.02];
    let r = holm(&p, 0.05).unwrap();
    // 0.001 < 0.01; 0.011 < 0.0125; 0.013 < 0.0167; 0.02 < 0.025; 0.04 < 0.05: all rejected.
    assert_eq!(r.rejected, [true; 5]);
    // Raise one: 0.013 -> 0.018 ≥ 0.0167 stops the procedure; 0.02 and 0.04 are then kept too,
    // although 0.02 < 0.025 and 0.04 < 0.05.
    let r = holm(&[0.04, 0.001, 0.018, 0.011, 0.02], 0.05).unwrap();
    assert_eq!(r.rejected, [false, true, false, true, false]);
    assert_rel("monotone adjusted", r.adjusted[4], 3.0 * 0.018, 1e-12);
}

#[test]
fn holm_is_never_weaker_than_bonferroni_and_bounded_by_one() {
    let p = [0.3, 0.002, 0.9, 0.02, 0.0101, 0.6, 0.05];
    let m = p.len() as f64;
    let r = holm(&p, 0.1).unwrap();
    for (i, &pi) in p.iter().enumerate() {
        assert!(r.adjusted[i] >= pi && r.adjusted[i] <= 1.0);
        assert!(r.adjusted[i] <= (m * pi).min(1.0) + 1e-15);
        if m * pi < 0.1 {
            assert!(r.rejected[i], "Bonferroni rejects {pi}");
        }
    }
}

#[test]
fn edge_cases() {
    let r = holm(&[], 0.05).unwrap();
    assert!(r.adjusted.is_empty() && r.rejected.is_empty());
    let r = holm(&[0.049], 0.05).unwrap();
    assert_eq!(r.rejected, [true]);
    // Ties keep their input order and share the adjusted value.
    let r = holm(&[0.02, 0.02], 0.05).unwrap();
    assert_eq!(r.adjusted, [0.04, 0.04]);
    assert!(holm(&[0.5, f64::NAN], 0.05).is_err());
    assert!(holm(&[1.2], 0.05).is_err());
    assert!(holm(&[0.1], 0.0).is_err());
}

/// Benjamini-Hochberg on the same four p-values: sorted `m p_(j) / j` = 0.02, 0.02, 0.04, 0.04
/// with running minima from the top, so (as R's `p.adjust(..., "BH")`) 0.02, 0.04, 0.04, 0.02;
/// at 0.05 all four are rejected (Holm rejected two).
#[test]
fn benjamini_hochberg_worked_example() {
    use crowdspec::verify::stats::benjamini_hochberg;
    let r = benjamini_hochberg(&[0.01, 0.04, 0.03, 0.005], 0.05).unwrap();
    for (a, b) in r.adjusted.iter().zip([0.02, 0.04, 0.04, 0.02]) {
        assert_rel("BH adjusted", *a, b, 1e-12);
    }
    assert_eq!(r.rejected, [true, true, true, true]);
    let r = benjamini_hochberg(&[0.01, 0.04, 0.03, 0.005], 0.03).unwrap();
    assert_eq!(r.rejected, [true, false, false, true]);
    assert!(benjamini_hochberg(&[1.5], 0.05).is_err());
    assert!(benjamini_hochberg(&[], 0.05).unwrap().adjusted.is_empty());
}
