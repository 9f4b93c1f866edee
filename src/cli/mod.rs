//! The command-line interface: a thin layer over the library. Errors become exit
//! codes here and nowhere else.
//!
//! Exit codes (documented in the README and `book/`):
//! - 0: success / every expectation passed;
//! - 1: at least one expectation failed (or `fmt --check` / `golden diff` found a difference);
//! - 2: bad input (unreadable file, parse or check error, bad flag);
//! - 3: no failure, but at least one expectation is inconclusive;
//! - 4: a run errored (verdict ERROR) or an internal / I/O error occurred.

use std::ffi::OsString;
use std::path::PathBuf;

use clap::{Parser, Subcommand};

pub mod compare;
pub mod crowd;
pub mod lang;
pub mod plan;
pub mod predict;
pub mod progress;
pub mod verify;

pub const EXIT_OK: i32 = 0;
pub const EXIT_FAILED: i32 = 1;
pub const EXIT_BAD_INPUT: i32 = 2;
pub const EXIT_INCONCLUSIVE: i32 = 3;
pub const EXIT_ERROR: i32 = 4;

#[derive(Debug, Parser)]
#[command(
    name = "crowdspec",
    version,
    about = "Scenario checks for prediction-aware MPC among pedestrians"
)]
pub struct Cli {
    #[command(flatten)]
    pub global: GlobalArgs,
    #[command(subcommand)]
    pub command: Command,
}

/// Arguments shared by every subcommand.
#[derive(Debug, Clone, clap::Args)]
pub struct GlobalArgs {
    /// Folder holding `ethucy/` and `hermes/` (like `../shared/data`).
    #[arg(long, global = true, env = "CROWDSPEC_DATA")]
    pub data_dir: Option<PathBuf>,
    /// Colour in diagnostics and tables: auto, always, never.
    #[arg(long, global = true, default_value = "auto")]
    pub color: ColorChoice,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ColorChoice {
    Auto,
    Always,
    Never,
}

/// Whether output to a stream gets colour: `always` and `never` decide; `auto` colours a
/// terminal unless `NO_COLOR` is set to a non-empty value (the no-color.org convention:
/// an empty `NO_COLOR=` does not disable colour).
pub fn color_enabled(
    choice: ColorChoice,
    is_terminal: bool,
    no_color: Option<&std::ffi::OsStr>,
) -> bool {
    match choice {
        ColorChoice::Always => true,
        ColorChoice::Never => false,
        ColorChoice::Auto => is_terminal && no_color.is_none_or(|v| v.is_empty()),
    }
}

/// [`color_enabled`] for standard error, reading `NO_COLOR` from the environment.
pub fn stderr_color(g: &GlobalArgs) -> bool {
    use std::io::IsTerminal;
    color_enabled(
        g.color,
        std::io::stderr().is_terminal(),
        std::env::var_os("NO_COLOR").as_deref(),
    )
}

/// [`color_enabled`] for standard output (tables and diffs).
pub fn stdout_color(g: &GlobalArgs) -> bool {
    use std::io::IsTerminal;
    color_enabled(
        g.color,
        std::io::stdout().is_terminal(),
        std::env::var_os("NO_COLOR").as_deref(),
    )
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print scenario files in canonical form (or check that they are).
    Fmt(lang::FmtArgs),
    /// Compile a scenario file into its fully resolved plan.
    Compile(lang::CompileArgs),
    /// Data-set utilities.
    #[command(subcommand)]
    Data(predict::DataCommand),
    /// Train and evaluate forecasters.
    #[command(subcommand)]
    Predict(predict::PredictCommand),
    /// Benchmarks (speed and memory targets live here, not in unit tests).
    #[command(subcommand)]
    Bench(BenchCommand),
    /// Run the Monte Carlo checks of scenario files and decide their expectations.
    Check(verify::CheckArgs),
    /// Merge sharded check results into the unsharded result.
    Merge(verify::MergeArgs),
    /// Replay one run of a scenario and draw it.
    Replay(verify::ReplayArgs),
    /// Compare the members of a paired sweep (`paired true`) run by run: exact McNemar tests
    /// of collision, goal and success rates against a baseline member.
    Compare(compare::CompareArgs),
    /// Compare check results with the golden outputs, or accept new ones.
    #[command(subcommand)]
    Golden(verify::GoldenCommand),
    /// Explain a diagnostic code (`crowdspec explain E0016`), or list every code.
    Explain(lang::ExplainArgs),
    /// Language server for editors (LSP over standard input and output).
    Lsp,
    /// Fit models to recorded data.
    #[command(subcommand)]
    Calibrate(crowd::CalibrateCommand),
}

#[derive(Debug, Subcommand)]
pub enum BenchCommand {
    /// Closed-loop planner benchmark (per constraint and mode, plus scaling).
    Planner(plan::BenchPlannerArgs),
    /// Predictor inference time.
    Predictor(predict::BenchPredictorArgs),
    /// Monte Carlo throughput and thread speed-up.
    Mc(verify::BenchMcArgs),
    /// Compile time and memory of large scenario files (linear growth).
    Lang(lang::BenchLangArgs),
    /// Crowd-model step time, contact study and reactive-replay fidelity.
    Crowd(crowd::BenchCrowdArgs),
}

/// An error that ends a command: its message is printed to stderr and its code returned.
#[derive(Debug)]
pub struct CliError {
    pub code: i32,
    pub message: String,
}

impl CliError {
    pub fn bad_input(message: impl Into<String>) -> Self {
        CliError {
            code: EXIT_BAD_INPUT,
            message: message.into(),
        }
    }
    pub fn internal(message: impl Into<String>) -> Self {
        CliError {
            code: EXIT_ERROR,
            message: message.into(),
        }
    }
}

pub type CliResult = Result<i32, CliError>;

/// Parse arguments and run; returns the process exit code.
pub fn main_with_args<I, T>(args: I) -> i32
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let code = if e.use_stderr() {
                EXIT_BAD_INPUT
            } else {
                EXIT_OK
            };
            let _ = e.print();
            return code;
        }
    };
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {}", e.message);
            e.code
        }
    }
}

pub fn run(cli: Cli) -> CliResult {
    let g = &cli.global;
    match cli.command {
        Command::Fmt(a) => lang::run_fmt(g, a),
        Command::Compile(a) => lang::run_compile(g, a),
        Command::Data(c) => predict::run_data(g, c),
        Command::Predict(c) => predict::run_predict(g, c),
        Command::Bench(BenchCommand::Planner(a)) => plan::run_bench_planner(g, a),
        Command::Bench(BenchCommand::Predictor(a)) => predict::run_bench_predictor(g, a),
        Command::Bench(BenchCommand::Mc(a)) => verify::run_bench_mc(g, a),
        Command::Bench(BenchCommand::Lang(a)) => lang::run_bench_lang(a),
        Command::Check(a) => verify::run_check(g, a),
        Command::Merge(a) => verify::run_merge(g, a),
        Command::Replay(a) => verify::run_replay(g, a),
        Command::Compare(a) => compare::run_compare(g, a),
        Command::Golden(c) => verify::run_golden(g, c),
        Command::Explain(a) => lang::run_explain(a),
        Command::Lsp => lang::run_lsp(g),
        Command::Calibrate(c) => crowd::run_calibrate(g, c),
        Command::Bench(BenchCommand::Crowd(a)) => crowd::run_bench_crowd(g, a),
    }
}
