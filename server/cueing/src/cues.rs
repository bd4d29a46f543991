//! Simulated cues: what the pilot feels if the servos follow the commands.
//!
//! The commands are positions; what they make the pilot feel at an instant is fixed by the
//! positions on both sides of it. So each command carries the cues at the *previous* command's
//! time `t_(k−1)`, the latest instant its positions determine, from centred divided differences:
//! the acceleration there is the second divided difference the envelope reports, the Euler-angle
//! rates the step-weighted mean of the two segments' rates, the body rates of each segment
//! `ω = E(φ, θ)·[φ̇, θ̇, ψ̇]` (inverse Euler-rate transform, at the segment's mid attitude) give
//! the angular acceleration as their difference, and the specific force at the pilot head is
//! `f_S = R_ISᵀ·(a_I − g_I) + α × r + ω × (ω × r)` for a head offset `r` (platform axes) from the
//! motion reference point (Schmidt & Conrad 1970, sec. 2.3, eqs. 2.7–2.9), at `t_(k−1)`'s
//! attitude. The fidelity report compares them with the vehicle's cues at that same instant.
//!
//! Before the first command the platform was at rest at neutral.

use nalgebra::Vector3;

use crate::dof::Dof6;
use crate::frames::{Attitude, STANDARD_GRAVITY, body_rates_at, gravity_in_fixed};

/// The cues felt at the pilot head at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cues {
    /// The instant they are for: the previous command's time, s.
    pub time_s: f64,
    /// Specific force, platform axes, m/s².
    pub specific_force: Vector3<f64>,
    /// Angular velocity, platform axes, rad/s.
    pub angular_velocity: Vector3<f64>,
}

impl Cues {
    /// At rest at neutral at `time_s`: 1 g up, no rotation (positive zeros, as the wire carries
    /// them: protobuf does not keep the sign of a zero).
    pub fn at_rest(time_s: f64) -> Self {
        Self {
            time_s,
            specific_force: Vector3::new(0.0, 0.0, -STANDARD_GRAVITY),
            angular_velocity: Vector3::zeros(),
        }
    }
}

/// Computes cues command by command (keeps the previous command and its segment).
#[derive(Debug, Clone, PartialEq)]
pub struct CueModel {
    head_in_platform_m: Vector3<f64>,
    /// The previous command's time, pose and orientation.
    previous: (f64, Dof6, Attitude),
    /// Body rates of the segment ending at the previous command, and its length (`None` at
    /// rest since the start).
    segment_rate: Vector3<f64>,
    segment_s: Option<f64>,
}

impl CueModel {
    /// For a pilot head at `head_in_platform_m` from the motion reference point, with the
    /// platform at rest at neutral at `time_s`.
    pub fn new(head_in_platform_m: [f64; 3], time_s: f64) -> Self {
        Self {
            head_in_platform_m: Vector3::from(head_in_platform_m),
            previous: (time_s, [0.0; 6], Attitude::neutral()),
            segment_rate: Vector3::zeros(),
            segment_s: None,
        }
    }

    /// Restarts the clock at `time_s` with the platform where it is (after a break in the
    /// command times: a repeated command, a time jump, a reset).
    pub fn restart_at(&mut self, time_s: f64) {
        self.previous.0 = time_s;
    }

