//! Session recordings in MCAP, written off the hot path.
//!
//! One file per session, `<data-dir>/recordings/<session-id>.mcap`, in the layout of
//! [`motion_proto::recording`] (states, commands, `session` and `summary` metadata). Chunks are
//! closed when full and at the latest at the writer's first wake-up ([`POLL_INTERVAL`]) a second
//! ([`FLUSH_INTERVAL`]) after the last, so a crash loses at most the last 1.05 s and the rest
//! stays readable.
//!
//! The session encodes each message straight into a buffer the recorder shares with a dedicated
//! writer thread, which swaps it for its own empty one every [`POLL_INTERVAL`] (or at once when
//! it is half full: a burst faster than real time) and writes it out: the stream never waits on
//! disk, never allocates (both buffers are reserved once), and in real time never even wakes
//! the writer. The buffers are sized by time and bytes ([`buffer_bytes`]): [`BUFFERED_SECONDS`]
//! of the session's messages at its nominal rate, within [`MIN_BUFFER_BYTES`] and
//! [`MAX_BUFFER_BYTES`] — not by a count of slots, which an enum of the largest message makes
//! costly.
//!
//! A session that keeps real time never fills half its buffer. A client that sends faster than
//! real time (a maneuver streamed as fast as the link goes) can outrun any disk: its session
//! waits, without blocking a thread, for the writer to take what is buffered before it reads
//! the next state ([`Recorder::behind`], [`Recorder::caught_up`]), so the client is slowed to
//! what the disk writes instead of being parked for it. A full buffer — the disk has stalled
//! ([`WRITER_STALL`]) under a session that keeps real time, or a session that cannot wait (a
//! state answered in Zenoh's own callback) outran it — or a dead writer is reported to the
//! session as [`RecordingError`], which parks it as faulted rather than silently losing data.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use motion_proto::recording::RecordingWriter;
use motion_proto::v1 as pb;

use crate::foxglove::track::Track;
use crate::shape::Shape;

pub use motion_proto::recording::{COMMAND_TOPIC, ReadError, Recording, STATE_TOPIC};

/// Reads a recording, tolerating a truncated tail (see [`motion_proto::recording::read`]).
pub fn read(path: &Path) -> Result<Recording, ReadError> {
    motion_proto::recording::read(path)
}

/// Chunks are closed and flushed at the writer's first wake-up once this has passed since the
/// last flush.
pub const FLUSH_INTERVAL: Duration = Duration::from_secs(1);

/// How often the writer thread takes what is buffered. 50 ms of a 1 kHz session is 100 messages,
/// a tenth of what the buffer holds at half. Each session has a writer thread, and its wake-ups
/// are not free: with 128 sessions at 250 Hz on the 2-core test machine, taking every 50 ms
/// instead of every 10 ms cut the server's CPU per state by a fifth, though on a machine the
/// sessions fill the tail grew (the capacity benchmark, docs "Performance"). A crash loses at
/// most 40 ms more for it: the last 1.05 s instead of 1.01 s (chunks are closed at the first
/// wake-up a [`FLUSH_INTERVAL`] after the last).
pub const POLL_INTERVAL: Duration = Duration::from_millis(50);

/// Seconds of a session's messages at its nominal rate the buffer holds: the longest the disk
/// may stall before the session parks as faulted.
pub const BUFFERED_SECONDS: f64 = 1.0;

/// Bytes of a state and its command as encoded, about (a hexapod's command with six leg
/// lengths, the servo pose and the cues; the state).
const PAIR_BYTES: usize = 400;

/// A writer that has taken nothing for this long is stalled, not merely behind a session fed
/// faster than real time (half a buffer holds half a second at the nominal rate).
pub const WRITER_STALL: Duration = Duration::from_millis(250);

/// The smallest buffer, bytes: a burst of a maneuver sent faster than real time fills it in a few
/// ms, and the writer, woken at half, drains it as fast.
pub const MIN_BUFFER_BYTES: usize = 256 * 1024;

/// The largest buffer, bytes (a session at 2.6 kHz or more).
pub const MAX_BUFFER_BYTES: usize = 1024 * 1024;

/// Chunk size of live recordings, bytes (before compression): the writer's chunk buffer is
/// memory of every session, and a second of a 1 kHz session is about this much anyway (chunks
/// are closed every [`FLUSH_INTERVAL`]).
const CHUNK_BYTES: u64 = 256 * 1024;

