//! `golden diff` reports: terminal text, Markdown (for a pull-request comment) and one
//! self-contained HTML page (inline SVG, nothing loaded from outside) with a summary at the
//! top, a row per scenario with the golden and new rates and their exact 95 % intervals drawn
//! as a small plot, and the changed runs linked to their replay pictures.

use std::fmt::Write;

use super::escape_xml;
use super::style::{Tone, paint};
use super::text::{md_cell, md_code};
use crate::verify::golden::{
    Cause, GoldenDiff, MetricChange, RateChange, RunSet, ScenarioDiff, TimingInfo, test_name,
};
use crate::verify::stats::two_sided;
use crate::verify::store::file_stem;

/// Changed runs listed per rate or metric before "+N more".
pub const RUNS_SHOWN: usize = 8;

fn runs_list(v: &[u32]) -> String {
    let shown: Vec<String> = v.iter().take(RUNS_SHOWN).map(|r| format!("#{r}")).collect();
    let more = if v.len() > RUNS_SHOWN {
        format!(" +{} more", v.len() - RUNS_SHOWN)
    } else {
        String::new()
    };
    format!("{}{more}", shown.join(" "))
}

fn noise(significant: bool) -> &'static str {
    if significant {
        "EXCEEDS Monte Carlo noise"
    } else {
        "within Monte Carlo noise"
    }
}

fn cause_text(c: Cause) -> &'static str {
    match c {
        Cause::Unchanged => "unchanged",
        Cause::ScenarioChanged => "scenario changed (different plan hash)",
        Cause::BehaviourChanged => "same scenario, behaviour changed (same plan hash)",
        Cause::Unknown => "changed (golden file has no plan hash: cause unknown)",
    }
}

fn rate_line(r: &RateChange) -> String {
    let mut s = format!(
        "{}{}: {}/{} -> {}/{} ({:.3} -> {:.3}), {} p = {:.3e}, adjusted {:.3e}: {}",
        r.rate,
        if r.runs == RunSet::Added {
            " [added runs vs golden]"
        } else {
            ""
        },
        r.golden_k,
        r.golden_n,
        r.new_k,
        r.new_n,
        r.comparison.before,
        r.comparison.after,
        test_name(r.comparison.test),
        r.comparison.p_value,
        r.adjusted_p,
        noise(r.comparison.significant)
    );
    if !r.only_golden.is_empty() || !r.only_new.is_empty() {
        let list = |v: &[u32]| {
            if v.is_empty() {
                "-".to_string()
            } else {
                runs_list(v)
            }
        };
        let _ = write!(
            s,
            " [only golden: {}; only new: {}]",
            list(&r.only_golden),
            list(&r.only_new)
        );
    }
    s
}

fn metric_line(m: &MetricChange) -> String {
    let t = &m.test;
    format!(
        "{}: median change {:+.3}, mean {:+.3}; {} rose, {} fell of {} paired runs; sign test p = {:.3e}, adjusted {:.3e}: {}{}",
        m.metric,
        t.median_change,
        t.mean_change,
        t.increased,
        t.decreased,
        t.pairs,
        t.p_value,
        m.adjusted_p,
        noise(m.significant),
        if m.changed_runs.is_empty() {
            String::new()
        } else {
            format!(" [largest changes: {}]", runs_list(&m.changed_runs))
        }
    )
}

fn timing_line(t: &TimingInfo) -> Option<String> {
    let n = t.new.as_ref()?;
    let ratio = |a: f64, b: f64| {
        if a > 0.0 {
            format!(" ({:.2}x)", b / a)
        } else {
            String::new()
        }
    };
    Some(match &t.golden {
        Some(g) => format!(
            "timing (information only, wall clock): solve median {:.3} -> {:.3} ms{}, step median {:.3} -> {:.3} ms{}",
            g.solve_ms_median,
            n.solve_ms_median,
            ratio(g.solve_ms_median, n.solve_ms_median),
            g.step_ms_median,
            n.step_ms_median,
            ratio(g.step_ms_median, n.step_ms_median)
        ),
        None => format!(
            "timing (information only, wall clock): solve median {:.3} ms, step median {:.3} ms",
            n.solve_ms_median, n.step_ms_median
        ),
    })
}

