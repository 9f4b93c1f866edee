//! Crowd-model parameter files and the limits of every parameter.
//!
//! A parameter file is YAML: the model name under `model`, then every parameter of that
//! model by its field name, in SI units (the unit is the name's suffix). Lines starting with
//! `#` are comments; `crowdspec calibrate crowd` writes what it was fitted on there.
//!
//! ```yaml
//! # fitted by crowdspec calibrate crowd on hermes:bo-360-050-050, ...
//! model: social_force
//! tau_s: 0.5
//! a_m_s2: 7.0
//! b_m: 0.3
//! lambda: 0.5
//! wall_a_m_s2: 50.0
//! wall_b_m: 0.2
//! ```
//!
//! ```yaml
//! model: orca
//! time_horizon_s: 5.0
//! wall_time_horizon_s: 5.0
//! neighbour_distance_m: 10.0
//! ```
//!
//! Every field must be present (a file is a complete parameter set) and no other field may
//! be; [`load_params`] validates the values with the same limits the language uses
//! ([`SocialForceParams::validate`], [`OrcaParams::validate`]).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{Behavior, OrcaParams, SocialForceParams};

/// Largest accepted time constant or horizon (s): far beyond anything a pedestrian does.
pub const MAX_TIME_S: f64 = 60.0;
/// Largest accepted length parameter (m).
pub const MAX_LENGTH_M: f64 = 100.0;
/// Largest accepted force strength (m/s^2).
pub const MAX_ACCEL_M_S2: f64 = 1000.0;

/// A parameter file: one model and its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "model", rename_all = "snake_case")]
pub enum ParamsFile {
    SocialForce(SocialForceParams),
    Orca(OrcaParams),
}

impl ParamsFile {
    pub fn behavior(&self) -> Behavior {
        match *self {
            ParamsFile::SocialForce(p) => Behavior::SocialForce(p),
            ParamsFile::Orca(p) => Behavior::Orca(p),
        }
    }
    pub fn validate(&self) -> Result<(), CrowdParamError> {
        match self {
            ParamsFile::SocialForce(p) => p.validate(),
            ParamsFile::Orca(p) => p.validate(),
        }
    }
}

/// A bad parameter value or parameter file.
#[derive(Debug, thiserror::Error)]
pub enum CrowdParamError {
    #[error("{model} parameter `{field}` = {value}: {rule}")]
    OutOfRange {
        model: &'static str,
        field: &'static str,
        value: f64,
        rule: &'static str,
    },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(
        "{path}: not a crowd-model parameter file ({message}); expected `model: social_force` \
         or `model: orca` and every parameter of that model by name"
    )]
    Parse { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Invalid {
        path: PathBuf,
        #[source]
        source: Box<CrowdParamError>,
    },
}

/// One limit: `value` must satisfy `ok`, described by `rule`.
fn check(
    model: &'static str,
    field: &'static str,
    value: f64,
    ok: bool,
    rule: &'static str,
) -> Result<(), CrowdParamError> {
    if ok && value.is_finite() {
        Ok(())
    } else {
        Err(CrowdParamError::OutOfRange {
            model,
            field,
            value,
            rule,
        })
    }
}

impl SocialForceParams {
    /// The limits of every field (the language checks the support of each distribution
    /// against the same ones).
    pub fn validate(&self) -> Result<(), CrowdParamError> {
        const M: &str = "social_force";
        let t = |f, v: f64| check(M, f, v, v > 0.0 && v <= MAX_TIME_S, "must be in (0, 60] s");
        let acc = |f, v: f64| {
            check(
                M,
                f,
                v,
                (0.0..=MAX_ACCEL_M_S2).contains(&v),
                "must be in [0, 1000] m/s^2",
            )
        };
        let len = |f, v: f64| {
            check(
                M,
                f,
                v,
                v > 0.0 && v <= MAX_LENGTH_M,
                "must be in (0, 100] m",
            )
        };
        t("tau_s", self.tau_s)?;
        acc("a_m_s2", self.a_m_s2)?;
        len("b_m", self.b_m)?;
        check(
            M,
            "lambda",
            self.lambda,
            (0.0..=1.0).contains(&self.lambda),
            "must be in [0, 1]",
        )?;
        acc("wall_a_m_s2", self.wall_a_m_s2)?;
        len("wall_b_m", self.wall_b_m)
    }
}

impl OrcaParams {
    /// The limits of every field.
    pub fn validate(&self) -> Result<(), CrowdParamError> {
        const M: &str = "orca";
        let t = |f, v: f64| check(M, f, v, v > 0.0 && v <= MAX_TIME_S, "must be in (0, 60] s");
        t("time_horizon_s", self.time_horizon_s)?;
        t("wall_time_horizon_s", self.wall_time_horizon_s)?;
        let d = self.neighbour_distance_m;
        check(
            M,
            "neighbour_distance_m",
            d,
            d > 0.0 && d <= MAX_LENGTH_M,
            "must be in (0, 100] m",
        )
    }
}

/// Read and validate a parameter file.
pub fn load_params(path: &Path) -> Result<ParamsFile, CrowdParamError> {
    let text = std::fs::read_to_string(path).map_err(|source| CrowdParamError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let file: ParamsFile = serde_yaml_ng::from_str(&text).map_err(|e| CrowdParamError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    file.validate().map_err(|e| CrowdParamError::Invalid {
        path: path.to_path_buf(),
        source: Box::new(e),
    })?;
    Ok(file)
}

/// The text of a parameter file, with `comment` lines (each prefixed with `# `) on top.
pub fn params_text(file: &ParamsFile, comment: &[String]) -> String {
    let mut out: String = comment.iter().map(|c| format!("# {c}\n")).collect();
    // Serialising plain structs of f64 to YAML cannot fail.
    out.push_str(&serde_yaml_ng::to_string(file).unwrap_or_default());
    out
}

/// Write a parameter file (see [`params_text`]).
pub fn save_params(
    path: &Path,
    file: &ParamsFile,
    comment: &[String],
) -> Result<(), CrowdParamError> {
    std::fs::write(path, params_text(file, comment)).map_err(|source| CrowdParamError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_file_reads_back_and_bad_files_are_refused() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("sf.yaml");
        let file = ParamsFile::SocialForce(SocialForceParams {
            a_m_s2: 3.25,
            ..SocialForceParams::default()
        });
        save_params(&path, &file, &["a comment".into()]).expect("write");
        assert_eq!(load_params(&path).expect("read"), file);

        let orca = dir.path().join("orca.yaml");
        let o = ParamsFile::Orca(OrcaParams::default());
        save_params(&orca, &o, &[]).expect("write");
        assert_eq!(load_params(&orca).expect("read"), o);

        let bad = dir.path().join("bad.yaml");
        let text = params_text(&file, &[]).replace("lambda: 0.5", "lambda: 1.5");
        std::fs::write(&bad, text).expect("write");
        let e = load_params(&bad).expect_err("lambda out of range");
        assert!(
            e.to_string().contains("`lambda` = 1.5: must be in [0, 1]"),
            "{e}"
        );

        let extra = dir.path().join("extra.yaml");
        std::fs::write(&extra, params_text(&o, &[]) + "speed: 2\n").expect("write");
        assert!(matches!(
            load_params(&extra),
            Err(CrowdParamError::Parse { .. })
        ));

        let missing = dir.path().join("missing.yaml");
        std::fs::write(&missing, "model: orca\ntime_horizon_s: 5\n").expect("write");
        assert!(matches!(
            load_params(&missing),
            Err(CrowdParamError::Parse { .. })
        ));
    }
}
