//! Reading a Zenoh payload as a `VehicleState`, strictly.
//!
//! Protobuf decoding is lenient: unknown fields are skipped, so another message of the package
//! (a `PlatformCommand` put on the state key by mistake) often decodes "successfully" into a
//! state of garbage. Here a payload is a state only if its Zenoh encoding is raw bytes
//! (`zenoh/bytes`, the default, or `application/octet-stream`) or `application/protobuf`, and
//! names no schema or `motion.v1.VehicleState`; it decodes; and every top-level field is one
//! `VehicleState` declares (the field numbers come from the descriptor set compiled into this
//! build, not a copy).

use std::sync::LazyLock;

use motion_cueing::RejectReason;
use motion_proto::keys::VEHICLE_STATE_SCHEMA;
use motion_proto::v1 as pb;
use prost::Message as _;

/// The field numbers of `motion.v1.VehicleState`, from the compiled descriptor set.
static STATE_FIELDS: LazyLock<Vec<u64>> = LazyLock::new(|| {
    let set = prost_types::FileDescriptorSet::decode(motion_proto::FILE_DESCRIPTOR_SET)
        .unwrap_or_default();
    set.file
        .iter()
        .filter(|f| f.package() == "motion.v1")
        .flat_map(|f| &f.message_type)
        .filter(|m| m.name() == "VehicleState")
        .flat_map(|m| &m.field)
        .filter_map(|f| u64::try_from(f.number()).ok())
        .collect()
});

/// Why a payload is not a state: the reason the command carries, and the details for the log.
pub type Unreadable = (RejectReason, String);

fn unreadable(why: &'static str, detail: impl Into<String>) -> Unreadable {
    (RejectReason::Unreadable { why }, detail.into())
}

/// Encodings a state may come in (without or with the state's schema).
const STATE_ENCODINGS: [&str; 3] = [
    "zenoh/bytes",
    "application/octet-stream",
    "application/protobuf",
];

/// Reads `payload` as a state; `encoding` is its Zenoh encoding as text (`type[;schema]`) when
/// the caller has not already found it to be `application/protobuf;motion.v1.VehicleState`.
pub fn decode_state(
    payload: &[u8],
    encoding: Option<&str>,
) -> Result<pb::VehicleState, Unreadable> {
    if let Some(encoding) = encoding {
        let (kind, schema) = encoding
            .split_once(';')
            .map_or((encoding, None), |(k, s)| (k, Some(s)));
        if !STATE_ENCODINGS.contains(&kind) {
            return Err(unreadable(
                "its encoding is not protobuf",
                format!("encoding `{encoding}`"),
            ));
        }
        if let Some(schema) = schema
            && schema != VEHICLE_STATE_SCHEMA
        {
            return Err(unreadable(
                "its encoding names another schema",
                format!("schema `{schema}`, expected `{VEHICLE_STATE_SCHEMA}`"),
            ));
        }
    }
    let state = pb::VehicleState::decode(payload)
        .map_err(|e| unreadable("not protobuf, or fields of the wrong type", e.to_string()))?;
    match first_unknown_field(payload, &STATE_FIELDS) {
        None => Ok(state),
        Some(number) => Err(unreadable(
            "it has fields a VehicleState does not (another message?)",
            format!("field number {number}"),
        )),
    }
}

fn varint(bytes: &mut &[u8]) -> Option<u64> {
    let mut value = 0u64;
    for shift in (0..64).step_by(7) {
        let (&byte, rest) = bytes.split_first()?;
        *bytes = rest;
        value |= u64::from(byte & 0x7f) << shift;
        if byte & 0x80 == 0 {
            return Some(value);
        }
    }
    None
}

fn skip(bytes: &mut &[u8], n: u64) -> Option<()> {
    let n = usize::try_from(n).ok()?;
    *bytes = bytes.get(n..)?;
    Some(())
}

