//! Every shipped scenario parses, checks and is in canonical form; the compiled plan of
//! every file is a golden snapshot under `golden/compile/`.

use std::path::{Path, PathBuf};

use crowdspec::lang::{CompileOptions, compile_file, format_str};

use super::root;

fn crowd_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            crowd_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "crowd") {
            out.push(p);
        }
    }
}

/// Shipped files, relative to the crate root (`scenarios/...`).
fn shipped() -> Vec<PathBuf> {
    let mut v = Vec::new();
    crowd_files(&root().join("scenarios"), &mut v);
    v.into_iter().map(|p| super::rel(&p)).collect()
}

fn data_dir() -> Option<PathBuf> {
    std::env::var_os("CROWDSPEC_DATA").map(PathBuf::from)
}

/// Top-level files need no data; subfolders may.
/// The top level, `scenarios/crowd/` (reactive crowds, scripted), `scenarios/payoff/` (the
/// forecasters on scripted scenes) and `scenarios/world/` (geometry scenes) need no data.
fn is_data_free(p: &Path) -> bool {
    [
        Path::new("scenarios"),
        Path::new("scenarios/crowd"),
        Path::new("scenarios/payoff"),
        Path::new("scenarios/world"),
    ]
    .iter()
    .any(|d| p.parent() == Some(d))
}

#[test]
fn at_least_the_required_scenarios_ship() {
    let files = shipped();
    for want in [
        "scenarios/base.crowd",
        "scenarios/corridor_head_on.crowd",
        "scenarios/corridor_following.crowd",
        "scenarios/crossing.crowd",
        "scenarios/overtaking.crowd",
        "scenarios/data/eth_ucy_crowd.crowd",
        "scenarios/paper/table1.crowd",
        "scenarios/paper/table2.crowd",
    ] {
        assert!(files.iter().any(|f| f == Path::new(want)), "{want} missing");
    }
}

#[test]
fn every_shipped_file_is_canonically_formatted() {
    for f in shipped() {
        let text = std::fs::read_to_string(&f).expect("readable");
        let formatted = format_str(&text)
            .unwrap_or_else(|d| panic!("{} does not parse:\n{}", f.display(), d.render(false)));
        assert_eq!(
            formatted,
            text,
            "{} is not in canonical form (run `crowdspec fmt --write`)",
            f.display()
        );
        // documented: every file has comments
        assert!(
            text.lines().any(|l| l.trim_start().starts_with('#')),
            "{} has no comments",
            f.display()
        );
    }
}

#[test]
fn data_free_files_compile_without_data() {
    let opts = CompileOptions { data_dir: None };
    for f in shipped().into_iter().filter(|f| is_data_free(f)) {
        let c = compile_file(&f, &opts)
            .unwrap_or_else(|d| panic!("{}:\n{}", f.display(), d.render(false)));
        for s in &c.scenarios {
            assert!(
                !s.needs_data,
                "{} needs data but sits at the top level",
                s.name
            );
        }
    }
}

#[test]
fn data_files_say_how_to_set_the_data_directory() {
    let opts = CompileOptions { data_dir: None };
    for f in shipped().into_iter().filter(|f| !is_data_free(f)) {
        let d = compile_file(&f, &opts).expect_err("needs data");
        let text = d.render(false);
        assert!(
            text.contains("CROWDSPEC_DATA") && text.contains("--data-dir"),
            "{}:\n{text}",
            f.display()
        );
    }
    let missing = CompileOptions {
        data_dir: Some(PathBuf::from("no/such/data/dir")),
    };
    let d = compile_file(Path::new("scenarios/data/eth_ucy_crowd.crowd"), &missing)
        .expect_err("missing dir");
    assert!(
        d.render(false)
            .contains("`no/such/data/dir` does not exist"),
        "{}",
        d.render(false)
    );
}

/// Whether the trained ensembles are present (`models/` comes from `crowdspec predict train`).
fn models_present(p: &Path) -> bool {
    let text = std::fs::read_to_string(p).unwrap_or_default();
    let mut ok = true;
    for line in text.lines() {
        if let Some(i) = line.find("ensemble(model: \"") {
            let rest = &line[i + 17..];
            if let Some(j) = rest.find('"') {
                ok &= root().join(&rest[..j]).is_dir();
            }
        }
    }
    ok
}