/// Each of the two buffers of a session at `nominal_rate_hz`, bytes.
pub fn buffer_bytes(nominal_rate_hz: f64) -> usize {
    let wanted = BUFFERED_SECONDS * nominal_rate_hz.max(0.0) * PAIR_BYTES as f64;
    (wanted as usize).clamp(MIN_BUFFER_BYTES, MAX_BUFFER_BYTES)
}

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
    #[error("the recording buffer is full ({bytes} bytes): the disk cannot keep up")]
    QueueFull {
        /// The buffer's size.
        bytes: usize,
    },
    /// The writer thread has stopped (after an error it reports when finished).
    #[error("the recording writer stopped")]
    WriterStopped,
}

/// A buffered message's kind (its frame's first byte).
const STATE: u8 = 0;
const COMMAND: u8 = 1;

/// A frame's header: kind, log time (ns, u64), simulation time (s, f64), length (u32); then the
/// encoded message.
const FRAME_HEADER: usize = 1 + 8 + 8 + 4;

/// What the session and the writer share.
struct Shared {
    /// Frames not yet taken by the writer; its capacity is the budget and never grows.
    pending: Mutex<Vec<u8>>,
    /// The budget, bytes.
    budget: usize,
    /// Set when the session is done: the writer takes the rest, writes the summary, finishes.
    summary: Mutex<Option<BTreeMap<String, String>>>,
    done: AtomicBool,
    /// Cleared when the writer thread stops.
    alive: AtomicBool,
    /// Told each time the writer has taken the pending frames (and when it stops).
    taken: tokio::sync::Notify,
    /// When the writer last took them, ns after `created`.
    taken_at_ns: std::sync::atomic::AtomicU64,
    created: Instant,
}

/// Clears [`Shared::alive`] when the writer thread ends, however it ends, and frees the
/// buffer (nothing can be pushed any more; a [`Backlog`] may outlive the recording).
struct Alive(Arc<Shared>);

impl Drop for Alive {
    fn drop(&mut self) {
        self.0.alive.store(false, Ordering::Release);
        if let Ok(mut pending) = self.0.pending.lock() {
            *pending = Vec::new();
        }
        self.0.taken.notify_waiters();
    }
}

impl Shared {
    /// See [`Recorder::behind`].
    fn behind(&self) -> bool {
        let half_full = self
            .pending
            .lock()
            .is_ok_and(|pending| pending.len() > self.budget / 2);
        half_full && self.since_taken() < WRITER_STALL
    }

    /// Time since the writer last took the pending frames.
    fn since_taken(&self) -> Duration {
        let taken_ns = self.taken_at_ns.load(Ordering::Acquire);
        self.created
            .elapsed()
            .saturating_sub(Duration::from_nanos(taken_ns))
    }

    /// See [`Recorder::caught_up`]; `writer` is woken to take the buffer at once.
    async fn caught_up(&self, writer: Option<&std::thread::Thread>) {
        loop {
            // Registered before the check, so a take between the two is not missed.
            let taken = self.taken.notified();
            tokio::pin!(taken);
            taken.as_mut().enable();
            if !self.alive.load(Ordering::Acquire) || !self.behind() {
                return;
            }
            if let Some(writer) = writer {
                writer.unpark();
            }
            // A stalled writer lets the window pass: `behind` is false then.
            let _ = tokio::time::timeout(WRITER_STALL, taken).await;
        }
    }
}

/// A handle on a recorder's buffer, apart from the recorder: whether the session outruns the
/// writer, and a wait until it has caught up ([`Recorder::backlog`]).
#[derive(Clone)]
pub struct Backlog {
    shared: Arc<Shared>,
    writer: Option<std::thread::Thread>,
}

impl Backlog {
    /// See [`Recorder::behind`].
    pub fn behind(&self) -> bool {
        self.shared.behind()
    }

    /// See [`Recorder::caught_up`].
    pub async fn caught_up(self) {
        self.shared.caught_up(self.writer.as_ref()).await;
    }
}

/// The session side of a recording: buffer messages, then finish. Dropped without
/// [`Recorder::finish`] (a session that never started), its writer still writes what was
/// buffered, finishes the file and ends.
pub struct Recorder {
    shared: Arc<Shared>,
    writer: Option<JoinHandle<Result<u64, RecordingError>>>,
}

impl Drop for Recorder {
    fn drop(&mut self) {
        self.shared.done.store(true, Ordering::Release);
        if let Some(writer) = &self.writer {
            writer.thread().unpark();
        }
    }
}

/// The wall clock, ns since the Unix epoch (0 before it).
pub(crate) fn now_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| u64::try_from(d.as_nanos()).unwrap_or(u64::MAX))
}

