//! Wald's SPRT: exact characteristics, Wald's formulas, and seeded simulation.
//!
//! Three layers, each checked against the next: a seeded simulation of the test, the exact
//! decision probabilities and sample-size moments of the truncated test (dynamic programming
//! over the event count), and Wald's approximations. Simulation against the exact values is
//! tight (a few standard errors); exact against Wald is as loose as Wald's neglect of the
//! overshoot requires, with that slack bounded by Wald's identity.
use super::assert_rel;
use crowdspec::verify::stats::{
    Boundaries, Decision, Sprt, SprtSettings, SprtState, exact_characteristics, wald_approximation,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn guaranteed() -> Sprt {
    Sprt::new(SprtSettings::default()).unwrap()
}

fn wald() -> Sprt {
    Sprt::with_boundaries(SprtSettings::default(), Boundaries::Wald).unwrap()
}

/// The design points of the default settings: `δ = 0.05`, `p1 = 0.025`.
const DELTA: f64 = 0.05;
const P1: f64 = 0.025;

#[test]
fn boundaries_and_updates() {
    let mut t = Sprt::new(SprtSettings::default()).unwrap();
    let (b, a) = t.boundaries();
    assert_rel("a", a, 20.0_f64.ln(), 1e-15);
    assert_rel("b", b, 0.1_f64.ln(), 1e-15);
    // A clean run adds ln(0.975/0.95) = 0.025975; ln 20 / 0.025975 = 115.3, so 116 clean runs
    // accept H1.
    for i in 1..116 {
        assert_eq!(t.update(false), SprtState::Continue, "run {i}");
    }
    assert_eq!(t.update(false), SprtState::AcceptH1);
    assert_eq!(t.state().decision(), Some(Decision::Pass));
    // Stopped: further runs are ignored.
    assert_eq!(t.update(true), SprtState::AcceptH1);
    assert_eq!(t.counts(), (116, 0));
    // Events in a row: 3 ln(1/2) = -2.08 > ln 0.1 = -2.30, 4 ln(1/2) = -2.77 ≤ -2.30.
    let mut t = Sprt::new(SprtSettings::default()).unwrap();
    assert_eq!(t.update(true), SprtState::Continue);
    assert_eq!(t.update(true), SprtState::Continue);
    assert_eq!(t.update(true), SprtState::Continue);
    assert_eq!(t.update(true), SprtState::AcceptH0);
    assert_rel("llr", t.log_likelihood_ratio(), 4.0 * 0.5_f64.ln(), 1e-15);
    // Truncation at max_runs: alternate so that the walk stays inside.
    let mut t = Sprt::new(SprtSettings {
        max_runs: 3,
        ..SprtSettings::default()
    })
    .unwrap();
    t.update(false);
    t.update(true);
    assert_eq!(t.update(false), SprtState::Truncated);
    assert_eq!(t.state().decision(), Some(Decision::Inconclusive));
}

#[test]
fn invalid_settings_are_errors() {
    let bad = [
        SprtSettings {
            delta: 0.0,
            ..SprtSettings::default()
        },
        SprtSettings {
            ratio: 1.0,
            ..SprtSettings::default()
        },
        SprtSettings {
            alpha: 0.6,
            beta: 0.5,
            ..SprtSettings::default()
        },
        SprtSettings {
            max_runs: 0,
            ..SprtSettings::default()
        },
        SprtSettings {
            beta: f64::NAN,
            ..SprtSettings::default()
        },
    ];
    for s in bad {
        assert!(Sprt::new(s).is_err(), "{s:?}");
    }
}

/// Wald's formulas at the design points, computed by hand: with `A = 18`, `B = 0.1/0.95`,
/// `L(δ) = (A - 1)/(A - B) = 0.95 = 1 - α`, `L(p1) = β`; `E_δ[z] = 0.05 ln 0.5 + 0.95
/// ln(0.975/0.95) = -0.0099878`, `E_δ[N] = (0.95 ln B + 0.05 ln A)/E_δ[z] = 199.81`,
/// `E_{p1}[N] = 297.12`; at the rate `s = z0/(z0 - z1) = 0.036121` where the drift vanishes,
/// `E_s[N] = -ln A ln B / E_s[z²] = 361.41`.
#[test]
fn wald_formulas_known_values() {
    let s = &wald();
    let w = wald_approximation(s, DELTA).unwrap();
    assert_rel("h(δ)", w.h, 1.0, 1e-9);
    assert_rel("L(δ)", w.accept_h0, 0.95, 1e-9);
    assert_rel("E_δ[N]", w.expected_runs, 199.807_550_732_016_15, 1e-8);
    let w = wald_approximation(s, P1).unwrap();
    assert_rel("h(p1)", w.h, -1.0, 1e-9);
    assert_rel("L(p1)", w.accept_h0, 0.1, 1e-9);
    assert_rel("E_p1[N]", w.expected_runs, 297.121_507_025_036_9, 1e-8);
    let w = wald_approximation(s, 0.036_121_078_637_324_854).unwrap();
    assert!(w.h.abs() < 1e-6, "h = {}", w.h);
    assert_rel("E_s[N]", w.expected_runs, 361.406_820_677_390_67, 1e-4);
    // Guaranteed boundaries A = 20, B = 0.1: L(δ) = 19/19.9, L(p1) = (1/20 - 1)/(1/20 - 10).
    let g = &guaranteed();
    assert_rel(
        "L_g(δ)",
        wald_approximation(g, DELTA).unwrap().accept_h0,
        19.0 / 19.9,
        1e-9,
    );
    assert_rel(
        "L_g(p1)",
        wald_approximation(g, P1).unwrap().accept_h0,
        0.95 / 9.95,
        1e-9,
    );
    // Deterministic walks: no events accept H1 after ln A / z0 runs.
    let w = wald_approximation(g, 0.0).unwrap();
    assert_eq!(w.accept_h0, 0.0);
    assert_rel(
        "E_0[N]",
        w.expected_runs,
        20.0_f64.ln() / (0.975_f64 / 0.95).ln(),
        1e-12,
    );
    // The OC curve is monotone and never NaN.
    let mut last = -1.0;
    for i in 0..=400 {
        let w = wald_approximation(g, f64::from(i) / 400.0).unwrap();
        assert!(
            w.accept_h0.is_finite() && w.expected_runs.is_finite(),
            "{w:?}"
        );
        assert!(w.accept_h0 >= last - 1e-12, "{w:?}");
        last = w.accept_h0;
    }
}

/// The exact error probabilities honour the design: with the guaranteed boundaries the false
/// PASS probability is at most α at `δ` and beyond, the missed PASS at most β at `p1`; Wald's
/// boundaries only satisfy Wald's inequalities `α' ≤ α/(1-β)`, `β' ≤ β/(1-α)`.
#[test]
fn exact_errors_respect_the_design() {
    let g = &guaranteed();
    for p in [DELTA, 0.06, 0.08, 0.1, 0.3] {
        let e = exact_characteristics(g, p).unwrap();
        assert!(e.accept_h1 <= g.settings().alpha, "{e:?}");
        assert!(e.truncated < 1e-9, "{e:?}");
    }
    let e = exact_characteristics(g, P1).unwrap();
    assert!(e.accept_h0 <= g.settings().beta, "{e:?}");
    let w = &wald();
    let (alpha, beta) = (w.settings().alpha, w.settings().beta);
    let e = exact_characteristics(w, DELTA).unwrap();
    assert!(e.accept_h1 <= alpha / (1.0 - beta), "{e:?}");
    // Wald's boundaries do exceed α here: 0.0505.
    assert!(e.accept_h1 > alpha, "{e:?}");
    let e = exact_characteristics(w, P1).unwrap();
    assert!(e.accept_h0 <= beta / (1.0 - alpha), "{e:?}");
    // Probabilities add up; truncation takes the remaining mass when max_runs is small.
    let short = Sprt::new(SprtSettings {
        max_runs: 50,
        ..SprtSettings::default()
    })
    .unwrap();
    let e = exact_characteristics(&short, DELTA).unwrap();
    assert_rel("total", e.accept_h1 + e.accept_h0 + e.truncated, 1.0, 1e-12);
    assert!(e.truncated > 0.5 && e.accept_h1 == 0.0, "{e:?}");
}

/// Exact against Wald. Wald neglects the overshoot of the boundaries; with steps of
/// `z1 = ln(1/2) = -0.69` per event against `|b| ≈ 2.3` the overshoot is large enough to move the
/// OC by up to about 0.02 (measured: 0.021 at `p1`, 0.019 at 0.0375, below 0.002 elsewhere on the
/// grid): the asserts allow 0.03.
/// For `E[N]` the slack is bounded exactly by Wald's identity `E[Λ_N] = E[z] E[N]`: the test
/// stops with `Λ_N ∈ (b + z1, b]` or `[a, a + z0)`, so `E[N]` lies between
/// `(P0 b + P1 a)/E[z]` (Wald's value with exact `P0, P1`) and the same with one full step of
/// overshoot on each side.
#[test]
fn exact_against_wald() {
    for t in [guaranteed(), wald()] {
        let (b, a) = t.boundaries();
        let z1 = (P1 / DELTA).ln();
        let z0 = ((1.0 - P1) / (1.0 - DELTA)).ln();
        for p in [0.005, 0.0125, P1, 0.0375, DELTA, 0.075, 0.1, 0.2] {
            let e = exact_characteristics(&t, p).unwrap();
            let w = wald_approximation(&t, p).unwrap();
            assert!(
                (e.accept_h0 - w.accept_h0).abs() < 0.03,
                "OC at {p}: exact {e:?} vs Wald {w:?}"
            );
            let mean_z = p * z1 + (1.0 - p) * z0;
            assert_rel(
                "Wald's identity",
                e.expected_llr,
                mean_z * e.expected_runs,
                1e-9,
            );
            let (p0, p1) = (e.accept_h0, e.accept_h1);
            let no_overshoot = (p0 * b + p1 * a) / mean_z;
            let full_overshoot = (p0 * (b + z1) + p1 * (a + z0)) / mean_z;
            let (lo, hi) = if no_overshoot < full_overshoot {
                (no_overshoot, full_overshoot)
            } else {
                (full_overshoot, no_overshoot)
            };
            assert!(
                lo - 1e-9 <= e.expected_runs && e.expected_runs <= hi + 1e-9,
                "E[N] at {p}: {} not in [{lo}, {hi}]",
                e.expected_runs
            );
            // And Wald's ASN is within 15 % of the exact one (measured: at most 10.7 %, for `p ≥ 0.0375`).
            assert!(
                (e.expected_runs - w.expected_runs).abs() < 0.15 * e.expected_runs,
                "ASN at {p}: exact {} vs Wald {}",
                e.expected_runs,
                w.expected_runs
            );
        }
    }
}

/// Runs `reps` seeded SPRTs at rate `p`; returns (accept H1, accept H0, truncated) counts and
/// the mean and standard deviation of the number of runs.
fn simulate(test: &Sprt, p: f64, reps: u32, seed: u64) -> ([u32; 3], f64) {
    let mut counts = [0_u32; 3];
    let mut total = 0_u64;
    for rep in 0..reps {
        // One stream per replication, as the Monte Carlo seeds one per run index.
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ (u64::from(rep) << 20));
        let mut t = test.clone();
        let state = loop {
            let s = t.update(rng.random_bool(p));
            if s != SprtState::Continue {
                break s;
            }
        };
        counts[match state {
            SprtState::AcceptH1 => 0,
            SprtState::AcceptH0 => 1,
            _ => 2,
        }] += 1;
        total += t.counts().0;
    }
    (counts, total as f64 / f64::from(reps))
}

