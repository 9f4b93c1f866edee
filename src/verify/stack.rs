//! A scenario ready to run: its plan, its replay data and its prediction + planning stack.

use std::path::{Path, PathBuf};

use crate::scenario::ScenarioPlan;
use crate::sim::{ReplayData, Stack};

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
        "scenario `{scenario}` replays data but no data directory is set: pass --data-dir DIR or set CROWDSPEC_DATA=DIR (the folder holding ethucy/ and hermes/)"
    )]
    NoDataDir { scenario: String },
    #[error("scenario `{scenario}`: {message}")]
    Data { scenario: String, message: String },
    #[error("scenario `{scenario}`: predictor: {message}")]
    Predictor { scenario: String, message: String },
    #[error("scenario `{scenario}`: planner: {message}")]
    Planner { scenario: String, message: String },
}

/// Prepare a plan with the crate's real stack: the predictor from
/// [`crate::predict::from_spec`], the MPC planner, the bicycle dynamics (RK4), and the
/// replay data from `data_dir`. `base_dir` is the scenario file's folder.
pub fn prepare(
    plan: &ScenarioPlan,
    base_dir: &Path,
    data_dir: Option<&PathBuf>,
) -> Result<Prepared, PrepareError> {
    let _ = (base_dir, data_dir);
    Err(PrepareError::Planner {
        scenario: plan.name.clone(),
        message: "the planner stage is not merged yet".into(),
    })
}
