//! Bitsets of the agents by strips across `x`, rebuilt every step, so that the social
//! force model's scan of all pairs tests only the agents that may be within reach along
//! `x` instead of every agent.
//!
//! Like [`super::grid`], the strips change which agents a scan *looks at*, never what it
//! finds: a window holds every agent within the reach it was built for (and some beyond),
//! the scan keeps the same tests on the same distances, and the window's bits come out in
//! slice order, the order of the scan they replace. So the steps give the same bits.
//!
//! The strips are [`STRIPS_PER_REACH`] to a reach wide; a window is the strip of the
//! searched point and [`WINDOW_STRIPS`] on each side. An agent within the reach plus one
//! strip along `x` is at most `STRIPS_PER_REACH + 1` strips away in exact arithmetic, and
//! rounding moves each strip index by at most one (the quotient it is the floor of is at
//! most [`MAX_STRIPS_PER_AGENT`] times the agents plus [`MIN_STRIPS`], far below 2^52), so
//! `STRIPS_PER_REACH + 3` strips on each side hold it. A crowd with a position or reach
//! that is not finite, or a reach that is not positive, gets one strip (every agent).

/// Strips to one reach: narrower strips fit the window closer to the reach (the window
/// spans `2 + 7 / STRIPS_PER_REACH` reaches) but make more strips to build each step.
/// Measured on `crowdspec bench crowd` (social force, instructions per step): 16 344 k,
/// 32 340 k (64 would give the bench's 50 agents in 20 m more strips than the cap,
/// hence strips as wide as 32's).
pub const STRIPS_PER_REACH: usize = 32;
/// Strips on each side of the searched point's strip in a window (see the module
/// documentation for why 3 more than [`STRIPS_PER_REACH`]).
pub const WINDOW_STRIPS: usize = STRIPS_PER_REACH + 3;
/// A crowd so spread out along `x` that it would have more than this many strips per agent
/// (plus [`MIN_STRIPS`]) gets strips twice as wide, until it has no more.
const MAX_STRIPS_PER_AGENT: usize = 4;
/// Strips a crowd may always have, however few agents it holds.
const MIN_STRIPS: usize = 64;

/// The strips of one step (see the module documentation). Its buffers are reused from
/// step to step; nothing in them carries over.
#[derive(Debug, Default)]
pub struct Strips {
    /// Lower edge of strip 0 (m).
    origin_x: f64,
    /// Width of a strip (m).
    width_m: f64,
    /// Number of strips (at least 1 once built).
    count: usize,
    /// 64-bit words per bitset (one bit per agent, agent `j` in word `j / 64`).
    words: usize,
    /// The bitset of the agents in strips `0..=s`: `below[s * words..(s + 1) * words]`.
    below: Vec<u64>,
    /// The last window asked for.
    window: Vec<u64>,
}

impl Strips {
    /// Rebuild for the agents whose positions have the `x` of `xs`, for a reach of
    /// `reach_m` (m).
    pub fn build(&mut self, xs: &[f64], reach_m: f64) {
        let n = xs.len();
        self.words = n.div_ceil(64);
        let (lo, hi) = xs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
                (lo.min(x), hi.max(x))
            });
        // Also a spread that does not overflow, so that every strip count is finite.
        let finite = xs.iter().all(|x| x.is_finite()) && (hi - lo).is_finite();
        self.origin_x = lo;
        self.count = 1;
        self.width_m = f64::INFINITY;
        if finite && n > 0 && reach_m.is_finite() && reach_m > 0.0 {
            let cap = (MAX_STRIPS_PER_AGENT * n + MIN_STRIPS) as f64;
            // Never 0 (a reach of a few subnormals), which doubling would not widen.
            let mut width = (reach_m / STRIPS_PER_REACH as f64).max(f64::MIN_POSITIVE);
            let count = |w: f64| ((hi - lo) / w).floor() + 1.0;
            while count(width) > cap {
                width *= 2.0;
            }
            (self.width_m, self.count) = (width, count(width) as usize);
        }
        let words = self.words;
        self.below.clear();
        self.below.resize(self.count * words, 0);
        for (j, &x) in xs.iter().enumerate() {
            let s = self.strip_of(x);
            self.below[s * words + j / 64] |= 1 << (j % 64);
        }
        for k in words..self.below.len() {
            self.below[k] |= self.below[k - words];
        }
    }

    /// The strip holding `x`, clamped to the strips.
    fn strip_of(&self, x: f64) -> usize {
        if self.count == 1 {
            return 0;
        }
        (((x - self.origin_x) / self.width_m) as usize).min(self.count - 1)
    }

    /// The agents that may be within the reach of `x` along `x` (every agent within it
    /// is), as a bitset of `words` words: agent `j` is bit `j % 64` of word `j / 64`.
    pub fn window(&mut self, x: f64) -> &[u64] {
        let s = self.strip_of(x);
        let (first, last) = (
            s.saturating_sub(WINDOW_STRIPS),
            (s + WINDOW_STRIPS).min(self.count - 1),
        );
        let words = self.words;
        let upto = &self.below[last * words..(last + 1) * words];
        self.window.clear();
        if first == 0 {
            self.window.extend_from_slice(upto);
        } else {
            let before = &self.below[(first - 1) * words..first * words];
            self.window
                .extend(upto.iter().zip(before).map(|(&u, &b)| u & !b));
        }
        &self.window
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The indices of the set bits of `bits` (bit `j % 64` of word `j / 64`), in increasing
    /// order.
    fn members(bits: &[u64]) -> impl Iterator<Item = usize> + '_ {
        bits.iter().enumerate().flat_map(|(w, &word)| {
            let mut m = word;
            std::iter::from_fn(move || {
                (m != 0).then(|| {
                    let j = w * 64 + m.trailing_zeros() as usize;
                    m &= m - 1;
                    j
                })
            })
        })
    }

    #[test]
    fn a_window_holds_everyone_within_reach_along_x_in_slice_order() {
        let mut rng = ChaCha8Rng::seed_from_u64(17);
        let mut strips = Strips::default();
        for (spread, n) in [(10.0, 50), (1e4, 70), (0.0, 3), (3.0, 130)] {
            let xs: Vec<f64> = (0..n).map(|_| rng.random_range(-spread..=spread)).collect();
            for reach in [0.3, 4.7, 1e5] {
                strips.build(&xs, reach);
                for &x in &xs {
                    let found: Vec<usize> = members(strips.window(x)).collect();
                    assert!(found.windows(2).all(|w| w[0] < w[1]));
                    for (j, &y) in xs.iter().enumerate() {
                        if (y - x).abs() <= reach {
                            assert!(found.binary_search(&j).is_ok(), "{spread} {reach} {j}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn a_position_or_reach_that_is_not_finite_gives_everyone() {
        let mut xs: Vec<f64> = (0..5).map(|k| k as f64 * 10.0).collect();
        let mut strips = Strips::default();
        strips.build(&xs, f64::NAN);
        assert_eq!(members(strips.window(0.0)).count(), 5);
        strips.build(&xs, 0.0);
        assert_eq!(members(strips.window(0.0)).count(), 5);
        xs[2] = f64::INFINITY;
        strips.build(&xs, 1.0);
        assert_eq!(members(strips.window(0.0)).count(), 5);
        // Finite, but a spread that overflows.
        (xs[0], xs[2]) = (-f64::MAX, f64::MAX);
        strips.build(&xs, 1.0);
        assert_eq!(members(strips.window(0.0)).count(), 5);
    }
}
