//! `motion-server`'s commands, one module each; `main.rs` parses the command line and dispatches.

pub mod compare;
pub mod presets;
pub mod replay;
pub mod serve;
pub mod tune;
