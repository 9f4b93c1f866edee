//! Social-GAN style 20-frame windows over the ETH/UCY split files.
//!
//! Per sequence file: the distinct frames are sorted; a window is 20 consecutive frames of
//! that list (stride one frame); the pedestrians kept in a window are those present in all 20
//! of its frames; a window counts when at least `min_peds` (default 2) pedestrians are kept.
//! This is Social-GAN's `TrajectoryDataset` with `min_ped = 1` and its test
//! `num_peds_considered > min_ped`, and reproduces the standard test counts
//! (eth 181 windows ... see `book/src/data.md`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::{DataError, Layout, parse_rows, read_text};

/// Observed steps per sample.
pub const OBS_LEN: usize = 8;
/// Predicted steps per sample.
pub const PRED_LEN: usize = 12;
/// Window length in frames.
pub const SEQ_LEN: usize = OBS_LEN + PRED_LEN;

/// The five leave-one-scene-out splits.
pub const ETHUCY_SPLITS: [&str; 5] = ["eth", "hotel", "univ", "zara1", "zara2"];

/// The ETH/UCY scenes of the splits' training files ([`scene_of`]): the five test scenes and
/// `zara3` and `uni_examples`, which only ever train (the `univ` split trains on
/// `uni_examples` and tests on `students001` and `students003`).
pub const ETHUCY_SCENES: [&str; 7] = [
    "eth",
    "hotel",
    "univ",
    "zara1",
    "zara2",
    "zara3",
    "uni_examples",
];

/// The ETH/UCY scene a Social-GAN sequence file belongs to, from its file stem
/// (`biwi_eth_train` is `eth`, `students003_val` is `univ`): one of [`ETHUCY_SPLITS`], or
/// `zara3` (`crowds_zara03`) or `uni_examples`, the two training-only sequences (every split
/// trains on them, the `univ` split included). `None` for a name of none of these.
pub fn scene_of(stem: &str) -> Option<&'static str> {
    const SCENES: [(&str, &str); 7] = [
        ("biwi_eth", "eth"),
        ("biwi_hotel", "hotel"),
        ("students", "univ"),
        ("uni_examples", "uni_examples"),
        ("crowds_zara01", "zara1"),
        ("crowds_zara02", "zara2"),
        ("crowds_zara03", "zara3"),
    ];
    SCENES
        .iter()
        .find(|(prefix, _)| stem.starts_with(prefix))
        .map(|&(_, scene)| scene)
}

/// [`scene_of`] of a file path's stem.
pub fn scene_of_file(path: &Path) -> Option<&'static str> {
    scene_of(&path.file_stem()?.to_string_lossy())
}

/// Which part of a split.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Split {
    Train,
    Val,
    Test,
}

impl Split {
    pub fn dir_name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

/// Window extraction settings.
#[derive(Debug, Clone, PartialEq)]
pub struct WindowSettings {
    /// A window counts when at least this many pedestrians are present in all its frames.
    /// Default 2.
    pub min_peds: usize,
    /// Frames between window starts. Default 1.
    pub stride: usize,
}

impl Default for WindowSettings {
    fn default() -> Self {
        WindowSettings {
            min_peds: 2,
            stride: 1,
        }
    }
}

impl WindowSettings {
    pub fn validate(&self) -> Result<(), DataError> {
        if self.stride == 0 {
            return Err(DataError::Settings("stride must be at least 1".into()));
        }
        Ok(())
    }
}

/// One window: the pedestrians present in all of its 20 frames, sorted by id.
/// `tracks[p][t]` is the position (metres) of pedestrian `ids[p]` at frame `t` of the window.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    /// File stem of the sequence file.
    pub file: String,
    /// The first frame id of the window.
    pub start_frame: i64,
    pub ids: Vec<u64>,
    pub tracks: Vec<[[f64; 2]; SEQ_LEN]>,
}

impl Window {
    pub fn num_peds(&self) -> usize {
        self.ids.len()
    }
}

/// All windows of one sequence file (`frame id x y`, metres).
pub fn load_windows_file(path: &Path, settings: &WindowSettings) -> Result<Vec<Window>, DataError> {
    settings.validate()?;
    let text = read_text(path)?;
    let rows = parse_rows(path, &text, Layout::FrameIdXY)?;
    let file = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    // Distinct frames, sorted (rows are sorted by frame: checked by parse_rows).
    let mut frames: Vec<i64> = rows.iter().map(|r| r.frame).collect();
    frames.dedup();
    let frame_index: BTreeMap<i64, usize> =
        frames.iter().enumerate().map(|(i, &f)| (f, i)).collect();
    // Per pedestrian: (frame index, position), sorted by frame index.
    let mut by_id: BTreeMap<u64, Vec<(usize, [f64; 2])>> = BTreeMap::new();
    for r in &rows {
        by_id
            .entry(r.id)
            .or_default()
            .push((frame_index[&r.frame], [r.x, r.y]));
    }
    Ok(windows_of(&file, &frames, &by_id, settings))
}

