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

/// Every diagnostic code has a fixture under `fixtures/errors/` that reports it (so its
/// snapshot shows it), and every reported message has the form of one of its code's
/// templates. `E0030` (internal error) is the one code no input should reach.
#[test]
fn every_code_has_a_fixture_and_its_messages_fit_the_templates() {
    use crowdspec::lang::Code;
    use std::collections::BTreeSet;
    let mut seen = BTreeSet::new();
    let mut dir: Vec<_> = std::fs::read_dir("tests/lang/fixtures/errors")
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "crowd"))
        .collect();
    dir.sort();
    for path in dir {
        let d = compile_file(&path, &CompileOptions { data_dir: None }).expect_err("fails");
        for x in d.iter() {
            assert!(
                x.code.fits(&x.message),
                "{}: `{}` does not fit a template of {} ({})",
                path.display(),
                x.message,
                x.code,
                x.code.title()
            );
            seen.insert(x.code);
        }
    }
    let missing: Vec<_> = Code::ALL
        .iter()
        .filter(|c| !seen.contains(c) && **c != Code::Internal)
        .map(|c| format!("{c} ({})", c.title()))
        .collect();
    assert!(missing.is_empty(), "codes without a fixture: {missing:?}");
}

/// Each code's explanation names an example and its fix, and `crowdspec explain` prints it.
#[test]
fn explain_prints_the_explanation_of_a_code() {
    use crowdspec::lang::Code;
    let bin = env!("CARGO_BIN_EXE_crowdspec");
    let out = std::process::Command::new(bin)
        .args(["explain", "e0016"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(0));
    let text = String::from_utf8_lossy(&out.stdout);
    assert_eq!(text, Code::Unit.explain());
    assert!(
        text.starts_with("E0016: unit\n") && text.contains("Fix:"),
        "{text}"
    );
    let bad = std::process::Command::new(bin)
        .args(["explain", "E9999"])
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
    let list = std::process::Command::new(bin)
        .arg("explain")
        .output()
        .unwrap();
    let list = String::from_utf8_lossy(&list.stdout);
    assert_eq!(list.lines().count(), Code::ALL.len());
}

/// On a line too long to draw whole (shown as a window around the error), the header's
/// `file:line:column` is still the position in the file, not in the window.
#[test]
fn a_long_line_keeps_its_true_column_in_the_header() {
    let path = std::path::Path::new("tests/lang/fixtures/errors/long_line_column.crowd");
    let d = compile_file(path, &CompileOptions::default()).expect_err("fails");
    let x = &d.data[0];
    let text = std::fs::read_to_string(path).unwrap();
    let line = text.lines().nth(x.line - 1).unwrap();
    assert!(line.len() > crowdspec::lang::diagnostic::MAX_SHOWN_LINE);
    assert_eq!(
        x.column,
        line.find("sensng").unwrap() + 1,
        "the diagnostic's own column"
    );
    let header = format!("┌─ {}:{}:{}\n", path.display(), x.line, x.column);
    assert!(d.render(false).contains(&header), "{}", d.render(false));
}

/// The spec's table of codes is the enum's.
#[test]
fn the_spec_lists_every_code_with_its_title() {
    let spec = std::fs::read_to_string("spec/language.md").unwrap();
    for c in crowdspec::lang::Code::ALL {
        assert!(
            spec.contains(&format!("| {} | {} |", c.as_str(), c.title())),
            "spec/language.md section 9 lacks {c} ({})",
            c.title()
        );
    }
}
