//! Command-line behaviour across stages: conventions and rough edges, long sweep member
//! names end to end.

mod completions;
mod conventions;
mod export;
mod long_names;
mod progress;
mod shards;
