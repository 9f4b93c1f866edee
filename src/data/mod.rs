//! TODO(issue): data stage.
