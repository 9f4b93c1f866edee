//! Composition: loading files and their imports (cycles detected), resolving
//! `extends` chains with explicit overrides, expanding sweeps, then checking each
//! scenario with [`super::check`].

use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

use super::ast::*;
use super::check::{Checker, LABELLED};
use super::diagnostic::{Code, FileId, Report, SourceFile, SourceMap, did_you_mean};
use super::{CompileOptions, Compiled, Diagnostics, format, parser};
use crate::scenario::{LANGUAGE_VERSION, SweepBinding};

/// Largest number of members one sweep may expand into.
pub const MAX_SWEEP_MEMBERS: usize = 1000;

pub enum Root<'a> {
    File(&'a Path),
    Text(&'a str, &'a str),
    /// Text not yet saved to the file at this path (an editor's buffer): imports and
    /// relative paths resolve against the path's folder.
    Buffer(&'a Path, &'a str),
}

/// Compile the unsaved `text` of the file at `path` (what `crowdspec lsp` checks as the
/// user types): the same checks as [`super::compile_file`] on the saved file.
pub fn compile_buffer(
    path: &Path,
    text: &str,
    opts: &CompileOptions,
) -> Result<Compiled, Diagnostics> {
    compile_root(Root::Buffer(path, text), opts)
}

struct Decl {
    is_base: bool,
    name: String,
    name_span: Span,
    extends: Option<(Vec<String>, Span)>,
    entries: Vec<Entry>,
}

struct Module {
    decls: Vec<Decl>,
    imports: Vec<(String, usize)>,
    /// Import names whose file could not be loaded (already reported).
    failed: Vec<String>,
}

struct Loader {
    map: SourceMap,
    modules: Vec<Module>,
    by_path: HashMap<PathBuf, usize>,
    stack: Vec<(PathBuf, String)>,
    reports: Vec<Report>,
    /// The root file's language version is not ours: nothing else is checked.
    version_error: bool,
}

pub fn compile_root(root: Root, opts: &CompileOptions) -> Result<Compiled, Diagnostics> {
    let mut l = Loader {
        map: SourceMap::default(),
        modules: Vec::new(),
        by_path: HashMap::new(),
        stack: Vec::new(),
        reports: Vec::new(),
        version_error: false,
    };
    let (root_idx, source_name) = match root {
        Root::File(p) => {
            let name = p.to_string_lossy().replace('\\', "/");
            (l.load_file(p, name.clone(), None), name)
        }
        Root::Text(name, text) => {
            let id = l.map.add(SourceFile::new(name, None, text.to_string()));
            (l.load_text(id, PathBuf::from(".")), name.to_string())
        }
        Root::Buffer(p, text) => {
            let name = p.to_string_lossy().replace('\\', "/");
            (l.load_buffer(p, name.clone(), text), name)
        }
    };
    let Some(root_idx) = root_idx else {
        return Err(Diagnostics::from_reports(l.reports, &l.map));
    };
    if l.version_error {
        return Err(Diagnostics::from_reports(l.reports, &l.map));
    }
    // resolve and check every scenario of the root file (errors so far are kept: a
    // scenario that does not depend on a broken import is still checked)
    let mut members: Vec<Member> = Vec::new();
    let extended = extended_names(&l.modules[root_idx]);
    for d in 0..l.modules[root_idx].decls.len() {
        if l.modules[root_idx].decls[d].is_base {
            continue;
        }
        // nothing can extend a root scenario but another scenario of the root file (an
        // imported file naming the root would be an import cycle)
        let take = !extended.contains(l.modules[root_idx].decls[d].name.as_str());
        let mut visiting = Vec::new();
        if let Some(entries) = l.resolve(root_idx, d, take, &mut visiting) {
            let decl = &l.modules[root_idx].decls[d];
            let (name, span) = (decl.name.clone(), decl.name_span);
            l.expand(&name, span, entries, &mut members);
        }
    }
    // bases of the root file are checked through the scenarios that extend them
    let mut reports = std::mem::take(&mut l.reports);
    let map = l.map;
    let mut checker = Checker::new(&map, opts);
    let mut plans = Vec::new();
    for (name, bindings, span, entries) in members {
        if let Some(p) = checker.scenario(&name, &source_name, bindings, span, &entries) {
            plans.push(p);
        }
    }
    reports.append(&mut checker.reports);
    if !reports.is_empty() {
        return Err(Diagnostics::from_reports(reports, &map));
    }
    Ok(Compiled::new(plans))
}

