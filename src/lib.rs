//! crowdspec: a scenario language, prediction + nonlinear MPC stack and statistical
//! verification for robots that move among pedestrians.
//!
//! One module per stage:
//! - [`lang`]: scenario files, from text to a typed [`scenario::ScenarioPlan`];
//! - [`data`]: ETH/UCY, HERMES and generic trajectory files;
//! - [`predict`]: forecasters producing a [`predict::Forecast`];
//! - [`plan`]: nonlinear MPC with collision constraints on clarabel QPs;
//! - [`sim`]: closed-loop episodes;
//! - [`verify`]: Monte Carlo, statistical verdicts, golden outputs;
//! - [`report`]: text, JSON, JUnit, Markdown and HTML outputs, pictures.
//!
//! The command-line interface in [`cli`] is a thin layer over these.

pub mod cli;
pub mod data;
pub mod lang;
pub mod lsp;
pub mod plan;
pub mod predict;
pub mod report;
pub mod scenario;
pub mod sim;
pub mod verify;
