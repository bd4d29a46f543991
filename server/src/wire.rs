//! Conversions between the wire types (`motion.v1`) and the engine's, in one place.
//!
//! Every number crosses as the wire carries it: protobuf leaves a zero field out, so a −0 arrives
//! as +0. Both directions turn −0 into +0 here, so a state read from a file (a CSV replay) reaches
//! the engine as the same state sent over the network would, and a command compared in memory is
//! the one a client decodes: a live session and its replay agree bit for bit.

use motion_cueing::{Command, RejectReason, VehicleSample};
use motion_proto::v1 as pb;

use crate::session_core::{Phase, PhasedCommand};

/// A wire state as an engine sample, or — when a required field is absent — the state's time and
/// the reason to refuse it.
pub fn sample_from_wire(state: &pb::VehicleState) -> Result<VehicleSample, RejectReason> {
    let vector = |v: &Option<pb::Vector3>, field: &'static str| {
        v.as_ref()
            .map(|v| [as_sent(v.x), as_sent(v.y), as_sent(v.z)].into())
            .ok_or(RejectReason::Missing { field })
    };
    Ok(VehicleSample {
        time_s: as_sent(state.time_s),
        specific_force: vector(&state.specific_force, "specific_force")?,
        angular_velocity: vector(&state.angular_velocity, "angular_velocity")?,
        attitude: state
            .attitude
            .as_ref()
            .map(|a| [as_sent(a.roll), as_sent(a.pitch), as_sent(a.yaw)]),
        on_ground: state.on_ground,
        ground_speed_m_s: as_sent(state.ground_speed),
        task_error: state.task_error.map(as_sent),
    })
}

/// `v` as the wire carries it: −0 is +0 (`x + 0.0` changes nothing else, NaN included).
fn as_sent(v: f64) -> f64 {
    v + 0.0
}

/// The wire form of a phase.
pub fn phase_to_wire(phase: Phase) -> pb::Phase {
    match phase {
        Phase::Engaging => pb::Phase::Engaging,
        Phase::Active => pb::Phase::Active,
        Phase::Parking => pb::Phase::Parking,
        Phase::Parked => pb::Phase::Parked,
        Phase::Faulted => pb::Phase::Faulted,
    }
}

/// A wire pose or rate as `[x, y, z, roll, pitch, yaw]`.
pub fn dof6_array(d: &pb::Dof6) -> [f64; 6] {
    [d.x, d.y, d.z, d.roll, d.pitch, d.yaw]
}

fn dof6(v: &[f64; 6]) -> Option<pb::Dof6> {
    let v = v.map(as_sent);
    Some(pb::Dof6 {
        x: v[0],
        y: v[1],
        z: v[2],
        roll: v[3],
        pitch: v[4],
        yaw: v[5],
    })
}

