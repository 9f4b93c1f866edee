//! TODO(issue): report stage.
