//! OCP instances as JSON (`crowdspec bench planner --export FILE`), so that other solvers can be
//! run on exactly the same problems. Schema: `book/src/ocp-export.md`.

use serde::{Deserialize, Serialize};

use super::problem::Track;
use super::settings::MpcSettings;
use super::sqp::{KktResidual, SolveReport};
use super::{SolveStatus, StepOutcome};

/// Version of the export schema.
pub const EXPORT_SCHEMA_VERSION: u32 = 2;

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
    /// Cost of `states`/`inputs` (stage 0 included, slack penalty excluded).
    pub cost: f64,
    pub status: SolveStatus,
    pub sqp_iterations: u32,
    pub kkt: KktResidual,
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
    /// `dist(p_k, segment) >= robot_radius_m` on the side the robot comes from. Schema 2.
    #[serde(default)]
    pub wall_segments: Vec<[f64; 4]>,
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
        OcpInstance {
            step,
            settings: s.clone(),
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
            solution: ExportSolution {
                states: it.xs.iter().map(st).collect(),
                inputs: it.us.iter().map(|u| [u[0], u[1]]).collect(),
                slack: it.slack.clone(),
                wall_slack: it.wall_slack.clone(),
                cost: report.cost,
                status: outcome.status,
                sqp_iterations: outcome.sqp_iterations,
                kkt: report.kkt,
            },
        }
    }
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
