//! One control step's optimal control problem, resampled onto the planner's grid:
//! reference, bounds, pedestrian tracks and walls. Built from a [`PlanRequest`]
//! with every non-finite or degenerate input made harmless.

use nalgebra::{Matrix2, Vector2};

use super::constraints::{self, LinearRow};
use super::settings::MpcSettings;
use super::{HalfPlane, Input, PlanRequest, State};
use crate::predict::Forecast;
use crate::scenario::ConstraintSpec;
use crate::sim::geometry::Segment;

/// Covariance entries are clamped to this magnitude (m^2).
const MAX_COV_M2: f64 = 1e6;
/// Pedestrians farther than this from the robot at every step are ignored (m).
const IGNORE_DISTANCE_M: f64 = 1e5;

/// A pedestrian's forecast on the planner's grid `t_k = k dt`, `k = 0..=N`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Track {
    /// Index into the request's forecast.
    pub index: usize,
    pub radius_m: f64,
    /// Means at `k = 0..=N` (`k = 0` is extrapolated back from the first two forecast steps).
    pub mean: Vec<[f64; 2]>,
    /// Covariances at `k = 0..=N`, row-major `[s_xx, s_xy, s_yx, s_yy]` (zero at `k = 0`).
    pub cov: Vec<[f64; 4]>,
}

impl Track {
    pub fn mean_at(&self, k: usize) -> Vector2<f64> {
        Vector2::new(self.mean[k][0], self.mean[k][1])
    }
    pub fn cov_at(&self, k: usize) -> Matrix2<f64> {
        let c = self.cov[k];
        Matrix2::new(c[0], c[1], c[2], c[3])
    }
}

/// The resampled OCP data of one control step.
#[derive(Debug, Clone, PartialEq)]
pub struct Problem {
    pub n: usize,
    pub dt_s: f64,
    pub x0: State,
    pub goal: Vector2<f64>,
    pub xref: State,
    pub u_prev: Input,
    pub tracks: Vec<Track>,
    /// Fixed walls with unit normals (`normal . p <= offset`, robot radius included; the rows
    /// use them through [`Self::wall_row`], which adds `MpcSettings::wall_margin_m`).
    pub walls: Vec<HalfPlane>,
    /// Wall segments (robot radius not included), linearised per step by [`Self::wall_row`].
    pub segments: Vec<Segment>,
    /// `vx` and `delta` bounds per step `k = 1..=N` (index `k - 1`), widened where the
    /// current state lies outside the nominal box so that the QP stays feasible.
    pub vx_hi: Vec<f64>,
    pub vx_lo: Vec<f64>,
    pub delta_hi: Vec<f64>,
    pub delta_lo: Vec<f64>,
}

fn finite2(v: &Vector2<f64>) -> bool {
    v[0].is_finite() && v[1].is_finite()
}

fn clean_cov(c: &Matrix2<f64>) -> Matrix2<f64> {
    c.map(|v| {
        if v.is_finite() {
            v.clamp(-MAX_COV_M2, MAX_COV_M2)
        } else {
            0.0
        }
    })
}

/// Mean and covariance of pedestrian `p` at time `t_s >= 0` from a forecast whose step `j`
/// (0-based) lies at `(j + 1) dt_f`: linear interpolation between forecast steps; before the first
/// step, linear extrapolation of the mean from the first two steps with the covariance scaled down
/// to zero at `t = 0`; after the last step, constant-velocity extrapolation of the mean from the
/// last two steps with the last covariance held.
pub fn forecast_at(f: &Forecast, p: usize, t_s: f64) -> (Vector2<f64>, Matrix2<f64>) {
    let s = f.steps;
    let dt_f = if f.dt_s.is_finite() && f.dt_s > 0.0 {
        f.dt_s
    } else {
        1.0
    };
    let idx = t_s / dt_f - 1.0;
    let m = |j: usize| f.mean_at(p, j);
    let c = |j: usize| clean_cov(&f.cov_at(p, j));
    if s == 1 {
        let scale = (1.0 + idx).clamp(0.0, 1.0);
        return (m(0), c(0) * scale);
    }
    if idx <= 0.0 {
        let v = m(1) - m(0);
        let scale = (1.0 + idx).clamp(0.0, 1.0);
        (m(0) + v * idx, c(0) * scale)
    } else if idx >= (s - 1) as f64 {
        let v = m(s - 1) - m(s - 2);
        (m(s - 1) + v * (idx - (s - 1) as f64), c(s - 1))
    } else {
        let j = idx.floor() as usize;
        let w = idx - j as f64;
        (
            m(j) * (1.0 - w) + m(j + 1) * w,
            c(j) * (1.0 - w) + c(j + 1) * w,
        )
    }
}

