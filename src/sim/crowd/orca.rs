//! Optimal reciprocal collision avoidance (van den Berg, Guy, Lin & Manocha 2011) through
//! [`super::orca_lp`], a trimmed copy of the half-planes and linear program of `dodgy_2d`
//! 0.5.5 (the maintained Rust port of RVO2) that gives its results bit for bit but reuses
//! its buffers ([`OrcaBuffers`], kept by the crowd from step to step) instead of
//! allocating per agent.
//!
//! Each reactive ORCA agent picks the velocity closest to its preferred one that keeps it
//! clear of its neighbours for `time_horizon_s` and of the walls for `wall_time_horizon_s`
//! (a linear program over velocity half-planes, speed capped at `max_speed_m_s`), then
//! holds it for the step. How the pieces map onto `dodgy_2d` (and the copy):
//!
//! - Avoidance responsibility: a reactive neighbour that avoids pedestrians shares the
//!   avoidance half and half (ORCA's reciprocity); a non-reactive pedestrian and the robot
//!   do not react, so the reactive agent takes all of it (responsibility 0 for them).
//! - Reciprocity, and why it is not left to `dodgy_2d`: since its commit b824f3b (2023,
//!   "Add an avoidance weight to agents", still so in 0.5.5) `dodgy_2d` applies the
//!   responsibility share only when the relative velocity is already inside the velocity
//!   obstacle; outside it each agent takes the whole correction `u`, where ORCA (and RVO2)
//!   has each take `u / 2`. Two reactive agents then both use up all the slack and can
//!   enter each other's velocity obstacle: 20 agents swapping across a circle overlapped by
//!   up to 0.35 m (radius 0.25 m, step 0.4 s; 0.02 m even at 0.1 s). So the share is
//!   applied here: a sharing neighbour is passed to `dodgy_2d` with responsibility 0 and
//!   its velocity moved by `-u / 2` ([`vo_correction`], RVO2's projection onto the
//!   velocity obstacle). The velocity obstacle is convex, so the moved relative velocity
//!   has the same closest boundary point, and `dodgy_2d`'s half-plane becomes exactly
//!   ORCA's (point `v + u / 2`, same normal), inside and outside the obstacle.
//! - Neighbours: the [`MAX_NEIGHBOURS`] nearest pedestrians within `neighbour_distance_m`
//!   (RVO2's `maxNeighbors`), plus the robot whenever the agent `sees_robot`, whatever its
//!   distance: the robot is the one neighbour never dropped. One pass over the others per
//!   agent keeps the nearest in a sorted list of at most [`MAX_NEIGHBOURS`] (the same
//!   neighbours, in the same order, as a full sort) and collects the pedestrians its guarded
//!   move could touch, so the guard does not scan everyone again; the buffers are reused
//!   from agent to agent and from step to step.
//! - Walls: each [`Segment`] is a two-vertex closed obstacle (solid on both sides, as in
//!   RVO2), kept when it is within reach of the agent in `wall_time_horizon_s`; the
//!   obstacle margin is the agent's radius.
//! - Precision: `dodgy_2d` works in `f32` (glam), so positions are taken relative to the
//!   first ORCA agent of the step before the conversion, and results converted back.
//! - Determinism: `dodgy_2d` draws a random direction (thread-local RNG) only when two
//!   agents overlap with exactly the relative velocity that would bring their centres
//!   together in one step (the copy takes `+x` there); a neighbour whose centre coincides
//!   with the agent's is moved by [`COINCIDENT_NUDGE_M`] along a direction fixed by the
//!   two indices, so that case is never reached. No randomness is involved.

use nalgebra::Vector2;

use super::grid::{CellGrid, Others, search_radius};
use super::orca_lp::{AvoidanceOptions, LpAgent, V2, Workspace};
use super::{Agent, Behavior, OrcaParams, RobotDisc};
use crate::sim::geometry::Segment;

/// Most pedestrians an agent considers (RVO2's `maxNeighbors`; CrowdNav uses 10 too).
pub const MAX_NEIGHBOURS: usize = 10;
/// Added to every radius inside ORCA (m), as CrowdNav's ORCA does (`radius + 0.01`), so
/// that rounding in the `f32` half-planes keeps the discs apart rather than in contact.
pub const SAFETY_MARGIN_M: f64 = 0.01;
/// Relative margin on a squared distance beyond which its rounded square root is surely
/// larger than that of the unenlarged one (a few ulps suffice; see [`nearest`]).
const PRUNE_MARGIN: f64 = 1e-12;
/// Offset given to a neighbour whose centre coincides with the agent's (m).
pub const COINCIDENT_NUDGE_M: f64 = 1e-4;

