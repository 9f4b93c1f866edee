//! The social force model: Helbing & Molnár (1995) with the circular interaction and the
//! anisotropy of Helbing, Farkas & Vicsek (2000).
//!
//! Each reactive pedestrian `i` accelerates as
//!
//! ```text
//! dv_i/dt = (v0_i - v_i) / tau                                         (drive)
//!         + sum_j  A exp((r_ij - d_ij) / B) w(phi_ij) (n_ij + k max(cos phi_ij, 0) t_i)
//!         + sum_W  A_w exp(-d_iW / B_w) n_iW                             (walls)
//! w(phi)  = lambda + (1 - lambda) (1 + cos phi) / 2
//! ```
//!
//! with `v0_i` its preferred velocity (set by the driver), `d_ij` the centre distance,
//! `r_ij` the sum of radii, `n_ij` the unit vector from `j` to `i`, `phi_ij` the angle
//! between `i`'s walking direction and the direction to `j` (so `w = 1` straight ahead
//! and `lambda` straight behind), `d_iW` the distance from `i`'s centre to wall `W` and
//! `n_iW` the unit vector from the wall's closest point to `i`; `t_i` is the unit vector
//! to the right of the walking direction and `k` = [`RIGHT_HAND_BIAS`] a small preference
//! for evading to the right (which breaks the exact head-on standstill). The robot is one more `j`
//! (with its own radius) when `sees_robot`; the other pedestrians, reactive or not, count
//! when `avoids_pedestrians`. The speed never exceeds `max_speed_m_s`.
//!
//! Walls and reactive replays: a replayed pedestrian's recording already shows how the
//! person kept off the walls, so for one ([`super::Agent::recorded`]) the wall term is
//! only what the wall pushes beyond what it pushed at the recorded position `r` at that
//! instant, `sum_W A_w max(exp(-d_iW / B_w) - exp(-d_rW / B_w), 0) n_iW`: nothing while
//! it walks on its recording, a push back out when the robot crowds it toward a wall.
//! Applied whole, the wall force pushed HERMES corridor replays 0.147 m off their
//! recordings on average with no robot present. The plain vector difference
//! `F_wall(i) - F_wall(r)` is not used: where a recording passes closer to a wall than
//! the disc's radius allows (the guard keeps the disc out), or around a wall's end, the
//! subtracted force pushed pedestrians into the wall and round its end to the far side
//! (errors up to 6 m).
//!
//! Integration: the step `dt` is split into substeps of at most [`MAX_SUBSTEP_S`]; in each,
//! the drive is integrated exactly (`v0 + (v - v0) exp(-h / tau)`, stable for any `tau`),
//! the forces as constant accelerations, and the position with the new velocity
//! (semi-implicit Euler), then the move passes the contact guard ([`super::guard`]).
//! Everything another agent exerts is evaluated at the start of the substep, for all
//! agents at once. Non-reactive agents and the robot stay where they are for the step.
//!
//! Interactions weaker than [`NEGLIGIBLE_ACCEL_M_S2`] even at the closest approach
//! possible within the step are skipped (a neighbour list built once per step).

use nalgebra::Vector2;

use super::strips::Strips;
use super::{Agent, Behavior, RobotDisc, SocialForceParams, guard};
use crate::sim::geometry::Segment;

/// Longest substep of the integration (s). At 1.3 m/s a pedestrian moves 0.26 m in one
/// substep, under the default interaction range `B` = 0.3 m (0.1 s substeps gave the same
/// known answers at twice the cost).
pub const MAX_SUBSTEP_S: f64 = 0.2;
/// Interactions below this acceleration (m/s^2) at the closest possible approach within
/// the step are left out.
pub const NEGLIGIBLE_ACCEL_M_S2: f64 = 1e-3;
/// Sideways share of the repulsion from a body ahead, to the right of the walking
/// direction (dimensionless, times `cos phi`): the preference for evading to the right that
/// Helbing & Molnár (1995) name as the cause of lane formation. Without it two pedestrians
/// exactly head-on meet only longitudinal forces and stop face to face (measured: they
/// halted 0.37 m short of each other's start line and never passed).
pub const RIGHT_HAND_BIAS: f64 = 0.1;
/// Below this speed (m/s) the walking direction for the anisotropy is the preferred
/// velocity's (and with neither, the pedestrian weighs every direction fully).
const DIRECTION_MIN_SPEED_M_S: f64 = 1e-3;

