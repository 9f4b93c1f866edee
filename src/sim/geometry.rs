//! Walls and obstacles as the planner's [`HalfPlane`]s, and distances for metrics.
//!
//! A corridor gives two fixed half-planes `|y| <= width/2 - r_robot`. A room edge and an
//! obstacle segment or polygon face give, at every control step, the half-plane through
//! the point of the segment closest to the robot, with its normal pointing from that point
//! to the robot, shifted by the robot radius: the usual local linearisation of a
//! "keep clear of this segment" constraint (exact for convex rooms whose edge projection
//! contains the robot).

use nalgebra::Vector2;

use crate::plan::HalfPlane;
use crate::scenario::{Obstacle, World, WorldShape};

/// A wall or obstacle face as a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub a: Vector2<f64>,
    pub b: Vector2<f64>,
}

impl Segment {
    pub fn closest_point(&self, p: &Vector2<f64>) -> Vector2<f64> {
        self.closest_point_and_parameter(p).0
    }

    /// The point of the segment closest to `p` and its parameter `t` in `[0, 1]` along
    /// `a -> b` (`t = 0` for a segment of length zero).
    pub fn closest_point_and_parameter(&self, p: &Vector2<f64>) -> (Vector2<f64>, f64) {
        let d = self.b - self.a;
        let l2 = d.norm_squared();
        if l2 <= 0.0 {
            return (self.a, 0.0);
        }
        let t = ((p - self.a).dot(&d) / l2).clamp(0.0, 1.0);
        (self.a + d * t, t)
    }
    pub fn distance(&self, p: &Vector2<f64>) -> f64 {
        (p - self.closest_point(p)).norm()
    }

    /// The least distance between this segment and the segment `other`: 0 where they cross,
    /// else the least of the four end-to-segment distances.
    pub fn distance_to_segment(&self, other: &Segment) -> f64 {
        let cross = |o: Vector2<f64>, a: Vector2<f64>, b: Vector2<f64>| (a - o).perp(&(b - o));
        let (d1, d2) = (
            cross(self.a, self.b, other.a),
            cross(self.a, self.b, other.b),
        );
        let (d3, d4) = (
            cross(other.a, other.b, self.a),
            cross(other.a, other.b, self.b),
        );
        if d1 * d2 < 0.0 && d3 * d4 < 0.0 {
            return 0.0;
        }
        [
            self.distance(&other.a),
            self.distance(&other.b),
            other.distance(&self.a),
            other.distance(&self.b),
        ]
        .into_iter()
        .fold(f64::INFINITY, f64::min)
    }
}

/// The static geometry of a world, prepared once per scenario.
#[derive(Debug, Clone, Default)]
pub struct Walls {
    /// Fixed half-planes on the robot centre (robot radius included).
    pub fixed: Vec<HalfPlane>,
    /// Fixed half-planes as given (radius not included), to measure wall contact.
    fixed_raw: Vec<HalfPlane>,
    /// Segments linearised at the robot position every step (room edges, obstacle faces).
    pub segments: Vec<Segment>,
    /// The room's boundary: a disc must stay inside it.
    room: Option<Vec<Vector2<f64>>>,
    /// Obstacle polygons: a disc must stay outside them.
    solids: Vec<Vec<Vector2<f64>>>,
    /// Every wall as segments, corridor walls included (what reactive pedestrians avoid).
    crowd: Vec<Segment>,
}

/// How far past its ends a corridor wall reaches for the crowd models (pedestrians may
/// walk beyond a corridor's ends; its walls do not stop there for them).
pub const CORRIDOR_WALL_OVERHANG_M: f64 = 1000.0;

fn polygon_edges(vertices: &[[f64; 2]], out: &mut Vec<Segment>) {
    let n = vertices.len();
    if n < 2 {
        return;
    }
    for i in 0..n {
        let a = vertices[i];
        let b = vertices[(i + 1) % n];
        if n == 2 && i == 1 {
            break;
        }
        out.push(Segment {
            a: Vector2::new(a[0], a[1]),
            b: Vector2::new(b[0], b[1]),
        });
    }
}

