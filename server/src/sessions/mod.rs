//! Sessions, whatever carries them: opening (resolving and checking a request), the registry of
//! live sessions and how each one ends, and a live session stepped where its transport has its
//! messages — Zenoh's callback, a gRPC response stream asked for its next command ([`pushed`])
//! — with a task that keeps its clocks and parks it, sending into the transport's
//! [`CommandSink`] and reading its [`StateSource`] while it parks ([`task`]).
//!
//! gRPC ([`crate::grpc`]) and Zenoh ([`crate::zenoh`]) are adapters over this module: identical
//! input and configuration give identical commands over either.

mod error;
pub mod open;
mod owner;
pub mod pushed;
mod registry;
pub mod replay_service;
mod slot;
pub mod task;
#[cfg(test)]
mod testing;
pub mod view;

pub use error::{ErrorKind, ServiceError};
pub use owner::{Foreign, Owner};
pub use registry::{
    IDLE_OPEN_TIMEOUT, MAX_SESSIONS, MAX_SESSIONS_LIMIT, MAX_VIEWERS_PER_SESSION, Registry,
};
pub use task::{CommandSink, FirstState, Inbound, Silent, StateSource, end_status};
