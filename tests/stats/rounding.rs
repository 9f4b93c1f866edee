//! Rounding in the safe direction.
use crowdspec::verify::stats::{format_down, format_up, round_down, round_up};

#[test]
fn rounds_in_the_requested_direction() {
    assert_eq!(format_up(0.04950, 3), "0.050");
    assert_eq!(format_down(0.04950, 3), "0.049");
    assert_eq!(format_up(0.3, 1), "0.3");
    // The double 0.1 + 0.2 is 0.30000000000000004440892098500626...: above 0.3.
    assert_eq!(format_up(0.1 + 0.2, 1), "0.4");
    assert_eq!(format_down(0.1 + 0.2, 1), "0.3");
    // The double 0.57 is 0.56999999999999995115018691649311...: below 0.57.
    assert_eq!(format_up(0.57, 2), "0.57");
    assert_eq!(format_down(0.57, 2), "0.56");
    assert_eq!(format_up(9.999, 2), "10.00");
    assert_eq!(format_up(-1.25, 1), "-1.2");
    assert_eq!(format_down(-1.25, 1), "-1.3");
    assert_eq!(format_up(-0.04, 1), "0.0");
    assert_eq!(format_up(2.5, 0), "3");
    assert_eq!(format_down(2.5, 0), "2");
    assert_eq!(format_up(0.0, 2), "0.00");
    assert_eq!(format_up(5e-324, 4), "0.0001");
    assert_eq!(format_down(5e-324, 4), "0.0000");
}

#[test]
fn rounded_values_stay_on_the_safe_side() {
    let mut x = 0.000_123_456_789_f64;
    while x < 1e6 {
        for d in 0..8 {
            let up = round_up(x, d);
            let down = round_down(x, d);
            assert!(up >= x && down <= x, "{x} at {d}: {down} {up}");
            assert!(
                up - down <= 10_f64.powi(-(d as i32)) + 1e-12 * x,
                "{x} at {d}"
            );
            assert!(round_up(-x, d) == -down && round_down(-x, d) == -up);
        }
        x *= 1.37;
    }
    assert!(round_up(f64::NAN, 2).is_nan());
    assert_eq!(round_down(f64::INFINITY, 2), f64::INFINITY);
}
