//! `crowdspec fmt`, `crowdspec compile` and `crowdspec lsp`.
use std::path::PathBuf;

use super::{CliError, CliResult, EXIT_BAD_INPUT, EXIT_FAILED, EXIT_OK, GlobalArgs, stderr_color};
use crate::lang::{self, CompileOptions, Diagnostics};

#[derive(Debug, clap::Args)]
pub struct FmtArgs {
    /// Exit 1 (and list the files) when a file is not in canonical form; write nothing.
    #[arg(long)]
    pub check: bool,
    /// Rewrite the files in place instead of printing them (not for `-`, standard input).
    #[arg(long, conflicts_with = "check")]
    pub write: bool,
    /// Scenario files or folders (every `.crowd` file below, recursively); `-` reads standard input.
    pub files: Vec<PathBuf>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Emit {
    Json,
    Yaml,
}

#[derive(Debug, clap::Args)]
pub struct CompileArgs {
    /// The scenario file; `-` reads standard input (imports then resolve against the working directory).
    pub file: PathBuf,
    #[arg(long, default_value = "json")]
    pub emit: Emit,
}

fn print_diags(g: &GlobalArgs, d: &Diagnostics) {
    eprint!("{}", d.render(stderr_color(g)));
    let n = d.len();
    eprintln!("error: {n} error{} found", if n == 1 { "" } else { "s" });
    eprintln!("{}", explain_note(d));
}

/// The closing line after diagnostics: how to read the longer explanation of their codes.
pub fn explain_note(d: &Diagnostics) -> String {
    let first = d.iter().next().map_or("E0001", |x| x.code.as_str());
    format!("for more about an error, try `crowdspec explain {first}`")
}

#[derive(Debug, clap::Args)]
pub struct ExplainArgs {
    /// A diagnostic code such as `E0016` (as shown in `error[E0016]`); none: list every code.
    pub code: Option<String>,
}

/// `crowdspec explain [CODE]`: the longer explanation of a diagnostic code, or the list.
pub fn run_explain(a: ExplainArgs) -> CliResult {
    match a.code {
        None => {
            for c in lang::Code::ALL {
                println!("{c}  {}", c.title());
            }
            Ok(EXIT_OK)
        }
        Some(text) => match lang::Code::parse(&text) {
            Some(c) => {
                print!("{}", c.explain());
                Ok(EXIT_OK)
            }
            None => Err(CliError::bad_input(format!(
                "no diagnostic code `{text}`; the codes run from {} to {} (`crowdspec explain` lists them)",
                lang::Code::ALL[0],
                lang::Code::ALL[lang::Code::ALL.len() - 1]
            ))),
        },
    }
}

/// Every `.crowd` file under `dir`, recursively, in sorted order.
fn crowd_files(dir: &std::path::Path, out: &mut Vec<PathBuf>) -> std::io::Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            crowd_files(&p, out)?;
        } else if p.extension().is_some_and(|x| x == "crowd") {
            out.push(p);
        }
    }
    Ok(())
}

/// The bytes of a file, or of standard input for `-`.
fn read_input(f: &std::path::Path) -> std::io::Result<Vec<u8>> {
    if f.as_os_str() == "-" {
        let mut buf = Vec::new();
        std::io::Read::read_to_end(&mut std::io::stdin(), &mut buf)?;
        Ok(buf)
    } else {
        std::fs::read(f)
    }
}

pub fn run_fmt(g: &GlobalArgs, a: FmtArgs) -> CliResult {
    if a.files.is_empty() {
        return Err(CliError::bad_input("fmt: give at least one .crowd file"));
    }
    let mut code = EXIT_OK;
    let mut unformatted = Vec::new();
    let mut files = Vec::new();
    for f in &a.files {
        if f.is_dir() {
            crowd_files(f, &mut files)
                .map_err(|e| CliError::bad_input(format!("cannot read `{}`: {e}", f.display())))?;
        } else {
            files.push(f.clone());
        }
    }
    for f in &files {
        let stdin = f.as_os_str() == "-";
        let name = if stdin {
            "<stdin>".to_string()
        } else {
            f.to_string_lossy().into_owned()
        };
        let bytes =
            read_input(f).map_err(|e| CliError::bad_input(format!("cannot read `{name}`: {e}")))?;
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
        } else if a.write && !stdin {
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
    let result = if a.file.as_os_str() == "-" {
        let bytes = read_input(&a.file)
            .map_err(|e| CliError::bad_input(format!("cannot read stdin: {e}")))?;
        match lang::decode("<stdin>", &bytes) {
            Ok(text) => lang::compile_str("<stdin>", &text, &opts),
            Err(d) => Err(d),
        }
    } else {
        lang::compile_file(&a.file, &opts)
    };
    let compiled = match result {
        Ok(c) => c,
        Err(d) => {
            print_diags(g, &d);
            return Ok(EXIT_BAD_INPUT);
        }
    };
    for w in lang::check::holm_warnings(&compiled.scenarios) {
        eprintln!("warning: {w}");
    }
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

pub fn run_lsp(g: &GlobalArgs) -> CliResult {
    let opts = CompileOptions {
        data_dir: g.data_dir.clone(),
    };
    crate::lsp::run_stdio(opts).map_err(|e| CliError::internal(e.to_string()))?;
    Ok(EXIT_OK)
}

#[derive(Debug, clap::Args)]
pub struct BenchLangArgs {
    /// Report format.
    #[arg(long, default_value = "text")]
    pub format: BenchFormat,
    /// Pedestrian counts of the scaling series (comma-separated).
    #[arg(long, value_delimiter = ',', default_value = "1000,2000,4000,8000")]
    pub pedestrians: Vec<usize>,
    /// Compiles per size (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeats: usize,
    /// Skip the 10 MB file.
    #[arg(long)]
    pub no_large: bool,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BenchFormat {
    Text,
    Json,
}

pub fn run_bench_lang(a: BenchLangArgs) -> CliResult {
    let settings = crate::lang::bench::BenchLangSettings {
        pedestrians: a.pedestrians,
        repeats: a.repeats,
        large: !a.no_large,
    };
    settings.validate().map_err(CliError::bad_input)?;
    let report = crate::lang::bench::bench_lang(&settings).map_err(CliError::internal)?;
    if a.format == BenchFormat::Json {
        let json =
            serde_json::to_string_pretty(&report).map_err(|e| CliError::internal(e.to_string()))?;
        println!("{json}");
    } else {
        print!("{}", report.text());
    }
    Ok(EXIT_OK)
}
