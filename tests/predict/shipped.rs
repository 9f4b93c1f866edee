//! The shipped models and the `predict eval --json` shape.
use std::path::PathBuf;

use crowdspec::data::{ETHUCY_SPLITS, Split};
use crowdspec::predict::baseline::{BaselinesFile, ConstantVelocity};
use crowdspec::predict::ensemble::Ensemble;
use crowdspec::predict::eval::{EvalReport, evaluate, load_samples};
use crowdspec::predict::{Observation, Predictor};
use nalgebra::Vector2;

fn model_dir(split: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("models")
        .join(split)
}

fn shipped() -> Vec<(&'static str, Ensemble)> {
    ETHUCY_SPLITS
        .iter()
        .filter(|s| model_dir(s).join("model.json").exists())
        .map(|s| {
            (
                *s,
                Ensemble::load(&model_dir(s), true).expect("shipped model loads"),
            )
        })
        .collect()
}

#[test]
fn shipped_ensembles_load_and_forecast() {
    let models = shipped();
    assert!(!models.is_empty(), "no shipped ensemble in models/");
    for (split, ens) in &models {
        assert_eq!(ens.meta.split, *split);
        assert!(ens.meta.calibration.is_some(), "{split}: calibrated");
        let obs = Observation {
            id: 1,
            positions: (0..8)
                .map(|t| Vector2::new(0.5 * t as f64, 0.1 * t as f64))
                .collect(),
            future: None,
        };
        let f = ens.predict(&[obs], 12, 0.4).expect("predicts");
        // a steady walk at 1.27 m/s continues forwards
        assert!(f.mean_at(0, 11).x > 4.0, "{split}: {}", f.mean_at(0, 11));
        assert!(f.cov.iter().all(|c| c.determinant() > 0.0));
    }
}

#[test]
fn shipped_ensembles_beat_the_cv_nll_and_calibrate() {
    let Some(dir) = super::known_answer::data_dir() else {
        return;
    };
    let b = BaselinesFile::shipped().expect("baselines");
    let models = shipped();
    let (mut nll_ens, mut nll_cv) = (0.0, 0.0);
    for (split, ens) in &models {
        let all = load_samples(&dir, split, Split::Test).expect("test samples");
        // univ has 24334 samples: every 4th keeps the test fast (the full figures are in
        // book/src/prediction.md)
        let stride = if all.len() > 10_000 { 4 } else { 1 };
        let test: Vec<_> = all.into_iter().step_by(stride).collect();
        let cv = ConstantVelocity::new(b.get(split).expect("params")).expect("cv");
        let m_cv = evaluate(&cv, &test).expect("cv");
        let m = evaluate(ens, &test).expect("ensemble");
        assert_eq!(m.n, m_cv.n);
        nll_ens += m.nll.expect("nll");
        nll_cv += m_cv.nll.expect("nll");
        // issue 3: after calibration the 95 % coverage lies in [0.90, 0.98] (eth excepted)
        if *split != "eth" {
            assert!(
                (0.90..=0.98).contains(&m.coverage_95),
                "{split}: calibrated 95 % coverage {}",
                m.coverage_95
            );
        }
    }
    // averaged over the shipped splits, the ensemble's NLL beats the CV Gaussian's
    assert!(
        nll_ens < nll_cv,
        "ensemble NLL sum {nll_ens} vs cv {nll_cv}"
    );
}

#[test]
fn eval_json_has_the_documented_shape() {
    let Some(dir) = super::known_answer::data_dir() else {
        return;
    };
    let b = BaselinesFile::shipped().expect("baselines");
    let rows: Vec<(String, _)> = ["hotel", "zara1"]
        .iter()
        .map(|s| {
            let cv = ConstantVelocity::new(b.get(s).expect("params")).expect("cv");
            let test = load_samples(&dir, s, Split::Test).expect("test");
            (s.to_string(), evaluate(&cv, &test).expect("cv"))
        })
        .collect();
    let v = serde_json::to_value(EvalReport::new("cv", &rows)).expect("json");
    assert_eq!(v["predictor"], "cv");
    let keys = [
        "n",
        "ade",
        "fde",
        "nll",
        "coverage_1sigma",
        "coverage_2sigma",
        "coverage_95",
        "mace",
    ];
    for scene in ["hotel", "zara1"] {
        let obj = v["scenes"][scene].as_object().expect("scene object");
        assert_eq!(
            obj.keys().collect::<Vec<_>>(),
            keys.iter().collect::<Vec<_>>()
        );
    }
    let avg = v["average"].as_object().expect("average");
    assert_eq!(avg["n"], 1053 + 2253);
    let mean_ade = (v["scenes"]["hotel"]["ade"].as_f64().unwrap()
        + v["scenes"]["zara1"]["ade"].as_f64().unwrap())
        / 2.0;
    assert!((avg["ade"].as_f64().unwrap() - mean_ade).abs() < 1e-12);
}

/// The shipped models with neighbours use them: a pedestrian walking at 1 m/s along +x gets
/// another forecast with a pedestrian standing 1.5 m straight ahead, or one walking towards it
/// 1.4 m ahead and 0.2 m aside, than alone (its 4.8 s mean moves by more than 0.1 mm in one
/// of the two).
#[test]
fn shipped_models_with_neighbours_react_to_a_pedestrian_ahead() {
    let walker = || Observation {
        id: 1,
        positions: (0..8).map(|t| Vector2::new(0.4 * t as f64, 0.0)).collect(),
        future: None,
    };
    let standing = |x: f64| Observation {
        id: 2,
        positions: vec![Vector2::new(x, 0.0); 8],
        future: None,
    };
    let mut checked = 0;
    for (split, ens) in shipped() {
        if ens.meta.config.neighbours == 0 {
            continue;
        }
        checked += 1;
        let alone = ens.predict(&[walker()], 12, 0.4).expect("predicts");
        let near = ens
            .predict(&[walker(), standing(2.8 + 1.5)], 12, 0.4)
            .expect("predicts");
        let moved = (near.mean_at(0, 11) - alone.mean_at(0, 11)).norm();
        let oncoming = Observation {
            id: 3,
            positions: (0..8)
                .map(|t| Vector2::new(7.0 - 0.4 * t as f64, 0.2))
                .collect(),
            future: None,
        };
        let head_on = ens
            .predict(&[walker(), oncoming], 12, 0.4)
            .expect("predicts");
        let moved2 = (head_on.mean_at(0, 11) - alone.mean_at(0, 11)).norm();
        // the learned effect is small (the book quotes these lines, printed with
        // `--nocapture`); this checks the social path is live in the shipped weights
        eprintln!("{split}: standing ahead {moved:.2e} m, oncoming {moved2:.2e} m");
        assert!(
            moved.max(moved2) > 1e-4,
            "{split}: the neighbours moved the 4.8 s mean by {moved} m (standing ahead) and \
             {moved2} m (oncoming)"
        );
    }
    assert!(checked > 0, "no shipped model with neighbours");
}