impl Default for OrcaParams {
    /// Defaults of the ORCA baseline of CrowdNav (Chen, Liu, Kreiss & Alahi 2019), the
    /// common reference in crowd navigation: `time_horizon_s` = 5 s,
    /// `wall_time_horizon_s` = 5 s, `neighbour_distance_m` = 10 m (with 10 neighbours,
    /// [`MAX_NEIGHBOURS`]).
    fn default() -> Self {
        OrcaParams {
            time_horizon_s: 5.0,
            wall_time_horizon_s: 5.0,
            neighbour_distance_m: 10.0,
        }
    }
}

/// ORCA's buffers, reused from agent to agent and from step to step (kept by the crowd,
/// see [`super::StepBuffers`]); nothing in them carries over from one step to the next.
#[derive(Debug, Default)]
pub struct OrcaBuffers {
    /// The step's result.
    pub(super) moves: OrcaMoves,
    /// Every wall as a two-vertex closed obstacle, relative to the step's origin.
    walls: Vec<[V2; 2]>,
    /// Those within reach of the present agent.
    reachable: Vec<[V2; 2]>,
    /// The present agent's nearest pedestrians as `(centre distance, index)`, in that order.
    near: Vec<(f64, usize)>,
    /// The cell list of the step's positions.
    grid: CellGrid,
    /// Them, and the robot, as ORCA sees them.
    neighbours: Vec<LpAgent>,
    /// The half-planes and the linear program's constraints.
    lp: Workspace,
}

/// The new velocities of the ORCA agents, and for each the pedestrians its guarded move
/// could touch.
#[derive(Debug, Default)]
pub(super) struct OrcaMoves {
    /// `(index, velocity)` of every ORCA agent, in slice order.
    pub moves: Vec<(usize, Vector2<f64>)>,
    /// Guard candidates of the `k`-th move: `candidates[starts[k]..starts[k + 1]]`.
    starts: Vec<usize>,
    candidates: Vec<usize>,
}

impl OrcaMoves {
    /// Every pedestrian that the `k`-th mover could touch in its move, in slice order
    /// (those within reach once it and they have moved at most their speed caps).
    pub(super) fn candidates(&self, k: usize) -> &[usize] {
        &self.candidates[self.starts[k]..self.starts[k + 1]]
    }

    fn clear(&mut self) {
        self.moves.clear();
        self.starts.clear();
        self.starts.push(0);
        self.candidates.clear();
    }
}

fn f32v(v: Vector2<f64>) -> V2 {
    V2::new(v.x as f32, v.y as f32)
}

/// New velocities of the ORCA agents, from the state at the start of the step, into
/// `bufs.moves`; nothing is moved here. One pass over the other agents per agent gives
/// both its nearest neighbours and its guard candidates.
pub(super) fn velocities(
    agents: &[Agent],
    robot: Option<&RobotDisc>,
    walls: &[Segment],
    dt_s: f64,
    bufs: &mut OrcaBuffers,
) {
    bufs.moves.clear();
    let is_orca = |a: &Agent| matches!(a.behavior, Some(Behavior::Orca(_)));
    let Some(first) = agents.iter().find(|a| is_orca(a)) else {
        return;
    };
    // `f32` inside: positions relative to the first ORCA agent of the step.
    let origin = first.position;
    bufs.walls.clear();
    bufs.walls.extend(
        walls
            .iter()
            .map(|w| [f32v(w.a - origin), f32v(w.b - origin)]),
    );
    bufs.grid.build(agents);
    let others = Others::of(agents);
    for (i, a) in agents.iter().enumerate() {
        let Some(Behavior::Orca(p)) = a.behavior else {
            continue;
        };
        let OrcaBuffers {
            moves,
            near,
            walls: all,
            reachable,
            grid,
            ..
        } = &mut *bufs;
        let search = Search {
            grid,
            others: &others,
            dt_s,
        };
        nearest(agents, i, &p, &search, near, &mut moves.candidates);
        moves.starts.push(moves.candidates.len());
        let reach = p.wall_time_horizon_s * a.max_speed_m_s + a.radius_m;
        reachable.clear();
        reachable.extend(
            walls
                .iter()
                .zip(all.iter())
                .filter(|(w, _)| w.distance(&a.position) <= reach)
                .map(|(_, o)| *o),
        );
        let v = velocity(agents, i, &p, robot, origin, dt_s, bufs);
        bufs.moves.moves.push((i, v));
    }
}

