//! The predictor and the planner (constraints, weights, solver mode), with their defaults.

use super::*;

impl<'a> Checker<'a> {
    /// Leave-one-scene-out: an ensemble trained for another split has the replayed scene in
    /// its training data, so the checks would run on forecasts of what it has seen.
    pub(super) fn unseen_scenes(&mut self, p: &PredictorSpec, scenes: &[(String, Span)]) {
        let PredictorKind::Ensemble { model, .. } = &p.kind else {
            return;
        };
        let Some(trained) = model_split(model) else {
            return;
        };
        for (scene, span) in scenes {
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

    pub(super) fn predictor(&mut self, b: &Block) -> Option<PredictorSpec> {
        let f = self.fields(&b.entries, PREDICTOR, "`predictor`");
        let d = default_predictor();
        let kind = self.get(&f, "kind", d.kind.clone(), |c, v| c.predictor_kind(v));
        let stochastic = self.get(&f, "stochastic", d.stochastic, |c, v| {
            c.boolean(v, "`stochastic`")
        });
        let horizon = self.get(&f, "horizon", d.horizon_steps as u64, |c, v| {
            c.integer(v, 1, defaults::MAX_HORIZON_STEPS, "`horizon`")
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

    /// The predictor `kind`: `cv`, `kalman`, `kalman(measurement_noise: ...)`, `oracle` or
    /// `ensemble(model: "DIR")`.
    pub(super) fn predictor_kind(&mut self, v: &Value) -> Option<PredictorKind> {
        const KINDS: [&str; 4] = ["cv", "kalman", "oracle", "ensemble"];
        let (name, span) = match &v.kind {
            ValueKind::Path(p) if p.len() == 1 => (p[0].as_str(), v.span),
            ValueKind::Call { name: Some(n), .. } => (n.name.as_str(), n.span),
            _ => {
                self.err_hint(
                    Code::UnknownName,
                    v.span,
                    "unknown predictor",
                    "write `cv`, `kalman`, `kalman(measurement_noise: 0.05 m)`, `oracle` or `ensemble(model: \"models/zara1\")`",
                );
                return None;
            }
        };
        match (name, &v.kind) {
            ("cv", ValueKind::Path(_)) => Some(PredictorKind::ConstantVelocity),
            ("kalman", ValueKind::Path(_)) => Some(PredictorKind::Kalman {
                measurement_noise_m: None,
            }),
            ("kalman", ValueKind::Call { args, .. }) => self.kalman_call(v, args),
            ("oracle", ValueKind::Path(_)) => Some(PredictorKind::Oracle),
            ("ensemble", ValueKind::Call { args, .. }) => self.ensemble_call(v, args),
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

    /// `kalman(measurement_noise: SIGMA)` (the call `v` with arguments `args`): the Kalman
    /// filter with a given measurement noise, at least 0 m.
    fn kalman_call(&mut self, v: &Value, args: &[Arg]) -> Option<PredictorKind> {
        let b = self.bind(v, "kalman", args, &["measurement_noise"], 1)?;
        let sv = b[0]?;
        let sigma = self.quantity(sv, units::LENGTH, "`measurement_noise`")?;
        if sigma < 0.0 {
            self.err_hint(
                Code::OutOfRange,
                sv.span,
                format!("`measurement_noise` must be at least 0 m, found {sigma} m"),
                "the standard deviation of the sensing noise per axis, like `0.05 m`",
            );
            return None;
        }
        Some(PredictorKind::Kalman {
            measurement_noise_m: Some(sigma),
        })
    }

    /// `ensemble(model: "DIR")` (the call `v` with arguments `args`): the model directory,
    /// looked up from the scenario's folder upwards.
    fn ensemble_call(&mut self, v: &Value, args: &[Arg]) -> Option<PredictorKind> {
        let b = self.bind(v, "ensemble", args, &["model"], 1)?;
        let mv = b[0]?;
        let model = self.string(mv, "`model`")?;
        let found = self.find_upwards(mv.span, &model);
        match found {
            Some(p) => match crate::predict::ensemble::ModelMeta::read(&p) {
                Ok(meta) => Some(PredictorKind::Ensemble {
                    model: display_path(&p),
                    model_digest: Some(meta.digest()),
                }),
                Err(e) => {
                    self.err_hint(
                        Code::Model,
                        mv.span,
                        e.to_string(),
                        "a model directory holds the `model.json` and member files `crowdspec predict train` writes",
                    );
                    None
                }
            },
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

    pub(super) fn planner(&mut self, b: &Block) -> Option<PlannerSpec> {
        let f = self.fields(&b.entries, PLANNER, "`planner`");
        let d = default_planner();
        let constraint = self.get(&f, "constraint", d.constraint.clone(), |c, v| {
            c.constraint(v)
        });
        let horizon = self.get(&f, "horizon", d.horizon_steps as u64, |c, v| {
            c.integer(v, 1, defaults::MAX_HORIZON_STEPS, "`horizon`")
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

    pub(super) fn weights(&mut self, b: &Block) -> Option<Weights> {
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

    pub(super) fn numbers(&mut self, v: &Value, n: usize, what: &str) -> Option<Vec<f64>> {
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

    pub(super) fn constraint(&mut self, v: &Value) -> Option<ConstraintSpec> {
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
