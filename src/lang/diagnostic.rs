//! Diagnostics as data: every error carries its file, byte span, line and column, a
//! message, secondary labels and an optional hint. Rendering (codespan-reporting) happens
//! only in [`Diagnostics::render`].

use std::fmt;
use std::ops::Range;
use std::path::PathBuf;

use codespan_reporting::diagnostic as cs;
use codespan_reporting::files::{self, Files, SimpleFiles};
use codespan_reporting::term;

pub use super::codes::Code;

/// Index of a source file in a [`SourceMap`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct FileId(pub u32);

/// One loaded source file.
#[derive(Debug, Clone)]
pub struct SourceFile {
    /// Name as shown in diagnostics (the path as given, or a label such as `<stdin>`).
    pub name: String,
    /// Where the file was read from (None for in-memory text).
    pub path: Option<PathBuf>,
    pub text: String,
    line_starts: Vec<usize>,
}

impl SourceFile {
    pub fn new(name: impl Into<String>, path: Option<PathBuf>, text: String) -> Self {
        let mut line_starts = vec![0];
        line_starts.extend(text.match_indices('\n').map(|(i, _)| i + 1));
        SourceFile {
            name: name.into(),
            path,
            text,
            line_starts,
        }
    }

    /// 1-based line and column (column counted in characters) of a byte offset.
    pub fn line_col(&self, offset: usize) -> (usize, usize) {
        let offset = offset.min(self.text.len());
        let line = match self.line_starts.binary_search(&offset) {
            Ok(i) => i,
            Err(i) => i - 1,
        };
        let start = self.line_starts[line];
        let mut end = offset;
        while !self.text.is_char_boundary(end) {
            end -= 1;
        }
        let col = self.text[start..end].chars().count() + 1;
        (line + 1, col)
    }
}

/// All files loaded while compiling (the root file and its imports).
#[derive(Debug, Clone, Default)]
pub struct SourceMap {
    pub files: Vec<SourceFile>,
}

impl SourceMap {
    pub fn add(&mut self, file: SourceFile) -> FileId {
        self.files.push(file);
        FileId((self.files.len() - 1) as u32)
    }
    pub fn get(&self, id: FileId) -> &SourceFile {
        &self.files[id.0 as usize]
    }
}

/// At most this many diagnostics are kept (the rest are counted in the last one's hint).
pub const MAX_DIAGNOSTICS: usize = 50;

/// A located message before it is attached to its source text.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The kind of diagnostic (its stable code and explanation).
    pub code: Code,
    pub file: FileId,
    pub span: Range<usize>,
    pub message: String,
    pub labels: Vec<(FileId, Range<usize>, String)>,
    pub hint: Option<String>,
    /// Label text under the primary span (empty: none).
    pub primary_label: String,
}

impl Report {
    pub fn new(code: Code, file: FileId, span: Range<usize>, message: impl Into<String>) -> Self {
        Report {
            code,
            file,
            span,
            message: message.into(),
            labels: Vec::new(),
            hint: None,
            primary_label: String::new(),
        }
    }
    pub fn hint(mut self, hint: impl Into<String>) -> Self {
        self.hint = Some(hint.into());
        self
    }
    pub fn maybe_hint(mut self, hint: Option<String>) -> Self {
        if hint.is_some() {
            self.hint = hint;
        }
        self
    }
    pub fn label(mut self, file: FileId, span: Range<usize>, message: impl Into<String>) -> Self {
        self.labels.push((file, span, message.into()));
        self
    }
    pub fn primary(mut self, message: impl Into<String>) -> Self {
        self.primary_label = message.into();
        self
    }
}

/// A secondary location of a diagnostic.
#[derive(Debug, Clone, PartialEq)]
pub struct Label {
    pub file: String,
    pub span: Range<usize>,
    pub line: usize,
    pub column: usize,
    pub message: String,
}

