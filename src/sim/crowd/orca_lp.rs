//! ORCA's half-planes and linear program: a trimmed copy of `dodgy_2d` 0.5.5
//! (<https://github.com/andriyDev/dodgy>, MIT OR Apache-2.0), itself ported from RVO2.
//!
//! Changed from `dodgy_2d` 0.5.5 (its `lib.rs`, `obstacles.rs`, `linear_programming.rs`
//! and `common.rs`), and why:
//!
//! - The half-plane lists are written into a caller's [`Workspace`], reused from agent to
//!   agent and step to step, instead of fresh vectors per call (`compute_avoiding_velocity`
//!   collected its lines into a new `Vec`, each obstacle two more, and the 3-D program one
//!   per violated line; 237 k of ORCA's 656 k instructions per bench step were spent in it).
//!   The neighbours' half-planes are computed once and reused by the fallback, which
//!   `dodgy_2d` computed twice with the same result.
//! - Only what crowdspec uses is kept: closed obstacles (a wall is a two-vertex closed
//!   obstacle), no `Simulator`, no `VisibilitySet`, no open obstacles, no debug data.
//!   Neighbours and obstacles are plain slices rather than slices of `Cow`.
//! - `glam::Vec2` is replaced by [`V2`], whose operations are written as glam 0.29 writes
//!   them (same operations in the same order, `f32`), so the results are the same bits.
//! - Where two discs overlap with exactly the relative velocity that brings their centres
//!   together in one step, `dodgy_2d` drew a random direction from a thread-local RNG; here
//!   the direction is fixed (`+x`), so nothing random is left (crowdspec never passes
//!   coincident centres, see [`super::orca`]).
//! - `f32::clamp` (which panics on a NaN bound) is written out as its comparisons.
//!
//! The copyright notice of RVO2 that `dodgy_2d` carries, as the Apache-2.0 licence asks:
//!
//! ```text
//! Agent.cc
//! RVO2 Library
//!
//! SPDX-FileCopyrightText: 2008 University of North Carolina at Chapel Hill
//!
//! The authors may be contacted via:
//!
//! Jur van den Berg, Stephen J. Guy, Jamie Snape, Ming C. Lin, Dinesh Manocha
//! Dept. of Computer Science
//! 201 S. Columbia St.
//! Frederick P. Brooks, Jr. Computer Science Bldg.
//! Chapel Hill, N.C. 27599-3175
//! United States of America
//!
//! <https://gamma.cs.unc.edu/RVO2/>
//! ```
//!
//! `dodgy_2d` is Copyright (c) its contributors (Andriy Bychkov and others), licensed
//! under the MIT licence or the Apache Licence 2.0, at your option; RVO2 under the Apache
//! Licence 2.0.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A 2-D `f32` vector, with the arithmetic of `glam::Vec2` 0.29 (component-wise, no fused
/// operations), so that this module reproduces `dodgy_2d`'s results bit for bit.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct V2 {
    pub x: f32,
    pub y: f32,
}

impl V2 {
    pub const ZERO: V2 = V2 { x: 0.0, y: 0.0 };

    pub const fn new(x: f32, y: f32) -> Self {
        V2 { x, y }
    }

    fn dot(self, o: V2) -> f32 {
        (self.x * o.x) + (self.y * o.y)
    }

    fn length_squared(self) -> f32 {
        self.dot(self)
    }

    fn length_recip(self) -> f32 {
        1.0 / self.dot(self).sqrt()
    }

    fn normalize(self) -> V2 {
        self * self.length_recip()
    }

    fn normalize_or_zero(self) -> V2 {
        let rcp = self.length_recip();
        if rcp.is_finite() && rcp > 0.0 {
            self * rcp
        } else {
            V2::ZERO
        }
    }

    fn perp(self) -> V2 {
        V2 {
            x: -self.y,
            y: self.x,
        }
    }

    fn distance_squared(self, o: V2) -> f32 {
        (self - o).length_squared()
    }
}

impl Add for V2 {
    type Output = V2;
    fn add(self, o: V2) -> V2 {
        V2::new(self.x + o.x, self.y + o.y)
    }
}

impl Sub for V2 {
    type Output = V2;
    fn sub(self, o: V2) -> V2 {
        V2::new(self.x - o.x, self.y - o.y)
    }
}

