//! Report snapshots (text without wall-clock figures, JUnit, golden YAML) on the test-double
//! scenario, the replay pictures, and the CLI's exit codes for bad input.

use crowdspec::report::{JunitOptions, check_text, junit};
use crowdspec::verify::golden::golden_of;
use crowdspec::verify::{CheckOptions, CheckOutput, CheckResult, Verdict, check};

use super::doubles::prepared;

fn result() -> CheckResult {
    let p = vec![
        prepared("doubles_a", 30, 5, 0.8),
        prepared("doubles_b", 30, 6, 0.0),
    ];
    match check(&p, &CheckOptions::default()).unwrap() {
        CheckOutput::Complete(r) => r.without_timing(),
        CheckOutput::Shard { .. } => unreachable!(),
    }
}

#[test]
fn text_junit_and_golden_snapshots() {
    let r = result();
    insta::assert_snapshot!("check_text", check_text(&r, false));
    insta::assert_snapshot!("check_junit", junit(&r, JunitOptions::default()));
    insta::assert_snapshot!(
        "check_markdown",
        crowdspec::report::text::check_markdown(&r)
    );
    let mut g = golden_of(&r)[1].clone();
    // Hash and version move with the plan types and the crate version: not snapshotted.
    assert_eq!(g.plan_hash.as_ref().map(String::len), Some(64));
    g.plan_hash = None;
    g.crowdspec_version = None;
    insta::assert_yaml_snapshot!("golden_doubles_b", g);
    // JUnit: inconclusive counts as a failure unless asked otherwise.
    let inconclusive = r
        .scenarios
        .iter()
        .flat_map(|s| &s.expectations)
        .filter(|e| e.verdict == Verdict::Inconclusive)
        .count();
    let failed = r
        .scenarios
        .iter()
        .flat_map(|s| &s.expectations)
        .filter(|e| e.verdict == Verdict::Fail)
        .count();
    let strict = junit(&r, JunitOptions::default());
    let lenient = junit(
        &r,
        JunitOptions {
            inconclusive_passes: true,
        },
    );
    assert!(strict.contains(&format!("failures=\"{}\"", failed + inconclusive)));
    assert!(lenient.contains(&format!("failures=\"{failed}\"")));
}

#[test]
fn replay_pictures_show_robot_pedestrians_and_forecasts() {
    let p = prepared("pic", 1, 5, 0.8);
    let mut trace = crowdspec::sim::Trace::default();
    let m = crowdspec::sim::run_episode(&p.plan, &p.replay, &p.stack, 0, Some(&mut trace)).unwrap();
    assert_eq!(trace.robot.len(), m.steps as usize + 1);
    assert_eq!(trace.forecasts.len(), m.steps as usize);
    let settings = crowdspec::report::svg::PictureSettings {
        steps: vec![0, 5],
        ellipses: 8,
    };
    let still = crowdspec::report::svg::replay_svg(&p.plan.world, &trace, "pic", &settings);
    assert!(still.starts_with("<svg") && still.trim_end().ends_with("</svg>"));
    assert!(still.contains("<ellipse"), "forecast ellipses drawn");
    assert!(still.contains("t=2.0s"));
    let anim = crowdspec::report::svg::replay_animation_svg(&p.plan.world, &trace, "pic");
    assert!(anim.contains("<animate attributeName=\"cx\""));
    assert!(anim.contains("repeatCount=\"indefinite\""));
    // Legend, scale bar, goal tolerance; a viewer without animation sees the robot at its start.
    for text in [
        "robot path",
        "planned trajectory",
        "goal and its tolerance",
        " m</text>",
    ] {
        assert!(still.contains(text), "{text}");
    }
    // The robot's static position is its first animated value (the start).
    let robot = &anim[anim.rfind("<circle cx=\"").expect("robot circle")..];
    let static_cx = robot.split('"').nth(1).expect("cx");
    let values = &robot[robot.find("values=\"").expect("animated cx") + 8..];
    assert_eq!(values.split(';').next(), Some(static_cx));
    assert!(
        !anim.contains("<circle r="),
        "every circle has a static position"
    );
    // No ellipses when asked for none; a collision is marked where it happened.
    let none = crowdspec::report::svg::PictureSettings {
        steps: vec![0, 5],
        ellipses: 0,
    };
    let plain = crowdspec::report::svg::replay_svg(&p.plan.world, &trace, "pic", &none);
    assert!(!plain.contains("<ellipse cx=\"0\""));
    assert_eq!(still.contains("collision ("), m.collision);
    // The PNG renders, and is not blank.
    let png = crowdspec::report::png::svg_to_png(&still).expect("renders");
    assert!(png.starts_with(b"\x89PNG"));
    let px = crowdspec::report::png::non_white_fraction(&still).expect("renders");
    assert!(px > 0.01 && px < 0.9, "{px}");
}