/// One error, as data.
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    /// The kind of diagnostic: `code.as_str()` is shown (`error[E0016]`); `crowdspec
    /// explain CODE` prints its explanation.
    pub code: Code,
    /// File name as shown (the path as given on the command line or in the `import`).
    pub file: String,
    /// Byte range in the file.
    pub span: Range<usize>,
    /// 1-based line of `span.start`.
    pub line: usize,
    /// 1-based column (characters) of `span.start`.
    pub column: usize,
    pub message: String,
    pub primary_label: String,
    pub labels: Vec<Label>,
    pub hint: Option<String>,
    file_id: FileId,
    label_ids: Vec<FileId>,
}

/// A non-empty list of errors with the sources they point into.
#[derive(Debug, Clone)]
pub struct Diagnostics {
    pub data: Vec<Diagnostic>,
    sources: SourceMap,
}

impl Diagnostics {
    /// Attach reports to their sources (deduplicated, in order of file then position).
    pub fn from_reports(mut reports: Vec<Report>, sources: &SourceMap) -> Self {
        reports.sort_by_key(|r| (r.file.0, r.span.start));
        let mut unique: Vec<Report> = Vec::with_capacity(reports.len());
        for r in reports {
            if !unique.iter().rev().take(16).any(|u| *u == r) {
                unique.push(r);
            }
        }
        let mut reports = unique;
        if reports.len() > MAX_DIAGNOSTICS {
            let dropped = reports.len() - MAX_DIAGNOSTICS;
            reports.truncate(MAX_DIAGNOSTICS);
            if let Some(last) = reports.last_mut() {
                let note = format!("{dropped} more errors not shown");
                last.hint = Some(match last.hint.take() {
                    Some(h) => format!("{h}\n{note}"),
                    None => note,
                });
            }
        }
        let data = reports
            .into_iter()
            .map(|r| {
                let f = sources.get(r.file);
                let (line, column) = f.line_col(r.span.start);
                let labels = r
                    .labels
                    .iter()
                    .map(|(id, span, msg)| {
                        let lf = sources.get(*id);
                        let (line, column) = lf.line_col(span.start);
                        Label {
                            file: lf.name.clone(),
                            span: span.clone(),
                            line,
                            column,
                            message: msg.clone(),
                        }
                    })
                    .collect();
                Diagnostic {
                    code: r.code,
                    file: f.name.clone(),
                    span: r.span.clone(),
                    line,
                    column,
                    message: r.message,
                    primary_label: r.primary_label,
                    labels,
                    hint: r.hint,
                    file_id: r.file,
                    label_ids: r.labels.iter().map(|l| l.0).collect(),
                }
            })
            .collect();
        Diagnostics {
            data,
            sources: sources.clone(),
        }
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
    pub fn iter(&self) -> impl Iterator<Item = &Diagnostic> {
        self.data.iter()
    }

    /// Render every diagnostic (codespan-reporting), with ANSI colours when `color`.
    pub fn render(&self, color: bool) -> String {
        let mut files = SimpleFiles::new();
        for f in &self.sources.files {
            files.add(f.name.clone(), f.text.clone());
        }
        let config = term::Config::default();
        let mut out = String::new();
        for d in &self.data {
            let mut labels = vec![
                cs::Label::primary(
                    d.file_id.0 as usize,
                    clamp(&self.sources, d.file_id, &d.span),
                )
                .with_message(d.primary_label.clone()),
            ];
            for (l, id) in d.labels.iter().zip(&d.label_ids) {
                labels.push(
                    cs::Label::secondary(id.0 as usize, clamp(&self.sources, *id, &l.span))
                        .with_message(l.message.clone()),
                );
            }
            let mut notes = Vec::new();
            if self.sources.get(d.file_id).text.is_empty() {
                // nothing to show: name the file instead of drawing an empty snippet
                labels.clear();
                notes.push(format!("in `{}`", d.file));
            }
            if let Some(h) = &d.hint {
                notes.push(format!("hint: {h}"));
            }
            let diag = cs::Diagnostic::error()
                .with_code(d.code.as_str())
                .with_message(d.message.clone())
                .with_labels(labels)
                .with_notes(notes);
            // a very long source line is shown as a window around the span
            let windowed = self.window(d);
            let (files_ref, diag) = match &windowed {
                Some((wf, shift)) => {
                    let wf = WindowFiles {
                        files: wf,
                        window: Some((d.file_id.0 as usize, shift, self.sources.get(d.file_id))),
                    };
                    let mut diag = shift_diagnostic(diag, d.file_id, shift, d);
                    diag.notes.insert(
                        0,
                        format!(
                            "at {}:{}:{} (a line of {} bytes, shown around the error)",
                            d.file,
                            d.line,
                            d.column,
                            shift.line_end - shift.line_start
                        ),
                    );
                    (wf, diag)
                }
                None => (
                    WindowFiles {
                        files: &files,
                        window: None,
                    },
                    diag,
                ),
            };
            if color {
                let mut buf = term::termcolor::Buffer::ansi();
                let styles = term::Styles::default();
                let mut w = term::StylesWriter::new(&mut buf, &styles);
                if term::emit_to_write_style(&mut w, &config, &files_ref, &diag).is_ok() {
                    out.push_str(&String::from_utf8_lossy(buf.as_slice()));
                }
            } else if let Ok(s) = term::emit_into_string(&config, &files_ref, &diag) {
                out.push_str(&s);
            }
        }
        out
    }
}

/// Longest source line drawn in full; longer lines are cut to a window around the span.
pub const MAX_SHOWN_LINE: usize = 200;

/// How offsets of one file move when its long line is windowed.
struct Shift {
    line_start: usize,
    line_end: usize,
    win_start: usize,
    win_end: usize,
    prefix: usize,
    new_line_len: usize,
}

/// The files as drawn, where one long line may be windowed: columns (the header's
/// `file:line:column`) are those of the original line, not of the window.
struct WindowFiles<'f> {
    files: &'f SimpleFiles<String, String>,
    /// The windowed file's id, how it was cut, and its original text.
    window: Option<(usize, &'f Shift, &'f SourceFile)>,
}

