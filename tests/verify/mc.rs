//! Thread count, sharding, resume and merge never change a result; errors are never dropped.

use std::sync::Arc;

use crowdspec::plan::Planner;
use crowdspec::verify::{CheckOptions, CheckOutput, CheckResult, Shard, Verdict, check, merge};

use super::doubles::{SteerToGoal, prepared, reactive_prepared};

fn in_pool<T: Send>(threads: usize, f: impl FnOnce() -> T + Send) -> T {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("pool")
        .install(f)
}

fn complete(out: CheckOutput) -> CheckResult {
    match out {
        CheckOutput::Complete(r) => r.without_timing(),
        CheckOutput::Shard { .. } => panic!("expected a complete result"),
    }
}

/// Two scripted scenarios and one with reactive pedestrians (social force and ORCA).
fn three_scenarios() -> Vec<crowdspec::verify::Prepared> {
    vec![
        prepared("a", 24, 7, 0.8),
        prepared("b", 16, 9, 0.2),
        reactive_prepared("c", 12, 5),
    ]
}

#[test]
fn thread_count_never_changes_the_result() {
    let p = three_scenarios();
    let r1 = in_pool(1, || complete(check(&p, &CheckOptions::default()).unwrap()));
    let r2 = in_pool(2, || complete(check(&p, &CheckOptions::default()).unwrap()));
    let r8 = in_pool(8, || complete(check(&p, &CheckOptions::default()).unwrap()));
    assert_eq!(r1, r2);
    assert_eq!(r1, r8);
    // Bit-identical serialisations too (floats included).
    assert_eq!(
        serde_json::to_string(&r1).unwrap(),
        serde_json::to_string(&r8).unwrap()
    );
    // The scenario is not trivial: something happens in it.
    let a = &r1.scenarios[0];
    assert_eq!(a.runs_done, 24);
    assert!(a.metrics.path_length_m_mean > 5.0);
    assert!(a.metrics.min_distance_m_mean.is_some());
}

#[test]
fn shards_merge_into_the_unsharded_result() {
    let p = three_scenarios();
    let whole = complete(check(&p, &CheckOptions::default()).unwrap());
    let tmp = tempfile::tempdir().unwrap();
    let mut dirs = Vec::new();
    for k in 1..=3 {
        let dir = tmp.path().join(format!("shard{k}"));
        let opts = CheckOptions {
            shard: Some(Shard::parse(&format!("{k}/3")).unwrap()),
            out: Some(dir.clone()),
            ..Default::default()
        };
        match in_pool(2, || check(&p, &opts).unwrap()) {
            CheckOutput::Shard { runs, .. } => assert!(runs > 0),
            CheckOutput::Complete(_) => panic!("a shard must not decide verdicts"),
        }
        dirs.push(dir);
    }
    let merged = merge(&dirs).unwrap().without_timing();
    assert_eq!(whole, merged);
    // A missing shard is an error naming the gap, not a smaller sample.
    let err = merge(&dirs[..2]).unwrap_err().to_string();
    assert!(err.contains("lacks"), "{err}");
}

#[test]
fn resume_continues_an_interrupted_check() {
    let p = three_scenarios();
    let whole = complete(check(&p, &CheckOptions::default()).unwrap());
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("out");
    let opts = CheckOptions {
        out: Some(dir.clone()),
        ..Default::default()
    };
    complete(check(&p, &opts).unwrap());
    // Simulate an interruption: keep the first 5 records of `a`, cut the 6th in half,
    // and drop all of `b`.
    let runs = dir.join("runs");
    let mut files: Vec<_> = std::fs::read_dir(&runs)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.sort();
    let a_text = std::fs::read_to_string(&files[0]).unwrap();
    let lines: Vec<&str> = a_text.lines().collect();
    let mut cut = lines[..5].join("\n");
    cut.push('\n');
    cut.push_str(&lines[5][..lines[5].len() / 2]);
    std::fs::write(&files[0], cut).unwrap();
    std::fs::remove_file(&files[1]).unwrap();
    std::fs::remove_file(dir.join("result.json")).unwrap();
    // Without --resume the folder is refused.
    assert!(check(&p, &opts).is_err());
    let resumed = complete(
        check(
            &p,
            &CheckOptions {
                resume: true,
                ..opts.clone()
            },
        )
        .unwrap(),
    );
    assert_eq!(whole, resumed);
    // A changed scenario cannot be resumed into the same folder.
    let mut changed = three_scenarios();
    changed[0].plan.runs.master_seed = 8;
    let err = check(
        &changed,
        &CheckOptions {
            resume: true,
            ..opts
        },
    );
    assert!(err.is_err());
}

