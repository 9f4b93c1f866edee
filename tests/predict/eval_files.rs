//! `crowdspec predict eval --data file:P`: recorded files cut into the ETH/UCY windows.

use std::process::Command;

/// Two pedestrians walking straight at constant velocity for 25 rows of 0.4 s: 6 windows of
/// 20 rows each, 2 pedestrians per window; constant velocity forecasts them exactly.
#[test]
fn a_generic_file_of_straight_walks_is_forecast_exactly_by_constant_velocity() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("walks.txt");
    let mut text = String::new();
    for f in 0..25 {
        let t = f as f64 * 0.4;
        text.push_str(&format!("{} 1 {:.6} 0.0\n", f * 10, 1.2 * t));
        text.push_str(&format!("{} 2 5.0 {:.6}\n", f * 10, -0.8 * t));
    }
    std::fs::write(&path, text).expect("writes");
    let out = Command::new(env!("CARGO_BIN_EXE_crowdspec"))
        .args([
            "predict",
            "eval",
            "--predictor",
            "cv",
            "--json",
            "--dt",
            "0.4",
        ])
        .arg("--data")
        .arg(format!("file:{}", path.display()))
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let avg = &v["average"];
    assert_eq!(avg["n"], 12, "{v}");
    assert!(avg["ade"].as_f64().expect("ade") < 1e-6, "{v}");
    assert!(avg["fde"].as_f64().expect("fde") < 1e-6, "{v}");
    // a grid other than the forecasters' 0.4 s is bad input
    let out = Command::new(env!("CARGO_BIN_EXE_crowdspec"))
        .args(["predict", "eval", "--dt", "0.5", "--data"])
        .arg(format!("file:{}", path.display()))
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("0.4 s grid"));
}