    /// The cues at the previous command, given the new command at `time_s`: its pose (whose
    /// orientation is `attitude`), its segment velocity and the second divided difference at the
    /// previous command (`acceleration`), all as the envelope reports them.
    pub fn cues(
        &mut self,
        time_s: f64,
        pose: &Dof6,
        attitude: &Attitude,
        velocity: &Dof6,
        acceleration: &Dof6,
    ) -> Cues {
        let (previous_time, previous_pose, previous_attitude) = self.previous;
        let h = time_s - previous_time;
        let h_before = self.segment_s.unwrap_or(h);
        let rate = body_rates_at(
            0.5 * (previous_pose[3] + pose[3]),
            0.5 * (previous_pose[4] + pose[4]),
            &[velocity[3], velocity[4], velocity[5]],
        );
        let span = h_before + h;
        let angular_velocity = (self.segment_rate * h + rate * h_before) / span;
        let angular_acceleration = (rate - self.segment_rate) / (0.5 * span);
        let accel_in_fixed = Vector3::new(acceleration[0], acceleration[1], acceleration[2]);
        let r = &self.head_in_platform_m;
        let lever =
            angular_acceleration.cross(r) + angular_velocity.cross(&angular_velocity.cross(r));
        let cues = Cues {
            time_s: previous_time,
            specific_force: previous_attitude.fixed_from_platform().transpose()
                * (accel_in_fixed - gravity_in_fixed())
                + lever,
            angular_velocity,
        };
        self.previous = (time_s, *pose, *attitude);
        self.segment_rate = rate;
        self.segment_s = Some(h);
        cues
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neutral_at_rest_feels_one_g_up() {
        let cues = CueModel::new([0.0; 3], 0.0).cues(
            0.01,
            &[0.0; 6],
            &Attitude::neutral(),
            &[0.0; 6],
            &[0.0; 6],
        );
        assert_eq!(
            cues.specific_force,
            Vector3::new(0.0, 0.0, -STANDARD_GRAVITY)
        );
        assert_eq!(cues.angular_velocity, Vector3::zeros());
        assert_eq!(cues.time_s, 0.0, "at the previous command");
    }

    #[test]
    fn surge_acceleration_and_pitch_tilt_are_felt_as_fx() {
        let mut model = CueModel::new([0.0; 3], 0.0);
        let surge = model.cues(
            0.01,
            &[0.0; 6],
            &Attitude::neutral(),
            &[0.0; 6],
            &[1.5, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
        assert!((surge.specific_force.x - 1.5).abs() < 1e-15);
        // Tilted at the previous command, at rest.
        let theta: f64 = 0.1;
        let tilted = [0.0, 0.0, 0.0, 0.0, theta, 0.0];
        let at = Attitude::new(&[0.0, theta, 0.0]);
        let rate = [0.0, 0.0, 0.0, 0.0, theta / 0.01, 0.0];
        model.cues(0.02, &tilted, &at, &rate, &[0.0; 6]);
        model.cues(0.03, &tilted, &at, &[0.0; 6], &[0.0; 6]);
        let tilt = model.cues(0.04, &tilted, &at, &[0.0; 6], &[0.0; 6]);
        assert!((tilt.specific_force.x - STANDARD_GRAVITY * theta.sin()).abs() < 1e-12);
    }

    /// Yaw at a steady 1 rad/s with the head 0.5 m forward: the centripetal −ω²·r = −0.5 m/s²
    /// along x, and no tangential term (no angular acceleration).
    #[test]
    fn head_offset_feels_centripetal_force() {
        let mut model = CueModel::new([0.5, 0.0, 0.0], 0.0);
        let v = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        let mut cues = Cues::at_rest(0.0);
        for k in 1..=3 {
            let t = f64::from(k) * 0.01;
            let pose = [0.0, 0.0, 0.0, 0.0, 0.0, t];
            cues = model.cues(t, &pose, &Attitude::new(&[0.0, 0.0, t]), &v, &[0.0; 6]);
        }
        assert!((cues.specific_force.x + 0.5).abs() < 1e-12, "{cues:?}");
        assert!(cues.specific_force.y.abs() < 1e-12);
        assert!((cues.angular_velocity.z - 1.0).abs() < 1e-12);
    }

    /// The centred rates are exact for a yaw that grows quadratically (constant angular
    /// acceleration 2 rad/s²), at irregular steps: at t = 0.03 the rate is 0.06 rad/s, and the
    /// head 0.5 m forward feels α·r = 1 m/s² sideways.
    #[test]
    fn centred_differences_are_exact_for_a_constant_acceleration() {
        let mut model = CueModel::new([0.5, 0.0, 0.0], 0.0);
        let yaw = |t: f64| t * t;
        let times = [0.01, 0.03, 0.034];
        let mut previous = 0.0;
        let mut cues = Cues::at_rest(0.0);
        for t in times {
            let w = (yaw(t) - yaw(previous)) / (t - previous);
            let pose = [0.0, 0.0, 0.0, 0.0, 0.0, yaw(t)];
            let at = Attitude::new(&[0.0, 0.0, yaw(t)]);
            cues = model.cues(t, &pose, &at, &[0.0, 0.0, 0.0, 0.0, 0.0, w], &[0.0; 6]);
            previous = t;
        }
        assert_eq!(cues.time_s, 0.03);
        assert!((cues.angular_velocity.z - 0.06).abs() < 1e-12, "{cues:?}");
        assert!((cues.specific_force.y - 1.0).abs() < 1e-9, "{cues:?}");
    }
}
