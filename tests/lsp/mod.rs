//! The language server (`crowdspec lsp`): protocol-level tests of every request, driven
//! in memory and as a child process over stdio; a real client (Neovim, headless); the
//! schema table against the checker; the TextMate grammar on the shipped scenarios.

mod client;
mod grammar;
mod neovim;
mod protocol;
mod schema;