impl<'a, 'f: 'a> Files<'a> for WindowFiles<'f> {
    type FileId = usize;
    type Name = String;
    type Source = &'a str;

    fn name(&'a self, id: usize) -> Result<String, files::Error> {
        self.files.name(id)
    }
    fn source(&'a self, id: usize) -> Result<&'a str, files::Error> {
        self.files.source(id)
    }
    fn line_index(&'a self, id: usize, byte_index: usize) -> Result<usize, files::Error> {
        self.files.line_index(id, byte_index)
    }
    fn line_range(&'a self, id: usize, line_index: usize) -> Result<Range<usize>, files::Error> {
        self.files.line_range(id, line_index)
    }
    fn column_number(
        &'a self,
        id: usize,
        line_index: usize,
        byte_index: usize,
    ) -> Result<usize, files::Error> {
        if let Some((wid, shift, original)) = self.window
            && wid == id
            && (shift.line_start..=shift.line_start + shift.new_line_len).contains(&byte_index)
        {
            return Ok(original.line_col(shift.unmap(byte_index)).1);
        }
        let source = self.files.source(id)?;
        let range = self.files.line_range(id, line_index)?;
        Ok(files::column_index(source, range, byte_index) + 1)
    }
}

impl Shift {
    /// The original offset of a byte of the windowed line (the inverse of [`Shift::map`]).
    fn unmap(&self, windowed: usize) -> usize {
        let in_window = windowed.saturating_sub(self.line_start + self.prefix);
        (self.win_start + in_window).min(self.win_end)
    }

    fn map(&self, off: usize) -> usize {
        if off < self.line_start {
            off
        } else if off > self.line_end {
            off - (self.line_end - self.line_start) + self.new_line_len
        } else {
            let o = off.clamp(self.win_start, self.win_end);
            self.line_start + self.prefix + (o - self.win_start)
        }
    }
}

