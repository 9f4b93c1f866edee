//! Recursive-descent parser over the tokens of [`super::lexer`]. Errors are collected;
//! after an error the parser skips to the end of the entry (balancing brackets) and
//! continues, so independent errors are reported together. Nesting is bounded by
//! [`MAX_DEPTH`], so no input can overflow the stack.

use std::collections::HashMap;
use std::sync::Arc;

use super::ast::*;
use super::diagnostic::{Code, FileId, Report};
use super::lexer::{Lexer, Tok, Token};

/// Deepest nesting of blocks and brackets accepted.
pub const MAX_DEPTH: usize = 64;

/// Parse a whole file. Returns the tree (possibly partial) and every error found.
pub fn parse(file: FileId, text: &str) -> (File, Vec<Report>) {
    if text.len() as u64 >= MAX_FILE_BYTES {
        return (File::default(), vec![too_large(file, text.len())]);
    }
    let mut p = Parser {
        file,
        toks: Tokens::new(Lexer::new(file, text)),
        errs: Vec::new(),
        depth: 0,
        fatal: false,
        early_close: None,
        units: HashMap::new(),
        names: std::collections::HashSet::new(),
        stack: Stack::default(),
    };
    let (entries, closing, closing_blank) = p.entries(None);
    // lexical errors come first, and all of them (also after a fatal error)
    let mut errs = p.toks.finish();
    errs.append(&mut p.errs);
    let f = File {
        entries,
        closing,
        closing_blank,
    };
    if errs.is_empty() {
        match f.entries.first() {
            None => errs.push(
                Report::new(Code::LanguageVersion, file, 0..0, "empty scenario file")
                    .hint("a file starts with the language-version line `crowdspec 1`"),
            ),
            Some(e) if e.key.name != "crowdspec" => errs.push(
                Report::new(
                    Code::LanguageVersion,
                    file,
                    e.key.span.range(),
                    "missing language-version line",
                )
                .primary("expected `crowdspec 1` before this")
                .hint("add `crowdspec 1` as the first line"),
            ),
            _ => {}
        }
    }
    (f, errs)
}

struct Parser<'a> {
    file: FileId,
    toks: Tokens<'a>,
    errs: Vec<Report>,
    depth: usize,
    fatal: bool,
    /// The `{` and `}` of the first block (in closing order) whose `}` is alone on its
    /// line but indented unlike the line of its `{`: the brace to blame when another `}` is
    /// left over.
    early_close: Option<(Placed, Placed)>,
    /// One copy of each distinct unit read so far.
    units: HashMap<Vec<UnitAtom>, Arc<Vec<UnitAtom>>>,
    /// One copy of each distinct number text, key and call or argument name read so far.
    names: std::collections::HashSet<Name>,
    stack: Stack,
}

/// A token and where it stands on its line.
#[derive(Debug, Clone)]
struct Placed {
    t: Token,
    /// Indentation (bytes) of the token's line.
    indent: usize,
    /// The token is the first on its line.
    alone: bool,
}

/// The tokens the parser has pulled from the lexer but not consumed (at most three), and
/// the one consumed last.
struct Tokens<'a> {
    lexer: Lexer<'a>,
    ahead: std::collections::VecDeque<Placed>,
    /// The last token consumed (never `Eof`).
    prev: Option<Token>,
    /// Where the current line starts, and the start of its first token.
    line_start: usize,
    line_first: Option<usize>,
}

impl<'a> Tokens<'a> {
    fn new(lexer: Lexer<'a>) -> Self {
        Tokens {
            lexer,
            ahead: std::collections::VecDeque::new(),
            prev: None,
            line_start: 0,
            line_first: None,
        }
    }

    /// The token `k` places ahead (the `Eof` when the file ends before).
    fn at(&mut self, k: usize) -> &Placed {
        while self.ahead.len() <= k && self.ahead.back().is_none_or(|p| p.t.tok != Tok::Eof) {
            let t = self.lexer.next_token();
            let alone = self.line_first.is_none();
            let first = *self.line_first.get_or_insert(t.start);
            let indent = first.saturating_sub(self.line_start);
            if t.tok == Tok::Newline {
                self.line_start = t.end;
                self.line_first = None;
            }
            self.ahead.push_back(Placed { t, indent, alone });
        }
        let i = k.min(self.ahead.len() - 1);
        &self.ahead[i]
    }

