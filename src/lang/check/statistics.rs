//! Runs, seeds, pairing, assumptions and expectations, and the minimum runs a claim needs.

use super::*;

/// What a scenario's `runs`, `seed`, `confidence`, `assume` and `expect` entries compile into.
pub(super) struct Statistics {
    pub(super) mode: Option<RunMode>,
    pub(super) master_seed: Option<u64>,
    pub(super) paired: Option<Option<String>>,
    pub(super) assumptions: Vec<Assumption>,
    pub(super) expectations: Vec<Expectation>,
}

impl<'a> Checker<'a> {
    /// The scenario's statistical entries, and whether its run count can pass every claim.
    pub(super) fn statistics(
        &mut self,
        f: &Fields<'_>,
        name: &str,
        name_span: Span,
        what: &str,
    ) -> Statistics {
        let runs_entry = f.one("runs");
        let mode = match runs_entry {
            Some(e) => self.single(e).and_then(|v| self.runs(v)),
            None => {
                self.missing(name_span, "runs", what, "100");
                None
            }
        };
        let master_seed = self.get(f, "seed", 0, |c, v| c.integer(v, 0, u64::MAX, "`seed`"));
        let base_name = name.split('[').next().unwrap_or(name).to_string();
        let paired = self.get(f, "paired", None, |c, v| c.pairing(v, &base_name));
        let confidence = self.get(f, "confidence", defaults::CONFIDENCE, |c, v| {
            c.probability(v, "`confidence`", false)
        });
        let mut assumptions = Vec::new();
        for e in f.all("assume") {
            if let Some(a) = self.assumption(e) {
                assumptions.push(a);
            }
        }
        let (expectations, exp_entries) =
            self.expectations(f, confidence.unwrap_or(defaults::CONFIDENCE));
        if f.all("expect").is_empty() {
            self.err_hint(
                Code::Statistics,
                name_span,
                format!("{what} has no expectations"),
                "add e.g. `expect collision below 5 percent`",
            );
        }
        if let (Some(mode), Some(re)) = (&mode, runs_entry) {
            self.enough_runs(mode, re, &expectations, &exp_entries);
        }
        Statistics {
            mode,
            master_seed,
            paired,
            assumptions,
            expectations,
        }
    }