impl Neg for V2 {
    type Output = V2;
    fn neg(self) -> V2 {
        V2::new(-self.x, -self.y)
    }
}

impl Mul<f32> for V2 {
    type Output = V2;
    fn mul(self, s: f32) -> V2 {
        V2::new(self.x * s, self.y * s)
    }
}

impl Mul<V2> for f32 {
    type Output = V2;
    fn mul(self, v: V2) -> V2 {
        V2::new(self * v.x, self * v.y)
    }
}

impl Div<f32> for V2 {
    type Output = V2;
    fn div(self, s: f32) -> V2 {
        V2::new(self.x / s, self.y / s)
    }
}

/// The 2-D cross product.
fn determinant(a: V2, b: V2) -> f32 {
    a.x * b.y - a.y * b.x
}

/// One agent as ORCA sees it (`dodgy_2d::Agent`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LpAgent {
    pub position: V2,
    pub velocity: V2,
    pub radius: f32,
    /// Share of the avoidance this agent takes against another, relative to the other's
    /// (applied only inside the velocity obstacle, as in `dodgy_2d`).
    pub avoidance_responsibility: f32,
}

/// `dodgy_2d::AvoidanceOptions`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AvoidanceOptions {
    /// Distance the agent keeps from obstacles (its radius).
    pub obstacle_margin: f32,
    /// Horizon for other agents (s).
    pub time_horizon: f32,
    /// Horizon for obstacles (s).
    pub obstacle_time_horizon: f32,
}

/// A half-plane: the valid side is to the left of `direction` through `point`.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Line {
    point: V2,
    /// Unit length.
    direction: V2,
}

/// Buffers reused by [`LpAgent::avoiding_velocity`]; their contents mean nothing between
/// calls.
#[derive(Debug, Default)]
pub struct Workspace {
    /// Obstacle half-planes, then the neighbours'.
    lines: Vec<Line>,
    /// The neighbours' half-planes.
    neighbour_lines: Vec<Line>,
    /// Constraints of the 3-D program's inner 2-D programs.
    penetration: Vec<Line>,
}

impl LpAgent {
    /// The velocity closest to `preferred_velocity`, at most `max_speed` long, outside the
    /// velocity obstacles of `neighbours` and of the closed polygons `obstacles`
    /// (`dodgy_2d::Agent::compute_avoiding_velocity`). `time_step` (positive) sets the
    /// velocity obstacle of a neighbour already overlapping.
    #[allow(clippy::too_many_arguments)]
    pub fn avoiding_velocity<O: AsRef<[V2]>>(
        &self,
        neighbours: &[LpAgent],
        obstacles: &[O],
        preferred_velocity: V2,
        max_speed: f32,
        time_step: f32,
        options: &AvoidanceOptions,
        ws: &mut Workspace,
    ) -> V2 {
        debug_assert!(time_step > 0.0, "time_step must be positive");
        let Workspace {
            lines,
            neighbour_lines,
            penetration,
        } = ws;
        neighbour_lines.clear();
        neighbour_lines.extend(
            neighbours
                .iter()
                .map(|n| self.line_for_neighbour(n, options.time_horizon, time_step)),
        );
        lines.clear();
        for o in obstacles {
            obstacle_lines(self, o.as_ref(), options, lines);
        }
        let rigid = lines.len();
        lines.extend_from_slice(neighbour_lines);
        if let Ok(v) =
            solve_linear_program(lines, rigid, max_speed, preferred_velocity, penetration)
        {
            return v;
        }
        // Fall back to obstacle half-planes of the agent at rest, which velocity zero
        // satisfies, and take whatever comes out.
        let at_rest = LpAgent {
            velocity: V2::ZERO,
            ..*self
        };
        lines.clear();
        for o in obstacles {
            obstacle_lines(&at_rest, o.as_ref(), options, lines);
        }
        let rigid = lines.len();
        lines.extend_from_slice(neighbour_lines);
        match solve_linear_program(lines, rigid, max_speed, preferred_velocity, penetration) {
            Ok(v) | Err(v) => v,
        }
    }

