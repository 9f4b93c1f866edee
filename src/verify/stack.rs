//! A scenario ready to run: its plan, its replay data and its prediction + planning stack.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::plan::{BicycleParams, Mpc, MpcSettings, Planner, dynamics::rk4_step};
use crate::scenario::{DatasetSource, PedestrianSpec, ScenarioPlan};
use crate::sim::sample::{DataTrack, TrackSet};
use crate::sim::{PlannerFactory, ReplayData, Stack};

/// A compiled scenario with everything its runs need (shared by all runs, all threads).
#[derive(Clone)]
pub struct Prepared {
    pub plan: ScenarioPlan,
    pub replay: ReplayData,
    pub stack: Stack,
}

#[derive(Debug, thiserror::Error)]
pub enum PrepareError {
    #[error(
        "scenario `{scenario}` replays recorded pedestrians but no data directory is set: pass --data-dir DIR or set CROWDSPEC_DATA=DIR (the folder holding ethucy/ and hermes/)"
    )]
    NoDataDir { scenario: String },
    #[error("scenario `{scenario}`: {message}")]
    Data { scenario: String, message: String },
    #[error("scenario `{scenario}`: predictor: {message}")]
    Predictor { scenario: String, message: String },
    #[error("scenario `{scenario}`: planner: {message}")]
    Planner { scenario: String, message: String },
}

/// Loaded data sets, shared between the scenarios of one check (sweep members replay the
/// same file).
#[derive(Default)]
pub struct DataCache {
    sets: HashMap<String, Arc<TrackSet>>,
}

fn track_set(scene: &crate::data::Scene) -> TrackSet {
    TrackSet {
        dt_s: scene.dt_s,
        tracks: scene
            .tracks
            .iter()
            .map(|t| DataTrack {
                id: t.id,
                start_step: t.start_step,
                positions: t.positions.clone(),
            })
            .collect(),
    }
}

/// The real planner factory and dynamics of a plan.
pub fn mpc_stack_parts(
    plan: &ScenarioPlan,
) -> Result<(Arc<PlannerFactory>, Arc<crate::sim::Dynamics>), String> {
    let settings = MpcSettings::from_scenario(&plan.planner, &plan.robot, plan.world.dt_s)
        .map_err(|e| e.to_string())?;
    // Validate once here; the factory repeats the (cheap, deterministic) check.
    Mpc::new(settings.clone()).map_err(|e| e.to_string())?;
    let factory: Arc<PlannerFactory> = Arc::new(move || {
        Mpc::new(settings.clone())
            .map(|m| Box::new(m) as Box<dyn Planner>)
            .map_err(|e| e.to_string())
    });
    let params = BicycleParams::from_limits(&plan.robot.limits);
    let dynamics: Arc<crate::sim::Dynamics> = Arc::new(move |x, u, dt| rk4_step(x, u, dt, &params));
    Ok((factory, dynamics))
}

/// Prepare a plan with the crate's real stack: the predictor from
/// [`crate::predict::from_spec`], the MPC planner, the bicycle dynamics (RK4), and the
/// replay data from `data_dir`. Model and generic-data paths in a compiled plan are relative
/// to the working directory (the compiler resolves them), so `base_dir` is usually `.`.
pub fn prepare(
    plan: &ScenarioPlan,
    base_dir: &Path,
    data_dir: Option<&PathBuf>,
    cache: &mut DataCache,
) -> Result<Prepared, PrepareError> {
    let scenario = plan.name.clone();
    let predictor = crate::predict::from_spec(&plan.predictor, base_dir).map_err(|e| {
        PrepareError::Predictor {
            scenario: scenario.clone(),
            message: e.to_string(),
        }
    })?;
    let (planner, dynamics) = mpc_stack_parts(plan).map_err(|message| PrepareError::Planner {
        scenario: scenario.clone(),
        message,
    })?;
    let mut replay = ReplayData::new();
    for (block, spec) in plan.pedestrians.iter().enumerate() {
        let PedestrianSpec::Replay(r) = spec else {
            continue;
        };
        let data_err = |message: String| PrepareError::Data {
            scenario: scenario.clone(),
            message,
        };
        let need_dir = || {
            data_dir.cloned().ok_or_else(|| PrepareError::NoDataDir {
                scenario: scenario.clone(),
            })
        };
        type Loader = Box<dyn Fn() -> Result<crate::data::Scene, crate::data::DataError>>;
        let (key, load): (String, Loader) = match &r.source {
            DatasetSource::Generic { path, dt_s, unit_m } => {
                let p = base_dir.join(path);
                let (dt, unit) = (*dt_s, *unit_m);
                (
                    format!("generic:{}:{dt}:{unit}", p.display()),
                    Box::new(move || crate::data::load_generic(&p, dt, unit)),
                )
            }
            DatasetSource::EthUcy { file, .. } => {
                let dir = need_dir()?;
                let f = file.clone();
                (
                    format!("ethucy:{}:{file}", dir.display()),
                    Box::new(move || crate::data::load_ethucy_raw(&dir, &f)),
                )
            }
            DatasetSource::Hermes { file } => {
                let dir = need_dir()?;
                let f = file.clone();
                (
                    format!("hermes:{}:{file}", dir.display()),
                    Box::new(move || crate::data::load_hermes(&dir, &f)),
                )
            }
        };
        let set = match cache.sets.get(&key) {
            Some(s) => s.clone(),
            None => {
                let scene = load().map_err(|e| data_err(e.to_string()))?;
                let s = Arc::new(track_set(&scene));
                cache.sets.insert(key, s.clone());
                s
            }
        };
        replay.insert(block, set);
    }
    Ok(Prepared {
        plan: plan.clone(),
        replay,
        stack: Stack {
            predictor,
            planner,
            dynamics,
        },
    })
}
