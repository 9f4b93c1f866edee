//! Integration tests for the plan stage.
mod quick;
