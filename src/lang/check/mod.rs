//! The schema: turns the (merged, swept) entries of one scenario into a
//! [`ScenarioPlan`], collecting every error. Units are checked by dimension and
//! converted to SI here.
//!
//! One file per concern: [`values`] (quantities, units, distributions, plain values),
//! [`world`], [`robot`], [`pedestrians`] (scripted pedestrians, crowd models, noise),
//! [`replays`], [`stack`] (predictor and planner), [`statistics`] (runs, assumptions,
//! expectations, minimum runs) and [`files`], the only place that reads the file system.
//! This file holds the checker itself, the schemas and the scenario as a whole.

mod files;
mod pedestrians;
mod replays;
mod robot;
mod stack;
mod statistics;
mod values;
mod world;

pub use files::display_path;
use files::model_split;
pub use stack::{default_planner, default_predictor};
pub use statistics::{holm_warnings, min_runs, sequential_min_runs};
use values::dist_support;

use std::path::{Path, PathBuf};

use super::CompileOptions;
use super::ast::*;
use super::diagnostic::{Code, Report, SourceMap, did_you_mean};
use super::format;
use super::units::{self, Dim};
use crate::scenario::*;

/// Largest run count (fixed or sequential maximum) a plan may ask for.
pub const MAX_RUNS: u64 = 100_000;
/// Largest magnitude of any quantity in SI units (keeps the numerics finite).
pub const MAX_MAGNITUDE: f64 = 1e9;
/// Largest time step.
pub const MAX_DT_S: f64 = 5.0;
/// Longest episode.
pub const MAX_TIME_LIMIT_S: f64 = 3600.0;

pub struct Checker<'a> {
    pub reports: Vec<Report>,
    pub sources: &'a SourceMap,
    pub opts: &'a CompileOptions,
    /// `noise [...]` references to undeclared noise models reported so far (an unused-model
    /// error would only follow from them).
    unknown_noise_refs: usize,
}

#[derive(Clone, Copy, PartialEq)]
enum Range {
    Any,
    Positive,
    NonNeg,
}

type Schema = &'static [(&'static str, bool)];

struct Fields<'e> {
    map: Vec<(&'static str, Vec<&'e Entry>)>,
}

impl<'e> Fields<'e> {
    fn one(&self, key: &str) -> Option<&'e Entry> {
        self.map
            .iter()
            .find(|(k, _)| *k == key)
            .and_then(|(_, v)| v.first().copied())
    }
    fn all(&self, key: &str) -> Vec<&'e Entry> {
        self.map
            .iter()
            .find(|(k, _)| *k == key)
            .map(|(_, v)| v.clone())
            .unwrap_or_default()
    }
}

fn keys_list(schema: Schema) -> String {
    schema
        .iter()
        .map(|(k, _)| format!("`{k}`"))
        .collect::<Vec<_>>()
        .join(", ")
}

