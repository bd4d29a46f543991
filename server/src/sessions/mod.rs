//! Sessions, whatever carries them: opening (resolving and checking a request), the registry of
//! live sessions and how each one ends, and the task that runs one session between a transport's
//! [`StateSource`] and [`CommandSink`] — or, for a transport that calls back with each message
//! (Zenoh) or polls for the next one (a gRPC response stream), the session stepped right there
//! ([`pushed`]), its task keeping only the clocks.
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