impl Default for SocialForceParams {
    /// Literature defaults.
    ///
    /// - `tau_s` = 0.5 s: relaxation time of Helbing & Molnár (1995), also used by Helbing
    ///   et al. (2000).
    /// - `a_m_s2` = 7.0 m/s^2 and `b_m` = 0.3 m: the strength `V0 / sigma` (2.1 m^2/s^2 /
    ///   0.3 m) and range `sigma` of Helbing & Molnár's (1995) pedestrian potential, here in
    ///   the circular form of Helbing et al. (2000), measured from the body surfaces.
    /// - `lambda` = 0.5: the weight Helbing & Molnár (1995) give to what is outside the field
    ///   of view (their `c`), as the weight straight behind in the smooth anisotropy of
    ///   Helbing et al. (2000).
    /// - `wall_a_m_s2` = 50 m/s^2 and `wall_b_m` = 0.2 m: the wall potential of Helbing &
    ///   Molnár (1995), `U0 = 10 m^2/s^2` and `R = 0.2 m`, as the force `U0 / R exp(-d / R)`.
    fn default() -> Self {
        SocialForceParams {
            tau_s: 0.5,
            a_m_s2: 7.0,
            b_m: 0.3,
            lambda: 0.5,
            wall_a_m_s2: 50.0,
            wall_b_m: 0.2,
        }
    }
}

/// Per-step state of the social force agents: who they are and whom each may feel. Kept
/// by the crowd ([`super::StepBuffers`]) and refilled every step, so that a step allocates
/// nothing once the buffers have grown; nothing in it carries over from one step to the
/// next.
#[derive(Debug, Default)]
pub struct SfStep {
    /// Indices (into the agent slice) of the social force agents.
    movers: Vec<usize>,
    /// Their parameters, in the order of `movers`.
    params: Vec<SocialForceParams>,
    /// Surface distance beyond which each one's repulsion is negligible (m).
    ranges: Vec<f64>,
    /// Neighbour list: `neighbours[starts[k]..starts[k + 1]]` for mover `k`.
    starts: Vec<usize>,
    neighbours: Vec<usize>,
    /// Guard candidates, `guard_near[guard_starts[k]..guard_starts[k + 1]]` for mover `k`:
    /// every pedestrian its guarded move could touch (see [`Self::fill`]), in slice order.
    guard_starts: Vec<usize>,
    guard_near: Vec<usize>,
    /// Forces of the current substep, in the order of `movers`.
    accel: Vec<Vector2<f64>>,
    /// Where each mover was at the start of the step.
    start: Vec<Vector2<f64>>,
    /// Scratch space of the guard.
    guard_bodies: Vec<guard::Body>,
    /// Every agent's position, radius and move cap at the start of the step, in slice
    /// order, for the scan of all pairs.
    bodies: Bodies,
    /// `exp(-h / tau_s)` of each mover for the substep length `h`.
    decay: Vec<f64>,
    /// The agents by strips across `x`, for the scan of all pairs.
    strips: Strips,
}

/// Every agent as the scan of all pairs reads it, in slice order, and the `x` of each
/// position (for the strips).
#[derive(Debug, Default)]
struct Bodies {
    all: Vec<Disc>,
    xs: Vec<f64>,
}

/// An agent's position, radius (m) and [`super::move_speed`] (m/s; 0 for a non-reactive
/// one).
#[derive(Debug, Clone, Copy)]
struct Disc {
    position: Vector2<f64>,
    radius_m: f64,
    speed_m_s: f64,
}

/// Move every social force agent by `dt_s` (see the module documentation), in the step
/// state `st` (refilled here). Inlined into [`super::step_in`], as before the ORCA buffers
/// were kept across steps (out of line it cost 2 % more instructions per bench step).
#[inline]
pub(super) fn advance(
    st: &mut SfStep,
    agents: &mut [Agent],
    robot: Option<&RobotDisc>,
    around: &guard::Surroundings<'_>,
    dt_s: f64,
) {
    if !st.fill(agents, dt_s) {
        return;
    }
    let substeps = (dt_s / MAX_SUBSTEP_S).ceil().max(1.0) as usize;
    let h = dt_s / substeps as f64;
    st.decay.clear();
    st.decay
        .extend(st.params.iter().map(|p| (-h / p.tau_s).exp()));
    for k in 0..substeps {
        st.forces(agents, robot, around.walls, k as f64 * h);
        st.integrate(agents, around, h);
    }
}

