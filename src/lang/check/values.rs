//! Values: quantities with units, ranges, distributions, points, lists, whole numbers,
//! probabilities, booleans, strings and name lists.

use super::*;

impl<'a> Checker<'a> {
    /// A number with a unit of dimension `dim`, in SI; finite.
    pub(super) fn quantity(&mut self, v: &Value, dim: Dim, what: &str) -> Option<f64> {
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
        let (factor, got) = self.unit_factor(unit.as_ref())?;
        if got != dim {
            self.wrong_dimension(v, text, unit.as_ref(), got, dim, what);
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

    /// The SI factor and dimension of a number's unit (none: a plain number); None, reported
    /// here: an unknown unit.
    fn unit_factor(&mut self, unit: Option<&Unit>) -> Option<(f64, Dim)> {
        match unit {
            None => Some((1.0, units::NONE)),
            Some(u) => match units::resolve(u) {
                Ok(r) => Some(r),
                Err(name) => {
                    self.err(Code::Unit, u.span, format!("unknown unit `{name}`"));
                    None
                }
            },
        }
    }

    /// Report that the number `v` (written `text`, with `unit`), standing for `what`, has a unit of
    /// dimension `got` where `dim` is expected: a missing unit, or a wrong one.
    fn wrong_dimension(
        &mut self,
        v: &Value,
        text: &str,
        unit: Option<&Unit>,
        got: Dim,
        dim: Dim,
        what: &str,
    ) {
        if unit.is_none() {
            self.err_hint(
                Code::Unit,
                v.span,
                format!("{what} needs a unit: it is {}", dim.describe()),
                format!("write `{text} {}`", dim.example_unit()),
            );
            return;
        }
        let u = unit.map(format::unit_text).unwrap_or_default();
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

    pub(super) fn check_range(&mut self, v: &Value, x: f64, range: Range, what: &str) -> bool {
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
    pub(super) fn at_most(
        &mut self,
        v: &Value,
        x: f64,
        max: f64,
        what: &str,
        unit: &str,
    ) -> Option<f64> {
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

    pub(super) fn scalar(&mut self, v: &Value, dim: Dim, range: Range, what: &str) -> Option<f64> {
        let x = self.quantity(v, dim, what)?;
        self.check_range(v, x, range, what).then_some(x)
    }

    /// Bind call arguments to parameter names (positional in order, or named).
    pub(super) fn bind<'v>(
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
    pub(super) fn dist(&mut self, v: &Value, dim: Dim, range: Range, what: &str) -> Option<Dist> {
        let ValueKind::Call {
            name: Some(fname),
            args,
        } = &v.kind
        else {
            return self.scalar(v, dim, range, what).map(Dist::fixed);
        };
        match fname.name.as_str() {
            "uniform" => self.dist_uniform(v, args, dim, range, what),
            "normal" => self.dist_normal(v, args, dim, range, what),
            "truncated_normal" => self.dist_truncated_normal(v, args, dim, range, what),
            "choice" => self.dist_choice(v, args, dim, range, what),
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

    /// `uniform(low, high)`.
    fn dist_uniform(
        &mut self,
        v: &Value,
        args: &[Arg],
        dim: Dim,
        range: Range,
        what: &str,
    ) -> Option<Dist> {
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
        self.check_range(lv, low, range, what)
            .then_some(Dist::Uniform { low, high })
    }

    /// `normal(mean, std)` (only where any value is allowed).
    fn dist_normal(
        &mut self,
        v: &Value,
        args: &[Arg],
        dim: Dim,
        range: Range,
        what: &str,
    ) -> Option<Dist> {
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

    /// `truncated_normal(mean, std, low, high)`.
    fn dist_truncated_normal(
        &mut self,
        v: &Value,
        args: &[Arg],
        dim: Dim,
        range: Range,
        what: &str,
    ) -> Option<Dist> {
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
        self.check_range(b[2]?, low, range, what)
            .then_some(Dist::TruncatedNormal {
                mean,
                std,
                low,
                high,
            })
    }

    /// `choice((weight, value), ...)`, weights normalised.
    fn dist_choice(
        &mut self,
        v: &Value,
        args: &[Arg],
        dim: Dim,
        range: Range,
        what: &str,
    ) -> Option<Dist> {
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
            let b = self.bind(&a.value, "a choice option", pair, &["weight", "value"], 2)?;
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
            if !self.check_range(b[1]?, x, range, what) {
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

    pub(super) fn tuple<'v>(&mut self, v: &'v Value, what: &str) -> Option<&'v [Arg]> {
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

    pub(super) fn point(&mut self, v: &Value, what: &str) -> Option<(Dist, Dist)> {
        let args = self.tuple(v, what)?;
        let b = self.bind(v, "a point", args, &["x", "y"], 2)?;
        let x = self.dist(b[0]?, units::LENGTH, Range::Any, what);
        let y = self.dist(b[1]?, units::LENGTH, Range::Any, what);
        Some((x?, y?))
    }

    pub(super) fn fixed_point(&mut self, v: &Value, what: &str) -> Option<[f64; 2]> {
        let args = self.tuple(v, what)?;
        let b = self.bind(v, "a point", args, &["x", "y"], 2)?;
        let x = self.quantity(b[0]?, units::LENGTH, what);
        let y = self.quantity(b[1]?, units::LENGTH, what);
        Some([x?, y?])
    }

    pub(super) fn list<'v>(
        &mut self,
        v: &'v Value,
        what: &str,
        example: &str,
    ) -> Option<&'v [Value]> {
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

    pub(super) fn integer(&mut self, v: &Value, min: u64, max: u64, what: &str) -> Option<u64> {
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
    pub(super) fn probability(&mut self, v: &Value, what: &str, allow_zero: bool) -> Option<f64> {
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

    pub(super) fn boolean(&mut self, v: &Value, what: &str) -> Option<bool> {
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

    /// `paired true|false|"KEY"`: the key the runs' random streams are keyed by.
    pub(super) fn pairing(&mut self, v: &Value, base_name: &str) -> Option<Option<String>> {
        match (&v.kind, v.as_ident()) {
            (ValueKind::Str(k), _) if !k.is_empty() => Some(Some(k.clone())),
            (_, Some("true")) => Some(Some(base_name.to_string())),
            (_, Some("false")) => Some(None),
            _ => {
                self.err_hint(
                    Code::WrongType,
                    v.span,
                    format!(
                        "`paired` must be `true`, `false` or a key in double quotes, found {}",
                        kind_name(v)
                    ),
                    "`paired true` pairs the members of this scenario's sweep; `paired \"KEY\"` every scenario with the same key",
                );
                None
            }
        }
    }

    pub(super) fn string(&mut self, v: &Value, what: &str) -> Option<String> {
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

    pub(super) fn name_list(&mut self, v: &Value, what: &str) -> Option<Vec<(String, Span)>> {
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
}

/// The smallest and largest value a distribution can take (infinite for a normal).
pub(super) fn dist_support(d: &Dist) -> (f64, f64) {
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
