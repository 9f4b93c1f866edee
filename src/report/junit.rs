//! JUnit XML for CI systems: one `<testsuite>` per scenario, one `<testcase>` per
//! expectation. FAIL is a `<failure>`, ERROR an `<error>`, and INCONCLUSIVE a `<failure>`
//! unless [`JunitOptions::inconclusive_passes`] (then it is a passing case with a
//! `<system-out>` note).

use std::fmt::Write;

use super::escape_xml;
use crate::verify::result::{CheckResult, ExpectationResult, ScenarioResult, Verdict};

#[derive(Debug, Clone, Copy, Default)]
pub struct JunitOptions {
    /// Report INCONCLUSIVE as passing (default: as a failure).
    pub inconclusive_passes: bool,
}

pub fn junit(r: &CheckResult, opts: JunitOptions) -> String {
    let mut o = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let counts = |pred: &dyn Fn(Verdict) -> bool| {
        r.scenarios
            .iter()
            .flat_map(|s| s.expectations.iter())
            .filter(|e| pred(e.verdict))
            .count()
    };
    let _ = writeln!(
        o,
        "<testsuites name=\"crowdspec check\" tests=\"{}\" failures=\"{}\" errors=\"{}\">",
        r.family_size,
        counts(&|v| is_failure(v, opts)),
        counts(&|v| v == Verdict::Error)
    );
    for s in &r.scenarios {
        testsuite(&mut o, r, s, opts);
    }
    o.push_str("</testsuites>\n");
    o
}

/// Whether a verdict is a JUnit `<failure>`.
fn is_failure(v: Verdict, opts: JunitOptions) -> bool {
    v == Verdict::Fail || (v == Verdict::Inconclusive && !opts.inconclusive_passes)
}

/// One scenario's `<testsuite>`: its properties, warnings and one case per expectation.
fn testsuite(o: &mut String, r: &CheckResult, s: &ScenarioResult, opts: JunitOptions) {
    let fails = s
        .expectations
        .iter()
        .filter(|e| is_failure(e.verdict, opts))
        .count();
    let errors = s
        .expectations
        .iter()
        .filter(|e| e.verdict == Verdict::Error)
        .count();
    let _ = writeln!(
        o,
        "  <testsuite name=\"{}\" tests=\"{}\" failures=\"{fails}\" errors=\"{errors}\" time=\"{:.3}\">",
        escape_xml(&s.name),
        s.expectations.len(),
        s.timing.wall_s
    );
    let _ = writeln!(
        o,
        "    <properties><property name=\"source\" value=\"{}\"/><property name=\"runs\" value=\"{}\"/><property name=\"master_seed\" value=\"{}\"/><property name=\"family_alpha\" value=\"{}\"/><property name=\"scene_acceptance\" value=\"{:.3}\"/><property name=\"scene_draws\" value=\"{}\"/></properties>",
        escape_xml(&s.source),
        s.runs_done,
        s.master_seed,
        r.family_alpha,
        s.metrics.acceptance_rate,
        s.metrics.scene_draws
    );
    if !s.warnings.is_empty() {
        let text: Vec<String> = s.warnings.iter().map(|w| format!("WARNING: {w}")).collect();
        let _ = writeln!(
            o,
            "    <system-err>{}</system-err>",
            escape_xml(&text.join("\n"))
        );
    }
    for e in &s.expectations {
        testcase(o, s, e, opts);
    }
    let _ = writeln!(o, "  </testsuite>");
}

/// The text of a case's failure or note: verdict, claim, counts, bound, conditioning and
/// the failing runs.
fn case_detail(s: &ScenarioResult, e: &ExpectationResult) -> String {
    format!(
        "{}: {} with n = {}, k = {}, bound {:.4}, Holm-adjusted p = {:.3e}, {}{}; failing runs: {}",
        e.verdict,
        e.claim,
        e.n,
        e.k,
        e.bound,
        e.adjusted_p_pass,
        crate::report::text::conditioning(s),
        e.why_inconclusive
            .as_ref()
            .map(|w| format!("; why INCONCLUSIVE: {}", w.reason))
            .unwrap_or_default(),
        if e.failing_runs.is_empty() {
            "none".to_string()
        } else {
            e.failing_runs
                .iter()
                .zip(&e.failing_seeds)
                .map(|(r, s)| format!("#{r} ({s})"))
                .collect::<Vec<_>>()
                .join(", ")
        }
    )
}

/// One expectation's `<testcase>`.
fn testcase(o: &mut String, s: &ScenarioResult, e: &ExpectationResult, opts: JunitOptions) {
    let detail = case_detail(s, e);
    let _ = write!(
        o,
        "    <testcase classname=\"{}\" name=\"{}\"",
        escape_xml(&s.name),
        escape_xml(&e.id)
    );
    match e.verdict {
        Verdict::Pass => {
            let _ = writeln!(o, "/>");
        }
        Verdict::Inconclusive if opts.inconclusive_passes => {
            let _ = writeln!(
                o,
                "><system-out>{}</system-out></testcase>",
                escape_xml(&detail)
            );
        }
        Verdict::Fail | Verdict::Inconclusive => {
            let _ = writeln!(
                o,
                "><failure message=\"{}\" type=\"{}\">{}</failure></testcase>",
                escape_xml(&format!("{}: {}", e.verdict, e.claim)),
                e.verdict,
                escape_xml(&detail)
            );
        }
        Verdict::Error => {
            let msgs: Vec<String> = s
                .errors
                .iter()
                .map(|x| format!("run #{} ({}): {}", x.run, x.seed, x.message))
                .collect();
            let _ = writeln!(
                o,
                "><error message=\"{}\" type=\"ERROR\">{}</error></testcase>",
                escape_xml(&format!("{} run(s) errored", s.errors.len())),
                escape_xml(&msgs.join("\n"))
            );
        }
    }
}