/// What a neighbour search of one step looks in.
struct Search<'a> {
    grid: &'a CellGrid,
    others: &'a Others,
    dt_s: f64,
}

/// The [`MAX_NEIGHBOURS`] nearest pedestrians of agent `i` within its neighbour distance
/// into `near` (sorted by distance, then index), and every pedestrian its guarded move
/// could touch appended to `candidates` in slice order (see [`super::guard::bodies_near`]);
/// nothing when it does not avoid pedestrians.
///
/// The grid search visits everyone within the larger of the guard's reach and the
/// distance a nearer neighbour could still have (the neighbour distance until the list is
/// full, then the distance of its farthest), in ring order; the nearest are kept by
/// distance then index, a total order, so the list is that of a full sort whatever the
/// order of the visits, and the candidates are sorted back into slice order.
fn nearest(
    agents: &[Agent],
    i: usize,
    p: &OrcaParams,
    s: &Search<'_>,
    near: &mut Vec<(f64, usize)>,
    candidates: &mut Vec<usize>,
) {
    near.clear();
    let a = &agents[i];
    if !a.avoids_pedestrians {
        return;
    }
    let first = candidates.len();
    let touch = s.others.touch_bound(a, s.dt_s);
    // Squared distance and index of the farthest kept neighbour once the list is full, and
    // that squared distance enlarged by [`PRUNE_MARGIN`]: a candidate with a larger squared
    // distance and a larger index, or with a squared distance beyond the enlarged one
    // (whose rounded square root is then larger too), cannot enter.
    let mut worst = (f64::INFINITY, usize::MAX, f64::INFINITY);
    let mut radius = search_radius(touch, p.neighbour_distance_m);
    let (ra, va) = (a.radius_m, a.max_speed_m_s);
    let mut kept = Kept::default();
    s.grid.search(a.position, radius, |b| {
        let j = b.index;
        if j == i {
            return radius;
        }
        let (dx, dy) = (b.position.x - a.position.x, b.position.y - a.position.y);
        let d2 = dx * dx + dy * dy;
        let moves = super::closing_in_step(va, b.move_speed_m_s, s.dt_s);
        let reach = ra + b.radius_m + moves;
        if d2 <= reach * reach {
            candidates.push(j);
        }
        if d2 > worst.0 && (j > worst.1 || d2 > worst.2) {
            return radius;
        }
        let d = (b.position - a.position).norm();
        if d > p.neighbour_distance_m || !kept.insert(NearKey::of(d, j)) {
            return radius;
        }
        if let Some(last) = kept.full_last() {
            let (dw, w) = last.decode();
            let w2 = (agents[w].position - a.position).norm_squared();
            worst = (w2, w, w2 * (1.0 + PRUNE_MARGIN));
            radius = touch.max(dw);
        }
        radius
    });
    near.extend(kept.keys[..kept.len].iter().map(|k| k.decode()));
    candidates[first..].sort_unstable();
}

/// A neighbour `(d, j)` as one integer whose order is that of `(d.total_cmp(..), j)`:
/// the key of `f64::total_cmp` (its bits, the lower 63 flipped when the sign is set, then
/// the sign flipped to order as unsigned) above the index.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord)]
struct NearKey(u128);

impl NearKey {
    /// The total-order transform of `f64::total_cmp`; it is its own inverse.
    fn flip(bits: u64) -> u64 {
        bits ^ (((bits as i64 >> 63) as u64) >> 1)
    }

    fn of(d: f64, j: usize) -> Self {
        let key = Self::flip(d.to_bits()) ^ (1 << 63);
        NearKey((u128::from(key) << 64) | j as u128)
    }

    fn decode(self) -> (f64, usize) {
        let key = ((self.0 >> 64) as u64) ^ (1 << 63);
        (f64::from_bits(Self::flip(key)), self.0 as u64 as usize)
    }
}

/// The nearest neighbours kept so far, sorted, at most [`MAX_NEIGHBOURS`].
#[derive(Debug, Default)]
struct Kept {
    keys: [NearKey; MAX_NEIGHBOURS],
    len: usize,
}

impl Kept {
    /// Insert `c` in order, dropping the farthest when full; `false` (nothing changed)
    /// when the list is full and `c` comes after all of it. Keys are distinct (the indices
    /// are), so this keeps the first [`MAX_NEIGHBOURS`] of a full sort.
    fn insert(&mut self, c: NearKey) -> bool {
        let mut k = if self.len < MAX_NEIGHBOURS {
            self.len += 1;
            self.len - 1
        } else if c < self.keys[MAX_NEIGHBOURS - 1] {
            MAX_NEIGHBOURS - 1
        } else {
            return false;
        };
        while k > 0 && c < self.keys[k - 1] {
            self.keys[k] = self.keys[k - 1];
            k -= 1;
        }
        self.keys[k] = c;
        true
    }

