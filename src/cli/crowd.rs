//! `crowdspec bench crowd` and `crowdspec calibrate crowd`.
use std::path::{Path, PathBuf};

use super::plan::machine_description;
use super::{CliError, CliResult, EXIT_OK, GlobalArgs};
use crate::data::{load_ethucy_raw, load_hermes, resolve_data_dir};
use crate::sim::crowd::bench::{contact_study, model_name, time_steps};
use crate::sim::crowd::calibrate::{
    CalibrationSettings, Dataset, Fit, ModelKind, calibrate, hermes_walls,
};
use crate::sim::crowd::params::{ParamsFile, save_params};
use crate::sim::crowd::tracking::{ReplaySettings, replay_displacement};
use crate::sim::crowd::{Behavior, OrcaParams, SocialForceParams};
use crate::sim::geometry::Segment;

#[derive(Debug, clap::Args)]
pub struct BenchCrowdArgs {
    /// Reactive pedestrians in the timed corridor.
    #[arg(long, default_value_t = 50)]
    pub pedestrians: usize,
    /// Timed steps per model (the median and 95th percentile are reported).
    #[arg(long, default_value_t = 500)]
    pub steps: usize,
    /// Draws of the contact study (pedestrian toward a robot standing still).
    #[arg(long, default_value_t = 1000)]
    pub draws: usize,
    /// Also replay every development HERMES and ETH/UCY file reactively with no robot and
    /// report the displacement from the recording (needs --data-dir / CROWDSPEC_DATA).
    #[arg(long)]
    pub replays: bool,
}