    /// The `expect` entries, each kind once, with the entry each came from.
    fn expectations<'e>(
        &mut self,
        f: &Fields<'e>,
        conf: f64,
    ) -> (Vec<Expectation>, Vec<&'e Entry>) {
        let mut expectations = Vec::new();
        let mut exp_entries: Vec<&Entry> = Vec::new();
        for e in f.all("expect") {
            let Some(x) = self.expectation(e, conf) else {
                continue;
            };
            if let Some(prev) = expectations.iter().position(|p: &Expectation| p.id == x.id) {
                let first: &Entry = exp_entries[prev];
                self.reports.push(
                    Report::new(
                        Code::DuplicateName,
                        e.span.file,
                        e.span.range(),
                        format!("duplicate expectation `{}`", x.id),
                    )
                    .label(first.span.file, first.span.range(), "first here")
                    .hint("each kind of expectation (and each kind of collision) may appear once per scenario"),
                );
                continue;
            }
            expectations.push(x);
            exp_entries.push(e);
        }
        (expectations, exp_entries)
    }

    /// Minimum runs: a run count with which even a perfect record cannot pass a claim.
    fn enough_runs(
        &mut self,
        mode: &RunMode,
        runs_entry: &Entry,
        expectations: &[Expectation],
        entries: &[&Entry],
    ) {
        let n = match mode {
            RunMode::Fixed { count } => *count as u64,
            RunMode::Sequential { max } => *max as u64,
        };
        let sequential = matches!(mode, RunMode::Sequential { .. });
        for (x, e) in expectations.iter().zip(entries) {
            let need = if sequential {
                sequential_min_runs(x)
            } else {
                min_runs(x)
            };
            if n < need && need > MAX_RUNS {
                self.reports.push(
                    Report::new(
                        Code::Statistics,
                        e.span.file,
                        e.span.range(),
                        format!(
                            "expectation `{}` is too tight to ever pass within {MAX_RUNS} runs",
                            x.id
                        ),
                    )
                    .hint("loosen the threshold or lower the confidence"),
                );
            } else if n < need {
                let span = runs_entry
                    .values
                    .first()
                    .map(|v| v.span)
                    .unwrap_or(runs_entry.key.span);
                self.reports
                    .push(too_few_runs(x, e, span, n, need, sequential));
            }
        }
    }

    pub(super) fn runs(&mut self, v: &Value) -> Option<RunMode> {
        match &v.kind {
            ValueKind::Call {
                name: Some(n),
                args,
            } if n.name == "sequential" => {
                let b = self.bind(v, "sequential", args, &["max"], 1)?;
                let m = self.run_count(b[0]?)?;
                Some(RunMode::Sequential { max: m })
            }
            ValueKind::Number { .. } => self.run_count(v).map(|count| RunMode::Fixed { count }),
            _ => {
                self.err_hint(
                    Code::WrongType,
                    v.span,
                    "`runs` takes a run count or `sequential(max: N)`",
                    "write `runs 100` or `runs sequential(max: 500)`",
                );
                None
            }
        }
    }

    pub(super) fn run_count(&mut self, v: &Value) -> Option<u32> {
        if let ValueKind::Number { text, unit: None } = &v.kind
            && let Ok(n) = text.parse::<u64>()
            && n > MAX_RUNS
        {
            self.err_hint(
                Code::OutOfRange,
                v.span,
                format!("{n} runs requested, more than the maximum of {MAX_RUNS}"),
                "split the scenario, or use `sequential(max: N)` with N at most the maximum",
            );
            return None;
        }
        self.integer(v, 1, MAX_RUNS, "the run count")
            .map(|n| n as u32)
    }

    pub(super) fn assumption(&mut self, e: &Entry) -> Option<Assumption> {
        const KINDS: [&str; 3] = ["start_clearance", "goal_clearance", "pedestrian_separation"];
        if e.block.is_some() || e.values.len() != 2 {
            self.err_hint(
                Code::WrongType,
                e.span,
                "an assumption is `assume KIND DISTANCE`",
                "write e.g. `assume start_clearance 1 m`",
            );
            return None;
        }
        let kind = e.values[0].as_ident();
        let d = |c: &mut Self| c.scalar(&e.values[1], units::LENGTH, Range::NonNeg, "the distance");
        match kind {
            Some("start_clearance") => {
                d(self).map(|distance_m| Assumption::MinStartClearance { distance_m })
            }
            Some("goal_clearance") => {
                d(self).map(|distance_m| Assumption::MinGoalClearance { distance_m })
            }
            Some("pedestrian_separation") => {
                d(self).map(|distance_m| Assumption::MinPedestrianSeparation { distance_m })
            }
            _ => {
                let hint = kind
                    .and_then(|k| did_you_mean(k, KINDS))
                    .unwrap_or_else(|| format!("assumptions: {}", KINDS.join(", ")));
                self.err_hint(
                    Code::UnknownName,
                    e.values[0].span,
                    "unknown assumption",
                    hint,
                );
                None
            }
        }
    }

    pub(super) fn expectation(&mut self, e: &Entry, default_conf: f64) -> Option<Expectation> {
        const KINDS: [(&str, &[&str]); 4] = [
            ("collision", &["below"]),
            ("goal_reached", &["at_least"]),
            ("min_distance", &["at_least", "fraction"]),
            ("time_to_goal", &["quantile", "at_most"]),
        ];
        if let Some(b) = &e.block {
            self.err(Code::ValueOrBlock, b.span, "`expect` takes no block");
            return None;
        }
        let Some(first) = e.values.first() else {
            self.err_hint(
                Code::Missing,
                e.key.span,
                "`expect` needs a claim",
                "write e.g. `expect collision below 5 percent`",
            );
            return None;
        };
        let (kind, filter) = match &first.kind {
            ValueKind::Call {
                name: Some(n),
                args,
            } if n.name == "collision" => {
                (n.name.as_str(), Some(self.collision_filter(first, args)?))
            }
            _ => (first.as_ident().unwrap_or(""), None),
        };
        let Some((kind, words)) = KINDS.iter().find(|(k, _)| *k == kind) else {
            let hint = did_you_mean(kind, KINDS.iter().map(|(k, _)| *k)).unwrap_or_else(|| {
                "expectations: collision, goal_reached, min_distance, time_to_goal".into()
            });
            self.err_hint(Code::UnknownName, first.span, "unknown expectation", hint);
            return None;
        };
        let got = self.expect_words(e, kind, words)?;
        let confidence = match got[words.len()] {
            Some(v) => self.probability(v, "`confidence`", false)?,
            None => default_conf,
        };
        let kind_v = self.expectation_kind(kind, &got, filter)?;
        Some(Expectation {
            id: expectation_id(kind, filter.as_ref()),
            kind: kind_v,
            confidence,
        })
    }

    /// The words of `expect KIND WORD VALUE ...`: each of `words` (and `confidence`) at most
    /// once, every one of `words` present; their values in that order, then `confidence`'s.
    fn expect_words<'e>(
        &mut self,
        e: &'e Entry,
        kind: &str,
        words: &[&str],
    ) -> Option<Vec<Option<&'e Value>>> {
        let mut allowed: Vec<&str> = words.to_vec();
        allowed.push("confidence");
        let mut got: Vec<Option<&Value>> = vec![None; allowed.len()];
        let mut i = 1;
        let mut ok = true;
        while i < e.values.len() {
            let w = &e.values[i];
            let Some(word) = w.as_ident() else {
                self.err_hint(
                    Code::UnknownName,
                    w.span,
                    format!(
                        "expected one of {} here",
                        allowed
                            .iter()
                            .map(|a| format!("`{a}`"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                    format!("write `expect {kind} {}`", example_expect(kind)),
                );
                return None;
            };
            let Some(k) = allowed.iter().position(|a| *a == word) else {
                let hint = did_you_mean(word, allowed.iter().copied())
                    .unwrap_or_else(|| format!("write `expect {kind} {}`", example_expect(kind)));
                self.err_hint(
                    Code::UnknownName,
                    w.span,
                    format!("unexpected `{word}` in `expect {kind}`"),
                    hint,
                );
                return None;
            };
            let Some(v) = e.values.get(i + 1) else {
                self.err_hint(
                    Code::ValueOrBlock,
                    w.span,
                    format!("`{word}` needs a value"),
                    format!("write `expect {kind} {}`", example_expect(kind)),
                );
                return None;
            };
            if got[k].is_some() {
                self.err(Code::DuplicateKey, w.span, format!("`{word}` given twice"));
                ok = false;
            }
            got[k] = Some(v);
            i += 2;
        }
        for (k, w) in words.iter().enumerate() {
            if got[k].is_none() {
                self.err_hint(
                    Code::Missing,
                    e.span,
                    format!("`expect {kind}` is missing `{w}`"),
                    format!("write `expect {kind} {}`", example_expect(kind)),
                );
                ok = false;
            }
        }
        ok.then_some(got)
    }

    /// The claim of `expect KIND ...` from its word values (`got`, as [`Self::expect_words`]).
    fn expectation_kind(
        &mut self,
        kind: &str,
        got: &[Option<&Value>],
        filter: Option<CollisionFilter>,
    ) -> Option<ExpectationKind> {
        let p = |c: &mut Self, v: &Value, w: &str| c.probability(v, &format!("`{w}`"), false);
        Some(match kind {
            "collision" => ExpectationKind::CollisionProbability {
                below: p(self, got[0]?, "below")?,
                filter: filter.unwrap_or_default(),
            },
            "goal_reached" => ExpectationKind::GoalReached {
                at_least: p(self, got[0]?, "at_least")?,
            },
            "min_distance" => {
                let d = self.scalar(got[0]?, units::LENGTH, Range::Any, "the distance")?;
                let q = p(self, got[1]?, "fraction")?;
                ExpectationKind::MinDistance {
                    distance_m: d,
                    fraction: q,
                }
            }
            _ => {
                let q = p(self, got[0]?, "quantile")?;
                let t = self.scalar(got[1]?, units::TIME, Range::Positive, "the time")?;
                ExpectationKind::TimeToGoalQuantile {
                    quantile: q,
                    at_most_s: t,
                }
            }
        })
    }

    /// The arguments of `collision(with: pedestrian|wall, by: robot|pedestrian)`.
    pub(super) fn collision_filter(
        &mut self,
        call: &Value,
        args: &[Arg],
    ) -> Option<CollisionFilter> {
        let b = self.bind(call, "collision", args, &["with", "by"], 0)?;
        if b.iter().all(Option::is_none) {
            self.err_hint(
                Code::CollisionFilter,
                call.span,
                "`collision()` names no kind of collision",
                "write `collision` for every collision, or `collision(with: wall)`, `collision(with: pedestrian)`, `collision(by: robot)`",
            );
            return None;
        }
        let mut word = |v: Option<&Value>, what: &str, options: &[&str]| -> Option<Option<usize>> {
            let Some(v) = v else { return Some(None) };
            let name = v.as_ident().unwrap_or("");
            match options.iter().position(|o| *o == name) {
                Some(i) => Some(Some(i)),
                None => {
                    let hint = did_you_mean(name, options.iter().copied())
                        .unwrap_or_else(|| format!("`{what}` is one of {}", options.join(", ")));
                    self.err_hint(
                        Code::UnknownName,
                        v.span,
                        format!("unknown `{what}` value"),
                        hint,
                    );
                    None
                }
            }
        };
        let with = word(b[0], "with", &["pedestrian", "wall"]);
        let by = word(b[1], "by", &["robot", "pedestrian"]);
        let (with, by) = (with?, by?);
        let with = with.map(|i| [CollisionWith::Pedestrian, CollisionWith::Wall][i]);
        let by = by.map(|i| [CollisionBy::Robot, CollisionBy::Pedestrian][i]);
        if with == Some(CollisionWith::Wall) && by.is_some() {
            self.err_hint(
                Code::CollisionFilter,
                b[1]?.span,
                "a wall collision is always the robot's",
                "drop `by:` or write `with: pedestrian`",
            );
            return None;
        }
        Some(CollisionFilter { with, by })
    }
}

/// An expectation's id: its kind, with a collision filter's words appended
/// (`collision_with_wall`, `collision_by_robot`, `collision_with_pedestrian_by_robot`).
pub(super) fn expectation_id(kind: &str, filter: Option<&CollisionFilter>) -> String {
    let mut id = kind.to_string();
    if let Some(f) = filter {
        if let Some(w) = f.with {
            id.push_str(match w {
                CollisionWith::Pedestrian => "_with_pedestrian",
                CollisionWith::Wall => "_with_wall",
            });
        }
        if let Some(b) = f.by {
            id.push_str(match b {
                CollisionBy::Robot => "_by_robot",
                CollisionBy::Pedestrian => "_by_pedestrian",
            });
        }
    }
    id
}

pub(super) fn example_expect(kind: &str) -> &'static str {
    match kind {
        "collision" => "below 5 percent",
        "goal_reached" => "at_least 90 percent",
        "min_distance" => "at_least 0.2 m fraction 90 percent",
        _ => "quantile 0.9 at_most 20 s",
    }
}

