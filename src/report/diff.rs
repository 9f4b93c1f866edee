//! `golden diff` reports: terminal text, Markdown, and an HTML page with a plot of every
//! compared rate (golden vs new, with exact 95 % Clopper-Pearson intervals).

use std::fmt::Write;

use super::escape_xml;
use crate::verify::golden::{GoldenDiff, RateChange, ScenarioDiff, test_name};
use crate::verify::stats::two_sided;

fn runs_list(v: &[u32]) -> String {
    let shown: Vec<String> = v.iter().take(8).map(|r| format!("#{r}")).collect();
    let more = if v.len() > 8 {
        format!(" +{} more", v.len() - 8)
    } else {
        String::new()
    };
    format!("{}{more}", shown.join(" "))
}

fn rate_line(r: &RateChange) -> String {
    let verdict = if r.comparison.significant {
        "EXCEEDS Monte Carlo noise"
    } else {
        "within Monte Carlo noise"
    };
    let mut s = format!(
        "{}: {}/{} -> {}/{} ({:.3} -> {:.3}), {} p = {:.3e}: {verdict}",
        r.rate,
        r.golden_k,
        r.golden_n,
        r.new_k,
        r.new_n,
        r.comparison.before,
        r.comparison.after,
        test_name(r.comparison.test),
        r.comparison.p_value
    );
    if !r.only_golden.is_empty() || !r.only_new.is_empty() {
        let _ = write!(
            s,
            " [only golden: {}; only new: {}]",
            if r.only_golden.is_empty() {
                "-".into()
            } else {
                runs_list(&r.only_golden)
            },
            if r.only_new.is_empty() {
                "-".into()
            } else {
                runs_list(&r.only_new)
            }
        );
    }
    s
}

fn changed_rates(s: &ScenarioDiff) -> impl Iterator<Item = &RateChange> {
    s.rates
        .iter()
        .filter(|r| r.golden_k != r.new_k || r.golden_n != r.new_n || !r.only_new.is_empty())
}

/// Terminal text.
pub fn diff_text(d: &GoldenDiff) -> String {
    let mut o = String::new();
    for s in &d.scenarios {
        if s.new_scenario {
            let _ = writeln!(
                o,
                "{}: no golden result yet (run `crowdspec golden accept`)",
                s.scenario
            );
            continue;
        }
        if s.is_empty() {
            let _ = writeln!(o, "{}: unchanged", s.scenario);
            continue;
        }
        let _ = writeln!(
            o,
            "{}: {} change(s){}",
            s.scenario,
            s.changes.len(),
            if s.significant() {
                ", SIGNIFICANT rate change"
            } else {
                ""
            }
        );
        for c in &s.changes {
            let _ = writeln!(o, "  {}: {} -> {}", c.field, c.golden, c.new);
        }
        for r in changed_rates(s) {
            let _ = writeln!(o, "  rate {}", rate_line(r));
        }
    }
    let changed = d.scenarios.iter().filter(|s| !s.is_empty()).count();
    let significant = d.scenarios.iter().filter(|s| s.significant()).count();
    let _ = writeln!(
        o,
        "\n{} of {} scenario(s) differ from golden; {} with a rate change beyond Monte Carlo noise (alpha {} per rate)",
        changed,
        d.scenarios.len(),
        significant,
        d.alpha
    );
    o
}

/// Markdown (for a pull-request comment).
pub fn diff_markdown(d: &GoldenDiff) -> String {
    let mut o = String::from("# crowdspec golden diff\n\n");
    let _ = writeln!(
        o,
        "Rate changes are judged at alpha = {} each: exact McNemar on paired seeds, Fisher's exact test otherwise.\n",
        d.alpha
    );
    o.push_str("| scenario | status | changes | significant rate change |\n|---|---|---|---|\n");
    for s in &d.scenarios {
        let status = if s.new_scenario {
            "new (no golden)"
        } else if s.is_empty() {
            "unchanged"
        } else {
            "changed"
        };
        let _ = writeln!(
            o,
            "| `{}` | {status} | {} | {} |",
            s.scenario,
            s.changes.len(),
            if s.significant() { "**yes**" } else { "no" }
        );
    }
    for s in d
        .scenarios
        .iter()
        .filter(|s| !s.is_empty() && !s.new_scenario)
    {
        let _ = writeln!(o, "\n## `{}`\n", s.scenario);
        o.push_str("| field | golden | new |\n|---|---|---|\n");
        for c in &s.changes {
            let _ = writeln!(o, "| `{}` | `{}` | `{}` |", c.field, c.golden, c.new);
        }
        o.push_str(
            "\n| rate | golden | new | test | p | beyond noise |\n|---|---|---|---|---|---|\n",
        );
        for r in &s.rates {
            let _ = writeln!(
                o,
                "| {} | {}/{} | {}/{} | {} | {:.3e} | {} |",
                r.rate,
                r.golden_k,
                r.golden_n,
                r.new_k,
                r.new_n,
                test_name(r.comparison.test),
                r.comparison.p_value,
                if r.comparison.significant {
                    "**yes**"
                } else {
                    "no"
                }
            );
        }
    }
    o
}

/// An SVG plot: one row per rate, golden and new estimates with exact 95 % intervals.
pub fn rates_svg(s: &ScenarioDiff) -> String {
    let row_h = 34.0;
    let left = 230.0;
    let width = 640.0;
    let plot_w = width - left - 20.0;
    let height = 40.0 + row_h * s.rates.len() as f64;
    let x = |p: f64| left + plot_w * p.clamp(0.0, 1.0);
    let mut o = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" font-family=\"sans-serif\" font-size=\"12\">\n"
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
            "<text x=\"4\" y=\"{:.1}\">{}{}</text>",
            y + 4.0,
            escape_xml(&r.rate),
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

/// A self-contained HTML page.
pub fn diff_html(d: &GoldenDiff) -> String {
    let mut o = String::from(
        "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>crowdspec golden diff</title>\n<style>body{font-family:sans-serif;max-width:60em;margin:2em auto}table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px}.sig{color:#c33;font-weight:bold}</style></head><body>\n<h1>crowdspec golden diff</h1>\n",
    );
    let _ = writeln!(
        o,
        "<p>Each rate: golden (grey) and new (red) estimate with its exact 95 % Clopper-Pearson interval; <span class=\"sig\">*</span> marks a change beyond Monte Carlo noise at alpha = {} (exact McNemar on paired seeds, Fisher otherwise).</p>",
        d.alpha
    );
    for s in &d.scenarios {
        let _ = writeln!(o, "<h2>{}</h2>", escape_xml(&s.scenario));
        if s.new_scenario {
            o.push_str("<p>No golden result yet.</p>\n");
            continue;
        }
        if s.changes.is_empty() {
            o.push_str("<p>Unchanged.</p>\n");
        } else {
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
            let _ = writeln!(
                o,
                "<li{}>{}</li>",
                if r.comparison.significant {
                    " class=\"sig\""
                } else {
                    ""
                },
                escape_xml(&rate_line(r))
            );
        }
        o.push_str("</ul>\n");
        o.push_str(&rates_svg(s));
    }
    o.push_str("</body></html>\n");
    o
}
