//! A recording's vehicle states read as a stream, in batches, for a replay that steps and writes
//! while it reads (`motion-server replay --input x.mcap --out y.mcap`): memory stays bounded by
//! a few batches whatever the recording's length, and the reading overlaps the rest.
//!
//! The states are decoded in full and kept as recorded too ([`StateBatch::encoded`]), so a
//! replay writes them back byte for byte without encoding them again; the commands are decoded
//! only as far as their `phase`, which is all a replay needs of them: how many answered a state
//! (see [`Tail::answers`]). A command damaged beyond its phase is therefore not noticed here,
//! where [`read`](super::read) refuses it. The `session` metadata, written before any message, is
//! known once the reader is open; the `summary`, written last, once it is finished. A truncated
//! tail (a writer that was killed) ends the stream at the last complete chunk, as
//! [`read`](super::read) does.

use std::collections::BTreeMap;
use std::io::{Cursor, Read};
use std::path::Path;

use mcap::records::Record;
use prost::Message as _;

use super::read::{Ended, Flow, Records, Topic};
use super::{COMMAND_TOPIC, ReadError, STATE_TOPIC};
use crate::v1 as pb;

/// The one field of a command a replay reads back.
#[derive(Clone, PartialEq, prost::Message)]
struct CommandPhase {
    /// `PlatformCommand.phase`.
    #[prost(enumeration = "pb::Phase", tag = "10")]
    phase: i32,
}

/// What a recording held besides its states, known once they are all read.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Tail {
    /// Metadata records by name (`session`, `summary`).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// False when the file ends early (its writer did not finish).
    pub complete: bool,
    /// States read.
    pub states: usize,
    /// Commands read.
    pub commands: usize,
    /// Commands that answered a message: every command but the parking ones.
    pub answers: usize,
}

/// Recorded states, decoded and as recorded.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct StateBatch {
    /// The states, in order.
    pub states: Vec<pb::VehicleState>,
    /// Their encodings back to back.
    bytes: Vec<u8>,
    /// Where each encoding ends in `bytes`.
    ends: Vec<usize>,
}

impl StateBatch {
    /// An empty batch with room for `states` states (of about 200 bytes each).
    pub fn with_capacity(states: usize) -> Self {
        Self {
            states: Vec::with_capacity(states),
            bytes: Vec::with_capacity(states * 200),
            ends: Vec::with_capacity(states),
        }
    }

    /// States in the batch.
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether the batch holds no state.
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Empties the batch, keeping its room.
    pub fn clear(&mut self) {
        self.states.clear();
        self.bytes.clear();
        self.ends.clear();
    }

    /// The `i`th state's message as recorded.
    ///
    /// # Panics
    ///
    /// When `i` is not below [`StateBatch::len`].
    pub fn encoded(&self, i: usize) -> &[u8] {
        let start = if i == 0 { 0 } else { self.ends[i - 1] };
        &self.bytes[start..self.ends[i]]
    }

    fn push(&mut self, state: pb::VehicleState, encoded: &[u8]) {
        self.states.push(state);
        self.bytes.extend_from_slice(encoded);
        self.ends.push(self.bytes.len());
    }

    /// Moves up to `max` states from the front of this batch, from `*next` on, to `to`.
    fn drain_to(&mut self, next: &mut usize, to: &mut StateBatch, max: usize) {
        let end = self.len().min(next.saturating_add(max));
        for i in *next..end {
            let state = std::mem::take(&mut self.states[i]);
            let start = if i == 0 { 0 } else { self.ends[i - 1] };
            to.states.push(state);
            to.bytes.extend_from_slice(&self.bytes[start..self.ends[i]]);
            to.ends.push(to.bytes.len());
        }
        *next = end;
        if *next == self.len() {
            self.clear();
            *next = 0;
        }
    }
}