impl Recorder {
    /// Creates the file and starts its writer thread, with the `session` metadata record and
    /// buffers for a session at `nominal_rate_hz` ([`buffer_bytes`]); with `shape`, the
    /// platform's scene for Foxglove beside the session's channels ([`crate::foxglove::track`]).
    pub fn create(
        path: &Path,
        session: BTreeMap<String, String>,
        nominal_rate_hz: f64,
        shape: Option<Shape>,
    ) -> Result<Self, RecordingError> {
        let shown = path.display().to_string();
        let file = File::create(path).map_err(|error| RecordingError::Io {
            path: shown.clone(),
            error,
        })?;
        let mcap_err = |error| RecordingError::Mcap {
            path: shown.clone(),
            error,
        };
        let mut writer =
            RecordingWriter::with_chunk_size(BufWriter::new(file), session, CHUNK_BYTES)
                .map_err(mcap_err)?;
        let track = shape
            .map(|shape| Track::add(&mut writer, shape))
            .transpose()
            .map_err(mcap_err)?;
        writer.flush().map_err(mcap_err)?;
        let budget = buffer_bytes(nominal_rate_hz);
        let shared = Arc::new(Shared {
            pending: Mutex::new(Vec::with_capacity(budget)),
            budget,
            summary: Mutex::new(None),
            done: AtomicBool::new(false),
            alive: AtomicBool::new(true),
            taken: tokio::sync::Notify::new(),
            taken_at_ns: std::sync::atomic::AtomicU64::new(0),
            created: Instant::now(),
        });
        let thread_shared = Arc::clone(&shared);
        let thread_path = shown.clone();
        let writer = std::thread::Builder::new()
            .name("mcap-writer".into())
            .spawn(move || {
                // Cleared however the thread ends, a panic included.
                let _alive = Alive(Arc::clone(&thread_shared));
                write_loop(writer, track, &thread_shared, &thread_path)
            })
            .map_err(|error| RecordingError::Io { path: shown, error })?;
        Ok(Self {
            shared,
            writer: Some(writer),
        })
    }

    /// Buffers one frame, or says why it cannot.
    fn push(
        &self,
        kind: u8,
        time_s: f64,
        message: &impl prost::Message,
    ) -> Result<(), RecordingError> {
        if !self.shared.alive.load(Ordering::Acquire) {
            return Err(RecordingError::WriterStopped);
        }
        let len = message.encoded_len();
        let budget = self.shared.budget;
        let mut pending = self
            .shared
            .pending
            .lock()
            .map_err(|_| RecordingError::WriterStopped)?;
        let before = pending.len();
        if before + FRAME_HEADER + len > budget {
            return Err(RecordingError::QueueFull { bytes: budget });
        }
        pending.push(kind);
        pending.extend_from_slice(&now_ns().to_le_bytes());
        pending.extend_from_slice(&time_s.to_le_bytes());
        pending.extend_from_slice(&u32::try_from(len).unwrap_or(u32::MAX).to_le_bytes());
        // Within the reserved capacity (checked above): no allocation.
        message
            .encode(&mut *pending)
            .map_err(|_| RecordingError::QueueFull { bytes: budget })?;
        let crossed = before <= budget / 2 && pending.len() > budget / 2;
        drop(pending);
        if crossed {
            self.wake();
        }
        Ok(())
    }

    /// Whether the session outruns the writer: more than half the buffer waits for it although
    /// the writer took the rest less than [`WRITER_STALL`] ago, so states come at twice real
    /// time or more. Such a session waits for [`Recorder::caught_up`] before it reads its next
    /// state. One that keeps real time never gets here; if the disk stalls under it, it goes on
    /// in real time until the buffer is full, then parks.
    pub fn behind(&self) -> bool {
        self.shared.behind()
    }

    /// Waits, without blocking the thread, until the writer has taken what is buffered, or has
    /// stalled ([`WRITER_STALL`]) or stopped: then [`Recorder::state`] and
    /// [`Recorder::command`] say so once the buffer is full.
    pub async fn caught_up(&self) {
        self.shared.caught_up(self.writer_thread()).await;
    }

    /// [`Recorder::behind`] and [`Recorder::caught_up`] for whoever reads the session's states
    /// while the session (and its recorder) is held elsewhere: a gRPC stream stepping its
    /// session inline.
    pub fn backlog(&self) -> Backlog {
        Backlog {
            shared: Arc::clone(&self.shared),
            writer: self.writer_thread().cloned(),
        }
    }

    fn writer_thread(&self) -> Option<&std::thread::Thread> {
        self.writer.as_ref().map(JoinHandle::thread)
    }

    /// Wakes the writer thread.
    fn wake(&self) {
        if let Some(writer) = self.writer_thread() {
            writer.unpark();
        }
    }

