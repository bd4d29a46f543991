//! Telling a damaged recording from one whose writer did not finish, and where the damage is
//! (`motion-server replay` refuses a damaged recording, or with `--partial` replays what comes
//! before the damage).
//!
//! The readers ([`motion_proto::recording::read`], [`StateReader`]) stop at the first record that
//! does not read and hand out what came before it as a recording that "ends early", which is
//! right for a recording whose server was killed: it loses at most its last second or so. A file
//! damaged in the middle (bytes overwritten on disk, a chunk cut short, a message
//! that is no protobuf) would then replay "successfully" with whatever came before the damage,
//! and the readers even take the messages of a damaged chunk that come before its CRC is checked
//! (at the chunk's end). [`check_recording`] reads the file again, record by record:
//!
//! - a chunk is taken only once its CRC passes (before any of its messages is), and every state
//!   and command is decoded in full;
//! - a record that runs past the end of the file is what a writer that did not finish leaves (a
//!   killed writer's last chunk still has its placeholder length): [`Integrity::EndsEarly`] —
//!   unless the file ends with MCAP's closing magic, which only a finished writer writes: then
//!   the record's length is damaged;
//! - any other record that does not read, a chunk that fails its CRC or does not decompress, a
//!   state or command that does not decode, is [`Integrity::Damaged`], with the number of whole
//!   messages before it.
//!
//! Messages on a channel whose record has not come yet (which MCAP forbids; the readers decode
//! them at the end) are not counted, nor messages on other topics.
//!
//! [`StateReader`]: motion_proto::recording::StateReader

use std::collections::BTreeMap;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use mcap::records::{Record, op};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use motion_proto::recording::{COMMAND_TOPIC, ReadError, Recording, STATE_TOPIC};
use motion_proto::v1 as pb;
use prost::Message as _;

/// Opcode and length before every record's body.
const RECORD_HEADER: u64 = 1 + 8;

/// Largest decompressed chunk taken, bytes, for a file smaller than this (a larger file: its
/// length). A recording's chunks are about 1 MiB; a damaged length must not claim gigabytes.
const CHUNK_LIMIT: u64 = 256 << 20;

/// Where a damaged recording stops being whole.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "{path}: damaged at message {message} of the recording (states and commands counted together \
     from 0; {states} whole states come before it): {detail}"
)]
pub struct Damage {
    /// The recording, as errors name it.
    pub path: String,
    /// The first message that is not whole (it does not decode, or its chunk or a record before
    /// it does not read): its position among the recording's states and commands, from 0. As
    /// many whole messages come before it.
    pub message: usize,
    /// Whole states before it.
    pub states: usize,
    /// Whole commands before it.
    pub commands: usize,
    /// Of which answers to a state (all but the parking commands).
    pub answers: usize,
    /// Where in the file the record that does not read starts, bytes.
    pub offset: u64,
    /// What the MCAP reader or the protobuf decoder reported.
    pub detail: String,
}

impl Damage {
    /// What an output of a replay up to the damage says of itself (an MCAP output's `summary`
    /// record, key `partial`).
    pub fn partial_note(&self) -> String {
        format!(
            "partial: the input is damaged; this replays its {} states before message {} \
             (counted from 0): {}",
            self.states, self.message, self.detail
        )
    }
}

/// What a recording is, read to its end.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Integrity {
    /// Every message reads, up to the end of the data section.
    Whole,
    /// Every message reads up to where the file ends in the middle of a record, as a recording
    /// whose writer was killed does.
    EndsEarly,
    /// A message is not whole.
    Damaged(Damage),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Topic {
    State,
    Command,
    Other,
}

/// A pass over a recording's records.
struct Scan<'a> {
    topics: BTreeMap<u16, Topic>,
    /// Whole session messages so far.
    message: usize,
    states: usize,
    commands: usize,
    answers: usize,
    /// Where the whole messages go, when asked.
    prefix: Option<&'a mut Recording>,
}