pub(super) fn pct(c: f64) -> String {
    let p = c * 100.0;
    if (p - p.round()).abs() < 1e-9 {
        format!("{} %", p.round())
    } else {
        format!("{p} %")
    }
}

/// The fewest runs with which an expectation can pass at all (most favourable outcome:
/// zero events for an upper claim, all successes for a lower claim), by the exact
/// Clopper-Pearson one-sided bound and the strict verdict rule of `spec/language.md`.
/// One definition serves the compiler and the verdicts: `verify::stats`. A claim that no
/// representable number of runs can pass gives `u64::MAX`.
pub fn min_runs(x: &Expectation) -> u64 {
    use crate::verify::stats::{min_runs_all_success, min_runs_zero_failures};
    let need = match x.kind {
        ExpectationKind::CollisionProbability { below, .. } => {
            min_runs_zero_failures(below, x.confidence)
        }
        ExpectationKind::GoalReached { at_least: p }
        | ExpectationKind::MinDistance { fraction: p, .. }
        | ExpectationKind::TimeToGoalQuantile { quantile: p, .. } => {
            min_runs_all_success(p, x.confidence)
        }
    };
    need.unwrap_or(u64::MAX)
}

/// The fewest runs with which an expectation under `runs sequential(max: N)` can pass alone:
/// its SPRT on the bad-event rate must reach the PASS boundary with every run free of the bad
/// event (`verify::sequential::min_runs`, the definition `check` uses). `u64::MAX` if none can.
pub fn sequential_min_runs(x: &Expectation) -> u64 {
    let (delta, _) = crate::verify::bad_event(&x.kind);
    crate::verify::sequential::min_runs(delta, 1.0 - x.confidence).unwrap_or(u64::MAX)
}