/// Wrap an angle into `(-pi, pi]`.
pub fn wrap_angle(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let w = (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if w.is_finite() { w } else { 0.0 }
}

/// Every usable pedestrian of the request's forecast resampled onto the grid (finite means,
/// within [`IGNORE_DISTANCE_M`] of the robot at some step).
fn tracks_of(req: &PlanRequest<'_>, s: &MpcSettings, p0: &Vector2<f64>) -> Vec<Track> {
    let n = s.horizon_steps;
    let dt = s.dt_s;
    let f = req.forecast;
    let mut tracks = Vec::new();
    let np = f.num_pedestrians();
    if f.steps > 0 && f.mean.len() >= np * f.steps && f.cov.len() >= np * f.steps {
        for p in 0..np {
            let ok = (0..f.steps).all(|j| finite2(&f.mean_at(p, j)));
            if !ok {
                continue;
            }
            let radius_m = match req.pedestrian_radius_m.get(p) {
                Some(&r) if r.is_finite() && r >= 0.0 => r.min(1e3),
                _ => s.default_pedestrian_radius_m,
            };
            let mut mean = Vec::with_capacity(n + 1);
            let mut cov = Vec::with_capacity(n + 1);
            let mut near = false;
            for k in 0..=n {
                let (m, c) = forecast_at(f, p, k as f64 * dt);
                if !finite2(&m) {
                    near = false;
                    break;
                }
                near |= (m - *p0).norm() < IGNORE_DISTANCE_M;
                mean.push([m[0], m[1]]);
                cov.push([c[(0, 0)], c[(0, 1)], c[(1, 0)], c[(1, 1)]]);
            }
            if near && mean.len() == n + 1 {
                tracks.push(Track {
                    index: p,
                    radius_m,
                    mean,
                    cov,
                });
            }
        }
    }
    tracks
}

/// The request's wall segments with finite end points.
fn segments_of(segs: &[Segment]) -> Vec<Segment> {
    segs.iter()
        .filter(|g| finite2(&g.a) && finite2(&g.b))
        .copied()
        .collect()
}

/// The unit normal pointing from the line of segment `g` to the side of `p` (to the left of
/// `a -> b` when `p` is on the line or `g` is a point).
fn side_normal(g: &Segment, p: &Vector2<f64>) -> Vector2<f64> {
    let e = g.b - g.a;
    let len = e.norm();
    if !(len.is_finite() && len > 1e-12) {
        return Vector2::new(1.0, 0.0);
    }
    let left = Vector2::new(-e[1], e[0]) / len;
    if left.dot(&(p - g.a)) < 0.0 {
        -left
    } else {
        left
    }
}

/// `(b - a) x (p - a)`: positive when `p` is to the left of `a -> b`.
fn orientation(a: &Vector2<f64>, b: &Vector2<f64>, p: &Vector2<f64>) -> f64 {
    let (e, d) = (b - a, p - a);
    e[0] * d[1] - e[1] * d[0]
}

/// Whether the path from `p` to `q` properly crosses segment `g` (touching does not count).
fn crosses(g: &Segment, p: &Vector2<f64>, q: &Vector2<f64>) -> bool {
    orientation(&g.a, &g.b, p) * orientation(&g.a, &g.b, q) < 0.0
        && orientation(p, q, &g.a) * orientation(p, q, &g.b) < 0.0
}

/// One wall row of a horizon step on the move from `p_{k-1}` to `p_k`:
/// `normal . ((1 - t) p_{k-1} + t p_k) <= offset`, with `t` in `[0, 1]` the point of the
/// move the row was linearised at (`t = 1`: the step's own position).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WallRow {
    pub normal: Vector2<f64>,
    pub offset: f64,
    pub t: f64,
}