fn points(vertices: &[[f64; 2]]) -> Vec<Vector2<f64>> {
    vertices.iter().map(|v| Vector2::new(v[0], v[1])).collect()
}

/// Even-odd point-in-polygon test.
pub fn inside_polygon(poly: &[Vector2<f64>], p: &Vector2<f64>) -> bool {
    let mut c = false;
    let n = poly.len();
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + n - 1) % n];
        if (a.y > p.y) != (b.y > p.y) && p.x < (b.x - a.x) * (p.y - a.y) / (b.y - a.y) + a.x {
            c = !c;
        }
    }
    c
}

fn boundary_distance(poly: &[Vector2<f64>], p: &Vector2<f64>) -> f64 {
    let n = poly.len();
    (0..n)
        .map(|i| {
            Segment {
                a: poly[i],
                b: poly[(i + 1) % n],
            }
            .distance(p)
        })
        .fold(f64::INFINITY, f64::min)
}

/// A route waypoint is visible when no wall segment comes closer than this to the straight
/// line to it (m): a line through a segment's end point is blocked.
const ROUTE_VISIBILITY_EPS_M: f64 = 1e-9;

/// Extra clearance, beyond the robot's radius, of the waypoints round a wall's end that
/// [`Walls::route_goal`] steers at when the goal is hidden (m).
pub const ROUTE_CORNER_CLEARANCE_M: f64 = 0.5;

/// Dijkstra on the complete graph over `nodes` (Euclidean lengths, an edge where `visible`),
/// from node 0 to node 1: the second node of the shortest path, if there is one.
fn shortest_first_hop(
    nodes: &[Vector2<f64>],
    visible: impl Fn(usize, usize) -> bool,
) -> Option<usize> {
    let n = nodes.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut prev = vec![usize::MAX; n];
    let mut done = vec![false; n];
    dist[0] = 0.0;
    loop {
        let u = (0..n)
            .filter(|&i| !done[i] && dist[i].is_finite())
            .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))?;
        if u == 1 {
            break;
        }
        done[u] = true;
        for v in (0..n).filter(|&v| !done[v]) {
            let d = dist[u] + (nodes[v] - nodes[u]).norm();
            if d < dist[v] && visible(u, v) {
                dist[v] = d;
                prev[v] = u;
            }
        }
    }
    let mut v = 1;
    while prev[v] != 0 {
        v = prev[v];
    }
    Some(v)
}

/// A disc touches a wall when it overlaps it by more than this: the planner keeps the
/// disc on a wall's boundary only to its solver tolerance, and such a graze is no contact.
pub const WALL_CONTACT_TOLERANCE_M: f64 = 1e-3;

/// Golden-section iterations for the closest approach of a straight move to a segment
/// (the distance is convex along the move; 60 iterations shrink the bracket below 1e-12).
const CLOSEST_ITERATIONS: usize = 60;
/// Bisection iterations for the first contact time (a fraction of one step).
const CONTACT_ITERATIONS: usize = 50;

