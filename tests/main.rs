//! The one integration-test binary. Each stage adds a module here.
mod cli;
mod lang;
mod lsp;
mod plan;
mod predict;
mod sim;
mod stats;
mod verify;
