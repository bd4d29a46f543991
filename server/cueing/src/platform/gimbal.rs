//! A gimbal platform: three translational drives carrying a three-gimbal cab, like the Ames
//! All-Axis Motion Generator (Schmidt & Conrad 1970, App. A and sec. 2.2).
//!
//! The drives move the motion reference point along the fixed frame's axes, so their positions
//! are the pose's `x, y, z`. The cab's orientation is set by the gimbals in the order
//! pitch (outer) – yaw (middle) – roll (inner): `R_IS = Ry(θ_g)·Rz(ψ_g)·Rx(φ_g)`, from which the
//! gimbal angles are `ψ_g = asin(R₂₁)`, `φ_g = atan2(−R₂₃, R₂₂)`, `θ_g = atan2(−R₃₁, R₁₁)`. Their
//! rates follow from the cab's body rates through `M` of eq. 2.6:
//! `φ̇ = p − tan ψ·(cos φ·q − sin φ·r)`, `θ̇ = (cos φ·q − sin φ·r)/cos ψ`,
//! `ψ̇ = sin φ·q + cos φ·r` (singular at ψ_g = ±90°, the gimbal lock).
//!
//! The envelope limits the six joints themselves (see [`crate::envelope`]), each inside its own
//! travel, speed and acceleration: the drives take the `x, y, z` rows of `[limits]`, each gimbal
//! the row of the rotation it is named for (roll, pitch, yaw; Table A.1 gives the gimbals'
//! rates) and the tighter of that row's position and its `gimbal_limits_deg` as travel. The pose
//! is where the joints put the cab.

use nalgebra::{Matrix3, Vector3};

use crate::config::GimbalGeometry;
use crate::dof::Dof6;
use crate::frames::{Attitude, axis_rotation, euler_from_matrix, nearest_turn};
use crate::platform::{CoordinateLimits, JointPositions, Limits};

/// Joint names in order: the three drives (m), then the gimbals outer to inner (rad).
pub const JOINT_NAMES: [&str; 6] = [
    "x_drive_m",
    "y_drive_m",
    "z_drive_m",
    "pitch_gimbal_rad",
    "yaw_gimbal_rad",
    "roll_gimbal_rad",
];

/// The pose row (`[x, y, z, roll, pitch, yaw]` index) whose limits each joint takes.
const LIMITS_ROW: [usize; 6] = [0, 1, 2, 4, 5, 3];

/// Gimbal travel of one cab.
#[derive(Debug, Clone, PartialEq)]
pub struct Gimbal {
    /// `[pitch, yaw, roll]` gimbal travel, rad.
    limits_rad: [f64; 3],
}

impl Gimbal {
    /// From a validated geometry.
    pub fn new(geometry: &GimbalGeometry) -> Self {
        Self {
            limits_rad: geometry.gimbal_limits_deg.map(f64::to_radians),
        }
    }

    /// Each joint's limits (module docs).
    pub fn coordinate_limits(&self, limits: &Limits) -> [CoordinateLimits; 6] {
        std::array::from_fn(|j| {
            let row = LIMITS_ROW[j];
            let travel = if j < 3 {
                limits.position[row]
            } else {
                limits.position[row].min(self.limits_rad[j - 3])
            };
            CoordinateLimits {
                lo: -travel,
                hi: travel,
                neutral: 0.0,
                velocity: limits.velocity[row],
                acceleration: limits.acceleration[row],
            }
        })
    }

    /// The pose the joints put the cab in, its angles moved by whole turns to be continuous
    /// with `previous`.
    pub fn pose_from_joints(joints: &JointPositions, previous: &Dof6) -> Dof6 {
        let [pitch, yaw, roll] = [joints[3], joints[4], joints[5]];
        let r = axis_rotation(1, pitch) * axis_rotation(2, yaw) * axis_rotation(0, roll);
        let [phi, theta, psi] = euler_from_matrix(&r);
        [
            joints[0],
            joints[1],
            joints[2],
            nearest_turn(phi, previous[3]),
            nearest_turn(theta, previous[4]),
            nearest_turn(psi, previous[5]),
        ]
    }

    /// The drives and gimbal angles for a pose whose orientation is at hand as `attitude`.
    pub fn joints_at(pose: &Dof6, attitude: &Attitude) -> JointPositions {
        let r = attitude.fixed_from_platform();
        let [pitch, yaw, roll] = gimbal_angles(r);
        [pose[0], pose[1], pose[2], pitch, yaw, roll]
    }

