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

/// What a reviewer needs from one diff: why it changed (plan hash), seed-paired metric tests
/// with effect sizes, added runs tested on their own, one correction over the diff.
#[test]
fn diff_tells_scenario_from_behaviour_and_tests_metrics_and_added_runs() {
    use crowdspec::verify::golden::{Cause, RunSet};
    let golden = &golden_of(&run(prepared("reg", 60, 11, 0.8)))[0];
    assert_eq!(golden.plan_hash.as_ref().map(String::len), Some(64));
    assert_eq!(
        golden.crowdspec_version.as_deref(),
        Some(env!("CARGO_PKG_VERSION"))
    );
    // Same plan, regressed planner (the stack is code, not scenario): behaviour changed.
    let bad = &golden_of(&run(prepared("reg", 60, 11, 0.0)))[0];
    let d = diff_scenario(Some(golden), bad, 0.05).unwrap();
    assert_eq!(d.cause, Cause::BehaviourChanged);
    let dist = d
        .metrics
        .iter()
        .find(|m| m.metric == "min distance (m)")
        .unwrap();
    assert!(dist.significant, "{dist:?}");
    assert!(dist.test.median_change < 0.0 && dist.test.decreased > dist.test.increased);
    assert!(dist.adjusted_p >= dist.test.p_value);
    assert!(!dist.changed_runs.is_empty());
    // The same planner on more runs of the same scenario: the scenario changed (runs is part
    // of the plan); the shared 60 runs are identical, the 60 added are tested on their own.
    let more = &golden_of(&run(prepared("reg", 120, 11, 0.8)))[0];
    let d = diff_scenario(Some(golden), more, 0.05).unwrap();
    assert_eq!(d.cause, Cause::ScenarioChanged);
    let shared = d
        .rates
        .iter()
        .find(|r| r.rate == "collision" && r.runs == RunSet::Shared)
        .unwrap();
    assert_eq!((shared.golden_n, shared.new_n), (60, 60));
    assert!(shared.only_new.is_empty() && shared.only_golden.is_empty());
    let added = d
        .rates
        .iter()
        .find(|r| r.rate == "collision" && r.runs == RunSet::Added)
        .unwrap();
    assert_eq!((added.golden_n, added.new_n), (60, 60));
    assert!(added.only_new.iter().all(|r| *r >= 60));
    assert!(!added.comparison.significant, "same planner: {added:?}");
    assert!(
        d.metrics
            .iter()
            .all(|m| m.test.increased + m.test.decreased == 0)
    );
    assert!(d.timing.new.is_some(), "timing is shown");
}

/// Golden files written before plan hashes, per-run values and timings existed still diff:
/// the missing fields are absent, not changes.
#[test]
fn old_golden_files_still_diff() {
    use crowdspec::verify::golden::{Cause, read_all};
    let new = &golden_of(&run(prepared("reg", 40, 11, 0.8)))[0];
    let mut old = new.clone();
    (
        old.plan_hash,
        old.crowdspec_version,
        old.per_run,
        old.timing,
    ) = (None, None, None, None);
    old.metrics.scene_draws = None;
    let tmp = tempfile::tempdir().unwrap();
    let text = old.to_yaml();
    assert!(!text.contains("plan_hash") && !text.contains("per_run"));
    std::fs::write(tmp.path().join("reg.yaml"), text).unwrap();
    let stored = read_golden(tmp.path(), "reg").unwrap().unwrap();
    let d = diff_scenario(Some(&stored), new, 0.05).unwrap();
    assert!(d.is_empty(), "{:?}", d.changes);
    assert_eq!(d.cause, Cause::Unchanged);
    assert!(d.metrics.is_empty(), "no per-run values to pair");
    // The committed golden files (older format) read.
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("golden/results");
    assert!(!read_all(&root).unwrap().is_empty());
}

/// Removed and renamed scenarios are listed and `accept` deletes their files; golden files
/// of source files this check did not include stay; FAIL is refused unless allowed.
#[test]
fn removed_scenarios_are_listed_and_accept_deletes_them() {
    use crowdspec::verify::golden::{GoldenError, accept, diff, failing_claims};
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("golden");
    assert!(matches!(
        diff(&dir, &[], 0.05),
        Err(crowdspec::verify::golden::DiffError::Golden(
            GoldenError::MissingFolder(_)
        ))
    ));
    let r = run(prepared("old_name", 20, 11, 0.8));
    assert!(!failing_claims(&r).is_empty());
    assert!(matches!(
        accept(&dir, &r, false),
        Err(GoldenError::Refused(_))
    ));
    accept(&dir, &r, true).unwrap();
    let mut other = golden_of(&r)[0].clone();
    other.scenario = "elsewhere".into();
    other.source = "tests/verify/golden.rs".into();
    write_golden(&dir, &other).unwrap();
    let mut gone = other.clone();
    gone.scenario = "vanished".into();
    gone.source = "no/such/file.crowd".into();
    write_golden(&dir, &gone).unwrap();
    // The scenario is renamed in its (checked) source file.
    let renamed = run(prepared("new_name", 20, 11, 0.8));
    let d = diff(&dir, &golden_of(&renamed), 0.05).unwrap();
    let names: Vec<&str> = d.removed.iter().map(|r| r.scenario.as_str()).collect();
    assert_eq!(names, ["old_name", "vanished"]);
    assert_eq!(d.removed[0].renamed_to, ["new_name"]);
    assert!(!d.is_empty());
    let text = diff_text(&d);
    assert!(
        text.contains("old_name: REMOVED") && text.contains("perhaps renamed to new_name"),
        "{text}"
    );
    let done = accept(&dir, &renamed, true).unwrap();
    assert_eq!(done.removed.len(), 2);
    assert!(!dir.join("old_name.yaml").exists() && !dir.join("vanished.yaml").exists());
    assert!(dir.join("new_name.yaml").exists() && dir.join("elsewhere.yaml").exists());
}