fn cli(args: &[&str]) -> i32 {
    let mut v = vec!["crowdspec"];
    v.extend_from_slice(args);
    crowdspec::cli::main_with_args(v)
}

#[test]
fn cli_bad_input_exit_codes() {
    use crowdspec::cli::EXIT_BAD_INPUT;
    assert_eq!(cli(&["check", "no/such/path.crowd"]), EXIT_BAD_INPUT);
    assert_eq!(cli(&["check", "--shard", "1/2", "x.crowd"]), EXIT_BAD_INPUT);
    assert_eq!(
        cli(&["check", "--shard", "3/2", "--out", "/tmp/x", "x.crowd"]),
        EXIT_BAD_INPUT
    );
    assert_eq!(cli(&["check", "--resume", "x.crowd"]), EXIT_BAD_INPUT);
    assert_eq!(cli(&["merge"]), EXIT_BAD_INPUT);
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().to_str().unwrap();
    assert_eq!(
        cli(&["check", empty]),
        EXIT_BAD_INPUT,
        "a folder without scenarios"
    );
    assert_eq!(
        cli(&["merge", empty]),
        EXIT_BAD_INPUT,
        "not a result folder"
    );
}

#[test]
fn cli_golden_accept_diff_and_merge_on_stored_results() {
    use crowdspec::cli::{EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK};
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("res");
    let golden = tmp.path().join("golden");
    let write = |dir: &std::path::Path, caution: f64| {
        let opts = CheckOptions {
            out: Some(dir.to_path_buf()),
            ..Default::default()
        };
        check(&[prepared("cli", 40, 2, caution)], &opts).unwrap()
    };
    let CheckOutput::Complete(r) = write(&out, 0.8) else {
        unreachable!()
    };
    let (o, g) = (out.to_str().unwrap(), golden.to_str().unwrap());
    // The result has FAILing claims: accept refuses it (exit 1, nothing written) unless
    // --allow-fail.
    assert!(!crowdspec::verify::golden::failing_claims(&r).is_empty());
    assert_eq!(
        cli(&["golden", "accept", "--results", o, "--golden", g]),
        EXIT_FAILED
    );
    assert!(!golden.exists());
    // A missing golden folder is bad input, not "every scenario is new".
    assert_eq!(
        cli(&["golden", "diff", "--results", o, "--golden", g]),
        EXIT_BAD_INPUT
    );
    assert_eq!(
        cli(&[
            "golden",
            "accept",
            "--results",
            o,
            "--golden",
            g,
            "--allow-fail"
        ]),
        EXIT_OK
    );
    assert!(golden.join("cli.yaml").is_file());
    assert_eq!(
        cli(&["golden", "diff", "--results", o, "--golden", g]),
        EXIT_OK
    );
    // `merge` of the one unsharded folder reproduces the check, exit code included.
    let expected = crowdspec::cli::verify::exit_code(&r);
    assert_eq!(cli(&["merge", o]), expected);
    // A regressed planner: the diff exits 1 and writes its HTML page.
    let bad = tmp.path().join("bad");
    write(&bad, 0.0);
    let html = tmp.path().join("diff.html");
    let code = cli(&[
        "golden",
        "diff",
        "--results",
        bad.to_str().unwrap(),
        "--golden",
        g,
        "--format",
        "markdown",
        "--html",
        html.to_str().unwrap(),
    ]);
    assert_eq!(code, EXIT_FAILED);
    assert!(std::fs::read_to_string(&html).unwrap().contains("<svg"));
}

