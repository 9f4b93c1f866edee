//! CLI conventions: colour (`--color`, `NO_COLOR`), bad input for impossible run numbers,
//! `--inconclusive-ok` in the exit code, and a shard's stdout in machine formats.

use std::process::{Command, Output};

use crowdspec::cli::{ColorChoice, EXIT_BAD_INPUT, EXIT_INCONCLUSIVE, EXIT_OK, color_enabled};

fn crowdspec(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_crowdspec"))
        .args(args)
        .env_remove("NO_COLOR")
        .output()
        .expect("run crowdspec")
}

/// An empty corridor: no collision is possible, so a short check is inconclusive.
fn scenario(dir: &std::path::Path) -> String {
    let path = dir.join("empty.crowd");
    std::fs::write(&path, crate::lang::scenario_with("")).unwrap();
    path.to_str().unwrap().to_string()
}

#[test]
fn no_color_means_a_non_empty_value() {
    use std::ffi::OsStr;
    let auto = ColorChoice::Auto;
    assert!(color_enabled(auto, true, None));
    assert!(
        color_enabled(auto, true, Some(OsStr::new(""))),
        "an empty NO_COLOR= keeps colour"
    );
    assert!(!color_enabled(auto, true, Some(OsStr::new("1"))));
    assert!(!color_enabled(auto, false, None), "not a terminal");
    assert!(color_enabled(
        ColorChoice::Always,
        false,
        Some(OsStr::new("1"))
    ));
    assert!(!color_enabled(ColorChoice::Never, true, None));
}

#[test]
fn diagnostics_of_check_and_compile_follow_the_same_colour_rule() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.crowd");
    std::fs::write(
        &bad,
        crate::lang::scenario_with("").replace("width 3 m", "width 3"),
    )
    .unwrap();
    let bad = bad.to_str().unwrap();
    for cmd in ["check", "compile"] {
        let always = crowdspec(&["--color", "always", cmd, bad]);
        assert_eq!(always.status.code(), Some(EXIT_BAD_INPUT));
        assert!(
            String::from_utf8_lossy(&always.stderr).contains("\u{1b}["),
            "{cmd}: coloured"
        );
        let never = crowdspec(&["--color", "never", cmd, bad]);
        assert!(
            !String::from_utf8_lossy(&never.stderr).contains("\u{1b}["),
            "{cmd}: plain"
        );
    }
}

#[test]
fn impossible_run_numbers_are_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let f = scenario(dir.path());
    let out = crowdspec(&["check", &f, "--max-runs", "0"]);
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--max-runs must be at least 1"));
    let pics = dir.path().join("pics");
    let pics = pics.to_str().unwrap();
    let past = crowdspec(&["replay", &f, "--run", "100", "--out", pics]);
    assert_eq!(past.status.code(), Some(EXIT_BAD_INPUT));
    assert!(
        String::from_utf8_lossy(&past.stderr).contains("plans 100 runs, numbered 0 to 99"),
        "{}",
        String::from_utf8_lossy(&past.stderr)
    );
    let last = crowdspec(&["replay", &f, "--run", "99", "--out", pics]);
    assert_eq!(
        last.status.code(),
        Some(EXIT_OK),
        "{}",
        String::from_utf8_lossy(&last.stderr)
    );
}

/// A model directory named on the command line that holds no model is bad input, not a
/// benchmark of random weights.
#[test]
fn bench_predictor_with_a_missing_model_is_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no_model");
    let out = crowdspec(&[
        "bench",
        "predictor",
        "--iters",
        "1",
        "--peds",
        "1",
        "--model",
        missing.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(EXIT_BAD_INPUT));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no_model") && err.contains("no model.json"),
        "{err}"
    );
}

#[test]
fn inconclusive_ok_is_also_the_exit_code() {
    let dir = tempfile::tempdir().unwrap();
    let f = scenario(dir.path());
    let plain = crowdspec(&["check", &f, "--max-runs", "5", "--format", "junit"]);
    assert_eq!(plain.status.code(), Some(EXIT_INCONCLUSIVE));
    let ok = crowdspec(&[
        "check",
        &f,
        "--max-runs",
        "5",
        "--format",
        "junit",
        "--inconclusive-ok",
    ]);
    assert_eq!(ok.status.code(), Some(EXIT_OK));
    let xml = String::from_utf8_lossy(&ok.stdout);
    assert!(
        xml.starts_with("<?xml") && xml.contains("failures=\"0\""),
        "{xml}"
    );
}

