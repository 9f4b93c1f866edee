//! `crowdspec data ...`, `crowdspec predict ...`, `crowdspec bench predictor`.
use std::path::{Path, PathBuf};

use clap::Subcommand;

use super::{CliError, CliResult, EXIT_OK, GlobalArgs};
use crate::data::{self, ETHUCY_SCENES, ETHUCY_SPLITS, Split, WindowSettings};
use crate::predict::baseline::{BaselinesFile, ConstantVelocity, Kalman, KalmanParams, Oracle};
use crate::predict::ensemble::{Ensemble, TrainConfig, calibrate};
use crate::predict::eval::{self, EvalReport, Sample};
use crate::predict::metrics::EvalMetrics;
use crate::predict::{PredictError, Predictor};
use crate::scenario::DatasetSource;

#[derive(Debug, Subcommand)]
pub enum DataCommand {
    /// Download the ETH/UCY files and verify their SHA-256.
    Fetch {
        /// Base URL of the archive (default: the public Social-STGCNN copy).
        #[arg(long)]
        url: Option<String>,
        /// Folder to create `ethucy/` in (default: the data directory flag / variable, else
        /// `./data`).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Count the Social-GAN windows and samples of the test scenes of each split.
    Windows {
        #[arg(long, default_value = "all")]
        split: String,
        /// Which part: train, val or test.
        #[arg(long, default_value = "test")]
        part: String,
    },
}

/// `--early-stop` (`TrainConfig::early_stop`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum StopOn {
    Nll,
    Ade,
}

impl From<StopOn> for crate::predict::ensemble::EarlyStop {
    fn from(s: StopOn) -> Self {
        match s {
            StopOn::Nll => Self::Nll,
            StopOn::Ade => Self::Ade,
        }
    }
}

#[derive(Debug, Subcommand)]
pub enum PredictCommand {
    /// Train a deep ensemble on one leave-one-scene-out split.
    Train {
        #[arg(long)]
        split: String,
        #[arg(long)]
        out: PathBuf,
        /// Ensemble size.
        #[arg(long, default_value_t = 3)]
        members: usize,
        #[arg(long, default_value_t = 100)]
        max_epochs: usize,
        #[arg(long, default_value_t = 5)]
        patience: usize,
        /// Wall-clock cap per member, minutes (0: none).
        #[arg(long, default_value_t = 0.0)]
        max_minutes: f64,
        #[arg(long, default_value_t = 64)]
        batch: usize,
        #[arg(long, default_value_t = 8e-3)]
        lr: f64,
        /// Learning-rate factor applied after each epoch.
        #[arg(long, default_value_t = 0.95)]
        lr_decay: f64,
        /// Floor of the Cholesky diagonal, in units of the position scale.
        #[arg(long, default_value_t = 0.01)]
        min_diag: f64,
        /// beta of the beta-NLL loss (0: plain Gaussian NLL, as the study).
        #[arg(long, default_value_t = 0.0)]
        beta_nll: f64,
        /// Add copies of the training windows mirrored about the walking direction.
        #[arg(long)]
        mirror: bool,
        /// Let the network predict the whole displacement (the study's output) instead of a
        /// correction to the constant-velocity prior.
        #[arg(long)]
        no_cv_prior: bool,
        /// Give the network the K nearest other pedestrians at the last observed step (0: the
        /// study's network, each pedestrian alone).
        #[arg(long, default_value_t = 0)]
        neighbours: usize,
        /// What early stopping watches and which epoch is kept: the validation NLL or ADE.
        #[arg(long, value_enum, default_value_t = StopOn::Nll)]
        early_stop: StopOn,
        /// Early stopping and calibration both on the whole val part (as models before this
        /// option), instead of the first and second half of each val file's windows.
        #[arg(long)]
        whole_val: bool,
        /// Validate and keep the exponential moving average of the weights with this decay per
        /// optimiser step (0: the weights themselves).
        #[arg(long, default_value_t = 0.0)]
        weight_average: f64,
        /// Train without this scene's files (a transfer fold of `predict shrink`): eth, hotel,
        /// univ, zara1, zara2 or zara3. The model is not calibrated.
        #[arg(long, value_parser = clap::builder::PossibleValuesParser::new(ETHUCY_SCENES))]
        leave_out: Option<String>,
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Choose how far a trained ensemble's mean shrinks toward the constant-velocity prior,
    /// on transfer folds (models trained with `--leave-out SCENE`, evaluated on that scene's
    /// training and validation windows; no test data), record it in its model.json and
    /// recalibrate. Prints the criterion over the grid and the folds.
    Shrink {
        #[arg(long)]
        model: PathBuf,
        /// Folder holding one fold model per left-out scene, `<scene>/model.json`.
        #[arg(long)]
        folds: PathBuf,
        /// Set this alpha instead of choosing it (1: remove the shrinkage).
        #[arg(long)]
        alpha: Option<f64>,
        /// Set the covariance blend's beta instead of choosing it (0: the members' own
        /// covariances).
        #[arg(long)]
        beta: Option<f64>,
    },
    /// Merge ensembles trained apart (same configuration but the seed, same training files)
    /// into one model; it has no calibration or shrinkage until `predict calibrate` or
    /// `predict shrink` is run on it.
    Merge {
        #[arg(long)]
        out: PathBuf,
        /// The model directories, in member order.
        #[arg(required = true, num_args = 2..)]
        models: Vec<PathBuf>,
    },
    /// Fit (or refit) the split-conformal calibration of a trained ensemble on the split's
    /// val part and record raw and calibrated test metrics in its model.json.
    Calibrate {
        #[arg(long)]
        model: PathBuf,
        /// Nominal coverage level.
        #[arg(long, default_value_t = 0.95)]
        level: f64,
    },
    /// Evaluate a predictor on the test scenes.
    Eval(EvalArgs),
    /// Fit the constant-velocity and Kalman parameters on each split's training part (and
    /// `all` on `ethucy/raw/train`) and write them as JSON (shipped as `models/baselines.json`).
    FitBaselines {
        #[arg(long, default_value = "models/baselines.json")]
        out: PathBuf,
    },
}

/// `crowdspec predict eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    #[arg(long, default_value = "cv")]
    pub predictor: String,
    #[arg(long, default_value = "all")]
    pub split: String,
    /// Ensemble model directory (one split), or the folder holding `<split>/` model
    /// directories (`--split all`). Default `models/<split>`.
    #[arg(long)]
    pub model: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    /// Apply the ensemble's conformal calibration.
    #[arg(long)]
    pub calibrated: bool,
    /// Evaluate on recorded files instead of the ETH/UCY test scenes (out-of-distribution
    /// accuracy), comma separated: `hermes:F` is the data directory's `hermes/F.txt`
    /// (resampled to 0.4 s, as a replay does), `file:P` a generic `frame id x y` file on
    /// a grid of `--dt` seconds in units of `--unit` metres. Every 20-step window with at
    /// least two pedestrians counts, as for ETH/UCY. The predictor is the one of `--split`
    /// (`all`: the baselines fitted on every training scene; an ensemble needs one split
    /// or `--model`).
    #[arg(long, value_delimiter = ',', value_name = "SOURCE")]
    pub data: Vec<String>,
    /// Seconds per grid step of `file:` sources (must be the forecasters' 0.4 s).
    #[arg(long)]
    pub dt: Option<f64>,
    /// Metres per coordinate unit of `file:` sources.
    #[arg(long, default_value_t = 1.0)]
    pub unit: f64,
    /// Which part of each ETH/UCY split (`test`, `val` or `train`).
    #[arg(long, default_value = "test")]
    pub part: String,
    /// The Kalman filter's noise instead of the fitted one: the white-noise acceleration
    /// spectral density (m^2/s^3) and the measurement variance (m^2), e.g. `0.028,1e-3`.
    #[arg(long, value_delimiter = ',', value_name = "Q,R")]
    pub kalman_noise: Option<Vec<f64>>,
}