    /// Consume the next token (the `Eof` stays).
    fn bump(&mut self) -> Placed {
        let next = self.at(0).clone();
        if next.t.tok != Tok::Eof {
            self.ahead.pop_front();
            self.prev = Some(next.t.clone());
        }
        next
    }

    /// Lex the rest of the file: every lexical error.
    fn finish(&mut self) -> Vec<Report> {
        while self.bump().t.tok != Tok::Eof {}
        std::mem::take(&mut self.lexer.errs)
    }
}

type PResult<T> = Result<T, ()>;

fn describe(t: &Tok) -> String {
    match t {
        Tok::Ident(s) => format!("`{s}`"),
        Tok::Number(s) => format!("number `{s}`"),
        Tok::Str(_) => "a string".into(),
        Tok::Punct(c) => format!("`{c}`"),
        Tok::Newline => "end of line".into(),
        Tok::Comment(_) => "a comment".into(),
        Tok::Eof => "end of file".into(),
    }
}

impl Parser<'_> {
    fn peek(&mut self) -> &Token {
        &self.toks.at(0).t
    }
    fn peek_at(&mut self, k: usize) -> &Token {
        &self.toks.at(k).t
    }
    fn bump(&mut self) -> Token {
        self.toks.bump().t
    }
    fn span(&self, start: usize, end: usize) -> Span {
        Span::new(self.file, start, end)
    }
    fn is_punct(&mut self, c: char) -> bool {
        self.peek().tok == Tok::Punct(c)
    }
    fn error(&mut self, r: Report) {
        self.errs.push(r);
    }
    fn unexpected(&mut self, what: &str, expected: &[&str]) {
        let t = self.peek().clone();
        let mut r = Report::new(
            Code::Syntax,
            self.file,
            t.start..t.end.max(t.start),
            format!("expected {what}, found {}", describe(&t.tok)),
        );
        if !expected.is_empty() {
            r = r.hint(format!("expected one of: {}", expected.join(", ")));
        }
        self.error(r);
    }

    fn enter(&mut self, open: &Token) -> PResult<()> {
        self.depth += 1;
        if self.depth > MAX_DEPTH {
            self.error(
                Report::new(
                    Code::TooDeep,
                    self.file,
                    open.start..open.end,
                    format!("nesting deeper than {MAX_DEPTH} levels"),
                )
                .hint("scenario files never need deep nesting; check for unbalanced brackets"),
            );
            self.fatal = true;
            return Err(());
        }
        Ok(())
    }

    /// Entries until `}` (when `closer` is given) or end of file. Returns the entries,
    /// the comments before the closer and whether a blank line precedes those comments.
    fn entries(&mut self, closer: Option<&Token>) -> (Vec<Entry>, Vec<String>, bool) {
        let mark = self.stack.entries.len();
        let mut trivia = PendingTrivia::default();
        loop {
            if self.fatal {
                break;
            }
            let t = self.peek().clone();
            match &t.tok {
                Tok::Newline | Tok::Punct(';') => {
                    self.bump();
                    if t.tok == Tok::Newline {
                        trivia.newline();
                    }
                }
                Tok::Comment(c) => {
                    self.bump();
                    trivia.comment(c);
                }
                Tok::Punct('}') if closer.is_some() => break,
                Tok::Punct('}') => {
                    self.unmatched_brace(&t);
                    self.bump();
                }
                Tok::Eof => {
                    if let Some(open) = closer {
                        self.unclosed_brace(&t, open);
                    }
                    break;
                }
                Tok::Ident(_) => {
                    let (blank_before, leading) = trivia.take_for_entry();
                    let marks = (self.stack.values.len(), self.stack.args.len());
                    match self.entry() {
                        Ok(mut e) => {
                            let mut trivia = e.trivia.take();
                            trivia.blank_before = blank_before;
                            trivia.leading = leading;
                            e.trivia = trivia.into();
                            self.stack.entries.push(e);
                        }
                        Err(()) => {
                            // the values and arguments the failed entry left half read
                            self.stack.values.truncate(marks.0);
                            self.stack.args.truncate(marks.1);
                            self.recover()
                        }
                    }
                }
                _ => {
                    self.unexpected("a key", &["a key (identifier)", "`}`", "a comment"]);
                    self.bump();
                    self.recover();
                }
            }
        }
        trivia.finish(self.stack.entries.drain(mark..).collect())
    }

    /// A `}` that closes nothing.
    fn unmatched_brace(&mut self, t: &Token) {
        let r = self.stray_brace(t).unwrap_or_else(|| {
            Report::new(
                Code::UnbalancedBrace,
                self.file,
                t.start..t.end,
                "unmatched `}`",
            )
            .hint("remove it, or add the `{` it closes")
        });
        self.error(r);
    }

    /// The end of the file `t` inside the block opened by `open`.
    fn unclosed_brace(&mut self, t: &Token, open: &Token) {
        self.error(
            Report::new(
                Code::UnbalancedBrace,
                self.file,
                t.start..t.end,
                "unexpected end of file: unclosed `{`",
            )
            .label(self.file, open.start..open.end, "this `{` is never closed")
            .hint("add the missing `}` (is the file truncated?)"),
        );
    }

    /// Skip to the end of the current entry, balancing brackets.
    fn recover(&mut self) {
        if self.fatal {
            return;
        }
        let mut depth: i64 = 0;
        loop {
            let t = self.peek().tok.clone();
            match t {
                Tok::Eof => return,
                Tok::Newline | Tok::Punct(';') if depth <= 0 => return,
                Tok::Punct('(' | '[' | '{') => depth += 1,
                Tok::Punct('}') if depth <= 0 => return,
                Tok::Punct(')' | ']' | '}') => depth -= 1,
                _ => {}
            }
            self.bump();
        }
    }

    /// One entry: `[override] key value* [{ block }]` and its terminator (a trailing
    /// comment goes into the entry's trivia).
    fn entry(&mut self) -> PResult<Entry> {
        let first = self.bump();
        let (is_override, key) = self.entry_key(&first)?;
        let mark = self.stack.values.len();
        while self.starts_value() {
            let v = self.value()?;
            self.stack.values.push(v);
        }
        let values = self.stack.values.drain(mark..).collect();
        let mut block = None;
        if self.is_punct('{') {
            block = Some(Box::new(self.block()?));
        }
        let end = self.toks.prev.as_ref().map_or(first.end, |t| t.end);
        let trivia = self.entry_terminator(&key, block.is_some())?;
        Ok(Entry {
            is_override,
            key,
            values,
            block,
            trivia: trivia.into(),
            span: self.span(first.start, end),
        })
    }

    /// The key of the entry whose first token `first` was just consumed, after an optional
    /// `override` (consumed too): whether the entry overrides, and the key. Err: `first` is no
    /// identifier, `override` has no key after it, or the key is a dotted path.
    fn entry_key(&mut self, first: &Token) -> PResult<(bool, Ident)> {
        let Tok::Ident(mut name) = first.tok.clone() else {
            return Err(());
        };
        let mut key_tok = first.clone();
        let mut is_override = false;
        if &*name == "override" {
            if let Tok::Ident(n) = self.peek().tok.clone() {
                is_override = true;
                key_tok = self.bump();
                name = n;
            } else {
                self.unexpected("the key to override after `override`", &["a key"]);
                return Err(());
            }
        }
        if name.contains('.') {
            self.error(
                Report::new(
                    Code::Syntax,
                    self.file,
                    key_tok.start..key_tok.end,
                    format!("`{name}` is not a key"),
                )
                .hint(
                    "keys are plain identifiers; dotted paths are values (`extends base.corridor`)",
                ),
            );
            return Err(());
        }
        let key = Ident {
            name: self.shared_name(&name),
            span: self.span(key_tok.start, key_tok.end),
        };
        Ok((is_override, key))
    }

    /// What ends the entry `key` (`has_block`: it has a block): a comment (consumed and
    /// returned as trailing trivia), or a new line, `;`, `}` or the end of the file (left
    /// for the caller). Err: anything else, reported here.
    fn entry_terminator(&mut self, key: &Ident, has_block: bool) -> PResult<Trivia> {
        let mut trivia = Trivia::default();
        // terminator
        match self.peek().tok.clone() {
            Tok::Comment(c) => {
                trivia.trailing = Some(c.to_string());
                self.bump();
            }
            Tok::Newline | Tok::Punct(';') | Tok::Punct('}') | Tok::Eof => {}
            Tok::Punct(c @ (':' | ',')) => {
                let t = self.peek().clone();
                let hint = if c == ':' {
                    "write `key value` (no `:` after the key)"
                } else {
                    "separate entries with a new line or `;` (commas separate items in `( )` and `[ ]`)"
                };
                self.error(
                    Report::new(
                        Code::Syntax,
                        self.file,
                        t.start..t.end,
                        format!("unexpected `{c}` after `{}`", key.name),
                    )
                    .hint(hint),
                );
                return Err(());
            }
            _ => {
                let expected: &[&str] = if has_block {
                    &["end of line"]
                } else {
                    &["a value", "`{`", "end of line"]
                };
                self.unexpected("end of the entry", expected);
                return Err(());
            }
        }
        Ok(trivia)
    }

    /// When a `}` is left over at the top level, the brace to blame is usually an earlier
    /// one that closed its block too early: the first `}` on its own line whose indentation
    /// is not that of the line that opened its block. None: no such brace.
    fn stray_brace(&self, left_over: &Token) -> Option<Report> {
        let (o, c) = self.early_close.as_ref()?;
        let (o, c) = (&o.t, &c.t);
        Some(
            Report::new(
                Code::UnbalancedBrace,
                self.file,
                c.start..c.end,
                "this `}` closes its block too early",
            )
            .primary("indented like an inner block, but it closes this one")
            .label(self.file, o.start..o.end, "the block it closes")
            .label(
                self.file,
                left_over.start..left_over.end,
                "so this `}` is left over",
            )
            .hint("remove the extra `}` (or add the `{` it was meant to close)"),
        )
    }

    fn block(&mut self) -> PResult<Block> {
        let open_placed = self.toks.bump();
        let open = open_placed.t.clone();
        self.enter(&open)?;
        let mut open_comment = None;
        if let Tok::Comment(c) = &self.peek().tok {
            open_comment = Some(c.to_string());
            self.bump();
        }
        let (entries, closing, closing_blank) = self.entries(Some(&open));
        self.depth -= 1;
        if self.fatal {
            return Err(());
        }
        let close_placed = self.toks.at(0).clone();
        let close = close_placed.t.clone();
        if close.tok != Tok::Punct('}') {
            return Err(());
        }
        if self.early_close.is_none()
            && close_placed.alone
            && close_placed.indent != open_placed.indent
        {
            self.early_close = Some((open_placed, close_placed));
        }
        self.bump();
        Ok(Block {
            open_comment,
            entries,
            closing,
            closing_blank,
            span: self.span(open.start, close.end),
        })
    }

    fn starts_value(&mut self) -> bool {
        matches!(
            self.peek().tok,
            Tok::Number(_) | Tok::Str(_) | Tok::Ident(_) | Tok::Punct('(') | Tok::Punct('[')
        )
    }

    /// Skip newlines inside brackets; comments there are an error.
    fn skip_nl(&mut self) {
        loop {
            match self.peek().tok.clone() {
                Tok::Newline => {
                    self.bump();
                }
                Tok::Comment(_) => {
                    let t = self.bump();
                    self.error(
                        Report::new(Code::CommentInBrackets, self.file, t.start..t.end, "comment inside brackets")
                            .hint("the formatter keeps comments only between entries: put it on the line above"),
                    );
                }
                _ => return,
            }
        }
    }

    /// One value: a number with an optional unit, a string, a path, a call (`name(...)` or
    /// `(...)`), or a list `[...]`.
    fn value(&mut self) -> PResult<Value> {
        let t = self.peek().clone();
        match t.tok.clone() {
            Tok::Number(text) => self.number_value(&t, &text),
            Tok::Str(s) => {
                self.bump();
                Ok(Value {
                    kind: ValueKind::Str(s.to_string()),
                    span: self.span(t.start, t.end),
                })
            }
            Tok::Ident(name) => self.name_value(&t, &name),
            Tok::Punct('(') => {
                let (args, end) = self.args()?;
                Ok(Value {
                    kind: ValueKind::Call { name: None, args },
                    span: self.span(t.start, end),
                })
            }
            Tok::Punct('[') => self.list_value(),
            _ => {
                self.unexpected("a value", &["a number", "a string", "a name", "`(`", "`[`"]);
                Err(())
            }
        }
    }

    /// The number `text` at token `t` (not yet consumed) and its optional unit.
    fn number_value(&mut self, t: &Token, text: &str) -> PResult<Value> {
        self.bump();
        let unit = self.unit()?;
        let end = unit.as_ref().map_or(t.end, |u| u.span.end as usize);
        Ok(Value {
            kind: ValueKind::Number {
                text: self.shared_name(text),
                unit,
            },
            span: self.span(t.start, end),
        })
    }

    /// The name `name` at token `t` (not yet consumed): a call when a `(` follows with no
    /// space (and the name is no dotted path), otherwise a path.
    fn name_value(&mut self, t: &Token, name: &str) -> PResult<Value> {
        self.bump();
        let next = self.peek().clone();
        if next.tok == Tok::Punct('(') && next.start == t.end && !name.contains('.') {
            let (args, end) = self.args()?;
            return Ok(Value {
                kind: ValueKind::Call {
                    name: Some(Box::new(Ident {
                        name: self.shared_name(name),
                        span: self.span(t.start, t.end),
                    })),
                    args,
                },
                span: self.span(t.start, end),
            });
        }
        Ok(Value {
            kind: ValueKind::Path(path_segments(name)),
            span: self.span(t.start, t.end),
        })
    }

    /// A list `[a, b, ...]` (new lines allowed between items, a trailing comma too), at its
    /// `[` (not yet consumed).
    fn list_value(&mut self) -> PResult<Value> {
        let open = self.bump();
        self.enter(&open)?;
        let mark = self.stack.values.len();
        loop {
            self.skip_nl();
            if self.is_punct(']') {
                break;
            }
            if !self.starts_value() {
                self.unclosed(&open, ']');
                return Err(());
            }
            let v = self.value()?;
            self.stack.values.push(v);
            self.skip_nl();
            if self.is_punct(',') {
                self.bump();
            } else if !self.is_punct(']') {
                self.unclosed(&open, ']');
                return Err(());
            }
        }
        let close = self.bump();
        self.depth -= 1;
        Ok(Value {
            kind: ValueKind::List(self.stack.values.drain(mark..).collect()),
            span: self.span(open.start, close.end),
        })
    }

    fn unclosed(&mut self, open: &Token, close: char) {
        let t = self.peek().clone();
        let prev = self.toks.prev.clone();
        let prev_number = matches!(prev.as_ref().map(|p| &p.tok), Some(Tok::Number(_)));
        if let (Tok::Ident(w), true) = (&t.tok, prev_number) {
            let hint = super::units::conversion_hint(w)
                .map(str::to_string)
                .or_else(|| {
                    super::diagnostic::did_you_mean(w, super::units::UNIT_HINTS.iter().copied())
                })
                .unwrap_or_else(|| format!("units: {}", super::units::UNIT_HINTS.join(", ")));
            self.error(
                Report::new(
                    Code::Unit,
                    self.file,
                    t.start..t.end,
                    format!("unknown unit `{w}`"),
                )
                .hint(hint),
            );
            return;
        }
        let prev_ident = match &prev {
            Some(Token {
                tok: Tok::Ident(w),
                end,
                ..
            }) if *end < t.start => Some((w.clone(), *end)),
            _ => None,
        };
        if let (Tok::Punct('('), Some((w, start))) = (&t.tok, prev_ident) {
            self.error(
                Report::new(
                    Code::Syntax,
                    self.file,
                    start..t.end,
                    format!("space between `{w}` and `(`"),
                )
                .hint(format!(
                    "remove the space: `{w}(...)` is a call, `{w} (...)` a name and a separate tuple"
                )),
            );
            return;
        }
        let what = if t.tok == Tok::Eof {
            "unexpected end of file".to_string()
        } else {
            format!("expected `,` or `{close}`, found {}", describe(&t.tok))
        };
        self.error(
            Report::new(Code::Syntax, self.file, t.start..t.end.max(t.start), what)
                .label(
                    self.file,
                    open.start..open.end,
                    format!("`{}` opened here", open_char(close)),
                )
                .hint(format!("separate items with `,` and close with `{close}`")),
        );
    }

    fn args(&mut self) -> PResult<(Vec<Arg>, usize)> {
        let open = self.bump();
        self.enter(&open)?;
        let mark = self.stack.args.len();
        loop {
            self.skip_nl();
            if self.is_punct(')') {
                break;
            }
            if !self.starts_value() {
                self.unclosed(&open, ')');
                return Err(());
            }
            let mut name = None;
            if let Tok::Ident(n) = self.peek().tok.clone()
                && self.peek_at(1).tok == Tok::Punct(':')
                && !n.contains('.')
            {
                let t = self.bump();
                self.bump();
                self.skip_nl();
                name = Some(Box::new(Ident {
                    name: self.shared_name(&n),
                    span: self.span(t.start, t.end),
                }));
            }
            let value = self.value()?;
            self.stack.args.push(Arg { name, value });
            self.skip_nl();
            if self.is_punct(',') {
                self.bump();
            } else if !self.is_punct(')') {
                self.unclosed(&open, ')');
                return Err(());
            }
        }
        let close = self.bump();
        self.depth -= 1;
        Ok((self.stack.args.drain(mark..).collect(), close.end))
    }

    /// A compound unit the language does not have, such as `km/h`: named whole, with the
    /// conversion it needs (not "found `/`").
    fn unknown_compound_unit(&mut self) {
        let first = self.bump();
        let mut text = match &first.tok {
            Tok::Ident(n) => n.to_string(),
            _ => String::new(),
        };
        let mut end = first.end;
        while self.is_punct('/') {
            let Tok::Ident(n) = self.peek_at(1).tok.clone() else {
                break;
            };
            self.bump();
            end = self.bump().end;
            text.push('/');
            text.push_str(&n);
        }
        let hint = super::units::conversion_hint(&text)
            .map(str::to_string)
            .unwrap_or_else(|| format!("units: {}", super::units::UNIT_HINTS.join(", ")));
        self.error(
            Report::new(
                Code::Unit,
                self.file,
                first.start..end,
                format!("unknown unit `{text}`"),
            )
            .hint(hint),
        );
    }

    /// The one copy of the text `s`.
    fn shared_name(&mut self, s: &str) -> Name {
        if let Some(shared) = self.names.get(s) {
            return shared.clone();
        }
        let shared = Name::from(s);
        self.names.insert(shared.clone());
        shared
    }

    /// The one copy of the unit `atoms`.
    fn shared_unit(&mut self, atoms: Vec<UnitAtom>) -> Arc<Vec<UnitAtom>> {
        if let Some(shared) = self.units.get(&atoms) {
            return shared.clone();
        }
        let shared = Arc::new(atoms.clone());
        self.units.insert(atoms, shared.clone());
        shared
    }

    fn unit(&mut self) -> PResult<Option<Unit>> {
        let t = self.peek().clone();
        let Tok::Ident(name) = &t.tok else {
            return Ok(None);
        };
        if !UNIT_NAMES.contains(&&**name) {
            if self.peek_at(1).tok == Tok::Punct('/')
                && matches!(self.peek_at(2).tok, Tok::Ident(_))
            {
                self.unknown_compound_unit();
                return Err(());
            }
            return Ok(None);
        }
        let mut atoms = Vec::new();
        let mut end;
        let mut divide = false;
        loop {
            let at = self.bump();
            let Tok::Ident(n) = at.tok.clone() else {
                return Err(());
            };
            end = at.end;
            let mut power = 1;
            if self.is_punct('^') {
                self.bump();
                let p = self.peek().clone();
                match &p.tok {
                    Tok::Number(s) if s.parse::<i32>().is_ok() => {
                        power = s.parse::<i32>().unwrap_or(1);
                        end = p.end;
                        self.bump();
                    }
                    _ => {
                        self.unexpected(
                            "an integer exponent after `^`",
                            &["an integer such as `2`"],
                        );
                        return Err(());
                    }
                }
            }
            atoms.push(UnitAtom {
                divide,
                name: n.to_string(),
                power,
            });
            if self.is_punct('/') || self.is_punct('*') {
                divide = self.is_punct('/');
                self.bump();
                match &self.peek().tok {
                    Tok::Ident(n) if UNIT_NAMES.contains(&&**n) => continue,
                    _ => {
                        let expected: Vec<String> =
                            UNIT_NAMES.iter().map(|u| format!("`{u}`")).collect();
                        let e: Vec<&str> = expected.iter().map(|s| s.as_str()).collect();
                        self.unexpected("a unit", &e);
                        return Err(());
                    }
                }
            }
            break;
        }
        Ok(Some(Unit {
            atoms: self.shared_unit(atoms),
            span: self.span(t.start, end),
        }))
    }
}

