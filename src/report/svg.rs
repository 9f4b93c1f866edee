//! Replay pictures: a still SVG (walls, goal and its tolerance, the robot's path with time
//! ticks, pedestrian paths faded by their distance to the robot, robot and pedestrians at
//! chosen times with the planned trajectory, the forecast's mean paths and 1- and 2-sigma
//! ellipses of the nearest pedestrians, the collision mark, a legend and a scale bar) and
//! an animated SVG (SMIL: robot, pedestrians and the current plan move in simulated time,
//! with a clock bar; a viewer without animation shows the start).

use std::collections::BTreeMap;
use std::fmt::Write;

use nalgebra::Vector2;

use super::escape_xml;
use crate::scenario::CollisionWith;
use crate::scenario::{Obstacle, World, WorldShape};
use crate::sim::Trace;
use crate::sim::episode::ellipse_axes;

/// Settings of the still picture.
#[derive(Debug, Clone)]
pub struct PictureSettings {
    /// Control steps at which the robot, the pedestrians, the plan and the forecast are drawn.
    pub steps: Vec<usize>,
    /// Forecast ellipses for at most this many pedestrians per snapshot, the nearest to the
    /// robot (0: none). Default 8, the planner's default `max_pedestrians`.
    pub ellipses: usize,
}

impl Default for PictureSettings {
    fn default() -> Self {
        PictureSettings {
            steps: vec![0],
            ellipses: 8,
        }
    }
}

/// Space at the top of a picture for its legend, pixels.
const LEGEND_H: f64 = 58.0;

/// Width of one of the legend's three columns, pixels: the sample (34 px) and the longest
/// label, "pedestrian path (faded: far from the robot)", 43 characters at the legend's 11 px,
/// about 6.2 px a character in DejaVu Sans. A picture is at least three columns wide, so the
/// labels of a narrow scene (a 3 m corridor drawn upright) no longer run into each other.
const LEGEND_COL_W: f64 = 310.0;
/// Pedestrian paths fade out with their smallest distance to the robot's path: full
/// opacity next to it, the floor from this distance on (m).
const FADE_DISTANCE_M: f64 = 5.0;

struct View {
    xmin: f64,
    ymax: f64,
    scale: f64,
    margin: f64,
    width: f64,
    height: f64,
}

impl View {
    fn new(points: &[Vector2<f64>]) -> View {
        let (mut xmin, mut xmax, mut ymin, mut ymax) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in points {
            if p.x.is_finite() && p.y.is_finite() {
                xmin = xmin.min(p.x);
                xmax = xmax.max(p.x);
                ymin = ymin.min(p.y);
                ymax = ymax.max(p.y);
            }
        }
        if xmin > xmax {
            (xmin, xmax, ymin, ymax) = (0.0, 1.0, 0.0, 1.0);
        }
        let pad = 0.5;
        let (xmin, xmax, ymin, ymax) = (xmin - pad, xmax + pad, ymin - pad, ymax + pad);
        let scale = (900.0 / (xmax - xmin))
            .min(600.0 / (ymax - ymin))
            .clamp(5.0, 200.0);
        let margin = 10.0;
        View {
            xmin,
            ymax,
            scale,
            margin,
            width: ((xmax - xmin) * scale + 2.0 * margin).max(3.0 * LEGEND_COL_W + 2.0 * margin),
            height: (ymax - ymin) * scale + 2.0 * margin + 20.0 + LEGEND_H,
        }
    }
    fn x(&self, x: f64) -> f64 {
        (x - self.xmin) * self.scale + self.margin
    }
    fn y(&self, y: f64) -> f64 {
        (self.ymax - y) * self.scale + self.margin + LEGEND_H
    }
    fn r(&self, r: f64) -> f64 {
        r * self.scale
    }
}