    /// The half-plane of velocities that avoid `neighbour` (`get_line_for_neighbour`).
    fn line_for_neighbour(&self, neighbour: &LpAgent, time_horizon: f32, time_step: f32) -> Line {
        let rel_pos = neighbour.position - self.position;
        let rel_vel = self.velocity - neighbour.velocity;
        let dist2 = rel_pos.length_squared();
        let r = self.radius + neighbour.radius;
        let r2 = r * r;
        let (normal, projected, inside) = if dist2 > r2 {
            let centre = rel_pos / time_horizon;
            let w = rel_vel - centre;
            let w2 = w.length_squared();
            let dot = w.dot(rel_pos);
            if dot < 0.0 && dot * dot > r2 * w2 {
                // Project onto the cut-off circle.
                let cr = r / time_horizon;
                let normal = w.normalize_or_zero();
                (normal, normal * cr + centre, w2 < cr * cr)
            } else {
                // Project onto the nearer leg of the cone.
                let leg = (dist2 - r2).sqrt();
                let side = determinant(rel_pos, w).signum();
                let shadow = rel_pos * leg * side + rel_pos.perp() * r;
                let shadow = shadow / dist2;
                let projected = shadow * rel_vel.dot(shadow);
                (
                    shadow.perp(),
                    projected,
                    determinant(rel_vel, shadow) >= 0.0,
                )
            }
        } else {
            // Overlap: project onto the cut-off circle of one step.
            let centre = rel_pos / time_step;
            let cr = r / time_step;
            let w = rel_vel - centre;
            let recip = w.length_recip();
            let normal = if recip.is_finite() && recip > 0.0 {
                w * recip
            } else {
                // `dodgy_2d` draws a random direction here.
                V2::new(1.0, 0.0)
            };
            (normal, normal * cr + centre, true)
        };
        let u = projected - rel_vel;
        let responsibility = if inside {
            self.avoidance_responsibility
                / (self.avoidance_responsibility + neighbour.avoidance_responsibility)
        } else {
            1.0
        };
        Line {
            point: self.velocity + u * responsibility,
            direction: -normal.perp(),
        }
    }
}

/// The half-planes that `agent` gets from the closed polygon `vertices`, appended to `out`
/// (`get_lines_for_agent_to_obstacle` for `Obstacle::Closed`). An edge covered by an
/// earlier half-plane *of the same polygon* adds none, as in `dodgy_2d`.
fn obstacle_lines(agent: &LpAgent, vertices: &[V2], o: &AvoidanceOptions, out: &mut Vec<Line>) {
    let n = vertices.len();
    if n == 0 {
        return;
    }
    let prev = |i: usize| if i == 0 { n - 1 } else { i - 1 };
    let next = |i: usize| if i == n - 1 { 0 } else { i + 1 };
    let vertex = |i: usize| {
        let (left, centre, right) = (vertices[prev(i)], vertices[i], vertices[next(i)]);
        EdgeVertex {
            point: centre,
            convex: determinant(right - centre, left - centre) >= 0.0,
        }
    };
    let first = out.len();
    for left in 0..n {
        let right = next(left);
        let edge = Edge {
            left: vertex(left),
            right: vertex(right),
            left_left: Some(vertices[prev(left)]),
            right_right: Some(vertices[next(right)]),
        };
        let existing = &out[first..];
        let line = line_for_edge(
            agent,
            edge,
            o.obstacle_margin,
            o.obstacle_time_horizon,
            existing,
        );
        if let Some(line) = line {
            out.push(line);
        }
    }
}

#[derive(Clone, Copy)]
struct EdgeVertex {
    point: V2,
    convex: bool,
}

/// One edge of a polygon, with its neighbouring vertices.
#[derive(Clone, Copy)]
struct Edge {
    left: EdgeVertex,
    right: EdgeVertex,
    left_left: Option<V2>,
    right_right: Option<V2>,
}

/// Slack of [`is_edge_covered`] (velocity, m/s; `dodgy_2d`'s value).
const EDGE_COVER_EPSILON: f32 = 1e-5;

/// Whether both ends of an edge lie deep enough on the invalid side of an existing line.
fn is_edge_covered(left: V2, right: V2, horizon: f32, margin: f32, existing: &[Line]) -> bool {
    existing.iter().any(|line| {
        determinant(left / horizon - line.point, line.direction)
            >= margin / horizon - EDGE_COVER_EPSILON
            && determinant(right / horizon - line.point, line.direction)
                >= margin / horizon - EDGE_COVER_EPSILON
    })
}

