//! Data loaders, baselines, metrics and the ensemble (issue 3).
mod data;
mod known_answer;
