//! Known-answer tests for the statistics.