impl Scan<'_> {
    /// Takes one record (of the file, or of a chunk); `Err` says why it is not whole.
    fn record(&mut self, opcode: u8, body: &[u8]) -> Result<(), String> {
        if !matches!(opcode, op::CHANNEL | op::MESSAGE | op::METADATA) {
            return Ok(());
        }
        let record = mcap::parse_record(opcode, body).map_err(|e| {
            format!(
                "does not parse as an MCAP record (opcode {opcode:#04x}): {}",
                mcap_detail(&e)
            )
        })?;
        match record {
            Record::Channel(channel) => {
                let topic = match channel.topic.as_str() {
                    STATE_TOPIC => Topic::State,
                    COMMAND_TOPIC => Topic::Command,
                    _ => Topic::Other,
                };
                self.topics.insert(channel.id, topic);
            }
            Record::Metadata(metadata) => {
                if let Some(prefix) = self.prefix.as_deref_mut() {
                    prefix.metadata.insert(metadata.name, metadata.metadata);
                }
            }
            Record::Message { header, data } => {
                match self.topics.get(&header.channel_id) {
                    Some(Topic::State) => {
                        let state = pb::VehicleState::decode(&*data).map_err(|e| {
                            format!(
                                "does not decode as a state (state {} on {STATE_TOPIC}): {e}",
                                self.states
                            )
                        })?;
                        if let Some(prefix) = self.prefix.as_deref_mut() {
                            prefix.states.push(state);
                        }
                        self.states += 1;
                    }
                    Some(Topic::Command) => {
                        let command = pb::PlatformCommand::decode(&*data).map_err(|e| {
                            format!(
                                "does not decode as a command (command {} on \
                                 {COMMAND_TOPIC}): {e}",
                                self.commands
                            )
                        })?;
                        let parking = [pb::Phase::Parking as i32, pb::Phase::Parked as i32];
                        if !parking.contains(&command.phase) {
                            self.answers += 1;
                        }
                        if let Some(prefix) = self.prefix.as_deref_mut() {
                            prefix.commands.push(command);
                        }
                        self.commands += 1;
                    }
                    Some(Topic::Other) | None => return Ok(()),
                }
                self.message += 1;
            }
            _ => {}
        }
        Ok(())
    }

    /// Takes the records of a chunk, `record` its whole record (opcode, length, body), once its
    /// CRC passes; `Err` says why the chunk or a record in it is not whole, to follow "the chunk
    /// at byte N".
    fn chunk(&mut self, record: &[u8], limit: usize) -> Result<(), String> {
        let mut reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_skip_start_magic(true)
                .with_skip_end_magic(true)
                .with_prevalidate_chunk_crcs(true)
                .with_record_length_limit(limit),
        );
        reader.insert(record.len()).copy_from_slice(record);
        reader.notify_read(record.len());
        let mut ended = false;
        while let Some(event) = reader.next_event() {
            match event {
                Ok(LinearReadEvent::ReadRequest(_)) if !ended => {
                    // The whole record is in: the end of the input.
                    ended = true;
                    reader.notify_read(0);
                }
                Ok(LinearReadEvent::ReadRequest(_)) => {
                    return Err(", which holds it, ends in the middle of a record".into());
                }
                Ok(LinearReadEvent::Record { opcode, data }) => {
                    self.record(opcode, data)
                        .map_err(|e| format!(" holds it, and it {e}"))?;
                }
                Err(e) => {
                    return Err(format!(
                        ", which holds it, does not read: {}",
                        mcap_detail(&e)
                    ));
                }
            }
        }
        Ok(())
    }

    fn damage(&self, path: &str, offset: u64, detail: String) -> Integrity {
        Integrity::Damaged(Damage {
            path: path.to_owned(),
            message: self.message,
            states: self.states,
            commands: self.commands,
            answers: self.answers,
            offset,
            detail,
        })
    }
}

/// An MCAP error with what it wraps (an I/O error's message says what went wrong).
fn mcap_detail(e: &mcap::McapError) -> String {
    match e {
        mcap::McapError::Io(io) => format!("{e}: {io}"),
        other => other.to_string(),
    }
}