/// The half-plane of one obstacle edge (`get_line_for_agent_to_edge`), or `None` when the
/// edge adds nothing (back-facing, covered, or left to a neighbouring edge).
fn line_for_edge(
    agent: &LpAgent,
    edge: Edge,
    margin: f32,
    horizon: f32,
    existing: &[Line],
) -> Option<Line> {
    let rel_left = edge.left.point - agent.position;
    let rel_right = edge.right.point - agent.position;
    let edge_vector = edge.right.point - edge.left.point;
    let from_left = -rel_left;
    if determinant(from_left, edge_vector) < 0.0 {
        return None;
    }
    if is_edge_covered(rel_left, rel_right, horizon, margin, existing) {
        return None;
    }
    let unit = edge_vector.normalize();
    let r2 = margin * margin;
    let edge_t = from_left.dot(edge_vector) / edge_vector.length_squared();
    let dist_line2 = (edge_t * edge_vector).distance_squared(from_left);
    if let Some(line) = contact_line(&edge, unit, rel_left, rel_right, edge_t, dist_line2, r2) {
        return line;
    }
    let shadows = Shadows::of(edge, unit, rel_left, rel_right, edge_t, dist_line2, margin)?;
    cutoff_line(agent, shadows, margin, horizon)
}

/// When the agent already touches the edge: the half-plane that stops it going deeper
/// (`Some(Some(line))`), or that the edge is left to the next one (`Some(None)`); `None`
/// when it does not touch.
fn contact_line(
    edge: &Edge,
    unit: V2,
    rel_left: V2,
    rel_right: V2,
    edge_t: f32,
    dist_line2: f32,
    r2: f32,
) -> Option<Option<Line>> {
    let along = Line {
        point: V2::ZERO,
        direction: -unit,
    };
    if edge_t < 0.0 && rel_left.length_squared() <= r2 {
        if !edge.left.convex {
            return Some(Some(along));
        }
        return Some(Some(Line {
            point: V2::ZERO,
            direction: rel_left.perp().normalize(),
        }));
    } else if edge_t > 1.0 && rel_right.length_squared() <= r2 {
        if !edge.right.convex {
            return Some(Some(along));
        }
        if let Some(rr) = edge.right_right
            && determinant(rel_right, rr - edge.right.point) < 0.0
        {
            return Some(None);
        }
        return Some(Some(Line {
            point: V2::ZERO,
            direction: rel_right.perp().normalize(),
        }));
    } else if (0.0..=1.0).contains(&edge_t) && dist_line2 <= r2 {
        return Some(Some(along));
    }
    None
}

/// The edge's velocity obstacle in shadow terms: its two (possibly merged) vertices and
/// shadow directions, and whether each shadow is covered by the neighbouring edge.
struct Shadows {
    left: EdgeVertex,
    right: EdgeVertex,
    left_dir: V2,
    right_dir: V2,
    left_covered: bool,
    right_covered: bool,
}

impl Shadows {
    fn of(
        mut edge: Edge,
        unit: V2,
        rel_left: V2,
        rel_right: V2,
        edge_t: f32,
        dist_line2: f32,
        margin: f32,
    ) -> Option<Shadows> {
        let r2 = margin * margin;
        let tangents = |rel: V2| {
            let d2 = rel.length_squared();
            let leg = (d2 - r2).sqrt();
            (
                (rel * leg + rel.perp() * margin) / d2,
                (rel * leg - rel.perp() * margin) / d2,
            )
        };
        let (mut left_dir, mut right_dir);
        if edge_t < 0.0 && dist_line2 <= r2 {
            // The right vertex lies in the left one's shadow.
            if !edge.left.convex {
                return None;
            }
            edge.right_right = Some(edge.right.point);
            edge.right = edge.left;
            (left_dir, right_dir) = tangents(rel_left);
        } else if edge_t > 1.0 && dist_line2 <= r2 {
            if !edge.right.convex {
                return None;
            }
            edge.left_left = Some(edge.left.point);
            edge.left = edge.right;
            (left_dir, right_dir) = tangents(rel_right);
        } else {
            left_dir = if edge.left.convex {
                tangents(rel_left).0
            } else {
                -unit
            };
            right_dir = if edge.right.convex {
                tangents(rel_right).1
            } else {
                unit
            };
        }
        let mut left_covered = false;
        let mut right_covered = false;
        if let Some(ll) = edge.left_left.map(|v| v - edge.left.point)
            && edge.left.convex
            && determinant(left_dir, ll) >= 0.0
        {
            left_dir = ll.normalize();
            left_covered = true;
        }
        if let Some(rr) = edge.right_right.map(|v| v - edge.right.point)
            && edge.right.convex
            && determinant(right_dir, rr) <= 0.0
        {
            right_dir = rr.normalize();
            right_covered = true;
        }
        Some(Shadows {
            left: edge.left,
            right: edge.right,
            left_dir,
            right_dir,
            left_covered,
            right_covered,
        })
    }
}

