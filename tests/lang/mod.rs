//! Integration tests for the lang stage.
