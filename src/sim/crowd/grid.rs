//! A uniform grid of the pedestrians' positions (a cell list), rebuilt every step, so that
//! the neighbour searches of the crowd models look only at the cells around an agent
//! instead of at every other agent.
//!
//! The grid changes which agents a search *looks at*, never what it finds: a search visits
//! every agent within the radius it asks for (and some beyond), and its callers keep the
//! same tests on the same distances as before and put what they keep back in the order it
//! had (slice order, or distance then index). So the crowd steps give the same bits with
//! the grid as with the scan of all pairs it replaced.
//!
//! Cells are in square rings around the cell of the searched point: ring 0 is that cell,
//! ring `r` the cells at Chebyshev distance `r` from it. Every point of ring `r` is at
//! least the distance from the searched point to the edge of the block of rings `0..r`
//! away, so a search stops at the first ring whose bound exceeds its radius (less a
//! tolerance for rounding, [`RING_TOLERANCE`]). A crowd with a position that is not finite
//! gets one cell, which a search visits whole (the scan of all pairs).

use nalgebra::Vector2;

use super::Agent;

/// Side of a grid cell (m): about the spacing of pedestrians in a dense crowd, so that a
/// cell holds a few of them. Measured on `crowdspec bench crowd` (ORCA, instructions per
/// step): 0.5 m 430k, 1 m 397k, 1.5 m 393k.
pub const CELL_M: f64 = 1.0;
/// A crowd spread so wide that its grid would have more than this many cells per agent
/// (plus [`MIN_CELLS`]) gets cells twice as large, until it has no more.
const MAX_CELLS_PER_AGENT: usize = 4;
/// Cells a grid may always have, however few agents it holds.
const MIN_CELLS: usize = 64;
/// Relative tolerance on a ring's distance bound: the bound is lowered by this times
/// (1 m + the largest coordinate magnitude in the grid), far above the rounding of the
/// distances the callers compare (a few `f64` ulps), so that rounding never stops a
/// search before an agent its caller would keep.
pub const RING_TOLERANCE: f64 = 1e-9;

/// The cell list of one step (see the module documentation). Its buffers are reused from
/// step to step; nothing in them carries over.
///
/// The grid works in coordinates `(u, v)`: `u` along the crowd's longer extent (`x`, or
/// `y` when the crowd is taller than wide) and `v` across it, and numbers its cells
/// `iu * nv + iv`, so that the cells of one `u` (a column across the crowd) are
/// consecutive in `items`. A ring is then its two side columns as two runs, plus single
/// cells above and below, of which a crowd only a few cells across has few.
#[derive(Debug, Default)]
pub struct CellGrid {
    /// Whether `u` is `y` (and `v` is `x`).
    swapped: bool,
    /// Lower corner of cell `(0, 0)` in `(u, v)` (m).
    origin: (f64, f64),
    /// Side of a cell (m).
    cell_m: f64,
    /// Cells along `u` and `v` (at least 1 each once built).
    nu: usize,
    nv: usize,
    /// Slack taken off every ring bound (m), see [`RING_TOLERANCE`].
    tolerance_m: f64,
    /// The agents of cell `c = iu * nv + iv`: `items[starts[c]..starts[c + 1]]`, in slice
    /// order.
    starts: Vec<usize>,
    items: Vec<usize>,
    /// What a search hands its visitor of each of them, in the order of `items`.
    item_data: Vec<Item>,
    /// Scratch: the cell of each agent.
    cell_of: Vec<usize>,
}

impl CellGrid {
    /// Rebuild for the positions of `agents`.
    pub fn build(&mut self, agents: &[Agent]) {
        let (lo, hi) = bounds(agents);
        self.swapped = hi.y - lo.y > hi.x - lo.x;
        let (lo, hi) = (self.uv(lo), self.uv(hi));
        let (w, h) = (hi.0 - lo.0, hi.1 - lo.1);
        self.origin = lo;
        if !(w.is_finite() && h.is_finite()) {
            self.one_cell(agents.len());
            self.fill_data(agents);
            return;
        }
        let cap = (MAX_CELLS_PER_AGENT * agents.len() + MIN_CELLS) as f64;
        let mut cell = CELL_M;
        let count = |cell: f64| ((w / cell).floor() + 1.0, (h / cell).floor() + 1.0);
        while count(cell).0 * count(cell).1 > cap {
            cell *= 2.0;
        }
        let (nu, nv) = count(cell);
        (self.nu, self.nv, self.cell_m) = (nu as usize, nv as usize, cell);
        let scale = [lo.0, lo.1, hi.0, hi.1]
            .iter()
            .fold(1.0, |m: f64, v| v.abs().max(m));
        self.tolerance_m = RING_TOLERANCE * (1.0 + scale);
        self.cell_of.clear();
        for a in agents {
            let (iu, iv) = self.cell_at(self.uv(a.position));
            self.cell_of.push(iu * self.nv + iv);
        }
        self.fill(agents.len());
        self.fill_data(agents);
    }

