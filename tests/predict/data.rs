//! Loader validation on small fixtures.
use std::io::Write;

use crowdspec::data::{
    DataError, LineErrorKind, TrackErrorKind, WindowSettings, load_generic, load_windows_file,
    resolve_data_dir,
};

fn fixture(text: &str) -> tempfile::NamedTempFile {
    let mut f = tempfile::Builder::new()
        .suffix(".txt")
        .tempfile()
        .expect("temp file");
    f.write_all(text.as_bytes()).expect("write");
    f
}

fn line_error(text: &str) -> (usize, LineErrorKind) {
    let f = fixture(text);
    match load_generic(f.path(), 0.4, 1.0) {
        Err(DataError::Line { line, kind, path }) => {
            assert_eq!(path, f.path());
            (line, kind)
        }
        other => panic!("expected a line error, got {other:?}"),
    }
}

#[test]
fn malformed_line_names_file_and_line() {
    let (line, kind) = line_error("0 1 0.0 0.0\n10 1 0.5\n");
    assert_eq!(line, 2);
    assert_eq!(
        kind,
        LineErrorKind::FieldCount {
            expected: 4,
            found: 3
        }
    );
    let f = fixture("0 1 0.0 0.0\n10 1 abc 0.0\n");
    let msg = load_generic(f.path(), 0.4, 1.0).unwrap_err().to_string();
    assert!(msg.contains(&format!("{}:2:", f.path().display())), "{msg}");
    assert!(msg.contains("`x` is not a number: `abc`"), "{msg}");
}

#[test]
fn nan_duplicate_and_non_monotone_are_reported() {
    assert_eq!(
        line_error("0 1 0 0\n10 1 NaN 0\n"),
        (2, LineErrorKind::NonFinite { field: "x" })
    );
    assert_eq!(
        line_error("0 1 0 0\n0 2 1 1\n0 1 0 0\n"),
        (
            3,
            LineErrorKind::Duplicate {
                frame: 0,
                id: 1,
                first_line: 1
            }
        )
    );
    assert_eq!(
        line_error("0 1 0 0\n10 1 1 0\n5 2 0 0\n"),
        (
            3,
            LineErrorKind::NonMonotoneFrame {
                frame: 5,
                previous: 10
            }
        )
    );
    assert_eq!(
        line_error("0 1.5 0 0\n").1,
        LineErrorKind::BadId { text: "1.5".into() }
    );
}

#[test]
fn gaps_are_reported() {
    let f = fixture("0 1 0 0\n10 1 1 0\n10 2 0 0\n20 2 0 0\n30 1 3 0\n");
    match load_generic(f.path(), 0.4, 1.0) {
        Err(DataError::Track { id, kind, .. }) => {
            assert_eq!(id, 1);
            assert_eq!(
                kind,
                TrackErrorKind::Gap {
                    after_frame: 10,
                    next_frame: 30
                }
            );
        }
        other => panic!("expected a gap error, got {other:?}"),
    }
}

#[test]
fn generic_file_units_and_grid() {
    // float-formatted frames, centimetres, frame step 5
    let f = fixture("100.0\t7\t100\t200\n105.0\t7\t150\t200\n105.0\t8\t0\t0\n110.0\t8\t10\t0\n");
    let s = load_generic(f.path(), 0.2, 0.01).expect("loads");
    assert_eq!(s.dt_s, 0.2);
    assert_eq!(s.tracks.len(), 2);
    assert_eq!(s.tracks[0].id, 7);
    assert_eq!(s.tracks[0].start_step, 0);
    assert_eq!(s.tracks[0].positions, vec![[1.0, 2.0], [1.5, 2.0]]);
    assert_eq!(s.tracks[1].start_step, 1);
    assert_eq!(s.tracks[1].at(2), Some([0.1, 0.0]));
    assert!(load_generic(f.path(), 0.0, 1.0).is_err());
}