/// 3000 seeded replications at each rate. The decision rate is a binomial proportion, standard
/// error `sqrt(P(1-P)/3000) ≤ 0.0092`; the mean run count has standard error `sd(N)/sqrt(3000)`
/// with `sd(N)` from the exact distribution. Against the exact values we allow 4 standard errors
/// (a false alarm has probability about 6e-5 per assert; the seeds are fixed, so the test is
/// deterministic); against Wald's formulas we add the overshoot slack justified above.
#[test]
fn simulation_against_exact_and_wald() {
    let reps = 3000;
    for (i, p) in [P1, 0.0375, DELTA, 0.1].into_iter().enumerate() {
        let test = guaranteed();
        let e = exact_characteristics(&test, p).unwrap();
        let w = wald_approximation(&test, p).unwrap();
        let (counts, mean_runs) = simulate(&test, p, reps, 0x5EED_0000 + i as u64);
        let n = f64::from(reps);
        let accept_h0 = f64::from(counts[1]) / n;
        let se_rate = (e.accept_h0 * (1.0 - e.accept_h0) / n).sqrt().max(1.0 / n);
        let se_mean = e.sd_runs / n.sqrt();
        assert_eq!(counts[2], 0, "no truncation at p = {p}");
        assert!(
            (accept_h0 - e.accept_h0).abs() <= 4.0 * se_rate,
            "p = {p}: simulated P(accept H0) {accept_h0} vs exact {}",
            e.accept_h0
        );
        assert!(
            (mean_runs - e.expected_runs).abs() <= 4.0 * se_mean,
            "p = {p}: simulated E[N] {mean_runs} vs exact {} (se {se_mean})",
            e.expected_runs
        );
        assert!(
            (accept_h0 - w.accept_h0).abs() <= 0.03 + 4.0 * se_rate,
            "p = {p}: simulated P(accept H0) {accept_h0} vs Wald {}",
            w.accept_h0
        );
        assert!(
            (mean_runs - w.expected_runs).abs() <= 0.15 * w.expected_runs + 4.0 * se_mean,
            "p = {p}: simulated E[N] {mean_runs} vs Wald {}",
            w.expected_runs
        );
        // The false-pass rate at δ and above stays below α.
        if p >= DELTA {
            assert!(
                f64::from(counts[0]) / n < test.settings().alpha,
                "p = {p}: {counts:?}"
            );
        }
    }
}

