//! The subcommands of `motion-cli`.

pub mod report;
pub mod session;
pub mod stream;
