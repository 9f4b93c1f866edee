//! `crowdspec data ...`, `crowdspec predict ...`, `crowdspec bench predictor`.
use std::path::PathBuf;

use clap::Subcommand;

use super::{CliError, CliResult, GlobalArgs};

#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Download the ETH/UCY files and verify their SHA-256.
    Fetch {
        /// Base URL of the archive (default: the public Social-STGCNN copy).
        #[arg(long)]
        url: Option<String>,
    },
}

#[derive(Debug, Subcommand)]
pub enum PredictCommand {
    /// Train a deep ensemble on one leave-one-scene-out split.
    Train {
        #[arg(long)]
        split: String,
        #[arg(long)]
        out: PathBuf,
    },
    /// Evaluate a predictor on the test scenes.
    Eval {
        #[arg(long, default_value = "cv")]
        predictor: String,
        #[arg(long, default_value = "all")]
        split: String,
        #[arg(long)]
        model: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Debug, clap::Args)]
pub struct BenchPredictorArgs {
    #[arg(long)]
    pub json: bool,
}

pub fn run_data(_g: &GlobalArgs, _c: DataCommand) -> CliResult {
    Err(CliError::internal("data: not implemented yet (issue 3)"))
}

pub fn run_predict(_g: &GlobalArgs, _c: PredictCommand) -> CliResult {
    Err(CliError::internal("predict: not implemented yet (issue 3)"))
}

pub fn run_bench_predictor(_g: &GlobalArgs, _a: BenchPredictorArgs) -> CliResult {
    Err(CliError::internal(
        "bench predictor: not implemented yet (issue 3)",
    ))
}
