//! Known-answer tests for the statistics (`crowdspec::verify::stats`).
mod calibration;
mod clopper_pearson;
mod compare;
mod decide;
mod holm;
mod meta;
mod props;
mod rounding;
mod sprt;

/// `|a - b| ≤ tol · max(|b|, tiny)`, with a message naming the quantity.
#[track_caller]
pub fn assert_rel(what: &str, a: f64, b: f64, tol: f64) {
    let scale = b.abs().max(1e-300);
    assert!(
        (a - b).abs() <= tol * scale,
        "{what}: got {a:e}, expected {b:e} (relative tolerance {tol:e})"
    );
}
