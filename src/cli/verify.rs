//! `crowdspec check`, `merge`, `replay`, `golden`, `bench mc`.
use std::path::{Path, PathBuf};

use clap::Subcommand;

use super::{CliError, CliResult, EXIT_ERROR, EXIT_FAILED, EXIT_INCONCLUSIVE, EXIT_OK, GlobalArgs};
use crate::report::{JunitOptions, junit};
use crate::verify::golden::{self, DEFAULT_DIFF_ALPHA};
use crate::verify::{
    CheckOptions, CheckOutput, CheckResult, DataCache, Prepared, Shard, Verdict, VerifyError,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Format {
    Text,
    Json,
    Junit,
    /// Episode metrics with 95 % intervals and the verdicts, as Markdown tables.
    Markdown,
}

#[derive(Debug, clap::Args)]
pub struct CheckArgs {
    /// Scenario files or folders (default: `scenarios/`, top level only).
    pub paths: Vec<PathBuf>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub jobs: Option<usize>,
    #[arg(long, default_value = "text")]
    pub format: Format,
    /// Write per-run results as they finish (JSON lines), the manifest and the result here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// `K/N`: run only shard K (1-based) of N (runs r with r mod N = K-1); needs --out.
    #[arg(long)]
    pub shard: Option<String>,
    /// Continue an interrupted check in --out DIR (finished runs are kept, not rerun).
    #[arg(long)]
    pub resume: bool,
    /// Treat INCONCLUSIVE as passing: in the JUnit report and in the exit code (0, not 3).
    #[arg(long)]
    pub inconclusive_ok: bool,
    /// Run at most this many runs per scenario, at least 1 (a quick look; verdicts then rarely pass).
    #[arg(long)]
    pub max_runs: Option<u32>,
}

#[derive(Debug, clap::Args)]
pub struct MergeArgs {
    /// Result folders written by `check --shard K/N --out DIR`.
    pub dirs: Vec<PathBuf>,
    #[arg(long, default_value = "text")]
    pub format: Format,
    /// Treat INCONCLUSIVE as passing: in the JUnit report and in the exit code (0, not 3).
    #[arg(long)]
    pub inconclusive_ok: bool,
}

#[derive(Debug, clap::Args)]
pub struct ReplayArgs {
    /// A scenario file.
    pub file: PathBuf,
    /// Run index (as listed next to failing runs in `check`).
    #[arg(long)]
    pub run: u32,
    /// Output folder (default: `replay/`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the OCP instance of every control step of the run as JSON (the schema of
    /// `bench planner --export`, `book/src/ocp-export.md`; one episode named `SCENARIO/runN`).
    #[arg(long)]
    pub export: Option<PathBuf>,
    /// Which scenario of the file (a sweep member's full name); default: the only / first one.
    #[arg(long)]
    pub scenario: Option<String>,
    /// Times (seconds) at which the still picture shows robot, pedestrians and forecasts
    /// (default: start, 1/3, 2/3 and end of the episode).
    #[arg(long, value_delimiter = ',')]
    pub times: Vec<f64>,
    /// Forecast ellipses for at most this many pedestrians per snapshot, the nearest to the
    /// robot (0: none).
    #[arg(long, default_value_t = crate::report::svg::PictureSettings::default().ellipses)]
    pub ellipses: usize,
    /// Also write the still picture as PNG (rendered by resvg), e.g. for CI artefacts.
    #[arg(long)]
    pub png: bool,
}

#[derive(Debug, clap::Args)]
pub struct GoldenArgs {
    /// Scenario files or folders (default: `scenarios/`, top level only).
    pub paths: Vec<PathBuf>,
    /// Use the result of `check --out DIR` (its result.json) instead of running the check.
    #[arg(long)]
    pub results: Option<PathBuf>,
    /// Folder of the golden results.
    #[arg(long, default_value = "golden/results")]
    pub golden: PathBuf,
    #[arg(long)]
    pub jobs: Option<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DiffFormat {
    Text,
    Markdown,
    Json,
}

#[derive(Debug, Subcommand)]
pub enum GoldenCommand {
    /// List every change against the golden results; exit 1 when anything differs.
    Diff {
        #[command(flatten)]
        args: GoldenArgs,
        #[arg(long, default_value = "text")]
        format: DiffFormat,
        /// Also write an HTML page with the plots.
        #[arg(long)]
        html: Option<PathBuf>,
        /// Level at which a rate change counts as exceeding Monte Carlo noise.
        #[arg(long, default_value_t = DEFAULT_DIFF_ALPHA)]
        alpha: f64,
    },
    /// Write the new results as the golden ones (refuses a FAILing claim unless
    /// --allow-fail), and delete the golden files of removed scenarios.
    Accept {
        #[command(flatten)]
        args: GoldenArgs,
        /// Accept results with FAILing claims.
        #[arg(long)]
        allow_fail: bool,
    },
}

#[derive(Debug, clap::Args)]
pub struct BenchMcArgs {
    #[arg(long)]
    pub json: bool,
    /// Runs per thread setting for the throughput figure.
    #[arg(long, default_value_t = 24)]
    pub runs: u32,
    /// Closed-loop steps timed for the step median.
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// Ensemble model folder for the closed-loop step figure (default: the first of models/{zara1,eth,hotel,univ,zara2} present).
    #[arg(long)]
    pub model: Option<String>,
    /// How the 20 pedestrians move: scripted, social_force or orca (reactive, default parameters).
    #[arg(long, default_value = "scripted")]
    pub crowd: String,
}

fn verify_err(e: VerifyError) -> CliError {
    match e {
        VerifyError::Input(m) => CliError::bad_input(m),
        VerifyError::Store(s @ crate::verify::store::StoreError::Mismatch(_)) => {
            CliError::bad_input(s.to_string())
        }
        e => CliError::internal(e.to_string()),
    }
}

fn use_color(g: &GlobalArgs) -> bool {
    super::stderr_color(g)
}

/// Compile and prepare every scenario of `paths` (default `scenarios/`).
pub fn load(g: &GlobalArgs, paths: &[PathBuf]) -> Result<Vec<Prepared>, CliError> {
    let paths = if paths.is_empty() {
        vec![PathBuf::from("scenarios")]
    } else {
        paths.to_vec()
    };
    let files = crate::verify::scenario_files(&paths).map_err(verify_err)?;
    if files.is_empty() {
        return Err(CliError::bad_input(format!(
            "no scenario files (*.crowd) in {}",
            paths
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    let opts = crate::lang::CompileOptions {
        data_dir: g.data_dir.clone(),
    };
    let mut failed = false;
    let mut plans = Vec::new();
    for f in &files {
        match crate::lang::compile_file(f, &opts) {
            // The compiler resolves model and data-file paths (relative to the scenario file
            // or its parents) into paths relative to the working directory.
            Ok(c) => {
                for w in crate::lang::check::holm_warnings(&c.scenarios) {
                    eprintln!("warning: {}: {w}", f.display());
                }
                plans.extend(c.scenarios.into_iter().map(|s| (s, PathBuf::from("."))));
            }
            Err(d) => {
                eprint!("{}", d.render(use_color(g)));
                failed = true;
            }
        }
    }
    if failed {
        return Err(CliError::bad_input(
            "scenario files have errors (see above); `crowdspec explain CODE` explains a code",
        ));
    }
    let mut cache = DataCache::default();
    let mut out = Vec::with_capacity(plans.len());
    for (plan, base) in &plans {
        let p = crate::verify::prepare(plan, base, g.data_dir.as_ref(), &mut cache)
            .map_err(|e| CliError::bad_input(e.to_string()))?;
        out.push(p);
    }
    Ok(out)
}

fn pool<T: Send>(jobs: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T, CliError> {
    let mut b = rayon::ThreadPoolBuilder::new();
    if let Some(j) = jobs {
        if j == 0 {
            return Err(CliError::bad_input("--jobs must be at least 1"));
        }
        b = b.num_threads(j);
    }
    let p = b
        .build()
        .map_err(|e| CliError::internal(format!("thread pool: {e}")))?;
    Ok(p.install(f))
}

/// Exit code of a complete result.
pub fn exit_code(r: &CheckResult) -> i32 {
    exit_code_with(r, false)
}

/// Exit code of a complete result; with `inconclusive_ok` an inconclusive result exits 0.
pub fn exit_code_with(r: &CheckResult, inconclusive_ok: bool) -> i32 {
    match r.overall() {
        Verdict::Pass => EXIT_OK,
        Verdict::Inconclusive if inconclusive_ok => EXIT_OK,
        Verdict::Inconclusive => EXIT_INCONCLUSIVE,
        Verdict::Fail => EXIT_FAILED,
        Verdict::Error => EXIT_ERROR,
    }
}

fn print_result(r: &CheckResult, format: Format, inconclusive_ok: bool, color: bool) {
    match format {
        Format::Text => print!("{}", crate::report::text::check_text_color(r, true, color)),
        Format::Json => println!("{}", serde_json::to_string_pretty(r).unwrap_or_default()),
        Format::Markdown => print!("{}", crate::report::text::check_markdown(r)),
        Format::Junit => print!(
            "{}",
            junit(
                r,
                JunitOptions {
                    inconclusive_passes: inconclusive_ok
                }
            )
        ),
    }
}

pub fn run_check(g: &GlobalArgs, a: CheckArgs) -> CliResult {
    let shard = match &a.shard {
        Some(s) => Some(Shard::parse(s).map_err(CliError::bad_input)?),
        None => None,
    };
    if shard.is_some() && a.out.is_none() {
        return Err(CliError::bad_input(
            "--shard needs --out DIR: a shard's runs are merged later with `crowdspec merge`",
        ));
    }
    if a.resume && a.out.is_none() {
        return Err(CliError::bad_input("--resume needs --out DIR"));
    }
    if a.max_runs == Some(0) {
        return Err(CliError::bad_input(
            "--max-runs must be at least 1 (leave it out to run every planned run)",
        ));
    }
    let prepared = load(g, &a.paths)?;
    let opts = CheckOptions {
        shard,
        out: a.out.clone(),
        resume: a.resume,
        max_runs: a.max_runs,
        progress: super::progress::reporter(matches!(a.format, Format::Json | Format::Junit)),
    };
    let out = pool(a.jobs, || crate::verify::check(&prepared, &opts))?.map_err(verify_err)?;
    match out {
        CheckOutput::Complete(r) => {
            print_result(&r, a.format, a.inconclusive_ok, super::stdout_color(g));
            Ok(exit_code_with(&r, a.inconclusive_ok))
        }
        CheckOutput::Shard {
            shard,
            runs,
            errors,
        } => {
            let dir = a.out.as_deref().unwrap_or(Path::new("."));
            let line = format!(
                "shard {shard}: {runs} runs ({errors} errored) written to {}; combine the shards with `crowdspec merge DIR...`",
                dir.display()
            );
            // stdout carries only the asked-for format: a shard has no verdicts yet, so
            // JSON gets a summary object and JUnit / Markdown get nothing (the note goes
            // to stderr); `merge` writes their reports
            match a.format {
                Format::Text => println!("{line}"),
                Format::Json => {
                    let summary = serde_json::json!({
                        "shard": shard.to_string(),
                        "runs": runs,
                        "errored_runs": errors,
                        "out": dir.display().to_string(),
                    });
                    println!(
                        "{}",
                        serde_json::to_string_pretty(&summary).unwrap_or_default()
                    );
                }
                Format::Junit | Format::Markdown => eprintln!("{line}"),
            }
            Ok(EXIT_OK)
        }
    }
}

pub fn run_merge(g: &GlobalArgs, a: MergeArgs) -> CliResult {
    if a.dirs.is_empty() {
        return Err(CliError::bad_input("merge: give the shard result folders"));
    }
    let r = crate::verify::merge(&a.dirs).map_err(verify_err)?;
    print_result(&r, a.format, a.inconclusive_ok, super::stdout_color(g));
    Ok(exit_code_with(&r, a.inconclusive_ok))
}

/// The check result of `golden diff` / `accept`: read from `--results`, or computed (with
/// progress on a terminal unless `machine_format`).
fn results_of(
    g: &GlobalArgs,
    a: &GoldenArgs,
    machine_format: bool,
) -> Result<CheckResult, CliError> {
    match &a.results {
        Some(dir) => {
            let path = dir.join("result.json");
            let text = std::fs::read_to_string(&path).map_err(|e| {
                CliError::bad_input(format!(
                    "{}: {e} (a finished `check --out DIR`, or `merge`d shards, write it)",
                    path.display()
                ))
            })?;
            serde_json::from_str(&text)
                .map_err(|e| CliError::bad_input(format!("{}: {e}", path.display())))
        }
        None => {
            let prepared = load(g, &a.paths)?;
            let opts = CheckOptions {
                progress: super::progress::reporter(machine_format),
                ..CheckOptions::default()
            };
            let out =
                pool(a.jobs, || crate::verify::check(&prepared, &opts))?.map_err(verify_err)?;
            match out {
                CheckOutput::Complete(r) => Ok(r),
                CheckOutput::Shard { .. } => Err(CliError::internal("unexpected shard output")),
            }
        }
    }
}

fn golden_err(e: golden::GoldenError) -> CliError {
    match e {
        golden::GoldenError::Refused(_) => CliError {
            code: EXIT_FAILED,
            message: e.to_string(),
        },
        golden::GoldenError::MissingFolder(_) => CliError::bad_input(e.to_string()),
        e => CliError::internal(e.to_string()),
    }
}

pub fn run_golden(g: &GlobalArgs, c: GoldenCommand) -> CliResult {
    match c {
        GoldenCommand::Accept { args, allow_fail } => {
            let r = results_of(g, &args, false)?;
            let done = golden::accept(&args.golden, &r, allow_fail).map_err(golden_err)?;
            for path in &done.written {
                println!("wrote {}", path.display());
            }
            for gone in &done.removed {
                println!(
                    "removed {} (scenario `{}` is gone)",
                    gone.file.display(),
                    gone.scenario
                );
            }
            Ok(EXIT_OK)
        }
        GoldenCommand::Diff {
            args,
            format,
            html,
            alpha,
        } => {
            if !(alpha > 0.0 && alpha < 1.0) {
                return Err(CliError::bad_input(format!(
                    "--alpha {alpha}: must lie strictly between 0 and 1"
                )));
            }
            let r = results_of(g, &args, format == DiffFormat::Json)?;
            let d =
                golden::diff(&args.golden, &golden::golden_of(&r), alpha).map_err(|e| match e {
                    golden::DiffError::Golden(e) => golden_err(e),
                    e => CliError::internal(e.to_string()),
                })?;
            match format {
                DiffFormat::Text => print!(
                    "{}",
                    crate::report::diff::diff_text_color(&d, super::stdout_color(g))
                ),
                DiffFormat::Markdown => print!("{}", crate::report::diff::diff_markdown(&d)),
                DiffFormat::Json => {
                    println!("{}", serde_json::to_string_pretty(&d).unwrap_or_default())
                }
            }
            if let Some(path) = html {
                std::fs::write(&path, crate::report::diff::diff_html(&d))
                    .map_err(|e| CliError::internal(format!("{}: {e}", path.display())))?;
                eprintln!("wrote {}", path.display());
            }
            Ok(if d.is_empty() { EXIT_OK } else { EXIT_FAILED })
        }
    }
}

pub fn run_replay(g: &GlobalArgs, a: ReplayArgs) -> CliResult {
    let prepared = load(g, std::slice::from_ref(&a.file))?;
    let p = replay_scenario(&a, &prepared)?;
    let planned = crate::verify::planned_runs(&p.plan, None);
    if a.run >= planned {
        return Err(CliError::bad_input(format!(
            "--run {}: scenario `{}` plans {planned} runs, numbered 0 to {}",
            a.run,
            p.plan.name,
            planned.saturating_sub(1)
        )));
    }
    let mut trace = crate::sim::Trace {
        instances: a.export.is_some().then(Vec::new),
        ..crate::sim::Trace::default()
    };
    let m = crate::sim::run_episode(&p.plan, &p.replay, &p.stack, a.run, Some(&mut trace))
        .map_err(|e| CliError {
            code: EXIT_ERROR,
            message: format!("run {}: {e}", a.run),
        })?;
    if let Some(path) = &a.export {
        let source = format!(
            "crowdspec {} replay {} run {}",
            env!("CARGO_PKG_VERSION"),
            a.file.display(),
            a.run
        );
        let episode = crate::plan::export::ExportEpisode {
            name: format!("{}/run{}", p.plan.name, a.run),
            instances: trace.instances.take().unwrap_or_default(),
        };
        super::plan::write_export(path, source, vec![episode])?;
        println!("wrote {}", path.display());
    }
    let steps = picture_steps(&a.times, trace.robot.len(), p.plan.world.dt_s);
    let dir = a.out.clone().unwrap_or_else(|| PathBuf::from("replay"));
    std::fs::create_dir_all(&dir)
        .map_err(|e| CliError::internal(format!("{}: {e}", dir.display())))?;
    let stem = crate::verify::store::file_stem(&p.plan.name);
    let title = format!(
        "{} run {} (seed {}): {:?}, min distance {} m",
        p.plan.name,
        a.run,
        crate::sim::seed::run_seed_hex(p.plan.runs.master_seed, p.plan.seed_name(), a.run),
        m.end,
        crate::report::fmt_opt(m.min_distance_m, 2)
    );
    let still = dir.join(format!("{stem}-run{}.svg", a.run));
    let anim = dir.join(format!("{stem}-run{}-anim.svg", a.run));
    let write = |path: &Path, bytes: &[u8]| {
        std::fs::write(path, bytes)
            .map_err(|e| CliError::internal(format!("{}: {e}", path.display())))
    };
    let settings = crate::report::svg::PictureSettings {
        steps,
        ellipses: a.ellipses,
    };
    let still_svg = crate::report::svg::replay_svg(&p.plan.world, &trace, &title, &settings);
    if a.png {
        let png = dir.join(format!("{stem}-run{}.png", a.run));
        let bytes = crate::report::png::svg_to_png(&still_svg).map_err(CliError::internal)?;
        write(&png, &bytes)?;
        println!("wrote {}", png.display());
    }
    write(&still, still_svg.as_bytes())?;
    let anim_svg = crate::report::svg::replay_animation_svg(&p.plan.world, &trace, &title);
    write(&anim, anim_svg.as_bytes())?;
    println!("{}", serde_json::to_string_pretty(&m).unwrap_or_default());
    println!("wrote {} and {}", still.display(), anim.display());
    Ok(EXIT_OK)
}

/// The scenario `replay` shows: the one named by `--scenario`, else the file's first.
fn replay_scenario<'a>(a: &ReplayArgs, prepared: &'a [Prepared]) -> Result<&'a Prepared, CliError> {
    match &a.scenario {
        Some(name) => prepared
            .iter()
            .find(|p| &p.plan.name == name)
            .ok_or_else(|| {
                CliError::bad_input(format!(
                    "{}: no scenario `{name}`; it has: {}",
                    a.file.display(),
                    prepared
                        .iter()
                        .map(|p| p.plan.name.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ))
            }),
        None => prepared
            .first()
            .ok_or_else(|| CliError::bad_input("no scenario in the file")),
    }
}

/// The control steps the still picture shows: at `times` (seconds, clamped to the episode,
/// with a note for each outside it), else the start, thirds and end of `frames` steps.
fn picture_steps(times: &[f64], frames: usize, dt_s: f64) -> Vec<usize> {
    let last = frames.saturating_sub(1);
    if times.is_empty() {
        let mut v = vec![0, last / 3, 2 * last / 3, last];
        v.dedup();
        return v;
    }
    let end_s = last as f64 * dt_s;
    for t in times.iter().filter(|t| !(0.0..=end_s).contains(*t)) {
        eprintln!(
            "note: --times {t} s is outside the episode (0 to {end_s:.1} s); showing the {}",
            if *t > end_s { "end" } else { "start" }
        );
    }
    times
        .iter()
        .map(|t| ((t / dt_s).round().max(0.0) as usize).min(last))
        .collect()
}

pub fn run_bench_mc(g: &GlobalArgs, a: BenchMcArgs) -> CliResult {
    let settings = crate::verify::bench::BenchMcSettings {
        runs: a.runs,
        steps: a.steps,
        model: a.model.clone(),
        data_dir: g.data_dir.clone(),
        behavior: crate::verify::bench::default_behavior(&a.crowd).ok_or_else(|| {
            CliError::bad_input(format!(
                "--crowd {}: expected scripted, social_force or orca",
                a.crowd
            ))
        })?,
    };
    settings.validate().map_err(CliError::bad_input)?;
    let report = crate::verify::bench::bench_mc(&settings).map_err(CliError::internal)?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&report).unwrap_or_default()
        );
    } else {
        print!("{}", report.text());
    }
    Ok(EXIT_OK)
}
