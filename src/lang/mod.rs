//! The scenario language: text to a typed, fully resolved [`ScenarioPlan`].
//!
//! Pipeline: [`lexer`] (nom over `nom_locate` spans) -> [`parser`] (generic entry tree
//! with spans, error recovery, bounded nesting) -> composition in [`compile`] (imports,
//! `extends` with explicit overrides, sweeps) -> [`check`] (the schema: units,
//! ranges, references, minimum runs) -> [`ScenarioPlan`]s. [`format`] prints the
//! canonical form. Errors are data ([`Diagnostics`]), rendered by codespan-reporting
//! only at the edge. The language is specified in `spec/language.md`.
//!
//! ```
//! use crowdspec::lang::{CompileOptions, compile_str};
//! use crowdspec::scenario::ConstraintSpec;
//!
//! let text = r#"crowdspec 1
//! scenario hallway {
//!   world {
//!     corridor { length 10 m; width 3 m }
//!   }
//!   robot {
//!     start (1 m, 0 m)
//!     goal (9 m, 0 m)
//!   }
//!   planner { constraint chance(5 percent) }
//!   runs 100
//!   expect collision below 5 percent
//! }
//! "#;
//! let compiled = compile_str("hallway.crowd", text, &CompileOptions::default())?;
//! let plan = &compiled.scenarios[0];
//! assert_eq!(plan.planner.constraint, ConstraintSpec::Chance { delta: 0.05 });
//! assert_eq!(plan.world.dt_s, 0.4); // the default
//!
//! // errors are data, rendered only when asked
//! let bad = text.replace("width 3 m", "width 3");
//! let diagnostics = compile_str("hallway.crowd", &bad, &CompileOptions::default()).unwrap_err();
//! assert_eq!(diagnostics.data[0].message, "`width` needs a unit: it is a length (m)");
//! assert_eq!((diagnostics.data[0].line, diagnostics.data[0].column), (4, 35));
//! assert!(diagnostics.render(false).contains("hint: write `3 m`"));
//! # Ok::<(), crowdspec::lang::Diagnostics>(())
//! ```

pub mod ast;
pub mod bench;
pub mod check;
pub mod codes;
pub mod compile;
pub mod diagnostic;
pub mod format;
pub mod lexer;
pub mod parser;
pub mod units;

use std::path::PathBuf;

use serde::Serialize;

pub use codes::Code;
pub use diagnostic::{Diagnostic, Diagnostics, FileId, Label, SourceFile, SourceMap};

use crate::scenario::ScenarioPlan;

/// Options for compiling.
#[derive(Debug, Clone, Default)]
pub struct CompileOptions {
    /// The folder holding `ethucy/` and `hermes/` (`--data-dir` / `CROWDSPEC_DATA`).
    pub data_dir: Option<PathBuf>,
}

/// The compiled scenarios of one file.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Compiled {
    pub language_version: u32,
    /// SHA-256 (hex) of the compact JSON of `scenarios`.
    pub content_hash: String,
    pub scenarios: Vec<ScenarioPlan>,
}

impl Compiled {
    pub fn new(scenarios: Vec<ScenarioPlan>) -> Self {
        use sha2::{Digest, Sha256};
        let json = serde_json::to_string(&scenarios).unwrap_or_default();
        let hash = hex::encode(Sha256::digest(json.as_bytes()));
        Compiled {
            language_version: crate::scenario::LANGUAGE_VERSION,
            content_hash: hash,
            scenarios,
        }
    }
}

/// Compile the file at `path` (imports and paths resolve relative to it).
pub fn compile_file(
    path: &std::path::Path,
    opts: &CompileOptions,
) -> Result<Compiled, Diagnostics> {
    compile::compile_root(compile::Root::File(path), opts)
}

/// Compile in-memory text named `name`; imports resolve relative to the working directory.
pub fn compile_str(name: &str, text: &str, opts: &CompileOptions) -> Result<Compiled, Diagnostics> {
    compile::compile_root(compile::Root::Text(name, text), opts)
}

/// Parse `text` into its syntax tree.
pub fn parse_str(name: &str, text: &str) -> Result<ast::File, Diagnostics> {
    let mut map = SourceMap::default();
    let id = map.add(SourceFile::new(name, None, text.to_string()));
    let (f, errs) = parser::parse(id, text);
    if errs.is_empty() {
        Ok(f)
    } else {
        Err(Diagnostics::from_reports(errs, &map))
    }
}

/// The canonical form of `text` (which must parse).
pub fn format_str(text: &str) -> Result<String, Diagnostics> {
    parse_str("<input>", text).map(|f| format::format_file(&f))
}

/// Bytes to text: non-UTF-8 input is an error located at the first bad byte.
pub fn decode(name: &str, bytes: &[u8]) -> Result<String, Diagnostics> {
    match std::str::from_utf8(bytes) {
        Ok(s) => Ok(s.to_string()),
        Err(e) => {
            let at = e.valid_up_to();
            let lossy = String::from_utf8_lossy(bytes).into_owned();
            // offset in the lossy text of the first bad byte equals `at` (valid prefix)
            let mut map = SourceMap::default();
            let id = map.add(SourceFile::new(name, None, lossy));
            let r = diagnostic::Report::new(
                Code::NotUtf8,
                id,
                at..at + 1,
                "the file is not valid UTF-8 text",
            )
            .hint(format!(
                "byte {at} starts an invalid UTF-8 sequence; is this a binary file?"
            ));
            Err(Diagnostics::from_reports(vec![r], &map))
        }
    }
}