/// Names that declarations of `module` extend without a namespace (their own file's).
fn extended_names(module: &Module) -> HashSet<String> {
    module
        .decls
        .iter()
        .filter_map(|d| match d.extends.as_ref().map(|(p, _)| p.as_slice()) {
            Some([name]) => Some(name.clone()),
            _ => None,
        })
        .collect()
}

/// What names an entry when merging: its key, and for labelled keys its first value.
type Identity = (String, Option<String>);

fn identity(e: &Entry) -> Identity {
    let labelled = LABELLED.contains(&e.key.name.as_str()) || e.key.name == "sweep";
    let label = if labelled {
        e.values.first().map(format::value)
    } else {
        None
    };
    (e.key.name.to_string(), label)
}

impl Loader {
    fn report(&mut self, code: Code, span: Span, msg: impl Into<String>, hint: impl Into<String>) {
        self.reports
            .push(Report::new(code, span.file, span.range(), msg).hint(hint));
    }

    fn load_file(&mut self, path: &Path, display: String, from: Option<Span>) -> Option<usize> {
        let canon = match std::fs::canonicalize(path) {
            Ok(c) => c,
            Err(e) => {
                self.unreadable(&display, from, &io_reason(&e));
                return None;
            }
        };
        if let Some(pos) = self.stack.iter().position(|(c, _)| *c == canon) {
            let mut cycle: Vec<String> = self.stack[pos..].iter().map(|(_, d)| d.clone()).collect();
            cycle.push(display.clone());
            if let Some(span) = from {
                self.report(
                    Code::Import,
                    span,
                    format!("import cycle: {}", cycle.join(" -> ")),
                    "files may not import themselves, directly or through others",
                );
            }
            return None;
        }
        if let Some(&i) = self.by_path.get(&canon) {
            return Some(i);
        }
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) => {
                self.unreadable(&display, from, &io_reason(&e));
                return None;
            }
        };
        let (text, bad) = match String::from_utf8(bytes) {
            Ok(s) => (s, None),
            Err(e) => {
                let at = e.utf8_error().valid_up_to();
                (String::from_utf8_lossy(e.as_bytes()).into_owned(), Some(at))
            }
        };
        let id = self.map.add(SourceFile::new(
            display.clone(),
            Some(path.to_path_buf()),
            text,
        ));
        if let Some(at) = bad {
            self.reports.push(
                Report::new(
                    Code::NotUtf8,
                    id,
                    at..at + 1,
                    "the file is not valid UTF-8 text",
                )
                .hint(format!(
                    "byte {at} starts an invalid UTF-8 sequence; is this a binary file?"
                )),
            );
            return None;
        }
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        self.stack.push((canon.clone(), display));
        let r = self.load_text(id, dir);
        self.stack.pop();
        if let Some(i) = r {
            self.by_path.insert(canon, i);
        }
        r
    }

    /// The root file given as text (its path names it and anchors relative paths).
    fn load_buffer(&mut self, path: &Path, display: String, text: &str) -> Option<usize> {
        let id = self.map.add(SourceFile::new(
            display.clone(),
            Some(path.to_path_buf()),
            text.to_string(),
        ));
        let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
        let canon = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
        self.stack.push((canon.clone(), display));
        let r = self.load_text(id, dir);
        self.stack.pop();
        if let Some(i) = r {
            self.by_path.insert(canon, i);
        }
        r
    }

    fn unreadable(&mut self, display: &str, from: Option<Span>, why: &str) {
        match from {
            Some(span) => self.report(
                Code::Import,
                span,
                format!("cannot read imported file `{display}`: {why}"),
                "import paths are relative to the file that names them",
            ),
            None => {
                let id = self
                    .map
                    .add(SourceFile::new(display.to_string(), None, String::new()));
                self.reports.push(Report::new(
                    Code::Import,
                    id,
                    0..0,
                    format!("cannot read `{display}`: {why}"),
                ));
            }
        }
    }

    fn load_text(&mut self, id: FileId, dir: PathBuf) -> Option<usize> {
        let (file, errs) = parser::parse(id, &self.map.get(id).text);
        if !errs.is_empty() {
            self.reports.extend(errs);
            return None;
        }
        let mut module = Module {
            decls: Vec::new(),
            imports: Vec::new(),
            failed: Vec::new(),
        };
        // entries are moved into the module, not copied: the syntax tree is held once
        for (i, e) in file.entries.into_iter().enumerate() {
            match e.key.name.as_str() {
                "crowdspec" if i == 0 => self.version(&e),
                "crowdspec" => self.report(
                    Code::LanguageVersion,
                    e.key.span,
                    "duplicate language-version line",
                    "`crowdspec 1` appears once, as the first line",
                ),
                "import" => self.import(&mut module, &e, &dir),
                "scenario" | "base" => self.declaration(&mut module, e),
                other => {
                    let hint =
                        did_you_mean(other, ["import", "scenario", "base"]).unwrap_or_else(|| {
                            "the top level holds `import`, `base` and `scenario`".into()
                        });
                    self.report(
                        Code::UnknownKey,
                        e.key.span,
                        format!("unknown top-level key `{other}`"),
                        hint,
                    );
                }
            }
        }
        self.modules.push(module);
        Some(self.modules.len() - 1)
    }

    /// `import "PATH" as NAME`: load the file (relative to `dir`) and name it in `module`.
    fn import(&mut self, module: &mut Module, e: &Entry, dir: &Path) {
        let ok = e.block.is_none()
            && e.values.len() == 3
            && e.values[1].as_ident() == Some("as")
            && e.values[2].as_ident().is_some();
        let path = match e.values.first().map(|v| &v.kind) {
            Some(ValueKind::Str(s)) if ok => s.clone(),
            _ => {
                self.report(
                    Code::Import,
                    e.span,
                    "malformed import",
                    "write `import \"other.crowd\" as name`",
                );
                return;
            }
        };
        let ns = e.values[2].as_ident().unwrap_or_default().to_string();
        if module.imports.iter().any(|(n, _)| *n == ns) {
            self.report(
                Code::Import,
                e.values[2].span,
                format!("duplicate import name `{ns}`"),
                "give each import its own name",
            );
            return;
        }
        let display = if dir.as_os_str().is_empty() || dir == Path::new(".") {
            path.clone()
        } else {
            lexical_normal(&format!(
                "{}/{}",
                dir.to_string_lossy().replace('\\', "/"),
                path
            ))
        };
        let p = dir.join(&path);
        match self.load_file(&p, display, Some(e.values[0].span)) {
            Some(m) => module.imports.push((ns, m)),
            None => module.failed.push(ns),
        }
    }

    /// `scenario NAME [extends OTHER] { ... }` or `base ...`: a declaration of `module`,
    /// holding the entry's block (moved, not copied).
    fn declaration(&mut self, module: &mut Module, e: Entry) {
        let is_base = e.key.name == "base";
        let name = e.values.first().and_then(|v| v.as_ident());
        let ext_ok = e.values.len() == 1
            || (e.values.len() == 3
                && e.values[1].as_ident() == Some("extends")
                && matches!(e.values[2].kind, ValueKind::Path(_)));
        let (Some(name), true, Some(_)) = (name, ext_ok, &e.block) else {
            self.report(
                Code::WrongType,
                e.span,
                format!("malformed `{}`", e.key.name),
                format!(
                    "write `{} NAME {{ ... }}` or `{} NAME extends OTHER {{ ... }}`",
                    e.key.name, e.key.name
                ),
            );
            return;
        };
        if let Some(prev) = module.decls.iter().find(|d| d.name == name) {
            let r = Report::new(
                Code::DuplicateName,
                e.values[0].span.file,
                e.values[0].span.range(),
                format!("duplicate scenario name `{name}`"),
            )
            .label(
                prev.name_span.file,
                prev.name_span.range(),
                "first defined here",
            )
            .hint("names are unique per file (was the file pasted twice?)");
            self.reports.push(r);
            return;
        }
        let name = name.to_string();
        let extends = e.values.get(2).and_then(|v| match &v.kind {
            ValueKind::Path(p) => Some((p.clone(), v.span)),
            _ => None,
        });
        module.decls.push(Decl {
            is_base,
            name,
            name_span: e.values[0].span,
            extends,
            entries: e.block.map(|b| b.entries).unwrap_or_default(),
        });
    }

    fn version(&mut self, e: &Entry) {
        let before = self.reports.len();
        self.version_line(e);
        if self.reports.len() > before {
            self.version_error = true;
        }
    }

    fn version_line(&mut self, e: &Entry) {
        match (e.values.as_slice(), &e.block) {
            ([v], None) => match &v.kind {
                ValueKind::Number { text, unit: None } if text.parse::<u32>() == Ok(LANGUAGE_VERSION) => {}
                ValueKind::Number { text, unit: None } => self.report(
                    Code::LanguageVersion,
                    v.span,
                    format!("unsupported language version `{text}`"),
                    format!("this crowdspec reads version {LANGUAGE_VERSION}: write `crowdspec {LANGUAGE_VERSION}`"),
                ),
                _ => self.report(Code::LanguageVersion, v.span, "malformed language-version line", "write `crowdspec 1`"),
            },
            _ => self.report(Code::LanguageVersion, e.span, "malformed language-version line", "write `crowdspec 1`"),
        }
    }

    /// Merged entries of declaration `d` of module `m`. With `take`, the declaration's own
    /// entries are moved out (for a scenario nothing else extends: it is resolved once).
    fn resolve(
        &mut self,
        m: usize,
        d: usize,
        take: bool,
        visiting: &mut Vec<(usize, usize)>,
    ) -> Option<Vec<Entry>> {
        if visiting.contains(&(m, d)) {
            let names: Vec<String> = visiting
                .iter()
                .chain(std::iter::once(&(m, d)))
                .map(|(mm, dd)| self.modules[*mm].decls[*dd].name.clone())
                .collect();
            let span = self.modules[m].decls[d].name_span;
            self.report(
                Code::Extends,
                span,
                format!("`extends` cycle: {}", names.join(" -> ")),
                "a scenario cannot extend itself",
            );
            return None;
        }
        visiting.push((m, d));
        let decl = &mut self.modules[m].decls[d];
        let own = if take {
            std::mem::take(&mut decl.entries)
        } else {
            decl.entries.clone()
        };
        let ext = decl.extends.clone();
        let before = self.reports.len();
        let result = match ext {
            None => Some(self.merge(Vec::new(), own, None)),
            Some((path, span)) => {
                let target = self.find(m, &path, span);
                match target {
                    Some((tm, td)) => {
                        let base = self.resolve(tm, td, false, visiting);
                        base.map(|b| {
                            let name = path.join(".");
                            self.merge(b, own, Some(&name))
                        })
                    }
                    None => None,
                }
            }
        };
        visiting.pop();
        // a composition error (a missing `override`, ...) stops here: checking the
        // half-merged scenario would only add follow-on errors
        if self.reports.len() > before {
            return None;
        }
        result
    }

    /// For a name without its import's namespace (`extends corridor`), the imports that
    /// define it: "write `base.corridor`".
    fn in_imports(&self, m: usize, path: &[String], name: &str) -> Option<String> {
        if path.len() != 1 {
            return None;
        }
        let found: Vec<String> = self.modules[m]
            .imports
            .iter()
            .filter(|(_, im)| self.modules[*im].decls.iter().any(|d| d.name == name))
            .map(|(ns, _)| format!("`{ns}.{name}`"))
            .collect();
        match found.as_slice() {
            [] => None,
            [one] => Some(format!(
                "`{name}` is defined in an imported file: write {one}"
            )),
            more => Some(format!(
                "`{name}` is defined in imported files: write one of {}",
                more.join(", ")
            )),
        }
    }

    fn find(&mut self, m: usize, path: &[String], span: Span) -> Option<(usize, usize)> {
        let (module, name) = match path {
            [n] => (m, n.as_str()),
            [ns, n] => match self.modules[m].imports.iter().find(|(x, _)| x == ns) {
                Some((_, im)) => (*im, n.as_str()),
                None if self.modules[m].failed.contains(ns) => return None,
                None => {
                    let names: Vec<&str> = self.modules[m]
                        .imports
                        .iter()
                        .map(|(x, _)| x.as_str())
                        .collect();
                    let hint = did_you_mean(ns, names.iter().copied()).unwrap_or_else(|| {
                        if names.is_empty() {
                            format!("import it first: `import \"{ns}.crowd\" as {ns}`")
                        } else {
                            format!("imports here: {}", names.join(", "))
                        }
                    });
                    self.report(Code::Import, span, format!("unknown import `{ns}`"), hint);
                    return None;
                }
            },
            _ => {
                self.report(
                    Code::WrongType,
                    span,
                    "malformed scenario reference",
                    "write `NAME` or `IMPORT.NAME`",
                );
                return None;
            }
        };
        match self.modules[module]
            .decls
            .iter()
            .position(|d| d.name == name)
        {
            Some(i) => Some((module, i)),
            None => {
                let names: Vec<String> = self.modules[module]
                    .decls
                    .iter()
                    .map(|d| d.name.clone())
                    .collect();
                let hint = self.in_imports(m, path, name).unwrap_or_else(|| {
                    did_you_mean(name, names.iter().map(|s| s.as_str()))
                        .unwrap_or_else(|| format!("defined there: {}", names.join(", ")))
                });
                self.report(
                    Code::Extends,
                    span,
                    format!("unknown scenario or base `{}`", path.join(".")),
                    hint,
                );
                None
            }
        }
    }

    /// The entries of `base` with `child`'s merged in: an entry with the identity of a
    /// base entry replaces it (`override`) or merges into its block; any other is added.
    /// Identities are looked up in a hash index, so merging is linear in the entries.
    fn merge(
        &mut self,
        base: Vec<Entry>,
        child: Vec<Entry>,
        base_name: Option<&str>,
    ) -> Vec<Entry> {
        let mut out = base;
        let mut index: HashMap<Identity, usize> = HashMap::with_capacity(out.len() + child.len());
        for (i, e) in out.iter().enumerate() {
            index.entry(identity(e)).or_insert(i);
        }
        for mut c in child {
            let is_override = std::mem::replace(&mut c.is_override, false);
            if c.key.name == "obstacle" {
                if is_override {
                    self.report(
                        Code::Extends,
                        c.key.span,
                        "`override` does not apply to `obstacle`",
                        "obstacles are added to the base's; remove `override`",
                    );
                }
                out.push(c);
                continue;
            }
            let id = identity(&c);
            if is_override && base_name.is_none() {
                self.report(
                    Code::Extends,
                    c.key.span,
                    format!("`override {}` in a scenario that extends nothing", id.0),
                    "remove `override`",
                );
                index.entry(id).or_insert(out.len());
                out.push(c);
                continue;
            }
            match index.get(&id).copied() {
                Some(j) => self.merge_into(&mut out[j], c, is_override, &id, base_name),
                None => {
                    if is_override {
                        let msg = match base_name {
                            Some(b) => {
                                format!("`override {}`: `{b}` does not set `{}`", id.0, id.0)
                            }
                            None => {
                                format!("`override {}` in a scenario that extends nothing", id.0)
                            }
                        };
                        self.report(Code::Extends, c.key.span, msg, "remove `override`");
                    }
                    index.insert(id, out.len());
                    out.push(c);
                }
            }
        }
        out
    }

    /// The child entry `c` (its `override` already taken off) meets the entry `target`
    /// of the same identity.
    fn merge_into(
        &mut self,
        target: &mut Entry,
        c: Entry,
        is_override: bool,
        id: &Identity,
        base_name: Option<&str>,
    ) {
        if is_override {
            *target = c;
            return;
        }
        if c.values == target.values
            && c.block.is_some()
            && let Some(bname) = base_name
            && let (Some(cb), Some(tb)) = (c.block, target.block.as_mut())
        {
            let base_entries = std::mem::take(&mut tb.entries);
            tb.entries = self.merge(base_entries, cb.entries, Some(bname));
            return;
        }
        let what = match &id.1 {
            Some(l) => format!("{} {l}", id.0),
            None => id.0.clone(),
        };
        let prev = target.key.span;
        let (msg, hint) = match base_name {
            Some(b) => (
                format!("`{what}` is already set by `{b}`"),
                format!("write `override {what} ...` to replace it"),
            ),
            None => (
                format!("duplicate `{what}`"),
                format!("`{what}` may appear once; remove one of them"),
            ),
        };
        self.reports.push(
            Report::new(Code::DuplicateKey, c.key.span.file, c.key.span.range(), msg)
                .label(prev.file, prev.range(), "set here")
                .hint(hint),
        );
    }

    fn expand(&mut self, name: &str, name_span: Span, entries: Vec<Entry>, out: &mut Vec<Member>) {
        let Some((sweeps, rest)) = self.sweeps(entries) else {
            return;
        };
        if sweeps.is_empty() {
            out.push((name.to_string(), Vec::new(), name_span, rest));
            return;
        }
        let total: usize = sweeps
            .iter()
            .map(|s| s.values.len())
            .try_fold(1usize, |a, n| a.checked_mul(n))
            .unwrap_or(usize::MAX);
        if total > MAX_SWEEP_MEMBERS {
            self.report(
                Code::Extends,
                sweeps[0].span,
                format!("the sweeps expand into {total} scenarios, more than {MAX_SWEEP_MEMBERS}"),
                "sweep fewer values or split the file",
            );
            return;
        }
        let mut idx = vec![0usize; sweeps.len()];
        loop {
            let Some(member) = self.member(name, name_span, &rest, &sweeps, &idx) else {
                return;
            };
            out.push(member);
            if !next_combination(&mut idx, &sweeps) {
                return;
            }
        }
    }

    /// The scenario's `sweep` entries (None after a malformed one, reported) and the others.
    fn sweeps(&mut self, entries: Vec<Entry>) -> Option<(Vec<Sweep>, Vec<Entry>)> {
        const MALFORMED: &str =
            "write `sweep PATH in [v1, v2, ...]`, e.g. `sweep planner.horizon in [4, 8, 12]`";
        let mut sweeps = Vec::new();
        let mut rest = Vec::new();
        let mut bad = false;
        for e in entries {
            if e.key.name != "sweep" {
                rest.push(e);
                continue;
            }
            let parts = match (e.values.as_slice(), &e.block) {
                ([p, kw, list], None) if kw.as_ident() == Some("in") => Some((p, list)),
                _ => None,
            };
            match parts.map(|(p, list)| (&p.kind, list)) {
                Some((ValueKind::Path(path), list)) => match &list.kind {
                    ValueKind::List(items) if !items.is_empty() => sweeps.push(Sweep {
                        path: path.clone(),
                        text: path.join("."),
                        values: items.clone(),
                        span: e.span,
                    }),
                    ValueKind::List(_) => {
                        self.report(
                            Code::Extends,
                            list.span,
                            "a sweep needs at least one value",
                            "write `sweep planner.horizon in [4, 8, 12]`",
                        );
                        bad = true;
                    }
                    _ => {
                        self.report(Code::Extends, e.span, "malformed sweep", MALFORMED);
                        bad = true;
                    }
                },
                _ => {
                    self.report(Code::Extends, e.span, "malformed sweep", MALFORMED);
                    bad = true;
                }
            }
        }
        (!bad).then_some((sweeps, rest))
    }

    /// The sweep member with value `idx[k]` of sweep `k` (None after a sweep path that names
    /// no entry, reported).
    fn member(
        &mut self,
        name: &str,
        name_span: Span,
        rest: &[Entry],
        sweeps: &[Sweep],
        idx: &[usize],
    ) -> Option<Member> {
        let mut entries = rest.to_vec();
        let mut bindings = Vec::new();
        let mut ok = true;
        for (sweep, &i) in sweeps.iter().zip(idx) {
            let v = &sweep.values[i];
            if let Err(msg) = set_path(&mut entries, &sweep.path, v, sweep.span) {
                self.report(
                    Code::Extends,
                    sweep.span,
                    msg,
                    "a sweep path names an entry by its keys, e.g. `planner.constraint`",
                );
                ok = false;
            }
            bindings.push(SweepBinding {
                key: sweep.text.clone(),
                value: format::value(v),
            });
        }
        if !ok {
            return None;
        }
        let label: Vec<String> = bindings
            .iter()
            .map(|b| format!("{}={}", b.key, b.value))
            .collect();
        Some((
            format!("{name}[{}]", label.join(",")),
            bindings,
            name_span,
            entries,
        ))
    }
}