fn world_points(world: &World, out: &mut Vec<Vector2<f64>>) {
    match &world.shape {
        WorldShape::Corridor { length_m, width_m } => {
            out.push(Vector2::new(0.0, -width_m / 2.0));
            out.push(Vector2::new(*length_m, width_m / 2.0));
        }
        WorldShape::Room { vertices } => {
            out.extend(vertices.iter().map(|v| Vector2::new(v[0], v[1])))
        }
        WorldShape::Open => {}
    }
    for o in &world.obstacles {
        match o {
            Obstacle::Segment { a, b } => {
                out.push(Vector2::new(a[0], a[1]));
                out.push(Vector2::new(b[0], b[1]));
            }
            Obstacle::Polygon { vertices } => {
                out.extend(vertices.iter().map(|v| Vector2::new(v[0], v[1])))
            }
        }
    }
}

fn view_of(world: &World, t: &Trace) -> View {
    let mut pts: Vec<Vector2<f64>> = t.robot.iter().map(|x| Vector2::new(x[0], x[1])).collect();
    pts.extend(t.pedestrians.iter().flatten().map(|(_, p, _)| *p));
    pts.push(Vector2::new(t.goal[0], t.goal[1]));
    world_points(world, &mut pts);
    View::new(&pts)
}

fn draw_world(o: &mut String, v: &View, world: &World) {
    let line = |o: &mut String, a: [f64; 2], b: [f64; 2]| {
        let _ = writeln!(
            o,
            "<line x1=\"{:.1}\" y1=\"{:.1}\" x2=\"{:.1}\" y2=\"{:.1}\" stroke=\"#333\" stroke-width=\"3\"/>",
            v.x(a[0]),
            v.y(a[1]),
            v.x(b[0]),
            v.y(b[1])
        );
    };
    match &world.shape {
        WorldShape::Corridor { length_m, width_m } => {
            let h = width_m / 2.0;
            line(o, [0.0, h], [*length_m, h]);
            line(o, [0.0, -h], [*length_m, -h]);
        }
        WorldShape::Room { vertices } => {
            for i in 0..vertices.len() {
                line(o, vertices[i], vertices[(i + 1) % vertices.len()]);
            }
        }
        WorldShape::Open => {}
    }
    for ob in &world.obstacles {
        match ob {
            Obstacle::Segment { a, b } => line(o, *a, *b),
            Obstacle::Polygon { vertices } => {
                let pts: Vec<String> = vertices
                    .iter()
                    .map(|p| format!("{:.1},{:.1}", v.x(p[0]), v.y(p[1])))
                    .collect();
                let _ = writeln!(o, "<polygon points=\"{}\" fill=\"#999\"/>", pts.join(" "));
            }
        }
    }
}

fn polyline(v: &View, pts: &[Vector2<f64>]) -> String {
    pts.iter()
        .map(|p| format!("{:.1},{:.1}", v.x(p.x), v.y(p.y)))
        .collect::<Vec<_>>()
        .join(" ")
}

fn ped_paths(t: &Trace) -> BTreeMap<u64, Vec<Vector2<f64>>> {
    let mut m: BTreeMap<u64, Vec<Vector2<f64>>> = BTreeMap::new();
    for step in &t.pedestrians {
        for (id, p, _) in step {
            m.entry(*id).or_default().push(*p);
        }
    }
    m
}

const PED_COLOURS: [&str; 6] = [
    "#1f77b4", "#2ca02c", "#9467bd", "#8c564b", "#e377c2", "#17becf",
];

fn header(v: &View) -> String {
    format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0}\" height=\"{:.0}\" font-family=\"DejaVu Sans, sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
        v.width, v.height
    )
}

fn robot_and_pedestrian_sample() -> String {
    "<circle cx=\"6\" cy=\"0\" r=\"6\" fill=\"#d62728\" fill-opacity=\"0.3\" stroke=\"#d62728\"/><circle cx=\"20\" cy=\"0\" r=\"4\" fill=\"#1f77b4\" fill-opacity=\"0.6\"/>".to_string()
}

fn goal_sample() -> String {
    "<circle cx=\"14\" cy=\"0\" r=\"6\" fill=\"#2ca02c\" fill-opacity=\"0.15\" stroke=\"#2ca02c\" stroke-dasharray=\"3 2\"/>".to_string()
}

