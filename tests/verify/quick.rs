//! The quick profile of every shipped top-level scenario (its first runs, the real stack)
//! against its snapshot in `golden/quick/`, and against the full golden result in
//! `golden/results/`: runs are independent, so the first runs of the full result must
//! have exactly the outcomes the quick profile finds.

use std::path::{Path, PathBuf};

use crowdspec::lang::{CompileOptions, compile_file};
use crowdspec::verify::golden::{golden_of, read_golden};
use crowdspec::verify::{CheckOptions, CheckOutput, DataCache, Prepared, check, prepare};

/// Runs per scenario in the quick profile.
pub const QUICK_RUNS: u32 = 2;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn top_level() -> Vec<Prepared> {
    // Relative to the package root (cargo runs tests there), so `source` stays portable.
    let files =
        crowdspec::verify::scenario_files(&[PathBuf::from("scenarios")]).expect("scenarios/");
    let mut cache = DataCache::default();
    let mut out = Vec::new();
    for f in files {
        let c = compile_file(&f, &CompileOptions::default())
            .unwrap_or_else(|d| panic!("{}: {}", f.display(), d.render(false)));
        for plan in c.scenarios {
            assert!(!plan.needs_data, "top-level scenarios are data-free");
            out.push(
                prepare(
                    &plan,
                    f.parent().unwrap_or(Path::new(".")),
                    None,
                    &mut cache,
                )
                .unwrap(),
            );
        }
    }
    out
}

#[test]
fn quick_profile_matches_golden() {
    let prepared = top_level();
    assert!(prepared.len() >= 4, "the shipped top-level scenarios");
    let opts = CheckOptions {
        max_runs: Some(QUICK_RUNS),
        ..Default::default()
    };
    let r = match check(&prepared, &opts).unwrap() {
        CheckOutput::Complete(r) => r,
        CheckOutput::Shard { .. } => unreachable!(),
    };
    let golden_dir = root().join("golden/results");
    // Timing is information only and varies run to run: kept out of the snapshots.
    for mut g in golden_of(&r.without_timing()) {
        // The plan hash and version move with any change to the plan types or the crate
        // version; `golden diff` reports them, the quick snapshot leaves them out.
        g.plan_hash = None;
        g.crowdspec_version = None;
        insta::with_settings!({
            snapshot_path => root().join("golden/quick"),
            prepend_module_to_snapshot => false,
            omit_expression => true,
        }, {
            insta::assert_yaml_snapshot!(g.scenario.clone(), g);
        });
        let Some(full) = read_golden(&golden_dir, &g.scenario).unwrap() else {
            panic!(
                "{}: no golden result; run `crowdspec golden accept`",
                g.scenario
            );
        };
        let prefix = |v: &[u32]| {
            v.iter()
                .copied()
                .filter(|r| *r < QUICK_RUNS)
                .collect::<Vec<_>>()
        };
        assert_eq!(full.master_seed, g.master_seed, "{}", g.scenario);
        assert_eq!(
            prefix(&full.collision_runs),
            g.collision_runs,
            "{}",
            g.scenario
        );
        assert_eq!(
            prefix(&full.goal_missed_runs),
            g.goal_missed_runs,
            "{}",
            g.scenario
        );
        for (fe, qe) in full.expectations.iter().zip(&g.expectations) {
            assert_eq!(
                prefix(&fe.failing_runs),
                qe.failing_runs,
                "{} {}",
                g.scenario,
                qe.id
            );
        }
    }
}

#[test]
fn real_stack_thread_count_never_changes_the_result() {
    let prepared: Vec<Prepared> = top_level().into_iter().take(1).collect();
    let opts = CheckOptions {
        max_runs: Some(2),
        ..Default::default()
    };
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| match check(&prepared, &opts).unwrap() {
                CheckOutput::Complete(r) => serde_json::to_string(&r.without_timing()).unwrap(),
                CheckOutput::Shard { .. } => unreachable!(),
            })
    };
    assert_eq!(run(1), run(2));
}

/// Sharding and `--resume` with the real stack (predictor, MPC, dynamics), not only with
/// test doubles: two shards merged, and a check resumed after losing a run record, give
/// exactly the unsharded, uninterrupted result; so does a pool of 8 threads.
#[test]
fn real_stack_sharding_and_resume_never_change_the_result() {
    use crowdspec::verify::{Shard, merge};
    let prepared: Vec<Prepared> = top_level().into_iter().take(1).collect();
    let base = CheckOptions {
        max_runs: Some(3),
        ..Default::default()
    };
    let complete = |out: CheckOutput| match out {
        CheckOutput::Complete(r) => serde_json::to_string(&r.without_timing()).unwrap(),
        CheckOutput::Shard { .. } => panic!("expected a complete result"),
    };
    let whole = complete(check(&prepared, &base).unwrap());
    let eight = rayon::ThreadPoolBuilder::new()
        .num_threads(8)
        .build()
        .unwrap()
        .install(|| complete(check(&prepared, &base).unwrap()));
    assert_eq!(whole, eight);

    let tmp = tempfile::tempdir().unwrap();
    let mut dirs = Vec::new();
    for k in 1..=2 {
        let dir = tmp.path().join(format!("shard{k}"));
        let opts = CheckOptions {
            shard: Some(Shard::parse(&format!("{k}/2")).unwrap()),
            out: Some(dir.clone()),
            ..base.clone()
        };
        match check(&prepared, &opts).unwrap() {
            CheckOutput::Shard { runs, .. } => assert!(runs > 0, "shard {k} ran nothing"),
            CheckOutput::Complete(_) => panic!("a shard must not decide verdicts"),
        }
        dirs.push(dir);
    }
    let merged = serde_json::to_string(&merge(&dirs).unwrap().without_timing()).unwrap();
    assert_eq!(whole, merged);

    // Interrupt: keep only the first run record, then resume.
    let dir = tmp.path().join("out");
    let opts = CheckOptions {
        out: Some(dir.clone()),
        ..base.clone()
    };
    complete(check(&prepared, &opts).unwrap());
    let runs_dir = dir.join("runs");
    let file = std::fs::read_dir(&runs_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .next()
        .expect("a run-record file");
    let text = std::fs::read_to_string(&file).unwrap();
    let first: String = text.lines().take(1).map(|l| format!("{l}\n")).collect();
    assert!(text.lines().count() >= 3, "three records before the cut");
    std::fs::write(&file, first).unwrap();
    std::fs::remove_file(dir.join("result.json")).unwrap();
    let resumed = complete(
        check(
            &prepared,
            &CheckOptions {
                resume: true,
                ..opts
            },
        )
        .unwrap(),
    );
    assert_eq!(whole, resumed);
}
