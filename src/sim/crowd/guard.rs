//! The contact guard: a reactive pedestrian never *moves into* overlap with a wall, with
//! the robot it sees, or with another pedestrian it avoids.
//!
//! Neither crowd model guarantees this by itself. The social force is a soft repulsion that
//! a strong enough drive (or a coarse step) overcomes, and ORCA's guarantee is for agents
//! that all follow ORCA in continuous time, with a velocity that is then held for a whole
//! discrete step. So after its model has chosen a move `d` from `from`, each reactive agent
//! keeps the longest prefix `t d` (`t` in `[0, 1]`) that stays clear of every wall and of
//! the robot's disc. The distance to a segment (a disc is a segment of length 0 widened by
//! its radius) is convex along a straight move, so the clear prefix is one interval and
//! the constraints can be applied one after another. An agent that already overlaps (the
//! robot drove into it, or a replay started inside a wall) keeps only the part of its move
//! that does not point toward what it overlaps.
//!
//! The robot is not a still disc to the guard: during the step the crowd model takes, the
//! episode moves the robot too. So the guard keeps the pedestrian clear of the whole
//! segment the robot's centre sweeps over the step if it keeps the velocity the pedestrian
//! sees now ([`RobotPath`]), and by [`ROBOT_CLEARANCE_M`] more than touching. Without this,
//! a pedestrian stopped in exact contact with a robot that "stands still" was hit by the
//! robot's own drift of 10^-12 m within the step (the planner's residual motion): the two
//! reactive HERMES windows (of 200) in which a standing robot was hit were both that.
//!
//! The guard only shortens moves (or drops the inward part of a move that starts in
//! contact), and it does nothing when the model's move is clear; it is the minimal change
//! that makes "a pedestrian never walks into a robot standing still" (nor into a wall, nor
//! into another pedestrian) true by construction. Pedestrians are guarded one after the
//! other in slice order against where the others are at that moment (already moved or
//! not), so at the end of a step no two guarded pedestrians overlap that did not overlap
//! before.

use nalgebra::Vector2;

use super::RobotDisc;
use crate::sim::geometry::Segment;

/// Bisection steps for the contact time against a segment (2^-40 of the move).
const BISECTION_STEPS: usize = 40;
/// Margin of [`surely_clear`] relative to the scale of the coordinates (1 nm at 1 m):
/// far above the rounding of the guard's distances (a few `f64` ulps of that scale).
const CLEAR_SLACK: f64 = 1e-9;

/// How far (m) a guarded pedestrian stays from the robot's swept path beyond touching: the
/// 1 mm the wall contact test tolerates ([`crate::sim::geometry::WALL_CONTACT_TOLERANCE_M`]),
/// which also covers the change of the robot's velocity within a step for a robot slower
/// than 1 mm/s over 0.4 s (the standing robot of the scenarios) and any rounding.
pub const ROBOT_CLEARANCE_M: f64 = 1e-3;

/// The robot as the guard sees it: the segment its centre sweeps over one step at the
/// velocity the pedestrians see now, and its radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotPath {
    pub path: Segment,
    pub radius_m: f64,
}

impl RobotPath {
    /// The path of `robot` over `dt_s`, moving at its current velocity.
    pub fn of(robot: &RobotDisc, dt_s: f64) -> Self {
        RobotPath {
            path: Segment {
                a: robot.position,
                b: robot.position + robot.velocity * dt_s,
            },
            radius_m: robot.radius_m,
        }
    }
}

/// A disc the moving agent must not move into: its centre and radius (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Body {
    pub centre: Vector2<f64>,
    pub radius_m: f64,
}