/// What the still picture draws.
fn still_legend(ellipses: usize) -> Vec<(&'static str, String)> {
    vec![
        (
            "robot path (dots every 1 s)",
            line_sample("#d62728", "", 2.0, 1.0),
        ),
        ("planned trajectory", line_sample("#ff7f0e", "", 1.5, 1.0)),
        (
            "pedestrian path (faded: far from the robot)",
            line_sample("#1f77b4", "", 1.5, 0.5),
        ),
        ("forecast mean", line_sample("#1f77b4", "4 3", 1.0, 1.0)),
        (
            if ellipses > 0 {
                "1 and 2 sigma (nearest pedestrians)"
            } else {
                "ellipses off"
            },
            "<ellipse cx=\"14\" cy=\"0\" rx=\"12\" ry=\"5\" fill=\"none\" stroke=\"#1f77b4\"/>"
                .to_string(),
        ),
        (
            "robot / pedestrian at a snapshot",
            robot_and_pedestrian_sample(),
        ),
        ("goal and its tolerance", goal_sample()),
        ("collision", cross(14.0, 0.0, 6.0)),
    ]
}

/// What the animation draws.
fn animation_legend() -> Vec<(&'static str, String)> {
    vec![
        ("robot / pedestrian now", robot_and_pedestrian_sample()),
        ("current plan", line_sample("#ff7f0e", "", 1.5, 1.0)),
        ("goal and its tolerance", goal_sample()),
        ("collision (from its time on)", cross(14.0, 0.0, 6.0)),
    ]
}

/// The legend (top, three columns) and a scale bar (bottom right).
fn draw_legend(o: &mut String, v: &View, items: &[(&str, String)]) {
    let col_w = (v.width - 2.0 * v.margin) / 3.0;
    for (i, (label, sample)) in items.iter().enumerate() {
        let x = v.margin + (i % 3) as f64 * col_w;
        let y = 14.0 + (i / 3) as f64 * 17.0;
        let _ = writeln!(
            o,
            "<g transform=\"translate({x:.1} {y:.1})\">{sample}<text x=\"34\" y=\"4\" font-size=\"11\">{label}</text></g>"
        );
    }
    let metres = [0.5, 1.0, 2.0, 5.0, 10.0, 20.0]
        .into_iter()
        .find(|m| m * v.scale >= 50.0)
        .unwrap_or(50.0);
    let (x1, y) = (v.width - v.margin, v.height - 10.0);
    let x0 = x1 - metres * v.scale;
    let _ = writeln!(
        o,
        "<line x1=\"{x0:.1}\" y1=\"{y:.1}\" x2=\"{x1:.1}\" y2=\"{y:.1}\" stroke=\"black\" stroke-width=\"2\"/><line x1=\"{x0:.1}\" y1=\"{:.1}\" x2=\"{x0:.1}\" y2=\"{y:.1}\" stroke=\"black\"/><line x1=\"{x1:.1}\" y1=\"{:.1}\" x2=\"{x1:.1}\" y2=\"{y:.1}\" stroke=\"black\"/><text x=\"{:.1}\" y=\"{:.1}\" text-anchor=\"middle\">{metres} m</text>",
        y - 5.0,
        y - 5.0,
        0.5 * (x0 + x1),
        y - 7.0
    );
}

fn line_sample(colour: &str, dash: &str, width: f64, opacity: f64) -> String {
    format!(
        "<line x1=\"0\" y1=\"0\" x2=\"28\" y2=\"0\" stroke=\"{colour}\" stroke-width=\"{width}\" stroke-opacity=\"{opacity}\" stroke-dasharray=\"{dash}\"/>"
    )
}

fn cross(x: f64, y: f64, r: f64) -> String {
    format!(
        "<path d=\"M{:.1} {:.1} L{:.1} {:.1} M{:.1} {:.1} L{:.1} {:.1}\" stroke=\"black\" stroke-width=\"3\"/>",
        x - r,
        y - r,
        x + r,
        y + r,
        x - r,
        y + r,
        x + r,
        y - r
    )
}

