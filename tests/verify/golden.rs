//! A planted regression shows up in `golden diff` as significant; a change of seed alone
//! does not; an unchanged rerun shows no difference at all.

use crowdspec::report::diff::{diff_html, diff_markdown, diff_text};
use crowdspec::verify::golden::{GoldenDiff, diff_scenario, golden_of, read_golden, write_golden};
use crowdspec::verify::{CheckOptions, CheckOutput, CheckResult, Prepared, check};

use super::doubles::prepared;

fn run(p: Prepared) -> CheckResult {
    match check(&[p], &CheckOptions::default()).unwrap() {
        CheckOutput::Complete(r) => r,
        CheckOutput::Shard { .. } => unreachable!(),
    }
}

#[test]
fn planted_regression_is_significant_and_a_seed_change_is_not() {
    let golden = &golden_of(&run(prepared("reg", 120, 11, 0.8)))[0];
    let tmp = tempfile::tempdir().unwrap();
    write_golden(tmp.path(), golden).unwrap();
    let stored = read_golden(tmp.path(), "reg").unwrap().unwrap();
    assert_eq!(&stored, golden, "golden files round-trip exactly");

    // Same seeds, same planner: nothing changes.
    let same = &golden_of(&run(prepared("reg", 120, 11, 0.8)))[0];
    let d = diff_scenario(Some(&stored), same, 0.05).unwrap();
    assert!(d.is_empty(), "{:?}", d.changes);
    assert!(!d.significant());

    // The planted regression: the planner no longer keeps clear of pedestrians.
    let bad = &golden_of(&run(prepared("reg", 120, 11, 0.0)))[0];
    assert!(bad.metrics.collision_rate > golden.metrics.collision_rate + 0.1);
    let d = diff_scenario(Some(&stored), bad, 0.05).unwrap();
    assert!(d.paired);
    let coll = d.rates.iter().find(|r| r.rate == "collision").unwrap();
    assert!(coll.comparison.significant, "{coll:?}");
    assert!(!coll.only_new.is_empty());
    let one = GoldenDiff::new(0.05, vec![d.clone()], vec![]);
    let text = diff_text(&one);
    assert!(
        text.contains("collision") && text.contains("EXCEEDS Monte Carlo noise"),
        "{text}"
    );
    let md = diff_markdown(&one);
    assert!(md.contains("**yes**"));
    let html = diff_html(&one);
    assert!(html.contains("<svg") && html.contains("class=\"sig\""));

    // A change of master seed alone: a different sample, judged by Fisher. Over several
    // seeds at most a small share may be flagged (expected < 5 % per rate and per seed).
    let mut flagged = 0;
    let mut seed_changes = 0;
    for seed in 12..16 {
        let other = &golden_of(&run(prepared("reg", 120, seed, 0.8)))[0];
        let d = diff_scenario(Some(&stored), other, 0.05).unwrap();
        assert!(!d.paired);
        assert!(!d.is_empty(), "a new seed changes the failing runs");
        seed_changes += 1;
        let coll = d.rates.iter().find(|r| r.rate == "collision").unwrap();
        if coll.comparison.significant {
            flagged += 1;
        }
    }
    assert_eq!(seed_changes, 4);
    assert_eq!(flagged, 0, "a seed change alone flagged the collision rate");
}

/// The same with the real stack: the head-on corridor scene, and a planner that no longer
/// considers any pedestrian (`max_pedestrians 0`) as the planted regression.
#[test]
fn real_planner_regression_is_significant() {
    use crowdspec::lang::{CompileOptions, compile_file};
    use crowdspec::verify::{DataCache, prepare};
    let c = compile_file(
        std::path::Path::new("scenarios/corridor_head_on.crowd"),
        &CompileOptions::default(),
    )
    .unwrap_or_else(|d| panic!("{}", d.render(false)));
    let mut plan = c.scenarios[0].clone();
    plan.runs.mode = crowdspec::scenario::RunMode::Fixed { count: 24 };
    let mut cache = DataCache::default();
    let good = prepare(&plan, std::path::Path::new("."), None, &mut cache).unwrap();
    plan.planner.max_pedestrians = 0;
    let bad = prepare(&plan, std::path::Path::new("."), None, &mut cache).unwrap();
    let g = &golden_of(&run(good))[0];
    let b = &golden_of(&run(bad))[0];
    let d = diff_scenario(Some(g), b, 0.05).unwrap();
    let coll = d.rates.iter().find(|r| r.rate == "collision").unwrap();
    assert!(d.paired);
    assert!(
        coll.comparison.significant,
        "collisions {} -> {} of 24: {coll:?}",
        coll.golden_k, coll.new_k
    );
}
