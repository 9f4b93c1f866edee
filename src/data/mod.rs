//! Trajectory data: ETH/UCY (Social-GAN layout), HERMES corridor files and generic
//! `frame id x y` text files, all turned into a [`Scene`] of [`Track`]s on a fixed time grid.
//!
//! Every loader validates its input: a malformed line is an error naming the file and the
//! line; NaN / infinite coordinates, a duplicate `(frame, id)` row, frames that go backwards
//! and gaps inside a track are reported as errors, never silently kept or dropped.
//!
//! The data directory (the folder holding `ethucy/` and `hermes/`) comes from `--data-dir`
//! or `CROWDSPEC_DATA`; see [`resolve_data_dir`].

use std::collections::{BTreeMap, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};

pub mod fetch;
pub mod windows;

pub use windows::{
    ETHUCY_SCENES, ETHUCY_SPLITS, OBS_LEN, PRED_LEN, SEQ_LEN, Split, Window, WindowSettings,
    load_split_windows, load_windows_file, scene_of, scene_of_file, scene_windows,
};

/// Time between rows of the ETH/UCY files (the literature's value, also for `eth`).
pub const ETHUCY_DT_S: f64 = 0.4;
/// Frame-id increment between consecutive ETH/UCY rows.
pub const ETHUCY_FRAME_STEP: i64 = 10;
/// HERMES frame rate.
pub const HERMES_FPS: f64 = 16.0;
/// HERMES coordinates are centimetres.
pub const HERMES_UNIT_M: f64 = 0.01;

/// One pedestrian on the scene's time grid: `positions[j]` is the position (metres) at
/// step `start_step + j`, i.e. at time `(start_step + j) * dt_s` from the scene start.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    pub id: u64,
    pub start_step: usize,
    pub positions: Vec<[f64; 2]>,
}

impl Track {
    /// One past the last step this track is present.
    pub fn end_step(&self) -> usize {
        self.start_step + self.positions.len()
    }
    /// Position at global step `step`, if the track is present then.
    pub fn at(&self, step: usize) -> Option<[f64; 2]> {
        step.checked_sub(self.start_step)
            .and_then(|j| self.positions.get(j).copied())
    }
}

/// A recorded scene: tracks on a grid of `dt_s`, sorted by `start_step` then `id`.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    pub name: String,
    pub dt_s: f64,
    pub tracks: Vec<Track>,
}

impl Scene {
    /// Number of grid steps spanned by the scene (one past the last step of any track).
    pub fn num_steps(&self) -> usize {
        self.tracks.iter().map(Track::end_step).max().unwrap_or(0)
    }

    /// Times of the first and last position of any track (0, 0 when empty).
    pub fn time_range_s(&self) -> (f64, f64) {
        let tracks = self.tracks.iter().filter(|t| !t.positions.is_empty());
        let first = tracks.clone().map(|t| t.start_step).min().unwrap_or(0);
        let last = tracks.map(|t| t.end_step() - 1).max().unwrap_or(first);
        (first as f64 * self.dt_s, last as f64 * self.dt_s)
    }
}

/// Load a replay's recording. `data_dir` is needed for ETH/UCY and HERMES sources; a
/// generic file's path is as compiled (resolved against its scenario file).
pub fn load_source(
    src: &crate::scenario::DatasetSource,
    data_dir: Option<&Path>,
) -> Result<Scene, DataError> {
    use crate::scenario::DatasetSource;
    let dir =
        || data_dir.ok_or_else(|| DataError::Settings("no data directory is set".to_string()));
    match src {
        DatasetSource::EthUcy { file, .. } => load_ethucy_raw(dir()?, file),
        DatasetSource::Hermes { file } => load_hermes(dir()?, file),
        DatasetSource::Generic { path, dt_s, unit_m } => {
            load_generic(Path::new(path), *dt_s, *unit_m)
        }
    }
}

