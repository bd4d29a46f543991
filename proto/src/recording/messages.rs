//! A recording's states and commands read one at a time, in the order they were written, with
//! memory bounded by a chunk whatever the recording's length: what `GET /sessions/{id}/samples`
//! streams from. A truncated tail (a writer that was killed) ends the messages at the last
//! complete chunk, as [`read`](super::read) does; a message before its channel record (which
//! MCAP forbids, and this project's writer never writes) is refused here rather than held.

use std::collections::{BTreeMap, VecDeque};
use std::io::Read;
use std::path::Path;

use mcap::records::Record;
use prost::Message as _;

use super::read::{Ended, Flow, Records, Topic};
use super::{COMMAND_TOPIC, ReadError, STATE_TOPIC};
use crate::v1 as pb;

/// Messages decoded ahead of the caller at most (one chunk's worth at most is read at a time).
const AHEAD: usize = 256;

/// One session message.
#[derive(Debug, Clone, PartialEq)]
pub enum SessionMessage {
    /// A vehicle state received.
    State(pb::VehicleState),
    /// A platform command sent (boxed: it is twice a state's size).
    Command(Box<pb::PlatformCommand>),
}

/// A recording's messages, one at a time.
pub struct MessageReader<R> {
    records: Records<R>,
    shown: String,
    topics: BTreeMap<u16, Topic>,
    ahead: VecDeque<SessionMessage>,
    /// Messages read so far per topic, for errors.
    states: usize,
    commands: usize,
    ended: bool,
}

impl MessageReader<std::fs::File> {
    /// Opens a recording.
    pub fn open(path: &Path) -> Result<Self, ReadError> {
        let (file, len, shown) = super::read::open_file(path)?;
        Ok(MessageReader::new(file, len, &shown))
    }
}

impl<R: Read> MessageReader<R> {
    /// The messages of `input`, `len` bytes long; `shown` names it in errors.
    pub fn new(input: R, len: u64, shown: &str) -> Self {
        Self {
            records: Records::new(input, len, shown),
            shown: shown.to_owned(),
            topics: BTreeMap::new(),
            ahead: VecDeque::with_capacity(AHEAD),
            states: 0,
            commands: 0,
            ended: false,
        }
    }

    /// The next message, `None` after the last.
    pub fn next_message(&mut self) -> Result<Option<SessionMessage>, ReadError> {
        if self.ahead.is_empty() && !self.ended {
            self.fill()?;
        }
        Ok(self.ahead.pop_front())
    }

    fn fill(&mut self) -> Result<(), ReadError> {
        let (mut failure, mut unchannelled) = (None, None);
        let Self {
            records,
            topics,
            ahead,
            states,
            commands,
            ..
        } = self;
        let ended = records.run(|record| {
            match record {
                Record::Channel(c) => {
                    topics.insert(c.id, Topic::of(&c.topic));
                }
                Record::Message { header, data } => {
                    let decoded = match topics.get(&header.channel_id) {
                        Some(Topic::State) => {
                            *states += 1;
                            pb::VehicleState::decode(data.as_ref())
                                .map(SessionMessage::State)
                                .map_err(|e| (STATE_TOPIC, *states - 1, e))
                        }
                        Some(Topic::Command) => {
                            *commands += 1;
                            pb::PlatformCommand::decode(data.as_ref())
                                .map(|c| SessionMessage::Command(Box::new(c)))
                                .map_err(|e| (COMMAND_TOPIC, *commands - 1, e))
                        }
                        Some(Topic::Other) => return Flow::Continue,
                        None => {
                            unchannelled = Some(*states + *commands);
                            return Flow::Pause;
                        }
                    };
                    match decoded {
                        Ok(message) => ahead.push_back(message),
                        Err(e) => {
                            failure = Some(e);
                            return Flow::Pause;
                        }
                    }
                    if ahead.len() >= AHEAD {
                        return Flow::Pause;
                    }
                }
                _ => {}
            }
            Flow::Continue
        })?;
        if let Some(index) = unchannelled {
            return Err(ReadError::Unchannelled {
                path: self.shown.clone(),
                index,
            });
        }
        if let Some((topic, index, error)) = failure {
            return Err(ReadError::Decode {
                path: self.shown.clone(),
                topic,
                index,
                error,
            });
        }
        self.ended = ended != Ended::Paused;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::recording::{RecordingWriter, read_bytes};

    #[test]
    fn messages_come_back_as_the_whole_read_gives_them_in_write_order() {
        let mut bytes = Vec::new();
        {
            let mut writer =
                RecordingWriter::new(std::io::Cursor::new(&mut bytes), BTreeMap::new())
                    .expect("writer");
            for seq in 0..2000u64 {
                let state = pb::VehicleState {
                    seq,
                    time_s: seq as f64 * 0.005,
                    ..Default::default()
                };
                writer.state(seq, &state).expect("state");
                let command = pb::PlatformCommand {
                    seq,
                    time_s: seq as f64 * 0.005,
                    ..Default::default()
                };
                writer.command(seq, &command).expect("command");
            }
            writer.finish().expect("finishes");
        }
        let whole = read_bytes(&bytes, "test").expect("reads");
        let mut reader = MessageReader::new(std::io::Cursor::new(&bytes), bytes.len() as u64, "t");
        let (mut states, mut commands, mut order) = (Vec::new(), Vec::new(), Vec::new());
        while let Some(m) = reader.next_message().expect("reads") {
            match m {
                SessionMessage::State(s) => {
                    order.push(('s', s.seq));
                    states.push(s);
                }
                SessionMessage::Command(c) => {
                    order.push(('c', c.seq));
                    commands.push(*c);
                }
            }
        }
        assert_eq!(states, whole.states);
        assert_eq!(commands, whole.commands);
        let written: Vec<(char, u64)> = (0..2000).flat_map(|s| [('s', s), ('c', s)]).collect();
        assert_eq!(
            order, written,
            "each state before the command that answers it"
        );
    }
}