    /// The farthest kept neighbour once the list is full.
    fn full_last(&self) -> Option<NearKey> {
        (self.len == MAX_NEIGHBOURS).then(|| self.keys[MAX_NEIGHBOURS - 1])
    }
}

/// The velocity of agent `i` among the neighbours in `bufs.near`, the robot and the walls
/// in `bufs.reachable`, all relative to `origin`.
fn velocity(
    agents: &[Agent],
    i: usize,
    p: &OrcaParams,
    robot: Option<&RobotDisc>,
    origin: Vector2<f64>,
    dt_s: f64,
    bufs: &mut OrcaBuffers,
) -> Vector2<f64> {
    let a = &agents[i];
    let me = LpAgent {
        position: f32v(a.position - origin),
        velocity: f32v(a.velocity),
        radius: (a.radius_m + SAFETY_MARGIN_M) as f32,
        avoidance_responsibility: 1.0,
    };
    neighbours(agents, i, p, origin, dt_s, &bufs.near, &mut bufs.neighbours);
    if let Some(r) = robot.filter(|_| a.sees_robot) {
        let mut pos = r.position;
        if (pos - a.position).norm() < COINCIDENT_NUDGE_M {
            pos = a.position + Vector2::new(COINCIDENT_NUDGE_M, 0.0);
        }
        bufs.neighbours.push(LpAgent {
            position: f32v(pos - origin),
            velocity: f32v(r.velocity),
            radius: (r.radius_m + SAFETY_MARGIN_M) as f32,
            avoidance_responsibility: 0.0,
        });
    }
    let options = AvoidanceOptions {
        obstacle_margin: (a.radius_m + SAFETY_MARGIN_M) as f32,
        time_horizon: p.time_horizon_s as f32,
        obstacle_time_horizon: p.wall_time_horizon_s as f32,
    };
    let v = me.avoiding_velocity(
        &bufs.neighbours,
        &bufs.reachable,
        f32v(a.preferred_velocity),
        a.max_speed_m_s as f32,
        dt_s as f32,
        &options,
        &mut bufs.lp,
    );
    let v = Vector2::new(f64::from(v.x), f64::from(v.y));
    // The f32 speed cap may exceed the f64 one by an ulp.
    let s = v.norm();
    if s > a.max_speed_m_s {
        v * (a.max_speed_m_s / s)
    } else {
        v
    }
}

/// The pedestrians `near` agent `i` as ORCA sees them, relative to `origin`, into `out`.
fn neighbours(
    agents: &[Agent],
    i: usize,
    p: &OrcaParams,
    origin: Vector2<f64>,
    dt_s: f64,
    near: &[(f64, usize)],
    out: &mut Vec<LpAgent>,
) {
    let a = &agents[i];
    out.clear();
    for &(d, j) in near {
        let b = &agents[j];
        let mut pos = b.position;
        if d < COINCIDENT_NUDGE_M {
            let sign = if j > i { 1.0 } else { -1.0 };
            pos = a.position + Vector2::new(sign * COINCIDENT_NUDGE_M, 0.0);
        }
        let mut vel = b.velocity;
        if b.behavior.is_some() && b.avoids_pedestrians {
            let rel_vel = a.velocity - b.velocity;
            let r = a.radius_m + b.radius_m + 2.0 * SAFETY_MARGIN_M;
            vel -= vo_correction(pos - a.position, rel_vel, r, p.time_horizon_s, dt_s) * 0.5;
        }
        out.push(LpAgent {
            position: f32v(pos - origin),
            velocity: f32v(vel),
            radius: (b.radius_m + SAFETY_MARGIN_M) as f32,
            avoidance_responsibility: 0.0,
        });
    }
}