    /// Pushes, waiting for room while the writer is behind.
    fn push_waiting(
        &self,
        kind: u8,
        time_s: f64,
        message: &impl prost::Message,
    ) -> Result<(), RecordingError> {
        loop {
            match self.push(kind, time_s, message) {
                Err(RecordingError::QueueFull { .. }) => {
                    self.wake();
                    std::thread::sleep(Duration::from_millis(1));
                }
                other => return other,
            }
        }
    }

    /// Buffers a state, waiting for room when the writer is behind: for replays, which may
    /// produce faster than any disk (never on a live session's path).
    pub fn state_waiting(&self, state: &pb::VehicleState) -> Result<(), RecordingError> {
        self.push_waiting(STATE, state.time_s, state)
    }

    /// Buffers a command, waiting for room when the writer is behind (see
    /// [`Recorder::state_waiting`]).
    pub fn command_waiting(&self, command: &pb::PlatformCommand) -> Result<(), RecordingError> {
        self.push_waiting(COMMAND, command.time_s, command)
    }

    /// Buffers a received state.
    pub fn state(&self, state: &pb::VehicleState) -> Result<(), RecordingError> {
        self.push(STATE, state.time_s, state)
    }

    /// Buffers a sent command.
    pub fn command(&self, command: &pb::PlatformCommand) -> Result<(), RecordingError> {
        self.push(COMMAND, command.time_s, command)
    }

    /// Writes the `summary` metadata record and closes the file; returns the messages written.
    /// Blocks until the writer is done: call it off the hot path.
    pub fn finish(mut self, summary: BTreeMap<String, String>) -> Result<u64, RecordingError> {
        if let Ok(mut slot) = self.shared.summary.lock() {
            *slot = Some(summary);
        }
        self.shared.done.store(true, Ordering::Release);
        let writer = self.writer.take().ok_or(RecordingError::WriterStopped)?;
        writer.thread().unpark();
        let written = writer.join().map_err(|_| RecordingError::WriterStopped)?;
        // The writer thread's arena and the buffers are free now: hand them back.
        crate::memory::give_back();
        written
    }
}

/// Writes the frames of `frames` (see [`FRAME_HEADER`]), and the scene of their commands on
/// `track`; the session's messages written.
fn write_frames(
    writer: &mut RecordingWriter<BufWriter<File>>,
    track: &mut Option<Track>,
    frames: &[u8],
) -> Result<u64, mcap::McapError> {
    let mut written = 0;
    let mut at = 0;
    while at + FRAME_HEADER <= frames.len() {
        let kind = frames[at];
        let u64_at = |i: usize| {
            let mut b = [0; 8];
            b.copy_from_slice(&frames[i..i + 8]);
            u64::from_le_bytes(b)
        };
        let log_time = u64_at(at + 1);
        let time_s = f64::from_bits(u64_at(at + 9));
        let mut len = [0; 4];
        len.copy_from_slice(&frames[at + 17..at + 21]);
        let len = u32::from_le_bytes(len) as usize;
        let start = at + FRAME_HEADER;
        let Some(encoded) = frames.get(start..start + len) else {
            break;
        };
        match kind {
            STATE => writer.encoded_state(log_time, time_s, encoded)?,
            _ => {
                writer.encoded_command(log_time, time_s, encoded)?;
                if let Some(track) = track {
                    track.command(writer, log_time, time_s, encoded)?;
                }
            }
        }
        written += 1;
        at = start + len;
    }
    Ok(written)
}

