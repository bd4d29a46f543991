//! The wire contract of the motion-cueing service (`motion.v1`).
//!
//! The `.proto` files under `proto/motion/v1/` are the truth: they document every field's unit
//! and frame, and compile as-is for other languages. This crate holds the Rust types generated from
//! them (prost, with the tonic client and server of service `MotionCueing`) and the encoded
//! [`FILE_DESCRIPTOR_SET`] that recordings embed as their schema and gRPC reflection serves.

/// Types of package `motion.v1`.
#[allow(missing_docs, unused_qualifications, clippy::all)]
pub mod v1 {
    include!(concat!(env!("OUT_DIR"), "/motion.v1.rs"));
}

pub mod csv;
pub mod keys;
pub mod proof;
pub mod recording;
pub mod samples;

/// The encoded `google.protobuf.FileDescriptorSet` of every `motion/v1` file, as compiled into
/// this build.
pub const FILE_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/motion_descriptor.bin"));

#[cfg(test)]
mod tests {
    use super::v1::{Dof6, Phase, PlatformCommand, Vector3, VehicleState};
    use prost::Message as _;

    #[test]
    fn vehicle_state_round_trips_with_optional_task_error() {
        let state = VehicleState {
            seq: 7,
            time_s: 1.25,
            specific_force: Some(Vector3 {
                x: 0.5,
                y: -0.1,
                z: -9.81,
            }),
            angular_velocity: Some(Vector3 {
                x: 0.01,
                y: 0.02,
                z: -0.03,
            }),
            task_error: Some(0.4),
            ..Default::default()
        };
        let decoded = VehicleState::decode(state.encode_to_vec().as_slice()).expect("decodes");
        assert_eq!(decoded, state);
        let without = VehicleState {
            task_error: None,
            ..state
        };
        let decoded = VehicleState::decode(without.encode_to_vec().as_slice()).expect("decodes");
        assert_eq!(decoded.task_error, None, "absent task error stays absent");
    }

    #[test]
    fn platform_command_round_trips() {
        let command = PlatformCommand {
            seq: 3,
            time_s: 0.02,
            pose: Some(Dof6 {
                x: 0.1,
                pitch: 0.05,
                ..Default::default()
            }),
            actuator_lengths_m: vec![1.6; 6],
            phase: Phase::Active as i32,
            limit_flags: 0b100_0001,
            rejected: true,
            reject_reason: "specific_force.x = NaN is not finite".into(),
            ..Default::default()
        };
        let decoded = PlatformCommand::decode(command.encode_to_vec().as_slice()).expect("decodes");
        assert_eq!(decoded, command);
    }

    #[test]
    fn descriptor_set_describes_the_messages() {
        let set =
            prost_types::FileDescriptorSet::decode(super::FILE_DESCRIPTOR_SET).expect("decodes");
        let file = set
            .file
            .iter()
            .find(|f| f.name() == "motion/v1/types.proto")
            .expect("types.proto");
        assert_eq!(file.package(), "motion.v1");
        let messages: Vec<&str> = file.message_type.iter().map(|m| m.name()).collect();
        for name in [
            "VehicleState",
            "PlatformCommand",
            "Dof6",
            "Vector3",
            "EulerAngles",
        ] {
            assert!(messages.contains(&name), "{name} in {messages:?}");
        }
        assert_eq!(file.enum_type[0].name(), "Phase");
    }
}