fn draw_goal(o: &mut String, v: &View, t: &Trace) {
    let _ = writeln!(
        o,
        "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{:.1}\" fill=\"#2ca02c\" fill-opacity=\"0.15\" stroke=\"#2ca02c\" stroke-dasharray=\"3 2\"/><circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"2\" fill=\"#2ca02c\"/><text x=\"{:.1}\" y=\"{:.1}\">goal</text>",
        v.x(t.goal[0]),
        v.y(t.goal[1]),
        v.r(t.goal_tolerance_m).max(3.0),
        v.x(t.goal[0]),
        v.y(t.goal[1]),
        v.x(t.goal[0]) + v.r(t.goal_tolerance_m).max(3.0) + 3.0,
        v.y(t.goal[1]) + 4.0
    );
}

/// The robot's path with a dot every second and a label every 5 s.
fn draw_robot_path(o: &mut String, v: &View, t: &Trace) {
    let robot: Vec<Vector2<f64>> = t.robot.iter().map(|x| Vector2::new(x[0], x[1])).collect();
    let _ = writeln!(
        o,
        "<polyline points=\"{}\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"2\"/>",
        polyline(v, &robot)
    );
    let per_s = (1.0 / t.dt_s).round().max(1.0) as usize;
    for (k, p) in robot.iter().enumerate().step_by(per_s) {
        let sec = (k as f64 * t.dt_s).round() as i64;
        let _ = write!(
            o,
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"2.5\" fill=\"#d62728\"/>",
            v.x(p.x),
            v.y(p.y)
        );
        if sec % 5 == 0 && k > 0 {
            let _ = write!(
                o,
                "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\" fill=\"#d62728\">{sec} s</text>",
                v.x(p.x) + 4.0,
                v.y(p.y) + 12.0
            );
        }
    }
    o.push('\n');
}

/// Each pedestrian's path, its opacity falling with its smallest distance to the robot.
fn draw_ped_paths(o: &mut String, v: &View, t: &Trace, colour_of: &BTreeMap<u64, &str>) {
    let robot: Vec<Vector2<f64>> = t.robot.iter().map(|x| Vector2::new(x[0], x[1])).collect();
    for (id, path) in ped_paths(t) {
        let d = path
            .iter()
            .flat_map(|p| robot.iter().map(move |r| (p - r).norm()))
            .fold(f64::INFINITY, f64::min);
        let opacity = (0.7 * (1.0 - d / FADE_DISTANCE_M)).clamp(0.12, 0.7);
        let _ = writeln!(
            o,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-opacity=\"{opacity:.2}\" stroke-width=\"1.5\"/>",
            polyline(v, &path),
            colour_of.get(&id).copied().unwrap_or("#555")
        );
    }
}

fn draw_contact(o: &mut String, v: &View, t: &Trace) {
    let Some(c) = t.contact else { return };
    let what = match c.with {
        CollisionWith::Wall => "wall".to_string(),
        CollisionWith::Pedestrian => format!(
            "pedestrian, {}-caused",
            match c.by {
                crate::scenario::CollisionBy::Robot => "robot",
                crate::scenario::CollisionBy::Pedestrian => "pedestrian",
            }
        ),
    };
    let (x, y) = (v.x(c.robot.x), v.y(c.robot.y));
    o.push_str(&cross(x, y, 7.0));
    let _ = writeln!(
        o,
        "<text x=\"{:.1}\" y=\"{:.1}\" font-weight=\"bold\">collision ({what}) by t = {:.1} s</text>",
        x + 9.0,
        y - 9.0,
        c.time_s
    );
}

