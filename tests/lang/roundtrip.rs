//! `parse(format(ast)) == ast` over generated syntax trees (spans ignored: `Span`'s
//! equality is always true), and `format` is idempotent on every shipped file.

use crowdspec::lang::ast::*;
use crowdspec::lang::format::format_file;
use crowdspec::lang::parse_str;
use proptest::prelude::*;

fn sp() -> Span {
    Span::default()
}

fn ident() -> impl Strategy<Value = String> {
    "[a-z_][a-z0-9_]{0,6}".prop_filter("not a unit or keyword", |s| {
        !UNIT_NAMES.contains(&s.as_str()) && s != "override"
    })
}

fn number() -> impl Strategy<Value = String> {
    "-?[0-9]{1,4}(\\.[0-9]{1,3})?([eE][+-]?[0-9]{1,2})?"
}

fn unit() -> impl Strategy<Value = Unit> {
    prop::collection::vec(
        (
            any::<bool>(),
            prop::sample::select(UNIT_NAMES.to_vec()),
            -3i32..4,
        ),
        1..4,
    )
    .prop_map(|atoms| Unit {
        atoms: std::sync::Arc::new(
            atoms
                .into_iter()
                .enumerate()
                .map(|(i, (d, n, p))| UnitAtom {
                    divide: d && i > 0,
                    name: n.to_string(),
                    power: p,
                })
                .collect(),
        ),
        span: sp(),
    })
}

fn comment() -> impl Strategy<Value = String> {
    "#[a-zA-Z0-9 .,:#(){}\\[\\]\"]{0,15}".prop_map(|s| s.trim_end().to_string())
}

pub fn value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        (number(), prop::option::of(unit())).prop_map(|(text, unit)| ValueKind::Number {
            text: text.into(),
            unit
        }),
        "[ -~\\n\\t\u{e9}\u{2603}]{0,10}".prop_map(ValueKind::Str),
        prop::collection::vec(ident(), 1..3).prop_map(ValueKind::Path),
    ]
    .prop_map(|kind| Value { kind, span: sp() });
    leaf.prop_recursive(3, 24, 4, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..4).prop_map(ValueKind::List),
            (
                prop::option::of(ident()),
                prop::collection::vec((prop::option::of(ident()), inner), 0..4)
            )
                .prop_map(|(name, args)| ValueKind::Call {
                    name: name.map(|name| Box::new(Ident {
                        name: name.into(),
                        span: sp()
                    })),
                    args: args
                        .into_iter()
                        .map(|(n, value)| Arg {
                            name: n.map(|name| Box::new(Ident {
                                name: name.into(),
                                span: sp()
                            })),
                            value
                        })
                        .collect(),
                }),
        ]
        .prop_map(|kind| Value { kind, span: sp() })
    })
}

fn trivia() -> impl Strategy<Value = Trivia> {
    (
        any::<bool>(),
        prop::collection::vec(comment(), 0..3),
        prop::option::of(comment()),
    )
        .prop_map(|(blank_before, leading, trailing)| Trivia {
            blank_before,
            leading,
            trailing,
        })
}

fn fix_first(mut es: Vec<Entry>) -> Vec<Entry> {
    if let Some(e) = es.first_mut() {
        e.trivia.blank_before = false;
    }
    es
}

fn entry() -> impl Strategy<Value = Entry> {
    let leaf = (
        any::<bool>(),
        ident(),
        prop::collection::vec(value(), 0..4),
        trivia(),
    )
        .prop_map(|(o, key, values, trivia)| Entry {
            is_override: o,
            key: Ident {
                name: key.into(),
                span: sp(),
            },
            values,
            block: None,
            trivia: trivia.into(),
            span: sp(),
        });
    leaf.prop_recursive(3, 32, 4, |inner| {
        (
            any::<bool>(),
            ident(),
            prop::collection::vec(value(), 0..2),
            prop::collection::vec(inner, 0..4),
            prop::collection::vec(comment(), 0..2),
            any::<bool>(),
            trivia(),
            prop::option::of(comment()),
        )
            .prop_map(
                |(o, key, values, entries, closing, cb, trivia, open_comment)| {
                    let closing_blank = cb && !entries.is_empty() && !closing.is_empty();
                    Entry {
                        is_override: o,
                        key: Ident {
                            name: key.into(),
                            span: sp(),
                        },
                        values,
                        block: Some(Box::new(Block {
                            open_comment,
                            entries: fix_first(entries),
                            closing,
                            closing_blank,
                            span: sp(),
                        })),
                        trivia: trivia.into(),
                        span: sp(),
                    }
                },
            )
    })
}

fn file() -> impl Strategy<Value = File> {
    (
        prop::collection::vec(entry(), 0..5),
        prop::collection::vec(comment(), 0..2),
        any::<bool>(),
        trivia(),
    )
        .prop_map(|(mut entries, closing, cb, mut t)| {
            t.blank_before = false;
            let version = Entry {
                is_override: false,
                key: Ident {
                    name: "crowdspec".into(),
                    span: sp(),
                },
                values: vec![Value {
                    kind: ValueKind::Number {
                        text: "1".into(),
                        unit: None,
                    },
                    span: sp(),
                }],
                block: None,
                trivia: t.into(),
                span: sp(),
            };
            entries.insert(0, version);
            let closing_blank = cb && !closing.is_empty();
            File {
                entries,
                closing,
                closing_blank,
            }
        })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: super::cases(256), .. ProptestConfig::default() })]

    #[test]
    fn parse_of_format_is_identity(f in file()) {
        let text = format_file(&f);
        let back = match parse_str("gen.crowd", &text) {
            Ok(b) => b,
            Err(d) => return Err(TestCaseError::fail(format!("formatted text does not parse:\n{text}\n{}", d.render(false)))),
        };
        prop_assert_eq!(&back, &f, "text:\n{}", text);
        // and the canonical text is a fixed point
        prop_assert_eq!(format_file(&back), text);
    }
}

#[test]
fn format_keeps_comments_and_blank_lines() {
    let src = "crowdspec 1\n\n\n# about s\n\n# more\nscenario s {   # trailing\n\n  runs 3 # r\n\n\n  # closing\n}\n# end\n";
    let f = parse_str("t.crowd", src).expect("parses");
    let out = format_file(&f);
    assert_eq!(
        out,
        "crowdspec 1\n\n# about s\n\n# more\nscenario s {  # trailing\n  runs 3  # r\n\n  # closing\n}\n# end\n"
    );
    let f2 = parse_str("t.crowd", &out).expect("parses");
    assert_eq!(format_file(&f2), out);
}

#[test]
fn long_lists_break_one_item_per_line() {
    let items: Vec<String> = (0..12).map(|i| format!("({i} m, {i}.5 m)")).collect();
    let src = format!("crowdspec 1\nw [{}]\n", items.join(", "));
    let out = crowdspec::lang::format_str(&src).expect("formats");
    assert!(out.contains("w [\n  (0 m, 0.5 m),\n"), "{out}");
    assert_eq!(crowdspec::lang::format_str(&out).expect("formats"), out);
}
