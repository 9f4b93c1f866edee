//! The sharding recipes under `examples/` (checked as files a team would copy), and shards run
//! as separate `crowdspec` processes at the same time.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use crowdspec::verify::CheckResult;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The workflow's matrix lists shards 1..=N, its shard step runs `--shard K/SHARDS` with
/// `SHARDS` = N, and the merge job needs the shard job and merges every shard folder to
/// JUnit, to the step summary and to the exit code.
#[test]
fn the_github_actions_example_shards_and_merges_consistently() {
    let text = read("examples/github-actions/crowdspec-shards.yml");
    let doc: serde_yaml_ng::Value = serde_yaml_ng::from_str(&text).expect("valid YAML");
    let shards = doc["env"]["SHARDS"].as_u64().expect("env.SHARDS");
    let matrix: Vec<u64> = doc["jobs"]["shard"]["strategy"]["matrix"]["shard"]
        .as_sequence()
        .expect("a shard matrix")
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(matrix, (1..=shards).collect::<Vec<_>>());
    let runs = |job: &str| -> Vec<String> {
        doc["jobs"][job]["steps"]
            .as_sequence()
            .unwrap()
            .iter()
            .filter_map(|s| s["run"].as_str().map(str::to_string))
            .collect()
    };
    let check = runs("shard");
    assert!(check.iter().any(|r| r.contains("check")
        && r.contains("--shard ${{ matrix.shard }}/${{ env.SHARDS }}")
        && r.contains("--out shard-${{ matrix.shard }}")));
    assert_eq!(doc["jobs"]["verdict"]["needs"].as_str(), Some("shard"));
    let merge = runs("verdict");
    for format in ["--format junit", "--format markdown"] {
        assert!(
            merge
                .iter()
                .any(|r| r.contains("merge shard-*") && r.contains(format))
        );
    }
    let last = merge.last().expect("a last step");
    assert!(
        last.contains("merge shard-*") && !last.contains("||"),
        "{last}"
    );
}

/// The Slurm scripts parse as bash, the array script shards by the array's own size, and the
/// merge script reads the folders the array writes.
#[cfg(unix)]
#[test]
fn the_slurm_examples_are_valid_bash_and_agree_on_the_folders() {
    for rel in [
        "examples/slurm/crowdspec-array.sh",
        "examples/slurm/merge.sh",
    ] {
        let out = Command::new("bash")
            .args(["-n", root().join(rel).to_str().unwrap()])
            .output()
            .expect("run bash");
        assert!(
            out.status.success(),
            "{rel}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let array = read("examples/slurm/crowdspec-array.sh");
    assert!(array.contains("--shard \"${SLURM_ARRAY_TASK_ID}/${SLURM_ARRAY_TASK_COUNT}\""));
    assert!(array.contains("--out \"results/shard-${SLURM_ARRAY_TASK_ID}\" --resume"));
    assert!(read("examples/slurm/merge.sh").contains("crowdspec merge results/shard-*"));
}

/// The book shows the example files themselves, not copies that could drift.
#[test]
fn the_sharding_chapter_includes_the_example_files() {
    let book = read("book/src/sharding.md");
    for rel in [
        "examples/github-actions/crowdspec-shards.yml",
        "examples/slurm/crowdspec-array.sh",
        "examples/slurm/merge.sh",
    ] {
        assert!(
            book.contains(&format!("{{{{#include ../../{rel}}}}}")),
            "{rel}"
        );
    }
}

/// A pedestrian crossing a hall with sensing noise: every run differs, 12 runs.
fn scenario(dir: &Path) -> String {
    let path = dir.join("hall.crowd");
    let text = "crowdspec 1\nscenario hall {\n  world {\n    corridor { length 12 m; width 8 m }\n  }\n  robot {\n    start (1 m, 0 m)\n    goal (11 m, 0 m)\n  }\n  pedestrian crosser {\n    waypoints [(uniform(5 m, 7 m), -3.8 m), (6 m, 3.8 m)]\n    speed uniform(0.8 m/s, 1.2 m/s)\n  }\n  runs 12\n  expect collision below 50 percent\n}\n";
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

/// The check result a `--format json` run printed, without its wall-clock fields.
fn result_of(out: std::process::Output) -> CheckResult {
    let r: CheckResult = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    r.without_timing()
}

/// Three shards as three processes started together (as a CI matrix or a Slurm array runs
/// them), each into its own folder: their merge is the unsharded check.
#[test]
fn shards_run_as_concurrent_processes_merge_into_the_unsharded_result() {
    let dir = tempfile::tempdir().unwrap();
    let file = scenario(dir.path());
    let bin = env!("CARGO_BIN_EXE_crowdspec");
    let children: Vec<_> = (1..=3)
        .map(|k| {
            let out = dir.path().join(format!("shard-{k}"));
            Command::new(bin)
                .args(["check", &file, "--jobs", "1", "--shard", &format!("{k}/3")])
                .args(["--out", out.to_str().unwrap()])
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .expect("start a shard")
        })
        .collect();
    for child in children {
        let out = child.wait_with_output().expect("a shard");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let folders: Vec<String> = (1..=3)
        .map(|k| dir.path().join(format!("shard-{k}")).display().to_string())
        .collect();
    let merged = Command::new(bin)
        .arg("merge")
        .args(&folders)
        .args(["--format", "json"])
        .output()
        .expect("merge");
    let whole = Command::new(bin)
        .args(["check", &file, "--format", "json"])
        .output()
        .expect("check");
    assert_eq!(merged.status.code(), whole.status.code());
    let (merged, whole) = (result_of(merged), result_of(whole));
    assert_eq!(merged, whole);
    assert_eq!(whole.scenarios[0].runs_done, 12);
}