/// The first top-level field number of `payload` not in `known` (the payload has decoded, so its
/// framing is valid; a framing error here counts as an unknown field 0).
fn first_unknown_field(mut payload: &[u8], known: &[u64]) -> Option<u64> {
    while !payload.is_empty() {
        let Some(key) = varint(&mut payload) else {
            return Some(0);
        };
        let number = key >> 3;
        if !known.contains(&number) {
            return Some(number);
        }
        let skipped = match key & 7 {
            0 => varint(&mut payload).map(|_| ()),
            1 => skip(&mut payload, 8),
            2 => varint(&mut payload).and_then(|n| skip(&mut payload, n)),
            5 => skip(&mut payload, 4),
            _ => None,
        };
        if skipped.is_none() {
            return Some(0);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state() -> pb::VehicleState {
        pb::VehicleState {
            seq: 9,
            time_s: 1.5,
            specific_force: Some(pb::Vector3 {
                x: 0.1,
                y: 0.0,
                z: -9.81,
            }),
            angular_velocity: Some(pb::Vector3::default()),
            task_error: Some(0.25),
            ..Default::default()
        }
    }

    #[test]
    fn the_descriptor_set_gives_every_state_field() {
        assert_eq!(*STATE_FIELDS, (1..=9).collect::<Vec<u64>>());
    }

    #[test]
    fn a_state_decodes_with_or_without_its_schema() {
        let bytes = state().encode_to_vec();
        assert_eq!(decode_state(&bytes, None), Ok(state()));
        for encoding in [
            "zenoh/bytes",
            "application/octet-stream",
            "application/protobuf",
            "application/protobuf;motion.v1.VehicleState",
        ] {
            assert_eq!(
                decode_state(&bytes, Some(encoding)),
                Ok(state()),
                "{encoding}"
            );
        }
        assert_eq!(
            decode_state(&[], None),
            Ok(pb::VehicleState::default()),
            "an empty payload is a state of defaults (refused later: fields missing)"
        );
    }

    #[test]
    fn other_payloads_are_named() {
        let why = |r: Result<pb::VehicleState, Unreadable>| match r {
            Err((RejectReason::Unreadable { why }, _)) => why,
            other => panic!("not refused: {other:?}"),
        };
        let bytes = state().encode_to_vec();
        assert_eq!(
            why(decode_state(
                &bytes,
                Some("application/protobuf;motion.v1.PlatformCommand")
            )),
            "its encoding names another schema"
        );
        assert_eq!(
            why(decode_state(&bytes, Some("application/json"))),
            "its encoding is not protobuf"
        );
        assert_eq!(
            why(decode_state(b"{\"seq\": 1}", None)),
            "not protobuf, or fields of the wrong type"
        );
        let command = pb::PlatformCommand {
            seq: 3,
            time_s: 0.5,
            phase: pb::Phase::Active as i32,
            rejected: true,
            ..Default::default()
        };
        assert_eq!(
            why(decode_state(&command.encode_to_vec(), None)),
            "it has fields a VehicleState does not (another message?)"
        );
    }

    proptest::proptest! {
        #[test]
        fn arbitrary_bytes_decode_or_are_refused(bytes in proptest::collection::vec(proptest::num::u8::ANY, 0..200)) {
            // Never a panic; a decoded one is exactly what prost reads.
            if let Ok(s) = decode_state(&bytes, None) {
                proptest::prop_assert_eq!(Ok(s), pb::VehicleState::decode(bytes.as_slice()));
            }
        }

        #[test]
        fn every_state_round_trips(seq: u64, time_s: f64, x: f64, on_ground: bool, task_error: Option<f64>) {
            let s = pb::VehicleState {
                seq,
                time_s,
                specific_force: Some(pb::Vector3 { x, y: 0.0, z: -9.81 }),
                attitude: Some(pb::EulerAngles { roll: x, pitch: 0.0, yaw: 0.0 }),
                on_ground,
                task_error,
                ..Default::default()
            };
            let decoded = decode_state(&s.encode_to_vec(), None);
            // NaN != NaN: compare the encodings.
            proptest::prop_assert_eq!(decoded.map(|d| d.encode_to_vec()).ok(), Some(s.encode_to_vec()));
        }
    }
}