/// A scenario to check: its name, its sweep bindings, where it is named, its entries.
type Member = (String, Vec<SweepBinding>, Span, Vec<Entry>);

/// A `sweep PATH in [...]` entry.
struct Sweep {
    path: Vec<String>,
    /// The path as written (`planner.horizon`).
    text: String,
    values: Vec<Value>,
    span: Span,
}

/// The next combination of sweep values (the last sweep varies fastest); false after the last.
fn next_combination(idx: &mut [usize], sweeps: &[Sweep]) -> bool {
    for k in (0..sweeps.len()).rev() {
        idx[k] += 1;
        if idx[k] < sweeps[k].values.len() {
            return true;
        }
        idx[k] = 0;
    }
    false
}

fn set_path(
    entries: &mut Vec<Entry>,
    path: &[String],
    value: &Value,
    span: Span,
) -> Result<(), String> {
    let Some(comp) = path.first() else {
        return Err("empty sweep path".into());
    };
    let labelled = LABELLED.contains(&comp.as_str());
    let (pos, rest) = if labelled && path.len() > 1 {
        (
            entries
                .iter()
                .position(|e| e.key.name == *comp && e.label() == Some(path[1].as_str())),
            &path[2..],
        )
    } else {
        (entries.iter().position(|e| e.key.name == *comp), &path[1..])
    };
    let pos = match pos {
        Some(p) => p,
        None if labelled => {
            return Err(format!(
                "sweep path `{}` names no entry of the scenario",
                path.join(".")
            ));
        }
        None => {
            entries.push(Entry {
                is_override: false,
                key: Ident {
                    name: comp.as_str().into(),
                    span,
                },
                values: Vec::new(),
                block: if rest.is_empty() {
                    None
                } else {
                    Some(Box::new(Block {
                        open_comment: None,
                        entries: Vec::new(),
                        closing: Vec::new(),
                        closing_blank: false,
                        span,
                    }))
                },
                trivia: Default::default(),
                span,
            });
            entries.len() - 1
        }
    };
    let e = &mut entries[pos];
    if rest.is_empty() {
        if e.block.is_some() {
            return Err(format!(
                "`{}` is a block; sweep one of its entries, e.g. `{}.KEY`",
                path.join("."),
                path.join(".")
            ));
        }
        e.values = vec![value.clone()];
        e.span = span;
        Ok(())
    } else {
        match e.block.as_mut() {
            Some(b) => set_path(&mut b.entries, rest, value, span),
            None => Err(format!("`{comp}` has no block to sweep into")),
        }
    }
}

/// `a/b/../c` -> `a/c` (lexically, for display only; `..` at the start is kept).
fn lexical_normal(p: &str) -> String {
    let absolute = p.starts_with('/');
    let mut parts: Vec<&str> = Vec::new();
    for c in p.split('/') {
        match c {
            "" | "." => {}
            ".." if parts.last().is_some_and(|l| *l != "..") => {
                parts.pop();
            }
            other => parts.push(other),
        }
    }
    let joined = parts.join("/");
    if absolute {
        format!("/{joined}")
    } else {
        joined
    }
}

/// A portable reason for an I/O error (no OS error numbers in messages).
fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        std::io::ErrorKind::IsADirectory => "it is a directory".into(),
        _ => e.to_string(),
    }
}