    /// `p` in the grid's coordinates `(u, v)`.
    fn uv(&self, p: Vector2<f64>) -> (f64, f64) {
        if self.swapped { (p.y, p.x) } else { (p.x, p.y) }
    }

    /// Everything in one cell (a search visits every agent).
    fn one_cell(&mut self, n: usize) {
        (self.nu, self.nv, self.cell_m) = (1, 1, f64::INFINITY);
        self.tolerance_m = 0.0;
        self.cell_of.clear();
        self.cell_of.resize(n, 0);
        self.fill(n);
    }

    /// The cell lists from `cell_of` (a counting sort that keeps slice order).
    fn fill(&mut self, n: usize) {
        let cells = self.nu * self.nv;
        self.starts.clear();
        self.starts.resize(cells + 1, 0);
        for &c in &self.cell_of {
            self.starts[c] += 1;
        }
        // Running sums: `starts[c]` is where cell `c` ends; filling from the last agent
        // down moves it to where the cell begins.
        for c in 1..=cells {
            self.starts[c] += self.starts[c - 1];
        }
        self.items.clear();
        self.items.resize(n, 0);
        for (i, &c) in self.cell_of.iter().enumerate().rev() {
            self.starts[c] -= 1;
            self.items[self.starts[c]] = i;
        }
    }

    /// `item_data` for the agents in `items`.
    fn fill_data(&mut self, agents: &[Agent]) {
        self.item_data.clear();
        self.item_data
            .extend(self.items.iter().map(|&j| Item::of(j, &agents[j])));
    }

    /// The cell holding `(u, v)`, clamped to the grid.
    fn cell_at(&self, (u, v): (f64, f64)) -> (usize, usize) {
        let index = |x: f64, lo: f64, n: usize| (((x - lo) / self.cell_m) as usize).min(n - 1);
        (
            index(u, self.origin.0, self.nu),
            index(v, self.origin.1, self.nv),
        )
    }

    /// Visit, ring by ring around `p` (a position inside the grid), every agent of every
    /// cell that may hold a point within the search radius of `p`; the radius starts at
    /// `radius_m` and is what `visit` returned last (so a search may narrow as it finds
    /// what it looks for). Every agent within the radius in force when its ring is reached
    /// is visited, once; others may be too. The order is that of the rings, not of the
    /// slice.
    pub fn search(&self, p: Vector2<f64>, radius_m: f64, mut visit: impl FnMut(&Item) -> f64) {
        if self.starts.is_empty() {
            return;
        }
        let p = self.uv(p);
        let (iu, iv) = self.cell_at(p);
        let (nu, nv) = (self.nu, self.nv);
        let last_ring = iu.max(nu - 1 - iu).max(iv).max(nv - 1 - iv);
        let mut radius = radius_m;
        // The agents of cells `iv0..=iv1` of column `u`, one run of `items`.
        let mut run = |u: usize, iv0: usize, iv1: usize, radius: &mut f64| {
            let c = u * nv;
            for item in &self.item_data[self.starts[c + iv0]..self.starts[c + iv1 + 1]] {
                *radius = visit(item);
            }
        };
        for r in 0..=last_ring {
            if r > 0 && self.ring_bound(p, iu, iv, r) > radius {
                break;
            }
            let (v0, v1) = (iv.saturating_sub(r), (iv + r).min(nv - 1));
            // The two side columns of the ring (one in ring 0) ...
            if iu >= r {
                run(iu - r, v0, v1, &mut radius);
            }
            if r > 0 && iu + r < nu {
                run(iu + r, v0, v1, &mut radius);
            }
            if r == 0 {
                continue;
            }
            // ... and the cells above and below it in the columns in between.
            let (u0, u1) = ((iu + 1).saturating_sub(r), (iu + r - 1).min(nu - 1));
            for u in u0..=u1 {
                if iv >= r {
                    run(u, iv - r, iv - r, &mut radius);
                }
                if iv + r < nv {
                    run(u, iv + r, iv + r, &mut radius);
                }
            }
        }
    }

    /// A lower bound on the distance from `p` (in cell `(iu, iv)`) to any point of ring
    /// `r >= 1`: the distance to the edge of the block of rings `0..r`, less the tolerance.
    fn ring_bound(&self, p: (f64, f64), iu: usize, iv: usize, r: usize) -> f64 {
        let (c, inner) = (self.cell_m, (r - 1) as f64);
        let u_lo = self.origin.0 + (iu as f64 - inner) * c;
        let u_hi = self.origin.0 + (iu as f64 + inner + 1.0) * c;
        let v_lo = self.origin.1 + (iv as f64 - inner) * c;
        let v_hi = self.origin.1 + (iv as f64 + inner + 1.0) * c;
        let d = (p.0 - u_lo).min(u_hi - p.0).min(p.1 - v_lo).min(v_hi - p.1);
        d - self.tolerance_m
    }
}

/// One agent as a search hands it to its visitor: what the neighbour tests read, stored in
/// cell order so that a search reads it in sequence.
#[derive(Debug, Clone, Copy)]
pub struct Item {
    /// Index in the agent slice.
    pub index: usize,
    pub position: Vector2<f64>,
    pub radius_m: f64,
    /// [`super::move_speed`] of the agent.
    pub move_speed_m_s: f64,
}