#[test]
fn window_rule_keeps_full_tracks_and_needs_two_pedestrians() {
    // ped 1: frames 0..=21 (22 frames, 3 windows); ped 2: frames 1..=20 (one window, start 1);
    // ped 3: frames 0..=18 (too short).
    let mut text = String::new();
    for f in 0..=21 {
        text.push_str(&format!("{} 1 {} 0\n", f * 10, f));
        if (1..=20).contains(&f) {
            text.push_str(&format!("{} 2 0 {}\n", f * 10, f));
        }
        if f <= 18 {
            text.push_str(&format!("{} 3 5 5\n", f * 10));
        }
    }
    let file = fixture(&text);
    let w = load_windows_file(file.path(), &WindowSettings::default()).expect("loads");
    assert_eq!(
        w.len(),
        1,
        "only the window starting at frame 10 has two pedestrians"
    );
    assert_eq!(w[0].start_frame, 10);
    assert_eq!(w[0].ids, vec![1, 2]);
    assert_eq!(w[0].tracks[0][0], [1.0, 0.0]);
    assert_eq!(w[0].tracks[1][19], [0.0, 20.0]);
    let one = WindowSettings {
        min_peds: 1,
        ..Default::default()
    };
    assert_eq!(
        load_windows_file(file.path(), &one).expect("loads").len(),
        3
    );
}

#[test]
fn missing_data_dir_says_how_to_get_it() {
    let e = resolve_data_dir(Some(std::path::Path::new("/nonexistent/crowdspec"))).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("CROWDSPEC_DATA") && msg.contains("data fetch"),
        "{msg}"
    );
}

/// The scene of each Social-GAN file name, and `--leave-out`'s loading: the samples of a split
/// without one scene's files are those of the other files (the scene's train and val files
/// both dropped), and leaving out a scene the split has no file of leaves everything.
#[test]
fn leaving_a_scene_out_drops_exactly_its_files() {
    use crowdspec::data::{Split, scene_of};
    use crowdspec::predict::eval::{ValHalf, load_samples_leaving_out, load_val_half};
    for (stem, scene) in [
        ("biwi_eth_train", Some("eth")),
        ("biwi_hotel", Some("hotel")),
        ("students001_val", Some("univ")),
        ("uni_examples_train", Some("uni_examples")),
        ("crowds_zara01_train", Some("zara1")),
        ("crowds_zara02_val", Some("zara2")),
        ("crowds_zara03_train", Some("zara3")),
        ("hermes_corridor", None),
    ] {
        assert_eq!(scene_of(stem), scene, "{stem}");
    }
    // two pedestrians for `frames` frames: `frames - 19` windows of 2 samples
    let walk = |frames: i64| {
        (0..frames)
            .map(|f| format!("{} 1 {} 0\n{} 2 0 {}\n", f * 10, f, f * 10, f))
            .collect::<String>()
    };
    let root = tempfile::tempdir().expect("temp dir");
    for (part, eth, zara) in [("train", 22, 25), ("val", 21, 24)] {
        let d = root.path().join("ethucy/hotel").join(part);
        std::fs::create_dir_all(&d).expect("dir");
        std::fs::write(d.join(format!("biwi_eth_{part}.txt")), walk(eth)).expect("write");
        std::fs::write(d.join(format!("crowds_zara01_{part}.txt")), walk(zara)).expect("write");
    }
    let n = |part, leave| {
        load_samples_leaving_out(root.path(), "hotel", part, leave)
            .expect("loads")
            .len()
    };
    assert_eq!(n(Split::Train, None), 2 * (3 + 6));
    assert_eq!(n(Split::Train, Some("eth")), 2 * 6);
    assert_eq!(n(Split::Train, Some("zara1")), 2 * 3);
    assert_eq!(n(Split::Val, Some("eth")), 2 * 5);
    assert_eq!(n(Split::Val, Some("univ")), 2 * (2 + 5));
    // the early-stopping half of each remaining val file: 5 windows -> the first 2
    let half = load_val_half(root.path(), "hotel", ValHalf::Stop, Some("eth")).expect("loads");
    assert_eq!(half.len(), 2 * 2);
}