impl WallRow {
    /// A row on the step's own position `p_k` (`t = 1`).
    fn at_end(plane: HalfPlane) -> WallRow {
        WallRow {
            normal: plane.normal,
            offset: plane.offset,
            t: 1.0,
        }
    }

    /// The point of the move the row constrains.
    pub fn point(&self, pk: &Vector2<f64>, pkm1: &Vector2<f64>) -> Vector2<f64> {
        if self.t == 1.0 {
            *pk
        } else {
            pkm1 * (1.0 - self.t) + pk * self.t
        }
    }

    /// The row's value `normal . point - offset` (positive: violated).
    pub fn value(&self, pk: &Vector2<f64>, pkm1: &Vector2<f64>) -> f64 {
        self.normal.dot(&self.point(pk, pkm1)) - self.offset
    }
}

/// The wall row of segment `g` at the robot position `p` (the previous horizon step's
/// position being `p_prev`), as the half-plane `normal . p <= offset` on the robot centre:
/// `kappa . (p - c) >= r` with `c` the point of `g` closest to `p`. Where the path from
/// `p_prev` to `p` crosses the segment (or `p` is on it), `kappa` is the segment's normal
/// towards `p_prev`'s side, so that the row's value is minus the distance and the row pushes
/// `p` back to the side it came from; elsewhere `kappa = (p - c) / |p - c|`, the gradient of
/// the distance to the segment (exact linearisation of `dist(p, g) >= r`).
pub fn segment_plane(g: &Segment, p: &Vector2<f64>, p_prev: &Vector2<f64>, r: f64) -> HalfPlane {
    let c = g.closest_point(p);
    let d = p - c;
    let dist = d.norm();
    let kappa = if crosses(g, p_prev, p) || !(dist.is_finite() && dist > 1e-9) {
        side_normal(g, p_prev)
    } else {
        d / dist
    };
    HalfPlane {
        normal: -kappa,
        offset: -kappa.dot(&c) - r,
    }
}

/// The wall row of segment `g` on the move from `p_prev` to `p` (a straight chord: the
/// robot's path between two samples, to first order): `dist(move, g) >= r`, linearised at
/// the closest pair of the move and `g` (the continuous-time collision rows of TrajOpt,
/// Schulman et al., IJRR 2014). Where that pair is `p` and its closest point of `g`, this is
/// [`segment_plane`]'s row (`t = 1`); where the move passes an end point `e` of `g` closer
/// than `p` is, the row is `kappa . (q(t) - e) >= r` with `q(t)` the point of the move
/// closest to `e` and `kappa = (q - e) / |q - e|`. The move's start is left to the step
/// before's row (it is `x0`, not a variable, at `k = 1`), so a pair at `t = 0` is not used.
/// At the first step (`first`) the passing row's `r` is lowered to `dist(p_prev, g)` when the
/// robot already stands closer, so that a row nearly constant in `p` (small `t`) is never
/// violated whatever the plan.
pub fn segment_row(
    g: &Segment,
    p: &Vector2<f64>,
    p_prev: &Vector2<f64>,
    r: f64,
    first: bool,
) -> WallRow {
    let end = WallRow::at_end(segment_plane(g, p, p_prev, r));
    if crosses(g, p_prev, p) {
        return end;
    }
    let r_pass = if first { r.min(g.distance(p_prev)) } else { r };
    let chord = Segment { a: *p_prev, b: *p };
    let mut best = (g.distance(p), end);
    for e in [g.a, g.b] {
        let (q, t) = chord.closest_point_and_parameter(&e);
        let d = q - e;
        let dist = d.norm();
        if t > 0.0 && t < 1.0 && dist < best.0 && dist > 1e-9 {
            let kappa = d / dist;
            let row = WallRow {
                normal: -kappa,
                offset: -kappa.dot(&e) - r_pass,
                t,
            };
            best = (dist, row);
        }
    }
    best.1
}

