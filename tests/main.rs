//! The one integration-test binary. Each stage adds a module here.
mod lang;
mod predict;
mod plan;
mod verify;
mod stats;