fn changed_rates(s: &ScenarioDiff) -> impl Iterator<Item = &RateChange> {
    s.rates.iter().filter(|r| {
        r.golden_k != r.new_k
            || r.golden_n != r.new_n
            || !r.only_new.is_empty()
            || !r.only_golden.is_empty()
    })
}

fn changed_metrics(s: &ScenarioDiff) -> impl Iterator<Item = &MetricChange> {
    s.metrics
        .iter()
        .filter(|m| m.test.increased + m.test.decreased > 0)
}

/// Runs to replay: those whose outcome or metrics changed most, for the significant tests
/// first, then for the others.
fn runs_to_replay(s: &ScenarioDiff) -> Vec<u32> {
    let mut v: Vec<u32> = Vec::new();
    let mut add = |runs: &[u32]| {
        for &r in runs {
            if !v.contains(&r) {
                v.push(r);
            }
        }
    };
    for sig in [true, false] {
        for r in s.rates.iter().filter(|r| r.comparison.significant == sig) {
            add(&r.only_new);
            add(&r.only_golden);
        }
        for m in s.metrics.iter().filter(|m| m.significant == sig) {
            add(&m.changed_runs);
        }
    }
    v
}

/// What the reviewer should do next, in one paragraph.
fn next_steps(d: &GoldenDiff) -> Vec<String> {
    let mut v = Vec::new();
    for s in d.scenarios.iter().filter(|s| s.significant()) {
        if let Some(r) = runs_to_replay(s).first() {
            v.push(format!(
                "{}: {}; replay a changed run: crowdspec replay {} --scenario '{}' --run {r}",
                s.scenario,
                cause_text(s.cause),
                s.source,
                s.scenario
            ));
        }
    }
    if !d.is_empty() {
        v.push(
            "if every change is intended: crowdspec golden accept (refuses FAILing claims unless --allow-fail; deletes the golden files of removed scenarios)"
                .into(),
        );
    }
    v
}

/// Terminal text.
pub fn diff_text(d: &GoldenDiff) -> String {
    diff_text_color(d, false)
}

/// [`diff_text`], in colour when `color` (`--color`): unchanged scenarios green, changes
/// yellow, changes beyond Monte Carlo noise and removals red.
pub fn diff_text_color(d: &GoldenDiff, color: bool) -> String {
    let mut o = String::new();
    for s in &d.scenarios {
        if s.new_scenario {
            let _ = writeln!(
                o,
                "{}: {} (run `crowdspec golden accept`)",
                s.scenario,
                paint("no golden result yet", Tone::Doubtful, color)
            );
            continue;
        }
        if s.is_empty() {
            let _ = writeln!(
                o,
                "{}: {}",
                s.scenario,
                paint("unchanged", Tone::Good, color)
            );
            continue;
        }
        let _ = writeln!(
            o,
            "{}: {}, {}{}",
            paint(&s.scenario, Tone::Strong, color),
            paint(
                &format!("{} change(s)", s.changes.len()),
                Tone::Doubtful,
                color
            ),
            cause_text(s.cause),
            if s.significant() {
                format!("; {}", paint("SIGNIFICANT change", Tone::Bad, color))
            } else {
                String::new()
            }
        );
        for c in &s.changes {
            let _ = writeln!(
                o,
                "  {}: {} -> {}",
                c.field,
                c.golden,
                paint(&c.new, Tone::Doubtful, color)
            );
        }
        for r in changed_rates(s) {
            let _ = writeln!(o, "  rate {}", rate_line(r));
        }
        for m in changed_metrics(s) {
            let _ = writeln!(o, "  metric {}", metric_line(m));
        }
        let _ = writeln!(
            o,
            "  scene acceptance {} -> {:.3}",
            s.acceptance.0.map_or("-".into(), |a| format!("{a:.3}")),
            s.acceptance.1
        );
        if let Some(t) = timing_line(&s.timing) {
            let _ = writeln!(o, "  {t}");
        }
    }
    for r in &d.removed {
        let _ = writeln!(o, "{}", paint(&removed_line(r), Tone::Bad, color));
    }
    let changed = d.scenarios.iter().filter(|s| !s.is_empty()).count();
    let significant = d.scenarios.iter().filter(|s| s.significant()).count();
    let _ = writeln!(
        o,
        "\n{changed} of {} scenario(s) differ from golden, {} removed; {significant} with a change beyond Monte Carlo noise ({})",
        d.scenarios.len(),
        d.removed.len(),
        d.correction
    );
    for step in next_steps(d) {
        let _ = writeln!(o, "next: {step}");
    }
    o
}