#[derive(Debug, clap::Args)]
pub struct BenchPredictorArgs {
    #[arg(long)]
    pub json: bool,
    /// Ensemble model directory (default `models/zara1`; random weights of the default
    /// size when it does not exist, which times the same arithmetic).
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Pedestrians per forecast.
    #[arg(long, default_value_t = 20)]
    pub peds: usize,
    /// Timed repetitions.
    #[arg(long, default_value_t = 2000)]
    pub iters: usize,
}

fn data_err(e: data::DataError) -> CliError {
    match e {
        data::DataError::Io { .. } => CliError::internal(e.to_string()),
        _ => CliError::bad_input(e.to_string()),
    }
}

fn pred_err(e: PredictError) -> CliError {
    CliError::bad_input(e.to_string())
}

fn splits_of(split: &str) -> Result<Vec<&'static str>, CliError> {
    if split == "all" {
        return Ok(ETHUCY_SPLITS.to_vec());
    }
    ETHUCY_SPLITS
        .iter()
        .find(|s| **s == split)
        .map(|s| vec![*s])
        .ok_or_else(|| {
            CliError::bad_input(format!(
                "unknown split `{split}` (expected eth, hotel, univ, zara1, zara2 or all)"
            ))
        })
}

fn part_of(part: &str) -> Result<Split, CliError> {
    match part {
        "train" => Ok(Split::Train),
        "val" => Ok(Split::Val),
        "test" => Ok(Split::Test),
        _ => Err(CliError::bad_input(format!(
            "unknown part `{part}` (expected train, val or test)"
        ))),
    }
}

pub fn run_data(g: &GlobalArgs, c: DataCommand) -> CliResult {
    match c {
        DataCommand::Fetch { url, out } => {
            let out = out
                .or_else(|| g.data_dir.clone())
                .unwrap_or_else(|| PathBuf::from("data"));
            let r = data::fetch::fetch(url.as_deref(), &out).map_err(|e| match e {
                data::DataError::Fetch(_) => CliError::internal(e.to_string()),
                other => data_err(other),
            })?;
            println!(
                "wrote {} verified files to {}; use --data-dir {} or CROWDSPEC_DATA",
                r.files,
                r.out_dir.join("ethucy").display(),
                r.out_dir.display()
            );
            Ok(EXIT_OK)
        }
        DataCommand::Windows { split, part } => {
            let dir = data::resolve_data_dir(g.data_dir.as_deref()).map_err(data_err)?;
            let part = part_of(&part)?;
            println!("{:<8} {:>8} {:>8}", "split", "windows", "samples");
            for s in splits_of(&split)? {
                let w = data::load_split_windows(&dir, s, part, &WindowSettings::default())
                    .map_err(data_err)?;
                let n: usize = w.iter().map(|w| w.num_peds()).sum();
                println!("{:<8} {:>8} {:>8}", s, w.len(), n);
            }
            Ok(EXIT_OK)
        }
    }
}