struct Panicky;
impl Planner for Panicky {
    fn step(&mut self, _: &crowdspec::plan::PlanRequest<'_>) -> crowdspec::plan::StepOutcome {
        panic!("planner exploded")
    }
}

#[test]
fn a_crashing_run_makes_every_verdict_error() {
    let mut p = prepared("crash", 10, 1, 0.8);
    let inner = p.stack.planner.clone();
    // Run 3's planner panics: the factory cannot know the run, so count calls per thread-free
    // atomic instead: the fourth planner made panics.
    let made = Arc::new(std::sync::atomic::AtomicU32::new(0));
    let m = made.clone();
    p.stack.planner = Arc::new(move || {
        if m.fetch_add(1, std::sync::atomic::Ordering::SeqCst) == 3 {
            Ok(Box::new(Panicky) as Box<dyn Planner>)
        } else {
            inner()
        }
    });
    let r = in_pool(1, || {
        complete(check(&[p], &CheckOptions::default()).unwrap())
    });
    let s = &r.scenarios[0];
    assert_eq!(s.errors.len(), 1);
    assert!(s.errors[0].message.contains("planner exploded"));
    assert!(s.expectations.iter().all(|e| e.verdict == Verdict::Error));
    assert_eq!(r.overall(), Verdict::Error);
    let _ = SteerToGoal { caution_m: 0.0 };
}

#[test]
fn sequential_mode_is_deterministic_and_stops_early() {
    use crowdspec::scenario::RunMode;
    let mut p = prepared("seq", 0, 3, 0.8);
    p.plan.runs.mode = RunMode::Sequential { max: 400 };
    // Only the collision claim, with an easy threshold: the SPRT accepts H1 early.
    p.plan.expectations.truncate(1);
    let ps = vec![p];
    let r1 = in_pool(1, || {
        complete(check(&ps, &CheckOptions::default()).unwrap())
    });
    let r2 = in_pool(2, || {
        complete(check(&ps, &CheckOptions::default()).unwrap())
    });
    assert_eq!(r1, r2);
    let e = &r1.scenarios[0].expectations[0];
    let seq = e.sequential.as_ref().unwrap();
    assert!(
        r1.scenarios[0].runs_done < 400,
        "{:?}",
        r1.scenarios[0].runs_done
    );
    assert_eq!(seq.decided_at, Some(r1.scenarios[0].runs_done));
    // Sharding a sequential scenario is refused.
    let err = check(
        &ps,
        &CheckOptions {
            shard: Some(Shard::parse("1/2").unwrap()),
            ..Default::default()
        },
    );
    assert!(err.is_err());
}

/// `bench mc` with nothing to time is an error before any work (it indexed an empty sample).
#[test]
fn bench_mc_rejects_zero_runs_or_steps() {
    use crowdspec::verify::bench::{BenchMcSettings, bench_mc};
    for (runs, steps) in [(0, 10), (3, 0), (0, 0)] {
        let s = BenchMcSettings {
            runs,
            steps,
            model: None,
            data_dir: None,
            behavior: Default::default(),
        };
        let e = bench_mc(&s).expect_err("nothing to time");
        assert!(e.contains("--runs and --steps must be at least 1"), "{e}");
    }
    let ok = BenchMcSettings {
        runs: 1,
        steps: 1,
        model: None,
        data_dir: None,
        behavior: Default::default(),
    };
    assert!(ok.validate().is_ok());
}

