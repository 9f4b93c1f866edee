//! `crowdspec fmt` and `crowdspec compile`.
use std::path::PathBuf;

use super::{CliError, CliResult, GlobalArgs};

#[derive(Debug, clap::Args)]
pub struct FmtArgs {
    /// Exit 1 (and list the files) when a file is not in canonical form; write nothing.
    #[arg(long)]
    pub check: bool,
    pub files: Vec<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Emit {
    Json,
    Yaml,
}

#[derive(Debug, clap::Args)]
pub struct CompileArgs {
    pub file: PathBuf,
    #[arg(long, default_value = "json")]
    pub emit: Emit,
}

pub fn run_fmt(_g: &GlobalArgs, _a: FmtArgs) -> CliResult {
    Err(CliError::internal("fmt: not implemented yet (issue 2)"))
}

pub fn run_compile(_g: &GlobalArgs, _a: CompileArgs) -> CliResult {
    Err(CliError::internal("compile: not implemented yet (issue 2)"))
}
