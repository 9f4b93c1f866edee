//! `crowdspec bench planner`.
use std::path::PathBuf;

use super::{CliError, CliResult, EXIT_OK, GlobalArgs};
use crate::plan::bench::{BenchOptions, BenchReport, BenchResult, run_bench};
use crate::plan::export::{EXPORT_SCHEMA_VERSION, ExportEpisode, OcpExport};
use crate::plan::settings::MULTI_START_ALL;

#[derive(Debug, clap::Args)]
pub struct BenchPlannerArgs {
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Write every OCP instance as JSON (schema in `book/src/ocp-export.md`).
    #[arg(long)]
    pub export: Option<PathBuf>,
    /// Scene seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Repeats per configuration, interleaved (each repeat runs every configuration once); the
    /// per-step minimum time is reported.
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Skip the scaling study.
    #[arg(long)]
    pub no_scaling: bool,
    /// Switch the planner's active-set Newton phase off (for comparison; it is on by default).
    #[arg(long)]
    pub no_newton: bool,
    /// Switch the planner's multi-start on with every guess (`MpcSettings::multi_start_max`
    /// = 5; it is off by default).
    #[arg(long)]
    pub multi_start: bool,
    /// Move the plant's measured position (m) and speed (m/s) after every step by seeded
    /// uniform errors up to this size (0: the plant is the planner's model). What RTI's
    /// feedback must absorb: see `fb_noqp`.
    #[arg(long, default_value_t = 0.0)]
    pub state_noise: f64,
}

/// CPU model and core count, from `/proc/cpuinfo` where there is one.
pub fn machine_description() -> String {
    let model = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    format!("{model}, {cores} cores available, {}", std::env::consts::OS)
}

fn row(r: &BenchResult) -> String {
    format!(
        "{:<7} {:<4} {:>5} {:>3} {:>9.3} {:>9.3} {:>9.3} {:>8.3} {:>6.2} {:>6.2} {:>6.3} {:>6.2} {:>6.1} {:>6.0}% {:>5} {:>5} {:>5} {:>7} {:>5} {:>5} {:>7.2}",
        r.constraint,
        r.mode,
        r.pedestrians,
        r.horizon,
        r.median_ms,
        r.p95_ms,
        r.max_ms,
        r.feedback_median_ms,
        r.iterations_mean,
        r.newton_mean,
        r.ms_per_qp,
        r.ipm_per_qp,
        r.us_per_ipm,
        100.0 * r.qp_share,
        r.failures,
        r.fallbacks,
        r.with_slack,
        r.feedback_without_qp,
        r.steps,
        if r.goal_reached { "yes" } else { "no" },
        r.min_distance_m,
    )
}

fn header() -> String {
    format!(
        "{:<7} {:<4} {:>5} {:>3} {:>9} {:>9} {:>9} {:>8} {:>6} {:>6} {:>6} {:>6} {:>6} {:>7} {:>5} {:>5} {:>5} {:>7} {:>5} {:>5} {:>7}",
        "constr",
        "mode",
        "peds",
        "N",
        "median_ms",
        "p95_ms",
        "max_ms",
        "fb_ms",
        "iters",
        "newton",
        "ms/qp",
        "ipm/qp",
        "us/ipm",
        "in_qp",
        "fail",
        "fallb",
        "slack",
        "fb_noqp",
        "steps",
        "goal",
        "min_d_m"
    )
}

/// Render the report as a text table.
pub fn render_text(r: &BenchReport) -> String {
    let mut out = format!(
        "machine: {}\n\ncanonical closed loop\n{}\n",
        r.machine,
        header()
    );
    for x in &r.results {
        out.push_str(&row(x));
        out.push('\n');
    }
    if !r.scaling.is_empty() {
        out.push_str(&format!("\nscaling\n{}\n", header()));
        for x in &r.scaling {
            out.push_str(&row(x));
            out.push('\n');
        }
    }
    out
}

/// Write an OCP export file (schema in `book/src/ocp-export.md`).
pub fn write_export(
    path: &std::path::Path,
    source: String,
    episodes: Vec<ExportEpisode>,
) -> Result<(), CliError> {
    let file = OcpExport {
        schema_version: EXPORT_SCHEMA_VERSION,
        source,
        episodes,
    };
    let text =
        serde_json::to_string(&file).map_err(|e| CliError::internal(format!("export: {e}")))?;
    std::fs::write(path, text)
        .map_err(|e| CliError::internal(format!("cannot write {}: {e}", path.display())))
}

pub fn run_bench_planner(_g: &GlobalArgs, a: BenchPlannerArgs) -> CliResult {
    if a.repeats == 0 {
        return Err(CliError::bad_input("--repeats must be at least 1"));
    }
    if !(a.state_noise.is_finite() && a.state_noise >= 0.0) {
        return Err(CliError::bad_input(format!(
            "--state-noise {}: must be a size of at least 0",
            a.state_noise
        )));
    }
    let opts = BenchOptions {
        seed: a.seed,
        repeats: a.repeats,
        scaling: !a.no_scaling,
        export: a.export.is_some(),
        active_set_newton: !a.no_newton,
        multi_start_max: if a.multi_start {
            MULTI_START_ALL
        } else {
            BenchOptions::default().multi_start_max
        },
        state_noise: a.state_noise,
        ..BenchOptions::default()
    };
    let report = run_bench(machine_description(), &opts)
        .map_err(|e| CliError::internal(format!("bench planner: {e}")))?;
    if let Some(path) = &a.export {
        let source = format!(
            "crowdspec {} bench planner, canonical scene seed {}",
            env!("CARGO_PKG_VERSION"),
            a.seed
        );
        write_export(path, source, report.export.clone())?;
    }
    if a.json {
        let text = serde_json::to_string_pretty(&report)
            .map_err(|e| CliError::internal(format!("json: {e}")))?;
        println!("{text}");
    } else {
        print!("{}", render_text(&report));
    }
    Ok(EXIT_OK)
}
