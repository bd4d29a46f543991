//! `motion-server`: the motion-cueing service around the [`motion_cueing`] engine.
//!
//! Today it owns the configuration sources (a preset name or a TOML file, [`config_source`]) and
//! the offline replay of logged vehicle states from CSV ([`replay`]) used to tune a washout on
//! real data. Sessions, transports, recording and storage build on the same engine.

pub mod config_source;
pub mod grpc;
pub mod recording;
pub mod replay;
pub mod report_table;
pub mod server;
pub mod session;
pub mod storage;
pub mod wire;