/// The still picture, with snapshots at the chosen control steps.
pub fn replay_svg(world: &World, t: &Trace, title: &str, settings: &PictureSettings) -> String {
    let v = view_of(world, t);
    let mut o = header(&v);
    let _ = writeln!(
        o,
        "<text x=\"{:.1}\" y=\"{:.1}\">{} ({:.1} s)</text>",
        v.margin,
        v.height - 6.0,
        escape_xml(title),
        t.robot.len().saturating_sub(1) as f64 * t.dt_s
    );
    draw_legend(&mut o, &v, &still_legend(settings.ellipses));
    draw_world(&mut o, &v, world);
    let colour_of: BTreeMap<u64, &str> = ped_paths(t)
        .keys()
        .enumerate()
        .map(|(i, id)| (*id, PED_COLOURS[i % PED_COLOURS.len()]))
        .collect();
    draw_ped_paths(&mut o, &v, t, &colour_of);
    draw_goal(&mut o, &v, t);
    draw_robot_path(&mut o, &v, t);
    for (n, &k) in settings.steps.iter().enumerate() {
        // Alternate labels above and below the disc, so close snapshots stay legible.
        draw_snapshot(
            &mut o,
            &v,
            t,
            (k, n % 2 == 1),
            settings.ellipses,
            &colour_of,
        );
    }
    draw_contact(&mut o, &v, t);
    o.push_str("</svg>\n");
    o
}

/// Robot, pedestrians, plan and forecast at control step `k`.
fn draw_snapshot(
    o: &mut String,
    v: &View,
    t: &Trace,
    (k, label_below): (usize, bool),
    ellipses: usize,
    colour_of: &BTreeMap<u64, &str>,
) {
    let Some(x) = t.robot.get(k) else { return };
    let robot = Vector2::new(x[0], x[1]);
    let r_px = v.r(t.robot_radius_m);
    let label_y = if label_below {
        v.y(x[1]) + r_px + 12.0
    } else {
        v.y(x[1]) - r_px - 3.0
    };
    let _ = writeln!(
        o,
        "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{:.1}\" fill=\"#d62728\" fill-opacity=\"0.3\" stroke=\"#d62728\"/><text x=\"{:.1}\" y=\"{:.1}\">t={:.1}s</text>",
        v.x(x[0]),
        v.y(x[1]),
        r_px,
        v.x(x[0]) - r_px,
        label_y,
        k as f64 * t.dt_s
    );
    if let Some(peds) = t.pedestrians.get(k) {
        for (id, p, r) in peds {
            let _ = writeln!(
                o,
                "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{:.1}\" fill=\"{}\" fill-opacity=\"0.6\"/>",
                v.x(p.x),
                v.y(p.y),
                v.r(*r),
                colour_of.get(id).copied().unwrap_or("#555")
            );
        }
    }
    if let Some(f) = t.forecasts.get(k) {
        draw_forecast(o, v, f, robot, ellipses, colour_of);
    }
    if let Some(plan) = t.plans.get(k) {
        let pts: Vec<Vector2<f64>> = plan.iter().map(|x| Vector2::new(x[0], x[1])).collect();
        let _ = writeln!(
            o,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"#ff7f0e\" stroke-width=\"1.5\"/>",
            polyline(v, &pts)
        );
    }
}

/// Forecast means of every pedestrian; ellipses for the `ellipses` nearest to the robot.
fn draw_forecast(
    o: &mut String,
    v: &View,
    f: &crate::predict::Forecast,
    robot: Vector2<f64>,
    ellipses: usize,
    colour_of: &BTreeMap<u64, &str>,
) {
    if f.steps == 0 {
        return;
    }
    let mut by_distance: Vec<(f64, usize)> = (0..f.num_pedestrians())
        .map(|i| ((f.mean_at(i, 0) - robot).norm(), i))
        .collect();
    by_distance.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (rank, &(_, i)) in by_distance.iter().enumerate() {
        let colour = colour_of.get(&f.ids[i]).copied().unwrap_or("#555");
        let means: Vec<Vector2<f64>> = (0..f.steps).map(|s| f.mean_at(i, s)).collect();
        let _ = writeln!(
            o,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-dasharray=\"4 3\"/>",
            polyline(v, &means)
        );
        if rank >= ellipses {
            continue;
        }
        for s in 0..f.steps {
            let m = f.mean_at(i, s);
            let (a, b, ang) = ellipse_axes(&f.cov_at(i, s));
            for (sigma, op) in [(1.0, 0.5), (2.0, 0.25)] {
                let _ = writeln!(
                    o,
                    "<ellipse cx=\"0\" cy=\"0\" rx=\"{:.2}\" ry=\"{:.2}\" transform=\"translate({:.1} {:.1}) rotate({:.1})\" fill=\"none\" stroke=\"{colour}\" stroke-opacity=\"{op}\"/>",
                    v.r(a * sigma).max(0.5),
                    v.r(b * sigma).max(0.5),
                    v.x(m.x),
                    v.y(m.y),
                    -ang.to_degrees()
                );
            }
        }
    }
}

