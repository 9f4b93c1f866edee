//! The CI known answer: Social-GAN test counts and constant-velocity ADE/FDE on the five
//! ETH/UCY splits, against `CROWDSPEC_DATA`.
use crowdspec::data::{ETHUCY_SPLITS, Split, WindowSettings, load_split_windows};
use crowdspec::predict::baseline::{BaselinesFile, ConstantVelocity};
use crowdspec::predict::eval::{evaluate, samples};
use crowdspec::predict::metrics::average;
use rayon::prelude::*;

pub fn data_dir() -> Option<std::path::PathBuf> {
    match std::env::var_os("CROWDSPEC_DATA") {
        Some(v) if !v.is_empty() => Some(v.into()),
        _ => {
            eprintln!("note: CROWDSPEC_DATA unset, skipping a test that needs the data");
            None
        }
    }
}

#[test]
fn social_gan_counts_and_cv_ade_fde() {
    let Some(dir) = data_dir() else { return };
    let expected = [
        ("eth", 181, 1.00, 2.23),
        ("hotel", 1053, 0.32, 0.62),
        ("univ", 24334, 0.52, 1.17),
        ("zara1", 2253, 0.43, 0.96),
        ("zara2", 5833, 0.33, 0.73),
    ];
    let baselines = BaselinesFile::shipped().expect("shipped baselines parse");
    let results: Vec<_> = ETHUCY_SPLITS
        .par_iter()
        .map(|s| {
            let w = load_split_windows(&dir, s, Split::Test, &WindowSettings::default())
                .expect("test split loads");
            let cv = ConstantVelocity::new(baselines.get(s).expect("params")).expect("cv");
            evaluate(&cv, &samples(&w)).expect("cv evaluates")
        })
        .collect();
    for ((name, n, ade, fde), m) in expected.iter().zip(&results) {
        assert_eq!(m.n, *n, "{name}: sample count");
        assert!(
            (m.ade - ade).abs() <= 0.01,
            "{name}: ADE {} vs {ade}",
            m.ade
        );
        assert!(
            (m.fde - fde).abs() <= 0.01,
            "{name}: FDE {} vs {fde}",
            m.fde
        );
    }
    let avg = average(&results);
    assert!((avg.ade - 0.52).abs() <= 0.01, "average ADE {}", avg.ade);
    assert!((avg.fde - 1.14).abs() <= 0.01, "average FDE {}", avg.fde);
    // the fitted CV Gaussian: NLL about 1.3 nats on average
    let nll = avg.nll.expect("cv nll defined");
    assert!((1.0..1.6).contains(&nll), "average CV NLL {nll}");
}

#[test]
fn every_split_file_loads_and_validates() {
    let Some(dir) = data_dir() else { return };
    for s in ETHUCY_SPLITS {
        for part in [Split::Train, Split::Val] {
            let w = load_split_windows(&dir, s, part, &WindowSettings::default())
                .unwrap_or_else(|e| panic!("{s} {part:?}: {e}"));
            assert!(!w.is_empty());
            assert!(w.iter().all(|w| w.num_peds() >= 2));
        }
    }
    for f in ["biwi_eth", "biwi_hotel", "crowds_zara01", "students003"] {
        let scene = crowdspec::data::load_ethucy_raw(&dir, f).expect("raw file loads");
        assert!((scene.dt_s - 0.4).abs() < 1e-12);
        assert!(
            scene.tracks.len() > 100,
            "{f}: {} tracks",
            scene.tracks.len()
        );
    }
    let h = crowdspec::data::load_hermes(&dir, "bo-360-050-050").expect("hermes loads");
    assert!(!h.tracks.is_empty());
    // corridor 3.6 m wide: y spans a few metres, walking speeds are human
    for t in &h.tracks {
        for w in t.positions.windows(2) {
            let v = ((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])) / h.dt_s;
            assert!(v < 4.0, "track {}: speed {v} m/s", t.id);
        }
    }
}
