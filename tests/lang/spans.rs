//! Table-driven span tests: the parser's byte ranges for keys, values, units and blocks.

use crowdspec::lang::ast::{File, ValueKind};
use crowdspec::lang::parse_str;

fn parse(text: &str) -> File {
    parse_str("t.crowd", text).expect("parses")
}

/// (source, path to the node as entry indices, what, expected text of the span)
#[test]
fn spans_cover_exactly_their_text() {
    // `select` picks a span from the first scenario's nth entry.
    type Pick = fn(&File) -> (u32, u32);
    let cases: &[(&str, &str, Pick)] = &[
        ("crowdspec 1\n", "crowdspec 1", |f| {
            (f.entries[0].span.start, f.entries[0].span.end)
        }),
        ("crowdspec 1\n", "crowdspec", |f| {
            (f.entries[0].key.span.start, f.entries[0].key.span.end)
        }),
        ("crowdspec 1\n", "1", |f| {
            (
                f.entries[0].values[0].span.start,
                f.entries[0].values[0].span.end,
            )
        }),
        ("crowdspec 1\nx  3.5 m/s^2  # c\n", "3.5 m/s^2", |f| {
            let v = &f.entries[1].values[0];
            (v.span.start, v.span.end)
        }),
        ("crowdspec 1\nx 3.5 m/s^2\n", "m/s^2", |f| {
            match &f.entries[1].values[0].kind {
                ValueKind::Number { unit: Some(u), .. } => (u.span.start, u.span.end),
                _ => (0, 0),
            }
        }),
        ("crowdspec 1\nx 3.5 m/s^2 # c\n", "x 3.5 m/s^2", |f| {
            (f.entries[1].span.start, f.entries[1].span.end)
        }),
        (
            "crowdspec 1\nspeed normal(1 m/s, 0.1 m/s)\n",
            "normal(1 m/s, 0.1 m/s)",
            |f| {
                let v = &f.entries[1].values[0];
                (v.span.start, v.span.end)
            },
        ),
        (
            "crowdspec 1\nspeed normal(1 m/s, std: 0.1 m/s)\n",
            "0.1 m/s",
            |f| match &f.entries[1].values[0].kind {
                ValueKind::Call { args, .. } => (args[1].value.span.start, args[1].value.span.end),
                _ => (0, 0),
            },
        ),
        (
            "crowdspec 1\nspeed normal(1 m/s, std: 0.1 m/s)\n",
            "std",
            |f| match &f.entries[1].values[0].kind {
                ValueKind::Call { args, .. } => {
                    let n = args[1].name.as_ref().map(|n| n.span).unwrap_or_default();
                    (n.start, n.end)
                }
                _ => (0, 0),
            },
        ),
        (
            "crowdspec 1\nw [(1 m, 2 m),\n   (3 m, 4 m)]\n",
            "[(1 m, 2 m),\n   (3 m, 4 m)]",
            |f| {
                let v = &f.entries[1].values[0];
                (v.span.start, v.span.end)
            },
        ),
        (
            "crowdspec 1\nw [(1 m, 2 m), (3 m, 4 m)]\n",
            "(3 m, 4 m)",
            |f| match &f.entries[1].values[0].kind {
                ValueKind::List(items) => (items[1].span.start, items[1].span.end),
                _ => (0, 0),
            },
        ),
        (
            "crowdspec 1\nscenario a extends lib.b {\n  runs 3\n}\n",
            "lib.b",
            |f| {
                let v = &f.entries[1].values[2];
                (v.span.start, v.span.end)
            },
        ),
        (
            "crowdspec 1\nscenario a {\n  runs 3\n}\n",
            "{\n  runs 3\n}",
            |f| {
                let b = f.entries[1]
                    .block
                    .as_ref()
                    .map(|b| b.span)
                    .unwrap_or_default();
                (b.start, b.end)
            },
        ),
        ("crowdspec 1\nscenario a {\n  runs 3\n}\n", "runs 3", |f| {
            let e = &f.entries[1]
                .block
                .as_ref()
                .map(|b| b.entries[0].span)
                .unwrap_or_default();
            (e.start, e.end)
        }),
        (
            "crowdspec 1\nscenario a {\n  override runs 3\n}\n",
            "runs",
            |f| {
                let e = &f.entries[1]
                    .block
                    .as_ref()
                    .map(|b| b.entries[0].key.span)
                    .unwrap_or_default();
                (e.start, e.end)
            },
        ),
        (
            "crowdspec 1\nd \"a \\\"q\\\" b\"\n",
            "\"a \\\"q\\\" b\"",
            |f| {
                let v = &f.entries[1].values[0];
                (v.span.start, v.span.end)
            },
        ),
        ("crowdspec 1\nh -12.5e-1 deg\n", "-12.5e-1 deg", |f| {
            let v = &f.entries[1].values[0];
            (v.span.start, v.span.end)
        }),
    ];
    for (src, want, pick) in cases {
        let f = parse(src);
        let (s, e) = pick(&f);
        assert_eq!(&src[s as usize..e as usize], *want, "span in {src:?}");
    }
}

/// Errors point at the exact offending text, with 1-based line and column.
#[test]
fn error_spans_and_positions() {
    let cases: &[(&str, &str, usize, usize)] = &[
        ("crowdspec 1\nrobot {\n  x = 3\n}\n", "=", 3, 5),
        ("crowdspec 1\nrobot {\n  x \"abc\n}\n", "\"abc", 3, 5),
        ("crowdspec 1\nw [1, 2\n", "", 3, 1),
        ("crowdspec 1\n}\n", "}", 2, 1),
        ("crowdspec 1\nx 1e999\n", "1e999", 2, 3),
        ("crowdspec 1\nx (1 m 2 m)\n", "2", 2, 8),
    ];
    for (src, text, line, col) in cases {
        let d = parse_str("t.crowd", src).expect_err("must fail");
        let first = &d.data[0];
        assert_eq!(
            &src[first.span.clone()],
            *text,
            "span for {src:?}: {}",
            first.message
        );
        assert_eq!(
            (first.line, first.column),
            (*line, *col),
            "position for {src:?}"
        );
    }
}
