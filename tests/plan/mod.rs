//! Integration tests for the plan stage.
mod dynamics;
mod quick;
