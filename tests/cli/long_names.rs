//! Sweep members whose names are longer than a file name may be (255 bytes) still get
//! their records, result and golden files: bounded names (a readable prefix and a hash),
//! the full name inside each file.

use crowdspec::cli::{EXIT_OK, main_with_args};
use crowdspec::verify::store::{MAX_STEM_BYTES, file_stem, records_file};

fn cli(args: &[&str]) -> i32 {
    let mut v = vec!["crowdspec"];
    v.extend_from_slice(args);
    main_with_args(v)
}

#[test]
fn a_sweep_with_300_byte_member_names_checks_stores_and_accepts() {
    let tmp = tempfile::tempdir().unwrap();
    let name = format!("corridor_{}", "very_long_scenario_name_".repeat(11));
    let text = crate::lang::scenario_with("  sweep planner.horizon in [4, 6]")
        .replace("scenario s", &format!("scenario {name}"))
        .replace(
            "runs 100\n  expect collision below 5 percent",
            "runs 12\n  expect goal_reached at_least 50 percent",
        );
    let file = tmp.path().join("long.crowd");
    std::fs::write(&file, &text).unwrap();
    let members: Vec<String> = [4, 6]
        .iter()
        .map(|h| format!("{name}[planner.horizon={h}]"))
        .collect();
    assert!(
        members.iter().all(|m| m.len() > 255),
        "{}",
        members[0].len()
    );
    let out = tmp.path().join("res");
    let golden = tmp.path().join("golden");
    let (f, o, g) = (
        file.to_str().unwrap(),
        out.to_str().unwrap(),
        golden.to_str().unwrap(),
    );
    assert_eq!(cli(&["check", f, "--out", o, "--format", "json"]), EXIT_OK);
    for m in &members {
        let records = out.join("runs").join(records_file(m));
        let body = std::fs::read_to_string(&records).expect("records under a bounded name");
        assert_eq!(body.lines().count(), 12);
        assert!(
            body.contains(&format!("\"scenario\":\"{m}\"")),
            "the full name inside"
        );
        assert!(records.file_name().unwrap().len() <= MAX_STEM_BYTES + 6);
    }
    assert_eq!(
        cli(&["golden", "accept", f, "--results", o, "--golden", g]),
        EXIT_OK
    );
    for m in &members {
        let path = golden.join(format!("{}.yaml", file_stem(m)));
        let body = std::fs::read_to_string(&path).expect("golden result under a bounded name");
        assert!(body.contains(m.as_str()), "the full name inside");
    }
    assert_eq!(
        cli(&["golden", "diff", f, "--results", o, "--golden", g]),
        EXIT_OK
    );
}