/// What went wrong reading trajectory data.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error(
        "no data directory: pass --data-dir DIR or set CROWDSPEC_DATA to the folder holding \
         `ethucy/` and `hermes/` (in this project: ../shared/data); users with internet can \
         run `crowdspec data fetch --out DIR` to download ETH/UCY"
    )]
    NoDataDir,
    #[error(
        "data directory {path} does not exist or holds neither `ethucy/` nor `hermes/`; \
         point --data-dir / CROWDSPEC_DATA at the folder holding them, or run \
         `crowdspec data fetch --out DIR`"
    )]
    BadDataDir { path: PathBuf },
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}:{line}: {kind}")]
    Line {
        path: PathBuf,
        line: usize,
        kind: LineErrorKind,
    },
    #[error("{path}: pedestrian {id}: {kind}")]
    Track {
        path: PathBuf,
        id: u64,
        kind: TrackErrorKind,
    },
    #[error("{path}: no rows")]
    Empty { path: PathBuf },
    #[error("unknown split `{0}` (expected one of eth, hotel, univ, zara1, zara2)")]
    UnknownSplit(String),
    #[error("invalid setting: {0}")]
    Settings(String),
    #[error("{0}")]
    Fetch(String),
}

/// Problems on a single line.
#[derive(Debug, Clone, PartialEq)]
pub enum LineErrorKind {
    /// Wrong number of fields.
    FieldCount { expected: usize, found: usize },
    /// A field that is not a number.
    NotANumber { field: &'static str, text: String },
    /// A NaN or infinite coordinate.
    NonFinite { field: &'static str },
    /// A frame id that is not a whole number.
    FractionalFrame { text: String },
    /// A negative or fractional pedestrian id.
    BadId { text: String },
    /// The frame is smaller than on the previous line (rows must be sorted by frame).
    NonMonotoneFrame { frame: i64, previous: i64 },
    /// The same `(frame, id)` pair was already seen.
    Duplicate {
        frame: i64,
        id: u64,
        first_line: usize,
    },
    /// A frame off the file's frame grid.
    OffGrid { frame: i64, step: i64 },
}

impl fmt::Display for LineErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LineErrorKind::FieldCount { expected, found } => {
                write!(f, "expected {expected} fields, found {found}")
            }
            LineErrorKind::NotANumber { field, text } => {
                write!(f, "field `{field}` is not a number: `{text}`")
            }
            LineErrorKind::NonFinite { field } => write!(f, "field `{field}` is NaN or infinite"),
            LineErrorKind::FractionalFrame { text } => {
                write!(f, "frame `{text}` is not a whole number")
            }
            LineErrorKind::BadId { text } => {
                write!(
                    f,
                    "pedestrian id `{text}` is not a non-negative whole number"
                )
            }
            LineErrorKind::NonMonotoneFrame { frame, previous } => write!(
                f,
                "frame {frame} comes after frame {previous}: rows must be sorted by frame"
            ),
            LineErrorKind::Duplicate {
                frame,
                id,
                first_line,
            } => write!(
                f,
                "duplicate row for frame {frame}, pedestrian {id} (first on line {first_line})"
            ),
            LineErrorKind::OffGrid { frame, step } => {
                write!(f, "frame {frame} is not on the grid of step {step}")
            }
        }
    }
}

/// Problems with a whole track.
#[derive(Debug, Clone, PartialEq)]
pub enum TrackErrorKind {
    /// Frames missing inside the track.
    Gap { after_frame: i64, next_frame: i64 },
}

impl fmt::Display for TrackErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TrackErrorKind::Gap {
                after_frame,
                next_frame,
            } => write!(
                f,
                "gap in the track between frames {after_frame} and {next_frame}"
            ),
        }
    }
}

/// One parsed row: `(frame, id, x, y)` plus its 1-based line number.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Row {
    pub frame: i64,
    pub id: u64,
    pub x: f64,
    pub y: f64,
    pub line: usize,
}

/// Column layout of a text file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// `frame id x y` (ETH/UCY, generic); rows sorted by frame.
    FrameIdXY,
    /// `id frame x y z` (HERMES); rows sorted by id, then frame.
    IdFrameXYZ,
}

fn parse_f64(text: &str, field: &'static str) -> Result<f64, LineErrorKind> {
    let v: f64 = text.parse().map_err(|_| LineErrorKind::NotANumber {
        field,
        text: text.to_string(),
    })?;
    if !v.is_finite() {
        return Err(LineErrorKind::NonFinite { field });
    }
    Ok(v)
}

fn parse_frame(text: &str) -> Result<i64, LineErrorKind> {
    let v = parse_f64(text, "frame")?;
    if v.fract() != 0.0 || v.abs() > 9.0e15 {
        return Err(LineErrorKind::FractionalFrame {
            text: text.to_string(),
        });
    }
    Ok(v as i64)
}

