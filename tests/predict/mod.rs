//! Integration tests for the predict stage.
