//! TODO(issue): lang stage.
