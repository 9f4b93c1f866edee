//! Command-line behaviour across stages: long sweep member names end to end.

mod long_names;
