//! Snapshots of every data diagnostic kind and of the `predict eval` table.
use std::path::PathBuf;

use crowdspec::data::{DataError, LineErrorKind, TrackErrorKind};

#[test]
fn data_diagnostics() {
    let path = PathBuf::from("data/scene.txt");
    let line = |kind| DataError::Line {
        path: path.clone(),
        line: 7,
        kind,
    };
    let msgs: Vec<String> = vec![
        line(LineErrorKind::FieldCount {
            expected: 4,
            found: 3,
        }),
        line(LineErrorKind::NotANumber {
            field: "x",
            text: "abc".into(),
        }),
        line(LineErrorKind::NonFinite { field: "y" }),
        line(LineErrorKind::FractionalFrame {
            text: "10.5".into(),
        }),
        line(LineErrorKind::BadId { text: "-1".into() }),
        line(LineErrorKind::NonMonotoneFrame {
            frame: 10,
            previous: 20,
        }),
        line(LineErrorKind::Duplicate {
            frame: 10,
            id: 3,
            first_line: 2,
        }),
        line(LineErrorKind::OffGrid {
            frame: 15,
            step: 10,
        }),
        DataError::Track {
            path: path.clone(),
            id: 3,
            kind: TrackErrorKind::Gap {
                after_frame: 10,
                next_frame: 40,
            },
        },
        DataError::Empty { path: path.clone() },
        DataError::UnknownSplit("zara3".into()),
        DataError::NoDataDir,
        DataError::BadDataDir { path },
    ]
    .into_iter()
    .map(|e| e.to_string())
    .collect();
    insta::assert_snapshot!(msgs.join("\n"));
}

#[test]
fn cv_eval_table() {
    let Some(dir) = super::known_answer::data_dir() else {
        return;
    };
    use crowdspec::data::{ETHUCY_SPLITS, Split};
    use crowdspec::predict::baseline::{BaselinesFile, ConstantVelocity};
    use crowdspec::predict::eval::{EvalReport, evaluate, load_samples};
    let b = BaselinesFile::shipped().expect("baselines");
    let rows: Vec<(String, _)> = ETHUCY_SPLITS
        .iter()
        .map(|s| {
            let cv = ConstantVelocity::new(b.get(s).expect("params")).expect("cv");
            let test = load_samples(&dir, s, Split::Test).expect("test");
            (s.to_string(), evaluate(&cv, &test).expect("cv"))
        })
        .collect();
    let report = EvalReport::new("cv", &rows);
    // the table prints 3 decimals: rounded, stable floats
    insta::assert_snapshot!(crowdspec::cli::predict::eval_table(
        &rows,
        Some(&report.average)
    ));
}