fn parse_id(text: &str) -> Result<u64, LineErrorKind> {
    let v = parse_f64(text, "id").map_err(|_| LineErrorKind::BadId {
        text: text.to_string(),
    })?;
    if v < 0.0 || v.fract() != 0.0 || v > 9.0e15 {
        return Err(LineErrorKind::BadId {
            text: text.to_string(),
        });
    }
    Ok(v as u64)
}

/// Parse and validate rows of `text` (the contents of `path`, used in messages).
///
/// Checks: field count, numbers, finite coordinates, whole frames and ids, no duplicate
/// `(frame, id)`, and frame order (sorted by frame for [`Layout::FrameIdXY`], by frame within
/// each id for [`Layout::IdFrameXYZ`]). Blank lines and lines starting with `#` are skipped.
pub fn parse_rows(path: &Path, text: &str, layout: Layout) -> Result<Vec<Row>, DataError> {
    let mut rows = Vec::new();
    let mut order = RowOrder::default();
    let err = |line: usize, kind: LineErrorKind| DataError::Line {
        path: path.to_path_buf(),
        line,
        kind,
    };
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let trimmed = raw.trim();
        if trimmed.is_empty() || trimmed.starts_with('#') {
            continue;
        }
        let row = parse_row(trimmed, line, layout).map_err(|k| err(line, k))?;
        order.admit(&row, layout).map_err(|k| err(line, k))?;
        rows.push(row);
    }
    if rows.is_empty() {
        return Err(DataError::Empty {
            path: path.to_path_buf(),
        });
    }
    Ok(rows)
}

/// The row of the non-blank line `trimmed` (numbered `line`) in `layout`: field count,
/// numbers, finite coordinates, whole frame and id (a HERMES `z` is checked and dropped).
fn parse_row(trimmed: &str, line: usize, layout: Layout) -> Result<Row, LineErrorKind> {
    let fields: Vec<&str> = trimmed.split_whitespace().collect();
    let expected = match layout {
        Layout::FrameIdXY => 4,
        Layout::IdFrameXYZ => 5,
    };
    if fields.len() != expected {
        return Err(LineErrorKind::FieldCount {
            expected,
            found: fields.len(),
        });
    }
    let (frame_t, id_t) = match layout {
        Layout::FrameIdXY => (fields[0], fields[1]),
        Layout::IdFrameXYZ => (fields[1], fields[0]),
    };
    let frame = parse_frame(frame_t)?;
    let id = parse_id(id_t)?;
    let x = parse_f64(fields[2], "x")?;
    let y = parse_f64(fields[3], "y")?;
    if layout == Layout::IdFrameXYZ {
        parse_f64(fields[4], "z")?;
    }
    Ok(Row {
        frame,
        id,
        x,
        y,
        line,
    })
}

/// What [`parse_rows`] remembers of the rows before the current one, to check their order.
#[derive(Default)]
struct RowOrder {
    /// Line of the first row of each `(frame, id)`.
    seen: BTreeMap<(i64, u64), usize>,
    /// Frame of the previous row ([`Layout::FrameIdXY`]).
    prev_frame: Option<i64>,
    /// Frame of each id's previous row ([`Layout::IdFrameXYZ`]).
    prev_frame_of: BTreeMap<u64, i64>,
}

impl RowOrder {
    /// Check that `row` keeps the frame order of `layout` and repeats no `(frame, id)`, and
    /// remember it.
    fn admit(&mut self, row: &Row, layout: Layout) -> Result<(), LineErrorKind> {
        let (frame, id) = (row.frame, row.id);
        match layout {
            Layout::FrameIdXY => {
                if let Some(p) = self.prev_frame
                    && frame < p
                {
                    return Err(LineErrorKind::NonMonotoneFrame { frame, previous: p });
                }
                self.prev_frame = Some(frame);
            }
            Layout::IdFrameXYZ => {
                if let Some(&p) = self.prev_frame_of.get(&id)
                    && frame < p
                {
                    return Err(LineErrorKind::NonMonotoneFrame { frame, previous: p });
                }
                self.prev_frame_of.insert(id, frame);
            }
        }
        if let Some(&first_line) = self.seen.get(&(frame, id)) {
            return Err(LineErrorKind::Duplicate {
                frame,
                id,
                first_line,
            });
        }
        self.seen.insert((frame, id), row.line);
        Ok(())
    }
}

