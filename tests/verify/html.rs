//! The `golden diff` reports a reviewer reads: the HTML page rendered by a real browser
//! (headless Chromium: the DOM it builds, and a screenshot that is not blank), and the
//! Markdown for a pull-request comment (escaped user text, the changed runs listed).
//!
//! The browser test needs Debian's `chromium` (`.ci/run` installs it). Without one it says so
//! and skips, unless `CROWDSPEC_REQUIRE_BROWSER` is set (as `.ci/run` does): then it fails.

use std::path::{Path, PathBuf};
use std::process::Command;

use crowdspec::report::diff::{diff_html, diff_markdown};
use crowdspec::verify::golden::{GoldenDiff, diff_scenario, golden_of};
use crowdspec::verify::{CheckOptions, CheckOutput, Prepared, check};

use super::doubles::prepared;

/// A scenario name a user could write, with characters every output must escape.
const NASTY: &str = "evil<script>alert(1)</script>|`x`";

fn golden(p: Prepared) -> crowdspec::verify::golden::GoldenResult {
    match check(&[p], &CheckOptions::default()).unwrap() {
        CheckOutput::Complete(r) => golden_of(&r)[0].clone(),
        CheckOutput::Shard { .. } => unreachable!(),
    }
}

/// A planted regression on one scenario (significant), and an unchanged one.
fn diff() -> GoldenDiff {
    let before = golden(prepared(NASTY, 60, 11, 0.8));
    let after = golden(prepared(NASTY, 60, 11, 0.0));
    let same = golden(prepared("steady", 30, 4, 0.8));
    let d1 = diff_scenario(Some(&before), &after, 0.05).unwrap();
    let d2 = diff_scenario(Some(&same), &same, 0.05).unwrap();
    GoldenDiff::new(0.05, vec![d1, d2], vec![])
}

fn browser() -> Option<PathBuf> {
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .flat_map(|b| std::env::split_paths(&path).map(move |d| d.join(b)))
        .find(|p| p.is_file())
}

fn headless(browser: &Path, args: &[&str], page: &Path) -> std::process::Output {
    let url = format!("file://{}", page.display());
    Command::new(browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-dev-shm-usage",
            "--hide-scrollbars",
        ])
        .args(args)
        .arg(url)
        .output()
        .expect("run the browser")
}

#[test]
fn html_report_renders_in_headless_chromium() {
    let Some(chromium) = browser() else {
        assert!(
            std::env::var_os("CROWDSPEC_REQUIRE_BROWSER").is_none(),
            "CROWDSPEC_REQUIRE_BROWSER is set but no chromium is installed"
        );
        eprintln!("skipped: no chromium on PATH (install Debian's `chromium`)");
        return;
    };
    let d = diff();
    let tmp = tempfile::tempdir().unwrap();
    let page = tmp.path().join("diff.html");
    std::fs::write(&page, diff_html(&d)).unwrap();
    // The DOM the browser built.
    let out = headless(&chromium, &["--dump-dom"], &page);
    let dom = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success() && dom.contains("</html>"), "{dom}");
    assert!(dom.contains("id=\"summary\""), "a summary at the top");
    let summary_at = dom.find("id=\"summary\"").unwrap();
    assert!(summary_at < dom.find("id=\"overview\"").unwrap());
    assert!(
        dom.contains("<span id=\"significant-count\">1</span>"),
        "one significant scenario"
    );
    assert!(dom.contains("crowdspec golden accept"), "says what to do");
    assert_eq!(
        dom.matches("<tr class=\"scenario").count(),
        2,
        "a row per scenario"
    );
    assert_eq!(
        dom.matches("<svg").count(),
        4,
        "a small plot per row and a plot per scenario, inline"
    );
    assert_eq!(dom.matches("class=\"mini\"").count(), 2);
    // User text stayed text: no script element, the name shown escaped.
    assert!(!dom.contains("<script"), "{dom}");
    assert!(dom.contains("evil&lt;script&gt;alert(1)&lt;/script&gt;|`x`"));
    // Changed runs link to their replay pictures.
    let stem = crowdspec::verify::store::file_stem(NASTY);
    assert!(dom.contains(&format!("href=\"replay/{stem}-run")), "{dom}");
    // Nothing is loaded from outside the page.
    assert!(!dom.contains("src=\"http") && !dom.contains("href=\"http"));
    // A screenshot that is not blank: many non-white pixels and several colours.
    let shot = std::env::var_os("CROWDSPEC_KEEP_SCREENSHOT")
        .map_or_else(|| tmp.path().join("shot.png"), PathBuf::from);
    let arg = format!("--screenshot={}", shot.display());
    let out = headless(&chromium, &[&arg, "--window-size=1200,1600"], &page);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let pixels: Vec<&[u8]> = buf[..info.buffer_size()].chunks(channels).collect();
    let non_white = pixels
        .iter()
        .filter(|p| p[..3].iter().any(|&c| c < 200))
        .count();
    let red = pixels
        .iter()
        .filter(|p| p[0] > 150 && p[1] < 90 && p[2] < 90)
        .count();
    assert!(
        non_white * 100 > pixels.len(),
        "only {non_white} of {} pixels are not white",
        pixels.len()
    );
    assert!(
        red > 50,
        "the new (red) estimates and the summary border show: {red}"
    );
}

#[test]
fn markdown_escapes_user_text_and_lists_the_changed_runs() {
    let d = diff();
    let md = diff_markdown(&d);
    // The name's `|` is escaped (the summary row keeps its 6 cell borders), and it is shown
    // as inline code with a fence longer than its backticks, so `<script>` stays text.
    let name_row = md.lines().find(|l| l.contains("evil")).unwrap();
    assert_eq!(
        name_row.replace("\\|", "").matches('|').count(),
        6,
        "{name_row}"
    );
    assert!(
        name_row.starts_with("| `` evil<script>alert(1)</script>\\|`x` `` |"),
        "{name_row}"
    );
    for line in md.lines().filter(|l| l.contains("<script>")) {
        assert!(line.contains("`` evil<script>"), "outside code: {line}");
    }
    // The changed runs of the regression are listed, and what to do next.
    let s = &d.scenarios[0];
    let coll = s.rates.iter().find(|r| r.rate == "collision").unwrap();
    assert!(!coll.only_new.is_empty());
    assert!(md.contains(&format!("#{}", coll.only_new[0])), "{md}");
    assert!(
        md.contains("## What to do") && md.contains("crowdspec replay"),
        "{md}"
    );
}
