//! Integration tests for the lang stage: spans, diagnostics (one fixture per error
//! kind, snapshotted), the formatter round trip, robustness, the shipped scenarios and
//! their compiled plans (golden snapshots under `golden/compile/`), and known answers.

mod diagnostics;
mod robustness;
mod roundtrip;
mod scenarios;
mod semantics;
mod spans;

use std::path::{Path, PathBuf};

/// The crate root (tests run with it as the working directory).
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `path` relative to the crate root, with `/` separators (no absolute paths in snapshots).
pub fn rel(path: &Path) -> PathBuf {
    let r = path.strip_prefix(root()).unwrap_or(path);
    PathBuf::from(r.to_string_lossy().replace('\\', "/"))
}

/// A minimal valid scenario with `extra` entries added inside the scenario block.
pub fn scenario_with(extra: &str) -> String {
    format!(
        "crowdspec 1\nscenario s {{\n  world {{\n    corridor {{ length 12 m; width 3 m }}\n  }}\n  robot {{\n    start (1 m, 0 m)\n    goal (11 m, 0 m)\n  }}\n  runs 100\n  expect collision below 5 percent\n{extra}\n}}\n"
    )
}

/// Proptest case count: `default`, or `PROPTEST_CASES` when set (for long local runs).
pub fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}
