//! Exact statistics for verdicts (issue 5).