fn removed_line(r: &crate::verify::golden::RemovedScenario) -> String {
    format!(
        "{}: REMOVED (golden file {}; source {}){}",
        r.scenario,
        r.file.display(),
        r.source,
        if r.renamed_to.is_empty() {
            String::new()
        } else {
            format!("; perhaps renamed to {}", r.renamed_to.join(", "))
        }
    )
}

fn status(s: &ScenarioDiff) -> &'static str {
    if s.new_scenario {
        "new (no golden)"
    } else if s.is_empty() {
        "unchanged"
    } else {
        cause_text(s.cause)
    }
}

/// Markdown (for a pull-request comment): user text escaped, changed runs listed.
pub fn diff_markdown(d: &GoldenDiff) -> String {
    let mut o = String::from("# crowdspec golden diff\n\n");
    let _ = writeln!(
        o,
        "Rates: exact McNemar on paired seeds (added runs: Fisher against the golden rate), Fisher otherwise; metrics: exact sign test on seed-paired runs. Corrected together: {}. Timing is information only.\n",
        md_cell(&d.correction)
    );
    o.push_str("| scenario | status | changes | significant change | scene acceptance |\n|---|---|---|---|---|\n");
    for s in &d.scenarios {
        let _ = writeln!(
            o,
            "| {} | {} | {} | {} | {} -> {:.3} |",
            md_code(&s.scenario),
            status(s),
            s.changes.len(),
            if s.significant() { "**yes**" } else { "no" },
            s.acceptance.0.map_or("-".into(), |a| format!("{a:.3}")),
            s.acceptance.1
        );
    }
    for r in &d.removed {
        let _ = writeln!(
            o,
            "| {} | **removed**{} | | | |",
            md_code(&r.scenario),
            if r.renamed_to.is_empty() {
                String::new()
            } else {
                format!(
                    " (perhaps renamed to {})",
                    r.renamed_to
                        .iter()
                        .map(|n| md_code(n))
                        .collect::<Vec<_>>()
                        .join(", ")
                )
            }
        );
    }
    for s in d
        .scenarios
        .iter()
        .filter(|s| !s.is_empty() && !s.new_scenario)
    {
        scenario_markdown(&mut o, s);
    }
    let steps = next_steps(d);
    if !steps.is_empty() {
        o.push_str("\n## What to do\n\n");
        for step in steps {
            let _ = writeln!(o, "- {}", md_cell(&step));
        }
    }
    o
}

fn scenario_markdown(o: &mut String, s: &ScenarioDiff) {
    let _ = writeln!(
        o,
        "\n## {}\n\n{}\n",
        md_code(&s.scenario),
        cause_text(s.cause)
    );
    o.push_str("| field | golden | new |\n|---|---|---|\n");
    for c in &s.changes {
        let _ = writeln!(
            o,
            "| {} | {} | {} |",
            md_code(&c.field),
            md_code(&c.golden),
            md_code(&c.new)
        );
    }
    o.push_str("\n| rate | runs | golden | new | test | p | adjusted p | beyond noise | runs only golden | runs only new |\n|---|---|---|---|---|---|---|---|---|---|\n");
    for r in &s.rates {
        let _ = writeln!(
            o,
            "| {} | {} | {}/{} | {}/{} | {} | {:.3e} | {:.3e} | {} | {} | {} |",
            md_cell(&r.rate),
            if r.runs == RunSet::Added {
                "added"
            } else {
                "shared"
            },
            r.golden_k,
            r.golden_n,
            r.new_k,
            r.new_n,
            test_name(r.comparison.test),
            r.comparison.p_value,
            r.adjusted_p,
            if r.comparison.significant {
                "**yes**"
            } else {
                "no"
            },
            runs_list(&r.only_golden),
            runs_list(&r.only_new)
        );
    }
    if !s.metrics.is_empty() {
        o.push_str("\n| metric | median change | mean change | rose / fell / pairs | sign test p | adjusted p | beyond noise | largest changes |\n|---|---|---|---|---|---|---|---|\n");
        for m in &s.metrics {
            let t = &m.test;
            let _ = writeln!(
                o,
                "| {} | {:+.3} | {:+.3} | {} / {} / {} | {:.3e} | {:.3e} | {} | {} |",
                md_cell(&m.metric),
                t.median_change,
                t.mean_change,
                t.increased,
                t.decreased,
                t.pairs,
                t.p_value,
                m.adjusted_p,
                if m.significant { "**yes**" } else { "no" },
                runs_list(&m.changed_runs)
            );
        }
    }
    if let Some(t) = timing_line(&s.timing) {
        let _ = writeln!(o, "\n{}", md_cell(&t));
    }
}

