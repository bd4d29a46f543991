//! Session recordings in MCAP: the file layout, a reader and a synchronous
//! writer, shared by the server (which records sessions and replays them), the client (which
//! plots them) and tests.
//!
//! One file per session: channel [`STATE_TOPIC`] holds every vehicle state received (valid or
//! not) and [`COMMAND_TOPIC`] every command sent, both protobuf with this build's
//! [`FILE_DESCRIPTOR_SET`](crate::FILE_DESCRIPTOR_SET) as schema, so Foxglove and Python's
//! `mcap` with `mcap-protobuf-support` decode them. Metadata record [`SESSION_METADATA`] (resolved
//! configurations, parameters, labels) comes first, [`SUMMARY_METADATA`] (end reason, counts,
//! fidelity report) last. Chunks are zstd-compressed.

mod messages;
mod read;
mod recover;
mod stream;
mod write;

pub use messages::{MessageReader, SessionMessage};
pub use read::{Recording, read, read_bytes};
pub use recover::{RecoverError, Recovered, Recovery, recover};
pub use stream::{StateBatch, StateReader, Tail};
pub use write::RecordingWriter;

/// Topic of the vehicle states.
pub const STATE_TOPIC: &str = "/vehicle_state";
/// Topic of the platform commands.
pub const COMMAND_TOPIC: &str = "/platform_command";
/// Metadata record written when the session opens.
pub const SESSION_METADATA: &str = "session";
/// Metadata record written when the session ends.
pub const SUMMARY_METADATA: &str = "summary";

/// A recording that could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ReadError {
    /// The file could not be read.
    #[error("{path}: {error}")]
    Io {
        /// The recording.
        path: String,
        /// Why.
        error: std::io::Error,
    },
    /// The file is not MCAP.
    #[error("{path}: not an MCAP recording: {error}")]
    Mcap {
        /// The recording.
        path: String,
        /// Why.
        error: mcap::McapError,
    },
    /// A message comes before the record of its channel (MCAP forbids it; the streaming reader
    /// refuses it rather than hold the rest of the file).
    #[error("{path}: message {index} comes before its channel record")]
    Unchannelled {
        /// The recording.
        path: String,
        /// Its position among the file's messages, from 0.
        index: usize,
    },
    /// A message on one of the session topics is not the message its topic holds.
    #[error("{path}: message {index} on {topic} does not decode: {error}")]
    Decode {
        /// The recording.
        path: String,
        /// The topic.
        topic: &'static str,
        /// Its position on the topic, from 0.
        index: usize,
        /// Why.
        error: prost::DecodeError,
    },
}