/// Warnings for expectations whose declared runs cannot pass at the Holm level of the file's
/// family (every expectation of `plans`, the scenarios of one file): the first Holm step
/// tests at `alpha/m`, and a sequential expectation's SPRT always runs at `alpha/m`. A fixed
/// one below that minimum can still pass, but only if every claim with a smaller p-value
/// passes first; a sequential one cannot pass at all. Checked together with other files the
/// family is larger still. (Below the minimum for the claim alone is an error instead.)
pub fn holm_warnings(plans: &[crate::scenario::ScenarioPlan]) -> Vec<String> {
    let (alpha, m) = crate::verify::family_of(plans.iter());
    if m < 2 {
        return vec![];
    }
    let level = alpha / m as f64;
    let mut out = Vec::new();
    for p in plans {
        let (n, sequential) = match p.runs.mode {
            RunMode::Fixed { count } => (u64::from(count), false),
            RunMode::Sequential { max } => (u64::from(max), true),
        };
        for x in &p.expectations {
            let at_level = Expectation {
                confidence: 1.0 - level,
                ..x.clone()
            };
            let (alone, need) = if sequential {
                (sequential_min_runs(x), sequential_min_runs(&at_level))
            } else {
                (min_runs(x), min_runs(&at_level))
            };
            if n < alone || n >= need {
                continue;
            }
            out.push(format!(
                "scenario `{}`: {n} runs {} expectation `{}` at the Holm level of this file's family ({} expectations, alpha {alpha}: first step at {level:.3e}); it needs {need} runs{}",
                p.name,
                if sequential { "can never pass" } else { "may not pass" },
                x.id,
                m,
                if sequential {
                    " (its SPRT runs at alpha/m)".to_string()
                } else {
                    " unless every claim with a smaller p-value passes first".to_string()
                }
            ));
        }
    }
    out
}

/// "N runs can never pass expectation X", at the run count, naming the claim's need.
fn too_few_runs(
    x: &Expectation,
    e: &Entry,
    span: Span,
    n: u64,
    need: u64,
    sequential: bool,
) -> Report {
    let perfect = if matches!(x.kind, ExpectationKind::CollisionProbability { .. }) {
        "no collision at all"
    } else {
        "every run succeeding"
    };
    let how = if sequential {
        "bring the SPRT's likelihood ratio to its PASS boundary"
    } else {
        "push the one-sided Clopper-Pearson bound past the threshold"
    };
    let runs = if sequential {
        format!("sequential(max: {need})")
    } else {
        need.to_string()
    };
    Report::new(
        Code::Statistics,
        span.file,
        span.range(),
        format!("{n} runs can never pass expectation `{}`: at least {need} are needed", x.id),
    )
    .label(
        e.span.file,
        e.span.range(),
        format!("needs {need} runs at {} confidence", pct(x.confidence)),
    )
    .hint(format!(
        "even with {perfect}, {n} runs cannot {how}; use `runs {runs}` or more (Holm correction over several claims may need more)"
    ))
}