/// Read a file to a string, mapping the I/O error to one naming the file.
pub fn read_text(path: &Path) -> Result<String, DataError> {
    std::fs::read_to_string(path).map_err(|source| DataError::Io {
        path: path.to_path_buf(),
        source,
    })
}

fn gcd(a: i64, b: i64) -> i64 {
    if b == 0 { a.abs() } else { gcd(b, a % b) }
}

/// Group rows into tracks on a frame grid of `frame_step` (`None`: the gcd of all frame
/// differences). Positions are multiplied by `unit_m`. A gap inside a track is an error.
pub fn rows_to_scene(
    path: &Path,
    name: &str,
    rows: &[Row],
    frame_step: Option<i64>,
    dt_s: f64,
    unit_m: f64,
) -> Result<Scene, DataError> {
    let first = rows.iter().map(|r| r.frame).min().unwrap_or(0);
    let step = match frame_step {
        Some(s) => s,
        None => {
            let g = rows.iter().fold(0, |g, r| gcd(g, r.frame - first));
            if g == 0 { 1 } else { g }
        }
    };
    let mut by_id: BTreeMap<u64, Vec<&Row>> = BTreeMap::new();
    for r in rows {
        if (r.frame - first) % step != 0 {
            return Err(DataError::Line {
                path: path.to_path_buf(),
                line: r.line,
                kind: LineErrorKind::OffGrid {
                    frame: r.frame,
                    step,
                },
            });
        }
        by_id.entry(r.id).or_default().push(r);
    }
    let mut tracks = Vec::with_capacity(by_id.len());
    for (id, mut rs) in by_id {
        rs.sort_by_key(|r| r.frame);
        for w in rs.windows(2) {
            if w[1].frame - w[0].frame != step {
                return Err(DataError::Track {
                    path: path.to_path_buf(),
                    id,
                    kind: TrackErrorKind::Gap {
                        after_frame: w[0].frame,
                        next_frame: w[1].frame,
                    },
                });
            }
        }
        tracks.push(Track {
            id,
            start_step: ((rs[0].frame - first) / step) as usize,
            positions: rs.iter().map(|r| [r.x * unit_m, r.y * unit_m]).collect(),
        });
    }
    tracks.sort_by_key(|t| (t.start_step, t.id));
    Ok(Scene {
        name: name.to_string(),
        dt_s,
        tracks,
    })
}

/// The data directory: `flag`, else `CROWDSPEC_DATA`, else an error saying how to get it.
/// The folder must exist and hold `ethucy/` or `hermes/`.
pub fn resolve_data_dir(flag: Option<&Path>) -> Result<PathBuf, DataError> {
    let dir = match flag {
        Some(p) => p.to_path_buf(),
        None => match std::env::var_os("CROWDSPEC_DATA") {
            Some(v) if !v.is_empty() => PathBuf::from(v),
            _ => return Err(DataError::NoDataDir),
        },
    };
    if dir.join("ethucy").is_dir() || dir.join("hermes").is_dir() {
        Ok(dir)
    } else {
        Err(DataError::BadDataDir { path: dir })
    }
}

fn file_stem(file: &str) -> &str {
    file.strip_suffix(".txt").unwrap_or(file)
}

/// One of the eight full ETH/UCY files, `ethucy/raw/all_data/<file>.txt` (`file` with or
/// without `.txt`, e.g. `biwi_eth`, `students003`), on the 0.4 s grid in metres.
///
/// Caveat: `biwi_eth` rows are really about 0.667 s apart (see the data's SOURCE.md); like the
/// forecasting literature we still read it as 0.4 s.
pub fn load_ethucy_raw(data_dir: &Path, file: &str) -> Result<Scene, DataError> {
    let stem = file_stem(file);
    let path = data_dir
        .join("ethucy")
        .join("raw")
        .join("all_data")
        .join(format!("{stem}.txt"));
    load_ethucy_file(&path)
}

/// Any file in the ETH/UCY format (`frame id x y`, metres, frame step 10 = 0.4 s).
pub fn load_ethucy_file(path: &Path) -> Result<Scene, DataError> {
    let text = read_text(path)?;
    let rows = parse_rows(path, &text, Layout::FrameIdXY)?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    rows_to_scene(
        path,
        &name,
        &rows,
        Some(ETHUCY_FRAME_STEP),
        ETHUCY_DT_S,
        1.0,
    )
}

