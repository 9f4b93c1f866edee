//! `crowdspec fmt` and `crowdspec compile`.
use std::io::IsTerminal;
use std::path::PathBuf;

use super::{CliError, CliResult, ColorChoice, EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, GlobalArgs};
use crate::lang::{self, CompileOptions, Diagnostics};

#[derive(Debug, clap::Args)]
pub struct FmtArgs {
    /// Exit 1 (and list the files) when a file is not in canonical form; write nothing.
    #[arg(long)]
    pub check: bool,
    /// Rewrite the files in place instead of printing them.
    #[arg(long, conflicts_with = "check")]
    pub write: bool,
    pub files: Vec<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Emit {
    Json,
    Yaml,
}

#[derive(Debug, clap::Args)]
pub struct CompileArgs {
    pub file: PathBuf,
    #[arg(long, default_value = "json")]
    pub emit: Emit,
}

/// Whether diagnostics on stderr get colour.
pub fn stderr_color(g: &GlobalArgs) -> bool {
    match g.color {
        ColorChoice::Always => true,
        ColorChoice::Never => false,
        ColorChoice::Auto => {
            std::io::stderr().is_terminal() && std::env::var_os("NO_COLOR").is_none()
        }
    }
}

fn print_diags(g: &GlobalArgs, d: &Diagnostics) {
    eprint!("{}", d.render(stderr_color(g)));
    let n = d.len();
    eprintln!("error: {n} error{} found", if n == 1 { "" } else { "s" });
}

pub fn run_fmt(g: &GlobalArgs, a: FmtArgs) -> CliResult {
    if a.files.is_empty() {
        return Err(CliError::bad_input("fmt: give at least one .crowd file"));
    }
    let mut code = EXIT_OK;
    let mut unformatted = Vec::new();
    for f in &a.files {
        let name = f.to_string_lossy().into_owned();
        let bytes = std::fs::read(f)
            .map_err(|e| CliError::bad_input(format!("cannot read `{name}`: {e}")))?;
        let text = match lang::decode(&name, &bytes) {
            Ok(t) => t,
            Err(d) => {
                print_diags(g, &d);
                code = EXIT_BAD_INPUT;
                continue;
            }
        };
        let formatted = match lang::parse_str(&name, &text) {
            Ok(ast) => lang::format::format_file(&ast),
            Err(d) => {
                print_diags(g, &d);
                code = EXIT_BAD_INPUT;
                continue;
            }
        };
        if a.check {
            if formatted != text {
                unformatted.push(name);
            }
        } else if a.write {
            if formatted != text {
                std::fs::write(f, &formatted)
                    .map_err(|e| CliError::internal(format!("cannot write `{name}`: {e}")))?;
            }
        } else {
            print!("{formatted}");
        }
    }
    if code != EXIT_OK {
        return Ok(code);
    }
    if !unformatted.is_empty() {
        for n in &unformatted {
            println!("not formatted: {n}");
        }
        eprintln!("run `crowdspec fmt --write FILES` to format them");
        return Ok(EXIT_FAILED);
    }
    Ok(EXIT_OK)
}

pub fn run_compile(g: &GlobalArgs, a: CompileArgs) -> CliResult {
    let opts = CompileOptions {
        data_dir: g.data_dir.clone(),
    };
    let compiled = match lang::compile_file(&a.file, &opts) {
        Ok(c) => c,
        Err(d) => {
            print_diags(g, &d);
            return Ok(EXIT_BAD_INPUT);
        }
    };
    let out = match a.emit {
        Emit::Json => {
            serde_json::to_string_pretty(&compiled)
                .map_err(|e| CliError::internal(e.to_string()))?
                + "\n"
        }
        Emit::Yaml => {
            serde_yaml_ng::to_string(&compiled).map_err(|e| CliError::internal(e.to_string()))?
        }
    };
    print!("{out}");
    Ok(EXIT_OK)
}
