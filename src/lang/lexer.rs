//! Tokens with byte offsets. Identifiers, numbers and comments are recognised with nom
//! over a `nom_locate` span; strings are scanned by hand (escapes). Errors are collected
//! and lexing continues after the bad character.

use nom::branch::alt;
use nom::bytes::complete::{tag, take_while, take_while1};
use nom::character::complete::{char, digit1, one_of};
use nom::combinator::{opt, recognize};
use nom::multi::many0;
use nom::{IResult, Parser};
use nom_locate::LocatedSpan;

use super::diagnostic::{Code, FileId, Report};

type In<'a> = LocatedSpan<&'a str>;

#[derive(Debug, Clone, PartialEq)]
pub enum Tok {
    Ident(Text),
    Number(Text),
    Str(Text),
    Punct(char),
    Newline,
    Comment(Text),
    Eof,
}

/// A token's text: shared, so that the parser's copies of a token allocate nothing.
pub type Text = std::rc::Rc<str>;

#[derive(Debug, Clone, PartialEq)]
pub struct Token {
    pub tok: Tok,
    pub start: usize,
    pub end: usize,
}

fn ident_part(i: In) -> IResult<In, In> {
    recognize((
        take_while1(|c: char| c.is_ascii_alphabetic() || c == '_'),
        take_while(|c: char| c.is_ascii_alphanumeric() || c == '_'),
    ))
    .parse(i)
}

fn path(i: In) -> IResult<In, In> {
    recognize((ident_part, many0((char('.'), ident_part)))).parse(i)
}

fn number(i: In) -> IResult<In, In> {
    recognize((
        opt(char('-')),
        digit1,
        opt((char('.'), digit1)),
        opt((one_of("eE"), opt(one_of("+-")), digit1)),
    ))
    .parse(i)
}

fn comment(i: In) -> IResult<In, In> {
    recognize((tag("#"), take_while(|c: char| c != '\n'))).parse(i)
}

fn word(i: In) -> IResult<In, (u8, In)> {
    alt((
        number.map(|s| (0u8, s)),
        path.map(|s| (1u8, s)),
        comment.map(|s| (2u8, s)),
    ))
    .parse(i)
}

/// Split `text` into tokens (always ending with `Eof`) and lexical errors.
pub fn lex(file: FileId, text: &str) -> (Vec<Token>, Vec<Report>) {
    let mut lexer = Lexer::new(file, text);
    let mut toks = Vec::new();
    loop {
        let t = lexer.next_token();
        let eof = t.tok == Tok::Eof;
        toks.push(t);
        if eof {
            return (toks, lexer.errs);
        }
    }
}

/// A lexer the parser pulls tokens from one at a time, so that no token vector is held
/// (the tokens of a 10 MB file took more memory than its syntax tree). After the end it
/// answers `Eof` again.
pub struct Lexer<'a> {
    file: FileId,
    text: &'a str,
    pos: usize,
    /// Lexical errors so far, in the order found.
    pub errs: Vec<Report>,
}

impl<'a> Lexer<'a> {
    pub fn new(file: FileId, text: &'a str) -> Self {
        // a UTF-8 byte-order mark at the start is not part of the text
        let pos = if text.starts_with('\u{feff}') { 3 } else { 0 };
        Lexer {
            file,
            text,
            pos,
            errs: Vec::new(),
        }
    }

    /// The next token (`Eof` at the end, and after it).
    pub fn next_token(&mut self) -> Token {
        let (file, text) = (self.file, self.text);
        let bytes = text.as_bytes();
        while self.pos < text.len() {
            let pos = self.pos;
            let c = bytes[pos];
            let (tok, end) = match c {
                b' ' | b'\t' | b'\r' => {
                    self.pos += 1;
                    continue;
                }
                b'\n' => (Tok::Newline, pos + 1),
                b'{' | b'}' | b'(' | b')' | b'[' | b']' | b',' | b':' | b';' | b'/' | b'^'
                | b'*' => (Tok::Punct(c as char), pos + 1),
                b'"' => {
                    let (tok, end, err) = string(file, text, pos);
                    self.errs.extend(err);
                    (tok, end)
                }
                _ => match word_at(file, text, pos, &mut self.errs) {
                    Some(found) => found,
                    None => {
                        let (report, end) = bad_characters(file, text, pos);
                        self.errs.push(report);
                        self.pos = end;
                        continue;
                    }
                },
            };
            self.pos = end;
            return Token {
                tok,
                start: pos,
                end,
            };
        }
        Token {
            tok: Tok::Eof,
            start: text.len(),
            end: text.len(),
        }
    }
}