/// A small SVG plot of one scenario's rates: golden (grey) and new (red) estimates with their
/// exact 95 % Clopper-Pearson intervals, one row per rate.
pub fn rates_svg(s: &ScenarioDiff) -> String {
    let row_h = 34.0;
    let left = 260.0;
    let width = 660.0;
    let plot_w = width - left - 20.0;
    let height = 40.0 + row_h * s.rates.len() as f64;
    let x = |p: f64| left + plot_w * p.clamp(0.0, 1.0);
    let mut o = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"rates\" width=\"{width}\" height=\"{height}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"{width}\" height=\"{height}\" fill=\"#fff\"/>\n"
    );
    for t in 0..=4 {
        let p = f64::from(t) * 0.25;
        let _ = writeln!(
            o,
            "<line x1=\"{0:.1}\" y1=\"20\" x2=\"{0:.1}\" y2=\"{1:.1}\" stroke=\"#ddd\"/><text x=\"{0:.1}\" y=\"14\" text-anchor=\"middle\">{p}</text>",
            x(p),
            height - 10.0
        );
    }
    for (i, r) in s.rates.iter().enumerate() {
        let y = 36.0 + row_h * i as f64;
        let _ = writeln!(
            o,
            "<text x=\"4\" y=\"{:.1}\">{}{}{}</text>",
            y + 4.0,
            escape_xml(&r.rate),
            if r.runs == RunSet::Added {
                " (added runs)"
            } else {
                ""
            },
            if r.comparison.significant { " *" } else { "" }
        );
        for (j, (k, n, colour)) in [(r.golden_k, r.golden_n, "#888"), (r.new_k, r.new_n, "#c33")]
            .into_iter()
            .enumerate()
        {
            if n == 0 {
                continue;
            }
            let yy = y - 6.0 + 12.0 * j as f64;
            if let Ok(ci) = two_sided(k, n, 0.95) {
                let _ = writeln!(
                    o,
                    "<line x1=\"{:.1}\" y1=\"{yy:.1}\" x2=\"{:.1}\" y2=\"{yy:.1}\" stroke=\"{colour}\" stroke-width=\"2\"/>",
                    x(ci.lower),
                    x(ci.upper)
                );
            }
            let _ = writeln!(
                o,
                "<circle cx=\"{:.1}\" cy=\"{yy:.1}\" r=\"4\" fill=\"{colour}\"/>",
                x(k as f64 / n as f64)
            );
        }
    }
    o.push_str("</svg>\n");
    o
}

/// Links to the replay pictures (`replay/<stem>-run<i>.svg`, as `crowdspec replay` writes
/// them next to the page) of the given runs.
fn replay_links(s: &ScenarioDiff, runs: &[u32]) -> String {
    let stem = file_stem(&s.scenario);
    runs.iter()
        .take(RUNS_SHOWN)
        .map(|r| {
            format!(
                "<a class=\"run\" href=\"replay/{}-run{r}.svg\" title=\"crowdspec replay {} --scenario '{}' --run {r}\">#{r}</a>",
                escape_xml(&stem),
                escape_xml(&s.source),
                escape_xml(&s.scenario)
            )
        })
        .collect::<Vec<_>>()
        .join(" ")
}

