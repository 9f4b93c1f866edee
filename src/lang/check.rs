//! The schema: turns the (merged, swept) entries of one scenario into a
//! [`ScenarioPlan`], collecting every error. Units are checked by dimension and
//! converted to SI here.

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
                    let gap = Span::new(
                        e.span.file,
                        e.values[0].span.end,
                        e.values[1].span.start + 1,
                    );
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

    /// A number with a unit of dimension `dim`, in SI; finite.
    fn quantity(&mut self, v: &Value, dim: Dim, what: &str) -> Option<f64> {
        let ValueKind::Number { text, unit } = &v.kind else {
            let ex = dim.example_unit();
            self.err_hint(
                Code::WrongType,
                v.span,
                format!("{what} must be {}, found {}", dim.describe(), kind_name(v)),
                if ex.is_empty() {
                    "write a number".to_string()
                } else {
                    format!("write a number with a unit, like `1 {ex}`")
                },
            );
            return None;
        };
        let x: f64 = match text.parse::<f64>() {
            Ok(x) if x.is_finite() => x,
            _ => {
                self.err_hint(
                    Code::NumberOutOfRange,
                    v.span,
                    format!("number `{text}` is out of range"),
                    "numbers must be finite",
                );
                return None;
            }
        };
        let (factor, got) = match unit {
            None => (1.0, units::NONE),
            Some(u) => match units::resolve(u) {
                Ok(r) => r,
                Err(name) => {
                    self.err(Code::Unit, u.span, format!("unknown unit `{name}`"));
                    return None;
                }
            },
        };
        if got != dim {
            if unit.is_none() {
                self.err_hint(
                    Code::Unit,
                    v.span,
                    format!("{what} needs a unit: it is {}", dim.describe()),
                    format!("write `{text} {}`", dim.example_unit()),
                );
            } else {
                let u = unit.as_ref().map(format::unit_text).unwrap_or_default();
                let hint = if dim == units::NONE {
                    "write a plain number or a percentage (`5 percent`)".to_string()
                } else {
                    format!(
                        "use a unit of {}, like `{}`",
                        dim.describe(),
                        dim.example_unit()
                    )
                };
                self.err_hint(
                    Code::Unit,
                    v.span,
                    format!(
                        "wrong unit for {what}: `{u}` is {}, expected {}",
                        got.describe(),
                        dim.describe()
                    ),
                    hint,
                );
            }
            return None;
        }
        let si = x * factor;
        if si.abs() > MAX_MAGNITUDE {
            self.err_hint(
                Code::NumberOutOfRange,
                v.span,
                format!(
                    "{what} is out of range: {} is larger than {MAX_MAGNITUDE:e} in SI units",
                    format::value(v)
                ),
                "physical values in a scenario are far smaller; check the exponent",
            );
            return None;
        }
        Some(si)
    }

    fn check_range(&mut self, v: &Value, x: f64, range: Range, what: &str) -> bool {
        let ok = match range {
            Range::Any => true,
            Range::Positive => x > 0.0,
            Range::NonNeg => x >= 0.0,
        };
        if !ok {
            let need = if range == Range::Positive {
                "positive"
            } else {
                "at least 0"
            };
            self.err(
                Code::OutOfRange,
                v.span,
                format!("{what} must be {need}, found {}", format::value(v)),
            );
        }
        ok
    }

    /// `x` if it is at most `max` (an upper sanity bound), else an error.
    fn at_most(&mut self, v: &Value, x: f64, max: f64, what: &str, unit: &str) -> Option<f64> {
        if x > max {
            self.err(
                Code::OutOfRange,
                v.span,
                format!(
                    "{what} must be at most {max} {unit}, found {}",
                    format::value(v)
                ),
            );
            return None;
        }
        Some(x)
    }

    fn scalar(&mut self, v: &Value, dim: Dim, range: Range, what: &str) -> Option<f64> {
        let x = self.quantity(v, dim, what)?;
        self.check_range(v, x, range, what).then_some(x)
    }

    /// Bind call arguments to parameter names (positional in order, or named).
    fn bind<'v>(
        &mut self,
        call: &Value,
        fname: &str,
        args: &'v [Arg],
        params: &[&str],
        required: usize,
    ) -> Option<Vec<Option<&'v Value>>> {
        let mut out: Vec<Option<&Value>> = vec![None; params.len()];
        let mut ok = true;
        let mut next = 0usize;
        for a in args {
            let idx = match &a.name {
                Some(n) => match params.iter().position(|p| *p == n.name) {
                    Some(i) => i,
                    None => {
                        let hint = did_you_mean(&n.name, params.iter().copied())
                            .unwrap_or_else(|| format!("`{fname}` takes {}", params.join(", ")));
                        self.err_hint(
                            Code::Distribution,
                            n.span,
                            format!("unknown argument `{}` of `{fname}`", n.name),
                            hint,
                        );
                        ok = false;
                        continue;
                    }
                },
                None => {
                    let i = next;
                    next += 1;
                    if i >= params.len() {
                        self.err_hint(
                            Code::Distribution,
                            a.value.span,
                            format!("too many arguments to `{fname}`"),
                            format!("`{fname}` takes {}", params.join(", ")),
                        );
                        ok = false;
                        continue;
                    }
                    i
                }
            };
            if out[idx].is_some() {
                self.err(
                    Code::DuplicateKey,
                    a.value.span,
                    format!("argument `{}` of `{fname}` given twice", params[idx]),
                );
                ok = false;
                continue;
            }
            out[idx] = Some(&a.value);
        }
        for (i, p) in params.iter().enumerate().take(required) {
            if out[i].is_none() {
                self.err_hint(
                    Code::Distribution,
                    call.span,
                    format!("`{fname}` is missing its argument `{p}`"),
                    format!("write `{fname}({})`", params[..required].join(", ")),
                );
                ok = false;
            }
        }
        ok.then_some(out)
    }

    /// A fixed quantity or a distribution over quantities of `dim`.
    fn dist(&mut self, v: &Value, dim: Dim, range: Range, what: &str) -> Option<Dist> {
        let ValueKind::Call {
            name: Some(fname),
            args,
        } = &v.kind
        else {
            return self.scalar(v, dim, range, what).map(Dist::fixed);
        };
        let support = |this: &mut Self, v: &Value, x: f64| this.check_range(v, x, range, what);
        match fname.name.as_str() {
            "uniform" => {
                let b = self.bind(v, "uniform", args, &["low", "high"], 2)?;
                let (lv, hv) = (b[0]?, b[1]?);
                let low = self.quantity(lv, dim, what)?;
                let high = self.quantity(hv, dim, what)?;
                if low >= high {
                    self.err(
                        Code::Distribution,
                        v.span,
                        format!(
                            "uniform needs low < high, found {} and {}",
                            format::value(lv),
                            format::value(hv)
                        ),
                    );
                    return None;
                }
                support(self, lv, low).then_some(Dist::Uniform { low, high })
            }
            "normal" => {
                let b = self.bind(v, "normal", args, &["mean", "std"], 2)?;
                let mean = self.quantity(b[0]?, dim, what)?;
                let std = self.quantity(b[1]?, dim, what)?;
                if std <= 0.0 {
                    self.err(
                        Code::Distribution,
                        b[1]?.span,
                        "the standard deviation must be positive",
                    );
                    return None;
                }
                if range != Range::Any {
                    self.err_hint(
                        Code::Distribution,
                        v.span,
                        format!(
                            "{what} must be {}, but a normal distribution can take any value",
                            if range == Range::Positive {
                                "positive"
                            } else {
                                "at least 0"
                            }
                        ),
                        "use truncated_normal(mean, std, low, high)",
                    );
                    return None;
                }
                Some(Dist::Normal { mean, std })
            }
            "truncated_normal" => {
                let b = self.bind(
                    v,
                    "truncated_normal",
                    args,
                    &["mean", "std", "low", "high"],
                    4,
                )?;
                let mean = self.quantity(b[0]?, dim, what)?;
                let std = self.quantity(b[1]?, dim, what)?;
                let low = self.quantity(b[2]?, dim, what)?;
                let high = self.quantity(b[3]?, dim, what)?;
                if std <= 0.0 {
                    self.err(
                        Code::Distribution,
                        b[1]?.span,
                        "the standard deviation must be positive",
                    );
                    return None;
                }
                if low >= high {
                    self.err(
                        Code::Distribution,
                        v.span,
                        "truncated_normal needs low < high",
                    );
                    return None;
                }
                support(self, b[2]?, low).then_some(Dist::TruncatedNormal {
                    mean,
                    std,
                    low,
                    high,
                })
            }
            "choice" => {
                if args.is_empty() {
                    self.err_hint(
                        Code::Distribution,
                        v.span,
                        "choice needs at least one option",
                        "write `choice((weight, value), ...)`",
                    );
                    return None;
                }
                let mut options = Vec::new();
                for a in args {
                    let ValueKind::Call {
                        name: None,
                        args: pair,
                    } = &a.value.kind
                    else {
                        self.err_hint(
                            Code::WrongType,
                            a.value.span,
                            "a choice option is a `(weight, value)` pair",
                            "write `choice((0.7, 1.2 m/s), (0.3, 0.9 m/s))`",
                        );
                        return None;
                    };
                    let b =
                        self.bind(&a.value, "a choice option", pair, &["weight", "value"], 2)?;
                    let w = self.quantity(b[0]?, units::NONE, "a choice weight")?;
                    if w <= 0.0 {
                        self.err(
                            Code::Distribution,
                            b[0]?.span,
                            "choice weights must be positive",
                        );
                        return None;
                    }
                    let x = self.quantity(b[1]?, dim, what)?;
                    if !support(self, b[1]?, x) {
                        return None;
                    }
                    options.push(WeightedValue {
                        weight: w,
                        value: x,
                    });
                }
                let total: f64 = options.iter().map(|o| o.weight).sum();
                for o in &mut options {
                    o.weight /= total;
                }
                Some(Dist::Choice { options })
            }
            other => {
                let hint = did_you_mean(other, ["uniform", "normal", "truncated_normal", "choice"])
                    .unwrap_or_else(|| {
                        "distributions: uniform, normal, truncated_normal, choice".into()
                    });
                self.err_hint(
                    Code::Distribution,
                    fname.span,
                    format!("unknown distribution `{other}`"),
                    hint,
                );
                None
            }
        }
    }

    fn tuple<'v>(&mut self, v: &'v Value, what: &str) -> Option<&'v [Arg]> {
        match &v.kind {
            ValueKind::Call { name: None, args } => Some(args),
            _ => {
                self.err_hint(
                    Code::WrongType,
                    v.span,
                    format!("{what} must be a point, found {}", kind_name(v)),
                    "write `(x, y)`, e.g. `(1 m, 0 m)`",
                );
                None
            }
        }
    }

    fn point(&mut self, v: &Value, what: &str) -> Option<(Dist, Dist)> {
        let args = self.tuple(v, what)?;
        let b = self.bind(v, "a point", args, &["x", "y"], 2)?;
        let x = self.dist(b[0]?, units::LENGTH, Range::Any, what);
        let y = self.dist(b[1]?, units::LENGTH, Range::Any, what);
        Some((x?, y?))
    }

    fn fixed_point(&mut self, v: &Value, what: &str) -> Option<[f64; 2]> {
        let args = self.tuple(v, what)?;
        let b = self.bind(v, "a point", args, &["x", "y"], 2)?;
        let x = self.quantity(b[0]?, units::LENGTH, what);
        let y = self.quantity(b[1]?, units::LENGTH, what);
        Some([x?, y?])
    }

    fn list<'v>(&mut self, v: &'v Value, what: &str, example: &str) -> Option<&'v [Value]> {
        match &v.kind {
            ValueKind::List(items) => Some(items),
            _ => {
                self.err_hint(
                    Code::WrongType,
                    v.span,
                    format!("{what} must be a list, found {}", kind_name(v)),
                    format!("write `{example}`"),
                );
                None
            }
        }
    }

    fn integer(&mut self, v: &Value, min: u64, max: u64, what: &str) -> Option<u64> {
        let ValueKind::Number { text, unit: None } = &v.kind else {
            self.err_hint(
                Code::WrongType,
                v.span,
                format!("{what} must be a whole number, found {}", kind_name(v)),
                "write e.g. `12`",
            );
            return None;
        };
        let n = match text.parse::<u64>() {
            Ok(n) => n,
            Err(_) => {
                self.err_hint(
                    Code::WrongType,
                    v.span,
                    format!("{what} must be a whole number, found `{text}`"),
                    format!("write a whole number between {min} and {max}"),
                );
                return None;
            }
        };
        if n < min || n > max {
            self.err(
                Code::OutOfRange,
                v.span,
                format!("{what} must be between {min} and {max}, found {n}"),
            );
            return None;
        }
        Some(n)
    }

    /// A probability: a plain number or percentage in (0, 1) (or [0, 1) when `allow_zero`).
    fn probability(&mut self, v: &Value, what: &str, allow_zero: bool) -> Option<f64> {
        let p = self.quantity(v, units::NONE, what)?;
        let ok = if allow_zero {
            (0.0..1.0).contains(&p)
        } else {
            p > 0.0 && p < 1.0
        };
        if !ok {
            let range = if allow_zero { "[0, 1)" } else { "(0, 1)" };
            self.err_hint(
                Code::OutOfRange,
                v.span,
                format!("{what} must lie in {range}, found {}", format::value(v)),
                "write a fraction like `0.05` or a percentage like `5 percent`",
            );
            return None;
        }
        Some(p)
    }

    fn boolean(&mut self, v: &Value, what: &str) -> Option<bool> {
        match v.as_ident() {
            Some("true") => Some(true),
            Some("false") => Some(false),
            _ => {
                self.err_hint(
                    Code::WrongType,
                    v.span,
                    format!("{what} must be `true` or `false`"),
                    "write `true` or `false`",
                );
                None
            }
        }
    }

    fn string(&mut self, v: &Value, what: &str) -> Option<String> {
        match &v.kind {
            ValueKind::Str(s) => Some(s.clone()),
            _ => {
                self.err_hint(
                    Code::WrongType,
                    v.span,
                    format!("{what} must be a string, found {}", kind_name(v)),
                    "write it in double quotes",
                );
                None
            }
        }
    }

    fn name_list(&mut self, v: &Value, what: &str) -> Option<Vec<(String, Span)>> {
        let items = self.list(v, what, "[name, ...]")?;
        let mut out = Vec::new();
        for it in items {
            match it.as_ident() {
                Some(n) => out.push((n.to_string(), it.span)),
                None => {
                    self.err(
                        Code::WrongType,
                        it.span,
                        format!("{what} lists names, found {}", kind_name(it)),
                    );
                }
            }
        }
        Some(out)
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

    /// A noise model no pedestrian of the scenario uses. One inherited from a base is
    /// reported at the scenario (the base is shared: removing it could break the others).
    fn unused_noise(&mut self, scenario: &str, name_span: Span, noise: &str, at: Span) {
        let inherited = at.file != name_span.file || at.start < name_span.start;
        if !inherited {
            self.err_hint(
                Code::UnusedNoiseModel,
                at,
                format!("noise model `{noise}` is never used"),
                "list it in a pedestrian's `noise [...]`, or remove it",
            );
            return;
        }
        self.reports.push(
            Report::new(
                Code::UnusedNoiseModel,
                name_span.file,
                name_span.range(),
                format!("scenario `{scenario}` never uses the noise model `{noise}` it inherits"),
            )
            .label(at.file, at.range(), format!("`{noise}` is defined in the base here"))
            .hint(format!(
                "list it in a pedestrian's `noise [...]` in `{scenario}`; remove it from the base only if no other scenario extending it uses it"
            )),
        );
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
        // noise models first (pedestrians refer to them)
        let mut noise = Vec::new();
        for e in f.all("noise") {
            if let Some((label, b)) = self.labelled(e, "noise")
                && let Some(m) = self.noise(label, b)
            {
                noise.push(m);
            }
        }
        // every declared name resolves, even when its block has errors (no follow-on errors)
        let noise_names: Vec<String> = f
            .all("noise")
            .iter()
            .filter_map(|e| e.label().map(str::to_string))
            .collect();
        let declared_spans: Vec<Span> = f
            .all("noise")
            .iter()
            .filter(|e| e.label().is_some())
            .map(|e| e.values[0].span)
            .collect();
        let noise_spans = declared_spans;
        let mut used = vec![false; noise_names.len()];
        let mut pedestrians = Vec::new();
        let mut names: Vec<(String, Span)> = Vec::new();
        let mut needs_data = false;
        // ETH/UCY scenes replayed, with the span of their `source`
        let mut ethucy_scenes: Vec<(String, Span)> = Vec::new();
        for e in f.all("pedestrian").into_iter().chain(f.all("replay")) {
            let kind = e.key.name.as_str();
            let Some((label, b)) = self.labelled(e, kind) else {
                continue;
            };
            if let Some((_, first)) = names.iter().find(|(n, _)| n == label) {
                let first = *first;
                self.reports.push(
                    Report::new(
                        Code::DuplicateName,
                        e.values[0].span.file,
                        e.values[0].span.range(),
                        format!("duplicate pedestrian name `{label}`"),
                    )
                    .label(first.file, first.range(), "first used here")
                    .hint("pedestrian and replay names must be unique in a scenario"),
                );
                continue;
            }
            names.push((label.to_string(), e.values[0].span));
            let spec = if kind == "pedestrian" {
                self.pedestrian(label, b, &noise_names, &mut used)
            } else {
                let r = self.replay(
                    label,
                    b,
                    &noise_names,
                    &mut used,
                    world.as_ref().map(|w: &World| w.time_limit_s),
                );
                if let Some(PedestrianSpec::Replay(rp)) = &r
                    && !matches!(rp.source, DatasetSource::Generic { .. })
                {
                    needs_data = true;
                }
                if let Some(PedestrianSpec::Replay(rp)) = &r
                    && let DatasetSource::EthUcy { scene, .. } = &rp.source
                    && let Some(v) = b
                        .entries
                        .iter()
                        .find(|x| x.key.name == "source")
                        .and_then(|x| x.values.first())
                {
                    ethucy_scenes.push((scene.clone(), v.span));
                }
                r
            };
            if let Some(s) = spec {
                pedestrians.push(s);
            }
        }
        let refs_ok = self
            .reports
            .iter()
            .skip(before)
            .all(|r| !r.message.starts_with("unknown noise model"));
        for (i, u) in used.iter().enumerate() {
            if !u && refs_ok {
                self.unused_noise(name, name_span, &noise_names[i], noise_spans[i]);
            }
        }
        let predictor = match f.one("predictor") {
            Some(e) => self.block(e).and_then(|b| self.predictor(b)),
            None => Some(default_predictor()),
        };
        // Leave-one-scene-out: an ensemble trained for another split has the replayed scene in
        // its training data, so the checks would run on forecasts of what it has seen.
        if let Some(PredictorSpec {
            kind: PredictorKind::Ensemble { model },
            ..
        }) = &predictor
            && let Some(trained) = model_split(model)
        {
            for (scene, span) in &ethucy_scenes {
                if *scene != trained {
                    self.err_hint(
                        Code::Model,
                        *span,
                        format!(
                            "the ensemble `{model}` was trained for split `{trained}`, whose \
                             training data holds the `{scene}` scene"
                        ),
                        format!(
                            "use the model trained for `{scene}` (`models/{scene}`), or replay \
                             `{trained}`, the scene it never saw"
                        ),
                    );
                }
            }
        }
        let planner = match f.one("planner") {
            Some(e) => self.block(e).and_then(|b| self.planner(b)),
            None => Some(default_planner()),
        };
        let runs_entry = f.one("runs");
        let mode = match runs_entry {
            Some(e) => self.single(e).and_then(|v| self.runs(v)),
            None => {
                self.missing(name_span, "runs", &what, "100");
                None
            }
        };
        let master_seed = self.get(&f, "seed", 0, |c, v| c.integer(v, 0, u64::MAX, "`seed`"));
        let confidence = self.get(&f, "confidence", 0.95, |c, v| {
            c.probability(v, "`confidence`", false)
        });
        let mut assumptions = Vec::new();
        for e in f.all("assume") {
            if let Some(a) = self.assumption(e) {
                assumptions.push(a);
            }
        }
        let mut expectations = Vec::new();
        let mut exp_entries = Vec::new();
        let conf = confidence.unwrap_or(0.95);
        for e in f.all("expect") {
            if let Some(x) = self.expectation(e, conf) {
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
        }
        if f.all("expect").is_empty() {
            self.err_hint(
                Code::Statistics,
                name_span,
                format!("{what} has no expectations"),
                "add e.g. `expect collision below 5 percent`",
            );
        }
        // minimum runs
        if let (Some(mode), Some(re)) = (&mode, runs_entry) {
            let n = match mode {
                RunMode::Fixed { count } => *count as u64,
                RunMode::Sequential { max } => *max as u64,
            };
            let sequential = matches!(mode, RunMode::Sequential { .. });
            for (x, e) in expectations.iter().zip(&exp_entries) {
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
                    let span = re.values.first().map(|v| v.span).unwrap_or(re.key.span);
                    self.reports.push(
                        Report::new(Code::Statistics, span.file, span.range(), format!("{n} runs can never pass expectation `{}`: at least {need} are needed", x.id))
                            .label(e.span.file, e.span.range(), format!("needs {need} runs at {} confidence", pct(x.confidence)))
                            .hint(format!("even with {}, {n} runs cannot {}; use `runs {}` or more (Holm correction over several claims may need more)", if matches!(x.kind, ExpectationKind::CollisionProbability { .. }) { "no collision at all" } else { "every run succeeding" }, if sequential { "bring the SPRT's likelihood ratio to its PASS boundary" } else { "push the one-sided Clopper-Pearson bound past the threshold" }, if sequential { format!("sequential(max: {need})") } else { need.to_string() })),
                    );
                }
            }
        }
        // geometry: a fixed start and goal must lie in the world and outside every obstacle
        if let (Some(w), Some(r)) = (&world, &robot) {
            let entry = |key: &str| {
                f.one("robot")
                    .and_then(|e| e.block.as_ref())
                    .and_then(|b| b.entries.iter().find(|x| x.key.name == key))
                    .map(|e| e.values.first().map(|v| v.span).unwrap_or(e.key.span))
            };
            if let WorldShape::Corridor { width_m, .. } = &w.shape
                && 2.0 * r.radius_m >= *width_m
                && let Some(span) = entry("radius").or_else(|| f.one("robot").map(|e| e.key.span))
            {
                self.err_hint(
                    Code::Placement,
                    span,
                    format!(
                        "the robot ({} m across) does not fit in the corridor ({} m wide)",
                        2.0 * r.radius_m,
                        width_m
                    ),
                    "use a smaller `radius` or a wider corridor",
                );
            }
            self.pedestrian_places(&f, w, &pedestrians);
            let goal = fixed_point(&r.goal_x_m, &r.goal_y_m);
            let start = fixed_point(&r.start_x_m, &r.start_y_m);
            for (what, p) in [("goal", goal), ("start", start)] {
                if let (Some(p), Some(span)) = (p, entry(what))
                    && let Some(msg) = place_problem(w, p, what)
                {
                    self.err_hint(
                        Code::Placement,
                        span,
                        msg,
                        format!("move the {what} into free space"),
                    );
                }
            }
            if let (Some(g), Some(s0), Some(span)) = (goal, start, entry("goal"))
                && ((g[0] - s0[0]).powi(2) + (g[1] - s0[1]).powi(2)).sqrt() <= r.goal_tolerance_m
            {
                self.err_hint(
                    Code::Placement,
                    span,
                    "the goal is within `goal_tolerance` of the start",
                    "every episode would succeed at once; move the goal",
                );
            }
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
            pedestrians,
            noise,
            predictor: predictor?,
            planner: planner?,
            runs: RunPlan {
                mode: mode?,
                master_seed: master_seed?,
            },
            assumptions,
            expectations,
            needs_data,
        })
    }

    /// Scripted pedestrians: a fixed waypoint must not lie in a wall or obstacle (in a corridor,
    /// beyond its ends is allowed: people walk in and out there), and a fixed start time must
    /// fall before the time limit.
    fn pedestrian_places(&mut self, f: &Fields<'_>, w: &World, pedestrians: &[PedestrianSpec]) {
        for e in f.all("pedestrian") {
            let (Some(label), Some(b)) = (e.label(), e.block.as_ref()) else {
                continue;
            };
            let Some(PedestrianSpec::Scripted(sp)) = pedestrians
                .iter()
                .find(|p| matches!(p, PedestrianSpec::Scripted(s) if s.name == label))
            else {
                continue;
            };
            if let Dist::Fixed { value: t0 } = sp.start_time_s
                && t0 >= w.time_limit_s
                && let Some(v) = b
                    .entries
                    .iter()
                    .find(|x| x.key.name == "start_time")
                    .and_then(|x| x.values.first())
            {
                self.err_hint(
                    Code::Placement,
                    v.span,
                    format!(
                        "pedestrian `{label}` starts at {t0} s, not before the time limit ({} s): it never appears",
                        w.time_limit_s
                    ),
                    "start it earlier, or raise `time_limit` in `world`",
                );
            }
            let Some(ValueKind::List(items)) = b
                .entries
                .iter()
                .find(|x| x.key.name == "waypoints")
                .and_then(|x| x.values.first())
                .map(|v| &v.kind)
            else {
                continue;
            };
            for (wp, item) in sp.waypoints.iter().zip(items) {
                let Some(p0) = fixed_point(&wp.x_m, &wp.y_m) else {
                    continue;
                };
                let problem = (0..sp.count).find_map(|k| {
                    let p = [
                        p0[0] + f64::from(k) * sp.spacing_m[0],
                        p0[1] + f64::from(k) * sp.spacing_m[1],
                    ];
                    waypoint_problem(w, p).map(|m| (k, m))
                });
                if let Some((k, msg)) = problem {
                    let who = if sp.count > 1 {
                        format!("member {} of pedestrian group `{label}`", k + 1)
                    } else {
                        format!("pedestrian `{label}`")
                    };
                    self.err_hint(
                        Code::Placement,
                        item.span,
                        format!("a waypoint of {who} {msg}"),
                        "move it into free space; pedestrians do not walk through walls",
                    );
                }
            }
        }
    }

    fn labelled<'e>(&mut self, e: &'e Entry, kind: &str) -> Option<(&'e str, &'e Block)> {
        let Some(label) = e.label().filter(|_| e.values.len() == 1) else {
            self.err_hint(
                Code::Missing,
                e.key.span,
                format!("`{kind}` needs a name"),
                format!("write `{kind} NAME {{ ... }}`"),
            );
            return None;
        };
        let Some(b) = &e.block else {
            self.err_hint(
                Code::ValueOrBlock,
                e.span,
                format!("`{kind} {label}` needs a block"),
                format!("write `{kind} {label} {{ ... }}`"),
            );
            return None;
        };
        Some((label, b))
    }

    fn world(&mut self, e: &Entry, b: &Block) -> Option<World> {
        let f = self.fields(&b.entries, WORLD, "`world`");
        let shapes: Vec<&Entry> = ["corridor", "room", "open"]
            .iter()
            .filter_map(|k| f.one(k))
            .collect();
        let mut shape = None;
        match shapes.len() {
            0 => self.err_hint(
                Code::Missing,
                e.key.span,
                "`world` needs a shape",
                "add `corridor { length 10 m  width 3 m }`, `room [(0 m, 0 m), ...]` or `open`",
            ),
            1 => {
                let s = shapes[0];
                shape = match s.key.name.as_str() {
                    "corridor" => self.block(s).and_then(|cb| {
                        let cf = self.fields(&cb.entries, CORRIDOR, "`corridor`");
                        let l = match cf.one("length") {
                            Some(x) => self.single(x).and_then(|v| {
                                self.scalar(v, units::LENGTH, Range::Positive, "`length`")
                            }),
                            None => {
                                self.missing(s.key.span, "length", "`corridor`", "12 m");
                                None
                            }
                        };
                        let w = match cf.one("width") {
                            Some(x) => self.single(x).and_then(|v| {
                                self.scalar(v, units::LENGTH, Range::Positive, "`width`")
                            }),
                            None => {
                                self.missing(s.key.span, "width", "`corridor`", "3 m");
                                None
                            }
                        };
                        Some(WorldShape::Corridor {
                            length_m: l?,
                            width_m: w?,
                        })
                    }),
                    "room" => self
                        .single(s)
                        .and_then(|v| self.polygon(v, "`room`"))
                        .map(|vertices| WorldShape::Room { vertices }),
                    _ => {
                        if let Some(v) = s.values.first() {
                            self.err(Code::ValueOrBlock, v.span, "`open` takes no value");
                            None
                        } else if let Some(b) = &s.block {
                            self.err(Code::ValueOrBlock, b.span, "`open` takes no block");
                            None
                        } else {
                            Some(WorldShape::Open)
                        }
                    }
                };
            }
            _ => {
                let r = Report::new(
                    Code::ValueOrBlock,
                    shapes[1].key.span.file,
                    shapes[1].key.span.range(),
                    "`world` has more than one shape",
                )
                .label(
                    shapes[0].key.span.file,
                    shapes[0].key.span.range(),
                    "first shape",
                )
                .hint("keep one of `corridor`, `room`, `open`");
                self.reports.push(r);
            }
        }
        let mut obstacles = Vec::new();
        for o in f.all("obstacle") {
            if let Some(v) = self.single(o) {
                match &v.kind {
                    ValueKind::Call {
                        name: Some(n),
                        args,
                    } if n.name == "segment" => {
                        if let Some(bd) = self.bind(v, "segment", args, &["a", "b"], 2) {
                            let a = self.fixed_point(bd[0]?, "a segment end");
                            let b2 = self.fixed_point(bd[1]?, "a segment end");
                            if let (Some(a), Some(b2)) = (a, b2) {
                                obstacles.push(Obstacle::Segment { a, b: b2 });
                            }
                        }
                    }
                    ValueKind::Call {
                        name: Some(n),
                        args,
                    } if n.name == "polygon" => {
                        if let Some(bd) = self.bind(v, "polygon", args, &["vertices"], 1)
                            && let Some(vertices) = self.polygon(bd[0]?, "a polygon")
                        {
                            obstacles.push(Obstacle::Polygon { vertices });
                        }
                    }
                    _ => self.err_hint(
                        Code::UnknownName,
                        v.span,
                        "unknown obstacle",
                        "write `segment((x, y), (x, y))` or `polygon([(x, y), ...])`",
                    ),
                }
            }
        }
        let dt = self.get(&f, "dt", 0.4, |c, v| {
            c.scalar(v, units::TIME, Range::Positive, "`dt`")
                .and_then(|x| c.at_most(v, x, MAX_DT_S, "`dt`", "s"))
        });
        let tl = self.get(&f, "time_limit", 30.0, |c, v| {
            c.scalar(v, units::TIME, Range::Positive, "`time_limit`")
                .and_then(|x| c.at_most(v, x, MAX_TIME_LIMIT_S, "`time_limit`", "s"))
        });
        if let (Some(d), Some(t)) = (dt, tl)
            && t < d
            && let Some(te) = f.one("time_limit")
        {
            self.err(
                Code::OutOfRange,
                te.span,
                "`time_limit` is shorter than one time step `dt`",
            );
        }
        Some(World {
            shape: shape?,
            obstacles,
            dt_s: dt?,
            time_limit_s: tl?,
        })
    }

    fn polygon(&mut self, v: &Value, what: &str) -> Option<Vec<[f64; 2]>> {
        let items = self.list(v, what, "[(0 m, 0 m), (4 m, 0 m), (4 m, 3 m)]")?;
        let mut pts = Vec::new();
        for it in items {
            pts.push(self.fixed_point(it, "a vertex"));
        }
        let pts: Option<Vec<[f64; 2]>> = pts.into_iter().collect();
        let pts = pts?;
        if pts.len() < 3 {
            self.err(
                Code::Shape,
                v.span,
                format!("{what} needs at least 3 vertices, found {}", pts.len()),
            );
            return None;
        }
        if let Some((i, j)) = self_intersection(&pts) {
            self.err_hint(
                Code::Shape,
                v.span,
                format!("{what} crosses itself (edges {} and {})", i + 1, j + 1),
                "list the vertices in order around the boundary",
            );
            return None;
        }
        let area = signed_area(&pts);
        if area.abs() < 1e-9 {
            self.err_hint(
                Code::Shape,
                v.span,
                format!("{what} has zero area"),
                "its vertices lie on one line",
            );
            return None;
        }
        if what == "`room`" && area < 0.0 {
            self.err_hint(
                Code::Shape,
                v.span,
                "the vertices of `room` run clockwise",
                "list them counter-clockwise (reverse the list)",
            );
            return None;
        }
        Some(pts)
    }

    fn robot(&mut self, e: &Entry, b: &Block) -> Option<Robot> {
        let f = self.fields(&b.entries, ROBOT, "`robot`");
        let start = match f.one("start") {
            Some(x) => self.single(x).and_then(|v| self.point(v, "`start`")),
            None => {
                self.missing(e.key.span, "start", "`robot`", "(0 m, 0 m)");
                None
            }
        };
        let goal = match f.one("goal") {
            Some(x) => self.single(x).and_then(|v| self.point(v, "`goal`")),
            None => {
                self.missing(e.key.span, "goal", "`robot`", "(10 m, 0 m)");
                None
            }
        };
        let heading = self.get(&f, "heading", Dist::fixed(0.0), |c, v| {
            c.dist(v, units::ANGLE, Range::Any, "`heading`")
        });
        let tol = self.get(&f, "goal_tolerance", 0.6, |c, v| {
            c.scalar(v, units::LENGTH, Range::Positive, "`goal_tolerance`")
        });
        let radius = self.get(&f, "radius", 0.3, |c, v| {
            c.scalar(v, units::LENGTH, Range::Positive, "`radius`")
        });
        let limits = match f.one("limits") {
            Some(x) => self.block(x).and_then(|lb| self.limits(lb)),
            None => Some(RobotLimits::default()),
        };
        let (sx, sy) = start?;
        let (gx, gy) = goal?;
        Some(Robot {
            start_x_m: sx,
            start_y_m: sy,
            start_heading_rad: heading?,
            goal_x_m: gx,
            goal_y_m: gy,
            goal_tolerance_m: tol?,
            radius_m: radius?,
            limits: limits?,
        })
    }

    fn limits(&mut self, b: &Block) -> Option<RobotLimits> {
        let f = self.fields(&b.entries, LIMITS, "`limits`");
        let d = RobotLimits::default();
        let mut ok = true;
        let mut rd = |c: &mut Self, key: &str, dim: Dim, range: Range, def: f64| -> f64 {
            match c.get(&f, key, def, |c, v| {
                c.scalar(v, dim, range, &format!("`{key}`"))
            }) {
                Some(x) => x,
                None => {
                    ok = false;
                    def
                }
            }
        };
        let l = RobotLimits {
            max_force_n: rd(
                self,
                "max_force",
                units::FORCE,
                Range::Positive,
                d.max_force_n,
            ),
            max_steer_rate_rad_s: rd(
                self,
                "max_steer_rate",
                units::ANGULAR_RATE,
                Range::Positive,
                d.max_steer_rate_rad_s,
            ),
            max_steer_rad: rd(
                self,
                "max_steer",
                units::ANGLE,
                Range::Positive,
                d.max_steer_rad,
            ),
            max_speed_m_s: rd(
                self,
                "max_speed",
                units::SPEED,
                Range::Positive,
                d.max_speed_m_s,
            ),
            max_reverse_speed_m_s: rd(
                self,
                "max_reverse_speed",
                units::SPEED,
                Range::NonNeg,
                d.max_reverse_speed_m_s,
            ),
            mass_kg: rd(self, "mass", units::MASS, Range::Positive, d.mass_kg),
            l_rear_m: rd(self, "l_rear", units::LENGTH, Range::Positive, d.l_rear_m),
            l_front_m: rd(self, "l_front", units::LENGTH, Range::Positive, d.l_front_m),
        };
        ok.then_some(l)
    }

    fn noise_refs(
        &mut self,
        f: &Fields,
        names: &[String],
        used: &mut [bool],
    ) -> Option<Vec<String>> {
        let Some(e) = f.one("noise") else {
            return Some(Vec::new());
        };
        let v = self.single(e)?;
        let list = self.name_list(v, "`noise`")?;
        let mut out = Vec::new();
        let mut ok = true;
        for (n, span) in list {
            match names.iter().position(|m| *m == n) {
                Some(i) => {
                    used[i] = true;
                    out.push(n);
                }
                None => {
                    let hint =
                        did_you_mean(&n, names.iter().map(|s| s.as_str())).unwrap_or_else(|| {
                            if names.is_empty() {
                                "this scenario defines no noise models; add `noise NAME { ... }`"
                                    .into()
                            } else {
                                format!("noise models here: {}", names.join(", "))
                            }
                        });
                    self.err_hint(
                        Code::UnknownName,
                        span,
                        format!("unknown noise model `{n}`"),
                        hint,
                    );
                    ok = false;
                }
            }
        }
        ok.then_some(out)
    }

    fn pedestrian(
        &mut self,
        name: &str,
        b: &Block,
        noise: &[String],
        used: &mut [bool],
    ) -> Option<PedestrianSpec> {
        let what = format!("`pedestrian {name}`");
        let f = self.fields(&b.entries, PEDESTRIAN, &what);
        let waypoints = match f.one("waypoints") {
            Some(e) => self.single(e).and_then(|v| self.waypoints(v)),
            None => {
                self.missing(b.span, "waypoints", &what, "[(10 m, 0 m), (0 m, 0 m)]");
                None
            }
        };
        let speed = self.get(&f, "speed", Dist::fixed(1.3), |c, v| {
            c.dist(v, units::SPEED, Range::Positive, "`speed`")
        });
        let start_time = self.get(&f, "start_time", Dist::fixed(0.0), |c, v| {
            c.dist(v, units::TIME, Range::NonNeg, "`start_time`")
        });
        let count = self.get(&f, "count", 1, |c, v| c.integer(v, 1, 1000, "`count`"));
        let spacing = self.get(&f, "spacing", [0.0, 0.0], |c, v| {
            c.fixed_point(v, "`spacing`")
        });
        let radius = self.get(&f, "radius", Dist::fixed(0.15), |c, v| {
            c.dist(v, units::LENGTH, Range::Positive, "`radius`")
        });
        let nrefs = self.noise_refs(&f, noise, used);
        let behavior = self.behavior(&f, "behavior", true);
        if let (Some(c), Some(s)) = (count, spacing)
            && c > 1
            && s == [0.0, 0.0]
        {
            let span = f.one("count").map(|e| e.span).unwrap_or(b.span);
            self.err_hint(
                Code::Placement,
                span,
                format!("{c} pedestrians would stand on top of each other"),
                "add `spacing (1 m, 0 m)` (the offset between group members)",
            );
            return None;
        }
        Some(PedestrianSpec::Scripted(ScriptedPedestrians {
            name: name.to_string(),
            count: count? as u32,
            spacing_m: spacing?,
            radius_m: radius?,
            start_time_s: start_time?,
            speed_m_s: speed?,
            waypoints: waypoints?,
            noise: nrefs?,
            behavior: behavior?,
        }))
    }

    /// `behavior scripted|social_force {..}|orca {..}` (key `behavior`, scripted groups) or
    /// `react social_force {..}|orca {..}` (key `react`, replays), with `sees_robot` and, for
    /// replays, `avoid_pedestrians` beside it.
    fn behavior(&mut self, f: &Fields<'_>, key: &str, scripted_group: bool) -> Option<Behavior> {
        let sees = self.get(f, "sees_robot", true, |c, v| c.boolean(v, "`sees_robot`"));
        let avoids = if scripted_group {
            Some(true)
        } else {
            self.get(f, "avoid_pedestrians", false, |c, v| {
                c.boolean(v, "`avoid_pedestrians`")
            })
        };
        let Some(e) = f.one(key) else {
            for k in ["sees_robot", "avoid_pedestrians"] {
                if let Some(x) = f.one(k) {
                    let hint = if scripted_group {
                        "add `behavior social_force` or `behavior orca` (a scripted pedestrian reacts to nothing)"
                    } else {
                        "add `react social_force` or `react orca` (a plain replay reacts to nothing)"
                    };
                    self.err_hint(
                        Code::NeedsReactive,
                        x.key.span,
                        format!("`{k}` needs a reactive pedestrian"),
                        hint,
                    );
                    return None;
                }
            }
            return Some(Behavior::Scripted);
        };
        let model = self.crowd_model(e, key, scripted_group)?;
        match model {
            None => {
                for k in ["sees_robot", "avoid_pedestrians"] {
                    if let Some(x) = f.one(k) {
                        self.err_hint(
                            Code::NeedsReactive,
                            x.key.span,
                            format!("`{k}` needs a reactive pedestrian"),
                            "a scripted pedestrian reacts to nothing: use `behavior social_force` or `behavior orca`",
                        );
                        return None;
                    }
                }
                Some(Behavior::Scripted)
            }
            Some(model) => Some(Behavior::Reactive(Reaction {
                model,
                sees_robot: sees?,
                avoids_pedestrians: avoids?,
            })),
        }
    }

    /// The model named by a `behavior` / `react` entry (`None` for `scripted`).
    fn crowd_model(
        &mut self,
        e: &Entry,
        key: &str,
        allow_scripted: bool,
    ) -> Option<Option<CrowdModel>> {
        let names: &[&str] = if allow_scripted {
            &["scripted", "social_force", "orca"]
        } else {
            &["social_force", "orca"]
        };
        let Some(v) = e.values.first() else {
            self.err_hint(
                Code::ValueOrBlock,
                e.key.span,
                format!("`{key}` needs a model"),
                format!("models: {}", names.join(", ")),
            );
            return None;
        };
        if e.values.len() > 1 {
            self.err_hint(
                Code::ValueOrBlock,
                e.values[1].span,
                format!("`{key}` takes one model name"),
                "parameters go in a block: `social_force { tau 0.5 s }`",
            );
            return None;
        }
        let name = v.as_ident().unwrap_or("");
        if !names.contains(&name) {
            let hint = did_you_mean(name, names.iter().copied())
                .unwrap_or_else(|| format!("models: {}", names.join(", ")));
            self.err_hint(
                Code::UnknownName,
                v.span,
                format!("unknown pedestrian behaviour `{}`", format::value(v)),
                hint,
            );
            return None;
        }
        let b: &[Entry] = e.block.as_ref().map_or(&[], |b| &b.entries);
        match name {
            "scripted" => {
                if let Some(b) = &e.block {
                    self.err(Code::ValueOrBlock, b.span, "`scripted` takes no parameters");
                    return None;
                }
                Some(None)
            }
            "social_force" => self.social_force(b).map(Some),
            _ => self.orca(b).map(Some),
        }
    }

    fn social_force(&mut self, entries: &[Entry]) -> Option<CrowdModel> {
        use crate::sim::crowd::SocialForceParams;
        let d = SocialForceParams::default();
        let f = self.fields(entries, SOCIAL_FORCE, "`social_force`");
        let q = |c: &mut Self, key: &str, default: f64, dim: Dim, unit_interval: bool| {
            c.get(&f, key, Dist::fixed(default), |c, v| {
                let what = format!("`{key}`");
                let dist = c.dist(
                    v,
                    dim,
                    if unit_interval {
                        Range::NonNeg
                    } else {
                        Range::Positive
                    },
                    &what,
                )?;
                if unit_interval && dist_support(&dist).1 > 1.0 {
                    c.err_hint(
                        Code::OutOfRange,
                        v.span,
                        format!("{what} must lie in [0, 1]"),
                        "0: no reaction to what is behind, 1: isotropic",
                    );
                    return None;
                }
                Some(dist)
            })
        };
        let tau = q(self, "tau", d.tau_s, units::TIME, false);
        let a = q(self, "strength", d.a_m_s2, units::ACCEL, false);
        let range = q(self, "range", d.b_m, units::LENGTH, false);
        let lambda = q(self, "anisotropy", d.lambda, units::NONE, true);
        let wa = q(self, "wall_strength", d.wall_a_m_s2, units::ACCEL, false);
        let wb = q(self, "wall_range", d.wall_b_m, units::LENGTH, false);
        Some(CrowdModel::SocialForce {
            tau_s: tau?,
            a_m_s2: a?,
            b_m: range?,
            lambda: lambda?,
            wall_a_m_s2: wa?,
            wall_b_m: wb?,
        })
    }

    fn orca(&mut self, entries: &[Entry]) -> Option<CrowdModel> {
        use crate::sim::crowd::OrcaParams;
        let d = OrcaParams::default();
        let f = self.fields(entries, ORCA, "`orca`");
        let q = |c: &mut Self, key: &str, default: f64, dim: Dim| {
            c.get(&f, key, Dist::fixed(default), |c, v| {
                c.dist(v, dim, Range::Positive, &format!("`{key}`"))
            })
        };
        let th = q(self, "time_horizon", d.time_horizon_s, units::TIME);
        let wth = q(
            self,
            "wall_time_horizon",
            d.wall_time_horizon_s,
            units::TIME,
        );
        let nd = q(
            self,
            "neighbour_distance",
            d.neighbour_distance_m,
            units::LENGTH,
        );
        Some(CrowdModel::Orca {
            time_horizon_s: th?,
            wall_time_horizon_s: wth?,
            neighbour_distance_m: nd?,
        })
    }

    fn waypoints(&mut self, v: &Value) -> Option<Vec<Waypoint>> {
        let items = self.list(v, "`waypoints`", "[(10 m, 0 m), (0 m, 0 m)]")?;
        let mut out = Vec::new();
        let mut ok = true;
        for it in items {
            let Some(args) = self.tuple(it, "a waypoint") else {
                ok = false;
                continue;
            };
            let Some(bd) = self.bind(it, "a waypoint", args, &["x", "y", "wait"], 2) else {
                ok = false;
                continue;
            };
            let x = bd[0].and_then(|a| self.dist(a, units::LENGTH, Range::Any, "a waypoint x"));
            let y = bd[1].and_then(|a| self.dist(a, units::LENGTH, Range::Any, "a waypoint y"));
            let wait = match bd[2] {
                Some(w) => self.dist(w, units::TIME, Range::NonNeg, "`wait`"),
                None => Some(Dist::fixed(0.0)),
            };
            match (x, y, wait) {
                (Some(x_m), Some(y_m), Some(wait_s)) => out.push(Waypoint { x_m, y_m, wait_s }),
                _ => ok = false,
            }
        }
        if ok && out.len() < 2 {
            self.err_hint(
                Code::Shape,
                v.span,
                "`waypoints` needs at least 2 points",
                "the first point is the start, the last the end",
            );
            return None;
        }
        ok.then_some(out)
    }

    fn replay(
        &mut self,
        name: &str,
        b: &Block,
        noise: &[String],
        used: &mut [bool],
        time_limit: Option<f64>,
    ) -> Option<PedestrianSpec> {
        let what = format!("`replay {name}`");
        let f = self.fields(&b.entries, REPLAY, &what);
        let source = match f.one("source") {
            Some(e) => self.single(e).and_then(|v| self.source(v)),
            None => {
                self.missing(b.span, "source", &what, "ethucy(scene: zara1)");
                None
            }
        };
        let window_start = self.get(&f, "window_start", Dist::fixed(0.0), |c, v| {
            c.dist(v, units::TIME, Range::NonNeg, "`window_start`")
        });
        let window = self.get(&f, "window", time_limit.unwrap_or(30.0), |c, v| {
            c.scalar(v, units::TIME, Range::Positive, "`window`")
        });
        let max_count = match f.one("max_count") {
            None => Some(None),
            Some(e) => self
                .single(e)
                .and_then(|v| self.integer(v, 1, 10_000, "`max_count`"))
                .map(|n| Some(n as u32)),
        };
        let offset = self.get(&f, "offset", [0.0, 0.0], |c, v| {
            c.fixed_point(v, "`offset`")
        });
        let radius = self.get(&f, "radius", Dist::fixed(0.15), |c, v| {
            c.dist(v, units::LENGTH, Range::Positive, "`radius`")
        });
        let nrefs = self.noise_refs(&f, noise, used);
        let behavior = self.behavior(&f, "react", false);
        if let (Some(src), Some(src_entry), Some(ws), Some(b)) =
            (&source, f.one("source"), &window_start, &behavior)
        {
            self.replay_window(src, src_entry, ws, f.one("window_start"), b, f.one("react"))?;
        }
        Some(PedestrianSpec::Replay(ReplayPedestrians {
            name: name.to_string(),
            source: source?,
            window_start_s: window_start?,
            window_duration_s: window?,
            max_count: max_count?,
            offset_m: offset?,
            radius_m: radius?,
            noise: nrefs?,
            behavior: behavior?,
        }))
    }

    /// A replay's window and `react` against its recording: a `window_start` whose whole
    /// support lies past the recording's end, and a reactive replay of a recording without
    /// two frames of any pedestrian, are errors (`window_start` counts from its first frame).
    fn replay_window(
        &mut self,
        src: &DatasetSource,
        src_entry: &Entry,
        window_start: &Dist,
        ws_entry: Option<&Entry>,
        behavior: &Behavior,
        react: Option<&Entry>,
    ) -> Option<()> {
        let loaded = crate::data::load_source(src, self.opts.data_dir.as_deref());
        let scene = match loaded {
            Ok(s) => s,
            Err(e) => {
                self.err(
                    Code::Data,
                    src_entry.span,
                    format!("cannot read the recording: {e}"),
                );
                return None;
            }
        };
        let (first, last) = scene.time_range_s();
        let span_s = last - first;
        if let Some(e) = ws_entry {
            let (lo, _) = dist_support(window_start);
            if lo > span_s {
                let v = e.values.first().map_or(e.span, |v| v.span);
                self.err_hint(
                    Code::Data,
                    v,
                    format!("`window_start` lies past the end of the recording ({span_s:.1} s from its first frame to its last)"),
                    format!("`window_start` counts from the recording's first frame: use values in [0 s, {span_s:.1} s]"),
                );
                return None;
            }
        }
        let longest = scene
            .tracks
            .iter()
            .map(|t| t.positions.len())
            .max()
            .unwrap_or(0);
        if let (Behavior::Reactive(_), Some(r)) = (behavior, react)
            && longest < 2
        {
            self.err_hint(
                Code::Data,
                r.key.span,
                "`react` needs a recording with at least two frames of one pedestrian (a velocity to follow)",
                "use a plain replay (remove `react`) or a longer recording",
            );
            return None;
        }
        Some(())
    }

    fn source(&mut self, v: &Value) -> Option<DatasetSource> {
        let ValueKind::Call {
            name: Some(n),
            args,
        } = &v.kind
        else {
            self.err_hint(Code::UnknownName, v.span, "unknown data source", "write `ethucy(scene: zara1)`, `hermes(\"boa-300-050-070\")` or `file(\"peds.txt\", dt: 0.4 s)`");
            return None;
        };
        match n.name.as_str() {
            "ethucy" => {
                let b = self.bind(v, "ethucy", args, &["scene", "file"], 1)?;
                let sv = b[0]?;
                let Some(scene) = sv.as_ident().or(match &sv.kind {
                    ValueKind::Str(s) => Some(s.as_str()),
                    _ => None,
                }) else {
                    self.err(
                        Code::WrongType,
                        sv.span,
                        "`scene` must be a name such as `zara1`",
                    );
                    return None;
                };
                let Some((_, deffile)) = ETHUCY_SCENES.iter().find(|(s, _)| *s == scene) else {
                    let hint = did_you_mean(scene, ETHUCY_SCENES.iter().map(|(s, _)| *s))
                        .unwrap_or_else(|| "scenes: eth, hotel, univ, zara1, zara2".into());
                    self.err_hint(
                        Code::UnknownName,
                        sv.span,
                        format!("unknown ETH/UCY scene `{scene}`"),
                        hint,
                    );
                    return None;
                };
                let file = match b[1] {
                    Some(fv) => self.string(fv, "`file`")?,
                    None => deffile.to_string(),
                };
                let rel = format!("ethucy/raw/all_data/{file}.txt");
                self.data_file(v, &rel)?;
                Some(DatasetSource::EthUcy {
                    scene: scene.to_string(),
                    file,
                })
            }
            "hermes" => {
                let b = self.bind(v, "hermes", args, &["file"], 1)?;
                let file = self.string(b[0]?, "`file`")?;
                let rel = format!("hermes/{file}.txt");
                self.data_file(v, &rel)?;
                Some(DatasetSource::Hermes { file })
            }
            "file" => {
                let b = self.bind(v, "file", args, &["path", "dt", "unit"], 2)?;
                let path = self.string(b[0]?, "`path`")?;
                let dt = self.scalar(b[1]?, units::TIME, Range::Positive, "`dt`")?;
                let unit = match b[2] {
                    Some(u) => self.scalar(u, units::LENGTH, Range::Positive, "`unit`")?,
                    None => 1.0,
                };
                let resolved = self.dir_of(v.span).join(&path);
                if !resolved.is_file() {
                    self.err_hint(
                        Code::Data,
                        b[0]?.span,
                        format!("data file `{}` not found", display_path(&resolved)),
                        "the path is relative to the scenario file that names it",
                    );
                    return None;
                }
                Some(DatasetSource::Generic {
                    path: display_path(&resolved),
                    dt_s: dt,
                    unit_m: unit,
                })
            }
            other => {
                let hint = did_you_mean(other, ["ethucy", "hermes", "file"])
                    .unwrap_or_else(|| "sources: ethucy, hermes, file".into());
                self.err_hint(
                    Code::UnknownName,
                    n.span,
                    format!("unknown data source `{other}`"),
                    hint,
                );
                None
            }
        }
    }

    fn data_file(&mut self, v: &Value, rel: &str) -> Option<()> {
        match &self.opts.data_dir {
            None => {
                self.err_hint(Code::Data, v.span, format!("this scenario replays data (`{rel}`) but no data directory is set"), "pass `--data-dir DIR` or set `CROWDSPEC_DATA=DIR` (the folder holding `ethucy/` and `hermes/`)");
                None
            }
            Some(d) => {
                if !d.is_dir() {
                    self.err_hint(Code::Data, v.span, format!("data directory `{}` does not exist", d.display()), "pass `--data-dir DIR` or set `CROWDSPEC_DATA=DIR` (the folder holding `ethucy/` and `hermes/`)");
                    return None;
                }
                let p = d.join(rel);
                if !p.is_file() {
                    self.err_hint(Code::Data, v.span, format!("data file `{rel}` not found in the data directory `{}`", d.display()), "check the name, or point `--data-dir` / `CROWDSPEC_DATA` at the folder holding `ethucy/` and `hermes/`");
                    return None;
                }
                Some(())
            }
        }
    }

    /// Directory of the file a span lies in (the working directory for in-memory text).
    fn dir_of(&self, span: Span) -> PathBuf {
        self.sources
            .get(span.file)
            .path
            .as_ref()
            .and_then(|p| p.parent().map(Path::to_path_buf))
            .unwrap_or_else(|| PathBuf::from("."))
    }

    fn noise(&mut self, name: &str, b: &Block) -> Option<NoiseModel> {
        let f = self.fields(&b.entries, NOISE, &format!("`noise {name}`"));
        let mut ok = true;
        let mut opt = |c: &mut Self, key: &str, dim: Dim| -> Option<Dist> {
            let e = f.one(key)?;
            let r = c
                .single(e)
                .and_then(|v| c.dist(v, dim, Range::NonNeg, &format!("`{key}`")));
            if r.is_none() {
                ok = false;
            }
            r
        };
        let initial_position_m = opt(self, "initial_position", units::LENGTH);
        let speed_m_s = opt(self, "speed", units::SPEED);
        let heading_rad = opt(self, "heading", units::ANGLE);
        let path_deviation_m = opt(self, "path_deviation", units::LENGTH);
        let sensing_m = opt(self, "sensing", units::LENGTH);
        let missed_detection = match f.one("missed_detection") {
            None => None,
            Some(e) => {
                let r = self
                    .single(e)
                    .and_then(|v| self.probability(v, "`missed_detection`", true));
                if r.is_none() {
                    ok = false;
                }
                r
            }
        };
        ok.then(|| NoiseModel {
            name: name.to_string(),
            initial_position_m,
            speed_m_s,
            heading_rad,
            path_deviation_m,
            sensing_m,
            missed_detection,
        })
    }

    fn predictor(&mut self, b: &Block) -> Option<PredictorSpec> {
        let f = self.fields(&b.entries, PREDICTOR, "`predictor`");
        let d = default_predictor();
        let kind = self.get(&f, "kind", d.kind.clone(), |c, v| c.predictor_kind(v));
        let stochastic = self.get(&f, "stochastic", d.stochastic, |c, v| {
            c.boolean(v, "`stochastic`")
        });
        let horizon = self.get(&f, "horizon", d.horizon_steps as u64, |c, v| {
            c.integer(v, 1, 100, "`horizon`")
        });
        let calibrated = self.get(&f, "calibrated", d.calibrated, |c, v| {
            c.boolean(v, "`calibrated`")
        });
        Some(PredictorSpec {
            kind: kind?,
            stochastic: stochastic?,
            horizon_steps: horizon? as u32,
            calibrated: calibrated?,
        })
    }

    fn predictor_kind(&mut self, v: &Value) -> Option<PredictorKind> {
        const KINDS: [&str; 4] = ["cv", "kalman", "oracle", "ensemble"];
        let (name, span) = match &v.kind {
            ValueKind::Path(p) if p.len() == 1 => (p[0].as_str(), v.span),
            ValueKind::Call { name: Some(n), .. } => (n.name.as_str(), n.span),
            _ => {
                self.err_hint(
                    Code::UnknownName,
                    v.span,
                    "unknown predictor",
                    "write `cv`, `kalman`, `oracle` or `ensemble(model: \"models/zara1\")`",
                );
                return None;
            }
        };
        match (name, &v.kind) {
            ("cv", ValueKind::Path(_)) => Some(PredictorKind::ConstantVelocity),
            ("kalman", ValueKind::Path(_)) => Some(PredictorKind::Kalman),
            ("oracle", ValueKind::Path(_)) => Some(PredictorKind::Oracle),
            ("ensemble", ValueKind::Call { args, .. }) => {
                let b = self.bind(v, "ensemble", args, &["model"], 1)?;
                let mv = b[0]?;
                let model = self.string(mv, "`model`")?;
                let found = self.find_upwards(mv.span, &model);
                match found {
                    Some(p) => Some(PredictorKind::Ensemble {
                        model: display_path(&p),
                    }),
                    None => {
                        self.err_hint(
                            Code::Model,
                            mv.span,
                            format!("model directory `{model}` not found"),
                            format!("looked in `{}` and its parent directories; train it with `crowdspec predict train` or use `cv` / `kalman`", display_path(&self.dir_of(mv.span))),
                        );
                        None
                    }
                }
            }
            ("ensemble", _) => {
                self.err_hint(
                    Code::Missing,
                    span,
                    "`ensemble` needs its model directory",
                    "write `ensemble(model: \"models/zara1\")`",
                );
                None
            }
            (n, ValueKind::Call { .. }) if KINDS.contains(&n) => {
                self.err_hint(
                    Code::ValueOrBlock,
                    span,
                    format!("`{n}` takes no arguments"),
                    format!("write `{n}`"),
                );
                None
            }
            (n, _) => {
                let hint = did_you_mean(n, KINDS).unwrap_or_else(|| {
                    "predictors: cv, kalman, oracle, ensemble(model: \"DIR\")".into()
                });
                self.err_hint(
                    Code::UnknownName,
                    span,
                    format!("unknown predictor `{n}`"),
                    hint,
                );
                None
            }
        }
    }

    /// `rel` relative to the directory of the file naming it, then each parent.
    fn find_upwards(&self, span: Span, rel: &str) -> Option<PathBuf> {
        let p = Path::new(rel);
        if p.is_absolute() {
            return p.is_dir().then(|| p.to_path_buf());
        }
        let start = self.dir_of(span);
        let start = std::path::absolute(&start).unwrap_or(start);
        let mut dir: Option<&Path> = Some(&start);
        while let Some(d) = dir {
            let c = d.join(p);
            if c.is_dir() {
                return Some(c);
            }
            dir = d.parent();
        }
        None
    }

    fn planner(&mut self, b: &Block) -> Option<PlannerSpec> {
        let f = self.fields(&b.entries, PLANNER, "`planner`");
        let d = default_planner();
        let constraint = self.get(&f, "constraint", d.constraint.clone(), |c, v| {
            c.constraint(v)
        });
        let horizon = self.get(&f, "horizon", d.horizon_steps as u64, |c, v| {
            c.integer(v, 1, 100, "`horizon`")
        });
        let mode = self.get(&f, "mode", d.mode, |c, v| match v.as_ident() {
            Some("sqp") => Some(SolverMode::Sqp),
            Some("rti") => Some(SolverMode::Rti),
            other => {
                let hint = other
                    .and_then(|o| did_you_mean(o, ["sqp", "rti"]))
                    .unwrap_or_else(|| {
                        "modes: `sqp` (converged) or `rti` (real-time iteration)".into()
                    });
                c.err_hint(Code::UnknownName, v.span, "unknown solver mode", hint);
                None
            }
        });
        let maxp = self.get(&f, "max_pedestrians", d.max_pedestrians as u64, |c, v| {
            c.integer(v, 1, 1000, "`max_pedestrians`")
        });
        let weights = match f.one("weights") {
            None => Some(Weights::default()),
            Some(e) => self.block(e).and_then(|wb| self.weights(wb)),
        };
        Some(PlannerSpec {
            constraint: constraint?,
            horizon_steps: horizon? as u32,
            mode: mode?,
            max_pedestrians: maxp? as u32,
            weights: weights?,
        })
    }

    fn weights(&mut self, b: &Block) -> Option<Weights> {
        let f = self.fields(&b.entries, WEIGHTS, "`weights`");
        let d = Weights::default();
        let q = self.get(&f, "q", d.q.to_vec(), |c, v| c.numbers(v, 7, "`q`"));
        let ts = self.get(&f, "terminal_scale", d.terminal_scale, |c, v| {
            c.scalar(v, units::NONE, Range::NonNeg, "`terminal_scale`")
        });
        let r = self.get(&f, "r", d.r.to_vec(), |c, v| c.numbers(v, 2, "`r`"));
        let s = self.get(&f, "s", d.s.to_vec(), |c, v| c.numbers(v, 2, "`s`"));
        let (q, r, s) = (q?, r?, s?);
        Some(Weights {
            q: [q[0], q[1], q[2], q[3], q[4], q[5], q[6]],
            terminal_scale: ts?,
            r: [r[0], r[1]],
            s: [s[0], s[1]],
        })
    }

    fn numbers(&mut self, v: &Value, n: usize, what: &str) -> Option<Vec<f64>> {
        let items = self.list(v, what, "[1, 1]")?;
        if items.len() != n {
            self.err(
                Code::WrongType,
                v.span,
                format!("{what} needs {n} numbers, found {}", items.len()),
            );
            return None;
        }
        let xs: Vec<Option<f64>> = items
            .iter()
            .map(|it| self.scalar(it, units::NONE, Range::NonNeg, what))
            .collect();
        xs.into_iter().collect()
    }

    fn constraint(&mut self, v: &Value) -> Option<ConstraintSpec> {
        const KINDS: [&str; 3] = ["hard", "chance", "cbf"];
        match &v.kind {
            ValueKind::Path(p) if p.len() == 1 && p[0] == "hard" => Some(ConstraintSpec::Hard {
                sigma_multiple: 1.0,
            }),
            ValueKind::Call {
                name: Some(n),
                args,
            } => match n.name.as_str() {
                "hard" => {
                    let b = self.bind(v, "hard", args, &["sigma"], 0)?;
                    let s = match b[0] {
                        Some(x) => self.scalar(x, units::NONE, Range::NonNeg, "`sigma`")?,
                        None => 1.0,
                    };
                    Some(ConstraintSpec::Hard { sigma_multiple: s })
                }
                "chance" => {
                    let b = self.bind(v, "chance", args, &["delta"], 1)?;
                    let d = self.probability(b[0]?, "`delta`", false)?;
                    Some(ConstraintSpec::Chance { delta: d })
                }
                "cbf" => {
                    let b = self.bind(v, "cbf", args, &["gamma"], 1)?;
                    let gv = b[0]?;
                    let g = self.quantity(gv, units::NONE, "`gamma`")?;
                    if !(g > 0.0 && g <= 1.0) {
                        self.err(
                            Code::OutOfRange,
                            gv.span,
                            format!("`gamma` must lie in (0, 1], found {}", format::value(gv)),
                        );
                        return None;
                    }
                    Some(ConstraintSpec::Cbf { gamma: g })
                }
                other => {
                    let hint = did_you_mean(other, KINDS)
                        .unwrap_or_else(|| "constraints: hard, chance(delta), cbf(gamma)".into());
                    self.err_hint(
                        Code::UnknownName,
                        n.span,
                        format!("unknown constraint `{other}`"),
                        hint,
                    );
                    None
                }
            },
            ValueKind::Path(p) if p.len() == 1 && (p[0] == "chance" || p[0] == "cbf") => {
                let arg = if p[0] == "chance" { "delta" } else { "gamma" };
                self.err_hint(
                    Code::Missing,
                    v.span,
                    format!("`{}` needs its parameter `{arg}`", p[0]),
                    format!("write `{}(0.05)`", p[0]),
                );
                None
            }
            _ => {
                let name = v.as_ident().unwrap_or("");
                let hint = did_you_mean(name, KINDS)
                    .unwrap_or_else(|| "constraints: hard, chance(delta), cbf(gamma)".into());
                self.err_hint(Code::UnknownName, v.span, "unknown constraint", hint);
                None
            }
        }
    }

    fn runs(&mut self, v: &Value) -> Option<RunMode> {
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

    fn run_count(&mut self, v: &Value) -> Option<u32> {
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

    fn assumption(&mut self, e: &Entry) -> Option<Assumption> {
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

    fn expectation(&mut self, e: &Entry, default_conf: f64) -> Option<Expectation> {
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
        if !ok {
            return None;
        }
        let confidence = match got[words.len()] {
            Some(v) => self.probability(v, "`confidence`", false)?,
            None => default_conf,
        };
        let p = |c: &mut Self, v: &Value, w: &str| c.probability(v, &format!("`{w}`"), false);
        let kind_v = match *kind {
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
        };
        Some(Expectation {
            id: expectation_id(kind, filter.as_ref()),
            kind: kind_v,
            confidence,
        })
    }

    /// The arguments of `collision(with: pedestrian|wall, by: robot|pedestrian)`.
    fn collision_filter(&mut self, call: &Value, args: &[Arg]) -> Option<CollisionFilter> {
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
fn expectation_id(kind: &str, filter: Option<&CollisionFilter>) -> String {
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

fn example_expect(kind: &str) -> &'static str {
    match kind {
        "collision" => "below 5 percent",
        "goal_reached" => "at_least 90 percent",
        "min_distance" => "at_least 0.2 m fraction 90 percent",
        _ => "quantile 0.9 at_most 20 s",
    }
}

fn pct(c: f64) -> String {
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

pub fn default_predictor() -> PredictorSpec {
    PredictorSpec {
        kind: PredictorKind::ConstantVelocity,
        stochastic: true,
        horizon_steps: 12,
        calibrated: false,
    }
}

pub fn default_planner() -> PlannerSpec {
    PlannerSpec {
        constraint: ConstraintSpec::Cbf { gamma: 0.3 },
        horizon_steps: 12,
        mode: SolverMode::Sqp,
        max_pedestrians: 8,
        weights: Weights::default(),
    }
}

fn inside(poly: &[[f64; 2]], p: [f64; 2]) -> bool {
    let mut c = false;
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        if (a[1] > p[1]) != (b[1] > p[1])
            && p[0] < (b[0] - a[0]) * (p[1] - a[1]) / (b[1] - a[1]) + a[0]
        {
            c = !c;
        }
    }
    c
}

/// The `split` a trained ensemble's `model.json` names (`None` when it cannot be read: loading
/// the model reports that when the scenario runs).
fn model_split(model_dir: &str) -> Option<String> {
    crate::predict::ensemble::ModelMeta::read(Path::new(model_dir))
        .ok()
        .map(|m| m.split)
}

/// A point whose coordinates are both fixed.
fn fixed_point(x: &Dist, y: &Dist) -> Option<[f64; 2]> {
    match (x, y) {
        (Dist::Fixed { value: a }, Dist::Fixed { value: b }) => Some([*a, *b]),
        _ => None,
    }
}

/// Where a pedestrian's waypoint may not be: in a corridor's wall (the ends are open), outside
/// a room, inside an obstacle.
fn waypoint_problem(w: &World, p: [f64; 2]) -> Option<String> {
    match &w.shape {
        WorldShape::Corridor { width_m, .. } if p[1].abs() > width_m / 2.0 => {
            return Some(format!(
                "({} m, {} m) lies in the corridor's wall (|y| > {} m)",
                p[0],
                p[1],
                width_m / 2.0
            ));
        }
        WorldShape::Room { vertices } if !inside(vertices, p) => {
            return Some(format!("({} m, {} m) lies outside the room", p[0], p[1]));
        }
        _ => {}
    }
    w.obstacles.iter().find_map(|o| match o {
        Obstacle::Polygon { vertices } if inside(vertices, p) => {
            Some(format!("({} m, {} m) lies inside an obstacle", p[0], p[1]))
        }
        _ => None,
    })
}

fn place_problem(w: &World, g: [f64; 2], what: &str) -> Option<String> {
    match &w.shape {
        WorldShape::Corridor { length_m, width_m } => {
            if g[0] < 0.0 || g[0] > *length_m || g[1].abs() > width_m / 2.0 {
                return Some(format!(
                    "the {what} ({} m, {} m) lies outside the corridor",
                    g[0], g[1]
                ));
            }
        }
        WorldShape::Room { vertices } => {
            if !inside(vertices, g) {
                return Some(format!("the {what} lies outside the room"));
            }
        }
        WorldShape::Open => {}
    }
    for o in &w.obstacles {
        if let Obstacle::Polygon { vertices } = o
            && inside(vertices, g)
        {
            return Some(format!("the {what} lies inside an obstacle"));
        }
    }
    None
}

fn signed_area(p: &[[f64; 2]]) -> f64 {
    let n = p.len();
    (0..n)
        .map(|i| {
            let (a, b) = (p[i], p[(i + 1) % n]);
            a[0] * b[1] - b[0] * a[1]
        })
        .sum::<f64>()
        / 2.0
}

/// First pair of non-adjacent edges that cross (proper intersection).
fn self_intersection(p: &[[f64; 2]]) -> Option<(usize, usize)> {
    let n = p.len();
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let hit = |a: [f64; 2], b: [f64; 2], c: [f64; 2], d: [f64; 2]| {
        let (d1, d2, d3, d4) = (
            cross(c, d, a),
            cross(c, d, b),
            cross(a, b, c),
            cross(a, b, d),
        );
        d1 * d2 < 0.0 && d3 * d4 < 0.0
    };
    for i in 0..n {
        for j in i + 2..n {
            if i == 0 && j == n - 1 {
                continue;
            }
            if hit(p[i], p[(i + 1) % n], p[j], p[(j + 1) % n]) {
                return Some((i, j));
            }
        }
    }
    None
}

/// A path relative to the working directory when it lies under it.
pub fn display_path(p: &Path) -> String {
    let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let abs = normalize(&abs);
    if let Ok(cwd) = std::env::current_dir()
        && let Ok(rel) = abs.strip_prefix(normalize(&cwd))
    {
        let s = rel.to_string_lossy().replace('\\', "/");
        return if s.is_empty() { ".".into() } else { s };
    }
    abs.to_string_lossy().into_owned()
}

fn normalize(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            std::path::Component::ParentDir => {
                out.pop();
            }
            std::path::Component::CurDir => {}
            other => out.push(other),
        }
    }
    out
}

/// The smallest and largest value a distribution can take (infinite for a normal).
fn dist_support(d: &Dist) -> (f64, f64) {
    match d {
        Dist::Fixed { value } => (*value, *value),
        Dist::Uniform { low, high } | Dist::TruncatedNormal { low, high, .. } => (*low, *high),
        Dist::Normal { .. } => (f64::NEG_INFINITY, f64::INFINITY),
        Dist::Choice { options } => options
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), o| {
                (a.min(o.value), b.max(o.value))
            }),
    }
}
