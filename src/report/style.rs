//! Terminal colour of the text reports (the check table, the golden diff), applied only
//! when asked (`--color`, decided by the CLI): the words keep their places, so a coloured
//! table lines up like a plain one.

use anstyle::{AnsiColor, Style};

use crate::verify::Verdict;

/// What a piece of text says, and so its colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tone {
    Good,
    Bad,
    Doubtful,
    Strong,
}

fn style(t: Tone) -> Style {
    match t {
        Tone::Good => AnsiColor::Green.on_default(),
        Tone::Bad => AnsiColor::Red.on_default().bold(),
        Tone::Doubtful => AnsiColor::Yellow.on_default(),
        Tone::Strong => Style::new().bold(),
    }
}

/// `text` in the colour of `tone` when `color`, else unchanged.
pub fn paint(text: &str, tone: Tone, color: bool) -> String {
    if !color || text.is_empty() {
        return text.to_string();
    }
    let s = style(tone);
    format!("{}{text}{}", s.render(), s.render_reset())
}

/// The tone of a verdict.
pub fn verdict_tone(v: Verdict) -> Tone {
    match v {
        Verdict::Pass => Tone::Good,
        Verdict::Inconclusive => Tone::Doubtful,
        Verdict::Fail | Verdict::Error => Tone::Bad,
    }
}

/// Colour the part of an already padded cell that holds `word` (padding stays plain, so
/// columns keep their width).
pub fn paint_in(cell: &str, word: &str, tone: Tone, color: bool) -> String {
    match cell.find(word) {
        Some(i) if color && !word.is_empty() => format!(
            "{}{}{}",
            &cell[..i],
            paint(word, tone, true),
            &cell[i + word.len()..]
        ),
        _ => cell.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn colour_only_when_asked_and_padding_stays_plain() {
        assert_eq!(paint("PASS", Tone::Good, false), "PASS");
        let c = paint("PASS", Tone::Good, true);
        assert!(c.starts_with('\u{1b}') && c.contains("PASS") && c.ends_with('m'));
        let cell = paint_in("FAIL    ", "FAIL", Tone::Bad, true);
        assert!(cell.ends_with("m    "), "{cell:?}");
        assert_eq!(paint_in("FAIL    ", "FAIL", Tone::Bad, false), "FAIL    ");
    }
}
