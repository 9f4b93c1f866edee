//! What is at a cursor: the enclosing block, the entry being written and the word under
//! the cursor. Worked out from the lexer's tokens (not the syntax tree), so it also
//! answers inside a file that does not parse yet, which is most of the time while typing.

use crate::lang::ast::{self, Entry, UNIT_NAMES, Unit, ValueKind};
use crate::lang::diagnostic::FileId;
use crate::lang::lexer::{Tok, Token, lex};
use crate::lang::{parser, units};

use super::schema::{self, NameKind};

/// The cursor's surroundings.
#[derive(Debug, Clone, PartialEq)]
pub struct Cursor {
    /// The enclosing block (`file`, `scenario`, `world`, ...; see [`schema::KeyDoc::block`]).
    pub block: String,
    /// The tokens of the current entry before the word under the cursor (no `override`).
    pub before: Vec<Token>,
    /// The identifier under (or ending at) the cursor: its byte range and text.
    pub word: Option<(usize, usize, String)>,
}

impl Cursor {
    /// The entry's key, when the cursor is past it.
    pub fn key(&self) -> Option<&str> {
        match self.before.first().map(|t| &t.tok) {
            Some(Tok::Ident(k)) => Some(k),
            _ => None,
        }
    }
    /// The cursor is where an entry's key goes.
    pub fn at_key(&self) -> bool {
        self.before.is_empty()
    }
    /// The token just before the word (or the cursor).
    pub fn previous(&self) -> Option<&Tok> {
        self.before.last().map(|t| &t.tok)
    }
}

/// The surroundings of byte `offset` in `text`.
pub fn cursor(text: &str, offset: usize) -> Cursor {
    let (toks, _) = lex(FileId(0), text);
    let mut stack: Vec<String> = vec!["file".into()];
    let mut entry: Vec<Token> = Vec::new();
    let mut depth = 0i32;
    let mut word = None;
    for t in toks {
        if t.start >= offset && !(t.start == offset && matches!(t.tok, Tok::Ident(_))) {
            break;
        }
        if let Tok::Ident(s) = &t.tok
            && t.end >= offset
        {
            word = Some((t.start, t.end, s.to_string()));
            break;
        }
        if t.end > offset {
            break; // inside a string, number or comment
        }
        match &t.tok {
            Tok::Newline | Tok::Punct(';') if depth <= 0 => entry.clear(),
            Tok::Comment(_) | Tok::Newline | Tok::Eof => {}
            Tok::Punct('{') => {
                let top = stack.last().cloned().unwrap_or_default();
                let key = entry.first().and_then(|t| match &t.tok {
                    Tok::Ident(k) => Some(&**k),
                    _ => None,
                });
                let child = key
                    .and_then(|k| schema::child_block(&top, k))
                    .map(str::to_string)
                    .unwrap_or_else(|| key.unwrap_or("?").to_string());
                stack.push(child);
                entry.clear();
                depth = 0;
            }
            Tok::Punct('}') => {
                if stack.len() > 1 {
                    stack.pop();
                }
                entry.clear();
                depth = 0;
            }
            Tok::Ident(s) if &**s == "override" && entry.is_empty() => {}
            tok => {
                match tok {
                    Tok::Punct('(' | '[') => depth += 1,
                    Tok::Punct(')' | ']') => depth -= 1,
                    _ => {}
                }
                entry.push(t);
            }
        }
    }
    Cursor {
        block: stack.pop().unwrap_or_default(),
        before: entry,
        word,
    }
}

/// Markdown hover text for the word at `offset`, with its byte range.
pub fn hover(text: &str, offset: usize) -> Option<(String, (usize, usize))> {
    let c = cursor(text, offset);
    let (start, end, word) = c.word.clone()?;
    if c.at_key() {
        let block = if c.block == "file" && word == "base" {
            "file"
        } else {
            c.block.as_str()
        };
        return schema::key(block, &word).map(|d| (schema::key_markdown(d), (start, end)));
    }
    if let Some(doc) = unit_hover(text, offset, &c, &word) {
        return Some((doc, (start, end)));
    }
    let kind = c.key().and_then(|k| schema::value_kind(&c.block, k));
    let d = schema::name(&word, kind).filter(|d| match kind {
        // inside `expect`/`assume` only their own names; elsewhere any known name
        Some(NameKind::Expectation | NameKind::Assumption) => Some(d.kind) == kind,
        _ => true,
    })?;
    Some((schema::name_markdown(d), (start, end)))
}

/// A unit after a number: the whole compound unit (`m/s^2`) when the file parses that
/// far, else the atom under the cursor.
fn unit_hover(text: &str, offset: usize, c: &Cursor, word: &str) -> Option<String> {
    if !UNIT_NAMES.contains(&word) {
        return None;
    }
    let after_number = matches!(
        c.previous(),
        Some(Tok::Number(_) | Tok::Punct('/' | '*' | '^'))
    );
    if !after_number {
        return None;
    }
    let (file, _) = parser::parse(FileId(0), text);
    let mut found: Option<Unit> = None;
    visit_units(&file.entries, &mut |u| {
        if (u.span.start as usize..=u.span.end as usize).contains(&offset) {
            found = Some(u.clone());
        }
    });
    match found {
        Some(u) => schema::unit_doc(&u),
        None => schema::unit_atom_doc(word),
    }
}

