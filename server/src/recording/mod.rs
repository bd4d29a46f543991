//! Session recordings in MCAP (DESIGN.md §10), written off the hot path.
//!
//! One file per session, `<data-dir>/recordings/<session-id>.mcap`: channel `/vehicle_state`
//! (every state received, valid or not) and `/platform_command` (every command sent), both
//! protobuf with the build's `FileDescriptorSet` as schema, so Foxglove and Python's `mcap` +
//! `mcap-protobuf-support` decode them; metadata record `session` (resolved configurations,
//! parameters, labels) at the start and `summary` (end reason, counts, fidelity report) at the
//! end. Chunks are zstd-compressed and closed at least every second ([`FLUSH_INTERVAL`]), so a
//! crash loses at most the last second and the rest stays readable.
//!
//! The session hands messages to a dedicated writer thread through a bounded queue with
//! `try_send`, and the thread drains it every [`POLL_INTERVAL`]: the stream never waits on disk,
//! and never even wakes the writer. A full queue (the disk cannot keep up) or a dead
//! writer is reported to the session as [`RecordingError`], which parks it as faulted rather than
//! silently losing data.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::mpsc::{Receiver, SyncSender, TryRecvError, TrySendError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use motion_proto::v1 as pb;

mod read;
pub use read::{Recording, read};

/// Chunks are closed and flushed at least this often.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);

/// How often the writer thread drains the queue. 10 ms of a 1 kHz session is 20 messages.
pub const POLL_INTERVAL: Duration = Duration::from_millis(10);

/// Messages the queue holds before the writer is considered unable to keep up: 30 s of a 1 kHz
/// session's states and commands (a few MB), and a burst of a whole maneuver sent as fast as the
/// network allows.
pub const QUEUE_CAPACITY: usize = 65_536;

/// Topic of the vehicle states.
pub const STATE_TOPIC: &str = "/vehicle_state";
/// Topic of the platform commands.
pub const COMMAND_TOPIC: &str = "/platform_command";

/// A recording that failed.
#[derive(Debug, thiserror::Error)]
pub enum RecordingError {
    /// The file could not be created or written.
    #[error("{path}: {error}")]
    Io {
        /// The recording.
        path: String,
        /// Why.
        error: std::io::Error,
    },
    /// The MCAP writer failed.
    #[error("{path}: {error}")]
    Mcap {
        /// The recording.
        path: String,
        /// Why.
        error: mcap::McapError,
    },
    /// The writer could not keep up and messages would have been lost.
    #[error("the recording queue is full ({QUEUE_CAPACITY} messages): the disk cannot keep up")]
    QueueFull,
    /// The writer thread has stopped (after an error it reports when finished).
    #[error("the recording writer stopped")]
    WriterStopped,
}

enum Item {
    State(u64, pb::VehicleState),
    Command(u64, pb::PlatformCommand),
    Metadata(String, BTreeMap<String, String>),
}

/// The session side of a recording: queue messages, then finish.
pub struct Recorder {
    queue: SyncSender<Item>,
    writer: JoinHandle<Result<u64, RecordingError>>,
}

fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