impl Problem {
    /// Resample a request. `x0` must be finite (the caller checks).
    pub fn new(req: &PlanRequest<'_>, u_prev: Input, s: &MpcSettings) -> Problem {
        let n = s.horizon_steps;
        let dt = s.dt_s;
        let x0 = req.x0;
        let p0 = Vector2::new(x0[0], x0[1]);
        let goal = if finite2(&req.goal) { req.goal } else { p0 };
        let mut xref = State::zeros();
        xref[0] = goal[0];
        xref[1] = goal[1];
        let to_goal = goal - p0;
        xref[2] = if to_goal.norm() > s.heading_reference_radius_m {
            x0[2] + wrap_angle(to_goal[1].atan2(to_goal[0]) - x0[2])
        } else {
            x0[2]
        };

        let tracks = tracks_of(req, s, &p0);
        let segments = segments_of(req.wall_segments);
        let walls = req
            .half_planes
            .iter()
            .filter_map(|h| {
                let norm = h.normal.norm();
                if norm.is_finite() && norm > 1e-12 && h.offset.is_finite() {
                    Some(HalfPlane {
                        normal: h.normal / norm,
                        offset: h.offset / norm,
                    })
                } else {
                    None
                }
            })
            .collect();

        let b = &s.bicycle;
        let acc = b.max_force_n / b.mass_kg * dt;
        let rate = b.max_steer_rate_rad_s * dt;
        let slack = 1e-9;
        let mut vx_hi = Vec::with_capacity(n);
        let mut vx_lo = Vec::with_capacity(n);
        let mut delta_hi = Vec::with_capacity(n);
        let mut delta_lo = Vec::with_capacity(n);
        for k in 1..=n {
            let kf = k as f64;
            vx_hi.push(b.max_speed_m_s.max(x0[3] - kf * acc + slack));
            vx_lo.push((-b.max_reverse_speed_m_s).min(x0[3] + kf * acc - slack));
            delta_hi.push(b.max_steer_rad.max(x0[6] - kf * rate + slack));
            delta_lo.push((-b.max_steer_rad).min(x0[6] + kf * rate - slack));
        }

        Problem {
            n,
            dt_s: dt,
            x0,
            goal,
            xref,
            u_prev: s.bicycle.clamp_input(&u_prev),
            tracks,
            walls,
            segments,
            vx_hi,
            vx_lo,
            delta_hi,
            delta_lo,
        }
    }

    /// Whether the path through `points` (the robot's positions over the horizon, `p_0`
    /// first) crosses a wall segment, i.e. passes through a thin wall.
    pub fn path_crosses_a_segment(&self, points: &[Vector2<f64>]) -> bool {
        points
            .windows(2)
            .any(|w| self.segments.iter().any(|g| crosses(g, &w[0], &w[1])))
    }

    /// Wall rows per step: the fixed half-planes, then the segments.
    pub fn num_walls(&self) -> usize {
        self.walls.len() + self.segments.len()
    }

    /// Wall row `h` (fixed half-planes first, then segments) of horizon step `k` (1..=N) on
    /// the move from `p_prev` (step `k - 1`) to `p`: a half-plane holds along the move when
    /// it holds at both ends, so its row is on `p` (`t = 1`); a segment's row is on the
    /// move's point closest to it ([`segment_row`]). Its nonlinear value at `(p, p_prev)` is
    /// [`WallRow::value`] (positive: the disc is in the wall).
    pub fn wall_row(
        &self,
        s: &MpcSettings,
        h: usize,
        k: usize,
        p: &Vector2<f64>,
        p_prev: &Vector2<f64>,
    ) -> WallRow {
        match self.walls.get(h) {
            Some(w) => WallRow::at_end(HalfPlane {
                normal: w.normal,
                offset: w.offset - s.wall_margin_m,
            }),
            None => segment_row(
                &self.segments[h - self.walls.len()],
                p,
                p_prev,
                s.robot_radius_m + s.wall_margin_m,
                k == 1,
            ),
        }
    }

