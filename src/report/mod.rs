//! Outputs: the check table as text, JSON and JUnit XML; golden diffs as terminal text,
//! Markdown and an HTML page with plots; replay pictures as SVG (still and animated).
//! Everything here is a pure function of a result value: no I/O.

pub mod diff;
pub mod junit;
pub mod png;
pub mod style;
pub mod svg;
pub mod text;

pub use junit::{JunitOptions, junit};
pub use text::check_text;

/// A number with a fixed count of decimals, `-` for `None`.
pub fn fmt_opt(v: Option<f64>, decimals: usize) -> String {
    match v {
        Some(x) if x.is_finite() => format!("{x:.decimals$}"),
        Some(x) if x > 0.0 => "inf".into(),
        Some(_) => "-inf".into(),
        None => "-".into(),
    }
}

/// Escape text for XML / HTML.
pub fn escape_xml(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            c if (c as u32) < 0x20 && c != '\n' && c != '\t' => {}
            c => out.push(c),
        }
    }
    out
}