impl Recorder {
    /// Creates the file and starts its writer thread, with the `session` metadata record.
    pub fn create(path: &Path, session: BTreeMap<String, String>) -> Result<Self, RecordingError> {
        let shown = path.display().to_string();
        let file = File::create(path).map_err(|error| RecordingError::Io {
            path: shown.clone(),
            error,
        })?;
        let mut writer = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("")
            .library(concat!("motion-server ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|error| RecordingError::Mcap {
                path: shown.clone(),
                error,
            })?;
        let mcap_err = |error| RecordingError::Mcap {
            path: shown.clone(),
            error,
        };
        let descriptors = motion_proto::FILE_DESCRIPTOR_SET;
        let state_schema = writer
            .add_schema("motion.v1.VehicleState", "protobuf", descriptors)
            .map_err(mcap_err)?;
        let command_schema = writer
            .add_schema("motion.v1.PlatformCommand", "protobuf", descriptors)
            .map_err(mcap_err)?;
        let no_metadata = BTreeMap::new();
        let state_channel = writer
            .add_channel(state_schema, STATE_TOPIC, "protobuf", &no_metadata)
            .map_err(mcap_err)?;
        let command_channel = writer
            .add_channel(command_schema, COMMAND_TOPIC, "protobuf", &no_metadata)
            .map_err(mcap_err)?;
        writer
            .write_metadata(&mcap::records::Metadata {
                name: "session".into(),
                metadata: session,
            })
            .map_err(mcap_err)?;
        writer.flush().map_err(mcap_err)?;
        let (queue, items) = std::sync::mpsc::sync_channel(QUEUE_CAPACITY);
        let channels = Channels {
            state: state_channel,
            command: command_channel,
        };
        let thread_path = shown.clone();
        let writer = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || write_loop(writer, items, channels, &thread_path))
            .map_err(|error| RecordingError::Io { path: shown, error })?;
        Ok(Self { queue, writer })
    }

    fn push(&self, item: Item) -> Result<(), RecordingError> {
        self.queue.try_send(item).map_err(|e| match e {
            TrySendError::Full(_) => RecordingError::QueueFull,
            TrySendError::Disconnected(_) => RecordingError::WriterStopped,
        })
    }

    /// Queues a received state.
    pub fn state(&self, state: pb::VehicleState) -> Result<(), RecordingError> {
        self.push(Item::State(now_ns(), state))
    }

    /// Queues a sent command.
    pub fn command(&self, command: pb::PlatformCommand) -> Result<(), RecordingError> {
        self.push(Item::Command(now_ns(), command))
    }

    /// Writes the `summary` metadata record and closes the file; returns the messages written.
    /// Blocks until the writer is done: call it off the hot path.
    pub fn finish(self, summary: BTreeMap<String, String>) -> Result<u64, RecordingError> {
        // The summary goes through the queue behind every message; if the queue is full, wait.
        let queued = self.queue.send(Item::Metadata("summary".into(), summary));
        drop(self.queue);
        let written = self
            .writer
            .join()
            .map_err(|_| RecordingError::WriterStopped)??;
        queued.map_err(|_| RecordingError::WriterStopped)?;
        Ok(written)
    }
}

struct Channels {
    state: u16,
    command: u16,
}

fn write_loop(
    mut writer: mcap::Writer<BufWriter<File>>,
    items: Receiver<Item>,
    channels: Channels,
    path: &str,
) -> Result<u64, RecordingError> {
    let mcap_err = |error| RecordingError::Mcap {
        path: path.to_owned(),
        error,
    };
    let mut sequence = [0u32; 2];
    let mut written = 0u64;
    let mut buffer = Vec::new();
    let mut last_flush = Instant::now();
    loop {
        // Drain what is queued, then sleep: the session never wakes this thread (no syscall on
        // the hot path), it finds the messages on its next round.
        let mut disconnected = false;
        loop {
            match items.try_recv() {
                Ok(Item::State(log_time, state)) => {
                    write_message(
                        &mut writer,
                        &mut buffer,
                        channels.state,
                        &mut sequence[0],
                        log_time,
                        state.time_s,
                        &state,
                    )
                    .map_err(mcap_err)?;
                    written += 1;
                }
                Ok(Item::Command(log_time, command)) => {
                    write_message(
                        &mut writer,
                        &mut buffer,
                        channels.command,
                        &mut sequence[1],
                        log_time,
                        command.time_s,
                        &command,
                    )
                    .map_err(mcap_err)?;
                    written += 1;
                }
                Ok(Item::Metadata(name, metadata)) => {
                    writer
                        .write_metadata(&mcap::records::Metadata { name, metadata })
                        .map_err(mcap_err)?;
                }
                Err(TryRecvError::Empty) => break,
                Err(TryRecvError::Disconnected) => {
                    disconnected = true;
                    break;
                }
            }
        }
        if disconnected {
            break;
        }
        if last_flush.elapsed() >= FLUSH_INTERVAL {
            writer.flush().map_err(mcap_err)?;
            last_flush = Instant::now();
        }
        std::thread::sleep(POLL_INTERVAL);
    }
    writer.finish().map_err(mcap_err)?;
    Ok(written)
}

fn write_message(
    writer: &mut mcap::Writer<BufWriter<File>>,
    buffer: &mut Vec<u8>,
    channel_id: u16,
    sequence: &mut u32,
    log_time: u64,
    sim_time_s: f64,
    message: &impl prost::Message,
) -> Result<(), mcap::McapError> {
    buffer.clear();
    message
        .encode(buffer)
        .map_err(|e| mcap::McapError::Io(std::io::Error::other(e)))?;
    *sequence = sequence.wrapping_add(1);
    // Publish time: the simulation time of the state or command, in ns (0 before t = 0).
    let publish_time = if sim_time_s.is_finite() && sim_time_s > 0.0 {
        (sim_time_s * 1e9) as u64
    } else {
        0
    };
    writer.write_to_known_channel(
        &mcap::records::MessageHeader {
            channel_id,
            sequence: *sequence,
            log_time,
            publish_time,
        },
        buffer,
    )
}
