//! The syntax tree: a file is a list of entries; an entry is a key, values and an
//! optional block. Every node carries a byte [`Span`].
//!
//! `Span`'s `PartialEq` always answers `true`, so comparing two trees compares their
//! content only (the round-trip property `parse(format(ast)) == ast` ignores where
//! things were). Tests that pin spans compare `start` / `end` explicitly.
//!
//! Offsets are `u32`s (a span is 12 bytes, not 24: the tree of a large file holds tens of
//! spans per line); the parser refuses files of [`MAX_FILE_BYTES`] or more, so no offset
//! wraps.

use super::diagnostic::FileId;

/// Files the parser reads are shorter than this (the offsets of a [`Span`] are `u32`s).
pub const MAX_FILE_BYTES: u64 = u32::MAX as u64;

#[derive(Debug, Clone, Copy, Default)]
pub struct Span {
    pub file: FileId,
    pub start: u32,
    pub end: u32,
}

impl PartialEq for Span {
    fn eq(&self, _other: &Span) -> bool {
        true
    }
}

impl Span {
    /// The span of bytes `start..end` of `file` (offsets below [`MAX_FILE_BYTES`], which
    /// the parser checks).
    pub fn new(file: FileId, start: usize, end: usize) -> Self {
        Span {
            file,
            start: start as u32,
            end: end as u32,
        }
    }
    pub fn range(&self) -> std::ops::Range<usize> {
        self.start as usize..self.end as usize
    }
    pub fn to(&self, other: Span) -> Span {
        Span {
            end: other.end.max(self.start),
            ..*self
        }
    }
}

/// Text that many nodes share: the parser keeps one copy of each distinct number as
/// written and of each key and call name (a large file writes the same few many times). Reads as a `str`. A
/// thin pointer (8 bytes, an `Arc<str>` is 16): numbers are the most common value.
#[derive(Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Name(std::sync::Arc<Box<str>>);

impl Name {
    pub fn as_str(&self) -> &str {
        &self.0
    }
}

impl std::ops::Deref for Name {
    type Target = str;
    fn deref(&self) -> &str {
        &self.0
    }
}

impl std::borrow::Borrow<str> for Name {
    fn borrow(&self) -> &str {
        &self.0
    }
}

impl std::fmt::Debug for Name {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Debug::fmt(self.as_str(), f)
    }
}

