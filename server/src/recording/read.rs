//! Reading a recording back: states, commands and metadata, up to the last complete chunk of a
//! file whose writer was killed.

use std::collections::BTreeMap;
use std::path::Path;

use motion_proto::v1 as pb;
use prost::Message as _;

use super::{COMMAND_TOPIC, RecordingError, STATE_TOPIC};

/// What a recording holds.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Recording {
    /// The states, in order.
    pub states: Vec<pb::VehicleState>,
    /// The commands, in order.
    pub commands: Vec<pb::PlatformCommand>,
    /// Metadata records by name (`session`, `summary`).
    pub metadata: BTreeMap<String, BTreeMap<String, String>>,
    /// False when the file ends early (the writer did not finish): everything up to the last
    /// flushed chunk is still here.
    pub complete: bool,
}

/// Reads a recording, tolerating a truncated tail.
pub fn read(path: &Path) -> Result<Recording, RecordingError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|error| RecordingError::Io {
        path: shown.clone(),
        error,
    })?;
    let mut recording = Recording::default();
    let options = mcap::read::Options::IgnoreEndMagic.into();
    let mut records =
        mcap::read::LinearReader::new_with_options(&bytes, options).map_err(|error| {
            RecordingError::Mcap {
                path: shown.clone(),
                error,
            }
        })?;
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let decode_err = |e: prost::DecodeError| RecordingError::Mcap {
        path: shown.clone(),
        error: mcap::McapError::Io(std::io::Error::other(e)),
    };
    let mut pending: Vec<(u16, Vec<u8>)> = Vec::new();
    for record in records.by_ref() {
        let Ok(record) = record else {
            return finish(recording, pending, &topics, decode_err, false);
        };
        match record {
            mcap::records::Record::Channel(c) => {
                topics.insert(c.id, c.topic.clone());
            }
            mcap::records::Record::Metadata(m) => {
                recording
                    .metadata
                    .insert(m.name.clone(), m.metadata.clone());
            }
            mcap::records::Record::Chunk { header, data } => {
                let Ok(chunk) = mcap::read::ChunkReader::new(header, &data) else {
                    return finish(recording, pending, &topics, decode_err, false);
                };
                for inner in chunk {
                    match inner {
                        Ok(mcap::records::Record::Channel(c)) => {
                            topics.insert(c.id, c.topic.clone());
                        }
                        Ok(mcap::records::Record::Message { header, data }) => {
                            pending.push((header.channel_id, data.into_owned()))
                        }
                        Ok(_) => {}
                        Err(_) => return finish(recording, pending, &topics, decode_err, false),
                    }
                }
            }
            mcap::records::Record::Message { header, data } => {
                pending.push((header.channel_id, data.into_owned()))
            }
            mcap::records::Record::Footer(_) => {
                return finish(recording, pending, &topics, decode_err, true);
            }
            _ => {}
        }
    }
    finish(recording, pending, &topics, decode_err, false)
}

fn finish(
    mut recording: Recording,
    messages: Vec<(u16, Vec<u8>)>,
    topics: &BTreeMap<u16, String>,
    decode_err: impl Fn(prost::DecodeError) -> RecordingError,
    complete: bool,
) -> Result<Recording, RecordingError> {
    for (channel, data) in messages {
        match topics.get(&channel).map(String::as_str) {
            Some(STATE_TOPIC) => recording
                .states
                .push(pb::VehicleState::decode(data.as_slice()).map_err(&decode_err)?),
            Some(COMMAND_TOPIC) => {
                recording
                    .commands
                    .push(pb::PlatformCommand::decode(data.as_slice()).map_err(&decode_err)?);
            }
            _ => {}
        }
    }
    recording.complete = complete;
    Ok(recording)
}

#[cfg(test)]
mod tests {
    use super::super::Recorder;
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        let dir =
            std::env::temp_dir().join(format!("motion-recording-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        dir.join("s.mcap")
    }

    #[test]
    fn states_commands_and_metadata_round_trip() {
        let path = temp("round-trip");
        let session = BTreeMap::from([("session_id".to_owned(), "abc".to_owned())]);
        let recorder = Recorder::create(&path, session.clone()).expect("created");
        for seq in 0..500u64 {
            let t = seq as f64 * 0.005;
            recorder
                .state(pb::VehicleState {
                    seq,
                    time_s: t,
                    ..Default::default()
                })
                .expect("queued");
            recorder
                .command(pb::PlatformCommand {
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