/// Build the predictor evaluated on `split`.
fn eval_predictor(
    name: &str,
    split: &str,
    model: Option<&Path>,
    many: bool,
    calibrated: bool,
    kalman_noise: Option<KalmanParams>,
) -> Result<Box<dyn Predictor>, CliError> {
    if model.is_some() && name != "ensemble" {
        eprintln!("note: --model is only read by --predictor ensemble; `{name}` ignores it");
    }
    match name {
        "cv" | "kalman" => {
            let b = BaselinesFile::shipped().map_err(pred_err)?;
            let p = b.get(split).map_err(pred_err)?;
            Ok(if name == "cv" {
                Box::new(ConstantVelocity::new(p).map_err(pred_err)?)
            } else if let Some(k) = kalman_noise {
                Box::new(Kalman::with_params(k))
            } else {
                Box::new(Kalman::new(p).map_err(pred_err)?)
            })
        }
        "oracle" => Ok(Box::new(Oracle)),
        "ensemble" => {
            let dir = match model {
                Some(m) if many => m.join(split),
                Some(m) => m.to_path_buf(),
                None => PathBuf::from("models").join(split),
            };
            let ens = Ensemble::load(&dir, calibrated).map_err(pred_err)?;
            ens.ensure_held_out(split).map_err(pred_err)?;
            if let Some(s) = &ens.meta.shrink {
                eprintln!(
                    "note: {} shrinks its mean toward constant velocity, alpha {} ({})",
                    dir.display(),
                    s.alpha,
                    s.criterion
                );
                if let Some(b) = &s.cov {
                    eprintln!(
                        "note: {} blends each member's covariance toward the constant-velocity \
                         Gaussian, beta {} ({})",
                        dir.display(),
                        b.beta,
                        b.criterion
                    );
                }
            }
            Ok(Box::new(ens))
        }
        _ => Err(CliError::bad_input(format!(
            "unknown predictor `{name}` (expected cv, kalman, ensemble or oracle)"
        ))),
    }
}

/// The recorded scenes named by `predict eval --data` (`hermes:F`, `file:P`), by name.
fn eval_scenes(
    g: &GlobalArgs,
    sources: &[String],
    dt: Option<f64>,
    unit: f64,
) -> Result<Vec<(String, data::Scene)>, CliError> {
    let mut scenes = Vec::new();
    for src in sources {
        let (source, dir) = match src.split_once(':') {
            Some(("hermes", f)) if !f.is_empty() => {
                let dir = data::resolve_data_dir(g.data_dir.as_deref()).map_err(data_err)?;
                (DatasetSource::Hermes { file: f.into() }, Some(dir))
            }
            Some(("file", p)) if !p.is_empty() => {
                let dt = dt.ok_or_else(|| {
                    CliError::bad_input(format!("`--data {src}` needs `--dt` (seconds per row)"))
                })?;
                if (dt - data::ETHUCY_DT_S).abs() > 1e-9 {
                    return Err(CliError::bad_input(format!(
                        "`--dt {dt}`: the forecasters work on a {} s grid; resample the file to \
                         it first (HERMES files are resampled by `hermes:`)",
                        data::ETHUCY_DT_S
                    )));
                }
                let generic = DatasetSource::Generic {
                    path: p.into(),
                    dt_s: dt,
                    unit_m: unit,
                };
                (generic, None)
            }
            _ => {
                return Err(CliError::bad_input(format!(
                    "`--data {src}`: expected `hermes:FILE` or `file:PATH`"
                )));
            }
        };
        let scene = data::load_source(&source, dir.as_deref()).map_err(data_err)?;
        scenes.push((src.clone(), scene));
    }
    Ok(scenes)
}

/// The predictor of `predict eval --data`: the baselines of `split` (`all`: fitted on every
/// training scene), or an ensemble of one split (`models/<split>` unless `--model`).
fn eval_source_predictor(
    name: &str,
    split: &str,
    model: Option<&Path>,
    calibrated: bool,
    kalman_noise: Option<KalmanParams>,
) -> Result<Box<dyn Predictor>, CliError> {
    if name == "ensemble" && split == "all" && model.is_none() {
        return Err(CliError::bad_input(
            "`--predictor ensemble --data ...` needs one `--split` (e.g. zara1) or `--model DIR`",
        ));
    }
    if split != "all" {
        splits_of(split)?;
    }
    eval_predictor(name, split, model, false, calibrated, kalman_noise)
}

/// `--kalman-noise Q,R` as Kalman parameters (only with `--predictor kalman`).
fn kalman_override(
    predictor: &str,
    noise: Option<&[f64]>,
) -> Result<Option<KalmanParams>, CliError> {
    let Some(v) = noise else {
        return Ok(None);
    };
    if predictor != "kalman" {
        return Err(CliError::bad_input(
            "`--kalman-noise` is read only by `--predictor kalman`",
        ));
    }
    match v {
        [q, r] if *q > 0.0 && *r > 0.0 && q.is_finite() && r.is_finite() => {
            Ok(Some(KalmanParams {
                accel_psd: *q,
                meas_var_m2: *r,
            }))
        }
        _ => Err(CliError::bad_input(format!(
            "`--kalman-noise {v:?}`: expected two positive numbers Q,R"
        ))),
    }
}