impl SfStep {
    /// Refill for the agents at the start of a step; `false` when none is a social force
    /// agent.
    ///
    /// Besides its interaction neighbours, each mover gets the pedestrians its guarded
    /// move could touch: those within both radii and both moves at their speed caps
    /// ([`super::closing_in_step`]). Within the step a mover's straight move from its start
    /// is at most its speed cap times `dt_s` long, and another pedestrian is at most its
    /// own cap times `dt_s` from where it started, so every body the guard keeps
    /// ([`guard::bodies_near`]) is among them, in the same (slice) order.
    fn fill(&mut self, agents: &[Agent], dt_s: f64) -> bool {
        self.movers.clear();
        self.params.clear();
        for (i, a) in agents.iter().enumerate() {
            if let Some(Behavior::SocialForce(p)) = a.behavior {
                self.movers.push(i);
                self.params.push(p);
            }
        }
        if self.movers.is_empty() {
            return false;
        }
        self.ranges.clear();
        self.ranges
            .extend(self.params.iter().map(interaction_range));
        self.starts.clear();
        self.neighbours.clear();
        self.guard_starts.clear();
        self.guard_near.clear();
        self.starts.push(0);
        self.guard_starts.push(0);
        let Self { bodies: b, .. } = self;
        b.all.clear();
        b.all.extend(agents.iter().map(|a| Disc {
            position: a.position,
            radius_m: a.radius_m,
            // The other's move in `reach_in_step`: a non-reactive one does not move.
            speed_m_s: if a.behavior.is_some() {
                a.max_speed_m_s
            } else {
                0.0
            },
        }));
        b.xs.clear();
        b.xs.extend(agents.iter().map(|a| a.position.x));
        self.strips
            .build(&self.bodies.xs, self.scan_reach(agents, dt_s));
        for k in 0..self.movers.len() {
            let (i, p) = (self.movers[k], &self.params[k]);
            let a = &agents[i];
            if a.avoids_pedestrians && p.a_m_s2 > NEGLIGIBLE_ACCEL_M_S2 {
                self.scan(i, a, self.ranges[k], dt_s);
            }
            self.starts.push(self.neighbours.len());
            self.guard_starts.push(self.guard_near.len());
        }
        self.accel.clear();
        self.accel.resize(self.movers.len(), Vector2::zeros());
        self.start.clear();
        self.start
            .extend(self.movers.iter().map(|&i| agents[i].position));
        true
    }

    /// At least every `reach` and `touch` of [`Self::scan`] (the same sums of the largest
    /// terms: rounding is monotone, so each computed sum is at most this one).
    fn scan_reach(&self, agents: &[Agent], dt_s: f64) -> f64 {
        let b = &self.bodies;
        let (mut range, mut ra, mut va) = (0.0, 0.0, 0.0);
        for (k, (&i, p)) in self.movers.iter().zip(&self.params).enumerate() {
            let a = &agents[i];
            if a.avoids_pedestrians && p.a_m_s2 > NEGLIGIBLE_ACCEL_M_S2 {
                range = max_or_nan(range, self.ranges[k]);
                ra = max_or_nan(ra, a.radius_m);
                va = max_or_nan(va, a.max_speed_m_s);
            }
        }
        let rb = b.all.iter().fold(0.0, |m, d| max_or_nan(m, d.radius_m));
        let vb = b.all.iter().fold(0.0, |m, d| max_or_nan(m, d.speed_m_s));
        let moves = super::closing_in_step(va, vb, dt_s);
        // A NaN term makes the bound NaN: one strip, the scan of all pairs.
        max_or_nan(range + ra + rb + moves, ra + rb + moves)
    }