/// A recording's states, a batch at a time.
pub struct StateReader<R> {
    records: Records<R>,
    shown: String,
    topics: BTreeMap<u16, Topic>,
    tail: Tail,
    /// States decoded but not handed out yet (the first message, deferred messages), from
    /// `pending_next` on.
    pending: StateBatch,
    pending_next: usize,
    /// Messages met before their channel (which MCAP forbids) and every message after the first
    /// of them, resolved at the end, as [`read`](super::read) does.
    deferred: Vec<(u16, Vec<u8>)>,
    /// Where the records ended, once they have.
    ended: Option<Ended>,
}

impl StateReader<std::fs::File> {
    /// Opens a recording and reads it up to its first state.
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let (file, len, shown) = super::read::open_file(path)?;
        StateReader::new(file, len, &shown)
    }
}

impl<'a> StateReader<Cursor<&'a [u8]>> {
    /// A recording held in memory; `shown` names it in errors.
    pub fn from_bytes(bytes: &'a [u8], shown: &str) -> Result<Self, ReadError> {
        StateReader::new(Cursor::new(bytes), bytes.len() as u64, shown)
    }
}

impl<R: Read> StateReader<R> {
    /// A recording read from `input`, `len` bytes long, up to its first state (the `session`
    /// metadata comes before it); `shown` names it in errors.
    pub fn new(input: R, len: u64, shown: &str) -> Result<Self, ReadError> {
        let mut reader = Self {
            records: Records::new(input, len, shown),
            shown: shown.to_owned(),
            topics: BTreeMap::new(),
            tail: Tail::default(),
            pending: StateBatch::default(),
            pending_next: 0,
            deferred: Vec::new(),
            ended: None,
        };
        // Read up to the first state, then put it back in front of whatever else was decoded on
        // the way (all of the file, when its messages had to wait for a channel record).
        let mut first = StateBatch::default();
        reader.fill(&mut first, 1)?;
        let rest = reader.pending.len() - reader.pending_next;
        reader
            .pending
            .drain_to(&mut reader.pending_next, &mut first, rest);
        reader.pending = first;
        reader.pending_next = 0;
        Ok(reader)
    }

    /// The metadata records read so far: once open, those written before the first state (a
    /// recording's `session` record, which [`RecordingWriter`](super::RecordingWriter) writes
    /// first); all of them once the states are read.
    pub fn metadata(&self) -> &BTreeMap<String, BTreeMap<String, String>> {
        &self.tail.metadata
    }

    /// Appends up to `max` states to `batch`, in order; returns how many, 0 once there are no
    /// more.
    pub fn read_states(&mut self, batch: &mut StateBatch, max: usize) -> Result<usize, ReadError> {
        let start = batch.len();
        self.pending.drain_to(&mut self.pending_next, batch, max);
        let room = max - (batch.len() - start);
        if room > 0 {
            self.fill(batch, room)?;
        }
        Ok(batch.len() - start)
    }

    /// Reads the rest (states are dropped) and returns what the recording held besides.
    pub fn finish(mut self) -> Result<Tail, ReadError> {
        let mut rest = StateBatch::default();
        while self.read_states(&mut rest, 4096)? > 0 {
            rest.clear();
        }
        Ok(self.tail)
    }