/// First `tau` in `[0, 1]` at which `f(tau) < 0` for a function convex in `tau`, if any.
fn first_negative_convex(f: impl Fn(f64) -> f64) -> Option<f64> {
    if f(0.0) < 0.0 {
        return Some(0.0);
    }
    let (mut lo, mut hi) = (0.0, 1.0);
    let g = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..CLOSEST_ITERATIONS {
        let a = hi - g * (hi - lo);
        let b = lo + g * (hi - lo);
        if f(a) <= f(b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    let t_min = 0.5 * (lo + hi);
    let t_min = if f(1.0) < f(t_min) { 1.0 } else { t_min };
    if f(t_min) >= 0.0 {
        return None;
    }
    // f(0) >= 0 > f(t_min), and f decreases on [0, t_min]: bisect for the crossing.
    let (mut a, mut b) = (0.0, t_min);
    for _ in 0..CONTACT_ITERATIONS {
        let m = 0.5 * (a + b);
        if f(m) < 0.0 { b = m } else { a = m }
    }
    Some(b)
}

impl Walls {
    pub fn new(world: &World, robot_radius_m: f64) -> Self {
        let mut w = Walls::default();
        match &world.shape {
            WorldShape::Corridor { width_m, length_m } => {
                let h = width_m / 2.0;
                for normal in [Vector2::new(0.0, 1.0), Vector2::new(0.0, -1.0)] {
                    w.fixed_raw.push(HalfPlane { normal, offset: h });
                    w.fixed.push(HalfPlane {
                        normal,
                        offset: h - robot_radius_m,
                    });
                    let (x0, x1) = (
                        -CORRIDOR_WALL_OVERHANG_M,
                        length_m + CORRIDOR_WALL_OVERHANG_M,
                    );
                    w.crowd.push(Segment {
                        a: Vector2::new(x0, normal.y * h),
                        b: Vector2::new(x1, normal.y * h),
                    });
                }
            }
            WorldShape::Room { vertices } => {
                polygon_edges(vertices, &mut w.segments);
                w.room = Some(points(vertices));
            }
            WorldShape::Open => {}
        }
        for o in &world.obstacles {
            match o {
                Obstacle::Segment { a, b } => w.segments.push(Segment {
                    a: Vector2::new(a[0], a[1]),
                    b: Vector2::new(b[0], b[1]),
                }),
                Obstacle::Polygon { vertices } => {
                    polygon_edges(vertices, &mut w.segments);
                    w.solids.push(points(vertices));
                }
            }
        }
        w.crowd.extend_from_slice(&w.segments);
        w
    }

    /// Where the planner steers from `p`: `goal` itself when the straight line to it crosses
    /// no wall segment (always in a corridor, whose walls are half-planes); otherwise the first
    /// waypoint of the shortest path to it through the segments' ends, each end offset by
    /// `clear` beyond the end and to either side (nodes inside an obstacle, outside the room or
    /// closer than `clear / 2` to a wall are dropped). A local MPC steering at a goal behind a
    /// wall stays in the basin in front of the wall (a robot pushed out past a corridor wall's
    /// end circles there); a route round the ends is the usual global guidance. `goal` when
    /// no such path exists.
    pub fn route_goal(&self, p: Vector2<f64>, goal: Vector2<f64>, clear: f64) -> Vector2<f64> {
        self.route_goal_via(&self.route_corners(clear), p, goal)
    }

    /// [`Walls::route_goal`] through `corners`, the waypoints [`Walls::route_corners`] gave
    /// for its `clear` (they depend on the walls and `clear` only, so an episode builds them
    /// once).
    pub fn route_goal_via(
        &self,
        corners: &[Vector2<f64>],
        p: Vector2<f64>,
        goal: Vector2<f64>,
    ) -> Vector2<f64> {
        if self.segments.is_empty() || self.visible(p, goal) {
            return goal;
        }
        let mut nodes = vec![p, goal];
        nodes.extend_from_slice(corners);
        match shortest_first_hop(&nodes, |a, b| self.visible(nodes[a], nodes[b])) {
            Some(i) => nodes[i],
            None => goal,
        }
    }

    /// No wall segment crosses or touches the straight line `a -> b`.
    fn visible(&self, a: Vector2<f64>, b: Vector2<f64>) -> bool {
        let line = Segment { a, b };
        self.segments
            .iter()
            .all(|s| s.distance_to_segment(&line) > ROUTE_VISIBILITY_EPS_M)
    }

    /// The candidate waypoints of [`Walls::route_goal`]: two per segment end.
    pub fn route_corners(&self, clear: f64) -> Vec<Vector2<f64>> {
        let mut out = Vec::with_capacity(4 * self.segments.len());
        for s in &self.segments {
            for (e, o) in [(s.a, s.b), (s.b, s.a)] {
                let d = e - o;
                if d.norm() <= 0.0 {
                    continue;
                }
                let d = d / d.norm();
                let n = Vector2::new(-d.y, d.x);
                for side in [1.0, -1.0] {
                    let q = e + (d + n * side) * clear;
                    let free = self.room.as_ref().is_none_or(|r| inside_polygon(r, &q))
                        && !self.solids.iter().any(|poly| inside_polygon(poly, &q))
                        && self.segments.iter().all(|w| w.distance(&q) >= clear / 2.0);
                    if free {
                        out.push(q);
                    }
                }
            }
        }
        out
    }

    /// Every wall as a segment (corridor walls included), for the crowd models.
    pub fn crowd_segments(&self) -> &[Segment] {
        &self.crowd
    }

    /// The fixed half-planes of a control step (corridor walls, robot radius included);
    /// room edges and obstacles reach the planner as [`Walls::segments`], linearised by
    /// it at every horizon step.
    pub fn half_planes(&self, out: &mut Vec<HalfPlane>) {
        out.clear();
        out.extend_from_slice(&self.fixed);
    }

    /// Signed clearance between a disc of radius `radius_m` at `p` and the walls: the
    /// distance from its surface to the nearest wall, negative when it overlaps one (a
    /// centre outside the room or inside an obstacle polygon counts its whole depth).
    /// `None` in an open world without obstacles.
    pub fn clearance(&self, p: &Vector2<f64>, radius_m: f64) -> Option<f64> {
        let fixed = self
            .fixed_raw
            .iter()
            .map(|h| h.offset - h.normal.dot(p) - radius_m);
        let segs = self.segments.iter().map(|s| s.distance(p) - radius_m);
        let mut c = fixed.chain(segs).reduce(f64::min)?;
        if let Some(room) = &self.room
            && !inside_polygon(room, p)
        {
            c = c.min(-boundary_distance(room, p) - radius_m);
        }
        for solid in &self.solids {
            if inside_polygon(solid, p) {
                c = c.min(-boundary_distance(solid, p) - radius_m);
            }
        }
        Some(c)
    }

    /// The least clearance to the wall segments (room edges, obstacle faces) of a disc moving
    /// straight from `p0` to `p1`: the least distance of the move to each segment less the
    /// radius. With [`Walls::clearance`] at both ends it gives the least clearance over the
    /// move: a half-plane's clearance is linear along it, so its ends decide it, and the
    /// room's outside and an obstacle's inside are reached only across their edges.
    pub fn segment_clearance_along(
        &self,
        p0: &Vector2<f64>,
        p1: &Vector2<f64>,
        radius_m: f64,
    ) -> Option<f64> {
        let path = Segment { a: *p0, b: *p1 };
        self.segments
            .iter()
            .map(|s| s.distance_to_segment(&path) - radius_m)
            .reduce(f64::min)
    }

    /// The first fraction `tau` in `[0, 1]` of a straight move from `p0` to `p1` at which
    /// the disc touches a wall (clearance below `-WALL_CONTACT_TOLERANCE_M`), if it does. A disc cannot reach the
    /// far side of a wall, the outside of the room or the inside of an obstacle without
    /// crossing an edge, so the edges and half-planes decide it.
    pub fn first_contact(
        &self,
        p0: &Vector2<f64>,
        p1: &Vector2<f64>,
        radius_m: f64,
    ) -> Option<f64> {
        let at = |t: f64| p0 + (p1 - p0) * t;
        let mut first: Option<f64> = None;
        let mut keep = |t: Option<f64>| {
            if let Some(t) = t {
                first = Some(first.map_or(t, |f: f64| f.min(t)));
            }
        };
        let tol = WALL_CONTACT_TOLERANCE_M;
        if self.clearance(p0, radius_m).is_some_and(|c| c + tol < 0.0) {
            return Some(0.0);
        }
        for h in &self.fixed_raw {
            keep(first_negative_convex(|t| {
                h.offset - h.normal.dot(&at(t)) - radius_m + tol
            }));
        }
        for s in &self.segments {
            keep(first_negative_convex(|t| {
                s.distance(&at(t)) - radius_m + tol
            }));
        }
        first
    }
}

/// The first fraction `tau` in `[0, 1]` of a step at which two discs moving straight
/// (relative position `d0` at its start, `d1` at its end) overlap: `|d(tau)| < sum_r`.
pub fn first_overlap(d0: &Vector2<f64>, d1: &Vector2<f64>, sum_r: f64) -> Option<f64> {
    // |d0 + tau e|^2 = sum_r^2, e = d1 - d0: a quadratic in tau.
    let e = d1 - d0;
    let c = d0.norm_squared() - sum_r * sum_r;
    if c < 0.0 {
        return Some(0.0);
    }
    let a = e.norm_squared();
    let b = 2.0 * d0.dot(&e);
    if a <= 0.0 || b >= 0.0 {
        return None;
    }
    let disc = b * b - 4.0 * a * c;
    if disc <= 0.0 {
        return None;
    }
    let t = (-b - disc.sqrt()) / (2.0 * a);
    (t <= 1.0).then_some(t.max(0.0))
}

/// The smallest distance between two discs' surfaces over a step in which they move
/// straight (relative position `d0` at its start, `d1` at its end).
pub fn closest_approach(d0: &Vector2<f64>, d1: &Vector2<f64>, sum_r: f64) -> f64 {
    let e = d1 - d0;
    let a = e.norm_squared();
    let t = if a > 0.0 {
        (-d0.dot(&e) / a).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (d0 + e * t).norm() - sum_r
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corridor_half_planes_include_radius() {
        let world = World {
            shape: WorldShape::Corridor {
                length_m: 10.0,
                width_m: 3.0,
            },
            obstacles: vec![],
            dt_s: 0.4,
            time_limit_s: 30.0,
        };
        let w = Walls::new(&world, 0.3);
        let mut hp = Vec::new();
        w.half_planes(&mut hp);
        assert_eq!(hp.len(), 2);
        // y <= 1.2 and -y <= 1.2
        assert!((hp[0].offset - 1.2).abs() < 1e-12);
        assert!((w.clearance(&Vector2::new(1.0, 1.0), 0.3).unwrap() - 0.2).abs() < 1e-12);
    }

    #[test]
    fn obstacles_reach_the_planner_as_segments_and_clearance_is_signed() {
        let world = World {
            shape: WorldShape::Open,
            obstacles: vec![
                Obstacle::Segment {
                    a: [0.0, 1.0],
                    b: [2.0, 1.0],
                },
                Obstacle::Polygon {
                    vertices: vec![[4.0, 0.0], [6.0, 0.0], [6.0, 2.0], [4.0, 2.0]],
                },
            ],
            dt_s: 0.4,
            time_limit_s: 30.0,
        };
        let w = Walls::new(&world, 0.3);
        let mut hp = Vec::new();
        w.half_planes(&mut hp);
        assert!(hp.is_empty(), "no fixed planes in an open world");
        assert_eq!(w.segments.len(), 5);
        // 1 m below the segment: 0.7 m of clearance; inside the square, 0.5 m deep from
        // its nearest edge: -(0.5 + 0.3).
        assert!((w.clearance(&Vector2::new(1.0, 0.0), 0.3).unwrap() - 0.7).abs() < 1e-12);
        assert!((w.clearance(&Vector2::new(4.5, 1.0), 0.3).unwrap() + 0.8).abs() < 1e-12);
        // A move through the square's edge touches it; one beside it does not.
        let tau = w
            .first_contact(&Vector2::new(3.0, 1.0), &Vector2::new(5.0, 1.0), 0.3)
            .expect("contact");
        // The disc overlaps x = 4 by more than the 1 mm tolerance once its centre passes
        // 4 - 0.3 + 1 mm.
        assert!(
            (tau - (0.7 + WALL_CONTACT_TOLERANCE_M) / 2.0).abs() < 1e-6,
            "{tau}"
        );
        assert!(
            w.first_contact(&Vector2::new(3.0, 3.0), &Vector2::new(7.0, 3.0), 0.3)
                .is_none()
        );
    }
}
