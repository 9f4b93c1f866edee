//! Replay pictures: a still SVG (robot path, pedestrian paths, robot and pedestrians at
//! chosen times with the forecast's mean paths and 1- and 2-sigma ellipses) and an animated
//! SVG (SMIL: robot, pedestrians and the current plan move in simulated time).

use std::collections::BTreeMap;
use std::fmt::Write;

use nalgebra::Vector2;

use super::escape_xml;
use crate::scenario::{Obstacle, World, WorldShape};
use crate::sim::Trace;
use crate::sim::episode::ellipse_axes;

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
            width: (xmax - xmin) * scale + 2.0 * margin,
            height: (ymax - ymin) * scale + 2.0 * margin + 20.0,
        }
    }
    fn x(&self, x: f64) -> f64 {
        (x - self.xmin) * self.scale + self.margin
    }
    fn y(&self, y: f64) -> f64 {
        (self.ymax - y) * self.scale + self.margin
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

/// The still picture, with snapshots at the given control steps.
pub fn replay_svg(world: &World, t: &Trace, title: &str, steps: &[usize]) -> String {
    let v = view_of(world, t);
    let mut o = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0}\" height=\"{:.0}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
        v.width, v.height
    );
    let _ = writeln!(
        o,
        "<text x=\"{:.1}\" y=\"{:.1}\">{}</text>",
        v.margin,
        v.height - 6.0,
        escape_xml(title)
    );
    draw_world(&mut o, &v, world);
    let paths = ped_paths(t);
    for (i, (_, path)) in paths.iter().enumerate() {
        let _ = writeln!(
            o,
            "<polyline points=\"{}\" fill=\"none\" stroke=\"{}\" stroke-opacity=\"0.35\" stroke-width=\"1.5\"/>",
            polyline(&v, path),
            PED_COLOURS[i % PED_COLOURS.len()]
        );
    }
    let robot: Vec<Vector2<f64>> = t.robot.iter().map(|x| Vector2::new(x[0], x[1])).collect();
    let _ = writeln!(
        o,
        "<polyline points=\"{}\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"2\"/>",
        polyline(&v, &robot)
    );
    let _ = writeln!(
        o,
        "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"5\" fill=\"none\" stroke=\"#d62728\" stroke-width=\"2\"/><text x=\"{:.1}\" y=\"{:.1}\">goal</text>",
        v.x(t.goal[0]),
        v.y(t.goal[1]),
        v.x(t.goal[0]) + 7.0,
        v.y(t.goal[1]) - 7.0
    );
    let colour_of: BTreeMap<u64, &str> = paths
        .keys()
        .enumerate()
        .map(|(i, id)| (*id, PED_COLOURS[i % PED_COLOURS.len()]))
        .collect();
    for &k in steps {
        let Some(x) = t.robot.get(k) else { continue };
        let _ = writeln!(
            o,
            "<circle cx=\"{:.1}\" cy=\"{:.1}\" r=\"{:.1}\" fill=\"#d62728\" fill-opacity=\"0.3\" stroke=\"#d62728\"/><text x=\"{:.1}\" y=\"{:.1}\">t={:.1}s</text>",
            v.x(x[0]),
            v.y(x[1]),
            v.r(t.robot_radius_m),
            v.x(x[0]),
            v.y(x[1]) - v.r(t.robot_radius_m) - 3.0,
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
            for i in 0..f.num_pedestrians() {
                let colour = colour_of.get(&f.ids[i]).copied().unwrap_or("#555");
                let means: Vec<Vector2<f64>> = (0..f.steps).map(|s| f.mean_at(i, s)).collect();
                let _ = writeln!(
                    o,
                    "<polyline points=\"{}\" fill=\"none\" stroke=\"{colour}\" stroke-dasharray=\"4 3\"/>",
                    polyline(&v, &means)
                );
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
        if let Some(plan) = t.plans.get(k) {
            let pts: Vec<Vector2<f64>> = plan.iter().map(|x| Vector2::new(x[0], x[1])).collect();
            let _ = writeln!(
                o,
                "<polyline points=\"{}\" fill=\"none\" stroke=\"#ff7f0e\" stroke-width=\"1.5\"/>",
                polyline(&v, &pts)
            );
        }
    }
    o.push_str("</svg>\n");
    o
}

/// The animation (SMIL), one frame per control step, looping.
pub fn replay_animation_svg(world: &World, t: &Trace, title: &str) -> String {
    let v = view_of(world, t);
    let frames = t.robot.len().max(1);
    let dur = frames as f64 * t.dt_s;
    let mut o = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{:.0}\" height=\"{:.0}\" font-family=\"sans-serif\" font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
        v.width, v.height
    );
    let _ = writeln!(
        o,
        "<text x=\"{:.1}\" y=\"{:.1}\">{} ({:.1} s, looping)</text>",
        v.margin,
        v.height - 6.0,
        escape_xml(title),
        dur
    );
    draw_world(&mut o, &v, world);
    let anim = |o: &mut String, attr: &str, values: &[String]| {
        let _ = writeln!(
            o,
            "  <animate attributeName=\"{attr}\" values=\"{}\" dur=\"{dur:.2}s\" calcMode=\"discrete\" repeatCount=\"indefinite\"/>",
            values.join(";")
        );
    };
    // Pedestrians.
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
        let _ = writeln!(
            o,
            "<circle r=\"{:.1}\" fill=\"{}\" opacity=\"0\">",
            v.r(radius),
            PED_COLOURS[i % PED_COLOURS.len()]
        );
        anim(&mut o, "cx", &cx);
        anim(&mut o, "cy", &cy);
        anim(&mut o, "opacity", &op);
        o.push_str("</circle>\n");
    }
    // Current plan.
    if !t.plans.is_empty() {
        let mut pts: Vec<String> = t
            .plans
            .iter()
            .map(|p| {
                let ps: Vec<Vector2<f64>> = p.iter().map(|x| Vector2::new(x[0], x[1])).collect();
                polyline(&v, &ps)
            })
            .collect();
        while pts.len() < frames {
            pts.push(pts.last().cloned().unwrap_or_default());
        }
        o.push_str("<polyline fill=\"none\" stroke=\"#ff7f0e\" stroke-width=\"1.5\">\n");
        anim(&mut o, "points", &pts);
        o.push_str("</polyline>\n");
    }
    // Robot.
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
        "<circle r=\"{:.1}\" fill=\"#d62728\" fill-opacity=\"0.5\" stroke=\"#d62728\">",
        v.r(t.robot_radius_m)
    );
    anim(&mut o, "cx", &cx);
    anim(&mut o, "cy", &cy);
    o.push_str("</circle>\n</svg>\n");
    o
}