/// A HERMES corridor file `hermes/<file>.txt` (`ID FRAME X Y Z`, centimetres, 16 fps),
/// converted to metres and resampled to 0.4 s by linear interpolation.
///
/// Grid step `k` is time `k * 0.4 s` after frame 0 (frame `6.4 k`); a track holds every grid
/// time inside its recorded frame range. Tracks shorter than one grid step are dropped.
pub fn load_hermes(data_dir: &Path, file: &str) -> Result<Scene, DataError> {
    let stem = file_stem(file);
    let path = data_dir.join("hermes").join(format!("{stem}.txt"));
    let text = read_text(&path)?;
    let rows = parse_rows(&path, &text, Layout::IdFrameXYZ)?;
    let dt_s = ETHUCY_DT_S;
    let frames_per_step = HERMES_FPS * dt_s;
    let mut by_id: BTreeMap<u64, Vec<&Row>> = BTreeMap::new();
    for r in &rows {
        by_id.entry(r.id).or_default().push(r);
    }
    let mut tracks = Vec::new();
    for (id, rs) in by_id {
        // rows per id are sorted and unique (checked by parse_rows); gaps are allowed by
        // interpolation only up to one grid step.
        for w in rs.windows(2) {
            if (w[1].frame - w[0].frame) as f64 > frames_per_step {
                return Err(DataError::Track {
                    path: path.clone(),
                    id,
                    kind: TrackErrorKind::Gap {
                        after_frame: w[0].frame,
                        next_frame: w[1].frame,
                    },
                });
            }
        }
        let f0 = rs[0].frame as f64;
        let f1 = rs[rs.len() - 1].frame as f64;
        let k0 = (f0 / frames_per_step - 1e-9).ceil().max(0.0) as usize;
        let k1 = (f1 / frames_per_step + 1e-9).floor() as usize;
        if k1 < k0 {
            continue;
        }
        let mut positions = Vec::with_capacity(k1 - k0 + 1);
        let mut j = 0;
        for k in k0..=k1 {
            let f = k as f64 * frames_per_step;
            while j + 1 < rs.len() - 1 && (rs[j + 1].frame as f64) < f {
                j += 1;
            }
            let (a, b) = if rs.len() == 1 {
                (rs[0], rs[0])
            } else {
                (rs[j], rs[(j + 1).min(rs.len() - 1)])
            };
            let span = (b.frame - a.frame) as f64;
            let t = if span > 0.0 {
                ((f - a.frame as f64) / span).clamp(0.0, 1.0)
            } else {
                0.0
            };
            positions.push([
                (a.x + t * (b.x - a.x)) * HERMES_UNIT_M,
                (a.y + t * (b.y - a.y)) * HERMES_UNIT_M,
            ]);
        }
        tracks.push(Track {
            id,
            start_step: k0,
            positions,
        });
    }
    tracks.sort_by_key(|t| (t.start_step, t.id));
    Ok(Scene {
        name: stem.to_string(),
        dt_s,
        tracks,
    })
}

/// A generic `frame id x y` file (whitespace separated, sorted by frame). The frame grid is
/// the greatest common divisor of the frame differences; `dt_s` is the time of one grid step
/// and `unit_m` the length of one coordinate unit in metres (1 for metres, 0.01 for cm).
pub fn load_generic(path: &Path, dt_s: f64, unit_m: f64) -> Result<Scene, DataError> {
    if !(dt_s.is_finite() && dt_s > 0.0) {
        return Err(DataError::Settings(format!(
            "dt_s must be positive and finite, got {dt_s}"
        )));
    }
    if !(unit_m.is_finite() && unit_m > 0.0) {
        return Err(DataError::Settings(format!(
            "unit_m must be positive and finite, got {unit_m}"
        )));
    }
    let text = read_text(path)?;
    let rows = parse_rows(path, &text, Layout::FrameIdXY)?;
    let name = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    rows_to_scene(path, &name, &rows, None, dt_s, unit_m)
}

/// Distinct ids of a scene (for checks in tests and tools).
pub fn track_ids(scene: &Scene) -> HashSet<u64> {
    scene.tracks.iter().map(|t| t.id).collect()
}