/// The error for a file of `len` bytes, too large for the spans' `u32` offsets.
fn too_large(file: FileId, len: usize) -> Report {
    Report::new(
        Code::TooDeep,
        file,
        0..0,
        format!("the file is too large: {len} bytes, the limit is {MAX_FILE_BYTES}"),
    )
    .hint("split the scenarios over several files and `import` them")
}

/// The segments of the dotted path `name`, in a vector of exactly their number.
fn path_segments(name: &str) -> Vec<String> {
    let mut v = Vec::with_capacity(name.matches('.').count() + 1);
    v.extend(name.split('.').map(str::to_string));
    v
}

/// The items being read of every entry, list and call open at once, one stack each: each
/// pushes its items above the mark it took and moves them out in one allocation of exactly
/// their number when it ends (the tree of a large file is held whole; a vector grown by
/// pushes holds up to four times what it needs, and shrinking it afterwards leaves holes).
#[derive(Default)]
struct Stack {
    values: Vec<Value>,
    args: Vec<Arg>,
    entries: Vec<Entry>,
}

fn open_char(close: char) -> char {
    match close {
        ')' => '(',
        ']' => '[',
        _ => '{',
    }
}

/// The comments and blank lines read since the last entry, waiting for the next one (or
/// for the block's end).
#[derive(Default)]
struct PendingTrivia {
    /// Comment lines; "" separates paragraphs.
    pending: Vec<String>,
    /// A blank line precedes the first pending comment.
    pending_blank: bool,
    /// A blank line since the last comment or entry.
    blank: bool,
    /// Newlines since the last comment or entry.
    newlines: usize,
    /// A comment or entry has been read in this block.
    seen_content: bool,
}