const HTML_HEAD: &str = "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>crowdspec golden diff</title>\n<style>body{font-family:sans-serif;max-width:72em;margin:2em auto;background:#fff;color:#222}table{border-collapse:collapse;margin:0.5em 0;max-width:100%}td,th{border:1px solid #ccc;padding:2px 6px;vertical-align:top;overflow-wrap:anywhere}.sig{color:#c33;font-weight:bold}#summary{border:2px solid #c33;padding:0.5em 1em;background:#fdf3f3}#summary.clean{border-color:#3a3;background:#f3fdf3}code{background:#f4f4f4}</style></head><body>\n<h1>crowdspec golden diff</h1>\n";

fn html_summary(o: &mut String, d: &GoldenDiff) {
    let significant: Vec<&ScenarioDiff> = d.scenarios.iter().filter(|s| s.significant()).collect();
    let changed = d.scenarios.iter().filter(|s| !s.is_empty()).count();
    let _ = writeln!(
        o,
        "<section id=\"summary\"{}><h2>Summary</h2><p>{changed} of {} scenario(s) differ from golden, {} removed; <span id=\"significant-count\">{}</span> with a change beyond Monte Carlo noise ({}).</p>",
        if d.is_empty() { " class=\"clean\"" } else { "" },
        d.scenarios.len(),
        d.removed.len(),
        significant.len(),
        escape_xml(&d.correction)
    );
    if !significant.is_empty() {
        o.push_str("<ul>\n");
        for s in &significant {
            let _ = writeln!(
                o,
                "<li class=\"sig\"><a href=\"#s-{}\">{}</a>: {}</li>",
                escape_xml(&file_stem(&s.scenario)),
                escape_xml(&s.scenario),
                escape_xml(cause_text(s.cause))
            );
        }
        o.push_str("</ul>\n");
    }
    let steps = next_steps(d);
    if !steps.is_empty() {
        o.push_str("<p>What to do:</p><ul id=\"next-steps\">\n");
        for step in steps {
            let _ = writeln!(o, "<li><code>{}</code></li>", escape_xml(&step));
        }
        o.push_str("</ul>\n");
    }
    o.push_str("</section>\n");
}

/// A small inline plot for the overview row: the shared-run collision and goal-missed rates,
/// golden (grey) and new (red), with exact 95 % intervals, on a 0-1 axis.
fn mini_svg(s: &ScenarioDiff) -> String {
    let (w, left, row) = (220.0, 8.0, 14.0);
    let x = |p: f64| left + (w - 2.0 * left) * p.clamp(0.0, 1.0);
    let rates: Vec<&RateChange> = ["collision", "goal missed"]
        .iter()
        .filter_map(|n| {
            s.rates
                .iter()
                .find(|r| r.rate == *n && r.runs == RunSet::Shared)
        })
        .collect();
    let h = 6.0 + row * rates.len() as f64;
    let mut o = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" class=\"mini\" width=\"{w}\" height=\"{h}\"><rect width=\"{w}\" height=\"{h}\" fill=\"#fafafa\" stroke=\"#ddd\"/>"
    );
    for (i, r) in rates.iter().enumerate() {
        let y0 = 6.0 + row * i as f64;
        for (j, (k, n, colour)) in [(r.golden_k, r.golden_n, "#888"), (r.new_k, r.new_n, "#c33")]
            .into_iter()
            .enumerate()
        {
            let y = y0 + 4.0 * j as f64;
            if let (true, Ok(ci)) = (n > 0, two_sided(k, n, 0.95)) {
                let _ = write!(
                    o,
                    "<line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{colour}\" stroke-width=\"2\"/><circle cx=\"{:.1}\" cy=\"{y:.1}\" r=\"2.5\" fill=\"{colour}\"/>",
                    x(ci.lower),
                    x(ci.upper),
                    x(k as f64 / n as f64)
                );
            }
        }
    }
    o.push_str("</svg>");
    o
}