/// Every INCONCLUSIVE says why: the Holm level is the family level over the remaining ranks,
/// and the run count it gives is the smallest that decides the claim at the observed rate.
#[test]
fn every_inconclusive_is_explained_with_the_runs_that_would_decide_it() {
    use crowdspec::verify::stats::{Claim, Decision, decide};
    let r = result();
    let mut explained = 0;
    for e in r.scenarios.iter().flat_map(|s| &s.expectations) {
        assert_eq!(
            e.verdict == Verdict::Inconclusive,
            e.why_inconclusive.is_some(),
            "{}: {:?}",
            e.id,
            e.why_inconclusive
        );
        let Some(why) = &e.why_inconclusive else {
            continue;
        };
        explained += 1;
        assert_eq!(why.family_size, r.family_size);
        // α / (m - rank) for some rank.
        let ranks = r.family_alpha / why.level;
        assert!(
            (ranks - ranks.round()).abs() < 1e-9 && ranks >= 1.0,
            "{}",
            why.level
        );
        assert!(why.reason.contains("Holm level"), "{}", why.reason);
        let (Some(n), Some(v)) = (why.runs_to_decide, why.would_be) else {
            continue;
        };
        let claim = match e.bound_side {
            crowdspec::verify::result::BoundSide::Upper => Claim::RateBelow {
                delta: why.threshold,
            },
            crowdspec::verify::result::BoundSide::Lower => Claim::RateAtLeast { p0: why.threshold },
        };
        let rate = e.k as f64 / e.n as f64;
        assert_eq!(rate, why.rate);
        let at = |runs: u64| {
            let k = (rate * runs as f64).round() as u64;
            decide(claim, k, runs, 1.0 - why.level).unwrap().decision
        };
        let want = if v == Verdict::Pass {
            Decision::Pass
        } else {
            Decision::Fail
        };
        assert_eq!(at(n), want, "{}: {n} runs", e.id);
        assert!(
            n <= e.n || at(n - 1) != want,
            "{}: {n} is not the smallest",
            e.id
        );
    }
    assert!(
        explained >= 2,
        "the double scenarios have INCONCLUSIVE claims"
    );
}

/// The compiler's warning for runs that pass alone but not at the Holm level of the file's
/// family: 59 runs pass `collision below 5 percent` alone (an error below), but in a family of
/// two the first Holm step needs 72; a sequential claim's SPRT at alpha/2 needs 143, not 116.
#[test]
fn holm_family_warning_names_the_runs_needed() {
    use crowdspec::lang::check::holm_warnings;
    use crowdspec::lang::{CompileOptions, compile_str};
    let scenario = |name: &str, runs: &str| {
        format!(
            "scenario {name} {{\n  world {{\n    corridor {{ length 12 m; width 3 m }}\n  }}\n  robot {{\n    start (1 m, 0 m)\n    goal (11 m, 0 m)\n  }}\n  runs {runs}\n  expect collision below 5 percent\n}}\n"
        )
    };
    let compile = |a: &str, b: &str| {
        let text = format!("crowdspec 1\n{}{}", scenario("a", a), scenario("b", b));
        compile_str("t.crowd", &text, &CompileOptions::default())
            .unwrap_or_else(|d| panic!("{}", d.render(false)))
            .scenarios
    };
    let w = holm_warnings(&compile("59", "72"));
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("scenario `a`: 59 runs may not pass") && w[0].contains("needs 72 runs"),
        "{}",
        w[0]
    );
    assert!(holm_warnings(&compile("72", "72")).is_empty());
    let w = holm_warnings(&compile("sequential(max: 120)", "100"));
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(
        w[0].contains("120 runs can never pass") && w[0].contains("needs 143 runs"),
        "{}",
        w[0]
    );
    // A single claim has no family to correct for.
    let one = compile_str(
        "t.crowd",
        &format!("crowdspec 1\n{}", scenario("a", "59")),
        &CompileOptions::default(),
    )
    .unwrap();
    assert!(holm_warnings(&one.scenarios).is_empty());
}
