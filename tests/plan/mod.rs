//! Integration tests for the plan stage.
