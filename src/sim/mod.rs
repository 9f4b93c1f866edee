//! TODO(issue): sim stage.