/// The part of the move `d` from `from` that a disc of `radius_m` may make without
/// moving into overlap with any of `bodies` (other pedestrians) or `walls`, nor within
/// [`ROBOT_CLEARANCE_M`] of `robot`'s path (if given).
pub fn limit_step(
    from: Vector2<f64>,
    d: Vector2<f64>,
    radius_m: f64,
    robot: Option<&RobotPath>,
    bodies: &[Body],
    walls: &[Segment],
) -> Vector2<f64> {
    let mut d = d;
    // A slide along something the agent already touches may turn the move toward
    // something else: a second pass catches that. A first pass that changed nothing
    // would give the same again, so the second is only made after a change.
    for _ in 0..2 {
        let before = d;
        if let Some(r) = robot {
            let reach = radius_m + r.radius_m + ROBOT_CLEARANCE_M;
            let start = r.path.distance(&from);
            if start <= reach + d.norm() && !surely_clear(from, d, reach, &r.path) {
                d = limit_against(from, d, reach, &r.path, start);
            }
        }
        for b in bodies {
            let reach = radius_m + b.radius_m;
            let start = (from - b.centre).norm();
            let point = Segment {
                a: b.centre,
                b: b.centre,
            };
            if start <= reach + d.norm() && !surely_clear(from, d, reach, &point) {
                d = limit_against(from, d, reach, &point, start);
            }
        }
        let travel = d.norm();
        for w in walls {
            let start = w.distance(&from);
            if start <= radius_m + travel && !surely_clear(from, d, radius_m, w) {
                d = limit_against(from, d, radius_m, w, start);
            }
        }
        if d == before {
            break;
        }
    }
    d
}

/// What the guarded moves of one step are kept clear of besides the other pedestrians.
#[derive(Debug, Clone, Copy)]
pub struct Surroundings<'a> {
    /// The robot's path over the step (for the agents that see it).
    pub robot: Option<&'a RobotPath>,
    pub walls: &'a [Segment],
    /// Whether the guard is on ([`super::StepOptions::contact_guard`]).
    pub contact_guard: bool,
}

/// The straight move `d` from `from` of agent `i` after the guard (unchanged when it is
/// off), looking for other pedestrians only among `candidates` when given (a neighbour
/// list known to hold every pedestrian within reach); `bodies` is scratch space. `from` is
/// where the agent was at the start of the step: the episode takes everyone to move
/// straight from there within a step, so that straight move is what must stay clear (for
/// a model that takes substeps, not only each substep).
pub fn guarded(
    agents: &[super::Agent],
    i: usize,
    from: Vector2<f64>,
    d: Vector2<f64>,
    around: &Surroundings<'_>,
    bodies: &mut Vec<Body>,
    candidates: Option<&[usize]>,
) -> Vector2<f64> {
    if !around.contact_guard {
        return d;
    }
    bodies_near(agents, i, from, d.norm(), bodies, candidates);
    let a = &agents[i];
    let seen = around.robot.filter(|_| a.sees_robot);
    limit_step(from, d, a.radius_m, seen, bodies, around.walls)
}

/// The other pedestrians agent `i` could touch in a move of length `travel_m` from
/// `from`, as [`Body`]s in `out` (none when it does not avoid pedestrians).
pub fn bodies_near(
    agents: &[super::Agent],
    i: usize,
    from: Vector2<f64>,
    travel_m: f64,
    out: &mut Vec<Body>,
    candidates: Option<&[usize]>,
) {
    out.clear();
    let a = &agents[i];
    if !a.avoids_pedestrians {
        return;
    }
    let mut consider = |j: usize| {
        let b = &agents[j];
        let reach = a.radius_m + b.radius_m + travel_m;
        if j != i && (from - b.position).norm_squared() <= reach * reach {
            out.push(Body {
                centre: b.position,
                radius_m: b.radius_m,
            });
        }
    };
    match candidates {
        Some(c) => c.iter().for_each(|&j| consider(j)),
        None => (0..agents.len()).for_each(consider),
    }
}