impl Item {
    fn of(index: usize, b: &Agent) -> Self {
        Item {
            index,
            position: b.position,
            radius_m: b.radius_m,
            move_speed_m_s: super::move_speed(b),
        }
    }
}

/// The largest radius of all agents, and the largest speed cap of the reactive ones, at
/// this step: bounds on how close another agent can come within a step.
#[derive(Debug, Clone, Copy)]
pub struct Others {
    pub radius_m: f64,
    pub reactive_speed_m_s: f64,
}

impl Others {
    pub fn of(agents: &[Agent]) -> Self {
        let mut o = Others {
            radius_m: 0.0,
            reactive_speed_m_s: 0.0,
        };
        for b in agents {
            o.radius_m = o.radius_m.max(b.radius_m);
            o.reactive_speed_m_s = o.reactive_speed_m_s.max(super::move_speed(b));
        }
        o
    }

    /// At least [`super::closing_in_step`] of `a` and every agent `b` (the same sum with
    /// each term at least as large, so also after rounding).
    pub fn moves_bound(&self, a: &Agent, dt_s: f64) -> f64 {
        super::closing_in_step(a.max_speed_m_s, self.reactive_speed_m_s, dt_s)
    }

    /// At least `a.radius_m + b.radius_m + closing_in_step(..)` for every agent `b`
    /// (as [`Self::moves_bound`]; NaN when a term is).
    pub fn touch_bound(&self, a: &Agent, dt_s: f64) -> f64 {
        a.radius_m + self.radius_m + self.moves_bound(a, dt_s)
    }
}

/// The larger of two search radii, infinite when either is NaN (a NaN bound lets a
/// caller's test pass or fail in ways no radius can bound, so the search visits all).
pub fn search_radius(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::INFINITY
    } else {
        a.max(b)
    }
}

/// The lower and upper corners of the box around every agent's position (infinite or NaN
/// when a position is not finite; `(0, 0)` for no agent).
fn bounds(agents: &[Agent]) -> (Vector2<f64>, Vector2<f64>) {
    let Some(first) = agents.first() else {
        return (Vector2::zeros(), Vector2::zeros());
    };
    let (mut lo, mut hi) = (first.position, first.position);
    for a in agents {
        let p = a.position;
        if !(p.x.is_finite() && p.y.is_finite()) {
            return (Vector2::zeros(), Vector2::repeat(f64::INFINITY));
        }
        lo = Vector2::new(lo.x.min(p.x), lo.y.min(p.y));
        hi = Vector2::new(hi.x.max(p.x), hi.y.max(p.y));
    }
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn at(x: f64, y: f64) -> Agent {
        Agent {
            position: Vector2::new(x, y),
            velocity: Vector2::zeros(),
            radius_m: 0.2,
            preferred_velocity: Vector2::zeros(),
            max_speed_m_s: 1.5,
            behavior: None,
            sees_robot: true,
            avoids_pedestrians: true,
            recorded: None,
        }
    }

    /// What a search of `radius` around agent `i` visits, sorted, and whether any agent
    /// was visited twice.
    fn visited(g: &CellGrid, agents: &[Agent], i: usize, radius: f64) -> (Vec<usize>, bool) {
        let mut seen = Vec::new();
        g.search(agents[i].position, radius, |b| {
            seen.push(b.index);
            radius
        });
        let n = seen.len();
        seen.sort_unstable();
        seen.dedup();
        let twice = seen.len() != n;
        (seen, twice)
    }

    #[test]
    fn a_search_visits_everyone_within_its_radius_once() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut g = CellGrid::default();
        for (spread, n) in [(3.0, 30), (20.0, 50), (500.0, 40), (0.0, 5)] {
            let agents: Vec<Agent> = (0..n)
                .map(|_| {
                    at(
                        rng.random_range(-spread..=spread),
                        rng.random_range(-1.0..=1.0),
                    )
                })
                .collect();
            g.build(&agents);
            for i in 0..n {
                for radius in [0.0, 0.7, 2.0, 4.7, 1e3] {
                    let (seen, twice) = visited(&g, &agents, i, radius);
                    assert!(!twice, "spread {spread}, agent {i}, radius {radius}");
                    for (j, b) in agents.iter().enumerate() {
                        let d = (b.position - agents[i].position).norm();
                        if d <= radius {
                            assert!(seen.binary_search(&j).is_ok(), "{spread} {i} {j} {d}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn a_crowd_with_a_position_that_is_not_finite_is_one_cell() {
        let mut agents: Vec<Agent> = (0..6).map(|k| at(k as f64 * 10.0, 0.0)).collect();
        agents[3].position.x = f64::NAN;
        let mut g = CellGrid::default();
        g.build(&agents);
        let (seen, twice) = visited(&g, &agents, 0, 0.5);
        assert_eq!((seen, twice), ((0..6).collect(), false));
    }
}
