//! Integration tests for the verify stage.
