//! OCP instances as JSON (`crowdspec bench planner --export FILE`), so that other solvers can be
//! run on exactly the same problems. Schema: `book/src/ocp-export.md`.

use serde::{Deserialize, Serialize};

use super::dynamics::rk4_step;
use super::problem::Track;
use super::qp::Layout;
use super::settings::MpcSettings;
use super::sqp::{Iterate, KktResidual, SolveReport, ocp_cost};
use super::{SolveStatus, StepOutcome};

/// Version of the export schema (3: solve times, multipliers and the initial guess; 4: a wall
/// segment's row holds along each move, not only at the instants).
pub const EXPORT_SCHEMA_VERSION: u32 = 4;

/// Our solve times of one instance (s): those of the step that recorded it, or in
/// `bench planner --export` the per-step minimum over the repeats (as the benchmark rows).
/// Schema 3; zeros in older files.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ExportTiming {
    /// The whole control step (`StepOutcome::solve_time_s`).
    pub solve_time_s: f64,
    /// Inside clarabel.
    pub qp_time_s: f64,
    /// From the measured state to the input (RTI: the feedback phase; SQP: the whole step).
    pub feedback_time_s: f64,
}

/// The multipliers at our returned iterate (the last QP's or Newton step's), clarabel's
/// signs: the Lagrangian is `f + sum y c` with every row written `c = 0` or `c <= 0`.
/// Schema 3.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ExportMultipliers {
    /// `[N][7]`: row `k` is `x_{k+1} - RK4(x_k, u_k) = 0`.
    pub dynamics: Vec<[f64; 7]>,
    /// `[N][K]`: row `(k, j)` is `-(g_j(k + 1) + s_{k+1}) <= 0` for pedestrian `selected[j]`
    /// at step `k + 1` (`y >= 0`, at most `slack_penalty`).
    pub collision: Vec<Vec<f64>>,
    /// `[N][H]`: row `(k, h)` is the wall row `h` at step `k + 1` (`half_planes` first, then
    /// `wall_segments`), `c <= 0` with `c` the distance the disc is inside the wall minus
    /// `w_{k+1}` (`y >= 0`, at most `wall_slack_penalty`); from schema 4 a segment's
    /// distance is that of the move from `p_k` to `p_{k+1}`. Empty without walls.
    pub walls: Vec<Vec<f64>>,
}

impl ExportMultipliers {
    /// Split a full QP multiplier vector (rows in [`Layout`] order).
    pub fn of_qp(l: &Layout, y: &[f64]) -> ExportMultipliers {
        let dynamics = (0..l.n)
            .map(|k| std::array::from_fn(|i| y[7 * k + i]))
            .collect();
        let collision = (1..=l.n)
            .map(|k| (0..l.k).map(|j| y[l.coll_row(k, j)]).collect())
            .collect();
        let walls = if l.has_walls() {
            (1..=l.n)
                .map(|k| (0..l.h).map(|h| y[l.wall_row(k, h)]).collect())
                .collect()
        } else {
            Vec::new()
        };
        ExportMultipliers {
            dynamics,
            collision,
            walls,
        }
    }
}

/// An iterate as exported: the initial guess our solve started from. Schema 3.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct ExportIterate {
    /// `x_0 .. x_N` (in RTI, `x_0` is the predicted state the QP was prepared at).
    pub states: Vec<[f64; 7]>,
    /// `u_0 .. u_{N-1}`.
    pub inputs: Vec<[f64; 2]>,
    /// `s_1 .. s_N`.
    pub slack: Vec<f64>,
    /// `w_1 .. w_N`.
    pub wall_slack: Vec<f64>,
}

impl ExportIterate {
    pub fn of(it: &Iterate) -> ExportIterate {
        ExportIterate {
            states: it
                .xs
                .iter()
                .map(|x| std::array::from_fn(|i| x[i]))
                .collect(),
            inputs: it.us.iter().map(|u| [u[0], u[1]]).collect(),
            slack: it.slack.clone(),
            wall_slack: it.wall_slack.clone(),
        }
    }
}

/// Our solution of one instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExportSolution {
    /// `x_0 .. x_N`.
    pub states: Vec<[f64; 7]>,
    /// `u_0 .. u_{N-1}`.
    pub inputs: Vec<[f64; 2]>,
    /// Collision slack `s_1 .. s_N` (m).
    pub slack: Vec<f64>,
    /// Wall slack `w_1 .. w_N` (m; zeros without walls). Schema 2.
    #[serde(default)]
    pub wall_slack: Vec<f64>,
    /// Cost of `states`/`inputs` (stage 0 included, slack penalty excluded). Before schema 3
    /// it was that of the applied plan (the inputs rolled out), which differs from it by the
    /// dynamics defects of `states`.
    pub cost: f64,
    pub status: SolveStatus,
    pub sqp_iterations: u32,
    pub kkt: KktResidual,
    /// `[N][7]`: the dynamics defects `x_{k+1} - RK4(x_k, u_k)` of `states`/`inputs` by our
    /// RK4 (`plan::dynamics::rk4_step`), so that a reference can check its model against ours
    /// (its own defects of the same states must agree to rounding). Schema 3.
    #[serde(default)]
    pub defects: Vec<[f64; 7]>,
    /// Our solve times. Schema 3.
    #[serde(default)]
    pub timing: ExportTiming,
    /// The multipliers at `states`/`inputs` (none when no QP gave any, or the status is a
    /// fallback and the applied plan is not the solver's iterate). Schema 3.
    #[serde(default)]
    pub multipliers: Option<ExportMultipliers>,
}