const SCENARIO: Schema = &[
    ("description", false),
    ("world", false),
    ("robot", false),
    ("pedestrian", true),
    ("replay", true),
    ("noise", true),
    ("predictor", false),
    ("planner", false),
    ("runs", false),
    ("seed", false),
    ("paired", false),
    ("confidence", false),
    ("assume", true),
    ("expect", true),
    ("sweep", true),
];
const WORLD: Schema = &[
    ("corridor", false),
    ("room", false),
    ("open", false),
    ("obstacle", true),
    ("dt", false),
    ("time_limit", false),
];
const CORRIDOR: Schema = &[("length", false), ("width", false)];
const ROBOT: Schema = &[
    ("start", false),
    ("heading", false),
    ("goal", false),
    ("goal_tolerance", false),
    ("radius", false),
    ("limits", false),
];
const LIMITS: Schema = &[
    ("max_force", false),
    ("max_steer_rate", false),
    ("max_steer", false),
    ("max_speed", false),
    ("max_reverse_speed", false),
    ("mass", false),
    ("l_rear", false),
    ("l_front", false),
];
const PEDESTRIAN: Schema = &[
    ("waypoints", false),
    ("speed", false),
    ("start_time", false),
    ("count", false),
    ("spacing", false),
    ("radius", false),
    ("noise", false),
    ("behavior", false),
    ("sees_robot", false),
];
const SOCIAL_FORCE: Schema = &[
    ("tau", false),
    ("strength", false),
    ("range", false),
    ("anisotropy", false),
    ("wall_strength", false),
    ("wall_range", false),
];
const ORCA: Schema = &[
    ("time_horizon", false),
    ("wall_time_horizon", false),
    ("neighbour_distance", false),
];
const REPLAY: Schema = &[
    ("source", false),
    ("window_start", false),
    ("window", false),
    ("max_count", false),
    ("offset", false),
    ("radius", false),
    ("noise", false),
    ("react", false),
    ("sees_robot", false),
    ("avoid_pedestrians", false),
];
const NOISE: Schema = &[
    ("initial_position", false),
    ("speed", false),
    ("heading", false),
    ("path_deviation", false),
    ("sensing", false),
    ("missed_detection", false),
];
const PREDICTOR: Schema = &[
    ("kind", false),
    ("stochastic", false),
    ("horizon", false),
    ("calibrated", false),
];
const PLANNER: Schema = &[
    ("constraint", false),
    ("horizon", false),
    ("mode", false),
    ("max_pedestrians", false),
    ("weights", false),
];
const WEIGHTS: Schema = &[
    ("q", false),
    ("terminal_scale", false),
    ("r", false),
    ("s", false),
];

/// Repeatable keys whose first value names the entry (their identity when merging).
pub const LABELLED: &[&str] = &["pedestrian", "replay", "noise", "expect", "assume"];

/// ETH/UCY scenes and their default raw files.
pub const ETHUCY_SCENES: &[(&str, &str)] = &[
    ("eth", "biwi_eth"),
    ("hotel", "biwi_hotel"),
    ("univ", "students003"),
    ("zara1", "crowds_zara01"),
    ("zara2", "crowds_zara02"),
];

fn kind_name(v: &Value) -> &'static str {
    match &v.kind {
        ValueKind::Number { unit: None, .. } => "a plain number",
        ValueKind::Number { .. } => "a quantity",
        ValueKind::Str(_) => "a string",
        ValueKind::Path(_) => "a name",
        ValueKind::Call { name: None, .. } => "a tuple",
        ValueKind::Call { .. } => "a call",
        ValueKind::List(_) => "a list",
    }
}

impl<'a> Checker<'a> {
    pub fn new(sources: &'a SourceMap, opts: &'a CompileOptions) -> Self {
        Checker {
            reports: Vec::new(),
            sources,
            opts,
            unknown_noise_refs: 0,
        }
    }

    fn err(&mut self, code: Code, span: Span, msg: impl Into<String>) -> &mut Report {
        self.reports
            .push(Report::new(code, span.file, span.range(), msg));
        let n = self.reports.len();
        &mut self.reports[n - 1]
    }
    fn err_hint(
        &mut self,
        code: Code,
        span: Span,
        msg: impl Into<String>,
        hint: impl Into<String>,
    ) {
        self.reports
            .push(Report::new(code, span.file, span.range(), msg).hint(hint));
    }