#[test]
fn a_shard_prints_only_its_format_on_stdout() {
    let dir = tempfile::tempdir().unwrap();
    let f = scenario(dir.path());
    let run = |format: &str, k: &str| {
        let out = dir.path().join(format!("{format}-{k}"));
        crowdspec(&[
            "check",
            &f,
            "--shard",
            &format!("{k}/2"),
            "--out",
            out.to_str().unwrap(),
            "--format",
            format,
            "--max-runs",
            "4",
        ])
    };
    let junit = run("junit", "1");
    assert_eq!(junit.status.code(), Some(EXIT_OK));
    assert_eq!(
        String::from_utf8_lossy(&junit.stdout),
        "",
        "no text line where XML is expected"
    );
    assert!(String::from_utf8_lossy(&junit.stderr).contains("shard 1/2: 2 runs"));
    let json = run("json", "2");
    let v: serde_json::Value = serde_json::from_slice(&json.stdout).expect("JSON on stdout");
    assert_eq!(v["shard"], "2/2");
    assert_eq!(v["runs"], 2);
    let text = run("text", "1");
    assert!(String::from_utf8_lossy(&text.stdout).starts_with("shard 1/2: 2 runs"));
}

/// `--color always` colours the check table's verdicts and the golden diff; `never` and a
/// pipe (auto) leave them plain.
#[test]
fn color_always_colours_tables_and_diffs() {
    let dir = tempfile::tempdir().unwrap();
    let f = scenario(dir.path());
    let out = dir.path().join("out");
    let out = out.to_str().unwrap();
    let esc = |o: &Output| String::from_utf8_lossy(&o.stdout).contains("\u{1b}[");
    let always = crowdspec(&[
        "--color",
        "always",
        "check",
        &f,
        "--max-runs",
        "3",
        "--out",
        out,
    ]);
    assert_eq!(always.status.code(), Some(EXIT_INCONCLUSIVE));
    assert!(esc(&always), "coloured table");
    let plain = String::from_utf8_lossy(&always.stdout).replace("\u{1b}[33m", "");
    assert!(
        plain.contains("INCONCLUSIVE\u{1b}[0m"),
        "the verdict is coloured: {plain}"
    );
    for choice in ["never", "auto"] {
        let o = crowdspec(&["--color", choice, "check", &f, "--max-runs", "3"]);
        assert!(!esc(&o), "{choice}: plain");
    }
    let golden = dir.path().join("golden");
    std::fs::create_dir(&golden).unwrap();
    let golden = golden.to_str().unwrap();
    let diff = |choice: &str| {
        crowdspec(&[
            "--color",
            choice,
            "golden",
            "diff",
            "--results",
            out,
            "--golden",
            golden,
        ])
    };
    let coloured = diff("always");
    assert_eq!(coloured.status.code(), Some(1), "a new scenario differs");
    assert!(esc(&coloured), "coloured diff");
    assert!(String::from_utf8_lossy(&coloured.stdout).contains("no golden result yet"));
    assert!(!esc(&diff("never")));
}

/// `crowdspec compile F | head -c 1`: the reader goes away after one byte, and the command
/// ends as other tools do (killed by SIGPIPE), not with a panic about a broken pipe.
#[cfg(unix)]
#[test]
fn a_closed_pipe_ends_the_command_quietly() {
    use std::io::Read;
    use std::os::unix::process::ExitStatusExt;
    use std::process::Stdio;
    let dir = tempfile::tempdir().unwrap();
    // 500 pedestrians: a plan far longer than a pipe's buffer (64 KiB)
    let file = dir.path().join("many.crowd");
    std::fs::write(&file, crowdspec::lang::bench::generated(500)).unwrap();
    let file = file.to_str().unwrap().to_string();
    let mut child = Command::new(env!("CARGO_BIN_EXE_crowdspec"))
        .args(["compile", &file])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run crowdspec");
    let mut stdout = child.stdout.take().unwrap();
    let mut one = [0u8; 1];
    stdout.read_exact(&mut one).expect("the plan's first byte");
    drop(stdout);
    let out = child.wait_with_output().expect("wait");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{stderr}");
}
