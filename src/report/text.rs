//! The `check` table: per scenario, per expectation n, k, the deciding bound, the verdict
//! and the seeds of the runs that count against the claim.

use std::fmt::Write;

use super::fmt_opt;
use super::style::{paint, paint_in, verdict_tone};
use crate::sim::episode::{INTIMATE_M, PERSONAL_M, SAFETY_DISTANCE_M};
use crate::verify::Verdict;
use crate::verify::result::{BoundSide, CheckResult, ExpectationResult, ScenarioResult};

/// How many failing runs to list per expectation before "+N more".
pub const FAILING_SHOWN: usize = 5;

fn failing(e: &ExpectationResult) -> String {
    if e.failing_runs.is_empty() {
        return String::new();
    }
    let mut parts: Vec<String> = e
        .failing_runs
        .iter()
        .zip(&e.failing_seeds)
        .take(FAILING_SHOWN)
        .map(|(r, s)| format!("#{r} ({s})"))
        .collect();
    if e.failing_runs.len() > FAILING_SHOWN {
        parts.push(format!("+{} more", e.failing_runs.len() - FAILING_SHOWN));
    }
    parts.join(", ")
}

fn pad(s: &str, w: usize) -> String {
    format!("{s:<w$}")
}

/// One scenario's table (without timings when `timing` is false, e.g. for snapshots).
pub fn scenario_text(s: &ScenarioResult, timing: bool) -> String {
    scenario_text_color(s, timing, false)
}

/// [`scenario_text`], with the verdicts in colour when `color`.
pub fn scenario_text_color(s: &ScenarioResult, timing: bool, color: bool) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{}  ({})  {} runs{}, master seed {}",
        s.name,
        s.source,
        s.runs_done,
        if s.runs_done != s.runs_planned {
            format!(" of {}", s.runs_planned)
        } else {
            String::new()
        },
        s.master_seed
    );
    expectation_table(&mut o, s, color);
    let _ = writeln!(o, "  {}", conditioning(s));
    for w in &s.warnings {
        let _ = writeln!(o, "  WARNING: {w}");
    }
    for e in &s.expectations {
        if let Some(why) = &e.why_inconclusive {
            let _ = writeln!(o, "  {} INCONCLUSIVE: {}", e.id, why.reason);
        }
    }
    episode_lines(&mut o, s);
    if timing {
        let t = &s.timing;
        let _ = writeln!(
            o,
            "  wall clock: solve {:.2} ms mean, {:.2} ms median, {:.2} ms worst p95; step {:.2} ms median; {:.1} s",
            t.solve_ms_mean, t.solve_ms_median, t.solve_ms_p95_max, t.step_ms_median, t.wall_s
        );
    }
    for e in &s.errors {
        let _ = writeln!(o, "  ERROR run #{} ({}): {}", e.run, e.seed, e.message);
    }
    o
}

/// Column headers of the expectation table.
const HEADERS: [&str; 9] = [
    "expectation",
    "claim",
    "n",
    "k",
    "rate",
    "bound",
    "p (Holm)",
    "verdict",
    "failing runs (seed)",
];

/// The column of [`HEADERS`] holding the verdict (coloured).
const VERDICT_COLUMN: usize = 7;

/// One expectation's cells, in the order of [`HEADERS`].
fn expectation_row(e: &ExpectationResult) -> [String; 9] {
    let side = match e.bound_side {
        BoundSide::Upper => "<=",
        BoundSide::Lower => ">=",
    };
    let mut claim = e.claim.clone();
    if let Some(q) = &e.quantile {
        let _ = write!(
            claim,
            " [bound {} s, margin {} s]",
            fmt_opt(q.bound_s, 2),
            fmt_opt(q.margin_s, 2)
        );
    }
    let verdict = match &e.sequential {
        Some(seq) => format!(
            "{} (SPRT {}{})",
            e.verdict,
            seq.state,
            seq.decided_at
                .map(|n| format!(" at {n}"))
                .unwrap_or_default()
        ),
        None => e.verdict.to_string(),
    };
    [
        e.id.clone(),
        claim,
        e.n.to_string(),
        e.k.to_string(),
        format!("{:.3}", e.estimate),
        format!("{side} {:.4}", e.bound),
        format!("{:.2e}", e.adjusted_p_pass),
        verdict,
        failing(e),
    ]
}