/// The animation (SMIL), one frame per control step, looping.
pub fn replay_animation_svg(world: &World, t: &Trace, title: &str) -> String {
    let v = view_of(world, t);
    let frames = t.robot.len().max(1);
    let dur = frames as f64 * t.dt_s;
    let mut o = header(&v);
    let _ = writeln!(
        o,
        "<text x=\"{:.1}\" y=\"{:.1}\">{} ({:.1} s, looping)</text>",
        v.margin,
        v.height - 6.0,
        escape_xml(title),
        dur
    );
    draw_legend(&mut o, &v, &animation_legend());
    draw_world(&mut o, &v, world);
    draw_goal(&mut o, &v, t);
    draw_clock(&mut o, &v, frames, dur);
    animate_pedestrians(&mut o, &v, t, frames, dur);
    animate_plan(&mut o, &v, t, frames, dur);
    animate_robot(&mut o, &v, t, dur);
    if let Some(c) = t.contact {
        // The collision mark appears at its frame.
        let frame = ((c.time_s / t.dt_s).round() as usize).min(frames - 1);
        let vis: Vec<&str> = (0..frames)
            .map(|k| if k >= frame { "1" } else { "0" })
            .collect();
        let _ = writeln!(
            o,
            "<g opacity=\"0\">{}",
            cross(v.x(c.robot.x), v.y(c.robot.y), 7.0)
        );
        let _ = writeln!(
            o,
            "  <animate attributeName=\"opacity\" values=\"{}\" dur=\"{dur:.2}s\" calcMode=\"discrete\" repeatCount=\"indefinite\"/></g>",
            vis.join(";")
        );
    }
    o.push_str("</svg>\n");
    o
}

/// A discrete, looping SMIL animation of `attr` through `values` over `dur` seconds.
fn animate(o: &mut String, attr: &str, values: &[String], dur: f64) {
    let _ = writeln!(
        o,
        "  <animate attributeName=\"{attr}\" values=\"{}\" dur=\"{dur:.2}s\" calcMode=\"discrete\" repeatCount=\"indefinite\"/>",
        values.join(";")
    );
}

/// Each pedestrian's disc, moving frame by frame (hidden in frames where it is absent).
fn animate_pedestrians(o: &mut String, v: &View, t: &Trace, frames: usize, dur: f64) {
    let ids: Vec<u64> = ped_paths(t).keys().copied().collect();
    for (i, id) in ids.iter().enumerate() {
        let mut cx = Vec::with_capacity(frames);
        let mut cy = Vec::with_capacity(frames);
        let mut op = Vec::with_capacity(frames);
        let mut radius = 0.15;
        let mut last = Vector2::zeros();
        for step in &t.pedestrians {
            match step.iter().find(|(pid, _, _)| pid == id) {
                Some((_, p, r)) => {
                    last = *p;
                    radius = *r;
                    op.push("0.7".to_string());
                }
                None => op.push("0".to_string()),
            }
            cx.push(format!("{:.1}", v.x(last.x)));
            cy.push(format!("{:.1}", v.y(last.y)));
        }
        // Static attributes: what a viewer without animation shows (the first frame).
        let _ = writeln!(
            o,
            "<circle cx=\"{}\" cy=\"{}\" r=\"{:.1}\" fill=\"{}\" opacity=\"{}\">",
            cx[0],
            cy[0],
            v.r(radius),
            PED_COLOURS[i % PED_COLOURS.len()],
            op[0]
        );
        animate(o, "cx", &cx, dur);
        animate(o, "cy", &cy, dur);
        animate(o, "opacity", &op, dur);
        o.push_str("</circle>\n");
    }
}

