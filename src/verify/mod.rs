//! Verification: seeded Monte Carlo, statistical verdicts, golden outputs.

pub mod stats;
