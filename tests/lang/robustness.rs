//! No input makes the library or the binary panic or overflow its stack: empty files,
//! binary garbage, 200,000 nested brackets, a 5 MB line, truncated and duplicated files
//! all give a located error (exit code 2 from the CLI). Plus the no-panic properties.

use crowdspec::cli::{EXIT_BAD_INPUT, EXIT_OK, main_with_args};
use crowdspec::lang::{CompileOptions, compile_str, decode, format_str, parse_str};
use proptest::prelude::*;

fn fails_located(name: &str, text: &str) -> crowdspec::lang::Diagnostics {
    let d = compile_str(name, text, &CompileOptions::default()).expect_err("must fail");
    assert!(!d.is_empty());
    for x in d.iter() {
        assert!(x.line >= 1 && x.column >= 1);
        assert!(x.span.start <= text.len());
    }
    let _ = d.render(false);
    d
}

fn write_tmp(dir: &tempfile::TempDir, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let p = dir.path().join(name);
    std::fs::write(&p, bytes).expect("write temp file");
    p
}

fn cli(args: &[&str]) -> i32 {
    let mut v = vec!["crowdspec", "--color", "never"];
    v.extend_from_slice(args);
    main_with_args(v)
}

#[test]
fn empty_file() {
    let d = fails_located("empty.crowd", "");
    assert!(d.data[0].message.contains("empty"));
    let d = fails_located("blank.crowd", "\n\n   \n# only a comment\n");
    assert!(d.data[0].message.contains("empty"));
}

#[test]
fn deeply_nested_brackets_do_not_overflow() {
    for open in ["[", "(", "a {", "x("] {
        let text = format!("crowdspec 1\nx {}\n", open.repeat(200_000));
        let d = fails_located("deep.crowd", &text);
        assert!(
            d.iter().any(|x| x.message.contains("nesting deeper than")),
            "{open}: {}",
            d.data[0].message
        );
        // formatting and plain parsing refuse it the same way
        assert!(format_str(&text).is_err());
    }
    // balanced but too deep
    let text = format!(
        "crowdspec 1\nx {}1{}\n",
        "[".repeat(100_000),
        "]".repeat(100_000)
    );
    let d = fails_located("deep.crowd", &text);
    assert!(d.iter().any(|x| x.message.contains("nesting deeper than")));
}

#[test]
fn five_megabyte_line_is_linear() {
    let mut text = String::from("crowdspec 1\nscenario s {\n  description \"");
    text.push_str(&"a".repeat(5_000_000));
    text.push_str("\"\n}\n");
    // a long valid string: check errors only (missing world etc.), no blow-up
    let d = fails_located("long.crowd", &text);
    assert!(d.iter().any(|x| x.message.contains("missing `world`")));
    // a long line of numbers inside a list
    let mut text = String::from("crowdspec 1\nx [");
    for i in 0..600_000 {
        text.push_str(&format!("{i}.5 m, "));
    }
    text.push_str("]\n");
    assert!(text.len() > 5_000_000);
    assert!(parse_str("long.crowd", &text).is_ok());
    // a 5 MB line of garbage: errors are capped, not one per byte
    let text = format!("crowdspec 1\n{}\n", "=@!".repeat(1_700_000));
    let d = fails_located("garbage.crowd", &text);
    assert!(d.len() <= crowdspec::lang::diagnostic::MAX_DIAGNOSTICS);
    // rendering shows a window of the long line, not 5 MB per diagnostic
    let shown = d.render(false);
    assert!(shown.len() < 100_000, "{} bytes rendered", shown.len());
    assert!(shown.contains("shown around the error"));
    // an error at the far end of a 5 MB line is located by its true column
    let text = format!(
        "crowdspec 1
x [{}1 m 2 m]
",
        "1 m, ".repeat(1_000_000)
    );
    let d = parse_str("long.crowd", &text).expect_err("missing comma");
    assert_eq!((d.data[0].line, d.data[0].column), (2, 5_000_000 + 8));
    assert!(d.render(false).contains(":2:5000008 (a line of"));
}

