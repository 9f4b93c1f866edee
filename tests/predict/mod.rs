//! Data loaders, baselines, metrics and the ensemble (issue 3).
mod baselines;
mod data;
mod ensemble;
mod eval_files;
mod fetch;
mod known_answer;
mod metrics;
mod shipped;
mod snapshots_test;