    /// Reads records until `room` more states are in `batch` or the records end.
    fn fill(&mut self, batch: &mut StateBatch, room: usize) -> Result<(), ReadError> {
        let wanted = batch.len().saturating_add(room);
        let mut failure = None;
        while batch.len() < wanted && self.ended.is_none() {
            let ended = self.records.run(|record| {
                match record {
                    Record::Channel(c) => {
                        self.topics.insert(c.id, Topic::of(&c.topic));
                    }
                    Record::Metadata(m) => {
                        self.tail.metadata.insert(m.name, m.metadata);
                    }
                    Record::Message { header, data } => {
                        let topic = match self.topics.get(&header.channel_id) {
                            Some(topic) if self.deferred.is_empty() => *topic,
                            _ => {
                                self.deferred.push((header.channel_id, data.into_owned()));
                                return Flow::Continue;
                            }
                        };
                        match message(topic, &data, &mut self.tail, batch) {
                            Ok(()) if batch.len() < wanted => {}
                            Ok(()) => return Flow::Pause,
                            Err(e) => {
                                failure = Some(e);
                                return Flow::Pause;
                            }
                        }
                    }
                    _ => {}
                }
                Flow::Continue
            })?;
            if let Some((topic, index, error)) = failure {
                return Err(ReadError::Decode {
                    path: self.shown.clone(),
                    topic,
                    index,
                    error,
                });
            }
            if ended != Ended::Paused {
                self.tail.complete = ended == Ended::Footer;
                self.ended = Some(ended);
                self.resolve_deferred()?;
            }
        }
        let room = wanted - batch.len();
        self.pending.drain_to(&mut self.pending_next, batch, room);
        Ok(())
    }

    /// Decodes the deferred messages by the channels known at the end, into `pending`.
    fn resolve_deferred(&mut self) -> Result<(), ReadError> {
        let mut states = StateBatch::default();
        for (channel, data) in std::mem::take(&mut self.deferred) {
            let Some(topic) = self.topics.get(&channel) else {
                continue;
            };
            message(*topic, &data, &mut self.tail, &mut states).map_err(
                |(topic, index, error)| ReadError::Decode {
                    path: self.shown.clone(),
                    topic,
                    index,
                    error,
                },
            )?;
        }
        // Nothing is pending once the records have ended: the first state was handed out.
        self.pending = states;
        self.pending_next = 0;
        Ok(())
    }
}

