//! The TextMate grammar (`editors/vscode/syntaxes/crowd.tmLanguage.json`): its keyword
//! lists are the schema's, and tokenising every shipped scenario with its regexes (a
//! minimal TextMate engine: per line, the earliest match of the top-level patterns, ties
//! to the first listed) gives every comment, string, number, unit, key and named value
//! the scope the parser says it has.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crowdspec::lang::ast::{Entry, Value, ValueKind};
use crowdspec::lang::lexer::{Tok, lex};
use crowdspec::lang::{FileId, parser};
use crowdspec::lsp::schema::{self, NameKind};
use fancy_regex::Regex;
use serde_json::Value as Json;

struct Rule {
    re: Regex,
    name: Option<String>,
    captures: Vec<(usize, String)>,
}

fn grammar() -> Json {
    let path = crate::lang::root().join("editors/vscode/syntaxes/crowd.tmLanguage.json");
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn rules(g: &Json) -> Vec<Rule> {
    let mut out = Vec::new();
    for p in g["patterns"].as_array().unwrap() {
        let name = p["include"].as_str().unwrap().trim_start_matches('#');
        let r = &g["repository"][name];
        let re = Regex::new(r["match"].as_str().expect("match rules only")).unwrap();
        let captures = r["captures"]
            .as_object()
            .map(|m| {
                m.iter()
                    .map(|(k, v)| (k.parse().unwrap(), v["name"].as_str().unwrap().to_string()))
                    .collect()
            })
            .unwrap_or_default();
        out.push(Rule {
            re,
            name: r["name"].as_str().map(str::to_string),
            captures,
        });
    }
    out
}

/// Scoped byte ranges of `text`, innermost (captures) after their whole match.
fn tokenise(rules: &[Rule], text: &str) -> Vec<(usize, usize, String)> {
    let mut out = Vec::new();
    let mut line_start = 0;
    for line in text.split('\n') {
        let mut pos = 0;
        while pos < line.len() {
            let mut best: Option<(usize, &Rule, fancy_regex::Captures)> = None;
            for r in rules {
                if let Ok(Some(c)) = r.re.captures_from_pos(line, pos) {
                    let m = c.get(0).unwrap();
                    if m.end() > m.start() && best.as_ref().is_none_or(|b| m.start() < b.0) {
                        best = Some((m.start(), r, c));
                    }
                }
            }
            let Some((_, r, c)) = best else { break };
            let m = c.get(0).unwrap();
            if let Some(n) = &r.name {
                out.push((line_start + m.start(), line_start + m.end(), n.clone()));
            }
            for (i, n) in &r.captures {
                if let Some(g) = c.get(*i) {
                    out.push((line_start + g.start(), line_start + g.end(), n.clone()));
                }
            }
            pos = m.end();
        }
        line_start += line.len() + 1;
    }
    out
}

fn scope_at(tokens: &[(usize, usize, String)], offset: usize) -> String {
    tokens
        .iter()
        .rev()
        .find(|(s, e, _)| *s <= offset && offset < *e)
        .map(|t| t.2.clone())
        .unwrap_or_default()
}

/// The alternation with the most branches in a pattern (`(a|b|c)`).
fn alternation(pattern: &str) -> BTreeSet<String> {
    let re = Regex::new(r"\(([A-Za-z_|]+)\)").unwrap();
    re.captures_iter(pattern)
        .filter_map(|c| c.ok())
        .map(|c| c[1].to_string())
        .max_by_key(|s| s.matches('|').count())
        .unwrap_or_default()
        .split('|')
        .map(str::to_string)
        .collect()
}

#[test]
fn the_grammars_word_lists_are_the_schemas() {
    let g = grammar();
    let rep = &g["repository"];
    let keys: BTreeSet<String> = schema::KEYS
        .iter()
        .filter(|d| d.block != "file")
        .map(|d| d.key.to_string())
        .collect();
    assert_eq!(alternation(rep["key"]["match"].as_str().unwrap()), keys);
    let dists: BTreeSet<String> = schema::names_of(NameKind::Distribution)
        .map(|d| d.name.to_string())
        .collect();
    assert_eq!(
        alternation(rep["distribution"]["match"].as_str().unwrap()),
        dists
    );
    let names: BTreeSet<String> = schema::NAMES
        .iter()
        .filter(|d| d.kind != NameKind::Distribution)
        .map(|d| d.name.to_string())
        .collect();
    assert_eq!(alternation(rep["name"]["match"].as_str().unwrap()), names);
}

#[test]
fn the_manifest_points_at_the_grammar() {
    let dir = crate::lang::root().join("editors/vscode");
    let m: Json =
        serde_json::from_str(&std::fs::read_to_string(dir.join("package.json")).unwrap()).unwrap();
    let lang = &m["contributes"]["languages"][0];
    assert_eq!(lang["extensions"][0], ".crowd");
    let gr = &m["contributes"]["grammars"][0];
    assert_eq!(gr["language"], lang["id"]);
    assert_eq!(gr["scopeName"], grammar()["scopeName"]);
    let gpath = gr["path"].as_str().unwrap();
    assert!(dir.join(gpath).is_file(), "{gpath}");
    let cpath = lang["configuration"].as_str().unwrap();
    let conf: Json =
        serde_json::from_str(&std::fs::read_to_string(dir.join(cpath)).unwrap()).unwrap();
    assert_eq!(conf["comments"]["lineComment"], "#");
}

fn shipped(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            shipped(&p, out);
        } else if p.extension().is_some_and(|x| x == "crowd") {
            out.push(p);
        }
    }
}

