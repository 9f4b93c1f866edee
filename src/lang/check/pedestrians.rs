//! Scripted pedestrians, their crowd models (social force, ORCA) and noise models, and the
//! scenario's pedestrians as a whole (names, noise-model use).

use std::collections::HashMap;

use super::*;

/// What the pedestrian, replay and noise entries of a scenario compile into.
pub(super) struct Crowd {
    pub(super) pedestrians: Vec<PedestrianSpec>,
    pub(super) noise: Vec<NoiseModel>,
    /// Whether a replay reads the data directory.
    pub(super) needs_data: bool,
    /// ETH/UCY scenes replayed, with the span of their `source`.
    pub(super) ethucy_scenes: Vec<(String, Span)>,
}

/// The scenario's declared noise models: their names and spans, and which are used.
struct NoiseUse {
    names: Vec<String>,
    spans: Vec<Span>,
    used: Vec<bool>,
}

impl<'a> Checker<'a> {
    /// Noise models, then pedestrians and replays (which refer to them), then the noise
    /// models none of them uses.
    pub(super) fn crowd(
        &mut self,
        f: &Fields<'_>,
        name: &str,
        name_span: Span,
        world: Option<&World>,
    ) -> Crowd {
        let refs_before = self.unknown_noise_refs;
        let mut noise = Vec::new();
        for e in f.all("noise") {
            if let Some((label, b)) = self.labelled(e, "noise")
                && let Some(m) = self.noise(label, b)
            {
                noise.push(m);
            }
        }
        // every declared name resolves, even when its block has errors (no follow-on errors)
        let labelled: Vec<&Entry> = f
            .all("noise")
            .into_iter()
            .filter(|e| e.label().is_some())
            .collect();
        let mut uses = NoiseUse {
            names: labelled
                .iter()
                .filter_map(|e| e.label().map(str::to_string))
                .collect(),
            spans: labelled.iter().map(|e| e.values[0].span).collect(),
            used: vec![false; labelled.len()],
        };
        let mut crowd = Crowd {
            pedestrians: Vec::new(),
            noise,
            needs_data: false,
            ethucy_scenes: Vec::new(),
        };
        // name -> where it was first used (a hash index: files hold tens of thousands;
        // the names are borrowed from the tree, not copied)
        let mut names: HashMap<&str, Span> = HashMap::new();
        for e in f.all("pedestrian").into_iter().chain(f.all("replay")) {
            self.crowd_entry(e, &mut names, &mut uses, world, &mut crowd);
        }
        if self.unknown_noise_refs == refs_before {
            for (i, u) in uses.used.iter().enumerate() {
                if !u {
                    self.unused_noise(name, name_span, &uses.names[i], uses.spans[i]);
                }
            }
        }
        crowd
    }

    /// One `pedestrian NAME { ... }` or `replay NAME { ... }` entry, added to `crowd`.
    fn crowd_entry<'e>(
        &mut self,
        e: &'e Entry,
        names: &mut HashMap<&'e str, Span>,
        uses: &mut NoiseUse,
        world: Option<&World>,
        crowd: &mut Crowd,
    ) {
        let kind = e.key.name.as_str();
        let Some((label, b)) = self.labelled(e, kind) else {
            return;
        };
        if let Some(first) = names.get(label) {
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
            return;
        }
        names.insert(label, e.values[0].span);
        let spec = if kind == "pedestrian" {
            self.pedestrian(label, b, &uses.names, &mut uses.used)
        } else {
            let r = self.replay(
                label,
                b,
                &uses.names,
                &mut uses.used,
                world.map(|w: &World| w.time_limit_s),
            );
            if let Some(PedestrianSpec::Replay(rp)) = &r
                && !matches!(rp.source, DatasetSource::Generic { .. })
            {
                crowd.needs_data = true;
            }
            if let Some(PedestrianSpec::Replay(rp)) = &r
                && let DatasetSource::EthUcy { scene, .. } = &rp.source
                && let Some(v) = b
                    .entries
                    .iter()
                    .find(|x| x.key.name == "source")
                    .and_then(|x| x.values.first())
            {
                crowd.ethucy_scenes.push((scene.clone(), v.span));
            }
            r
        };
        if let Some(s) = spec {
            crowd.pedestrians.push(s);
        }
    }

    /// A noise model no pedestrian of the scenario uses. One inherited from a base is
    /// reported at the scenario (the base is shared: removing it could break the others).
    pub(super) fn unused_noise(&mut self, scenario: &str, name_span: Span, noise: &str, at: Span) {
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

    pub(super) fn labelled<'e>(
        &mut self,
        e: &'e Entry,
        kind: &str,
    ) -> Option<(&'e str, &'e Block)> {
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

    pub(super) fn noise_refs(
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
        let mut out = Vec::with_capacity(list.len());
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
                    self.unknown_noise_refs += 1;
                    ok = false;
                }
            }
        }
        ok.then_some(out)
    }

    pub(super) fn pedestrian(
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
    pub(super) fn behavior(
        &mut self,
        f: &Fields<'_>,
        key: &str,
        scripted_group: bool,
    ) -> Option<Behavior> {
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
    pub(super) fn crowd_model(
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

    pub(super) fn social_force(&mut self, entries: &[Entry]) -> Option<CrowdModel> {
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

    pub(super) fn orca(&mut self, entries: &[Entry]) -> Option<CrowdModel> {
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

    pub(super) fn waypoints(&mut self, v: &Value) -> Option<Vec<Waypoint>> {
        let items = self.list(v, "`waypoints`", "[(10 m, 0 m), (0 m, 0 m)]")?;
        // exactly as many as written: every plan of a large crowd is held to the end
        let mut out = Vec::with_capacity(items.len());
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

    pub(super) fn noise(&mut self, name: &str, b: &Block) -> Option<NoiseModel> {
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
}