/// Takes one message of `topic`: a state decoded onto `states`, a command counted.
fn message(
    topic: Topic,
    data: &[u8],
    tail: &mut Tail,
    states: &mut StateBatch,
) -> Result<(), (&'static str, usize, prost::DecodeError)> {
    match topic {
        Topic::State => {
            let state =
                pb::VehicleState::decode(data).map_err(|e| (STATE_TOPIC, tail.states, e))?;
            states.push(state, data);
            tail.states += 1;
        }
        Topic::Command => {
            let command =
                CommandPhase::decode(data).map_err(|e| (COMMAND_TOPIC, tail.commands, e))?;
            let parking = [pb::Phase::Parking as i32, pb::Phase::Parked as i32];
            if !parking.contains(&command.phase) {
                tail.answers += 1;
            }
            tail.commands += 1;
        }
        Topic::Other => {}
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::{RecordingWriter, read_bytes};

    fn state(seq: u64) -> pb::VehicleState {
        pb::VehicleState {
            seq,
            time_s: seq as f64 * 0.005,
            specific_force: Some(pb::Vector3 {
                x: seq as f64,
                y: -1.0,
                z: -9.81,
            }),
            ..Default::default()
        }
    }

    fn command(seq: u64, phase: pb::Phase) -> pb::PlatformCommand {
        pb::PlatformCommand {
            seq,
            time_s: seq as f64 * 0.005,
            actuator_lengths_m: vec![1.0 + seq as f64; 6],
            phase: phase as i32,
            ..Default::default()
        }
    }

    /// `n` states each answered, then `parking` parking commands (the last one parked), a
    /// `summary`.
    fn recording(n: u64, parking: u64) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        let session = BTreeMap::from([("session_id".to_owned(), "s".to_owned())]);
        let mut writer = RecordingWriter::new(&mut out, session).expect("writer");
        for seq in 0..n {
            writer.state(seq, &state(seq)).expect("state");
            writer
                .command(seq, &command(seq, pb::Phase::Active))
                .expect("command");
        }
        for i in 0..parking {
            let phase = if i + 1 == parking {
                pb::Phase::Parked
            } else {
                pb::Phase::Parking
            };
            writer.command(n + i, &command(n, phase)).expect("command");
        }
        let summary = BTreeMap::from([("end_reason".to_owned(), "closed".to_owned())]);
        writer.metadata("summary", summary).expect("summary");
        writer.finish().expect("finished");
        out.into_inner()
    }

    /// Every state left, in batches of at most `max`; checks each one's recorded bytes.
    fn all_states(reader: &mut StateReader<Cursor<&[u8]>>, max: usize) -> Vec<pb::VehicleState> {
        let mut states = Vec::new();
        let mut batch = StateBatch::default();
        loop {
            batch.clear();
            let n = reader.read_states(&mut batch, max).expect("reads");
            assert_eq!(batch.len(), n);
            assert!(n <= max, "{n} states in a batch of {max}");
            for (i, state) in batch.states.iter().enumerate() {
                assert_eq!(
                    batch.encoded(i),
                    state.encode_to_vec(),
                    "state {i} as recorded"
                );
            }
            if n == 0 {
                return states;
            }
            states.append(&mut batch.states);
        }
    }

    #[test]
    fn the_states_come_in_batches_in_order_with_the_session_first_and_the_counts_last() {
        let bytes = recording(5000, 40);
        let whole = read_bytes(&bytes, "mem").expect("reads");
        for max in [1, 7, 1024, 100_000] {
            let mut reader = StateReader::from_bytes(&bytes, "mem").expect("opens");
            assert_eq!(reader.metadata()["session"]["session_id"], "s");
            assert!(!reader.metadata().contains_key("summary"));
            assert_eq!(
                all_states(&mut reader, max),
                whole.states,
                "batches of {max}"
            );
            let tail = reader.finish().expect("finishes");
            assert!(tail.complete);
            assert_eq!(tail.metadata, whole.metadata);
            assert_eq!((tail.states, tail.commands), (5000, 5040));
            assert_eq!(tail.answers, 5000, "parking commands answer nothing");
        }
        // Finished before the states are all read: the rest is counted all the same.
        let mut reader = StateReader::from_bytes(&bytes, "mem").expect("opens");
        let mut some = StateBatch::default();
        reader.read_states(&mut some, 10).expect("reads");
        let tail = reader.finish().expect("finishes");
        assert_eq!((tail.states, tail.answers), (5000, 5000));
    }

    #[test]
    fn a_truncated_recording_streams_up_to_its_last_whole_chunk() {
        let bytes = recording(20_000, 10);
        let cut = &bytes[..bytes.len() * 2 / 3];
        let expected = read_bytes(cut, "cut").expect("reads");
        assert!(!expected.complete && expected.states.len() > 1000);
        let mut reader = StateReader::from_bytes(cut, "cut").expect("opens");
        assert_eq!(all_states(&mut reader, 1024), expected.states);
        let tail = reader.finish().expect("finishes");
        assert!(!tail.complete);
        assert_eq!(tail.states, expected.states.len());
        assert_eq!(tail.commands, expected.commands.len());
    }

    /// A file of hand-made records: the magic, a header, then `records` (opcode, body), a footer.
    fn hand_made(records: &[(u8, Vec<u8>)]) -> Vec<u8> {
        const MAGIC: &[u8] = b"\x89MCAP0\r\n";
        let string = |s: &str| [(s.len() as u32).to_le_bytes().to_vec(), s.into()].concat();
        let mut out = MAGIC.to_vec();
        let header = [string(""), string("test")].concat();
        let footer = vec![0; 8 + 8 + 4];
        for (op, body) in [(0x01, header)]
            .into_iter()
            .chain(records.iter().cloned())
            .chain([(0x02, footer)])
        {
            out.push(op);
            out.extend_from_slice(&(body.len() as u64).to_le_bytes());
            out.extend_from_slice(&body);
        }
        out.extend_from_slice(MAGIC);
        out
    }

    fn channel(id: u16, topic: &str) -> (u8, Vec<u8>) {
        let string = |s: &str| [(s.len() as u32).to_le_bytes().to_vec(), s.into()].concat();
        let body = [
            id.to_le_bytes().to_vec(),
            0u16.to_le_bytes().to_vec(),
            string(topic),
            string("protobuf"),
            0u32.to_le_bytes().to_vec(),
        ]
        .concat();
        (0x04, body)
    }

    fn message(channel: u16, data: Vec<u8>) -> (u8, Vec<u8>) {
        let header = [
            channel.to_le_bytes().to_vec(),
            0u32.to_le_bytes().to_vec(),
            0u64.to_le_bytes().to_vec(),
            0u64.to_le_bytes().to_vec(),
        ]
        .concat();
        (0x05, [header, data].concat())
    }

    #[test]
    fn messages_before_their_channel_are_read_at_the_end_in_order() {
        // MCAP forbids it, yet a writer did: state 0, then the channels, then state 1 and a
        // command. Everything from the first such message on is resolved at the end.
        let bytes = hand_made(&[
            channel(1, STATE_TOPIC),
            message(1, state(0).encode_to_vec()),
            message(2, command(0, pb::Phase::Active).encode_to_vec()),
            message(1, state(1).encode_to_vec()),
            channel(2, COMMAND_TOPIC),
            message(1, state(2).encode_to_vec()),
        ]);
        let whole = read_bytes(&bytes, "odd").expect("reads");
        assert_eq!(whole.states, vec![state(0), state(1), state(2)]);
        let mut reader = StateReader::from_bytes(&bytes, "odd").expect("opens");
        assert_eq!(all_states(&mut reader, 1), whole.states);
        let tail = reader.finish().expect("finishes");
        assert!(tail.complete);
        assert_eq!((tail.states, tail.commands, tail.answers), (3, 1, 1));
    }

    #[test]
    fn states_that_all_wait_for_a_channel_record_are_all_read() {
        // A command before any channel: every message after it waits for the end of the file,
        // the first state among them; and a message on a channel never declared.
        let bytes = hand_made(&[
            message(2, command(0, pb::Phase::Active).encode_to_vec()),
            message(3, b"never declared".to_vec()),
            channel(1, STATE_TOPIC),
            channel(2, COMMAND_TOPIC),
            message(1, state(0).encode_to_vec()),
            message(1, state(1).encode_to_vec()),
            message(1, state(2).encode_to_vec()),
        ]);
        let whole = read_bytes(&bytes, "odd").expect("reads");
        assert_eq!(whole.states, vec![state(0), state(1), state(2)]);
        for max in [1, 2, 10] {
            let mut reader = StateReader::from_bytes(&bytes, "odd").expect("opens");
            assert_eq!(
                all_states(&mut reader, max),
                whole.states,
                "batches of {max}"
            );
            let tail = reader.finish().expect("finishes");
            assert_eq!((tail.states, tail.commands, tail.answers), (3, 1, 1));
        }
    }

    #[test]
    fn the_first_message_that_does_not_decode_is_named() {
        let garbage = vec![0xff, 0xff, 0xff];
        let bytes = hand_made(&[
            channel(1, STATE_TOPIC),
            channel(2, COMMAND_TOPIC),
            message(1, state(0).encode_to_vec()),
            message(2, command(0, pb::Phase::Active).encode_to_vec()),
            message(2, garbage.clone()),
            message(1, garbage),
        ]);
        let mut reader = StateReader::from_bytes(&bytes, "bad.mcap").expect("opens");
        let mut states = StateBatch::default();
        let e = reader.read_states(&mut states, 10).expect_err("refused");
        assert!(
            e.to_string()
                .starts_with("bad.mcap: message 1 on /platform_command does not decode"),
            "{e}"
        );
        let not_mcap = StateReader::from_bytes(b"t,fx\n0,1\n", "x.csv").err();
        let e = not_mcap.expect("refused");
        assert!(
            e.to_string().starts_with("x.csv: not an MCAP recording"),
            "{e}"
        );
    }
}
