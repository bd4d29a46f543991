//! A session's time series, decoded from its recording for plots and analysis (the REST
//! `samples` endpoint and `motion-cli plot`): one [`Sample`] per command sent, with the vehicle
//! cues of the state it answered (none for parking commands and for messages that were not
//! states).
//!
//! Frames and units are those of the wire messages (`proto/motion/v1/types.proto`): specific
//! force in m/s² and angular velocity in rad/s in the pilot's body frame (x forward, y right,
//! z down); the platform pose in metres and radians in the platform frame; leg lengths in metres.

use serde::{Deserialize, Serialize};

use std::collections::VecDeque;

use crate::recording::{MessageReader, ReadError, Recording, SessionMessage};
use crate::v1 as pb;

/// What the engine says of a message that was not a vehicle state (its `reject_reason` starts
/// with this): it answers no recorded state.
pub const UNREADABLE_PREFIX: &str = "the message is not a motion.v1.VehicleState";

/// Specific force and angular velocity, body frame, each `[x, y, z]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cues {
    /// Specific force, m/s².
    pub specific_force_mps2: [f64; 3],
    /// Angular velocity, rad/s.
    pub angular_velocity_radps: [f64; 3],
}

/// Platform pose: `[x, y, z]` in m, then `[roll, pitch, yaw]` in rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Surge, sway, heave, m.
    pub position_m: [f64; 3],
    /// Roll, pitch, yaw, rad.
    pub attitude_rad: [f64; 3],
}

impl Pose {
    /// The wire pose as position and attitude.
    fn of(pose: &pb::Dof6) -> Self {
        Self {
            position_m: [pose.x, pose.y, pose.z],
            attitude_rad: [pose.roll, pose.pitch, pose.yaw],
        }
    }
}

/// One command and the state it answered.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sample {
    /// The command's time, s (the state's time for an answer).
    pub time_s: f64,
    /// The `seq` of the state answered (the last one, for parking commands).
    pub seq: u64,
    /// The session phase: `ENGAGING`, `ACTIVE`, `PARKING`, `PARKED` or `FAULTED`.
    pub phase: String,
    /// True when the state was refused (the command holds the platform).
    pub rejected: bool,
    /// The vehicle's cues, when the command answers a recorded state.
    pub vehicle: Option<Cues>,
    /// The cues the platform's motion gives the pilot, at `simulated_time_s`.
    pub simulated: Cues,
    /// The instant of `simulated`: the previous command's time (the latest instant the commanded
    /// positions determine; the command's own for the first), s.
    #[serde(default)]
    pub simulated_time_s: f64,
    /// The platform pose commanded.
    pub pose: Pose,
    /// The pose sent to the servos with the platform's lead compensation, where it has one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub servo_pose: Option<Pose>,
    /// Actuator (leg) lengths sent, m (of the servo pose where there is one); empty for other
    /// kinematics.
    pub legs_m: Vec<f64>,
    /// Joint positions sent by other kinematics (a gimbal platform's drives, m, and gimbals,
    /// rad; a centrifuge's arm, drives and gimbals), in the platform's joint order; empty for a
    /// hexapod.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub joint_positions: Vec<f64>,
}

fn xyz(v: Option<&pb::Vector3>) -> [f64; 3] {
    v.map_or([0.0; 3], |v| [v.x, v.y, v.z])
}

fn answers_a_state(command: &pb::PlatformCommand) -> bool {
    let parking =
        command.phase == pb::Phase::Parking as i32 || command.phase == pb::Phase::Parked as i32;
    !parking && !command.reject_reason.starts_with(UNREADABLE_PREFIX)
}

/// Upper-case phase name of a wire phase.
pub fn phase_name(phase: i32) -> &'static str {
    match pb::Phase::try_from(phase) {
        Ok(pb::Phase::Engaging) => "ENGAGING",
        Ok(pb::Phase::Active) => "ACTIVE",
        Ok(pb::Phase::Parking) => "PARKING",
        Ok(pb::Phase::Parked) => "PARKED",
        Ok(pb::Phase::Faulted) => "FAULTED",
        Ok(pb::Phase::Unspecified) | Err(_) => "UNSPECIFIED",
    }
}

