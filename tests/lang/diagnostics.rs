//! One fixture per error kind under `tests/lang/fixtures/errors/`; each fixture's
//! rendered, colour-free diagnostics are an insta snapshot (reviewed by hand).

use crowdspec::lang::{CompileOptions, compile_file};

use super::rel;

#[test]
fn every_error_fixture_renders_its_diagnostic() {
    insta::glob!("fixtures/errors/*.crowd", |path| {
        let path = rel(path);
        // no data directory: the data fixture must say how to set one
        let opts = CompileOptions { data_dir: None };
        let d = match compile_file(&path, &opts) {
            Ok(c) => panic!(
                "{} compiled ({} scenarios) but must fail",
                path.display(),
                c.scenarios.len()
            ),
            Err(d) => d,
        };
        assert!(!d.is_empty());
        for x in d.iter() {
            assert!(x.line >= 1 && x.column >= 1);
            assert!(!x.message.is_empty());
        }
        let text = d.render(false);
        assert!(!text.contains('\u{1b}'), "colour-free rendering");
        assert!(
            !text.contains(env!("CARGO_MANIFEST_DIR")),
            "no absolute paths"
        );
        insta::assert_snapshot!(text);
    });
}

/// Colour is applied only when asked.
#[test]
fn render_with_colour_uses_ansi() {
    let d = compile_file(
        std::path::Path::new("tests/lang/fixtures/errors/missing_unit.crowd"),
        &CompileOptions::default(),
    )
    .expect_err("fails");
    assert!(d.render(true).contains('\u{1b}'));
    assert!(!d.render(false).contains('\u{1b}'));
}

/// Independent errors in one file are all reported, in source order.
#[test]
fn independent_errors_are_reported_together() {
    let d = compile_file(
        std::path::Path::new("tests/lang/fixtures/errors/several_errors.crowd"),
        &CompileOptions::default(),
    )
    .expect_err("fails");
    let lines: Vec<usize> = d.iter().map(|x| x.line).collect();
    assert_eq!(lines, vec![4, 5, 7, 9, 10, 12, 13], "{}", d.render(false));
}

/// Parse errors in separate entries are reported together too.
#[test]
fn independent_parse_errors_are_reported_together() {
    let src = "crowdspec 1\nscenario s {\n  a = 1\n  b (1 m 2 m)\n  c \"x\n  d 1e999\n}\n";
    let d = crowdspec::lang::parse_str("t.crowd", src).expect_err("fails");
    let lines: Vec<usize> = d.iter().map(|x| x.line).collect();
    assert_eq!(lines, vec![3, 4, 5, 6], "{}", d.render(false));
}
