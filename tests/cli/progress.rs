//! Progress of long commands: the library tells a reporter of every scenario and run (known
//! counts for a whole check and a shard), and the CLI draws bars on a terminal only: nothing
//! extra when standard error is not a terminal or the format is for machines.

use std::path::Path;
use std::process::{Command, Output};
use std::sync::{Arc, Mutex};

use crowdspec::lang::{CompileOptions, compile_file};
use crowdspec::verify::{CheckOptions, DataCache, Progress, RunRecord, check, prepare};

/// Every call a check made, in order (run completions counted).
#[derive(Debug, Default)]
struct Recorder {
    events: Mutex<Vec<String>>,
}

impl Recorder {
    fn push(&self, e: String) {
        self.events.lock().unwrap().push(e);
    }
    fn events(&self) -> Vec<String> {
        self.events.lock().unwrap().clone()
    }
}

impl Progress for Recorder {
    fn check_started(&self, scenarios: usize, runs: u64) {
        self.push(format!("check {scenarios} {runs}"));
    }
    fn scenario_started(&self, name: &str, runs: u64, resumed: u64) {
        self.push(format!("start {name} {runs} {resumed}"));
    }
    fn run_finished(&self, rec: &RunRecord) {
        self.push(format!("run {}", rec.scenario));
    }
    fn scenario_finished(&self, name: &str, used: usize, _wall_s: f64) {
        self.push(format!("done {name} {used}"));
    }
    fn check_finished(&self) {
        self.push("end".into());
    }
}

fn scenario_file(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("empty.crowd");
    std::fs::write(&path, crate::lang::scenario_with("")).unwrap();
    path
}

fn recorded(opts: CheckOptions, dir: &Path) -> Vec<String> {
    let c = compile_file(&scenario_file(dir), &CompileOptions::default()).unwrap();
    let mut cache = DataCache::default();
    let prepared: Vec<_> = c
        .scenarios
        .iter()
        .map(|p| prepare(p, dir, None, &mut cache).unwrap())
        .collect();
    let rec = Arc::new(Recorder::default());
    let opts = CheckOptions {
        progress: Some(rec.clone()),
        ..opts
    };
    check(&prepared, &opts).unwrap();
    rec.events()
}

fn expected(runs: u64, computed: usize) -> Vec<String> {
    let mut e = vec![format!("check 1 {runs}"), format!("start s {runs} 0")];
    e.extend(std::iter::repeat_n("run s".to_string(), computed));
    e.push(format!("done s {computed}"));
    e.push("end".into());
    e
}

#[test]
fn a_check_reports_each_scenario_and_run() {
    let dir = tempfile::tempdir().unwrap();
    let opts = CheckOptions {
        max_runs: Some(5),
        ..Default::default()
    };
    assert_eq!(recorded(opts, dir.path()), expected(5, 5));
}

#[test]
fn a_shard_reports_only_its_runs() {
    let dir = tempfile::tempdir().unwrap();
    let opts = CheckOptions {
        max_runs: Some(7),
        shard: Some(crowdspec::verify::Shard::parse("2/3").unwrap()),
        out: Some(dir.path().join("out")),
        ..Default::default()
    };
    // runs 1 and 4 of 0..7
    assert_eq!(recorded(opts, dir.path()), expected(2, 2));
}

fn check_args<'a>(f: &'a str, format: &'a str) -> Vec<&'a str> {
    vec![
        "--color",
        "never",
        "check",
        f,
        "--max-runs",
        "3",
        "--format",
        format,
    ]
}

#[test]
fn not_a_terminal_gets_nothing_extra() {
    let dir = tempfile::tempdir().unwrap();
    let f = scenario_file(dir.path());
    let f = f.to_str().unwrap();
    for format in ["text", "json", "junit", "markdown"] {
        let out = Command::new(env!("CARGO_BIN_EXE_crowdspec"))
            .args(check_args(f, format))
            .env("TERM", "xterm")
            .output()
            .unwrap();
        assert_eq!(out.status.code(), Some(3), "{format}: inconclusive");
        assert_eq!(String::from_utf8_lossy(&out.stderr), "", "{format}: stderr");
    }
}

/// The command's whole terminal transcript under a pseudo-terminal (`script`, util-linux),
/// or none where `script` is missing.
fn under_terminal(args: &[&str]) -> Option<Output> {
    let bin = env!("CARGO_BIN_EXE_crowdspec");
    let line = std::iter::once(bin)
        .chain(args.iter().copied())
        .map(|a| format!("'{a}'"))
        .collect::<Vec<_>>()
        .join(" ");
    Command::new("script")
        .args(["-qefc", &line, "/dev/null"])
        .env("TERM", "xterm")
        .env("COLUMNS", "120")
        .output()
        .ok()
}

#[test]
fn a_terminal_shows_progress_for_people_only() {
    let dir = tempfile::tempdir().unwrap();
    let f = scenario_file(dir.path());
    let f = f.to_str().unwrap();
    let Some(text) = under_terminal(&check_args(f, "text")) else {
        eprintln!("note: no `script` (util-linux) here; terminal progress not tested");
        return;
    };
    let shown = String::from_utf8_lossy(&text.stdout);
    assert!(shown.contains("3/3 runs"), "{shown}");
    assert!(shown.contains("elapsed"), "{shown}");
    assert!(shown.contains("  s: 3 runs in "), "{shown}");
    let json = under_terminal(&check_args(f, "json")).unwrap();
    let json = String::from_utf8_lossy(&json.stdout);
    assert!(
        !json.contains("elapsed") && !json.contains("runs in"),
        "{json}"
    );
    assert!(json.contains("\"scenarios\""), "{json}");
}
