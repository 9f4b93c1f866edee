//! The one integration-test binary. Each stage adds a module here.
mod lang;
mod plan;
mod predict;
mod sim;
mod stats;
mod verify;
