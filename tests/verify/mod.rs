//! Integration tests for the verify stage.
mod doubles;
mod golden;
mod html;
mod mc;
mod paired;
mod quick;
mod reports;
mod sim;
mod world;
