//! Metric known answers.
use crowdspec::predict::metrics::{
    MetricAccumulator, NOMINAL_1SIGMA, NOMINAL_2SIGMA, chi2_2_quantile, gaussian_nll,
};
use nalgebra::{Cholesky, Matrix2, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

#[test]
fn nll_of_a_known_gaussian_matches_its_closed_form() {
    let mu = Vector2::new(1.0, -2.0);
    let cov = Matrix2::new(0.5, 0.2, 0.2, 0.3);
    let y = Vector2::new(1.4, -1.5);
    // closed form: 0.5 d^T S^-1 d + 0.5 ln det S + ln 2 pi
    let det: f64 = 0.5 * 0.3 - 0.2 * 0.2;
    let (dx, dy) = (0.4, 0.5);
    let m2 = (0.3 * dx * dx - 2.0 * 0.2 * dx * dy + 0.5 * dy * dy) / det;
    let expected = 0.5 * m2 + 0.5 * det.ln() + (2.0 * std::f64::consts::PI).ln();
    let got = gaussian_nll(&y, &mu, &cov).expect("defined");
    assert!((got - expected).abs() < 1e-12, "{got} vs {expected}");
    // standard normal at its mean: ln 2 pi
    let z = gaussian_nll(&Vector2::zeros(), &Vector2::zeros(), &Matrix2::identity()).unwrap();
    assert!((z - (2.0 * std::f64::consts::PI).ln()).abs() < 1e-12);
    assert!(gaussian_nll(&y, &mu, &Matrix2::zeros()).is_none());
    assert!((chi2_2_quantile(0.95) - 5.991_464_547).abs() < 1e-8);
}

#[test]
fn coverage_of_samples_from_the_predicted_gaussian_is_nominal() {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let steps = 12;
    let n = 4000;
    let mut acc = MetricAccumulator::new(steps);
    let covs: Vec<Matrix2<f64>> = (0..steps)
        .map(|k| {
            let s = 0.05 * (k + 1) as f64;
            Matrix2::new(s, 0.3 * s, 0.3 * s, 0.5 * s)
        })
        .collect();
    let means: Vec<Vector2<f64>> = (0..steps).map(|k| Vector2::new(k as f64, 1.0)).collect();
    for _ in 0..n {
        let truth: Vec<Vector2<f64>> = (0..steps)
            .map(|k| {
                let l = Cholesky::new(covs[k]).expect("pd").l();
                let z = Vector2::new(
                    StandardNormal.sample(&mut rng),
                    StandardNormal.sample(&mut rng),
                );
                means[k] + l * z
            })
            .collect();
        acc.add(&means, &covs, &truth);
    }
    let m = acc.finish();
    // standard error of a proportion over 48000 points is at most 0.0023; allow 4 sigma
    let tol = 4.0 * (0.25f64 / (n * steps) as f64).sqrt();
    assert!((m.coverage_1sigma - NOMINAL_1SIGMA).abs() < tol, "{m:?}");
    assert!((m.coverage_2sigma - NOMINAL_2SIGMA).abs() < tol, "{m:?}");
    assert!((m.coverage_95 - 0.95).abs() < tol, "{m:?}");
    assert!(m.mace < tol, "{m:?}");
    assert!(m.ade < 1e9 && m.nll.is_some());
    // a too-wide Gaussian over-covers and has a large MACE
    let mut wide = MetricAccumulator::new(1);
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    for _ in 0..2000 {
        let z = Vector2::new(
            StandardNormal.sample(&mut rng),
            StandardNormal.sample(&mut rng),
        );
        wide.add(&[Vector2::zeros()], &[Matrix2::identity() * 9.0], &[z]);
    }
    let w = wide.finish();
    assert!(w.coverage_1sigma > 0.85 && w.mace > 0.2, "{w:?}");
}

#[test]
fn ade_and_fde_of_a_known_offset() {
    let mut acc = MetricAccumulator::new(3);
    let mean = [Vector2::zeros(); 3];
    let truth = [
        Vector2::new(3.0, 4.0),
        Vector2::new(0.0, 1.0),
        Vector2::new(0.0, 2.0),
    ];
    acc.add(&mean, &[Matrix2::identity(); 3], &truth);
    let m = acc.finish();
    assert!((m.ade - 8.0 / 3.0).abs() < 1e-12);
    assert!((m.fde - 2.0).abs() < 1e-12);
    assert_eq!(m.n, 1);
}