    /// Append to the lists of mover `i` (`a`, repulsion range `range`) every other agent in
    /// reach of its repulsion, and every one its guarded move could touch (see
    /// [`Self::fill`]), in slice order, testing only those of its strip window.
    ///
    /// Without branches on the tests (half of them go either way in a crowd, which the
    /// branch predictor cannot guess): every index is written at the end of each list,
    /// which grows only when the test holds.
    fn scan(&mut self, i: usize, a: &Agent, range: f64, dt_s: f64) {
        let b = &self.bodies;
        let (ra, va) = (a.radius_m, a.max_speed_m_s);
        let window = self.strips.window(a.position.x);
        let count: usize = window.iter().map(|w| w.count_ones() as usize).sum();
        let (mut n, mut g) = (self.neighbours.len(), self.guard_near.len());
        self.neighbours.resize(n + count, 0);
        self.guard_near.resize(g + count, 0);
        for (w, &word) in window.iter().enumerate() {
            let mut m = word;
            while m != 0 {
                let j = w * 64 + m.trailing_zeros() as usize;
                m &= m - 1;
                let Disc {
                    position: pb,
                    radius_m: rb,
                    speed_m_s: vb,
                } = b.all[j];
                let d2 = (a.position - pb).norm_squared();
                let moves = super::closing_in_step(va, vb, dt_s);
                let reach = range + ra + rb + moves;
                let touch = ra + rb + moves;
                self.neighbours[n] = j;
                n += usize::from(j != i && d2 < reach * reach);
                self.guard_near[g] = j;
                g += usize::from(j != i && d2 <= touch * touch);
            }
        }
        self.neighbours.truncate(n);
        self.guard_near.truncate(g);
    }

    /// Interaction and wall forces on every mover, from the positions at this instant,
    /// `t_s` into the step.
    fn forces(&mut self, agents: &[Agent], robot: Option<&RobotDisc>, walls: &[Segment], t_s: f64) {
        for (k, &i) in self.movers.iter().enumerate() {
            let a = &agents[i];
            let p = &self.params[k];
            let dir = walking_direction(a);
            let mut f = Vector2::zeros();
            let range = self.ranges[k];
            for &j in &self.neighbours[self.starts[k]..self.starts[k + 1]] {
                let b = &agents[j];
                let r_ij = a.radius_m + b.radius_m;
                let reach = range + r_ij;
                let diff = a.position - b.position;
                let d2 = diff.norm_squared();
                if d2 < reach * reach {
                    f += repulsion_from(dir, diff, d2.sqrt(), r_ij, p);
                }
            }
            if let Some(r) = robot.filter(|_| a.sees_robot) {
                f += repulsion(a, dir, r.position, a.radius_m + r.radius_m, p);
            }
            match a.recorded {
                None => {
                    for w in walls {
                        f += wall_repulsion(w, a.position, None, p);
                    }
                }
                Some(r) => {
                    let at = r.at(t_s);
                    for w in walls {
                        f += wall_repulsion(w, a.position, Some(at), p);
                    }
                }
            }
            self.accel[k] = f;
        }
    }

    /// One substep of length `h` for every mover. The guard keeps the straight move from
    /// the step's start to the substep's end clear (that move is what the episode checks).
    fn integrate(&mut self, agents: &mut [Agent], around: &guard::Surroundings<'_>, h: f64) {
        for (k, &i) in self.movers.iter().enumerate() {
            let a = &agents[i];
            let p = &self.params[k];
            let v0 = a.preferred_velocity;
            let mut v = v0 + (a.velocity - v0) * self.decay[k] + self.accel[k] * h;
            let s = v.norm();
            if s > a.max_speed_m_s {
                v *= a.max_speed_m_s / s;
            }
            // Every pedestrian within reach of this step's move is in the guard list
            // (built with the whole step's travel), unless the repulsion is off.
            let list = &self.guard_near[self.guard_starts[k]..self.guard_starts[k + 1]];
            let candidates = (p.a_m_s2 > NEGLIGIBLE_ACCEL_M_S2).then_some(list);
            let d = v * h;
            let from = self.start[k];
            let chord = a.position + d - from;
            let bodies = &mut self.guard_bodies;
            let g = guard::guarded(agents, i, from, chord, around, bodies, candidates);
            let a = &mut agents[i];
            if g == chord {
                a.velocity = d / h;
                a.position += d;
            } else {
                let next = from + g;
                a.velocity = (next - a.position) / h;
                a.position = next;
            }
        }
    }
}

/// The larger of `m` and `x`, NaN when either is (where `f64::max` would drop a NaN).
fn max_or_nan(m: f64, x: f64) -> f64 {
    if x > m || x.is_nan() { x } else { m }
}

/// Surface distance at which the repulsion falls to [`NEGLIGIBLE_ACCEL_M_S2`] (m).
fn interaction_range(p: &SocialForceParams) -> f64 {
    if p.a_m_s2 > NEGLIGIBLE_ACCEL_M_S2 {
        p.b_m * (p.a_m_s2 / NEGLIGIBLE_ACCEL_M_S2).ln()
    } else {
        0.0
    }
}