/// The sample of command `c`, which answered `state` (if any), the previous command sent at
/// `simulated_time_s`.
fn sample_of(
    c: &pb::PlatformCommand,
    state: Option<&pb::VehicleState>,
    simulated_time_s: f64,
) -> Sample {
    let pose = c.pose.unwrap_or_default();
    Sample {
        time_s: c.time_s,
        seq: c.seq,
        phase: phase_name(c.phase).to_owned(),
        rejected: c.rejected,
        vehicle: state.map(|s| Cues {
            specific_force_mps2: xyz(s.specific_force.as_ref()),
            angular_velocity_radps: xyz(s.angular_velocity.as_ref()),
        }),
        simulated: Cues {
            specific_force_mps2: xyz(c.simulated_specific_force.as_ref()),
            angular_velocity_radps: xyz(c.simulated_angular_velocity.as_ref()),
        },
        simulated_time_s,
        pose: Pose::of(&pose),
        servo_pose: c.servo_pose.as_ref().map(Pose::of),
        legs_m: c.actuator_lengths_m.clone(),
        joint_positions: c.joint_positions.clone(),
    }
}

/// The samples of a recording, in order.
pub fn samples(recording: &Recording) -> Vec<Sample> {
    let mut states = recording.states.iter();
    let mut previous_time_s = None;
    recording
        .commands
        .iter()
        .map(|c| {
            let simulated_time_s = previous_time_s.replace(c.time_s).unwrap_or(c.time_s);
            let state = if answers_a_state(c) {
                states.next()
            } else {
                None
            };
            sample_of(c, state, simulated_time_s)
        })
        .collect()
}

/// The samples of a recording read as a stream ([`MessageReader`]): the same samples as
/// [`samples`], in the same order, holding only the states and commands not yet paired (a state
/// is written just before the command that answers it), so memory stays small whatever the
/// recording's length.
pub struct SampleStream<R> {
    messages: MessageReader<R>,
    states: VecDeque<pb::VehicleState>,
    commands: VecDeque<pb::PlatformCommand>,
    previous_time_s: Option<f64>,
    ended: bool,
}

impl<R: std::io::Read> SampleStream<R> {
    /// The samples of the messages `messages` reads.
    pub fn new(messages: MessageReader<R>) -> Self {
        Self {
            messages,
            states: VecDeque::new(),
            commands: VecDeque::new(),
            previous_time_s: None,
            ended: false,
        }
    }

