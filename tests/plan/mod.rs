//! Integration tests for the plan stage.
mod classify;
mod closed_loop;
mod constraints;
mod dynamics;
mod multistart;
mod qp;
mod reference;
mod robustness;
mod walls;
