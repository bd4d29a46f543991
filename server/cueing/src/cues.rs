//! Simulated cues: what the pilot feels if the servos follow the command (DESIGN.md §4, step 6).
//!
//! From the commanded pose, its rate and acceleration: the platform body rates
//! `ω_S = E(φ, θ)·[φ̇, θ̇, ψ̇]` (inverse Euler-rate transform), and the specific force at the pilot
//! head `f_S = R_ISᵀ·(a_I − g_I) + α × r + ω × (ω × r)` for a head offset `r` (platform axes)
//! from the motion reference point (Schmidt & Conrad 1970, sec. 2.3, eqs. 2.7–2.9). The angular
//! acceleration `α` is the backward difference of `ω_S` over the step.

use nalgebra::Vector3;

use crate::dof::Dof6;
use crate::frames::{Attitude, gravity_in_fixed};

/// The cues felt at the pilot head.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cues {
    /// Specific force, platform axes, m/s².
    pub specific_force: Vector3<f64>,
    /// Angular velocity, platform axes, rad/s.
    pub angular_velocity: Vector3<f64>,
}

/// Computes cues step by step (keeps the previous body rate for the angular acceleration).
#[derive(Debug, Clone, PartialEq)]
pub struct CueModel {
    head_in_platform_m: Vector3<f64>,
    previous_rate: Vector3<f64>,
}

impl CueModel {
    /// For a pilot head at `head_in_platform_m` from the motion reference point.
    pub fn new(head_in_platform_m: [f64; 3]) -> Self {
        Self {
            head_in_platform_m: Vector3::from(head_in_platform_m),
            previous_rate: Vector3::zeros(),
        }
    }

    /// Cues of a command at `attitude` (its pose's orientation); `dt_s` is the step since the previous command (`None` at the first).
    pub fn cues(
        &mut self,
        attitude: &Attitude,
        velocity: &Dof6,
        acceleration: &Dof6,
        dt_s: Option<f64>,
    ) -> Cues {
        let rate = attitude.body_rates_from_euler_rates(&[velocity[3], velocity[4], velocity[5]]);
        let angular_acceleration = match dt_s {
            Some(dt) => (rate - self.previous_rate) / dt,
            None => Vector3::zeros(),
        };
        self.previous_rate = rate;
        let accel_in_fixed = Vector3::new(acceleration[0], acceleration[1], acceleration[2]);
        let r = &self.head_in_platform_m;
        let lever = angular_acceleration.cross(r) + rate.cross(&rate.cross(r));
        let specific_force = attitude.fixed_from_platform().transpose()
            * (accel_in_fixed - gravity_in_fixed())
            + lever;
        Cues {
            specific_force,
            angular_velocity: rate,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::STANDARD_GRAVITY;

    #[test]
    fn neutral_at_rest_feels_one_g_up() {
        let cues = CueModel::new([0.0; 3]).cues(&Attitude::neutral(), &[0.0; 6], &[0.0; 6], None);
        assert_eq!(
            cues.specific_force,
            Vector3::new(0.0, 0.0, -STANDARD_GRAVITY)
        );
        assert_eq!(cues.angular_velocity, Vector3::zeros());
    }

    #[test]
    fn surge_acceleration_and_pitch_tilt_are_felt_as_fx() {
        let mut model = CueModel::new([0.0; 3]);
        let surge = model.cues(
            &Attitude::neutral(),
            &[0.0; 6],
            &[1.5, 0.0, 0.0, 0.0, 0.0, 0.0],
            None,
        );
        assert!((surge.specific_force.x - 1.5).abs() < 1e-15);
        let theta: f64 = 0.1;
        let tilt = model.cues(
            &Attitude::new(&[0.0, theta, 0.0]),
            &[0.0; 6],
            &[0.0; 6],
            None,
        );
        assert!((tilt.specific_force.x - STANDARD_GRAVITY * theta.sin()).abs() < 1e-12);
    }

    #[test]
    fn head_offset_feels_centripetal_force() {
        // Yaw at 1 rad/s with the head 0.5 m forward: centripetal −ω²·r = −0.5 m/s² along x.
        let mut model = CueModel::new([0.5, 0.0, 0.0]);
        let v = [0.0, 0.0, 0.0, 0.0, 0.0, 1.0];
        model.cues(&Attitude::neutral(), &v, &[0.0; 6], None);
        let cues = model.cues(&Attitude::neutral(), &v, &[0.0; 6], Some(0.01));
        assert!((cues.specific_force.x + 0.5).abs() < 1e-12);
    }
}