    /// The next sample, `None` after the last.
    pub fn next_sample(&mut self) -> Result<Option<Sample>, ReadError> {
        loop {
            if let Some(c) = self.commands.front() {
                let needs_state = answers_a_state(c);
                // Paired as `samples` pairs: the next state in order, none once there are none.
                if !needs_state || !self.states.is_empty() || self.ended {
                    let c = self.commands.pop_front().unwrap_or_default();
                    let state = if needs_state {
                        self.states.pop_front()
                    } else {
                        None
                    };
                    let simulated_time_s =
                        self.previous_time_s.replace(c.time_s).unwrap_or(c.time_s);
                    return Ok(Some(sample_of(&c, state.as_ref(), simulated_time_s)));
                }
            } else if self.ended {
                return Ok(None);
            }
            match self.messages.next_message()? {
                Some(SessionMessage::State(s)) => self.states.push_back(s),
                Some(SessionMessage::Command(c)) => self.commands.push_back(*c),
                None => self.ended = true,
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn command(seq: u64, phase: pb::Phase, reject_reason: &str) -> pb::PlatformCommand {
        pb::PlatformCommand {
            seq,
            time_s: seq as f64,
            phase: phase as i32,
            rejected: !reject_reason.is_empty(),
            reject_reason: reject_reason.into(),
            ..Default::default()
        }
    }

    #[test]
    fn the_stream_gives_the_samples_of_the_whole_read() {
        let state = |seq: u64| pb::VehicleState {
            seq,
            time_s: seq as f64,
            specific_force: Some(pb::Vector3 {
                x: seq as f64,
                y: 0.0,
                z: -9.81,
            }),
            ..Default::default()
        };
        let unreadable = format!("{UNREADABLE_PREFIX}: not protobuf");
        // As a session writes them: each state just before the command that answers it.
        let written = [
            (Some(state(1)), command(1, pb::Phase::Engaging, "")),
            (None, command(1, pb::Phase::Engaging, &unreadable)),
            (
                Some(state(2)),
                command(2, pb::Phase::Active, "time_s = 2 does not increase"),
            ),
            (Some(state(3)), command(3, pb::Phase::Active, "")),
            (None, command(3, pb::Phase::Parking, "")),
            (None, command(3, pb::Phase::Parked, "")),
        ];
        let mut bytes = Vec::new();
        {
            let mut writer = crate::recording::RecordingWriter::new(
                std::io::Cursor::new(&mut bytes),
                Default::default(),
            )
            .expect("writer");
            for (k, (state, command)) in written.iter().enumerate() {
                if let Some(state) = state {
                    writer.state(k as u64, state).expect("state");
                }
                writer.command(k as u64, command).expect("command");
            }
            writer.finish().expect("finishes");
        }
        let whole = samples(&crate::recording::read_bytes(&bytes, "t").expect("reads"));
        let mut stream = SampleStream::new(MessageReader::new(
            std::io::Cursor::new(&bytes),
            bytes.len() as u64,
            "t",
        ));
        let mut streamed = Vec::new();
        while let Some(sample) = stream.next_sample().expect("reads") {
            streamed.push(sample);
        }
        assert_eq!(streamed, whole);
        assert_eq!(streamed.len(), 6);
    }

    #[test]
    fn each_command_is_paired_with_the_state_it_answered() {
        let state = |seq: u64, fx: f64| pb::VehicleState {
            seq,
            time_s: seq as f64,
            specific_force: Some(pb::Vector3 {
                x: fx,
                y: 0.0,
                z: -9.81,
            }),
            ..Default::default()
        };
        let recording = Recording {
            states: vec![state(1, 0.1), state(2, 0.2), state(3, 0.3)],
            commands: vec![
                command(1, pb::Phase::Engaging, ""),
                command(
                    1,
                    pb::Phase::Engaging,
                    &format!("{UNREADABLE_PREFIX}: not protobuf"),
                ),
                command(2, pb::Phase::Active, "time_s = 2 does not increase"),
                command(3, pb::Phase::Active, ""),
                command(3, pb::Phase::Parking, ""),
                command(3, pb::Phase::Parked, ""),
            ],
            ..Recording::default()
        };
        let s = samples(&recording);
        let fx: Vec<Option<f64>> = s
            .iter()
            .map(|s| s.vehicle.map(|v| v.specific_force_mps2[0]))
            .collect();
        assert_eq!(fx, [Some(0.1), None, Some(0.2), Some(0.3), None, None]);
        assert!(s[2].rejected && !s[3].rejected);
        assert_eq!(s[4].phase, "PARKING");
        assert!(
            s.iter().all(|s| s.servo_pose.is_none()),
            "no lead compensation"
        );
        let simulated_at: Vec<f64> = s.iter().map(|s| s.simulated_time_s).collect();
        assert_eq!(
            simulated_at,
            [1.0, 1.0, 1.0, 2.0, 3.0, 3.0],
            "the previous command's time"
        );
    }

    /// A command with a servo pose (lead compensation) carries it into its sample.
    #[test]
    fn the_servo_pose_sent_is_kept() {
        let mut c = command(1, pb::Phase::Active, "");
        c.servo_pose = Some(pb::Dof6 {
            x: 0.2,
            pitch: 0.05,
            ..Default::default()
        });
        let recording = Recording {
            states: vec![pb::VehicleState::default()],
            commands: vec![c],
            ..Recording::default()
        };
        let s = samples(&recording);
        let servo = s[0].servo_pose.expect("servo pose");
        assert_eq!(servo.position_m, [0.2, 0.0, 0.0]);
        assert_eq!(servo.attitude_rad, [0.0, 0.05, 0.0]);
    }
}