/// What the parser says each place is: (offset, expected scope prefix, what).
fn expected(entries: &[Entry], out: &mut Vec<(usize, &'static str, String)>) {
    fn value(v: &Value, out: &mut Vec<(usize, &'static str, String)>) {
        match &v.kind {
            ValueKind::Number {
                unit: Some(u),
                text,
            } => {
                out.push((
                    u.span.start as usize,
                    "keyword.other.unit",
                    format!("unit after {text}"),
                ));
            }
            ValueKind::Call { name, args } => {
                if let Some(n) = name
                    && let Some(d) = schema::name(&n.name, None)
                {
                    let scope = if d.kind == NameKind::Distribution {
                        "support.function.distribution"
                    } else {
                        "support.constant"
                    };
                    out.push((n.span.start as usize, scope, n.name.to_string()));
                }
                for a in args {
                    if let Some(n) = &a.name {
                        out.push((
                            n.span.start as usize,
                            "variable.parameter",
                            n.name.to_string(),
                        ));
                    }
                    value(&a.value, out);
                }
            }
            ValueKind::List(items) => items.iter().for_each(|i| value(i, out)),
            ValueKind::Path(p) if p.len() == 1 && schema::name(&p[0], None).is_some() => {
                out.push((v.span.start as usize, "support.constant", p[0].clone()));
            }
            _ => {}
        }
    }
    for e in entries {
        let scope = match e.key.name.as_str() {
            "crowdspec" | "import" => "keyword.control",
            "scenario" | "base" => "keyword.control.declaration",
            _ => "variable.other.key",
        };
        out.push((e.key.span.start as usize, scope, e.key.name.to_string()));
        if !matches!(e.key.name.as_str(), "scenario" | "base") {
            e.values.iter().for_each(|v| value(v, out));
        }
        if let Some(b) = &e.block {
            expected(&b.entries, out);
        }
    }
}

#[test]
fn every_shipped_scenario_is_scoped_as_the_parser_reads_it() {
    let g = grammar();
    let rules = rules(&g);
    let mut files = Vec::new();
    shipped(&crate::lang::root().join("scenarios"), &mut files);
    assert!(files.len() >= 8, "{files:?}");
    let mut checked = 0;
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        let tokens = tokenise(&rules, &text);
        let mut want = Vec::new();
        for t in lex(FileId(0), &text).0 {
            let scope = match t.tok {
                Tok::Comment(_) => "comment.line",
                Tok::Str(_) => "string.quoted",
                Tok::Number(_) => "constant.numeric",
                _ => continue,
            };
            want.push((t.start, scope, text[t.start..t.end].to_string()));
        }
        let (ast, errs) = parser::parse(FileId(0), &text);
        assert!(errs.is_empty(), "{}", f.display());
        expected(&ast.entries, &mut want);
        for (offset, scope, what) in want {
            let got = scope_at(&tokens, offset);
            assert!(
                got.starts_with(scope),
                "{}: `{what}` at byte {offset} is `{got}`, expected `{scope}`",
                f.display()
            );
            checked += 1;
        }
    }
    assert!(checked > 500, "{checked}");
}
