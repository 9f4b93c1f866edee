//! The canonical form: one entry per line, two-space indentation, single spaces between
//! values, `, ` in brackets, comments and single blank lines kept. Long lists are broken
//! one item per line.

use super::ast::*;

/// Lists whose one-line form would pass this column are written one item per line.
pub const MAX_WIDTH: usize = 100;

pub fn format_file(f: &File) -> String {
    let mut out = String::new();
    entries(&mut out, &f.entries, 0);
    closing(
        &mut out,
        &f.closing,
        f.closing_blank && !f.entries.is_empty(),
        0,
    );
    out
}

fn indent(out: &mut String, level: usize) {
    for _ in 0..level {
        out.push_str("  ");
    }
}

fn comments(out: &mut String, lines: &[String], level: usize) {
    for c in lines {
        if c.is_empty() {
            out.push('\n');
        } else {
            indent(out, level);
            out.push_str(c);
            out.push('\n');
        }
    }
}

fn closing(out: &mut String, lines: &[String], blank: bool, level: usize) {
    if lines.is_empty() {
        return;
    }
    if blank {
        out.push('\n');
    }
    comments(out, lines, level);
}

fn entries(out: &mut String, es: &[Entry], level: usize) {
    for (i, e) in es.iter().enumerate() {
        if e.trivia.blank_before && i > 0 {
            out.push('\n');
        }
        comments(out, &e.trivia.leading, level);
        indent(out, level);
        let line_start = out.rfind('\n').map(|p| p + 1).unwrap_or(0);
        if e.is_override {
            out.push_str("override ");
        }
        out.push_str(&e.key.name);
        for v in &e.values {
            out.push(' ');
            let col = out.len() - line_start;
            let one = value(v);
            match &v.kind {
                ValueKind::List(items) if col + one.len() > MAX_WIDTH && !items.is_empty() => {
                    out.push_str("[\n");
                    for it in items {
                        indent(out, level + 1);
                        out.push_str(&value(it));
                        out.push_str(",\n");
                    }
                    indent(out, level);
                    out.push(']');
                }
                _ => out.push_str(&one),
            }
        }
        if let Some(b) = &e.block {
            out.push_str(" {");
            if let Some(c) = &b.open_comment {
                out.push_str("  ");
                out.push_str(c);
            }
            if b.entries.is_empty() && b.closing.is_empty() && b.open_comment.is_none() {
                out.push('}');
            } else {
                out.push('\n');
                entries(out, &b.entries, level + 1);
                closing(
                    out,
                    &b.closing,
                    b.closing_blank && !b.entries.is_empty(),
                    level + 1,
                );
                indent(out, level);
                out.push('}');
            }
        }
        if let Some(c) = &e.trivia.trailing {
            out.push_str("  ");
            out.push_str(c);
        }
        out.push('\n');
    }
}

/// One value on one line.
pub fn value(v: &Value) -> String {
    let mut s = String::new();
    write_value(&mut s, v);
    s
}

fn write_value(s: &mut String, v: &Value) {
    match &v.kind {
        ValueKind::Number { text, unit } => {
            s.push_str(text);
            if let Some(u) = unit {
                s.push(' ');
                s.push_str(&unit_text(u));
            }
        }
        ValueKind::Str(t) => {
            s.push('"');
            for c in t.chars() {
                match c {
                    '"' => s.push_str("\\\""),
                    '\\' => s.push_str("\\\\"),
                    '\n' => s.push_str("\\n"),
                    '\t' => s.push_str("\\t"),
                    c => s.push(c),
                }
            }
            s.push('"');
        }
        ValueKind::Path(p) => s.push_str(&p.join(".")),
        ValueKind::Call { name, args } => {
            if let Some(n) = name {
                s.push_str(&n.name);
            }
            s.push('(');
            for (i, a) in args.iter().enumerate() {
                if i > 0 {
                    s.push_str(", ");
                }
                if let Some(n) = &a.name {
                    s.push_str(&n.name);
                    s.push_str(": ");
                }
                write_value(s, &a.value);
            }
            s.push(')');
        }
        ValueKind::List(items) => {
            s.push('[');
            for (i, it) in items.iter().enumerate() {
                if i > 0 {
                    s.push_str(", ");
                }
                write_value(s, it);
            }
            s.push(']');
        }
    }
}

pub fn unit_text(u: &Unit) -> String {
    let mut s = String::new();
    for (i, a) in u.atoms.iter().enumerate() {
        if i > 0 {
            s.push(if a.divide { '/' } else { '*' });
        }
        s.push_str(&a.name);
        if a.power != 1 {
            s.push('^');
            s.push_str(&a.power.to_string());
        }
    }
    s
}
