//! Rounding in the safe direction, for the rounded statistics stored in golden files.
//!
//! An upper bound is rounded up and a lower bound down, so the stored figure is never more
//! optimistic than the computed one. The rounding is exact: the decimal expansion of an `f64` is
//! finite, Rust prints it exactly for any precision, and the digits beyond `decimals` decide. So
//! `round_up(0.1 + 0.2, 1)` is `0.4` (the double `0.1 + 0.2` is `0.3000000000000000444…`), while
//! `round_up(0.3, 1)` is `0.3`. The returned `f64` is the double nearest to the rounded decimal,
//! which still lies on the safe side of the input (rounding to nearest is monotone). Non-finite
//! input is returned unchanged.

/// Digits needed to print any finite `f64` exactly (the smallest subnormal has 1074 of them).
const EXACT_DIGITS: usize = 1100;

/// The smallest multiple of `10^-decimals` that is `≥ x`, as a decimal string.
pub fn format_up(x: f64, decimals: usize) -> String {
    directed(x, decimals, true)
}

/// The largest multiple of `10^-decimals` that is `≤ x`, as a decimal string.
pub fn format_down(x: f64, decimals: usize) -> String {
    directed(x, decimals, false)
}

/// `x` rounded up (towards `+∞`) to `decimals` decimals.
pub fn round_up(x: f64, decimals: usize) -> f64 {
    if !x.is_finite() {
        return x;
    }
    format_up(x, decimals).parse().unwrap_or(x)
}

/// `x` rounded down (towards `-∞`) to `decimals` decimals.
pub fn round_down(x: f64, decimals: usize) -> f64 {
    if !x.is_finite() {
        return x;
    }
    format_down(x, decimals).parse().unwrap_or(x)
}

fn directed(x: f64, decimals: usize, up: bool) -> String {
    if !x.is_finite() {
        return format!("{x}");
    }
    let negative = x < 0.0;
    // Rounding |x| away from zero is rounding up for x > 0 and down for x < 0.
    let away = up != negative;
    let exact = format!("{:.*}", EXACT_DIGITS, x.abs());
    let (int_part, frac) = exact.split_once('.').unwrap_or((exact.as_str(), ""));
    let kept = &frac[..decimals.min(frac.len())];
    let dropped_nonzero = frac[kept.len()..].bytes().any(|c| c != b'0');
    // Digits of |x| truncated to `decimals`, as one integer string.
    let mut digits: Vec<u8> = int_part.bytes().chain(kept.bytes()).collect();
    digits.resize(int_part.len() + decimals, b'0');
    if away && dropped_nonzero {
        increment(&mut digits);
    }
    let int_len = digits.len() - decimals;
    let mut out = String::with_capacity(digits.len() + 2);
    let is_zero = digits.iter().all(|&c| c == b'0');
    if negative && !is_zero {
        out.push('-');
    }
    out.push_str(std::str::from_utf8(&digits[..int_len]).unwrap_or("0"));
    if decimals > 0 {
        out.push('.');
        out.push_str(std::str::from_utf8(&digits[int_len..]).unwrap_or(""));
    }
    out
}

/// Adds one to a string of decimal digits, growing it on overflow (`999` becomes `1000`).
fn increment(digits: &mut Vec<u8>) {
    for c in digits.iter_mut().rev() {
        if *c == b'9' {
            *c = b'0';
        } else {
            *c += 1;
            return;
        }
    }
    digits.insert(0, b'1');
}