fn html_overview(o: &mut String, d: &GoldenDiff) {
    o.push_str("<h2>Scenarios</h2>\n<table id=\"overview\"><tr><th>scenario</th><th>status</th><th>collision golden -> new</th><th>goal missed golden -> new</th><th>rates (grey golden, red new, 95 % intervals)</th><th>scene acceptance</th></tr>\n");
    let rate = |s: &ScenarioDiff, name: &str| {
        s.rates
            .iter()
            .find(|r| r.rate == name && r.runs == RunSet::Shared)
            .map_or("-".into(), |r| {
                format!(
                    "{}/{} -> {}/{}{}",
                    r.golden_k,
                    r.golden_n,
                    r.new_k,
                    r.new_n,
                    if r.comparison.significant { " *" } else { "" }
                )
            })
    };
    for s in &d.scenarios {
        let _ = writeln!(
            o,
            "<tr class=\"scenario{}\"><td><a href=\"#s-{}\">{}</a></td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{} -> {:.3}</td></tr>",
            if s.significant() { " sig" } else { "" },
            escape_xml(&file_stem(&s.scenario)),
            escape_xml(&s.scenario),
            escape_xml(status(s)),
            rate(s, "collision"),
            rate(s, "goal missed"),
            mini_svg(s),
            s.acceptance.0.map_or("-".into(), |a| format!("{a:.3}")),
            s.acceptance.1
        );
    }
    for r in &d.removed {
        let _ = writeln!(
            o,
            "<tr class=\"removed\"><td>{}</td><td>removed{}</td><td></td><td></td><td></td><td></td></tr>",
            escape_xml(&r.scenario),
            escape_xml(&if r.renamed_to.is_empty() {
                String::new()
            } else {
                format!(" (perhaps renamed to {})", r.renamed_to.join(", "))
            })
        );
    }
    o.push_str("</table>\n");
}

fn html_scenario(o: &mut String, s: &ScenarioDiff) {
    let _ = writeln!(
        o,
        "<h2 id=\"s-{}\">{}</h2>\n<p>{}</p>",
        escape_xml(&file_stem(&s.scenario)),
        escape_xml(&s.scenario),
        escape_xml(status(s))
    );
    if s.new_scenario {
        return;
    }
    if !s.changes.is_empty() {
        o.push_str("<table><tr><th>field</th><th>golden</th><th>new</th></tr>\n");
        for c in &s.changes {
            let _ = writeln!(
                o,
                "<tr><td><code>{}</code></td><td><code>{}</code></td><td><code>{}</code></td></tr>",
                escape_xml(&c.field),
                escape_xml(&c.golden),
                escape_xml(&c.new)
            );
        }
        o.push_str("</table>\n");
    }
    o.push_str("<ul>\n");
    for r in &s.rates {
        let changed: Vec<u32> = r.only_golden.iter().chain(&r.only_new).copied().collect();
        let _ = writeln!(
            o,
            "<li{}>{}{}</li>",
            if r.comparison.significant {
                " class=\"sig\""
            } else {
                ""
            },
            escape_xml(&rate_line(r)),
            if changed.is_empty() {
                String::new()
            } else {
                format!(" replay: {}", replay_links(s, &changed))
            }
        );
    }
    for m in &s.metrics {
        let _ = writeln!(
            o,
            "<li{}>{}{}</li>",
            if m.significant { " class=\"sig\"" } else { "" },
            escape_xml(&metric_line(m)),
            if m.changed_runs.is_empty() {
                String::new()
            } else {
                format!(" replay: {}", replay_links(s, &m.changed_runs))
            }
        );
    }
    if let Some(t) = timing_line(&s.timing) {
        let _ = writeln!(o, "<li>{}</li>", escape_xml(&t));
    }
    o.push_str("</ul>\n");
    o.push_str(&rates_svg(s));
}

/// A self-contained HTML page.
pub fn diff_html(d: &GoldenDiff) -> String {
    let mut o = String::from(HTML_HEAD);
    html_summary(&mut o, d);
    html_overview(&mut o, d);
    let _ = writeln!(
        o,
        "<p>Each plot: golden (grey) and new (red) estimate of every rate with its exact 95 % Clopper-Pearson interval; <span class=\"sig\">*</span> marks a change beyond Monte Carlo noise ({}). Run links open the pictures <code>crowdspec replay</code> writes into <code>replay/</code> next to this page.</p>",
        escape_xml(&d.correction)
    );
    for s in &d.scenarios {
        html_scenario(&mut o, s);
    }
    o.push_str("</body></html>\n");
    o
}
