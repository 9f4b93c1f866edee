//! Closed-loop episodes: a run's scene is sampled from the scenario plan with its own
//! seeded streams ([`seed`]), pedestrians follow their scripts or replays with the noise
//! models applied ([`sample`]), and the robot is driven by the prediction + planning
//! stack ([`episode`]). Walls and obstacles become the planner's half-planes ([`geometry`]).

pub mod crowd;
pub mod episode;
pub mod geometry;
pub mod pedestrians;
pub mod sample;
pub mod seed;

pub use episode::{
    Dynamics, EndReason, EpisodeError, EpisodeMetrics, PlannerFactory, Stack, Timing, Trace,
    TraceContact, run_episode, simulate,
};
pub use sample::{ReplayData, SampledScene, TrackSet, sample_scene};