/// The wire form of a command answering the state with sequence number `seq`.
pub fn command_to_wire(seq: u64, phased: &PhasedCommand) -> pb::PlatformCommand {
    let c: &Command = &phased.command;
    let vector = |v: &motion_cueing::nalgebra::Vector3<f64>| {
        Some(pb::Vector3 {
            x: as_sent(v.x),
            y: as_sent(v.y),
            z: as_sent(v.z),
        })
    };
    let (actuator_lengths_m, joint_positions) = if c.joints_are_legs {
        (c.joints.map(as_sent).to_vec(), Vec::new())
    } else {
        (Vec::new(), c.joints.map(as_sent).to_vec())
    };
    pb::PlatformCommand {
        seq,
        time_s: as_sent(c.time_s),
        pose: dof6(&c.pose),
        velocity: dof6(&c.velocity),
        acceleration: dof6(&c.acceleration),
        actuator_lengths_m,
        joint_positions,
        servo_pose: c.servo_pose.as_ref().and_then(dof6),
        simulated_specific_force: vector(&c.cues.specific_force),
        simulated_angular_velocity: vector(&c.cues.angular_velocity),
        phase: phase_to_wire(phased.phase) as i32,
        limit_flags: u32::from(c.flags.0),
        rejected: c.rejection.is_some(),
        reject_reason: c.rejection.map(|r| r.to_string()).unwrap_or_default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_engine_names_unreadable_messages_as_the_samples_expect() {
        let reason = RejectReason::Unreadable {
            why: "not protobuf",
        };
        assert!(
            reason
                .to_string()
                .starts_with(motion_proto::samples::UNREADABLE_PREFIX),
            "{reason}"
        );
    }

    /// The neutral command of the default washout on `platform`, a preset.
    fn neutral_command(platform: &str) -> Command {
        use motion_cueing::presets::{PresetKind, find};
        use motion_cueing::{CueingConfig, Engine, PlatformConfig};
        let preset = |kind, name| find(kind, name).expect("preset").toml;
        let engine = Engine::new(
            &CueingConfig::from_toml(preset(PresetKind::Cueing, "moog-mb-e")).expect("valid"),
            &PlatformConfig::from_toml(preset(PresetKind::Platform, platform)).expect("valid"),
        )
        .expect("engine");
        *engine.last_command()
    }

    /// −0 crosses as the wire carries it, +0, both ways; nothing else changes.
    #[test]
    fn negative_zeros_cross_as_positive_zeros() {
        let state = pb::VehicleState {
            time_s: 1.0,
            specific_force: Some(pb::Vector3 {
                x: -0.0,
                y: -1.5,
                z: -9.8,
            }),
            angular_velocity: Some(pb::Vector3 {
                x: -0.0,
                y: 0.0,
                z: f64::NAN,
            }),
            ..Default::default()
        };
        let s = sample_from_wire(&state).expect("complete");
        assert_eq!(s.specific_force.x.to_bits(), 0.0f64.to_bits());
        assert_eq!(s.angular_velocity.x.to_bits(), 0.0f64.to_bits());
        assert_eq!(s.specific_force.y, -1.5);
        assert!(s.angular_velocity.z.is_nan());
        let mut command = neutral_command("stewart-utias");
        command.pose = [-0.0, 0.1, -0.0, -0.2, -0.0, 0.0];
        let wire = command_to_wire(
            1,
            &PhasedCommand {
                command,
                phase: Phase::Active,
            },
        );
        let pose = dof6_array(&wire.pose.expect("pose"));
        assert_eq!(
            pose.map(f64::to_bits),
            [0.0, 0.1, 0.0, -0.2, 0.0, 0.0].map(f64::to_bits)
        );
    }

    #[test]
    fn a_state_without_specific_force_is_refused_by_name() {
        let state = pb::VehicleState {
            time_s: 1.5,
            angular_velocity: Some(pb::Vector3::default()),
            ..Default::default()
        };
        let reason = sample_from_wire(&state).expect_err("missing");
        assert_eq!(reason.to_string(), "specific_force is missing");
    }

    #[test]
    fn a_full_state_converts_field_by_field() {
        let state = pb::VehicleState {
            seq: 4,
            time_s: 2.0,
            specific_force: Some(pb::Vector3 {
                x: 1.0,
                y: 2.0,
                z: -9.0,
            }),
            angular_velocity: Some(pb::Vector3 {
                x: 0.1,
                y: 0.2,
                z: 0.3,
            }),
            attitude: Some(pb::EulerAngles {
                roll: 0.01,
                pitch: 0.02,
                yaw: 0.03,
            }),
            on_ground: true,
            ground_speed: 50.0,
            task_error: Some(0.5),
            ..Default::default()
        };
        let s = sample_from_wire(&state).expect("complete");
        assert_eq!(s.specific_force.as_slice(), [1.0, 2.0, -9.0]);
        assert_eq!(s.angular_velocity.as_slice(), [0.1, 0.2, 0.3]);
        assert_eq!(s.attitude, Some([0.01, 0.02, 0.03]));
        assert!(s.on_ground);
        assert_eq!((s.ground_speed_m_s, s.task_error), (50.0, Some(0.5)));
    }

    /// A hexapod's joints go out as leg lengths, any other platform's as joint positions, each
    /// with the other field empty.
    #[test]
    fn joints_go_out_as_legs_or_joint_positions_by_kinematics() {
        for (platform, legs) in [("stewart-utias", true), ("ames-aamg", false)] {
            let phased = PhasedCommand {
                command: neutral_command(platform),
                phase: Phase::Active,
            };
            let wire = command_to_wire(1, &phased);
            let joints = phased.command.joints.to_vec();
            if legs {
                assert_eq!(
                    (wire.actuator_lengths_m, wire.joint_positions),
                    (joints, vec![])
                );
            } else {
                assert_eq!(
                    (wire.actuator_lengths_m, wire.joint_positions),
                    (vec![], joints)
                );
            }
        }
    }
}