/// The plan of the current step (the last one held after the episode's end).
fn animate_plan(o: &mut String, v: &View, t: &Trace, frames: usize, dur: f64) {
    if t.plans.is_empty() {
        return;
    }
    let mut pts: Vec<String> = t
        .plans
        .iter()
        .map(|p| {
            let ps: Vec<Vector2<f64>> = p.iter().map(|x| Vector2::new(x[0], x[1])).collect();
            polyline(v, &ps)
        })
        .collect();
    while pts.len() < frames {
        pts.push(pts.last().cloned().unwrap_or_default());
    }
    o.push_str("<polyline fill=\"none\" stroke=\"#ff7f0e\" stroke-width=\"1.5\">\n");
    animate(o, "points", &pts, dur);
    o.push_str("</polyline>\n");
}

/// The robot's disc, at its first position when the viewer does not animate.
fn animate_robot(o: &mut String, v: &View, t: &Trace, dur: f64) {
    let cx: Vec<String> = t
        .robot
        .iter()
        .map(|x| format!("{:.1}", v.x(x[0])))
        .collect();
    let cy: Vec<String> = t
        .robot
        .iter()
        .map(|x| format!("{:.1}", v.y(x[1])))
        .collect();
    let _ = writeln!(
        o,
        "<circle cx=\"{}\" cy=\"{}\" r=\"{:.1}\" fill=\"#d62728\" fill-opacity=\"0.5\" stroke=\"#d62728\">",
        cx.first().map_or("0", String::as_str),
        cy.first().map_or("0", String::as_str),
        v.r(t.robot_radius_m)
    );
    animate(o, "cx", &cx, dur);
    animate(o, "cy", &cy, dur);
    o.push_str("</circle>\n");
}

/// A clock for the animation: a bar filling from 0 s to the episode's end.
fn draw_clock(o: &mut String, v: &View, frames: usize, dur: f64) {
    // The legend's free third row: clear of the title and the scale bar at the bottom.
    let (x0, y, w) = (
        v.margin + 34.0,
        44.0,
        (v.width - 2.0 * v.margin - 100.0).max(60.0),
    );
    let widths: Vec<String> = (0..frames)
        .map(|k| format!("{:.1}", w * (k + 1) as f64 / frames as f64))
        .collect();
    let _ = writeln!(
        o,
        "<rect x=\"{x0:.1}\" y=\"{:.1}\" width=\"{w:.1}\" height=\"8\" fill=\"none\" stroke=\"#999\"/><rect x=\"{x0:.1}\" y=\"{:.1}\" width=\"{}\" height=\"8\" fill=\"#999\">\n  <animate attributeName=\"width\" values=\"{}\" dur=\"{dur:.2}s\" calcMode=\"discrete\" repeatCount=\"indefinite\"/></rect><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\">0 s</text><text x=\"{:.1}\" y=\"{:.1}\" font-size=\"10\">{dur:.1} s</text>",
        y,
        y,
        widths[0],
        widths.join(";"),
        x0 - 22.0,
        y + 8.0,
        x0 + w + 4.0,
        y + 8.0
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3 m corridor drawn upright is about 200 px wide at its scale; its picture was 560 px
    /// wide and the legend's labels ran into each other (the longest needs about 300 px).
    #[test]
    fn a_narrow_scene_is_drawn_wide_enough_for_the_legend() {
        let v = View::new(&[Vector2::new(0.0, 0.0), Vector2::new(3.0, 10.0)]);
        let longest = still_legend(8)
            .iter()
            .map(|(label, _)| label.len())
            .max()
            .expect("a legend");
        let needed = 34.0 + 6.2 * longest as f64;
        assert!(LEGEND_COL_W >= needed, "{needed}");
        assert!((v.width - 2.0 * v.margin) / 3.0 >= needed, "{}", v.width);
    }
}