/// A number, a (dotted) name or a comment starting at `pos` (nom over a located span
/// starting there), and where it ends; an out-of-range number is reported in `errs`. None
/// when no word starts at `pos`.
fn word_at(file: FileId, text: &str, pos: usize, errs: &mut Vec<Report>) -> Option<(Tok, usize)> {
    let (_, (kind, s)) = word(In::new(&text[pos..])).ok()?;
    let len = s.fragment().len();
    let lexeme = s.fragment().to_string();
    let end = pos + s.location_offset() + len;
    // a number glued to letters ("3m") is two tokens; fine
    if kind == 0
        && lexeme
            .parse::<f64>()
            .map(|v| !v.is_finite())
            .unwrap_or(true)
    {
        errs.push(
            Report::new(
                Code::NumberOutOfRange,
                file,
                pos..end,
                format!("number `{lexeme}` is out of range"),
            )
            .hint("numbers must be finite (NaN and infinity are not allowed)"),
        );
    }
    let tok = match kind {
        0 => Tok::Number(lexeme.into()),
        1 => Tok::Ident(lexeme.into()),
        _ => Tok::Comment(lexeme.trim_end().into()),
    };
    Some((tok, end))
}

/// What to write instead of the bad character `ch` (followed by `next`; `after_name` when
/// a name's letter or digit precedes it).
fn bad_character_hint(ch: char, next: char, after_name: bool) -> &'static str {
    match ch {
        '-' if after_name && (next.is_ascii_alphabetic() || next == '_') => {
            "names are letters, digits and `_`: write `a_b`, not `a-b`"
        }
        '-' | '.' => "numbers are written like `-1.5` or `0.5` (a digit before the point)",
        '=' => "write `key value` (no `=`)",
        '<' | '>' => "claims are words: `expect collision below 5 percent`, `at_least`, `at_most`",
        '%' => "write percentages as `5 percent`",
        '\'' => "strings use double quotes: `\"...\"`",
        _ => "expected a key, a value, a bracket or a comment",
    }
}

/// The error for a run of characters starting at `pos` that start no token (one error
/// for the whole run), and where the run ends.
fn bad_characters(file: FileId, text: &str, pos: usize) -> (Report, usize) {
    let rest = &text[pos..];
    let ch = rest.chars().next().unwrap_or('?');
    let len = ch.len_utf8();
    let next = rest[len..].chars().next().unwrap_or(' ');
    let after_name = pos > 0 && {
        let prev = text[..pos].chars().next_back().unwrap_or(' ');
        prev.is_ascii_alphanumeric() || prev == '_'
    };
    let hint = bad_character_hint(ch, next, after_name);
    // merge runs of bad characters into one error
    let mut end = pos + len;
    while end < text.len() {
        let nc = text[end..].chars().next().unwrap_or(' ');
        if nc.is_ascii_alphanumeric()
            || nc.is_ascii_whitespace()
            || "{}()[],:;/^*\"#_-.".contains(nc)
        {
            break;
        }
        end += nc.len_utf8();
    }
    let msg = if ch.is_control() || ch.is_whitespace() {
        format!("unexpected character `{}`", ch.escape_unicode())
    } else {
        format!("unexpected character `{ch}`")
    };
    (
        Report::new(Code::BadCharacter, file, pos..end, msg).hint(hint),
        end,
    )
}

fn string(file: FileId, text: &str, start: usize) -> (Tok, usize, Option<Report>) {
    let mut out = String::new();
    let mut chars = text[start + 1..].char_indices();
    while let Some((i, c)) = chars.next() {
        let at = start + 1 + i;
        match c {
            '"' => return (Tok::Str(out.into()), at + 1, None),
            '\n' => {
                return (
                    Tok::Str(out.into()),
                    at,
                    Some(
                        Report::new(Code::BadString, file, start..at, "unterminated string")
                            .hint("close the string with `\"` on the same line"),
                    ),
                );
            }
            '\\' => match chars.next() {
                Some((_, 'n')) => out.push('\n'),
                Some((_, 't')) => out.push('\t'),
                Some((_, '"')) => out.push('"'),
                Some((_, '\\')) => out.push('\\'),
                Some((j, other)) => {
                    let e = start + 1 + j;
                    return (
                        Tok::Str(out.into()),
                        skip_string(text, e),
                        Some(
                            Report::new(
                                Code::BadString,
                                file,
                                at..e + other.len_utf8(),
                                format!("unknown escape `\\{}`", other.escape_default()),
                            )
                            .hint("escapes are `\\\"`, `\\\\`, `\\n` and `\\t`"),
                        ),
                    );
                }
                None => break,
            },
            c => out.push(c),
        }
    }
    (
        Tok::Str(out.into()),
        text.len(),
        Some(
            Report::new(
                Code::BadString,
                file,
                start..text.len(),
                "unterminated string",
            )
            .hint("close the string with `\"`"),
        ),
    )
}

fn skip_string(text: &str, from: usize) -> usize {
    let rest = &text[from..];
    for (i, c) in rest.char_indices() {
        if c == '"' {
            return from + i + 1;
        }
        if c == '\n' {
            return from + i;
        }
    }
    text.len()
}