/// All windows of a loaded scene (HERMES, generic files, ETH/UCY raw), with the same rule as
/// [`load_windows_file`]: the frames are the scene's grid steps `0..num_steps` (every grid
/// step counts as a frame, so a window spans `SEQ_LEN * dt_s` of the scene), and
/// `Window::start_frame` is the window's first grid step.
pub fn scene_windows(
    scene: &super::Scene,
    settings: &WindowSettings,
) -> Result<Vec<Window>, DataError> {
    settings.validate()?;
    let frames: Vec<i64> = (0..scene.num_steps() as i64).collect();
    let mut by_id: BTreeMap<u64, Vec<(usize, [f64; 2])>> = BTreeMap::new();
    for t in &scene.tracks {
        let obs = by_id.entry(t.id).or_default();
        obs.extend(
            t.positions
                .iter()
                .enumerate()
                .map(|(j, &p)| (t.start_step + j, p)),
        );
    }
    for obs in by_id.values_mut() {
        obs.sort_by_key(|o| o.0);
    }
    Ok(windows_of(&scene.name, &frames, &by_id, settings))
}

/// The windows over `frames` (sorted, distinct) of the pedestrians `by_id` (per id, the
/// indices into `frames` where it is present, sorted, with its position there).
fn windows_of(
    file: &str,
    frames: &[i64],
    by_id: &BTreeMap<u64, Vec<(usize, [f64; 2])>>,
    settings: &WindowSettings,
) -> Vec<Window> {
    // For each window start, the pedestrians covering it completely.
    let mut members: Vec<Vec<(u64, [[f64; 2]; SEQ_LEN])>> = vec![Vec::new(); frames.len()];
    for (&id, obs) in by_id {
        // runs of consecutive frame indices
        let mut run_start = 0;
        for i in 1..=obs.len() {
            let run_ends = i == obs.len() || obs[i].0 != obs[i - 1].0 + 1;
            if !run_ends {
                continue;
            }
            let run = &obs[run_start..i];
            if run.len() >= SEQ_LEN {
                for off in 0..=(run.len() - SEQ_LEN) {
                    let start = run[off].0;
                    if start % settings.stride != 0 {
                        continue;
                    }
                    let track: [[f64; 2]; SEQ_LEN] = std::array::from_fn(|t| run[off + t].1);
                    members[start].push((id, track));
                }
            }
            run_start = i;
        }
    }
    let mut windows = Vec::new();
    for (start, mut peds) in members.into_iter().enumerate() {
        if peds.len() < settings.min_peds.max(1) {
            continue;
        }
        peds.sort_by_key(|p| p.0);
        windows.push(Window {
            file: file.to_string(),
            start_frame: frames[start],
            ids: peds.iter().map(|p| p.0).collect(),
            tracks: peds.into_iter().map(|p| p.1).collect(),
        });
    }
    windows
}

/// The `.txt` files of `ethucy/<split>/<part>/`, sorted by name.
pub fn split_files(data_dir: &Path, split: &str, part: Split) -> Result<Vec<PathBuf>, DataError> {
    if !ETHUCY_SPLITS.contains(&split) {
        return Err(DataError::UnknownSplit(split.to_string()));
    }
    let dir = data_dir.join("ethucy").join(split).join(part.dir_name());
    let entries = std::fs::read_dir(&dir).map_err(|source| DataError::Io {
        path: dir.clone(),
        source,
    })?;
    let mut files = Vec::new();
    for e in entries {
        let e = e.map_err(|source| DataError::Io {
            path: dir.clone(),
            source,
        })?;
        let p = e.path();
        if p.extension().is_some_and(|x| x == "txt") {
            files.push(p);
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(DataError::Empty { path: dir });
    }
    Ok(files)
}

/// All windows of `ethucy/<split>/<part>/*.txt`, files in name order (loaded in parallel,
/// concatenated in order, so the result does not depend on the thread count).
pub fn load_split_windows(
    data_dir: &Path,
    split: &str,
    part: Split,
    settings: &WindowSettings,
) -> Result<Vec<Window>, DataError> {
    let files = split_files(data_dir, split, part)?;
    let per_file: Vec<Result<Vec<Window>, DataError>> = files
        .par_iter()
        .map(|f| load_windows_file(f, settings))
        .collect();
    let mut out = Vec::new();
    for w in per_file {
        out.extend(w?);
    }
    Ok(out)
}
