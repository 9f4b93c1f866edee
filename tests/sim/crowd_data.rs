//! Crowd models on the development data (skipped when `CROWDSPEC_DATA` is unset).

use crowdspec::data::load_hermes;
use crowdspec::sim::crowd::calibrate::{
    CalibrationSettings, Dataset, ModelKind, calibrate, hermes_walls,
};
use crowdspec::sim::crowd::tracking::{ReplaySettings, replay_displacement};
use crowdspec::sim::crowd::{Behavior, OrcaParams, SocialForceParams};

fn data_dir() -> Option<std::path::PathBuf> {
    match std::env::var_os("CROWDSPEC_DATA") {
        Some(v) if !v.is_empty() => Some(v.into()),
        _ => {
            eprintln!("note: CROWDSPEC_DATA unset, skipping a test that needs the data");
            None
        }
    }
}

#[test]
fn a_reactive_replay_without_robot_reproduces_its_recording() {
    let Some(dir) = data_dir() else { return };
    let scene = load_hermes(&dir, "boa-300-050-070").expect("hermes file");
    let s = ReplaySettings::default();
    let orca = replay_displacement(&scene, Behavior::Orca(OrcaParams::default()), &[], &s);
    // ORCA with nobody to avoid takes its preferred velocity exactly: the recording.
    assert!(
        orca.points > 3000 && orca.finish().max_m < 1e-6,
        "{:?}",
        orca.finish()
    );
    let sf = Behavior::SocialForce(SocialForceParams::default());
    let plain = replay_displacement(&scene, sf, &[], &s).finish();
    assert!(plain.mean_m < 0.10, "{plain:?}");
    // In its corridor too: the walls push a replay only beyond what they pushed at the
    // recorded position (0.165 m when they pushed whole; 0.061 m now).
    let walls = hermes_walls("boa-300-050-070").expect("width");
    let walled = replay_displacement(&scene, sf, &walls, &s).finish();
    assert!(walled.mean_m < 0.10, "{walled:?}");
}

#[test]
fn calibration_never_ends_worse_than_the_defaults() {
    let Some(dir) = data_dir() else { return };
    let name = "boa-300-frei";
    let data = [Dataset {
        name: name.into(),
        scene: load_hermes(&dir, name).expect("hermes file"),
        walls: hermes_walls(name).expect("width"),
    }];
    let s = CalibrationSettings {
        max_evaluations: 12,
        ..CalibrationSettings::default()
    };
    for kind in [ModelKind::SocialForce, ModelKind::Orca] {
        let fit = calibrate(&data, kind, &s);
        assert!(
            fit.fitted_error.mean_m <= fit.default_error.mean_m,
            "{fit:?}"
        );
        assert!(fit.fitted_error.points > 500, "{fit:?}");
        fit.fitted.validate().expect("fitted parameters are valid");
    }
}