#[cfg(feature = "train")]
fn train_cli(
    dir: &Path,
    split: &str,
    out: &Path,
    cfg: &TrainConfig,
    command: &str,
) -> Result<(), CliError> {
    crate::predict::ensemble::train::train_ensemble(dir, split, out, cfg, command)
        .map_err(|e| CliError::internal(e.to_string()))?;
    Ok(())
}

#[cfg(not(feature = "train"))]
fn train_cli(
    _dir: &Path,
    _split: &str,
    _out: &Path,
    _cfg: &TrainConfig,
    _command: &str,
) -> Result<(), CliError> {
    Err(CliError::bad_input(
        "training needs the `train` feature: cargo build --release --features train",
    ))
}

/// Calibrate `model` on its split's val part; record raw and calibrated test metrics.
fn calibrate_cli(dir: &Path, model: &Path, level: f64) -> Result<(), CliError> {
    let mut ens = Ensemble::load(model, false).map_err(pred_err)?;
    let split = ens.meta.split.clone();
    let (val, source) = if ens.meta.config.split_val {
        (
            eval::load_val_half(dir, &split, eval::ValHalf::Calibrate, None).map_err(data_err)?,
            format!("ethucy/{split}/val/*.txt, the second half of each file's windows"),
        )
    } else {
        (
            eval::load_samples(dir, &split, Split::Val).map_err(data_err)?,
            format!("ethucy/{split}/val/*.txt"),
        )
    };
    let cal = calibrate::calibrate(&ens, &val, level, &source).map_err(pred_err)?;
    ens.meta.calibration = Some(cal);
    let test = eval::load_samples(dir, &split, Split::Test).map_err(data_err)?;
    let raw = eval::evaluate(&ens, &test).map_err(pred_err)?;
    ens.calibrated = true;
    let calibrated = eval::evaluate(&ens, &test).map_err(pred_err)?;
    eprintln!("{split} test, raw:        {raw:?}");
    eprintln!("{split} test, calibrated: {calibrated:?}");
    ens.meta.metrics =
        Some(serde_json::json!({ "test": { "raw": raw, "calibrated": calibrated } }));
    let text =
        serde_json::to_string_pretty(&ens.meta).map_err(|e| CliError::internal(e.to_string()))?;
    std::fs::write(model.join("model.json"), text + "\n")
        .map_err(|e| CliError::internal(format!("{}: {e}", model.display())))?;
    Ok(())
}

/// `crowdspec predict shrink`: evaluate every fold model of `folds` on its left-out scene,
/// choose (or set) `alpha` and then the covariance blend's `beta`, print the evidence and write
/// it into `model`'s model.json.
fn shrink_cli(
    dir: &Path,
    model: &Path,
    folds: &Path,
    alpha: Option<f64>,
    beta: Option<f64>,
) -> Result<(), CliError> {
    use crate::predict::ensemble::{ModelMeta, shrink};
    for (name, v) in [("alpha", alpha), ("beta", beta)] {
        if let Some(a) = v.filter(|a| !(0.0..=1.0).contains(a)) {
            return Err(CliError::bad_input(format!(
                "--{name} {a}: must be in [0, 1]"
            )));
        }
    }
    let mut meta = ModelMeta::read(model).map_err(pred_err)?;
    let split = meta.split.clone();
    let mut fcs = Vec::new();
    for scene in fold_scenes(dir, &split)? {
        let (fdir, fold) = find_fold(dir, &split, scene, folds)?;
        let samples = scene_samples(dir, &split, scene)?;
        let fold_train = eval::load_samples_leaving_out(dir, &split, Split::Train, Some(scene))
            .map_err(data_err)?;
        let fc = shrink::FoldForecasts::new(&fold, &samples, &eval::fit_cv(&fold_train))
            .map_err(pred_err)?;
        eprintln!("fold {scene}: {} samples", fc.len());
        fcs.push((
            scene.to_string(),
            fdir.display().to_string(),
            fold.meta.command.clone(),
            fc,
        ));
    }
    let command = format!(
        "crowdspec predict shrink --model {} --folds {}{}{}",
        model.display(),
        folds.display(),
        alpha.map(|a| format!(" --alpha {a}")).unwrap_or_default(),
        beta.map(|b| format!(" --beta {b}")).unwrap_or_default()
    );
    let mut chosen = shrink::choose(&fcs, &command).map_err(pred_err)?;
    if let Some(a) = alpha {
        chosen.alpha = a;
        chosen.criterion = "set by --alpha".into();
    }
    let baselines = BaselinesFile::shipped().map_err(pred_err)?;
    let cv = baselines.get(&split).map_err(pred_err)?;
    let mut blend =
        shrink::choose_blend(&fcs, chosen.alpha, &cv.cv, &cv.fitted_on).map_err(pred_err)?;
    if let Some(b) = beta {
        blend.beta = b;
        blend.criterion = "set by --beta".into();
    }
    chosen.cov = Some(blend);
    print!("{}", shrink_table(&chosen));
    meta.shrink = Some(chosen);
    let text =
        serde_json::to_string_pretty(&meta).map_err(|e| CliError::internal(e.to_string()))?;
    std::fs::write(model.join("model.json"), text + "\n")
        .map_err(|e| CliError::internal(format!("{}: {e}", model.display())))
}

