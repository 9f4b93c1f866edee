//! `crowdspec compare`: the members of a paired sweep, run by run.

use std::path::PathBuf;

use super::{CliError, CliResult, EXIT_OK, GlobalArgs};
use crate::verify::paired;
use crate::verify::result::CheckResult;

#[derive(Debug, clap::Args)]
pub struct CompareArgs {
    /// A check result: the JSON of `check --format json`, or a `check --out DIR` folder (its
    /// `result.json`).
    pub result: PathBuf,
    /// The member the others are compared with (default: the first member of each paired
    /// sweep).
    #[arg(long)]
    pub baseline: Option<String>,
    /// Confidence of the rates' exact intervals.
    #[arg(long, default_value_t = 0.95)]
    pub confidence: f64,
    #[arg(long, value_enum, default_value = "text")]
    pub format: CompareFormat,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum CompareFormat {
    Text,
    Json,
    /// One Markdown table, a row per member and event.
    Markdown,
}

pub fn run_compare(_g: &GlobalArgs, a: CompareArgs) -> CliResult {
    let path = if a.result.is_dir() {
        a.result.join("result.json")
    } else {
        a.result.clone()
    };
    let text = std::fs::read_to_string(&path)
        .map_err(|e| CliError::bad_input(format!("{}: {e}", path.display())))?;
    let result: CheckResult = serde_json::from_str(&text)
        .map_err(|e| CliError::bad_input(format!("{}: not a check result: {e}", path.display())))?;
    let rows = paired::compare(&result, a.baseline.as_deref(), a.confidence)
        .map_err(|e| CliError::bad_input(format!("{}: {e}", path.display())))?;
    match a.format {
        CompareFormat::Json => {
            let text = serde_json::to_string_pretty(&rows)
                .map_err(|e| CliError::internal(e.to_string()))?;
            println!("{text}");
        }
        CompareFormat::Text => print!("{}", paired::text(&rows, a.confidence)),
        CompareFormat::Markdown => print!("{}", paired::markdown(&rows, a.confidence)),
    }
    Ok(EXIT_OK)
}