/// The expectation table: headers and one row per expectation, columns padded to their
/// widest cell, the verdict coloured when `color`.
fn expectation_table(o: &mut String, s: &ScenarioResult, color: bool) {
    let rows: Vec<[String; 9]> = s.expectations.iter().map(expectation_row).collect();
    let mut widths: Vec<usize> = HEADERS.iter().map(|h| h.len()).collect();
    for r in &rows {
        for (w, c) in widths.iter_mut().zip(r.iter()) {
            *w = (*w).max(c.chars().count());
        }
    }
    let line = |cells: &[String], verdict: Option<Verdict>| {
        let mut l = String::from("  ");
        for (i, c) in cells.iter().enumerate() {
            if i + 1 == cells.len() {
                l.push_str(c);
            } else {
                let cell = pad(c, widths[i]);
                match verdict {
                    Some(v) if i == VERDICT_COLUMN => {
                        l.push_str(&paint_in(&cell, &v.to_string(), verdict_tone(v), color))
                    }
                    _ => l.push_str(&cell),
                }
                l.push_str("  ");
            }
        }
        l.trim_end().to_string()
    };
    let headers: Vec<String> = HEADERS.iter().map(|h| h.to_string()).collect();
    let _ = writeln!(o, "{}", line(&headers, None));
    for (r, e) in rows.iter().zip(&s.expectations) {
        let _ = writeln!(o, "{}", line(r, Some(e.verdict)));
    }
}

/// The episode metrics: outcome rates, proxemics and solver counts, collisions by kind.
fn episode_lines(o: &mut String, s: &ScenarioResult) {
    let m = &s.metrics;
    let _ = writeln!(
        o,
        "  episodes: goal {:.3}, collision {:.3}, success {:.3}; path {:.2} m, time to goal {} s, min distance mean {} m (lowest {} m)",
        m.goal_rate,
        m.collision_rate,
        m.success_rate,
        m.path_length_m_mean,
        fmt_opt(m.time_to_goal_s_mean, 2),
        fmt_opt(m.min_distance_m_mean, 2),
        fmt_opt(m.min_distance_m_min, 2),
    );
    let _ = writeln!(
        o,
        "  per episode: {:.2} s below {SAFETY_DISTANCE_M} m, {:.2} s intimate (<{INTIMATE_M} m), {:.2} s personal (<{PERSONAL_M} m); {} fallbacks, {} of {} steps not fully solved ({} infeasible, {} locally infeasible, {} not converged); scene acceptance {:.3}",
        m.time_below_safety_s_mean,
        m.time_intimate_s_mean,
        m.time_personal_s_mean,
        m.fallbacks,
        m.unsolved_steps,
        m.control_steps,
        m.infeasible_steps,
        m.locally_infeasible_steps,
        m.not_converged_steps,
        m.acceptance_rate
    );
    let _ = writeln!(
        o,
        "  collisions: {} with pedestrians ({} caused by the robot, {} by the pedestrian), {} with walls; lowest wall clearance {} m",
        m.collisions_robot_caused + m.collisions_pedestrian_caused,
        m.collisions_robot_caused,
        m.collisions_pedestrian_caused,
        m.collisions_wall,
        fmt_opt(m.min_wall_clearance_m_min, 3),
    );
}

/// The line that says what the verdicts are conditional on: the scene acceptance rate.
pub fn conditioning(s: &ScenarioResult) -> String {
    let m = &s.metrics;
    if m.scene_draws == 0 || m.scenes_accepted == m.scene_draws {
        format!(
            "verdicts over all sampled scenes: scene acceptance {:.3} ({} of {} draws accepted)",
            m.acceptance_rate, m.scenes_accepted, m.scene_draws
        )
    } else {
        format!(
            "verdicts conditional on the assumptions: scene acceptance {:.3} ({} of {} draws accepted)",
            m.acceptance_rate, m.scenes_accepted, m.scene_draws
        )
    }
}

/// The whole check report.
pub fn check_text(r: &CheckResult, timing: bool) -> String {
    check_text_color(r, timing, false)
}

/// [`check_text`], with the verdicts in colour when `color` (`--color`).
pub fn check_text_color(r: &CheckResult, timing: bool, color: bool) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "crowdspec check: {} scenario(s), {} expectation(s); Holm over all of them at family alpha {}",
        r.scenarios.len(),
        r.family_size,
        r.family_alpha
    );
    let _ = writeln!(
        o,
        "(bound = exact one-sided Clopper-Pearson bound at each expectation's confidence; p (Holm) = adjusted p-value of \"the claim is false\")"
    );
    for s in &r.scenarios {
        o.push('\n');
        o.push_str(&scenario_text_color(s, timing, color));
    }
    let t = &r.tally;
    let overall = r.overall();
    let _ = writeln!(
        o,
        "\nsummary: {} PASS, {} FAIL, {} INCONCLUSIVE, {} ERROR  ->  {}",
        t.pass,
        t.fail,
        t.inconclusive,
        t.error,
        paint(&overall.to_string(), verdict_tone(overall), color)
    );
    o
}