/// The fold model for `split` without `scene`: a directory under `folds` whose model was
/// trained with `--leave-out` on exactly `split`'s training and validation files less that
/// scene's (by name and SHA-256: the fold of split `a` without `b` trained on the same files
/// as the fold of `b` without `a`, so one model serves both).
fn find_fold(
    dir: &Path,
    split: &str,
    scene: &str,
    folds: &Path,
) -> Result<(PathBuf, Ensemble), CliError> {
    let want = fold_files(dir, split, scene)?;
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(folds)
        .map_err(|e| CliError::bad_input(format!("{}: {e}", folds.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("model.json").is_file())
        .collect();
    dirs.sort();
    for d in dirs {
        let Ok(meta) = crate::predict::ensemble::ModelMeta::read(&d) else {
            continue;
        };
        let have: std::collections::BTreeSet<(String, String)> = meta
            .data_checksums
            .iter()
            .map(|(k, v)| (file_name(Path::new(k)), v.clone()))
            .collect();
        if meta.config.leave_out.is_some() && have == want {
            let ens = Ensemble::load(&d, false).map_err(pred_err)?;
            return Ok((d, ens));
        }
    }
    Err(CliError::bad_input(format!(
        "{}: no fold model for split `{split}` without `{scene}`; train one with `crowdspec \
         predict train --split {split} --leave-out {scene} --out {}/{split}-{scene}` (and the \
         shipped model's other settings)",
        folds.display(),
        folds.display()
    )))
}

/// The test scenes among `split`'s training files: one transfer fold each (`zara3` only ever
/// trains, so it has none).
fn fold_scenes(dir: &Path, split: &str) -> Result<Vec<&'static str>, CliError> {
    let mut scenes = Vec::new();
    for f in data::windows::split_files(dir, split, Split::Train).map_err(data_err)? {
        if let Some(s) = data::scene_of_file(&f)
            && ETHUCY_SPLITS.contains(&s)
            && !scenes.contains(&s)
        {
            scenes.push(s);
        }
    }
    Ok(scenes)
}

fn file_name(p: &Path) -> String {
    p.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

/// (file name, SHA-256) of `split`'s training and validation files not of `scene`: what its
/// fold model must have trained on.
fn fold_files(
    dir: &Path,
    split: &str,
    scene: &str,
) -> Result<std::collections::BTreeSet<(String, String)>, CliError> {
    let (sums, _) = crate::predict::ensemble::training_file_digests(dir, split, Some(scene))
        .map_err(pred_err)?;
    Ok(sums
        .into_iter()
        .map(|(k, v)| (file_name(Path::new(&k)), v))
        .collect())
}

/// The samples of `scene`'s files in `split`'s train and val parts (a transfer fold's data).
fn scene_samples(dir: &Path, split: &str, scene: &str) -> Result<Vec<Sample>, CliError> {
    let mut windows = Vec::new();
    for part in [Split::Train, Split::Val] {
        let w = data::load_split_windows(dir, split, part, &WindowSettings::default())
            .map_err(data_err)?;
        windows.extend(
            w.into_iter()
                .filter(|w| data::scene_of(&w.file) == Some(scene)),
        );
    }
    Ok(eval::samples(&windows))
}

/// The criterion curve and the folds of a [`Shrink`](crate::predict::ensemble::shrink::Shrink).
fn shrink_table(s: &crate::predict::ensemble::shrink::Shrink) -> String {
    let mut out = String::from("alpha  ade/prior  fde/prior\n");
    for p in &s.curve {
        let mark = if (p.alpha - s.alpha).abs() < 1e-12 {
            "  <-"
        } else {
            ""
        };
        out.push_str(&format!(
            "{:>5.2}  {:>9.4}  {:>9.4}{mark}\n",
            p.alpha, p.ade_ratio, p.fde_ratio
        ));
    }
    out.push_str("\nfold   samples  prior ADE/FDE  net ADE/FDE    at alpha ADE/FDE\n");
    for f in &s.folds {
        out.push_str(&format!(
            "{:<6} {:>7}  {:.3}/{:.3}    {:.3}/{:.3}    {:.3}/{:.3}\n",
            f.scene, f.samples, f.prior_ade, f.prior_fde, f.net_ade, f.net_fde, f.ade, f.fde
        ));
    }
    out.push_str(&format!("alpha {} ({})\n", s.alpha, s.criterion));
    if let Some(b) = &s.cov {
        out.push_str("\nbeta  NLL - CV NLL\n");
        for p in &b.curve {
            let mark = if (p.beta - b.beta).abs() < 1e-12 {
                "  <-"
            } else {
                ""
            };
            out.push_str(&format!("{:>4.2}  {:>11.4}{mark}\n", p.beta, p.nll_gap));
        }
        out.push_str("\nfold   CV NLL  net NLL  at beta NLL\n");
        for f in &b.folds {
            out.push_str(&format!(
                "{:<6} {:>6.3}  {:>7.3}  {:>11.3}\n",
                f.scene, f.cv_nll, f.net_nll, f.nll
            ));
        }
        out.push_str(&format!("beta {} ({})\n", b.beta, b.criterion));
    }
    out
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map(|v| format!("{v:.3}")).unwrap_or_else(|| "-".into())
}

/// The plain-text table of `predict eval`.
pub fn eval_table(report_rows: &[(String, EvalMetrics)], average: Option<&EvalMetrics>) -> String {
    let w = report_rows
        .iter()
        .map(|(n, _)| n.len())
        .chain([8])
        .max()
        .unwrap_or(8);
    let mut out = format!(
        "{:<w$} {:>6} {:>6} {:>6} {:>7} {:>7} {:>7} {:>7} {:>6}\n",
        "scene", "n", "ade", "fde", "nll", "cov1s", "cov2s", "cov95", "mace"
    );
    let mut row = |name: &str, m: &EvalMetrics| {
        out.push_str(&format!(
            "{:<w$} {:>6} {:>6.3} {:>6.3} {:>7} {:>7.3} {:>7.3} {:>7.3} {:>6.3}\n",
            name,
            m.n,
            m.ade,
            m.fde,
            fmt_opt(m.nll),
            m.coverage_1sigma,
            m.coverage_2sigma,
            m.coverage_95,
            m.mace
        ));
    };
    for (n, m) in report_rows {
        row(n, m);
    }
    if let Some(a) = average {
        row("average", a);
    }
    out.push_str("nominal coverage: 1-sigma 0.393, 2-sigma 0.865, 95 % 0.950\n");
    out
}

pub fn run_predict(g: &GlobalArgs, c: PredictCommand) -> CliResult {
    match c {
        PredictCommand::Train {
            split,
            out,
            members,
            max_epochs,
            patience,
            max_minutes,
            batch,
            lr,
            lr_decay,
            min_diag,
            beta_nll,
            mirror,
            no_cv_prior,
            neighbours,
            early_stop,
            whole_val,
            weight_average,
            leave_out,
            seed,
        } => {
            let dir = data::resolve_data_dir(g.data_dir.as_deref()).map_err(data_err)?;
            splits_of(&split)?;
            let cfg = TrainConfig {
                batch,
                learning_rate: lr,
                lr_decay_per_epoch: lr_decay,
                min_diag,
                max_epochs,
                patience,
                max_seconds_per_member: max_minutes * 60.0,
                members,
                seed,
                beta_nll,
                mirror,
                cv_prior: !no_cv_prior,
                neighbours,
                early_stop: early_stop.into(),
                split_val: !whole_val,
                weight_average,
                leave_out: leave_out.clone(),
                ..TrainConfig::default()
            };
            // a bad setting is the user's input (exit 2), found before any data is read
            cfg.validate().map_err(pred_err)?;
            let command = format!(
                "crowdspec predict train --split {split} --out {} --members {members} \
                 --max-epochs {max_epochs} --patience {patience} --max-minutes {max_minutes} \
                 --batch {batch} --lr {lr} --lr-decay {lr_decay} --min-diag {min_diag} --beta-nll {beta_nll}{}{} --neighbours {neighbours} \
                 --early-stop {}{} --weight-average {weight_average}{} --seed {seed}",
                out.display(),
                if mirror { " --mirror" } else { "" },
                if no_cv_prior { " --no-cv-prior" } else { "" },
                clap::ValueEnum::to_possible_value(&early_stop)
                    .map(|v| v.get_name().to_string())
                    .unwrap_or_default(),
                if whole_val { " --whole-val" } else { "" },
                leave_out
                    .as_ref()
                    .map(|s| format!(" --leave-out {s}"))
                    .unwrap_or_default()
            );
            train_cli(&dir, &split, &out, &cfg, &command)?;
            if leave_out.is_none() {
                calibrate_cli(&dir, &out, 0.95)?;
            }
            Ok(EXIT_OK)
        }
        PredictCommand::Shrink {
            model,
            folds,
            alpha,
            beta,
        } => {
            let dir = data::resolve_data_dir(g.data_dir.as_deref()).map_err(data_err)?;
            shrink_cli(&dir, &model, &folds, alpha, beta)?;
            calibrate_cli(&dir, &model, 0.95)?;
            Ok(EXIT_OK)
        }
        PredictCommand::Merge { out, models } => merge_cli(&out, &models),
        PredictCommand::Calibrate { model, level } => {
            let dir = data::resolve_data_dir(g.data_dir.as_deref()).map_err(data_err)?;
            calibrate_cli(&dir, &model, level)?;
            Ok(EXIT_OK)
        }
        PredictCommand::Eval(a) => run_eval(g, a),
        PredictCommand::FitBaselines { out } => fit_baselines_cli(g, &out),
    }
}

/// `crowdspec predict merge`: join `models` (in member order) into one ensemble at `out`.
fn merge_cli(out: &Path, models: &[PathBuf]) -> CliResult {
    let list = |items: Vec<String>, sep: &str| items.join(sep);
    let command = format!(
        "crowdspec predict merge --out {} {}",
        out.display(),
        list(
            models.iter().map(|m| m.display().to_string()).collect(),
            " "
        )
    );
    let srcs: Vec<&Path> = models.iter().map(PathBuf::as_path).collect();
    let meta = crate::predict::ensemble::merge::merge(&srcs, out, &command).map_err(pred_err)?;
    println!(
        "{}: {} members (seeds {})",
        out.display(),
        meta.members.len(),
        list(
            meta.members.iter().map(|m| m.seed.to_string()).collect(),
            ", "
        )
    );
    Ok(EXIT_OK)
}

/// `crowdspec predict eval`: on the ETH/UCY splits, or on the recorded files of `--data`.
fn run_eval(g: &GlobalArgs, a: EvalArgs) -> CliResult {
    let EvalArgs {
        predictor,
        split,
        model,
        json,
        calibrated,
        data: sources,
        dt,
        unit,
        part,
        kalman_noise,
    } = a;
    let part = part_of(&part)?;
    let noise = kalman_override(&predictor, kalman_noise.as_deref())?;
    let rows = if sources.is_empty() {
        rows_on_splits(
            g,
            &predictor,
            &split,
            model.as_deref(),
            calibrated,
            noise,
            part,
        )?
    } else {
        let scenes = eval_scenes(g, &sources, dt, unit)?;
        let p = eval_source_predictor(&predictor, &split, model.as_deref(), calibrated, noise)?;
        rows_on_scenes(p.as_ref(), scenes)?
    };
    let report = EvalReport::new(&predictor, &rows);
    if json {
        let text =
            serde_json::to_string_pretty(&report).map_err(|e| CliError::internal(e.to_string()))?;
        println!("{text}");
    } else {
        println!("predictor: {predictor}");
        print!(
            "{}",
            eval_table(&rows, (rows.len() > 1).then_some(&report.average))
        );
    }
    Ok(EXIT_OK)
}

/// One row per ETH/UCY split of `split`, on its part `part`.
fn rows_on_splits(
    g: &GlobalArgs,
    predictor: &str,
    split: &str,
    model: Option<&Path>,
    calibrated: bool,
    noise: Option<KalmanParams>,
    part: Split,
) -> Result<Vec<(String, EvalMetrics)>, CliError> {
    let dir = data::resolve_data_dir(g.data_dir.as_deref()).map_err(data_err)?;
    let splits = splits_of(split)?;
    let many = splits.len() > 1;
    let mut rows = Vec::new();
    for s in splits {
        let p = eval_predictor(predictor, s, model, many, calibrated, noise)?;
        let samples = eval::load_samples(&dir, s, part).map_err(data_err)?;
        let m = eval::evaluate(p.as_ref(), &samples).map_err(pred_err)?;
        rows.push((s.to_string(), m));
    }
    Ok(rows)
}

/// One row per recorded scene holding at least one window (the others are named on stderr).
fn rows_on_scenes(
    p: &dyn Predictor,
    scenes: Vec<(String, data::Scene)>,
) -> Result<Vec<(String, EvalMetrics)>, CliError> {
    let mut rows = Vec::new();
    for (name, scene) in scenes {
        let windows = data::scene_windows(&scene, &WindowSettings::default()).map_err(data_err)?;
        let samples = eval::samples(&windows);
        if samples.is_empty() {
            eprintln!(
                "note: {name} left out: no 20-step window with two pedestrians \
                 (8 observed + 12 predicted steps of {} s)",
                data::ETHUCY_DT_S
            );
            continue;
        }
        let m = eval::evaluate(p, &samples).map_err(pred_err)?;
        rows.push((name, m));
    }
    if rows.is_empty() {
        return Err(CliError::bad_input(
            "no file of `--data` holds a 20-step window with two pedestrians",
        ));
    }
    Ok(rows)
}

/// `crowdspec predict fit-baselines`.
fn fit_baselines_cli(g: &GlobalArgs, out: &Path) -> CliResult {
    let dir = data::resolve_data_dir(g.data_dir.as_deref()).map_err(data_err)?;
    let mut file = BaselinesFile {
        command: "crowdspec predict fit-baselines --out models/baselines.json".into(),
        splits: Default::default(),
    };
    for s in ETHUCY_SPLITS {
        let samples = eval::load_samples(&dir, s, Split::Train).map_err(data_err)?;
        let p = eval::fit_baselines(&samples, &format!("ethucy/{s}/train/*.txt"));
        eprintln!("{s}: {} samples, kalman {:?}", samples.len(), p.kalman);
        file.splits.insert(s.to_string(), p);
    }
    let raw = dir.join("ethucy").join("raw").join("train");
    let mut all: Vec<Sample> = Vec::new();
    let mut files: Vec<PathBuf> = std::fs::read_dir(&raw)
        .map_err(|e| CliError::internal(format!("{}: {e}", raw.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "txt"))
        .collect();
    files.sort();
    for f in &files {
        let w = data::load_windows_file(f, &WindowSettings::default()).map_err(data_err)?;
        all.extend(eval::samples(&w));
    }
    let p = eval::fit_baselines(&all, "ethucy/raw/train/*.txt");
    eprintln!("all: {} samples, kalman {:?}", all.len(), p.kalman);
    file.splits.insert("all".into(), p);
    let text =
        serde_json::to_string_pretty(&file).map_err(|e| CliError::internal(e.to_string()))?;
    std::fs::write(out, text + "\n")
        .map_err(|e| CliError::internal(format!("{}: {e}", out.display())))?;
    eprintln!("wrote {}", out.display());
    Ok(EXIT_OK)
}

/// Median wall, p95 wall and mean CPU time per call, ms.
type Timing = (f64, f64, Option<f64>);

/// CPU time of this thread in ns (Linux `/proc/thread-self/schedstat`), if available.
fn thread_cpu_ns() -> Option<u64> {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Median and 95th-percentile wall time (ms) of `f` over `iters` calls after a warm-up, and
/// the mean CPU time per call (ms) of this thread, which is what counts on a shared machine.
fn time_ms(iters: usize, mut f: impl FnMut()) -> Timing {
    for _ in 0..iters.clamp(1, 50) {
        f();
    }
    let cpu0 = thread_cpu_ns();
    let mut t: Vec<f64> = (0..iters.max(1))
        .map(|_| {
            let s = std::time::Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    let cpu = match (cpu0, thread_cpu_ns()) {
        (Some(a), Some(b)) => Some((b.saturating_sub(a)) as f64 / 1e6 / iters.max(1) as f64),
        _ => None,
    };
    t.sort_by(f64::total_cmp);
    let q = |p: f64| t[((t.len() - 1) as f64 * p).round() as usize];
    (q(0.5), q(0.95), cpu)
}

pub fn run_bench_predictor(_g: &GlobalArgs, a: BenchPredictorArgs) -> CliResult {
    if a.iters == 0 || a.peds == 0 {
        return Err(CliError::bad_input(format!(
            "--iters and --peds must be at least 1 (got --iters {}, --peds {})",
            a.iters, a.peds
        )));
    }
    // a model named on the command line must exist; random weights stand in only for the
    // shipped model when it is missing
    if let Some(m) = &a.model
        && !m.join("model.json").exists()
    {
        return Err(CliError::bad_input(format!(
            "--model {}: no model.json there (a model directory, as written by `crowdspec predict train`)",
            m.display()
        )));
    }
    let dir = a
        .model
        .clone()
        .unwrap_or_else(|| PathBuf::from("models/zara1"));
    let (ens, source) = bench_ensemble(&dir)?;
    let obs = bench_observations(a.peds);
    let b = BaselinesFile::shipped().map_err(pred_err)?;
    let p = b.get("all").map_err(pred_err)?;
    let cv = ConstantVelocity::new(p).map_err(pred_err)?;
    let kf = Kalman::new(p).map_err(pred_err)?;
    let mut rows: Vec<(String, Timing)> = Vec::new();
    let mut sink = 0.0;
    let mut bench = |name: String, pred: &dyn Predictor| -> Result<(), CliError> {
        pred.predict(&obs, 12, 0.4).map_err(pred_err)?;
        let r = time_ms(a.iters, || {
            if let Ok(f) = pred.predict(&obs, 12, 0.4) {
                sink += f.mean[0].x;
            }
        });
        rows.push((name, r));
        Ok(())
    };
    bench(format!("ensemble (M = {})", ens.members.len()), &ens)?;
    bench("cv".into(), &cv)?;
    bench("kalman".into(), &kf)?;
    std::hint::black_box(sink);
    print_bench_predictor(&a, &source, &rows);
    Ok(EXIT_OK)
}

/// The ensemble the predictor bench times: the model in `dir`, or random weights of the
/// default configuration when there is none; and what it is, for the report.
fn bench_ensemble(dir: &Path) -> Result<(Ensemble, String), CliError> {
    use crate::predict::ensemble::{MemberWeights, ModelMeta, Normalisation};
    if dir.join("model.json").exists() {
        let ens = Ensemble::load(dir, false).map_err(pred_err)?;
        return Ok((ens, dir.display().to_string()));
    }
    let cfg = TrainConfig::default();
    let members: Vec<MemberWeights> = (0..cfg.members as u64)
        .map(|i| MemberWeights::random(cfg.hidden, i))
        .collect();
    let meta = ModelMeta {
        format: crate::predict::ensemble::MODEL_FORMAT.into(),
        split: "bench".into(),
        obs_len: data::OBS_LEN,
        pred_len: data::PRED_LEN,
        config: cfg,
        normalisation: Normalisation {
            dt_s: 0.4,
            pos_scale_m: 1.0,
            vel_scale_mps: 1.0,
        },
        members: Vec::new(),
        data_checksums: Default::default(),
        command: String::new(),
        calibration: None,
        metrics: None,
        shrink: None,
    };
    Ok((
        Ensemble::new(meta, members, false, dir),
        "random weights (no model directory)".to_string(),
    ))
}

/// `peds` pedestrians walking straight at 1.2 m/s in spread directions, 8 observed steps.
fn bench_observations(peds: usize) -> Vec<crate::predict::Observation> {
    use nalgebra::Vector2;
    (0..peds)
        .map(|i| {
            let ang = i as f64 * 0.7;
            let v = Vector2::new(ang.cos(), ang.sin()) * 1.2;
            crate::predict::Observation {
                id: i as u64,
                positions: (0..8)
                    .map(|t| Vector2::new(i as f64, 0.0) + v * (t as f64 * 0.4))
                    .collect(),
                future: None,
            }
        })
        .collect()
}

/// The predictor bench's table (or JSON with `--json`).
fn print_bench_predictor(a: &BenchPredictorArgs, source: &str, rows: &[(String, Timing)]) {
    if a.json {
        let v = serde_json::json!({
            "pedestrians": a.peds,
            "steps": 12,
            "iters": a.iters,
            "threads": 1,
            "model": source,
            "results": rows.iter().map(|(n, (m, p, c))| serde_json::json!({
                "predictor": n, "median_wall_ms": m, "p95_wall_ms": p, "mean_cpu_ms": c
            })).collect::<Vec<_>>(),
        });
        println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
        return;
    }
    println!(
        "predictor inference, {} pedestrians x 12 steps, one thread, {} iterations",
        a.peds, a.iters
    );
    println!("model: {source}");
    println!(
        "{:<16} {:>14} {:>12} {:>12}",
        "predictor", "median wall ms", "p95 wall ms", "mean CPU ms"
    );
    for (n, (m, p, c)) in rows {
        let c = c.map_or("-".to_string(), |c| format!("{c:.4}"));
        println!("{n:<16} {m:>14.4} {p:>12.4} {c:>12}");
    }
}