/// Acceleration from wall `w` on a pedestrian centred at `at`; with `recorded`, only the
/// part beyond the wall's push at that recorded position (see the module documentation).
fn wall_repulsion(
    w: &Segment,
    at: Vector2<f64>,
    recorded: Option<Vector2<f64>>,
    p: &SocialForceParams,
) -> Vector2<f64> {
    let away = at - w.closest_point(&at);
    let d = away.norm();
    if d <= 1e-12 {
        return Vector2::zeros();
    }
    let push = |d: f64| (-d / p.wall_b_m).exp();
    let strength = match recorded {
        None => push(d),
        Some(r) => (push(d) - push(w.distance(&r))).max(0.0),
    };
    away / d * (p.wall_a_m_s2 * strength)
}

/// Unit walking direction of `a`, if it has one.
fn walking_direction(a: &Agent) -> Option<Vector2<f64>> {
    [a.velocity, a.preferred_velocity]
        .into_iter()
        .find(|v| v.norm() > DIRECTION_MIN_SPEED_M_S)
        .map(|v| v.normalize())
}

/// Acceleration on `a` (walking along `dir`) from a body at `other` with sum of radii
/// `r_ij`.
fn repulsion(
    a: &Agent,
    dir: Option<Vector2<f64>>,
    other: Vector2<f64>,
    r_ij: f64,
    p: &SocialForceParams,
) -> Vector2<f64> {
    let diff = a.position - other;
    repulsion_from(dir, diff, diff.norm(), r_ij, p)
}

/// [`repulsion`] from the offset `diff` of the pedestrian from the body and its length `d`
/// (`diff.norm()`, which is the square root of `diff.norm_squared()`).
fn repulsion_from(
    dir: Option<Vector2<f64>>,
    diff: Vector2<f64>,
    d: f64,
    r_ij: f64,
    p: &SocialForceParams,
) -> Vector2<f64> {
    if d < 1e-12 {
        return Vector2::zeros();
    }
    let n = diff / d;
    let Some(e) = dir else {
        return n * (p.a_m_s2 * ((r_ij - d) / p.b_m).exp());
    };
    // cos(phi) between the walking direction and the direction to `other` (-n).
    let cos_phi = -e.dot(&n);
    let w = p.lambda + (1.0 - p.lambda) * 0.5 * (1.0 + cos_phi);
    let f = p.a_m_s2 * ((r_ij - d) / p.b_m).exp() * w;
    let right = Vector2::new(e.y, -e.x);
    n * f + right * (RIGHT_HAND_BIAS * f * cos_phi.max(0.0))
}

#[cfg(test)]
mod tests {
    use super::super::{RecordedPath, step};
    use super::*;

    /// A replayed pedestrian at rest, recorded at rest `recorded_gap_m` from a wall at
    /// `x = 0`, placed `gap_m` from it: its velocity (along `x`) after one step.
    fn after_one_step(gap_m: f64, recorded_gap_m: f64) -> f64 {
        let wall = Segment {
            a: Vector2::new(0.0, -5.0),
            b: Vector2::new(0.0, 5.0),
        };
        let mut agents = [Agent {
            position: Vector2::new(gap_m, 0.0),
            velocity: Vector2::zeros(),
            radius_m: 0.15,
            preferred_velocity: Vector2::zeros(),
            max_speed_m_s: 2.0,
            behavior: Some(Behavior::SocialForce(SocialForceParams::default())),
            sees_robot: true,
            avoids_pedestrians: true,
            recorded: Some(RecordedPath {
                position: Vector2::new(recorded_gap_m, 0.0),
                velocity: Vector2::zeros(),
            }),
        }];
        step(&mut agents, None, &[wall], 0.4);
        assert_eq!(agents[0].velocity.y, 0.0);
        agents[0].velocity.x
    }

    #[test]
    fn a_replay_feels_only_the_wall_s_push_beyond_its_recording() {
        // On its recording: no wall force (the plain model pushes it off at 4.1 m/s^2).
        assert_eq!(after_one_step(0.5, 0.5), 0.0);
        // Crowded 0.3 m toward the wall: pushed back out, by the excess over the recorded
        // push (50 (exp(-1) - exp(-2.5)) = 14.3 m/s^2 at the start of the step).
        let v = after_one_step(0.2, 0.5);
        assert!(v > 1.0, "{v}");
        // Farther from the wall than recorded: the wall does not pull it back.
        assert_eq!(after_one_step(0.8, 0.5), 0.0);
    }
}
