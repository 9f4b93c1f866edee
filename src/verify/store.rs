//! `--out DIR`: per-run results written as they finish, so an interrupted check loses
//! nothing (`--resume` continues it) and shards can be merged.
//!
//! Layout:
//! - `DIR/manifest.json`: what was asked (scenarios with their plan hashes and planned
//!   runs, the shard);
//! - `DIR/runs/<scenario file stem>.jsonl`: one [`RunRecord`] per line, in completion order
//!   (a line cut short by an interruption is ignored on resume);
//! - `DIR/result.json`: the reduced check result, once the check finished.

use std::collections::BTreeMap;
use std::fs::{self, File, OpenOptions};
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::runner::{RunRecord, Shard};
use crate::scenario::ScenarioPlan;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Format { path: PathBuf, message: String },
    #[error("{0}")]
    Mismatch(String),
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// The sha256 of a plan's canonical JSON: a changed scenario cannot be resumed or merged.
pub fn plan_hash(plan: &ScenarioPlan) -> String {
    let json = serde_json::to_vec(plan).unwrap_or_default();
    hex::encode(Sha256::digest(&json))
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestScenario {
    pub name: String,
    pub source: String,
    pub plan_hash: String,
    /// Runs this check must run for the scenario (all shards together).
    pub runs_planned: u32,
    pub sequential: bool,
    /// The compiled plan itself, so that `merge` needs no scenario files.
    pub plan: ScenarioPlan,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub crowdspec_version: String,
    pub shard: Option<Shard>,
    pub scenarios: Vec<ManifestScenario>,
}

/// Longest file-name stem written for a scenario (bytes). File systems allow 255 bytes
/// per name; the stem leaves room for a suffix such as `.jsonl` or `.yaml`. A longer
/// name (a sweep over many keys) becomes a readable prefix plus a hash of the full name;
/// the full name is always inside the file.
pub const MAX_STEM_BYTES: usize = 200;
/// Hex digits of the full name's hash in a shortened stem.
const LONG_HASH_HEX: usize = 16;

fn sanitise(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-') {
                c
            } else {
                '_'
            }
        })
        .collect()
}

fn name_hash(name: &str, hex_digits: usize) -> String {
    let h = hex::encode(Sha256::digest(name.as_bytes()));
    h[..hex_digits].to_string()
}

/// `clean` (ASCII) cut so that `clean-HASH` fits [`MAX_STEM_BYTES`], with a longer hash
/// when it had to be cut.
fn bounded(clean: &str, name: &str, short_hash: usize) -> String {
    if clean.len() + 1 + short_hash <= MAX_STEM_BYTES {
        return format!("{clean}-{}", name_hash(name, short_hash));
    }
    let keep = MAX_STEM_BYTES - 1 - LONG_HASH_HEX;
    format!("{}-{}", &clean[..keep], name_hash(name, LONG_HASH_HEX))
}

/// File name of a scenario's records: its name with every character outside
/// `[A-Za-z0-9._-]` replaced by `_`, plus a short hash of the full name (sweep members
/// differ only in their bracketed part); at most [`MAX_STEM_BYTES`] before `.jsonl`.
pub fn records_file(name: &str) -> String {
    format!("{}.jsonl", bounded(&sanitise(name), name, 8))
}

/// A file-name stem for a scenario: the name itself when it is made of `[A-Za-z0-9._-]`
/// only and fits [`MAX_STEM_BYTES`], else [`records_file`]'s sanitised name with its hash.
pub fn file_stem(name: &str) -> String {
    if !name.is_empty()
        && name.len() <= MAX_STEM_BYTES
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
    {
        name.to_string()
    } else {
        bounded(&sanitise(name), name, 8)
    }
}

/// An output directory opened for writing.
pub struct OutDir {
    pub root: PathBuf,
}

impl OutDir {
    /// Create (or, with `resume`, reopen) `root`. Without `resume` an existing manifest is
    /// an error (use `--resume` or another folder), so results are never mixed silently.
    pub fn open(root: &Path, manifest: &Manifest, resume: bool) -> Result<OutDir, StoreError> {
        let mpath = root.join("manifest.json");
        if mpath.exists() {
            if !resume {
                return Err(StoreError::Mismatch(format!(
                    "{} already holds check results: pass --resume to continue them, or choose another --out folder",
                    root.display()
                )));
            }
            let old = read_manifest(root)?;
            if old.shard != manifest.shard {
                return Err(StoreError::Mismatch(format!(
                    "{}: it holds shard {:?}, this check asks for {:?}",
                    root.display(),
                    old.shard.map(|s| s.to_string()),
                    manifest.shard.map(|s| s.to_string())
                )));
            }
            for s in &manifest.scenarios {
                if let Some(o) = old.scenarios.iter().find(|o| o.name == s.name)
                    && o != s
                {
                    return Err(StoreError::Mismatch(format!(
                        "{}: scenario `{}` changed since these results were written (plan hash or run count); start a fresh --out folder",
                        root.display(),
                        s.name
                    )));
                }
            }
        } else if resume && !root.join("runs").exists() {
            // Nothing to resume: a fresh start is the same thing.
        }
        fs::create_dir_all(root.join("runs")).map_err(io(root))?;
        let text = serde_json::to_string_pretty(manifest).unwrap_or_default();
        fs::write(&mpath, text + "\n").map_err(io(&mpath))?;
        Ok(OutDir {
            root: root.to_path_buf(),
        })
    }