/// The half-plane at the point of the edge's truncated velocity obstacle nearest to the
/// agent's velocity (RVO2's choice; the paper's is nearest to zero).
fn cutoff_line(agent: &LpAgent, s: Shadows, margin: f32, horizon: f32) -> Option<Line> {
    let left_cutoff = (s.left.point - agent.position) / horizon;
    let right_cutoff = (s.right.point - agent.position) / horizon;
    let cutoff_vector = right_cutoff - left_cutoff;
    let degenerate = s.left.point == s.right.point;
    let velocity = agent.velocity;
    let t_cutoff = if degenerate {
        0.5
    } else {
        (velocity - left_cutoff).dot(cutoff_vector) / cutoff_vector.length_squared()
    };
    let t_left = (velocity - left_cutoff).dot(s.left_dir);
    let t_right = (velocity - right_cutoff).dot(s.right_dir);
    if t_cutoff < 0.0 && t_left < 0.0 || degenerate && t_left < 0.0 && t_right < 0.0 {
        let w = (velocity - left_cutoff).normalize();
        return Some(Line {
            direction: -w.perp(),
            point: left_cutoff + margin / horizon * w,
        });
    }
    if t_cutoff > 1.0 && t_right < 0.0 {
        let w = (velocity - right_cutoff).normalize();
        return Some(Line {
            direction: -w.perp(),
            point: right_cutoff + margin / horizon * w,
        });
    }
    let cutoff_d2 = if !(0.0..=1.0).contains(&t_cutoff) || degenerate {
        f32::INFINITY
    } else {
        (velocity - (left_cutoff + t_cutoff * cutoff_vector)).length_squared()
    };
    let left_d2 = if t_left < 0.0 {
        f32::INFINITY
    } else {
        (velocity - (left_cutoff + t_left * s.left_dir)).length_squared()
    };
    let right_d2 = if t_right < 0.0 {
        f32::INFINITY
    } else {
        (velocity - (right_cutoff + t_right * s.right_dir)).length_squared()
    };
    if cutoff_d2 <= left_d2 && cutoff_d2 <= right_d2 {
        let direction = -cutoff_vector.normalize();
        Some(Line {
            direction,
            point: left_cutoff + margin / horizon * direction.perp(),
        })
    } else if left_d2 <= right_d2 {
        (!s.left_covered).then(|| Line {
            direction: s.left_dir,
            point: left_cutoff + margin / horizon * s.left_dir.perp(),
        })
    } else {
        (!s.right_covered).then(|| Line {
            direction: -s.right_dir,
            point: right_cutoff - margin / horizon * s.right_dir.perp(),
        })
    }
}

/// Lines closer to parallel than this (the sine of their angle) are treated as parallel
/// (RVO2's `RVO_EPSILON`).
const RVO_EPSILON: f32 = 0.00001;

/// What the 2-D program optimises.
#[derive(Clone, Copy)]
enum Optimal {
    /// The point nearest this one.
    Point(V2),
    /// The point farthest in this unit direction.
    Direction(V2),
}

/// The outcome of the 2-D program.
enum Lp2 {
    Feasible(V2),
    /// Line `failed` left no room; `partial` satisfies the lines before it.
    Infeasible {
        failed: usize,
        partial: V2,
    },
}

/// The velocity nearest `preferred` within `radius` on the valid side of every line; if
/// there is none, the one that violates the non-rigid lines (`constraints[rigid..]`) least
/// (`Ok`), or, if the rigid ones already fail, the best value before that (`Err`).
fn solve_linear_program(
    constraints: &[Line],
    rigid: usize,
    radius: f32,
    preferred: V2,
    scratch: &mut Vec<Line>,
) -> Result<V2, V2> {
    match solve_2d(constraints, radius, Optimal::Point(preferred)) {
        Lp2::Feasible(v) => Ok(v),
        Lp2::Infeasible { failed, partial } if failed < rigid => Err(partial),
        Lp2::Infeasible { failed, partial } => Ok(solve_3d(
            constraints,
            rigid,
            radius,
            failed,
            partial,
            scratch,
        )),
    }
}

