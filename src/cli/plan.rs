//! `crowdspec bench planner`.
use std::path::PathBuf;

use super::{CliError, CliResult, GlobalArgs};

#[derive(Debug, clap::Args)]
pub struct BenchPlannerArgs {
    #[arg(long)]
    pub json: bool,
    /// Write every OCP instance as JSON (schema in `book/`).
    #[arg(long)]
    pub export: Option<PathBuf>,
}

pub fn run_bench_planner(_g: &GlobalArgs, _a: BenchPlannerArgs) -> CliResult {
    Err(CliError::internal(
        "bench planner: not implemented yet (issue 4)",
    ))
}