impl PendingTrivia {
    fn newline(&mut self) {
        self.newlines += 1;
        if self.newlines >= 2 && self.seen_content {
            self.blank = true;
        }
    }

    fn comment(&mut self, c: &str) {
        if self.pending.is_empty() {
            self.pending_blank = self.blank;
        } else if self.blank {
            self.pending.push(String::new());
        }
        self.blank = false;
        self.pending.push(c.to_string());
        self.newlines = 0;
        self.seen_content = true;
    }

    /// An entry starts: whether a blank line precedes it (or its comments), and its leading
    /// comments (with a blank line between them and the entry kept as "").
    fn take_for_entry(&mut self) -> (bool, Vec<String>) {
        let blank_before = if self.pending.is_empty() {
            self.blank
        } else {
            self.pending_blank
        };
        let mut leading = std::mem::take(&mut self.pending);
        if !leading.is_empty() && self.blank {
            leading.push(String::new());
        }
        self.blank = false;
        self.pending_blank = false;
        self.newlines = 0;
        self.seen_content = true;
        (blank_before, leading)
    }

    /// The block ends: its entries, the comments left before the closer and whether a blank
    /// line precedes them.
    fn finish(self, entries: Vec<Entry>) -> (Vec<Entry>, Vec<String>, bool) {
        (entries, self.pending, self.pending_blank)
    }
}
