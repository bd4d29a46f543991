//! `motion-server`: the motion-cueing service around the [`motion_cueing`] engine.
//!
//! One engine-facing type runs a session ([`session_core::SessionCore`]: the engine and the phase
//! machine, sample by sample); everything else carries samples to it and commands away, or
//! observes it:
//!
//! - [`sessions`]: opening, the registry of live sessions, and one task per running session
//!   (watchdog, parking on the server's clock), fed by a transport:
//! - [`grpc`]: the `motion.v1.MotionCueing` service; [`zenoh`]: the same sessions over Zenoh;
//! - [`recording`]: MCAP files written by a thread of their own; [`session_store`]: the SQLite sessions
//!   table;
//! - [`replay`]: logged states from CSV through the same session, offline;
//! - [`wire`]: conversions between wire and engine types; [`config_source`]: presets or TOML
//!   files (the fidelity report as text is `motion_cueing::report_table`);
//! - [`campaigns`]: experiment campaigns (run plans, rating summaries);
//! - [`http`]: the REST API under `/api/v1`; [`auth`]: the bearer token both APIs require;
//!   [`text`]: the bounds on text in and out; [`tls`]: TLS on every transport;
//! - [`foxglove`]: the platform's 3-D scene for Foxglove, in recordings and live; [`shape`]: what
//!   a platform looks like, for the pictures of it;
//! - [`data_lock`]: one server per data directory;
//! - [`server::run`]: serve on a bound listener until a shutdown future resolves; [`settings`]:
//!   `serve`'s flags over its file over the defaults, and what may be exposed beyond loopback.

pub mod auth;
pub mod campaigns;
pub mod config_source;
pub mod data_lock;
pub mod foxglove;
pub mod grpc;
pub mod http;
pub mod listing;
pub mod memory;
pub mod recording;
pub mod replay;
pub mod server;
pub mod session_core;
pub mod session_store;
pub mod sessions;
pub mod settings;
pub mod shape;
pub mod text;
pub mod tls;
pub mod tuning;
pub mod wire;
pub mod zenoh;