impl std::fmt::Display for Name {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl From<&str> for Name {
    fn from(s: &str) -> Name {
        Name(std::sync::Arc::new(s.into()))
    }
}

impl From<String> for Name {
    fn from(s: String) -> Name {
        Name(std::sync::Arc::new(s.into_boxed_str()))
    }
}

impl PartialEq<str> for Name {
    fn eq(&self, other: &str) -> bool {
        self.as_str() == other
    }
}

impl PartialEq<String> for Name {
    fn eq(&self, other: &String) -> bool {
        self.as_str() == other
    }
}

impl PartialEq<Name> for str {
    fn eq(&self, other: &Name) -> bool {
        self == other.as_str()
    }
}

impl PartialEq<Name> for &str {
    fn eq(&self, other: &Name) -> bool {
        *self == other.as_str()
    }
}

impl PartialEq<&str> for Name {
    fn eq(&self, other: &&str) -> bool {
        self.as_str() == *other
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Ident {
    /// Shared: the parser keeps one copy of each distinct key and call name.
    pub name: Name,
    pub span: Span,
}

/// Comments and blank lines kept by the formatter.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trivia {
    /// A blank line precedes this entry (or its leading comments).
    pub blank_before: bool,
    /// Comment lines before the entry, without the `#`.
    pub leading: Vec<String>,
    /// A comment at the end of the entry's line.
    pub trailing: Option<String>,
}

/// An entry's [`Trivia`], boxed and absent when there is none (most entries have none: an
/// inline `Trivia` made every entry 48 bytes larger). Reads and writes as a `Trivia`;
/// compares and prints as one.
#[derive(Clone, Default)]
pub struct EntryTrivia(Option<Box<Trivia>>);

/// What an entry without trivia reads as.
static NO_TRIVIA: Trivia = Trivia {
    blank_before: false,
    leading: Vec::new(),
    trailing: None,
};

impl EntryTrivia {
    /// The trivia, leaving none.
    pub fn take(&mut self) -> Trivia {
        self.0.take().map(|t| *t).unwrap_or_default()
    }
}

impl From<Trivia> for EntryTrivia {
    fn from(t: Trivia) -> EntryTrivia {
        if t == NO_TRIVIA {
            EntryTrivia(None)
        } else {
            EntryTrivia(Some(Box::new(t)))
        }
    }
}

impl std::ops::Deref for EntryTrivia {
    type Target = Trivia;
    fn deref(&self) -> &Trivia {
        self.0.as_deref().unwrap_or(&NO_TRIVIA)
    }
}

impl std::ops::DerefMut for EntryTrivia {
    fn deref_mut(&mut self) -> &mut Trivia {
        self.0.get_or_insert_with(Default::default)
    }
}

impl PartialEq for EntryTrivia {
    fn eq(&self, other: &EntryTrivia) -> bool {
        **self == **other
    }
}

impl std::fmt::Debug for EntryTrivia {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Debug::fmt(&**self, f)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Written `override KEY ...`.
    pub is_override: bool,
    pub key: Ident,
    pub values: Vec<Value>,
    /// Boxed: most entries have none, and an inline block made every entry 80 bytes larger.
    pub block: Option<Box<Block>>,
    pub trivia: EntryTrivia,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Block {
    /// A comment on the line of the opening `{`.
    pub open_comment: Option<String>,
    pub entries: Vec<Entry>,
    /// Comments before the closing `}` (with a blank line before them when `closing_blank`).
    pub closing: Vec<String>,
    pub closing_blank: bool,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq, Default)]
pub struct File {
    pub entries: Vec<Entry>,
    /// Comments after the last entry.
    pub closing: Vec<String>,
    pub closing_blank: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Value {
    pub kind: ValueKind,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq)]
pub enum ValueKind {
    /// A number as written (its text is kept for the formatter) and its unit.
    Number {
        text: Name,
        unit: Option<Unit>,
    },
    Str(String),
    /// An identifier or dotted path (`hard`, `base.corridor`).
    Path(Vec<String>),
    /// `name(args)`, or a tuple `(args)` when `name` is None (boxed: a value is as large
    /// as its largest kind, and most values are no calls).
    Call {
        name: Option<Box<Ident>>,
        args: Vec<Arg>,
    },
    List(Vec<Value>),
}

#[derive(Debug, Clone, PartialEq)]
pub struct Arg {
    /// Boxed: most arguments have no name, and the tree of a large file holds many.
    pub name: Option<Box<Ident>>,
    pub value: Value,
}

/// A unit expression such as `m/s^2`: atoms with an exponent (negative after `/`).
#[derive(Debug, Clone, PartialEq)]
pub struct Unit {
    /// Shared by every unit written the same way in a file (the parser keeps one copy of
    /// each: a large file writes few distinct units many times); a thin pointer.
    pub atoms: std::sync::Arc<Vec<UnitAtom>>,
    pub span: Span,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct UnitAtom {
    /// Written after `/` (divides).
    pub divide: bool,
    pub name: String,
    /// Exponent written with `^` (1 when absent).
    pub power: i32,
}

/// Unit names the parser binds to a preceding number.
pub const UNIT_NAMES: &[&str] = &["m", "s", "deg", "rad", "N", "kg", "percent"];

impl Value {
    pub fn as_ident(&self) -> Option<&str> {
        match &self.kind {
            ValueKind::Path(p) if p.len() == 1 => Some(&p[0]),
            _ => None,
        }
    }
}

impl Entry {
    /// The first value when it is an identifier (the label of `pedestrian NAME {`).
    pub fn label(&self) -> Option<&str> {
        self.values.first().and_then(|v| v.as_ident())
    }
}