/// Sequential mode end to end: `check --out`, `merge` of that folder, `--resume` of it and the
/// golden file all give the SPRT's verdict on the same runs, although the folder holds runs
/// computed past the stopping point (the rest of the last parallel batch).
#[test]
fn sequential_check_merge_resume_and_golden_agree() {
    use crowdspec::scenario::RunMode;
    use crowdspec::verify::golden::golden_of;
    use crowdspec::verify::store::read_records;
    let mut p = prepared("seq", 0, 3, 0.8);
    p.plan.runs.mode = RunMode::Sequential { max: 400 };
    p.plan.expectations.truncate(1);
    let ps = vec![p];
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("res");
    let opts = |resume| CheckOptions {
        out: Some(out.clone()),
        resume,
        ..Default::default()
    };
    let r = complete(check(&ps, &opts(false)).unwrap());
    let stop = r.scenarios[0].runs_done;
    let stored = read_records(&out, "seq").unwrap().len() as u32;
    assert!(
        stored > stop,
        "the folder holds runs past the stop: {stored} stored, stopped at {stop}"
    );
    let e = &r.scenarios[0].expectations[0];
    let seq = e.sequential.as_ref().unwrap();
    // The SPRT decided (this planner collides often: it accepts H0, a FAIL) at the stop.
    assert_eq!((e.verdict, seq.state.as_str()), (Verdict::Fail, "AcceptH0"));
    assert_eq!(e.verdict_alone, e.verdict);
    assert_eq!((e.n, seq.decided_at), (u64::from(stop), Some(stop)));
    assert_eq!(
        merge(std::slice::from_ref(&out)).unwrap().without_timing(),
        r
    );
    assert_eq!(complete(check(&ps, &opts(true)).unwrap()), r);
    let g = &golden_of(&r)[0].expectations[0];
    assert_eq!((g.verdict, g.n), (Verdict::Fail, u64::from(stop)));
    assert_eq!(g.sequential.as_deref(), Some("AcceptH0"));
    // Interrupted after a few runs: `merge` refuses the unfinished folder, `--resume`
    // finishes it with the same result.
    let file = out
        .join("runs")
        .join(crowdspec::verify::store::records_file("seq"));
    let text = std::fs::read_to_string(&file).unwrap();
    let mut kept: Vec<&str> = text.lines().collect();
    kept.sort_by_key(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["run"].as_u64());
    kept.truncate(1);
    std::fs::write(&file, kept.join("\n") + "\n").unwrap();
    let _ = std::fs::remove_file(out.join("result.json"));
    assert!(merge(std::slice::from_ref(&out)).is_err(), "unfinished");
    assert_eq!(complete(check(&ps, &opts(true)).unwrap()), r);
    assert_eq!(
        merge(std::slice::from_ref(&out)).unwrap().without_timing(),
        r
    );
}

/// A sequential claim that runs out of runs is INCONCLUSIVE and says why: where its
/// likelihood ratio stopped, and about how many runs it would need (Wald's average).
#[test]
fn a_truncated_sprt_explains_itself() {
    use crowdspec::scenario::RunMode;
    let mut p = prepared("short", 0, 3, 0.8);
    // P(collision) < 0.3 against p1 = 0.15: three runs cannot reach either boundary
    // (3 ln(1/2) = -2.08 > ln 0.1, 3 ln(0.85/0.7) = 0.58 < ln 20).
    p.plan.runs.mode = RunMode::Sequential { max: 3 };
    p.plan.expectations.truncate(1);
    let r = complete(check(&[p], &CheckOptions::default()).unwrap());
    let e = &r.scenarios[0].expectations[0];
    assert_eq!(e.verdict, Verdict::Inconclusive);
    assert_eq!(e.sequential.as_ref().unwrap().state, "Truncated");
    let why = e.why_inconclusive.as_ref().unwrap();
    assert!(
        why.reason.contains("the SPRT used all 3 runs"),
        "{}",
        why.reason
    );
    assert!((why.level - 0.05).abs() < 1e-12, "family of one: alpha");
    assert!(why.runs_to_decide.is_some_and(|n| n > 3), "{why:?}");
}