/// `mean ± half-width` of a normal-approximation 95 % interval of a mean.
fn mean_ci(mean: Option<f64>, sd: Option<f64>, n: u64) -> String {
    match (mean, sd) {
        (Some(m), Some(sd)) if n >= 2 => format!("{m:.2} ± {:.2}", 1.96 * sd / (n as f64).sqrt()),
        (Some(m), _) => format!("{m:.2}"),
        _ => "-".into(),
    }
}

/// A rate with its exact two-sided 95 % Clopper-Pearson interval.
fn rate_ci(rate: f64, n: u64) -> String {
    let k = (rate * n as f64).round() as u64;
    match crate::verify::stats::two_sided(k, n, 0.95) {
        Ok(ci) => format!("{rate:.3} [{:.3}, {:.3}]", ci.lower, ci.upper),
        Err(_) => format!("{rate:.3}"),
    }
}

/// The check as Markdown: one row of episode metrics per scenario (rates with exact 95 %
/// intervals, means with normal-approximation 95 % intervals, solve time in wall-clock ms),
/// then the verdicts.
pub fn check_markdown(r: &CheckResult) -> String {
    let mut o = String::new();
    o.push_str("| scenario | n | success | collision | by robot | by pedestrian | wall | goal | length m | time to goal s | min dist m | unsolved steps (infeasible, locally infeasible, not converged) | solve ms (mean) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for s in &r.scenarios {
        let m = &s.metrics;
        let n = s.runs_done as u64 - s.errors.len() as u64;
        let _ = writeln!(
            o,
            "| {} | {n} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} of {} ({}, {}, {}) | {:.1} |",
            md_code(&s.name),
            rate_ci(m.success_rate, n),
            rate_ci(m.collision_rate, n),
            m.collisions_robot_caused,
            m.collisions_pedestrian_caused,
            m.collisions_wall,
            rate_ci(m.goal_rate, n),
            mean_ci(Some(m.path_length_m_mean), Some(m.path_length_m_sd), n),
            mean_ci(m.time_to_goal_s_mean, m.time_to_goal_s_sd, m.goal_runs),
            mean_ci(m.min_distance_m_mean, m.min_distance_m_sd, m.distance_runs),
            m.unsolved_steps,
            m.control_steps,
            m.infeasible_steps,
            m.locally_infeasible_steps,
            m.not_converged_steps,
            s.timing.solve_ms_mean
        );
    }
    let _ = writeln!(
        o,
        "\n| scenario | scene acceptance | expectation | claim | n | k | bound | verdict |\n|---|---|---|---|---|---|---|---|"
    );
    for s in &r.scenarios {
        for e in &s.expectations {
            let _ = writeln!(
                o,
                "| {} | {:.3}{} | {} | {} | {} | {} | {:.4} | {}{} |",
                md_code(&s.name),
                s.metrics.acceptance_rate,
                if s.warnings.is_empty() { "" } else { " (low)" },
                md_cell(&e.id),
                md_cell(&e.claim),
                e.n,
                e.k,
                e.bound,
                e.verdict,
                e.why_inconclusive
                    .as_ref()
                    .map(|w| format!(": {}", md_cell(&w.reason)))
                    .unwrap_or_default()
            );
        }
    }
    let _ = writeln!(
        o,
        "\nHolm over {} expectations at family alpha {}: {} PASS, {} FAIL, {} INCONCLUSIVE, {} ERROR.",
        r.family_size,
        r.family_alpha,
        r.tally.pass,
        r.tally.fail,
        r.tally.inconclusive,
        r.tally.error
    );
    o
}

/// Text for a Markdown table cell: `|` escaped, backticks and newlines made harmless.
pub fn md_cell(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '|' => o.push_str("\\|"),
            '\\' => o.push_str("\\\\"),
            '`' => o.push_str("\\`"),
            '*' | '_' | '[' | ']' | '<' | '>' => {
                o.push('\\');
                o.push(c);
            }
            '\n' | '\r' => o.push(' '),
            c => o.push(c),
        }
    }
    o
}

/// Text as inline code in a Markdown table cell: a fence longer than any backtick run inside
/// it, `|` escaped (GitHub splits cells on `|` even inside code).
pub fn md_code(s: &str) -> String {
    let longest = s.split(|c| c != '`').map(str::len).max().unwrap_or(0);
    let fence = "`".repeat(longest + 1);
    let body = s.replace('|', "\\|").replace(['\n', '\r'], " ");
    let pad = if body.starts_with('`') || body.ends_with('`') {
        " "
    } else {
        ""
    };
    format!("{fence}{pad}{body}{pad}{fence}")
}