/// One control step's OCP.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OcpInstance {
    /// Control step index within its episode.
    pub step: usize,
    pub settings: MpcSettings,
    pub x0: [f64; 7],
    pub goal: [f64; 2],
    /// The reference state `x_ref` of the cost.
    pub reference: [f64; 7],
    /// The input applied at the previous step (`u_{-1}` of the rate cost).
    pub u_prev: [f64; 2],
    /// Bounds on `vx` and `delta` at steps `1..=N`.
    pub vx_max: Vec<f64>,
    pub vx_min: Vec<f64>,
    pub delta_max: Vec<f64>,
    pub delta_min: Vec<f64>,
    /// Every usable pedestrian, resampled onto the grid `k = 0..=N`.
    pub pedestrians: Vec<Track>,
    /// Forecast indices of the pedestrians that were in our QP (the K most relevant).
    pub selected: Vec<usize>,
    /// Walls `[nx, ny, offset]`: `nx px + ny py <= offset`, unit normal (robot radius
    /// included).
    pub half_planes: Vec<[f64; 3]>,
    /// Wall segments `[ax, ay, bx, by]` (robot radius not included): at every step `k`,
    /// `dist(p_k, segment) >= robot_radius_m` on the side the robot comes from (schema 2),
    /// and from schema 4 along the whole move from `p_{k-1}` to `p_k` (see
    /// `book/src/ocp-export.md`).
    #[serde(default)]
    pub wall_segments: Vec<[f64; 4]>,
    /// The iterate our solve started from. Schema 3.
    #[serde(default)]
    pub initial_guess: Option<ExportIterate>,
    pub solution: ExportSolution,
}

impl OcpInstance {
    /// The instance of control step `step` from what the planner returned and reported.
    pub fn from_step(
        step: usize,
        s: &MpcSettings,
        outcome: &StepOutcome,
        report: &SolveReport,
    ) -> OcpInstance {
        let st = |x: &super::State| std::array::from_fn(|i| x[i]);
        let prob = &report.problem;
        let it = &report.iterate;
        let multipliers = match (&report.multipliers, outcome.status) {
            (_, SolveStatus::Fallback) => None,
            (Some(y), _) => Some(ExportMultipliers::of_qp(&report.layout, y)),
            (None, _) => None,
        };
        OcpInstance {
            step,
            settings: MpcSettings {
                slack_penalty: report.slack_penalty,
                ..s.clone()
            },
            x0: st(&prob.x0),
            goal: [prob.goal[0], prob.goal[1]],
            reference: st(&prob.xref),
            u_prev: [prob.u_prev[0], prob.u_prev[1]],
            vx_max: prob.vx_hi.clone(),
            vx_min: prob.vx_lo.clone(),
            delta_max: prob.delta_hi.clone(),
            delta_min: prob.delta_lo.clone(),
            pedestrians: prob.tracks.clone(),
            selected: report.selected.clone(),
            half_planes: prob
                .walls
                .iter()
                .map(|w| [w.normal[0], w.normal[1], w.offset])
                .collect(),
            wall_segments: prob
                .segments
                .iter()
                .map(|g| [g.a[0], g.a[1], g.b[0], g.b[1]])
                .collect(),
            initial_guess: Some(ExportIterate::of(&report.start)),
            solution: ExportSolution {
                states: it.xs.iter().map(st).collect(),
                inputs: it.us.iter().map(|u| [u[0], u[1]]).collect(),
                slack: it.slack.clone(),
                wall_slack: it.wall_slack.clone(),
                cost: ocp_cost(s, prob, &it.xs, &it.us),
                status: outcome.status,
                sqp_iterations: outcome.sqp_iterations,
                kkt: report.kkt,
                defects: defects(s, &it.xs, &it.us),
                timing: ExportTiming {
                    solve_time_s: outcome.solve_time_s,
                    qp_time_s: outcome.qp_time_s,
                    feedback_time_s: outcome.feedback_time_s,
                },
                multipliers,
            },
        }
    }
}

impl OcpInstance {
    /// The objective of `book/src/ocp-export.md` (without the slack penalties) at `states` and
    /// `inputs`, from the instance's own data alone (weights, `reference`, `u_prev`): what a
    /// reference solver computes. Equals `solution.cost` at the solution.
    pub fn cost_of(&self, states: &[[f64; 7]], inputs: &[[f64; 2]]) -> f64 {
        let w = &self.settings.weights;
        let n = self.settings.horizon_steps;
        let mut c = 0.0;
        for (k, x) in states.iter().enumerate().take(n + 1) {
            let scale = if k == n { w.terminal_scale } else { 1.0 };
            for ((xi, ri), qi) in x.iter().zip(&self.reference).zip(&w.q) {
                let e = xi - ri;
                c += scale * qi * e * e;
            }
        }
        let mut prev = self.u_prev;
        for u in inputs.iter().take(n) {
            for i in 0..2 {
                let du = u[i] - prev[i];
                c += w.r[i] * u[i] * u[i] + w.s[i] * du * du;
            }
            prev = *u;
        }
        c
    }
}

/// `x_{k+1} - RK4(x_k, u_k)` for `k = 0..N-1`.
fn defects(s: &MpcSettings, xs: &[super::State], us: &[super::Input]) -> Vec<[f64; 7]> {
    xs.windows(2)
        .zip(us)
        .map(|(x, u)| {
            let d = x[1] - rk4_step(&x[0], u, s.dt_s, &s.bicycle);
            std::array::from_fn(|i| d[i])
        })
        .collect()
}

/// The whole export file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OcpExport {
    pub schema_version: u32,
    /// Free-form description of where the instances come from.
    pub source: String,
    pub episodes: Vec<ExportEpisode>,
}

/// The instances of one closed-loop episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExportEpisode {
    pub name: String,
    pub instances: Vec<OcpInstance>,
}