/// Whether the move `d` from `from` surely stays farther than `reach` from `seg`, by more
/// than [`CLEAR_SLACK`] times the scale of the coordinates (plus 1): far more than the
/// rounding of [`limit_against`]'s own distances, which then finds the move clear and
/// returns it unchanged. A cheaper test, so a clear move skips that one. For a point, the
/// distance from it to the move; for a segment, both ends of the move on one side of its
/// line and beyond that reach from it. `false` when unsure (NaN included).
fn surely_clear(from: Vector2<f64>, d: Vector2<f64>, reach: f64, seg: &Segment) -> bool {
    let scale = [from, d, seg.a, seg.b]
        .iter()
        .fold(1.0, |m: f64, v| m + v.x.abs().max(v.y.abs()));
    let need = reach + CLEAR_SLACK * scale;
    let axis = seg.b - seg.a;
    let len = axis.norm();
    if len == 0.0 {
        let path = Segment {
            a: from,
            b: from + d,
        };
        return path.distance(&seg.a) > need;
    }
    // `len` times the signed distance of `p` from the segment's line.
    let side = |p: Vector2<f64>| axis.perp(&(p - seg.a));
    let (s0, s1, bound) = (side(from), side(from + d), need * len);
    (s0 > bound && s1 > bound) || (s0 < -bound && s1 < -bound)
}

