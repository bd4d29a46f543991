//! `motion-client`: the client side of the motion-cueing service.
//!
//! It speaks only the wire contract ([`motion_proto`]) and never depends on the server. This
//! first version carries the contract's types and the helpers a simulator needs to fill them in
//! SI units; the streaming clients (gRPC, Zenoh) build on them.

pub use motion_proto::v1;

use v1::{Vector3, VehicleState};

/// A vehicle state from SI values in vehicle body axes (x forward, y right, z down):
/// `specific_force` `f = a − g` in m/s² (`[0, 0, −9.81]` at rest) and `angular_velocity`
/// `(p, q, r)` in rad/s, at simulation time `time_s`.
pub fn vehicle_state(
    seq: u64,
    time_s: f64,
    specific_force: [f64; 3],
    angular_velocity: [f64; 3],
) -> VehicleState {
    let vector = |[x, y, z]: [f64; 3]| Some(Vector3 { x, y, z });
    VehicleState {
        seq,
        time_s,
        specific_force: vector(specific_force),
        angular_velocity: vector(angular_velocity),
        ..VehicleState::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fills_the_si_fields() {
        let s = vehicle_state(3, 0.5, [0.1, 0.2, -9.81], [0.01, 0.02, 0.03]);
        assert_eq!(s.seq, 3);
        assert_eq!(
            s.specific_force,
            Some(Vector3 {
                x: 0.1,
                y: 0.2,
                z: -9.81
            })
        );
        assert_eq!(
            s.angular_velocity,
            Some(Vector3 {
                x: 0.01,
                y: 0.02,
                z: 0.03
            })
        );
        assert_eq!(s.task_error, None);
    }
}