/// Reads the recording at `path` to the end of its messages and says whether it is whole, ends
/// early (a writer that did not finish), or is damaged, and where (see the module's
/// documentation). With `prefix`, every whole message before the damage (or the end) is decoded
/// into it, with the metadata records: the recording a replay up to the damage replays.
pub fn check_recording(
    path: &Path,
    prefix: Option<&mut Recording>,
) -> Result<Integrity, ReadError> {
    let shown = path.display().to_string();
    let io = |error| ReadError::Io {
        path: shown.clone(),
        error,
    };
    let mut file = std::fs::File::open(path).map_err(io)?;
    let len = file.metadata().map_err(io)?.len();
    // Only a writer that finished writes the closing magic.
    let magic = mcap::MAGIC.len() as u64;
    let finished = len >= 2 * magic && {
        let mut end = [0; 8];
        file.seek(SeekFrom::End(-(magic as i64))).map_err(io)?;
        file.read_exact(&mut end).map_err(io)?;
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        end == mcap::MAGIC
    };
    let limit = usize::try_from(len.max(CHUNK_LIMIT)).unwrap_or(usize::MAX);
    let mut input = BufReader::with_capacity(1 << 20, file);
    let mut scan = Scan {
        topics: BTreeMap::new(),
        message: 0,
        states: 0,
        commands: 0,
        answers: 0,
        prefix,
    };
    let mut start = [0; 8];
    if len < magic || {
        input.read_exact(&mut start).map_err(io)?;
        start != mcap::MAGIC
    } {
        return Ok(scan.damage(&shown, 0, "it does not begin with MCAP's magic".into()));
    }
    let mut offset = magic;
    let mut record = Vec::new();
    loop {
        // A record that runs past the end of the file: a writer that did not finish, unless it
        // did (its length is then damaged).
        let truncated = |scan: &Scan, opcode: Option<u8>| {
            if !finished {
                return Integrity::EndsEarly;
            }
            let what = opcode.map_or("a record".to_owned(), |op| {
                format!("the record (opcode {op:#04x})")
            });
            scan.damage(
                &shown,
                offset,
                format!(
                    "{what} at byte {offset} runs past the end of the file ({len} bytes), which \
                     ends as a finished recording does"
                ),
            )
        };
        if len - offset < RECORD_HEADER {
            return Ok(truncated(&scan, None));
        }
        let mut header = [0; RECORD_HEADER as usize];
        input.read_exact(&mut header).map_err(io)?;
        let opcode = header[0];
        let mut body_len = [0; 8];
        body_len.copy_from_slice(&header[1..]);
        let body_len = u64::from_le_bytes(body_len);
        if body_len > len - offset - RECORD_HEADER {
            return Ok(truncated(&scan, Some(opcode)));
        }
        let at = offset;
        offset += RECORD_HEADER + body_len;
        match opcode {
            // The messages end here; the summary section after them only indexes them.
            op::FOOTER | op::DATA_END => return Ok(Integrity::Whole),
            op::CHUNK | op::CHANNEL | op::MESSAGE | op::METADATA => {
                // At most the file's length, checked above.
                let body_len = usize::try_from(body_len).unwrap_or(usize::MAX);
                record.clear();
                record.extend_from_slice(&header);
                record.resize(header.len() + body_len, 0);
                input.read_exact(&mut record[header.len()..]).map_err(io)?;
                let taken = if opcode == op::CHUNK {
                    scan.chunk(&record, limit)
                        .map_err(|e| format!("the chunk at byte {at}{e}"))
                } else {
                    scan.record(opcode, &record[header.len()..])
                        .map_err(|e| format!("the record at byte {at} {e}"))
                };
                if let Err(detail) = taken {
                    return Ok(scan.damage(&shown, at, detail));
                }
            }
            _ => {
                let skip = i64::try_from(body_len).unwrap_or(i64::MAX);
                input.seek_relative(skip).map_err(io)?;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use std::io::Cursor;

    use motion_proto::recording::RecordingWriter;

    use super::*;

    /// A recording of `n` states each answered, chunks closed every hundred states, compressed or
    /// not.
    fn recording(n: u64, compressed: bool) -> Vec<u8> {
        let mut out = Cursor::new(Vec::new());
        let session = BTreeMap::from([("session_id".to_owned(), "s".to_owned())]);
        let mut writer =
            RecordingWriter::with_compression(&mut out, session, compressed).expect("writer");
        for seq in 0..n {
            let time_s = seq as f64 * 0.005;
            let state = pb::VehicleState {
                seq,
                time_s,
                specific_force: Some(pb::Vector3 {
                    x: seq as f64,
                    y: -1.0,
                    z: -9.81,
                }),
                ..Default::default()
            };
            let command = pb::PlatformCommand {
                seq,
                time_s,
                actuator_lengths_m: vec![1.0 + seq as f64; 6],
                phase: pb::Phase::Active as i32,
                ..Default::default()
            };
            writer.state(seq, &state).expect("state");
            writer.command(seq, &command).expect("command");
            if seq % 100 == 99 {
                writer.flush().expect("flushed");
            }
        }
        writer.finish().expect("finished");
        out.into_inner()
    }

    /// `bytes` checked as a file, with the whole messages before the damage or the end.
    fn check(name: &str, bytes: &[u8]) -> (Integrity, Recording) {
        let dir = std::env::temp_dir().join(format!("motion-damage-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("r.mcap");
        std::fs::write(&path, bytes).expect("writes");
        let mut prefix = Recording::default();
        let integrity = check_recording(&path, Some(&mut prefix)).expect("reads");
        std::fs::remove_dir_all(&dir).expect("cleanup");
        (integrity, prefix)
    }

    /// The chunks of a finished recording: (start, length).
    fn chunks(bytes: &[u8]) -> Vec<(usize, usize)> {
        let summary = mcap::Summary::read(bytes)
            .expect("reads")
            .expect("a summary");
        summary
            .chunk_indexes
            .iter()
            .map(|c| (c.chunk_start_offset as usize, c.chunk_length as usize))
            .collect()
    }

    #[test]
    fn a_whole_recording_and_one_whose_writer_stopped_are_no_damage() {
        let bytes = recording(1000, true);
        let (integrity, prefix) = check("whole", &bytes);
        assert_eq!(integrity, Integrity::Whole);
        assert_eq!(prefix.states.len(), 1000);
        assert_eq!(prefix.commands.len(), 1000);
        assert_eq!(prefix.metadata["session"]["session_id"], "s");
        // Missing its closing magic only: every message is there.
        assert_eq!(
            check("magic", &bytes[..bytes.len() - 1]).0,
            Integrity::Whole
        );
        // Cut in its messages (a server killed while writing): ends early, never damaged.
        let last = chunks(&bytes).last().expect("chunks").0;
        for cut in [bytes.len() / 4, bytes.len() / 2, last, last + 10] {
            let (integrity, prefix) = check("cut", &bytes[..cut]);
            assert_eq!(integrity, Integrity::EndsEarly, "cut at {cut}");
            let held = motion_proto::recording::read_bytes(&bytes[..cut], "cut").expect("reads");
            assert!(prefix.states.len() <= held.states.len());
            assert!(prefix.states[..] == held.states[..prefix.states.len()]);
        }
        // A writer killed in the middle of a chunk: its header is still the placeholder.
        let mut out = Cursor::new(Vec::new());
        let mut writer = RecordingWriter::new(&mut out, BTreeMap::new()).expect("writer");
        for seq in 0..250 {
            writer
                .state(seq, &pb::VehicleState::default())
                .expect("state");
            if seq % 100 == 99 {
                writer.flush().expect("flushed");
            }
        }
        let _ = writer.abandon();
        let (integrity, prefix) = check("killed", out.get_ref());
        assert_eq!(integrity, Integrity::EndsEarly);
        assert_eq!(prefix.states.len(), 200);
    }

    #[test]
    fn nothing_of_a_chunk_that_fails_its_crc_is_taken() {
        // Uncompressed: the readers take the messages of the damaged chunk that come before its
        // CRC is checked, a changed byte and all.
        let bytes = recording(1000, false);
        let (start, len) = chunks(&bytes)[4];
        let mut damaged = bytes.clone();
        damaged[start + len / 2] ^= 0x01;
        let (integrity, prefix) = check("crc", &damaged);
        let Integrity::Damaged(damage) = integrity else {
            panic!("{integrity:?}");
        };
        assert_eq!(
            (
                damage.message,
                damage.states,
                damage.commands,
                damage.answers
            ),
            (600, 300, 300, 300),
            "chunk 0 holds the schemas and channels"
        );
        assert_eq!(damage.offset, start as u64);
        assert!(
            damage.detail.contains("Chunk CRC failed"),
            "{}",
            damage.detail
        );
        assert_eq!(prefix.states.len(), 300);
        assert_eq!(prefix.commands.len(), 300);
        let held = motion_proto::recording::read_bytes(&damaged, "damaged").expect("reads");
        assert!(!held.complete);
        assert!(held.states.len() > 300, "{}", held.states.len());
        assert!(
            damage.to_string().starts_with(&format!(
                "{}: damaged at message 600 of the recording",
                damage.path
            )),
            "{damage}"
        );
    }

    #[test]
    fn a_finished_recording_whose_record_runs_past_its_end_is_damaged() {
        // A record's length damaged: it runs past the end of a file that ends as a finished one.
        let bytes = recording(500, true);
        let (start, _) = chunks(&bytes)[2];
        let mut damaged = bytes.clone();
        damaged[start + 1..start + 9].copy_from_slice(&(u64::MAX / 2).to_le_bytes());
        let (integrity, _) = check("length", &damaged);
        let Integrity::Damaged(damage) = integrity else {
            panic!("{integrity:?}");
        };
        assert_eq!((damage.message, damage.states), (200, 100));
        assert!(
            damage.detail.contains("runs past the end of the file"),
            "{}",
            damage.detail
        );
    }
}
