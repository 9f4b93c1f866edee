//! Merging ensembles trained apart into one (`crowdspec predict merge`): a deep ensemble's
//! members are trained independently from different seeds, so members trained in separate
//! runs (on separate cores or machines) are the members one run with `--members M` would have
//! trained, when everything else that shapes a member is equal: the configuration apart from
//! the seed and the member count, the normalisation, and the training files (by SHA-256).
//!
//! The merged model has no calibration and no shrinkage (both belong to a whole ensemble:
//! run `predict calibrate` or `predict shrink` on it), and records every source's command.

use std::path::Path;

use super::{Ensemble, ModelMeta, PredictError, TrainConfig};

/// Merge the ensembles in `sources` (in order) into a new model written to `out`, whose
/// `command` is `command` followed by the sources' commands. Errors when there are fewer than
/// two sources, a source does not load, the sources differ in anything but seeds, or two
/// members share a seed.
pub fn merge(sources: &[&Path], out: &Path, command: &str) -> Result<ModelMeta, PredictError> {
    if sources.len() < 2 {
        return Err(PredictError::Other(
            "merge: give at least two models".into(),
        ));
    }
    let loaded: Vec<Ensemble> = sources
        .iter()
        .map(|d| Ensemble::load(d, false))
        .collect::<Result<_, _>>()?;
    let first = &loaded[0].meta;
    for (d, e) in sources.iter().zip(&loaded).skip(1) {
        if let Some(what) = difference(first, &e.meta) {
            return Err(PredictError::Other(format!(
                "merge: {} differs from {} in its {what}; only members trained alike can form \
                 one ensemble",
                d.display(),
                sources[0].display()
            )));
        }
    }
    let mut meta = first.clone();
    meta.members.clear();
    std::fs::create_dir_all(out)
        .map_err(|e| PredictError::Other(format!("{}: {e}", out.display())))?;
    for (d, e) in sources.iter().zip(&loaded) {
        for m in &e.meta.members {
            if meta.members.iter().any(|k| k.seed == m.seed) {
                return Err(PredictError::Other(format!(
                    "merge: two members have seed {}; an ensemble's members need distinct seeds",
                    m.seed
                )));
            }
            // the file `Ensemble::load` has just checked against its SHA-256, copied as it is
            let bytes = std::fs::read(d.join(&m.file))
                .map_err(|e| PredictError::Other(format!("{}: {e}", d.display())))?;
            let mut m = m.clone();
            m.file = format!("member{}.safetensors", meta.members.len());
            std::fs::write(out.join(&m.file), &bytes)
                .map_err(|e| PredictError::Other(format!("{}: {e}", out.display())))?;
            meta.members.push(m);
        }
    }
    meta.config.members = meta.members.len();
    meta.config.seed = meta
        .members
        .iter()
        .map(|m| m.seed)
        .min()
        .unwrap_or(first.config.seed);
    let from: Vec<&str> = loaded.iter().map(|e| e.meta.command.as_str()).collect();
    meta.command = format!("{command} (members from: {})", from.join("; "));
    meta.calibration = None;
    meta.metrics = None;
    meta.shrink = None;
    let text =
        serde_json::to_string_pretty(&meta).map_err(|e| PredictError::Other(e.to_string()))?;
    std::fs::write(out.join("model.json"), text + "\n")
        .map_err(|e| PredictError::Other(format!("{}: {e}", out.display())))?;
    Ok(meta)
}

/// What differs between two models beyond their seeds and member counts, if anything.
fn difference(a: &ModelMeta, b: &ModelMeta) -> Option<&'static str> {
    let alike = |c: &TrainConfig| TrainConfig {
        seed: 0,
        members: 0,
        ..c.clone()
    };
    if a.format != b.format {
        Some("format")
    } else if a.split != b.split {
        Some("split")
    } else if alike(&a.config) != alike(&b.config) {
        Some("training configuration")
    } else if a.normalisation != b.normalisation {
        Some("normalisation")
    } else if a.data_checksums != b.data_checksums {
        Some("training files")
    } else {
        None
    }
}