fn write_loop(
    mut writer: RecordingWriter<BufWriter<File>>,
    mut track: Option<Track>,
    shared: &Shared,
    path: &str,
) -> Result<u64, RecordingError> {
    let mcap_err = |error| RecordingError::Mcap {
        path: path.to_owned(),
        error,
    };
    let mut written = 0u64;
    let mut last_flush = Instant::now();
    // The writer's half: swapped with the session's under the lock, written outside it.
    let mut taken = Vec::with_capacity(shared.budget);
    loop {
        let done = shared.done.load(Ordering::Acquire);
        if let Ok(mut pending) = shared.pending.lock() {
            std::mem::swap(&mut *pending, &mut taken);
        }
        let taken_ns = u64::try_from(shared.created.elapsed().as_nanos()).unwrap_or(u64::MAX);
        shared.taken_at_ns.store(taken_ns, Ordering::Release);
        shared.taken.notify_waiters();
        written += write_frames(&mut writer, &mut track, &taken).map_err(mcap_err)?;
        taken.clear();
        if done {
            break;
        }
        if last_flush.elapsed() >= FLUSH_INTERVAL {
            writer.flush().map_err(mcap_err)?;
            last_flush = Instant::now();
        }
        std::thread::park_timeout(POLL_INTERVAL);
    }
    if let Some(track) = &mut track {
        track.finish(&mut writer).map_err(mcap_err)?;
    }
    let summary = shared.summary.lock().ok().and_then(|mut s| s.take());
    if let Some(summary) = summary {
        writer.metadata("summary", summary).map_err(mcap_err)?;
    }
    writer.finish().map_err(mcap_err)?;
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        let dir =
            std::env::temp_dir().join(format!("motion-recording-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir.join("s.mcap")
    }

    #[test]
    fn a_recorder_dropped_unfinished_still_writes_what_it_had_and_its_thread_ends() {
        let path = temp("dropped");
        let recorder = Recorder::create(&path, BTreeMap::new(), 1000.0, None).expect("created");
        for seq in 0..50u64 {
            recorder
                .state(&pb::VehicleState {
                    seq,
                    ..Default::default()
                })
                .expect("buffered");
        }
        let shared = Arc::clone(&recorder.shared);
        drop(recorder);
        let deadline = Instant::now() + Duration::from_secs(5);
        while shared.alive.load(Ordering::Acquire) {
            assert!(Instant::now() < deadline, "the writer thread ends");
            std::thread::sleep(Duration::from_millis(5));
        }
        let r = read(&path).expect("reads");
        assert!(r.complete, "finished");
        assert_eq!(r.states.len(), 50);
        std::fs::remove_dir_all(path.parent().expect("dir")).expect("cleanup");
    }

    /// A producer far faster than the disk (10,000 pairs, about 40 buffers' worth, pushed in a
    /// loop that does nothing else) loses nothing and is never refused, as long as it waits
    /// whenever the writer is behind: what a session fed faster than real time does.
    #[tokio::test(flavor = "current_thread")]
    async fn a_producer_faster_than_the_disk_is_slowed_never_refused() {
        let path = temp("faster-than-disk");
        let recorder = Recorder::create(&path, BTreeMap::new(), 100.0, None).expect("created");
        let mut waits = 0;
        for seq in 0..10_000u64 {
            if recorder.behind() {
                recorder.caught_up().await;
                waits += 1;
            }
            let state = pb::VehicleState {
                seq,
                time_s: seq as f64 * 0.001,
                ..Default::default()
            };
            let command = pb::PlatformCommand {
                seq,
                actuator_lengths_m: vec![1.0; 6],
                ..Default::default()
            };
            recorder.state(&state).expect("room");
            recorder.command(&command).expect("room");
        }
        assert!(waits > 0, "the producer outran the writer and waited");
        assert_eq!(recorder.finish(BTreeMap::new()).expect("finished"), 20_000);
        let r = read(&path).expect("reads");
        assert_eq!(r.states.len(), 10_000);
        assert!(r.states.iter().enumerate().all(|(i, s)| s.seq == i as u64));
        std::fs::remove_dir_all(path.parent().expect("dir")).expect("cleanup");
    }

    #[test]
    fn states_commands_and_metadata_round_trip() {
        let path = temp("round-trip");
        let session = BTreeMap::from([("session_id".to_owned(), "abc".to_owned())]);
        let recorder = Recorder::create(&path, session.clone(), 200.0, None).expect("created");
        for seq in 0..500u64 {
            let t = seq as f64 * 0.005;
            recorder
                .state(&pb::VehicleState {
                    seq,
                    time_s: t,
                    ..Default::default()
                })
                .expect("queued");
            recorder
                .command(&pb::PlatformCommand {
                    seq,
                    time_s: t,
                    actuator_lengths_m: vec![1.0; 6],
                    ..Default::default()
                })
                .expect("queued");
        }
        let summary = BTreeMap::from([("end_reason".to_owned(), "closed".to_owned())]);
        assert_eq!(recorder.finish(summary.clone()).expect("finished"), 1000);
        let r = read(&path).expect("reads");
        assert!(r.complete);
        assert_eq!(r.states.len(), 500);
        assert_eq!(r.commands.len(), 500);
        assert!(r.states.iter().enumerate().all(|(i, s)| s.seq == i as u64));
        assert_eq!(r.commands[499].actuator_lengths_m, vec![1.0; 6]);
        assert_eq!(r.metadata.get("session"), Some(&session));
        assert_eq!(r.metadata.get("summary"), Some(&summary));
        std::fs::remove_dir_all(path.parent().expect("dir")).expect("cleanup");
    }
}