/// ORCA's `u` (van den Berg et al. 2011; RVO2's `Agent::computeNewVelocity`): the smallest
/// change of the relative velocity `rel_vel` (agent minus neighbour) that takes it to the
/// boundary of the velocity obstacle of a neighbour at `rel_pos` (neighbour minus agent),
/// sum of radii `r`, horizon `tau`; when the two already overlap, the obstacle is the one
/// of the next step `dt`.
#[inline]
pub fn vo_correction(
    rel_pos: Vector2<f64>,
    rel_vel: Vector2<f64>,
    r: f64,
    tau: f64,
    dt: f64,
) -> Vector2<f64> {
    let dist2 = rel_pos.norm_squared();
    let r2 = r * r;
    if dist2 <= r2 {
        // Overlap: project onto the cut-off circle of one step.
        let w = rel_vel - rel_pos / dt;
        let n = w.norm();
        let normal = if n > 0.0 {
            w / n
        } else {
            Vector2::new(1.0, 0.0)
        };
        return normal * (r / dt) - w;
    }
    let w = rel_vel - rel_pos / tau;
    let w2 = w.norm_squared();
    let dot = w.dot(&rel_pos);
    if dot < 0.0 && dot * dot > r2 * w2 {
        // Project onto the cut-off circle.
        let n = w.norm();
        let normal = if n > 0.0 {
            w / n
        } else {
            Vector2::new(1.0, 0.0)
        };
        return normal * (r / tau) - w;
    }
    // Project onto the nearer leg of the cone.
    let leg = (dist2 - r2).sqrt();
    let side = if rel_pos.perp(&w) >= 0.0 { 1.0 } else { -1.0 };
    let dir = (rel_pos * (leg * side) + Vector2::new(-rel_pos.y, rel_pos.x) * r) / dist2;
    rel_vel.dot(&dir) * dir - rel_vel
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn a_near_key_orders_as_total_cmp_then_index_and_decodes_to_its_bits() {
        let ds = [
            0.0,
            -0.0,
            1e-300,
            0.5,
            0.5 + f64::EPSILON,
            3.0,
            f64::INFINITY,
            f64::NAN,
            -f64::NAN,
            -2.0,
            f64::NEG_INFINITY,
        ];
        let pairs: Vec<(f64, usize)> = ds
            .iter()
            .flat_map(|&d| [(d, 0), (d, 7), (d, usize::MAX)])
            .collect();
        for &x in &pairs {
            let (d, j) = NearKey::of(x.0, x.1).decode();
            assert_eq!((d.to_bits(), j), (x.0.to_bits(), x.1));
            for &y in &pairs {
                let want = x.0.total_cmp(&y.0).then(x.1.cmp(&y.1));
                let got = NearKey::of(x.0, x.1).cmp(&NearKey::of(y.0, y.1));
                assert_eq!(got, want, "{x:?} {y:?}");
            }
        }
    }

    #[test]
    fn the_nearest_neighbours_are_those_of_a_full_sort() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let p = OrcaParams {
            neighbour_distance_m: 4.0,
            ..OrcaParams::default()
        };
        let agents: Vec<Agent> = (0..40)
            .map(|k| Agent {
                // Two agents share a position, so ties in distance are broken by index.
                position: if k == 7 || k == 8 {
                    Vector2::new(1.0, 1.0)
                } else {
                    Vector2::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0))
                },
                velocity: Vector2::zeros(),
                radius_m: 0.2,
                preferred_velocity: Vector2::zeros(),
                max_speed_m_s: 1.5,
                behavior: (k % 3 != 0).then_some(Behavior::Orca(p)),
                sees_robot: true,
                avoids_pedestrians: true,
                recorded: None,
            })
            .collect();
        let (mut near, mut candidates) = (Vec::new(), Vec::new());
        let mut grid = CellGrid::default();
        grid.build(&agents);
        let others = Others::of(&agents);
        let search = Search {
            grid: &grid,
            others: &others,
            dt_s: 0.4,
        };
        for i in 0..agents.len() {
            candidates.clear();
            nearest(&agents, i, &p, &search, &mut near, &mut candidates);
            let a = &agents[i];
            let mut all: Vec<(f64, usize)> = (0..agents.len())
                .filter(|&j| j != i)
                .map(|j| ((agents[j].position - a.position).norm(), j))
                .filter(|&(d, _)| d <= p.neighbour_distance_m)
                .collect();
            all.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
            all.truncate(MAX_NEIGHBOURS);
            assert_eq!(near, all, "agent {i}");
            // Guard candidates: everyone within both radii and both moves, in index order.
            let within: Vec<usize> = (0..agents.len())
                .filter(|&j| {
                    let b = &agents[j];
                    let moves = 1.5 * 0.4 + if b.behavior.is_some() { 1.5 * 0.4 } else { 0.0 };
                    j != i && (b.position - a.position).norm() <= 0.4 + moves
                })
                .collect();
            assert_eq!(candidates, within, "agent {i}");
        }
    }
}