#[derive(Debug, clap::Subcommand)]
pub enum CalibrateCommand {
    /// Fit a crowd model's main parameters to recorded HERMES crowds.
    Crowd(CalibrateCrowdArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum ModelArg {
    #[value(name = "social_force")]
    SocialForce,
    Orca,
}

#[derive(Debug, clap::Args)]
pub struct CalibrateCrowdArgs {
    /// The model to fit.
    #[arg(long, value_enum)]
    pub model: ModelArg,
    /// Recorded scenes, as `hermes:FILE` (a development HERMES file, without `.txt`).
    #[arg(long, num_args = 1.., required = true)]
    pub data: Vec<String>,
    /// Where to write the fitted parameters (a file `params "FILE"` can name).
    #[arg(long)]
    pub out: PathBuf,
    /// Objective evaluations of the Nelder-Mead search at most.
    #[arg(long, default_value_t = CalibrationSettings::default().max_evaluations)]
    pub max_evaluations: usize,
}

const DT_S: f64 = 0.4;

pub fn run_bench_crowd(g: &GlobalArgs, a: BenchCrowdArgs) -> CliResult {
    if a.pedestrians == 0 || a.steps == 0 {
        return Err(CliError::bad_input(
            "--pedestrians and --steps must be at least 1",
        ));
    }
    let models = [
        Behavior::SocialForce(SocialForceParams::default()),
        Behavior::Orca(OrcaParams::default()),
    ];
    println!("machine: {}\n", machine_description());
    println!("one step (dt {DT_S} s), corridor 20 m x 3 m with 2 walls, one thread");
    println!(
        "{:<13} {:>5} {:>5} {:>6} {:>10} {:>10}",
        "model", "peds", "walls", "steps", "median_us", "p95_us"
    );
    for b in models {
        let r = time_steps(b, a.pedestrians, a.steps, DT_S);
        println!(
            "{:<13} {:>5} {:>5} {:>6} {:>10.1} {:>10.1}",
            r.model, r.pedestrians, r.walls, r.steps, r.median_us, r.p95_us
        );
    }
    println!("\ncontact study: a pedestrian walking toward a robot standing still (seed 1)");
    println!(
        "{:<13} {:>5} {:>6} {:>10} {:>10} {:>8}",
        "model", "guard", "draws", "in_contact", "min_gap_m", "arrived"
    );
    for b in models {
        for guard in [false, true] {
            let r = contact_study(b, guard, 1, a.draws, DT_S);
            println!(
                "{:<13} {:>5} {:>6} {:>10} {:>10.3} {:>8}",
                r.model,
                if r.guard { "on" } else { "off" },
                r.draws,
                r.in_contact,
                r.min_gap_m,
                r.arrived
            );
        }
    }
    if a.replays {
        replays(g, &models)?;
    }
    Ok(EXIT_OK)
}

/// Every development file: the HERMES corridor files and the eight full ETH/UCY files.
fn development_files(dir: &Path) -> Result<Vec<String>, CliError> {
    let mut hermes: Vec<String> = std::fs::read_dir(dir.join("hermes"))
        .map_err(|e| CliError::bad_input(format!("{}: {e}", dir.join("hermes").display())))?
        .filter_map(|e| e.ok())
        .filter_map(|e| e.file_name().to_str().map(str::to_string))
        .filter_map(|n| n.strip_suffix(".txt").map(str::to_string))
        .filter(|n| hermes_walls(n).is_some())
        .map(|n| format!("hermes:{n}"))
        .collect();
    hermes.sort();
    let ethucy = [
        "biwi_eth",
        "biwi_hotel",
        "crowds_zara01",
        "crowds_zara02",
        "crowds_zara03",
        "students001",
        "students003",
        "uni_examples",
    ];
    hermes.extend(ethucy.iter().map(|n| format!("ethucy:{n}")));
    Ok(hermes)
}

fn load(dir: &Path, spec: &str) -> Result<Dataset, CliError> {
    let bad = |e: crate::data::DataError| CliError::bad_input(e.to_string());
    match spec.split_once(':') {
        Some(("hermes", f)) => {
            let walls = hermes_walls(f).ok_or_else(|| {
                CliError::bad_input(format!(
                    "{spec}: no corridor width in the name (expected like bo-360-050-050)"
                ))
            })?;
            Ok(Dataset {
                name: spec.to_string(),
                scene: load_hermes(dir, f).map_err(bad)?,
                walls,
            })
        }
        Some(("ethucy", f)) => Ok(Dataset {
            name: spec.to_string(),
            scene: load_ethucy_raw(dir, f).map_err(bad)?,
            walls: Vec::new(),
        }),
        _ => Err(CliError::bad_input(format!(
            "`{spec}`: expected hermes:FILE or ethucy:FILE"
        ))),
    }
}

fn replays(g: &GlobalArgs, models: &[Behavior]) -> Result<(), CliError> {
    let dir =
        resolve_data_dir(g.data_dir.as_deref()).map_err(|e| CliError::bad_input(e.to_string()))?;
    println!("\nreactive replay, no robot: displacement from the recording (m)");
    println!(
        "{:<26} {:<13} {:<6} {:<8} {:>5} {:>7} {:>7} {:>7}",
        "file", "model", "others", "walls", "peds", "points", "mean_m", "max_m"
    );
    for spec in development_files(&dir)? {
        let d = load(&dir, &spec)?;
        let wall_sets: Vec<(&str, &[Segment])> = if d.walls.is_empty() {
            vec![("none", &[])]
        } else {
            vec![("none", &[]), ("corridor", &d.walls)]
        };
        for b in models {
            for others in [false, true] {
                for (wall_name, walls) in &wall_sets {
                    let s = ReplaySettings {
                        avoids_pedestrians: others,
                        ..ReplaySettings::default()
                    };
                    let r = replay_displacement(&d.scene, *b, walls, &s).finish();
                    println!(
                        "{:<26} {:<13} {:<6} {:<8} {:>5} {:>7} {:>7.3} {:>7.3}",
                        spec,
                        model_name(b),
                        if others { "avoid" } else { "ignore" },
                        wall_name,
                        r.pedestrians,
                        r.points,
                        r.mean_m,
                        r.max_m
                    );
                }
            }
        }
    }
    Ok(())
}

pub fn run_calibrate(g: &GlobalArgs, c: CalibrateCommand) -> CliResult {
    let CalibrateCommand::Crowd(a) = c;
    if a.max_evaluations == 0 {
        return Err(CliError::bad_input("--max-evaluations must be at least 1"));
    }
    let dir =
        resolve_data_dir(g.data_dir.as_deref()).map_err(|e| CliError::bad_input(e.to_string()))?;
    let mut data = Vec::new();
    for spec in &a.data {
        if !spec.starts_with("hermes:") {
            return Err(CliError::bad_input(format!(
                "`{spec}`: calibration uses development HERMES files only (hermes:FILE)"
            )));
        }
        data.push(load(&dir, spec)?);
    }
    let kind = match a.model {
        ModelArg::SocialForce => ModelKind::SocialForce,
        ModelArg::Orca => ModelKind::Orca,
    };
    let settings = CalibrationSettings {
        max_evaluations: a.max_evaluations,
        ..CalibrationSettings::default()
    };
    let fit = calibrate(&data, kind, &settings);
    print!("{}", render_fit(&fit));
    let comment = vec![
        format!("fitted by crowdspec calibrate crowd --model {}", fit.model),
        format!("data: {}", a.data.join(" ")),
        format!(
            "average displacement error: fitted {:.3} m, default {:.3} m, constant velocity {:.3} m ({} pedestrians, {} evaluations)",
            fit.fitted_error.mean_m,
            fit.default_error.mean_m,
            fit.constant_velocity_error.mean_m,
            fit.fitted_error.pedestrians,
            fit.evaluations
        ),
    ];
    save_params(&a.out, &fit.fitted, &comment).map_err(|e| CliError::internal(e.to_string()))?;
    println!("wrote {}", a.out.display());
    Ok(EXIT_OK)
}

fn params_line(p: &ParamsFile) -> String {
    match p {
        ParamsFile::SocialForce(p) => format!(
            "tau_s {:.3}  a_m_s2 {:.3}  b_m {:.3}  lambda {:.3}  wall_a_m_s2 {:.1}  wall_b_m {:.2}",
            p.tau_s, p.a_m_s2, p.b_m, p.lambda, p.wall_a_m_s2, p.wall_b_m
        ),
        ParamsFile::Orca(p) => format!(
            "time_horizon_s {:.3}  wall_time_horizon_s {:.3}  neighbour_distance_m {:.1}",
            p.time_horizon_s, p.wall_time_horizon_s, p.neighbour_distance_m
        ),
    }
}

/// The fit as a small table.
pub fn render_fit(f: &Fit) -> String {
    let row = |name: &str, d: &crate::sim::crowd::tracking::Displacement| {
        format!(
            "{:<18} {:>6} {:>7} {:>8.3} {:>8.3}\n",
            name, d.pedestrians, d.points, d.mean_m, d.max_m
        )
    };
    format!(
        "model {} ({} evaluations, Nelder-Mead)\ndefault: {}\nfitted:  {}\n\n{:<18} {:>6} {:>7} {:>8} {:>8}\n{}{}{}{}",
        f.model,
        f.evaluations,
        params_line(&f.default),
        params_line(&f.fitted),
        "",
        "peds",
        "points",
        "ade_m",
        "max_m",
        row("constant velocity", &f.constant_velocity_error),
        row("no forces, guard", &f.straight_error),
        row("default", &f.default_error),
        row("fitted", &f.fitted_error),
    )
}
