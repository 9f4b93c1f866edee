//! The world (corridor, room, obstacles, time step and limit), polygons, and where the
//! robot, its goal and scripted pedestrians may stand.

use super::*;

impl<'a> Checker<'a> {
    /// Geometry: the robot fits the corridor, fixed pedestrian places, start and goal lie in
    /// free space, and the goal is not reached at the start.
    pub(super) fn placement(
        &mut self,
        f: &Fields<'_>,
        w: &World,
        r: &Robot,
        pedestrians: &[PedestrianSpec],
    ) {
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
        self.pedestrian_places(f, w, pedestrians);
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

    /// Scripted pedestrians: a fixed waypoint must not lie in a wall or obstacle (in a corridor,
    /// beyond its ends is allowed: people walk in and out there), and a fixed start time must
    /// fall before the time limit.
    pub(super) fn pedestrian_places(
        &mut self,
        f: &Fields<'_>,
        w: &World,
        pedestrians: &[PedestrianSpec],
    ) {
        // the first scripted pedestrian of each name (a hash index: files hold tens of thousands)
        let mut scripted = std::collections::HashMap::new();
        for p in pedestrians {
            if let PedestrianSpec::Scripted(s) = p {
                scripted.entry(s.name.as_str()).or_insert(s);
            }
        }
        for e in f.all("pedestrian") {
            let (Some(label), Some(b)) = (e.label(), e.block.as_ref()) else {
                continue;
            };
            let Some(sp) = scripted.get(label).copied() else {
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

    pub(super) fn world(&mut self, e: &Entry, b: &Block) -> Option<World> {
        let f = self.fields(&b.entries, WORLD, "`world`");
        let shape = self.world_shape(&f, e);
        let mut obstacles = Vec::new();
        for o in f.all("obstacle") {
            if let Some(v) = self.single(o)
                && let Some(ob) = self.obstacle(v)
            {
                obstacles.push(ob);
            }
        }
        let dt = self.get(&f, "dt", defaults::DT_S, |c, v| {
            c.scalar(v, units::TIME, Range::Positive, "`dt`")
                .and_then(|x| c.at_most(v, x, MAX_DT_S, "`dt`", "s"))
        });
        let tl = self.get(&f, "time_limit", defaults::TIME_LIMIT_S, |c, v| {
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

    /// The world's one shape: `corridor { ... }`, `room [...]` or `open`.
    fn world_shape(&mut self, f: &Fields<'_>, e: &Entry) -> Option<WorldShape> {
        let shapes: Vec<&Entry> = ["corridor", "room", "open"]
            .iter()
            .filter_map(|k| f.one(k))
            .collect();
        match shapes.len() {
            0 => {
                self.err_hint(
                    Code::Missing,
                    e.key.span,
                    "`world` needs a shape",
                    "add `corridor { length 10 m  width 3 m }`, `room [(0 m, 0 m), ...]` or `open`",
                );
                None
            }
            1 => {
                let s = shapes[0];
                match s.key.name.as_str() {
                    "corridor" => self.block(s).and_then(|cb| self.corridor(s, cb)),
                    "room" => self
                        .single(s)
                        .and_then(|v| self.polygon(v, "`room`"))
                        .map(|vertices| WorldShape::Room { vertices }),
                    _ => self.open_world(s),
                }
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
                None
            }
        }
    }

    fn corridor(&mut self, s: &Entry, cb: &Block) -> Option<WorldShape> {
        let cf = self.fields(&cb.entries, CORRIDOR, "`corridor`");
        let l = match cf.one("length") {
            Some(x) => self
                .single(x)
                .and_then(|v| self.scalar(v, units::LENGTH, Range::Positive, "`length`")),
            None => {
                self.missing(s.key.span, "length", "`corridor`", "12 m");
                None
            }
        };
        let w = match cf.one("width") {
            Some(x) => self
                .single(x)
                .and_then(|v| self.scalar(v, units::LENGTH, Range::Positive, "`width`")),
            None => {
                self.missing(s.key.span, "width", "`corridor`", "3 m");
                None
            }
        };
        Some(WorldShape::Corridor {
            length_m: l?,
            width_m: w?,
        })
    }

    /// `open`: no value, no block.
    fn open_world(&mut self, s: &Entry) -> Option<WorldShape> {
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

    /// `segment((x, y), (x, y))` or `polygon([(x, y), ...])`.
    fn obstacle(&mut self, v: &Value) -> Option<Obstacle> {
        match &v.kind {
            ValueKind::Call {
                name: Some(n),
                args,
            } if n.name == "segment" => {
                let bd = self.bind(v, "segment", args, &["a", "b"], 2)?;
                let a = self.fixed_point(bd[0]?, "a segment end");
                let b2 = self.fixed_point(bd[1]?, "a segment end");
                Some(Obstacle::Segment { a: a?, b: b2? })
            }
            ValueKind::Call {
                name: Some(n),
                args,
            } if n.name == "polygon" => {
                let bd = self.bind(v, "polygon", args, &["vertices"], 1)?;
                let vertices = self.polygon(bd[0]?, "a polygon")?;
                Some(Obstacle::Polygon { vertices })
            }
            _ => {
                self.err_hint(
                    Code::UnknownName,
                    v.span,
                    "unknown obstacle",
                    "write `segment((x, y), (x, y))` or `polygon([(x, y), ...])`",
                );
                None
            }
        }
    }

    pub(super) fn polygon(&mut self, v: &Value, what: &str) -> Option<Vec<[f64; 2]>> {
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
}

pub(super) fn inside(poly: &[[f64; 2]], p: [f64; 2]) -> bool {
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

/// A point whose coordinates are both fixed.
pub(super) fn fixed_point(x: &Dist, y: &Dist) -> Option<[f64; 2]> {
    match (x, y) {
        (Dist::Fixed { value: a }, Dist::Fixed { value: b }) => Some([*a, *b]),
        _ => None,
    }
}

/// Where a pedestrian's waypoint may not be: in a corridor's wall (the ends are open), outside
/// a room, inside an obstacle.
pub(super) fn waypoint_problem(w: &World, p: [f64; 2]) -> Option<String> {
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

pub(super) fn place_problem(w: &World, g: [f64; 2], what: &str) -> Option<String> {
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

pub(super) fn signed_area(p: &[[f64; 2]]) -> f64 {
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
pub(super) fn self_intersection(p: &[[f64; 2]]) -> Option<(usize, usize)> {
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