    /// The nonlinear collision constraint of `track` at step `k` (1..=N), linearised at the
    /// positions `pk` (step k) and `pkm1` (step k - 1).
    pub fn collision_row(
        &self,
        s: &MpcSettings,
        track: &Track,
        k: usize,
        pk: &Vector2<f64>,
        pkm1: &Vector2<f64>,
    ) -> LinearRow {
        let r = s.robot_radius_m;
        let a0 = track.radius_m;
        let row = match s.constraint {
            ConstraintSpec::Hard { sigma_multiple } => constraints::hard(
                pk,
                &track.mean_at(k),
                &track.cov_at(k),
                r,
                a0,
                sigma_multiple,
            ),
            ConstraintSpec::Chance { delta } => {
                constraints::chance(pk, &track.mean_at(k), &track.cov_at(k), r, a0, delta)
            }
            ConstraintSpec::Cbf { gamma } => {
                let now = constraints::barrier(pk, &track.mean_at(k), &track.cov_at(k), r, a0);
                let prev =
                    constraints::barrier(pkm1, &track.mean_at(k - 1), &track.cov_at(k - 1), r, a0);
                constraints::cbf(now, prev, gamma)
            }
        };
        if row.value.is_finite() && finite2(&row.grad_now) && finite2(&row.grad_prev) {
            row
        } else {
            // Only reachable for absurd magnitudes: an inactive row keeps the QP well posed.
            LinearRow {
                value: 1e6,
                grad_now: Vector2::zeros(),
                grad_prev: Vector2::zeros(),
            }
        }
    }

    /// The Hessian in `p_k` of step `k`'s collision row of `track` at `pk` as the planner's
    /// exact Hessian uses it (for the CBF, that of the row's `h_k(p_k)` term; the
    /// `-(1 - gamma) h_{k-1}` term of row `k + 1` is minus `(1 - gamma)` times it): the
    /// distance's for the hard row and the CBF, [`constraints::chance_hessian`] for the
    /// chance row (its back-off turns with `kappa`).
    pub fn collision_hessian(
        &self,
        s: &MpcSettings,
        track: &Track,
        k: usize,
        pk: &Vector2<f64>,
    ) -> Matrix2<f64> {
        let mu = track.mean_at(k);
        let h = match s.constraint {
            ConstraintSpec::Chance { delta } => {
                constraints::chance_hessian(pk, &mu, &track.cov_at(k), delta)
            }
            ConstraintSpec::Hard { .. } | ConstraintSpec::Cbf { .. } => {
                constraints::distance_hessian(pk, &mu)
            }
        };
        if h.iter().all(|v| v.is_finite()) {
            h
        } else {
            Matrix2::zeros()
        }
    }

    /// Relevance score of a track against a planned path (lower = more relevant): the smallest
    /// clearance `||p_k - mu_k|| - (r_robot + a0 + sqrt(lambda_max))` over the horizon plus
    /// `relevance_time_weight_m_s` times the time at which it occurs.
    pub fn relevance(&self, s: &MpcSettings, track: &Track, xs: &[State]) -> f64 {
        let mut best = f64::INFINITY;
        for (k, x) in xs.iter().enumerate().take(self.n + 1).skip(1) {
            let p = Vector2::new(x[0], x[1]);
            let clearance = (p - track.mean_at(k)).norm()
                - constraints::hard_radius(s.robot_radius_m, track.radius_m, &track.cov_at(k), 1.0);
            let score = clearance + s.relevance_time_weight_m_s * k as f64 * self.dt_s;
            if score < best {
                best = score;
            }
        }
        if best.is_finite() { best } else { f64::MAX }
    }

    /// Indices (into `tracks`) of the `k` most relevant tracks for the path `xs`, in
    /// increasing score (ties by index).
    pub fn select(&self, s: &MpcSettings, xs: &[State], k: usize) -> Vec<usize> {
        let mut scored: Vec<(f64, usize)> = self
            .tracks
            .iter()
            .enumerate()
            .map(|(i, t)| (self.relevance(s, t, xs), i))
            .collect();
        scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        scored.into_iter().take(k).map(|(_, i)| i).collect()
    }
}
