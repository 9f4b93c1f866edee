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
/// cell holds a few of them.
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
#[derive(Debug, Default)]
pub struct CellGrid {
    /// Lower corner of cell `(0, 0)` (m).
    origin: Vector2<f64>,
    /// Side of a cell (m).
    cell_m: f64,
    /// Cells along `x` and `y` (at least 1 each once built).
    nx: usize,
    ny: usize,
    /// Slack taken off every ring bound (m), see [`RING_TOLERANCE`].
    tolerance_m: f64,
    /// The agents of cell `c = iy * nx + ix`: `items[starts[c]..starts[c + 1]]`, in slice
    /// order.
    starts: Vec<usize>,
    items: Vec<usize>,
    /// Scratch: the cell of each agent.
    cell_of: Vec<usize>,
}

impl CellGrid {
    /// Rebuild for the positions of `agents`.
    pub fn build(&mut self, agents: &[Agent]) {
        let (lo, hi) = bounds(agents);
        let (w, h) = (hi.x - lo.x, hi.y - lo.y);
        self.origin = lo;
        if !(w.is_finite() && h.is_finite()) {
            self.one_cell(agents.len());
            return;
        }
        let cap = (MAX_CELLS_PER_AGENT * agents.len() + MIN_CELLS) as f64;
        let mut cell = CELL_M;
        let count = |cell: f64| ((w / cell).floor() + 1.0, (h / cell).floor() + 1.0);
        while count(cell).0 * count(cell).1 > cap {
            cell *= 2.0;
        }
        let (nx, ny) = count(cell);
        (self.nx, self.ny, self.cell_m) = (nx as usize, ny as usize, cell);
        let scale = [lo.x, lo.y, hi.x, hi.y]
            .iter()
            .fold(1.0, |m, v| v.abs().max(m));
        self.tolerance_m = RING_TOLERANCE * (1.0 + scale);
        self.cell_of.clear();
        for a in agents {
            let (ix, iy) = self.cell_at(a.position);
            self.cell_of.push(iy * self.nx + ix);
        }
        self.fill(agents.len());
    }

    /// Everything in one cell (a search visits every agent).
    fn one_cell(&mut self, n: usize) {
        (self.nx, self.ny, self.cell_m) = (1, 1, f64::INFINITY);
        self.tolerance_m = 0.0;
        self.cell_of.clear();
        self.cell_of.resize(n, 0);
        self.fill(n);
    }

    /// The cell lists from `cell_of` (a counting sort that keeps slice order).
    fn fill(&mut self, n: usize) {
        let cells = self.nx * self.ny;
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

    /// The cell holding `p`, clamped to the grid.
    fn cell_at(&self, p: Vector2<f64>) -> (usize, usize) {
        let index = |v: f64, lo: f64, n: usize| (((v - lo) / self.cell_m) as usize).min(n - 1);
        (
            index(p.x, self.origin.x, self.nx),
            index(p.y, self.origin.y, self.ny),
        )
    }

    /// Visit, ring by ring around `p` (a position inside the grid), every agent of every
    /// cell that may hold a point within the search radius of `p`; the radius starts at
    /// `radius_m` and is what `visit` returned last (so a search may narrow as it finds
    /// what it looks for). Every agent within the radius in force when its ring is reached
    /// is visited, once; others may be too. The order is that of the rings, not of the
    /// slice.
    pub fn search(&self, p: Vector2<f64>, radius_m: f64, mut visit: impl FnMut(usize) -> f64) {
        if self.starts.is_empty() {
            return;
        }
        let (ix, iy) = self.cell_at(p);
        let (nx, ny) = (self.nx, self.ny);
        let last_ring = ix.max(nx - 1 - ix).max(iy).max(ny - 1 - iy);
        let mut radius = radius_m;
        for r in 0..=last_ring {
            if r > 0 && self.ring_bound(p, ix, iy, r) > radius {
                break;
            }
            let (y0, y1) = (iy.saturating_sub(r), (iy + r).min(ny - 1));
            let (x0, x1) = (ix.saturating_sub(r), (ix + r).min(nx - 1));
            for y in y0..=y1 {
                let row = y * nx;
                // Cells of a row are consecutive in `items`: a top or bottom row of the
                // ring is one run, a row in between its two end cells (one in ring 0).
                let runs = if y + r == iy || y == iy + r {
                    [Some((x0, x1)), None]
                } else {
                    let left = (x0 + r == ix).then_some((x0, x0));
                    let right = (ix + r <= x1).then_some((ix + r, ix + r));
                    [left, right]
                };
                for (a, b) in runs.into_iter().flatten() {
                    let items = &self.items[self.starts[row + a]..self.starts[row + b + 1]];
                    for &j in items {
                        radius = visit(j);
                    }
                }
            }
        }
    }

    /// A lower bound on the distance from `p` (in cell `(ix, iy)`) to any point of ring
    /// `r >= 1`: the distance to the edge of the block of rings `0..r`, less the tolerance.
    fn ring_bound(&self, p: Vector2<f64>, ix: usize, iy: usize, r: usize) -> f64 {
        let (c, inner) = (self.cell_m, (r - 1) as f64);
        let x_lo = self.origin.x + (ix as f64 - inner) * c;
        let x_hi = self.origin.x + (ix as f64 + inner + 1.0) * c;
        let y_lo = self.origin.y + (iy as f64 - inner) * c;
        let y_hi = self.origin.y + (iy as f64 + inner + 1.0) * c;
        let d = (p.x - x_lo).min(x_hi - p.x).min(p.y - y_lo).min(y_hi - p.y);
        d - self.tolerance_m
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
        g.search(agents[i].position, radius, |j| {
            seen.push(j);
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