/// Shorten `d` so that the distance from `from + t d` to `seg` stays at least `reach` for
/// all `t` in `[0, 1]`; when `from` is already within `reach`, drop the part of `d` that
/// points toward `seg` instead (the agent may slide along it or leave). `start` is the
/// distance from `from` to `seg` (`seg.distance(&from)`, or for a point segment the
/// centre distance, which is the same number).
fn limit_against(
    from: Vector2<f64>,
    d: Vector2<f64>,
    reach: f64,
    seg: &Segment,
    start: f64,
) -> Vector2<f64> {
    if start < reach {
        let c = seg.closest_point(&from);
        let away = from - c;
        let n = away.norm();
        if n < 1e-12 {
            return d;
        }
        let normal = away / n;
        let inward = d.dot(&normal);
        return if inward < 0.0 { d - normal * inward } else { d };
    }
    let (t_worst, worst) = closest_approach(from, d, seg);
    if worst >= reach {
        return d;
    }
    // Clear on [0, t*), in overlap at t_worst: by convexity the boundary lies between.
    let (mut lo, mut hi) = (0.0_f64, t_worst);
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if seg.distance(&(from + d * mid)) >= reach {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    d * lo
}

/// The move parameter `t` in `[0, 1]` at which `from + t d` is closest to `seg`, and that
/// distance. For two segments the closest pair is at a crossing or involves an endpoint.
fn closest_approach(from: Vector2<f64>, d: Vector2<f64>, seg: &Segment) -> (f64, f64) {
    let move_seg = Segment {
        a: from,
        b: from + d,
    };
    let along = |q: Vector2<f64>| {
        let l2 = d.norm_squared();
        if l2 <= 0.0 {
            0.0
        } else {
            ((q - from).dot(&d) / l2).clamp(0.0, 1.0)
        }
    };
    let mut candidates = [0.0, 1.0, along(seg.a), along(seg.b), 0.0];
    if let Some(t) = crossing(&move_seg, seg) {
        candidates[4] = t;
    }
    candidates
        .iter()
        .map(|&t| (t, seg.distance(&(from + d * t))))
        .fold(
            (0.0, f64::INFINITY),
            |best, c| if c.1 < best.1 { c } else { best },
        )
}

/// Parameter along `m` where it crosses `s`, if the two segments cross.
fn crossing(m: &Segment, s: &Segment) -> Option<f64> {
    let r = m.b - m.a;
    let q = s.b - s.a;
    let denom = r.perp(&q);
    if denom.abs() < 1e-15 {
        return None;
    }
    let w = s.a - m.a;
    let t = w.perp(&q) / denom;
    let u = w.perp(&r) / denom;
    ((0.0..=1.0).contains(&t) && (0.0..=1.0).contains(&u)).then_some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot_at(x: f64, y: f64) -> RobotPath {
        RobotPath::of(
            &RobotDisc {
                position: Vector2::new(x, y),
                velocity: Vector2::zeros(),
                radius_m: 0.3,
            },
            0.4,
        )
    }

    #[test]
    fn a_move_found_surely_clear_is_one_the_exact_test_leaves_alone() {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(23);
        let mut v = |s: f64| Vector2::new(rng.random_range(-s..s), rng.random_range(-s..s));
        let (mut clear, mut cases) = (0, 0);
        while cases < 20_000 {
            let (from, d) = (v(3.0), v(1.0));
            let a = v(3.0);
            // Half of the cases a point (a pedestrian), half a wall.
            let seg = if cases % 2 == 0 {
                Segment { a, b: a }
            } else {
                Segment { a, b: a + v(4.0) }
            };
            let reach = 0.4;
            let start = seg.distance(&from);
            cases += 1;
            if surely_clear(from, d, reach, &seg) {
                clear += 1;
                assert_eq!(limit_against(from, d, reach, &seg, start), d, "{from} {d}");
            }
        }
        // The cheap test does find most clear moves.
        assert!(clear > 5_000, "{clear}");
    }

    #[test]
    fn a_move_into_the_robot_stops_short_of_contact() {
        let r = robot_at(1.0, 0.0);
        // A move straight through the robot to a clear point beyond it.
        let d = limit_step(
            Vector2::zeros(),
            Vector2::new(2.0, 0.0),
            0.2,
            Some(&r),
            &[],
            &[],
        );
        // Contact at centre distance 0.5, i.e. x = 0.5; the guard stops 1 mm before.
        assert!((d.x - (0.5 - ROBOT_CLEARANCE_M)).abs() < 1e-9, "{d}");
        assert!((d - r.path.a).norm() >= 0.5 + ROBOT_CLEARANCE_M - 1e-12);
    }

    #[test]
    fn the_guard_keeps_out_of_where_the_robot_is_going() {
        // A robot at x = 1 moving at 1 m/s toward +x sweeps to x = 1.4 in 0.4 s; a pedestrian
        // walking toward it from x = 3 stops 0.5 m + 1 mm short of x = 1.4, not of x = 1.
        let robot = RobotDisc {
            position: Vector2::new(1.0, 0.0),
            velocity: Vector2::new(1.0, 0.0),
            radius_m: 0.3,
        };
        let r = RobotPath::of(&robot, 0.4);
        let from = Vector2::new(3.0, 0.0);
        let d = limit_step(from, Vector2::new(-2.0, 0.0), 0.2, Some(&r), &[], &[]);
        let expected = 1.4 + 0.5 + ROBOT_CLEARANCE_M;
        assert!(((from + d).x - expected).abs() < 1e-9, "{d}");
    }

    #[test]
    fn a_clear_move_is_untouched_and_an_overlapping_agent_may_leave() {
        let r = robot_at(1.0, 0.0);
        let d = Vector2::new(0.0, 0.4);
        assert_eq!(limit_step(Vector2::zeros(), d, 0.2, Some(&r), &[], &[]), d);
        // Inside the robot's reach: moving away is allowed, moving closer is not.
        let p = Vector2::new(0.8, 0.0);
        let away = Vector2::new(-0.3, 0.0);
        assert_eq!(limit_step(p, away, 0.2, Some(&r), &[], &[]), away);
        let closer = limit_step(p, Vector2::new(0.1, 0.1), 0.2, Some(&r), &[], &[]);
        assert_eq!(
            closer,
            Vector2::new(0.0, 0.1),
            "only the sideways part is kept"
        );
    }

    #[test]
    fn a_move_into_another_pedestrian_stops_at_contact() {
        let other = Body {
            centre: Vector2::new(0.0, 1.0),
            radius_m: 0.2,
        };
        let d = limit_step(
            Vector2::zeros(),
            Vector2::new(0.0, 1.0),
            0.2,
            None,
            &[other],
            &[],
        );
        assert!((d.y - 0.6).abs() < 1e-9, "{d}");
    }

    #[test]
    fn a_move_through_a_wall_stops_at_the_radius() {
        let wall = Segment {
            a: Vector2::new(-5.0, 1.0),
            b: Vector2::new(5.0, 1.0),
        };
        let d = limit_step(
            Vector2::zeros(),
            Vector2::new(0.0, 3.0),
            0.25,
            None,
            &[],
            &[wall],
        );
        assert!((d.y - 0.75).abs() < 1e-9, "{d}");
        // A move past the end of the wall is untouched.
        let past = Vector2::new(0.0, 3.0);
        assert_eq!(
            limit_step(Vector2::new(6.0, 0.0), past, 0.25, None, &[], &[wall]),
            past
        );
    }
}
