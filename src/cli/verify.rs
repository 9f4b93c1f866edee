//! `crowdspec check`, `merge`, `replay`, `golden`, `bench mc`.
use std::path::PathBuf;

use clap::Subcommand;

use super::{CliError, CliResult, GlobalArgs};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Text,
    Json,
    Junit,
}

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Scenario files or folders (default: `scenarios/`, top level only).
    pub paths: Vec<PathBuf>,
    #[arg(long)]
    pub jobs: Option<usize>,
    #[arg(long, default_value = "text")]
    pub format: Format,
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// `K/N`: run only shard K (1-based) of N.
    #[arg(long)]
    pub shard: Option<String>,
    #[arg(long)]
    pub resume: bool,
}

#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    pub dirs: Vec<PathBuf>,
    #[arg(long, default_value = "text")]
    pub format: Format,
}

#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    pub file: PathBuf,
    #[arg(long)]
    pub run: u32,
    #[arg(long)]
    pub out: Option<PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum GoldenCommand {
    Diff { paths: Vec<PathBuf> },
    Accept { paths: Vec<PathBuf> },
}

#[derive(Debug, clap::Args)]
pub struct BenchMcArgs {
    #[arg(long)]
    pub json: bool,
}

pub fn run_check(_g: &GlobalArgs, _a: CheckArgs) -> CliResult {
    Err(CliError::internal("check: not implemented yet (issue 5)"))
}
pub fn run_merge(_g: &GlobalArgs, _a: MergeArgs) -> CliResult {
    Err(CliError::internal("merge: not implemented yet (issue 5)"))
}
pub fn run_replay(_g: &GlobalArgs, _a: ReplayArgs) -> CliResult {
    Err(CliError::internal("replay: not implemented yet (issue 5)"))
}
pub fn run_golden(_g: &GlobalArgs, _c: GoldenCommand) -> CliResult {
    Err(CliError::internal("golden: not implemented yet (issue 5)"))
}
pub fn run_bench_mc(_g: &GlobalArgs, _a: BenchMcArgs) -> CliResult {
    Err(CliError::internal(
        "bench mc: not implemented yet (issue 5)",
    ))
}