/// The best point of `line` inside the circle of `radius` and the half-planes
/// `constraints`, or `Err` when none is left.
fn solve_along_line(
    line: &Line,
    radius: f32,
    constraints: &[Line],
    optimal: Optimal,
) -> Result<V2, ()> {
    let dot = line.point.dot(line.direction);
    let discriminant = dot * dot + radius * radius - line.point.dot(line.point);
    if discriminant < 0.0 {
        return Err(());
    }
    let discriminant = discriminant.sqrt();
    let mut t_left = -dot - discriminant;
    let mut t_right = -dot + discriminant;
    for c in constraints {
        let denominator = determinant(line.direction, c.direction);
        let numerator = determinant(c.direction, line.point - c.point);
        if denominator.abs() <= RVO_EPSILON {
            if numerator < 0.0 {
                return Err(());
            }
            continue;
        }
        let t = numerator / denominator;
        if denominator >= 0.0 {
            t_right = t_right.min(t);
        } else {
            t_left = t_left.max(t);
        }
        if t_left > t_right {
            return Err(());
        }
    }
    let t = match optimal {
        Optimal::Direction(d) => {
            if d.dot(line.direction) > 0.0 {
                t_right
            } else {
                t_left
            }
        }
        Optimal::Point(p) => {
            let t = line.direction.dot(p - line.point);
            // `f32::clamp`, without its panic on a NaN bound.
            if t < t_left {
                t_left
            } else if t > t_right {
                t_right
            } else {
                t
            }
        }
    };
    Ok(line.point + t * line.direction)
}

/// The 2-D program within the circle of `radius` (incremental, in line order).
fn solve_2d(constraints: &[Line], radius: f32, optimal: Optimal) -> Lp2 {
    let mut best = match optimal {
        Optimal::Direction(d) => d * radius,
        Optimal::Point(p) if p.length_squared() > radius * radius => p.normalize() * radius,
        Optimal::Point(p) => p,
    };
    for (index, c) in constraints.iter().enumerate() {
        if determinant(c.direction, best - c.point) > 0.0 {
            continue;
        }
        match solve_along_line(c, radius, &constraints[..index], optimal) {
            Ok(v) => best = v,
            Err(()) => {
                return Lp2::Infeasible {
                    failed: index,
                    partial: best,
                };
            }
        }
    }
    Lp2::Feasible(best)
}