/// The anytime p-value `1 / max Λ` and the fewest runs to PASS: 116 clean runs reach
/// `ln 20` (p-value ≤ 0.05 exactly then), 115 do not; an event afterwards lowers Λ but not the
/// running maximum, so the p-value never rises.
#[test]
fn anytime_p_value_and_min_runs_to_pass() {
    let t = guaranteed();
    assert_eq!(t.min_runs_to_pass(), 116);
    let mut t = Sprt::new(SprtSettings {
        max_runs: 10_000,
        ..SprtSettings::default()
    })
    .unwrap();
    assert_eq!(t.p_value(), 1.0);
    for _ in 0..115 {
        t.update(false);
    }
    assert!(t.p_value() > 0.05, "{}", t.p_value());
    assert_rel(
        "p after 115",
        t.p_value(),
        (-115.0 * (0.975_f64 / 0.95).ln()).exp(),
        1e-12,
    );
    t.update(false);
    assert!(t.p_value() <= 0.05 && t.state() == SprtState::AcceptH1);
    // At α = 0.05/12 the boundary is ln 240: 211 clean runs.
    let t = Sprt::new(SprtSettings {
        alpha: 0.05 / 12.0,
        ..SprtSettings::default()
    })
    .unwrap();
    assert_eq!(
        t.min_runs_to_pass(),
        (240_f64.ln() / (0.975_f64 / 0.95).ln()).ceil() as u64
    );
    let mut t = guaranteed();
    t.update(false);
    let p = t.p_value();
    t.update(true);
    assert_eq!(t.p_value(), p, "a lower Λ leaves the running maximum");
}

/// A rate so small that no run count comes near the boundary (`delta` 1e-20: each clean run
/// moves the log-likelihood ratio by about 5e-21) says so (`u64::MAX`, never PASS) instead of
/// counting up until the run count overflowed (a panic found by the scenario-mutation test
/// `any_value_anywhere_is_checked`); a merely small rate still gets its exact count.
#[test]
fn min_runs_to_pass_of_a_vanishing_rate_is_unreachable_not_an_overflow() {
    let t = Sprt::new(SprtSettings {
        delta: 1e-20,
        ..SprtSettings::default()
    })
    .unwrap();
    assert_eq!(t.min_runs_to_pass(), u64::MAX);
    let t = Sprt::new(SprtSettings {
        delta: 1e-6,
        ..SprtSettings::default()
    })
    .unwrap();
    let n = t.min_runs_to_pass();
    assert!(n > 1_000_000 && n < 10_000_000, "{n}");
}