    fn fields<'e>(&mut self, entries: &'e [Entry], schema: Schema, what: &str) -> Fields<'e> {
        let mut map: Vec<(&'static str, Vec<&'e Entry>)> =
            schema.iter().map(|(k, _)| (*k, Vec::new())).collect();
        for e in entries {
            match schema.iter().position(|(k, _)| *k == e.key.name) {
                Some(i) => {
                    let (k, repeatable) = schema[i];
                    if !repeatable && let Some(first) = map[i].1.first() {
                        let first_span = first.key.span;
                        let r = Report::new(
                            Code::DuplicateKey,
                            e.key.span.file,
                            e.key.span.range(),
                            format!("duplicate `{k}` in {what}"),
                        )
                        .label(first_span.file, first_span.range(), "first set here")
                        .hint(format!("`{k}` may appear once; remove one of them"));
                        self.reports.push(r);
                        continue;
                    }
                    map[i].1.push(e);
                }
                None => {
                    let special = match (schema == PEDESTRIAN, e.key.name.as_str()) {
                        (true, "start" | "goal" | "path" | "from" | "to" | "route" | "waypoint") => Some(
                            "a pedestrian's path is `waypoints [(x, y), ...]`; its first point is the start".to_string(),
                        ),
                        _ => None,
                    };
                    let hint = special
                        .or_else(|| did_you_mean(&e.key.name, schema.iter().map(|(k, _)| *k)))
                        .unwrap_or_else(|| format!("{what} takes {}", keys_list(schema)));
                    self.reports.push(
                        Report::new(
                            Code::UnknownKey,
                            e.key.span.file,
                            e.key.span.range(),
                            format!("unknown key `{}` in {what}", e.key.name),
                        )
                        .hint(hint),
                    );
                }
            }
        }
        Fields { map }
    }

    fn missing(&mut self, owner: Span, key: &str, what: &str, example: &str) {
        self.err_hint(
            Code::Missing,
            owner,
            format!("missing `{key}` in {what}"),
            format!("add `{key} {example}`"),
        );
    }

    /// The single value of an entry (no block allowed).
    fn single<'e>(&mut self, e: &'e Entry) -> Option<&'e Value> {
        if let Some(b) = &e.block {
            self.err_hint(
                Code::ValueOrBlock,
                b.span,
                format!("`{}` takes a value, not a block", e.key.name),
                format!("write `{} VALUE`", e.key.name),
            );
            return None;
        }
        match e.values.len() {
            1 => Some(&e.values[0]),
            0 => {
                self.err_hint(
                    Code::ValueOrBlock,
                    e.key.span,
                    format!("`{}` needs a value", e.key.name),
                    format!("write `{} VALUE`", e.key.name),
                );
                None
            }
            _ => {
                let extra = e.values[1].span.to(e.values[e.values.len() - 1].span);
                let after_number = matches!(e.values[0].kind, ValueKind::Number { .. });
                if after_number && let Some(w) = e.values[1].as_ident() {
                    let hint = units::conversion_hint(w)
                        .map(str::to_string)
                        .or_else(|| did_you_mean(w, units::UNIT_HINTS.iter().copied()))
                        .unwrap_or_else(|| format!("units: {}", units::UNIT_HINTS.join(", ")));
                    self.err_hint(
                        Code::Unit,
                        e.values[1].span,
                        format!("unknown unit `{w}`"),
                        hint,
                    );
                    return None;
                }
                if let Some(f) = e.values[0].as_ident()
                    && e.values.len() == 2
                    && matches!(e.values[1].kind, ValueKind::Call { name: None, .. })
                {
                    // `truncated_normal (...)`: the space makes a name and a tuple
                    let gap = Span {
                        start: e.values[0].span.end,
                        end: e.values[1].span.start + 1,
                        ..e.span
                    };
                    self.err_hint(
                        Code::Syntax,
                        gap,
                        format!("space between `{f}` and `(`"),
                        format!("remove the space: `{f}(...)` is a call, `{f} (...)` a name and a separate tuple"),
                    );
                    return None;
                }
                let hint = format!("`{}` takes one value", e.key.name);
                self.err_hint(
                    Code::ValueOrBlock,
                    extra,
                    format!("unexpected value after `{}`", e.key.name),
                    hint,
                );
                None
            }
        }
    }

    /// The block of an entry (no values allowed).
    fn block<'e>(&mut self, e: &'e Entry) -> Option<&'e Block> {
        if let Some(v) = e.values.first() {
            self.err_hint(
                Code::ValueOrBlock,
                v.span,
                format!("`{}` takes a block, not a value", e.key.name),
                format!("write `{} {{ ... }}`", e.key.name),
            );
            return None;
        }
        match &e.block {
            Some(b) => Some(b),
            None => {
                self.err_hint(
                    Code::ValueOrBlock,
                    e.key.span,
                    format!("`{}` needs a block", e.key.name),
                    format!("write `{} {{ ... }}`", e.key.name),
                );
                None
            }
        }
    }

    fn get<T>(
        &mut self,
        f: &Fields,
        key: &str,
        default: T,
        read: impl FnOnce(&mut Self, &Value) -> Option<T>,
    ) -> Option<T> {
        match f.one(key) {
            None => Some(default),
            Some(e) => {
                let v = self.single(e)?;
                read(self, v)
            }
        }
    }

    /// Check one scenario's entries. `name_span` locates the scenario's name. Never
    /// returns None without having reported why.
    pub fn scenario(
        &mut self,
        name: &str,
        source: &str,
        sweep: Vec<SweepBinding>,
        name_span: Span,
        entries: &[Entry],
    ) -> Option<ScenarioPlan> {
        let before = self.reports.len();
        let plan = self.scenario_inner(name, source, sweep, name_span, entries);
        if plan.is_none() && self.reports.len() == before {
            self.err_hint(
                Code::Internal,
                name_span,
                format!("internal error: scenario `{name}` could not be compiled"),
                "this is a bug in crowdspec; please report it with the file",
            );
        }
        plan
    }

    fn scenario_inner(
        &mut self,
        name: &str,
        source: &str,
        sweep: Vec<SweepBinding>,
        name_span: Span,
        entries: &[Entry],
    ) -> Option<ScenarioPlan> {
        let before = self.reports.len();
        let what = format!("scenario `{name}`");
        let f = self.fields(entries, SCENARIO, &what);
        let description = match f.one("description") {
            Some(e) => self.single(e).and_then(|v| self.string(v, "`description`")),
            None => None,
        };
        let world = match f.one("world") {
            Some(e) => self.block(e).and_then(|b| self.world(e, b)),
            None => {
                self.missing(
                    name_span,
                    "world",
                    &what,
                    "{ corridor { length 10 m  width 3 m } }",
                );
                None
            }
        };
        let robot = match f.one("robot") {
            Some(e) => self.block(e).and_then(|b| self.robot(e, b)),
            None => {
                self.missing(
                    name_span,
                    "robot",
                    &what,
                    "{ start (0 m, 0 m)  goal (10 m, 0 m) }",
                );
                None
            }
        };
        let crowd = self.crowd(&f, name, name_span, world.as_ref());
        let predictor = match f.one("predictor") {
            Some(e) => self.block(e).and_then(|b| self.predictor(b)),
            None => Some(default_predictor()),
        };
        if let Some(p) = &predictor {
            self.unseen_scenes(p, &crowd.ethucy_scenes);
        }
        let planner = match f.one("planner") {
            Some(e) => self.block(e).and_then(|b| self.planner(b)),
            None => Some(default_planner()),
        };
        let stats = self.statistics(&f, name, name_span, &what);
        if let (Some(w), Some(r)) = (&world, &robot) {
            self.placement(&f, w, r, &crowd.pedestrians);
        }
        if self.reports.len() > before {
            return None;
        }
        Some(ScenarioPlan {
            language_version: LANGUAGE_VERSION,
            name: name.to_string(),
            source: source.to_string(),
            description,
            sweep,
            world: world?,
            robot: robot?,
            pedestrians: crowd.pedestrians,
            noise: crowd.noise,
            predictor: predictor?,
            planner: planner?,
            runs: RunPlan {
                mode: stats.mode?,
                master_seed: stats.master_seed?,
                paired: stats.paired?,
            },
            assumptions: stats.assumptions,
            expectations: stats.expectations,
            needs_data: crowd.needs_data,
        })
    }
}
