//! Integration tests for the plan stage.
mod closed_loop;
mod constraints;
mod dynamics;
mod reference;
mod robustness;
mod walls;