/// The 3-D program after an infeasible 2-D one: the velocity that violates the non-rigid
/// lines least, moving them back at the same rate; `partial` satisfies every line before
/// `failed`. The inner programs' constraints go into `scratch`.
fn solve_3d(
    constraints: &[Line],
    rigid: usize,
    radius: f32,
    failed: usize,
    partial: V2,
    scratch: &mut Vec<Line>,
) -> V2 {
    debug_assert!(rigid <= failed);
    let mut penetration = 0.0;
    let mut best = partial;
    for (offset, c) in constraints[failed..].iter().enumerate() {
        if determinant(c.direction, c.point - best) <= penetration {
            continue;
        }
        let index = offset + failed;
        scratch.clear();
        scratch.extend_from_slice(&constraints[..rigid]);
        for prev in &constraints[rigid..index] {
            let det = determinant(c.direction, prev.direction);
            let point = if det.abs() <= RVO_EPSILON {
                if c.direction.dot(prev.direction) > 0.0 {
                    continue;
                }
                (c.point + prev.point) * 0.5
            } else {
                let t = determinant(prev.direction, c.point - prev.point) / det;
                c.point + t * c.direction
            };
            scratch.push(Line {
                direction: (prev.direction - c.direction).normalize(),
                point,
            });
        }
        if let Lp2::Feasible(v) = solve_2d(scratch, radius, Optimal::Direction(c.direction.perp()))
        {
            best = v;
            penetration = determinant(c.direction, c.point - best);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use std::borrow::Cow;

    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::*;

    fn g(v: V2) -> dodgy_2d::Vec2 {
        dodgy_2d::Vec2::new(v.x, v.y)
    }

    fn dodgy(a: &LpAgent) -> dodgy_2d::Agent {
        dodgy_2d::Agent {
            position: g(a.position),
            velocity: g(a.velocity),
            radius: a.radius,
            avoidance_responsibility: a.avoidance_responsibility,
        }
    }

    /// One random case: an agent among neighbours (some overlapping it, some sharing, some
    /// not) and obstacles (segments as two-vertex polygons, and small polygons of either
    /// orientation), in a 6 m square.
    struct Case {
        me: LpAgent,
        neighbours: Vec<LpAgent>,
        obstacles: Vec<Vec<V2>>,
        preferred: V2,
        max_speed: f32,
        dt: f32,
        options: AvoidanceOptions,
    }

    fn random_case(rng: &mut ChaCha8Rng) -> Case {
        let mut v = |s: f32| V2::new(rng.random_range(-s..s), rng.random_range(-s..s));
        let me = LpAgent {
            position: v(1.0),
            velocity: v(1.5),
            radius: 0.25,
            avoidance_responsibility: 1.0,
        };
        let n = rng.random_range(0..12);
        let neighbours = (0..n)
            .map(|_| LpAgent {
                position: V2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0)),
                velocity: V2::new(rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5)),
                radius: rng.random_range(0.1..0.4),
                avoidance_responsibility: if rng.random_bool(0.5) { 0.0 } else { 1.0 },
            })
            .collect();
        let m = rng.random_range(0..5);
        let obstacles = (0..m)
            .map(|_| {
                let k = if rng.random_bool(0.7) {
                    2
                } else {
                    rng.random_range(3..6)
                };
                let c = V2::new(rng.random_range(-3.0..3.0), rng.random_range(-3.0..3.0));
                let ccw = rng.random_bool(0.5);
                (0..k)
                    .map(|j| {
                        let sign = if ccw { 1.0 } else { -1.0 };
                        let ang = sign * j as f32 * std::f32::consts::TAU / k as f32
                            + rng.random_range(-0.2..0.2);
                        let r = rng.random_range(0.3..2.0);
                        c + V2::new(ang.cos(), ang.sin()) * r
                    })
                    .collect()
            })
            .collect();
        Case {
            me,
            neighbours,
            obstacles,
            preferred: V2::new(rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)),
            max_speed: rng.random_range(0.5..2.0),
            dt: 0.4,
            options: AvoidanceOptions {
                obstacle_margin: 0.25,
                time_horizon: rng.random_range(1.0..6.0),
                obstacle_time_horizon: rng.random_range(1.0..6.0),
            },
        }
    }

    #[test]
    fn the_copy_gives_dodgy_2d_s_bits_on_random_cases() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let mut ws = Workspace::default();
        let mut fallbacks = 0;
        for case in 0..20_000 {
            let c = random_case(&mut rng);
            let ours = c.me.avoiding_velocity(
                &c.neighbours,
                &c.obstacles,
                c.preferred,
                c.max_speed,
                c.dt,
                &c.options,
                &mut ws,
            );
            let neighbours: Vec<Cow<'_, dodgy_2d::Agent>> =
                c.neighbours.iter().map(|n| Cow::Owned(dodgy(n))).collect();
            let obstacles: Vec<Cow<'_, dodgy_2d::Obstacle>> = c
                .obstacles
                .iter()
                .map(|o| {
                    Cow::Owned(dodgy_2d::Obstacle::Closed {
                        vertices: o.iter().map(|&p| g(p)).collect(),
                    })
                })
                .collect();
            let theirs = dodgy(&c.me).compute_avoiding_velocity(
                &neighbours,
                &obstacles,
                g(c.preferred),
                c.max_speed,
                c.dt,
                &dodgy_2d::AvoidanceOptions {
                    obstacle_margin: c.options.obstacle_margin,
                    time_horizon: c.options.time_horizon,
                    obstacle_time_horizon: c.options.obstacle_time_horizon,
                },
            );
            assert_eq!(
                (ours.x.to_bits(), ours.y.to_bits()),
                (theirs.x.to_bits(), theirs.y.to_bits()),
                "case {case}"
            );
            fallbacks += usize::from(ours.length_squared() < c.preferred.length_squared() * 0.25);
        }
        // Plenty of cases are far from the preferred velocity (the constraints bite).
        assert!(fallbacks > 1000, "{fallbacks}");
    }
}