#[test]
fn binary_garbage_is_a_located_error_and_exit_2() {
    let bytes: Vec<u8> = (0..4096u32)
        .map(|i| (i.wrapping_mul(2654435761) >> 13) as u8)
        .collect();
    let d = decode("garbage.crowd", &bytes).expect_err("not UTF-8");
    assert_eq!(d.data[0].message, "the file is not valid UTF-8 text");
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write_tmp(&dir, "garbage.crowd", &bytes);
    let ps = p.to_string_lossy().to_string();
    assert_eq!(cli(&["fmt", &ps]), EXIT_BAD_INPUT);
    assert_eq!(cli(&["compile", &ps]), EXIT_BAD_INPUT);
    // valid UTF-8 garbage
    let p = write_tmp(
        &dir,
        "noise.crowd",
        "crowdspec 1\n\u{0}\u{7f}§±∑ ☃ {{{ ]]] \"".as_bytes(),
    );
    let ps = p.to_string_lossy().to_string();
    assert_eq!(cli(&["fmt", &ps]), EXIT_BAD_INPUT);
    assert_eq!(cli(&["compile", &ps]), EXIT_BAD_INPUT);
}

#[test]
fn truncated_files_are_located_errors() {
    let text =
        std::fs::read_to_string("scenarios/corridor_head_on.crowd").expect("shipped scenario");
    // every truncation point at a char boundary: parse never panics; compile never panics
    let cuts: Vec<usize> = (0..text.len())
        .filter(|i| text.is_char_boundary(*i))
        .step_by(7)
        .collect();
    for cut in cuts {
        let t = &text[..cut];
        let _ = parse_str("cut.crowd", t);
        let _ = compile_str("scenarios/cut.crowd", t, &CompileOptions::default());
    }
    // cut inside the scenario block: an unclosed-block error pointing at the `{`
    let cut = text.find("speed").expect("has speed");
    let d = parse_str("cut.crowd", &text[..cut]).expect_err("truncated");
    assert!(
        d.iter().any(|x| x.message.contains("unclosed `{`")),
        "{}",
        d.render(false)
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write_tmp(&dir, "cut.crowd", &text.as_bytes()[..cut]);
    assert_eq!(cli(&["compile", &p.to_string_lossy()]), EXIT_BAD_INPUT);
}

#[test]
fn duplicated_files_are_located_errors() {
    let text =
        std::fs::read_to_string("scenarios/corridor_head_on.crowd").expect("shipped scenario");
    let doubled = format!("{text}{text}");
    let d = parse_str("dup.crowd", &doubled).map(|_| ()).err();
    assert!(d.is_none(), "a doubled file parses; the checks reject it");
    let d = compile_str("scenarios/dup.crowd", &doubled, &CompileOptions::default())
        .expect_err("duplicate");
    let msgs: Vec<&str> = d.iter().map(|x| x.message.as_str()).collect();
    assert!(
        msgs.iter()
            .any(|m| m.contains("duplicate language-version line")),
        "{msgs:?}"
    );
    // duplicated next to a copy of base.crowd so the import resolves
    let dir = tempfile::tempdir().expect("tempdir");
    let base = std::fs::read("scenarios/base.crowd").expect("base");
    write_tmp(&dir, "base.crowd", &base);
    let p = write_tmp(&dir, "dup.crowd", doubled.as_bytes());
    let code = cli(&["compile", &p.to_string_lossy()]);
    assert_eq!(code, EXIT_BAD_INPUT);
}

#[test]
fn byte_order_mark_and_crlf_are_accepted() {
    let text = std::fs::read_to_string("scenarios/overtaking.crowd").expect("shipped");
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::copy("scenarios/base.crowd", dir.path().join("base.crowd")).expect("copy");
    let bom = format!("\u{feff}{}", text.replace('\n', "\r\n"));
    let p = write_tmp(&dir, "o.crowd", bom.as_bytes());
    let c = crowdspec::lang::compile_file(&p, &CompileOptions::default()).expect("compiles");
    let plain = write_tmp(&dir, "p.crowd", text.as_bytes());
    let c2 = crowdspec::lang::compile_file(&plain, &CompileOptions::default()).expect("compiles");
    assert_eq!(c.scenarios[0].pedestrians, c2.scenarios[0].pedestrians);
    // the canonical form drops both
    assert_eq!(format_str(&bom).expect("formats"), text);
}

#[test]
fn nan_and_infinity_are_rejected() {
    for v in [
        "1e300 m",
        "2e9 m",
        "NaN m",
        "nan m",
        "inf m",
        "1e999 m",
        "-1e400 m",
        "infinity m",
    ] {
        let text = super::scenario_with(&format!(
            "  description \"x\"\n  pedestrian p {{\n    waypoints [(11 m, 0 m), (0 m, 0 m)]\n    radius {v}\n  }}"
        ));
        let d = compile_str("nan.crowd", &text, &CompileOptions::default());
        assert!(d.is_err(), "{v} accepted");
    }
}

#[test]
fn cli_exit_codes() {
    // the robustness cases through the binary's entry point
    let dir = tempfile::tempdir().expect("tempdir");
    for (name, text) in [
        (
            "deep.crowd",
            format!("crowdspec 1\nx {}\n", "[".repeat(200_000)),
        ),
        (
            "long.crowd",
            format!("crowdspec 1\nx [{}1 m 2 m]\n", "1 m, ".repeat(1_000_000)),
        ),
        ("empty.crowd", String::new()),
    ] {
        let p = write_tmp(&dir, name, text.as_bytes());
        assert_eq!(
            cli(&["fmt", &p.to_string_lossy()]),
            EXIT_BAD_INPUT,
            "{name}"
        );
        assert_eq!(
            cli(&["compile", &p.to_string_lossy()]),
            EXIT_BAD_INPUT,
            "{name}"
        );
    }
    // a folder: every .crowd file below it
    assert_eq!(cli(&["fmt", "--check", "scenarios"]), EXIT_OK);
    assert_eq!(
        cli(&["fmt", "--check", "tests/lang/fixtures/valid"]),
        EXIT_OK
    );
    assert_eq!(
        cli(&["fmt", "--check", "tests/lang/fixtures/errors"]),
        EXIT_BAD_INPUT
    );
    assert_eq!(
        cli(&["fmt", "--check", "scenarios/corridor_head_on.crowd"]),
        EXIT_OK
    );
    assert_eq!(
        cli(&["compile", "scenarios/corridor_head_on.crowd"]),
        EXIT_OK
    );
    assert_eq!(
        cli(&[
            "compile",
            "scenarios/corridor_head_on.crowd",
            "--emit",
            "yaml"
        ]),
        EXIT_OK
    );
    assert_eq!(cli(&["compile", "no/such/file.crowd"]), EXIT_BAD_INPUT);
    assert_eq!(
        cli(&["compile", "tests/lang/fixtures/errors/missing_unit.crowd"]),
        EXIT_BAD_INPUT
    );
    let dir = tempfile::tempdir().expect("tempdir");
    let p = write_tmp(
        &dir,
        "ugly.crowd",
        b"crowdspec 1\nscenario  s {   runs 3 }\n",
    );
    assert_eq!(
        cli(&["fmt", "--check", &p.to_string_lossy()]),
        crowdspec::cli::EXIT_FAILED
    );
}

/// A valid file to mutate.
fn sample() -> String {
    std::fs::read_to_string("tests/lang/fixtures/valid/everything.crowd").expect("fixture")
}

proptest! {
    #![proptest_config(ProptestConfig { cases: super::cases(128), .. ProptestConfig::default() })]

    #[test]
    fn random_strings_never_panic(s in "\\PC{0,300}") {
        let _ = parse_str("r.crowd", &s);
        let _ = format_str(&s);
        let _ = compile_str("r.crowd", &format!("crowdspec 1\n{s}"), &CompileOptions::default());
    }

    #[test]
    fn token_soup_never_panics(parts in prop::collection::vec(prop::sample::select(vec![
        "{", "}", "(", ")", "[", "]", ",", ":", ";", "/", "^", "\n", " ", "# c\n", "\"s\"", "1", "-2.5", "m", "m/s",
        "scenario", "base", "extends", "import", "override", "world", "robot", "runs", "expect", "sweep", "in",
        "corridor", "length", "width", "uniform(", "normal(", "x:", "1e999", "percent", "deg",
    ]), 0..80)) {
        let s: String = parts.concat();
        let _ = parse_str("t.crowd", &s);
        if let Err(d) = compile_str("t.crowd", &format!("crowdspec 1\n{s}"), &CompileOptions::default()) {
            prop_assert!(d.iter().all(|x| !x.message.starts_with("internal error")), "{}", d.render(false));
        }
        if let Ok(f) = format_str(&s) {
            // formatting is idempotent on whatever parses
            prop_assert_eq!(format_str(&f).ok(), Some(f.clone()));
        }
    }

    #[test]
    fn mutated_valid_files_never_panic(ops in prop::collection::vec((0usize..10_000, 0usize..4, any::<u8>()), 1..8)) {
        let mut bytes = sample().into_bytes();
        for (pos, op, b) in ops {
            let i = pos % (bytes.len() + 1);
            match op {
                0 => bytes.insert(i, b),
                1 if i < bytes.len() => { bytes.remove(i); }
                2 if i < bytes.len() => bytes[i] = b,
                _ => { let end = (i + 40).min(bytes.len()); let chunk = bytes[i..end].to_vec(); bytes.splice(i..i, chunk); }
            }
        }
        match decode("m.crowd", &bytes) {
            Ok(text) => {
                let _ = parse_str("m.crowd", &text);
                if let Err(d) = compile_str("scenarios/m.crowd", &text, &CompileOptions::default()) {
                    prop_assert!(!d.is_empty());
                    prop_assert!(d.iter().all(|x| !x.message.starts_with("internal error")), "{}", d.render(false));
                }
            }
            Err(d) => prop_assert!(d.len() == 1),
        }
    }
}

fn count_values(entries: &[crowdspec::lang::ast::Entry]) -> usize {
    entries
        .iter()
        .map(|e| e.values.len() + e.block.as_ref().map_or(0, |b| count_values(&b.entries)))
        .sum()
}

/// Replace the `k`-th value (depth first, in order) by `new`.
fn replace_nth(
    entries: &mut [crowdspec::lang::ast::Entry],
    k: &mut usize,
    new: &mut Option<crowdspec::lang::ast::Value>,
) {
    for e in entries {
        for v in &mut e.values {
            if *k == 0 {
                if let Some(n) = new.take() {
                    *v = n;
                }
                return;
            }
            *k -= 1;
        }
        if let Some(b) = &mut e.block {
            replace_nth(&mut b.entries, k, new);
            if new.is_none() {
                return;
            }
        }
    }
}

fn replace_value(
    file: &mut crowdspec::lang::ast::File,
    index: usize,
    new: crowdspec::lang::ast::Value,
) {
    let n = count_values(&file.entries);
    if n > 0 {
        replace_nth(&mut file.entries, &mut (index % n), &mut Some(new));
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: super::cases(256), .. ProptestConfig::default() })]

    /// Any value of a valid file replaced by any generated value: the checker reports
    /// errors (never panics, never fails silently).
    #[test]
    fn any_value_anywhere_is_checked(edits in prop::collection::vec((0usize..10_000, super::roundtrip::value()), 1..4)) {
        let text = sample();
        let mut file = parse_str("e.crowd", &text).expect("fixture parses");
        for (i, v) in edits {
            replace_value(&mut file, i, v);
        }
        let mutated = crowdspec::lang::format::format_file(&file);
        match compile_str("tests/lang/fixtures/valid/e.crowd", &mutated, &CompileOptions::default()) {
            Ok(c) => prop_assert!(!c.scenarios.is_empty()),
            Err(d) => {
                prop_assert!(!d.is_empty());
                prop_assert!(d.iter().all(|x| !x.message.starts_with("internal error")), "{}\n{}", mutated, d.render(false));
            }
        }
    }
}