    /// How far the nearest gimbal is from the end of its travel, rad (negative when one is out).
    pub fn joint_slack_rad(&self, joints: &JointPositions) -> f64 {
        (0..3).fold(f64::INFINITY, |slack, i| {
            slack.min(self.limits_rad[i] - joints[3 + i].abs())
        })
    }

    /// Gimbal rates `[θ̇_g, ψ̇_g, φ̇_g]` from the cab's body rates at gimbal angles `joints`
    /// (eq. 2.6), rad/s.
    pub fn gimbal_rates(joints: &JointPositions, body_rad_s: &Vector3<f64>) -> [f64; 3] {
        let (yaw, roll) = (joints[4], joints[5]);
        let (sf, cf) = roll.sin_cos();
        let (p, q, r) = (body_rad_s.x, body_rad_s.y, body_rad_s.z);
        let qr = cf * q - sf * r;
        [qr / yaw.cos(), sf * q + cf * r, p - yaw.tan() * qr]
    }
}

/// `[θ_g, ψ_g, φ_g]` of `R_IS = Ry(θ_g)·Rz(ψ_g)·Rx(φ_g)`.
fn gimbal_angles(r: &Matrix3<f64>) -> [f64; 3] {
    let yaw = r[(1, 0)].clamp(-1.0, 1.0).asin();
    let roll = (-r[(1, 2)]).atan2(r[(1, 1)]);
    let pitch = (-r[(2, 0)]).atan2(r[(0, 0)]);
    [pitch, yaw, roll]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Any Z-Y-X pose's orientation, re-expressed in the pitch–yaw–roll gimbal order, rebuilds
    /// the same rotation (to 1e-14).
    #[test]
    fn gimbal_angles_rebuild_the_orientation() {
        for euler in [
            [0.3, -0.2, 0.5],
            [-0.6, 0.4, -0.7],
            [0.0, 0.0, 0.0],
            [0.1, 0.7, 0.2],
        ] {
            let attitude = Attitude::new(&euler);
            let joints =
                Gimbal::joints_at(&[1.0, 2.0, 3.0, euler[0], euler[1], euler[2]], &attitude);
            let rebuilt = axis_rotation(1, joints[3])
                * axis_rotation(2, joints[4])
                * axis_rotation(0, joints[5]);
            assert!(
                (rebuilt - attitude.fixed_from_platform()).abs().max() < 1e-14,
                "{euler:?}"
            );
            assert_eq!(&joints[..3], &[1.0, 2.0, 3.0]);
        }
    }

    /// Eq. 2.6 against the gimbal angles' own change: a small rotation by body rates ω over dt
    /// moves the gimbal angles by the rates of eq. 2.6 times dt (to O(dt²)).
    #[test]
    fn gimbal_rates_follow_eq_2_6() {
        let euler = [0.3, -0.2, 0.5];
        let attitude = Attitude::new(&euler);
        let joints = Gimbal::joints_at(&[0.0; 6], &attitude);
        let body = Vector3::new(0.2, -0.3, 0.4);
        let dt = 1e-6;
        let rotation = nalgebra::Rotation3::from_scaled_axis(body * dt);
        let next = Attitude::new(&euler).fixed_from_platform() * rotation.matrix();
        let [p2, y2, r2] = gimbal_angles(&next);
        let rates = Gimbal::gimbal_rates(&joints, &body);
        for (numeric, rate) in [
            (p2 - joints[3], rates[0]),
            (y2 - joints[4], rates[1]),
            (r2 - joints[5], rates[2]),
        ] {
            assert!(
                (numeric / dt - rate).abs() < 1e-5,
                "{} vs {rate}",
                numeric / dt
            );
        }
    }

    /// Joints → pose → joints is the identity (to 1e-12) inside the gimbals' travel, and the
    /// pose's angles stay continuous with the previous pose.
    #[test]
    fn the_joints_rebuild_their_pose() {
        let mut next = crate::platform::test_uniform(7);
        for _ in 0..2000 {
            let joints: JointPositions =
                std::array::from_fn(|i| next() * if i < 3 { 4.0 } else { 1.5 });
            let pose = Gimbal::pose_from_joints(&joints, &[0.0; 6]);
            let back = Gimbal::joints_at(&pose, &Attitude::new(&[pose[3], pose[4], pose[5]]));
            for (b, j) in back.iter().zip(&joints) {
                assert!((b - j).abs() < 1e-12, "{joints:?} → {pose:?} → {back:?}");
            }
        }
        let turned = Gimbal::pose_from_joints(&[0.0; 6], &[0.0, 0.0, 0.0, 0.0, 0.0, 6.2]);
        assert!((turned[5] - std::f64::consts::TAU).abs() < 1e-12);
    }
}