fn visit_units(entries: &[Entry], f: &mut dyn FnMut(&Unit)) {
    fn value(v: &ast::Value, f: &mut dyn FnMut(&Unit)) {
        match &v.kind {
            ValueKind::Number { unit: Some(u), .. } => f(u),
            ValueKind::Call { args, .. } => args.iter().for_each(|a| value(&a.value, f)),
            ValueKind::List(items) => items.iter().for_each(|i| value(i, f)),
            _ => {}
        }
    }
    for e in entries {
        e.values.iter().for_each(|v| value(v, f));
        if let Some(b) = &e.block {
            visit_units(&b.entries, f);
        }
    }
}

/// One completion candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    pub label: String,
    pub what: Completion,
    /// One-line description.
    pub detail: String,
    /// Markdown documentation.
    pub doc: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Completion {
    Key,
    Unit,
    Name(NameKind),
}

/// Completion candidates at `offset`, filtered by the word typed so far.
pub fn complete(text: &str, offset: usize) -> Vec<Candidate> {
    let c = cursor(text, offset);
    let typed = match &c.word {
        Some((start, _, w)) => &w[..(offset - start).min(w.len())],
        None => "",
    };
    let mut out = Vec::new();
    if c.at_key() {
        for d in schema::keys_of(&c.block) {
            out.push(Candidate {
                label: d.key.into(),
                what: Completion::Key,
                detail: d.signature.into(),
                doc: d.doc.into(),
            });
        }
    } else if matches!(c.previous(), Some(Tok::Number(_))) {
        for u in units::UNIT_HINTS {
            let doc = crate::lang::parse_str("<unit>", &format!("crowdspec 1\nx 1 {u}\n"))
                .ok()
                .and_then(|f| unit_of_second_entry(&f))
                .and_then(|u| schema::unit_doc(&u))
                .unwrap_or_default();
            out.push(Candidate {
                label: (*u).into(),
                what: Completion::Unit,
                detail: "unit".into(),
                doc,
            });
        }
    } else {
        let kind = c
            .key()
            .and_then(|k| schema::value_kind(&c.block, k))
            .unwrap_or(NameKind::Distribution);
        for d in schema::names_of(kind) {
            out.push(Candidate {
                label: d.name.into(),
                what: Completion::Name(kind),
                detail: d.signature.into(),
                doc: d.doc.into(),
            });
        }
    }
    out.retain(|x| x.label.starts_with(typed));
    out
}

fn unit_of_second_entry(f: &ast::File) -> Option<Unit> {
    match &f.entries.get(1)?.values.first()?.kind {
        ValueKind::Number { unit, .. } => unit.clone(),
        _ => None,
    }
}

/// Where the name at `offset` is defined.
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// A scenario or base of this file, at this byte range.
    Local(usize, usize),
    /// A scenario or base `name` of the file imported with this path (relative to this file).
    Imported { path: String, name: String },
    /// The imported file itself.
    File(String),
}

/// The definition of the `extends` target or `import` path at `offset` (the file must parse).
pub fn definition(text: &str, offset: usize) -> Option<Target> {
    let (file, _) = parser::parse(FileId(0), text);
    let imports: Vec<(String, String)> = file
        .entries
        .iter()
        .filter(|e| e.key.name == "import")
        .filter_map(
            |e| match (&e.values.first()?.kind, e.values.get(2)?.as_ident()) {
                (ValueKind::Str(p), Some(ns)) => Some((ns.to_string(), p.clone())),
                _ => None,
            },
        )
        .collect();
    for e in &file.entries {
        let v = match e.key.name.as_str() {
            "import" => e.values.first(),
            "scenario" | "base" => e.values.get(2),
            _ => None,
        };
        let Some(v) = v.filter(|v| (v.span.start as usize..=v.span.end as usize).contains(&offset))
        else {
            continue;
        };
        return match &v.kind {
            ValueKind::Str(p) => Some(Target::File(p.clone())),
            ValueKind::Path(p) => match p.as_slice() {
                [name] => decl_span(&file, name).map(|(s, e)| Target::Local(s, e)),
                [ns, name] => {
                    imports
                        .iter()
                        .find(|(n, _)| n == ns)
                        .map(|(_, path)| Target::Imported {
                            path: path.clone(),
                            name: name.clone(),
                        })
                }
                _ => None,
            },
            _ => None,
        };
    }
    None
}

/// The byte range of the name of scenario or base `name` in a parsed file.
pub fn decl_span(file: &ast::File, name: &str) -> Option<(usize, usize)> {
    file.entries
        .iter()
        .filter(|e| e.key.name == "scenario" || e.key.name == "base")
        .find_map(|e| {
            let v = e.values.first()?;
            (v.as_ident() == Some(name)).then_some((v.span.start as usize, v.span.end as usize))
        })
}