    pub fn records_path(&self, scenario: &str) -> PathBuf {
        self.root.join("runs").join(records_file(scenario))
    }

    /// An append-mode writer for one scenario's records.
    pub fn writer(&self, scenario: &str) -> Result<RecordWriter, StoreError> {
        let path = self.records_path(scenario);
        // A previous interruption may have left a partial last line: end it, so the next
        // record starts on its own line (the partial one is skipped when reading).
        let needs_newline = match fs::read(&path) {
            Ok(bytes) => bytes.last().is_some_and(|b| *b != b'\n'),
            Err(_) => false,
        };
        let mut file = OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(io(&path))?;
        if needs_newline {
            file.write_all(b"\n").map_err(io(&path))?;
        }
        Ok(RecordWriter { file, path })
    }

    pub fn write_result(&self, json: &str) -> Result<(), StoreError> {
        let path = self.root.join("result.json");
        fs::write(&path, json).map_err(io(&path))
    }
}

pub struct RecordWriter {
    file: File,
    path: PathBuf,
}

impl RecordWriter {
    /// Append one record and flush it to the OS (one `write` per line).
    pub fn append(&mut self, rec: &RunRecord) -> Result<(), StoreError> {
        let mut line = serde_json::to_string(rec).map_err(|e| StoreError::Format {
            path: self.path.clone(),
            message: e.to_string(),
        })?;
        line.push('\n');
        self.file
            .write_all(line.as_bytes())
            .and_then(|_| self.file.flush())
            .map_err(io(&self.path))
    }
}

pub fn read_manifest(root: &Path) -> Result<Manifest, StoreError> {
    let path = root.join("manifest.json");
    let text = fs::read_to_string(&path).map_err(io(&path))?;
    serde_json::from_str(&text).map_err(|e| StoreError::Format {
        path,
        message: e.to_string(),
    })
}

/// Read a scenario's records from `root` (keyed by run; a run written twice keeps its first
/// record; an unparsable line is skipped only when it is the last one, an interrupted write).
pub fn read_records(root: &Path, scenario: &str) -> Result<BTreeMap<u32, RunRecord>, StoreError> {
    let path = root.join("runs").join(records_file(scenario));
    let mut out = BTreeMap::new();
    let file = match File::open(&path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(out),
        Err(e) => return Err(io(&path)(e)),
    };
    let lines: Vec<String> = BufReader::new(file)
        .lines()
        .collect::<Result<_, _>>()
        .map_err(io(&path))?;
    let last = lines.len().saturating_sub(1);
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<RunRecord>(line) {
            Ok(rec) => {
                if rec.scenario == scenario {
                    out.entry(rec.run).or_insert(rec);
                }
            }
            // A cut-off line: the last one, or one that a resume closed with a newline.
            Err(e) if i == last || e.is_eof() => {}
            Err(e) => {
                return Err(StoreError::Format {
                    path,
                    message: format!("line {}: {e}", i + 1),
                });
            }
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn record_files_are_distinct_for_sweep_members() {
        let a = records_file("paper/table1[constraint=hard]");
        let b = records_file("paper/table1[constraint=cbf]");
        assert_ne!(a, b);
        assert!(a.starts_with("paper_table1_constraint_hard_-"));
    }

    #[test]
    fn short_names_keep_their_file_names() {
        // the names golden results and record folders already use do not move
        assert_eq!(file_stem("crossing"), "crossing");
        let h = hex::encode(&Sha256::digest(b"s[a=1]")[..4]);
        assert_eq!(file_stem("s[a=1]"), format!("s_a_1_-{h}"));
        assert_eq!(records_file("s[a=1]"), format!("s_a_1_-{h}.jsonl"));
    }

    #[test]
    fn long_sweep_member_names_are_bounded_and_distinct() {
        let member = |v: &str| {
            let keys: Vec<String> = (0..40)
                .map(|k| format!("pedestrian.p{k}.speed={v}"))
                .collect();
            format!("crowd[{}]", keys.join(","))
        };
        let (a, b) = (member("1.2 m/s"), member("1.3 m/s"));
        assert!(a.len() > 1000);
        for name in [&a, &b] {
            let stem = file_stem(name);
            assert_eq!(stem.len(), MAX_STEM_BYTES, "{stem}");
            assert!(stem.starts_with("crowd_pedestrian.p0.speed_1."), "{stem}");
            assert!(records_file(name).len() <= MAX_STEM_BYTES + ".jsonl".len());
        }
        // the members differ only past the cut: the hash tells them apart
        assert_ne!(file_stem(&a), file_stem(&b));
        assert_ne!(records_file(&a), records_file(&b));
        // a plain name that is too long is shortened too
        let plain = "x".repeat(300);
        assert_eq!(file_stem(&plain).len(), MAX_STEM_BYTES);
    }

    #[test]
    fn a_long_name_round_trips_through_a_real_folder() {
        let dir = tempfile::tempdir().unwrap();
        let name = format!(
            "s[{}]",
            (0..60)
                .map(|i| format!("k{i}=v{i}"))
                .collect::<Vec<_>>()
                .join(",")
        );
        let path = dir.path().join(records_file(&name));
        std::fs::write(&path, "x").expect("a bounded name can be created");
        assert!(path.is_file());
    }
}
