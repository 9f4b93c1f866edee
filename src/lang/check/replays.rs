//! Replayed pedestrians: sources (ETH/UCY, HERMES, generic files) and replay windows.

use super::*;

impl<'a> Checker<'a> {
    pub(super) fn replay(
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
        let window = self.get(
            &f,
            "window",
            time_limit.unwrap_or(defaults::TIME_LIMIT_S),
            |c, v| c.scalar(v, units::TIME, Range::Positive, "`window`"),
        );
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
    pub(super) fn replay_window(
        &mut self,
        src: &DatasetSource,
        src_entry: &Entry,
        window_start: &Dist,
        ws_entry: Option<&Entry>,
        behavior: &Behavior,
        react: Option<&Entry>,
    ) -> Option<()> {
        let loaded = self.recording(src);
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

    /// A data source: `ethucy(scene: S)`, `hermes("FILE")` or `file("PATH", dt: T)`.
    pub(super) fn source(&mut self, v: &Value) -> Option<DatasetSource> {
        let ValueKind::Call {
            name: Some(n),
            args,
        } = &v.kind
        else {
            self.err_hint(Code::UnknownName, v.span, "unknown data source", "write `ethucy(scene: zara1)`, `hermes(\"boa-300-050-070\")` or `file(\"peds.txt\", dt: 0.4 s)`");
            return None;
        };
        match n.name.as_str() {
            "ethucy" => self.ethucy_source(v, args),
            "hermes" => self.hermes_source(v, args),
            "file" => self.file_source(v, args),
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

    /// `ethucy(scene: S, file: F)` (the call `v` with arguments `args`): a known ETH/UCY
    /// scene and its recording (by default the scene's own), which must be in the data
    /// directory.
    fn ethucy_source(&mut self, v: &Value, args: &[Arg]) -> Option<DatasetSource> {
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

    /// `hermes("FILE")` (the call `v` with arguments `args`): a HERMES recording in the data
    /// directory.
    fn hermes_source(&mut self, v: &Value, args: &[Arg]) -> Option<DatasetSource> {
        let b = self.bind(v, "hermes", args, &["file"], 1)?;
        let file = self.string(b[0]?, "`file`")?;
        let rel = format!("hermes/{file}.txt");
        self.data_file(v, &rel)?;
        Some(DatasetSource::Hermes { file })
    }

    /// `file("PATH", dt: T, unit: U)` (the call `v` with arguments `args`): a generic
    /// `frame id x y` file, relative to the scenario file.
    fn file_source(&mut self, v: &Value, args: &[Arg]) -> Option<DatasetSource> {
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
}