#[test]
fn compiled_plans_match_golden_snapshots() {
    let data = data_dir();
    for f in shipped() {
        if !is_data_free(&f) {
            if data.is_none() {
                println!("note: CROWDSPEC_DATA unset, not compiling {}", f.display());
                continue;
            }
            if !models_present(&f) {
                println!(
                    "note: a model named by {} is not trained yet (models/), not compiling it",
                    f.display()
                );
                continue;
            }
        }
        let opts = CompileOptions {
            data_dir: data.clone(),
        };
        let c = compile_file(&f, &opts)
            .unwrap_or_else(|d| panic!("{}:\n{}", f.display(), d.render(false)));
        let json = serde_json::to_string_pretty(&c).expect("serialises");
        assert!(
            !json.contains(env!("CARGO_MANIFEST_DIR")),
            "absolute path in the plan of {}",
            f.display()
        );
        if let Some(d) = &data {
            assert!(
                !json.contains(&*d.to_string_lossy()),
                "data directory in the plan of {}",
                f.display()
            );
        }
        let name = f.strip_prefix("scenarios").unwrap_or(&f).with_extension("");
        let name = name.to_string_lossy().replace(['/', '\\'], "__");
        insta::with_settings!({
            snapshot_path => root().join("golden/compile"),
            prepend_module_to_snapshot => false,
            omit_expression => true,
        }, {
            insta::assert_snapshot!(name, json);
        });
        // YAML is the same plan
        let yaml = serde_yaml_ng::to_string(&c).expect("yaml");
        let back: serde_json::Value = serde_yaml_ng::from_str(&yaml).expect("yaml parses");
        let json_v: serde_json::Value = serde_json::from_str(&json).expect("json parses");
        assert_eq!(back, json_v);
    }
}

/// The ```crowd examples of the spec and the book parse, are canonical, and compile
/// (imports of the tutorial resolve against the tutorial's own files and `scenarios/`).
#[test]
fn spec_and_book_examples_compile() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::copy("scenarios/base.crowd", dir.path().join("base.crowd")).expect("copy base");
    let mut blocks = Vec::new();
    for doc in ["spec/language.md", "book/src/first-scenario.md"] {
        let text = std::fs::read_to_string(doc).expect("doc");
        let mut rest = text.as_str();
        while let Some(i) = rest.find("```crowd\n") {
            let body = &rest[i + 9..];
            let end = body.find("```").expect("closed block");
            blocks.push((doc, body[..end].to_string()));
            rest = &body[end..];
        }
    }
    assert!(blocks.len() >= 5, "found {} examples", blocks.len());
    // the tutorial's files, by the names it gives them
    for (_, b) in &blocks {
        if b.contains("now with randomness") {
            std::fs::write(dir.path().join("hallway2.crowd"), b).expect("write");
        }
    }
    for (i, (doc, b)) in blocks.iter().enumerate() {
        let formatted =
            format_str(b).unwrap_or_else(|d| panic!("{doc} example {i}:\n{}", d.render(false)));
        assert_eq!(&formatted, b, "{doc} example {i} is not canonical");
        let p = dir.path().join(format!("example_{i}.crowd"));
        std::fs::write(&p, b).expect("write");
        compile_file(&p, &CompileOptions::default())
            .unwrap_or_else(|d| panic!("{doc} example {i}:\n{}", d.render(false)));
    }
    let reference = std::fs::read_to_string("book/src/language-reference.md").expect("reference");
    assert!(
        reference.contains("{{#include ../../spec/language.md}}"),
        "the book's reference includes the spec"
    );
}

/// The outputs the tutorial shows are what the compiler prints today.
#[test]
fn tutorial_outputs_are_current() {
    let book = std::fs::read_to_string("book/src/first-scenario.md").expect("book");
    let first = book
        .split("```crowd\n")
        .nth(1)
        .and_then(|b| b.split("```").next())
        .expect("first example");
    // section 3: the broken file's diagnostics
    let broken = first
        .replace("width 3 m", "width 3")
        .replace("speed 1.2 m/s", "sped 1.2 m/s");
    let d = crowdspec::lang::compile_str("broken.crowd", &broken, &CompileOptions::default())
        .expect_err("broken");
    assert!(
        book.contains(&d.render(false)),
        "book section 3 is stale:\n{}",
        d.render(false)
    );
    // section 2: the content hash of the first file
    let c = crowdspec::lang::compile_str("hallway.crowd", first, &CompileOptions::default())
        .expect("compiles");
    assert!(
        book.contains(&c.content_hash),
        "book shows a stale content hash {}",
        c.content_hash
    );
    // section 2: the messy file's canonical form
    let messy = "crowdspec 1\nscenario hallway {\n  world { corridor { length 10 m; width 3 m } }\n  robot { start (1 m,0 m)\n          goal (9 m , 0 m) }\n}\n";
    assert!(book.contains(messy));
    let formatted = format_str(messy).expect("formats");
    assert!(
        book.contains(&format!("$ crowdspec fmt messy.crowd\n{formatted}")),
        "book's fmt output is stale"
    );
    // section 3: too few runs
    let d = crowdspec::lang::compile_str(
        "h.crowd",
        &first.replace("runs 100", "runs 50"),
        &CompileOptions::default(),
    )
    .expect_err("too few runs");
    assert!(book.contains(&d.data[0].message));
}
