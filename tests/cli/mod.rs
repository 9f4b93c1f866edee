//! Command-line behaviour across stages: conventions and rough edges, long sweep member
//! names end to end.

mod conventions;
mod long_names;
mod progress;
