//! Every file-system read of the checker: data files and recordings, model folders and
//! their `model.json`, and paths shown in messages.

use super::*;

impl<'a> Checker<'a> {
    /// The recording a replay reads (from the data directory, or a generic file).
    pub(super) fn recording(
        &self,
        src: &DatasetSource,
    ) -> Result<crate::data::Scene, crate::data::DataError> {
        crate::data::load_source(src, self.opts.data_dir.as_deref())
    }

    pub(super) fn data_file(&mut self, v: &Value, rel: &str) -> Option<()> {
        match &self.opts.data_dir {
            None => {
                self.err_hint(Code::Data, v.span, format!("this scenario replays data (`{rel}`) but no data directory is set"), "pass `--data-dir DIR` or set `CROWDSPEC_DATA=DIR` (the folder holding `ethucy/` and `hermes/`)");
                None
            }
            Some(d) => {
                if !d.is_dir() {
                    self.err_hint(Code::Data, v.span, format!("data directory `{}` does not exist", d.display()), "pass `--data-dir DIR` or set `CROWDSPEC_DATA=DIR` (the folder holding `ethucy/` and `hermes/`)");
                    return None;
                }
                let p = d.join(rel);
                if !p.is_file() {
                    self.err_hint(Code::Data, v.span, format!("data file `{rel}` not found in the data directory `{}`", d.display()), "check the name, or point `--data-dir` / `CROWDSPEC_DATA` at the folder holding `ethucy/` and `hermes/`");
                    return None;
                }
                Some(())
            }
        }
    }

    /// Directory of the file a span lies in (the working directory for in-memory text).
    pub(super) fn dir_of(&self, span: Span) -> PathBuf {
        self.sources
            .get(span.file)
            .path
            .as_ref()
            .and_then(|p| p.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from("."))
    }

    /// `rel` relative to the directory of the file naming it, then each parent.
    pub(super) fn find_upwards(&self, span: Span, rel: &str) -> Option<PathBuf> {
        let p = Path::new(rel);
        if p.is_absolute() {
            return p.is_dir().then(|| p.to_path_buf());
        }
        let start = self.dir_of(span);
        let start = std::path::absolute(&start).unwrap_or(start);
        let mut dir: Option<&Path> = Some(&start);
        while let Some(d) = dir {
            let c = d.join(p);
            if c.is_dir() {
                return Some(c);
            }
            dir = d.parent();
        }
        None
    }
}

/// The `split` a trained ensemble's `model.json` names (`None` when it cannot be read: loading
/// the model reports that when the scenario runs).
pub(super) fn model_split(model_dir: &str) -> Option<String> {
    crate::predict::ensemble::ModelMeta::read(Path::new(model_dir))
        .ok()
        .map(|m| m.split)
}

/// A path relative to the working directory when it lies under it.
pub fn display_path(p: &Path) -> String {
    let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let abs = normalize(&abs);
    if let Ok(cwd) = std::env::current_dir()
        && let Ok(rel) = abs.strip_prefix(normalize(&cwd))
    {
        let s = rel.to_string_lossy().replace('\\', "/");
        return if s.is_empty() { ".".into() } else { s };
    }
    abs.to_string_lossy().into_owned()
}

pub(super) fn normalize(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            std::path::Component::ParentDir => {
                out.pop();
            }
            std::path::Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}