fn shift_diagnostic(
    mut diag: cs::Diagnostic<usize>,
    file: FileId,
    shift: &Shift,
    d: &Diagnostic,
) -> cs::Diagnostic<usize> {
    let mut notes = Vec::new();
    let mut labels = Vec::new();
    for (i, mut l) in std::mem::take(&mut diag.labels).into_iter().enumerate() {
        if l.file_id == file.0 as usize {
            let on_line = l.range.start >= shift.line_start && l.range.start <= shift.line_end;
            let outside = l.range.start < shift.win_start || l.range.start > shift.win_end;
            if i > 0 && on_line && outside {
                // a secondary label cut off by the window: name its position instead
                if let Some(x) = d.labels.get(i - 1) {
                    notes.push(format!("{} (at {}:{})", x.message, x.line, x.column));
                }
                continue;
            }
            l.range = shift.map(l.range.start)..shift.map(l.range.end);
        }
        labels.push(l);
    }
    diag.labels = labels;
    notes.append(&mut diag.notes);
    diag.notes = notes;
    diag
}

impl Diagnostics {
    fn window(&self, d: &Diagnostic) -> Option<(SimpleFiles<String, String>, Shift)> {
        let text = &self.sources.get(d.file_id).text;
        let start = d.span.start.min(text.len());
        let line_start = text[..start].rfind('\n').map(|i| i + 1).unwrap_or(0);
        let line_end = text[start..]
            .find('\n')
            .map(|i| start + i)
            .unwrap_or(text.len());
        if line_end - line_start <= MAX_SHOWN_LINE {
            return None;
        }
        let floor = |mut i: usize| {
            while !text.is_char_boundary(i) {
                i -= 1;
            }
            i
        };
        let win_start = floor(start.saturating_sub(60).max(line_start));
        let end = d.span.end.clamp(start, start + 100);
        let win_end = floor((end + 60).min(line_end));
        let prefix = if win_start > line_start { "…" } else { "" };
        let suffix = if win_end < line_end { "…" } else { "" };
        let mut files = SimpleFiles::new();
        let mut shift = None;
        for (i, f) in self.sources.files.iter().enumerate() {
            if i == d.file_id.0 as usize {
                let mut t = String::with_capacity(text.len().min(line_start + 400) + 400);
                t.push_str(&text[..line_start]);
                t.push_str(prefix);
                t.push_str(&text[win_start..win_end]);
                t.push_str(suffix);
                let new_line_len = t.len() - line_start;
                t.push_str(&text[line_end..]);
                shift = Some(Shift {
                    line_start,
                    line_end,
                    win_start,
                    win_end,
                    prefix: prefix.len(),
                    new_line_len,
                });
                files.add(f.name.clone(), t);
            } else {
                files.add(f.name.clone(), f.text.clone());
            }
        }
        shift.map(|s| (files, s))
    }
}

fn clamp(sources: &SourceMap, id: FileId, span: &Range<usize>) -> Range<usize> {
    let text = &sources.get(id).text;
    let mut s = span.start.min(text.len());
    let mut e = span.end.min(text.len()).max(s);
    while !text.is_char_boundary(s) {
        s -= 1;
    }
    while !text.is_char_boundary(e) {
        e += 1;
    }
    s..e
}

impl fmt::Display for Diagnostics {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.render(false))
    }
}

impl std::error::Error for Diagnostics {}

/// "did you mean" by Jaro-Winkler / Levenshtein similarity.
pub fn did_you_mean<'a>(
    word: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<String> {
    let mut best: Option<(f64, &str)> = None;
    for c in candidates {
        let score = strsim::jaro_winkler(word, c);
        let lev = strsim::levenshtein(word, c);
        if (score >= 0.8 || lev <= 2.max(word.len() / 3)) && best.is_none_or(|(s, _)| score > s) {
            best = Some((score, c));
        }
    }
    best.map(|(_, c)| format!("did you mean `{c}`?"))
}
