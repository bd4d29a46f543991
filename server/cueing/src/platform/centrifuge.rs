//! A centrifuge-type platform like Desdemona (Wentink, Bles, Hosman & Mayrhofer 2005, sec. I):
//! six serial joints — central yaw ψ_centr, radial drive R, heave H, then the cab's gimbals roll
//! (outer), yaw (middle), pitch (inner, fixed to the cab).
//!
//! The pose is the cab's (the gimbals' centre's) position relative to neutral in the fixed frame
//! I and its Z-Y-X orientation. At neutral the arm lies along I's y axis with the centre
//! `neutral_radius_m` to the pilot's left, so the cab faces the tangential direction, and
//! `position = (−R·sin ψ_centr, R·cos ψ_centr − R_n, H)`. The arm frame ψ₃ (x tangential, y
//! radially outward, z down) is `Rz(ψ_centr)`, and the cab's orientation relative to it is
//! `R₃₆ = Rx(φ_cab)·Rz(ψ_cab)·Ry(θ_cab)`, so `R_IS = Rz(ψ_centr)·R₃₆`; the gimbal angles follow
//! as `ψ_cab = asin(−R₁₂)`, `φ_cab = atan2(R₃₂, R₂₂)`, `θ_cab = atan2(R₁₃, R₁₁)` (the middle yaw
//! gimbal at ±90° is the cab's gimbal lock, where roll and pitch share an axis and any split is
//! right).
//!
//! Central yaw and the roll and pitch gimbals turn without end (slip rings, "> 360°"): their
//! joint positions are reported in (−π, π] and never limit a pose. The radial and heave drives
//! do, and so does the cab-yaw gimbal, kept within `cab_yaw_limit` of the tangential, clear of
//! its lock (where the decomposition above jumps and roll and pitch would have to turn without
//! bound): a pose is feasible when `radius_min ≤ R ≤ radius_max`, `|H| ≤ heave_travel` and
//! `|ψ_cab| ≤ cab_yaw_limit`.
//!
//! The envelope limits the six joints themselves (see [`crate::envelope`]), each inside its own
//! travel, speed and acceleration (`[joint_limits]`): it brakes the arm's angle and radius, the
//! heave drive and the gimbals as they are driven, so an orbit holds its G-load until the radial
//! drive's real stop. The pose is where the joints put the cab ([`Centrifuge::pose_from_joints`]).

use nalgebra::Matrix3;

use crate::config::{CentrifugeGeometry, JointRateLimits};
use crate::dof::Dof6;
use crate::frames::{Attitude, euler_from_matrix, nearest_turn};
use crate::platform::{CoordinateLimits, JointPositions};

/// Joint names in order, outer to inner, with their unit.
pub const JOINT_NAMES: [&str; 6] = [
    "central_yaw_rad",
    "radius_m",
    "heave_m",
    "cab_roll_rad",
    "cab_yaw_rad",
    "cab_pitch_rad",
];

/// The arm's geometry and the drives' travel.
#[derive(Debug, Clone, PartialEq)]
pub struct Centrifuge {
    /// The cab's radius at neutral, m.
    pub neutral_radius_m: f64,
    radius_min_m: f64,
    radius_max_m: f64,
    heave_travel_m: f64,
    cab_yaw_limit_rad: f64,
    /// Per joint: largest speed and acceleration (rad, m).
    joint_velocity: [f64; 6],
    joint_acceleration: [f64; 6],
}

impl Centrifuge {
    /// From a validated geometry and joint limits.
    pub fn new(geometry: &CentrifugeGeometry, joint_limits: &JointRateLimits) -> Self {
        let (joint_velocity, joint_acceleration) = joint_limits.si();
        Self {
            neutral_radius_m: geometry.neutral_radius_m,
            radius_min_m: geometry.radius_min_m,
            radius_max_m: geometry.radius_max_m,
            heave_travel_m: geometry.heave_travel_m,
            cab_yaw_limit_rad: geometry.cab_yaw_limit_deg.to_radians(),
            joint_velocity,
            joint_acceleration,
        }
    }

    /// Each joint's limits: the arm and the roll and pitch gimbals turn without end, the radial
    /// drive stops at `radius_min`/`radius_max` (neutral at the neutral radius), heave at
    /// `±heave_travel`, the cab-yaw gimbal at `±cab_yaw_limit`.
    pub fn coordinate_limits(&self) -> [CoordinateLimits; 6] {
        let endless = (f64::NEG_INFINITY, f64::INFINITY, 0.0);
        let travel = [
            endless,
            (self.radius_min_m, self.radius_max_m, self.neutral_radius_m),
            (-self.heave_travel_m, self.heave_travel_m, 0.0),
            endless,
            (-self.cab_yaw_limit_rad, self.cab_yaw_limit_rad, 0.0),
            endless,
        ];
        std::array::from_fn(|j| CoordinateLimits {
            lo: travel[j].0,
            hi: travel[j].1,
            neutral: travel[j].2,
            velocity: self.joint_velocity[j],
            acceleration: self.joint_acceleration[j],
        })
    }

    /// The pose the joints put the cab in, its angles moved by whole turns to be continuous
    /// with `previous` (the arm and the endless gimbals turn without end).
    pub fn pose_from_joints(&self, joints: &JointPositions, previous: &Dof6) -> Dof6 {
        let [central, radius, heave, roll, yaw, pitch] = *joints;
        let orientation =
            euler_from_matrix(&(z_rotation(central) * cab_from_gimbals(roll, yaw, pitch)));
        [
            -radius * central.sin(),
            radius * central.cos() - self.neutral_radius_m,
            heave,
            nearest_turn(orientation[0], previous[3]),
            nearest_turn(orientation[1], previous[4]),
            nearest_turn(orientation[2], previous[5]),
        ]
    }

    /// The joints for a pose whose orientation is at hand as `attitude`.
    pub fn joints_at(&self, pose: &Dof6, attitude: &Attitude) -> JointPositions {
        let (along_x, along_y) = (pose[0], pose[1] + self.neutral_radius_m);
        let radius = along_x.hypot(along_y);
        let central_yaw = (-along_x).atan2(along_y);
        let arm = z_rotation(central_yaw);
        let cab = arm.transpose() * attitude.fixed_from_platform();
        let cab_yaw = (-cab[(0, 1)]).clamp(-1.0, 1.0).asin();
        let cab_roll = cab[(2, 1)].atan2(cab[(1, 1)]);
        let cab_pitch = cab[(0, 2)].atan2(cab[(0, 0)]);
        [central_yaw, radius, pose[2], cab_roll, cab_yaw, cab_pitch]
    }

    /// The slack of each limited joint: radial drive (m), heave drive (m), cab-yaw gimbal
    /// (rad); negative when one is out.
    fn slacks(&self, joints: &JointPositions) -> [f64; 3] {
        let radius = joints[1];
        [
            (radius - self.radius_min_m).min(self.radius_max_m - radius),
            self.heave_travel_m - joints[2].abs(),
            self.cab_yaw_limit_rad - joints[4].abs(),
        ]
    }

    /// How far the nearest limited joint is from the end of its travel, m (the cab-yaw gimbal's
    /// radians count as metres at `radius_min`); negative when one is out. The endless joints
    /// never limit.
    pub fn joint_slack_m(&self, joints: &JointPositions) -> f64 {
        let [radial, heave, cab_yaw] = self.slacks(joints);
        radial.min(heave).min(cab_yaw * self.radius_min_m)
    }
}

/// `Rz(ψ)`: the arm frame's axes in I.
pub fn z_rotation(angle_rad: f64) -> Matrix3<f64> {
    let (s, c) = angle_rad.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// `Rx(φ)·Rz(ψ)·Ry(θ)`: the cab relative to the arm for gimbal angles roll φ, yaw ψ, pitch θ.
pub fn cab_from_gimbals(roll_rad: f64, yaw_rad: f64, pitch_rad: f64) -> Matrix3<f64> {
    let (sf, cf) = roll_rad.sin_cos();
    let (st, ct) = pitch_rad.sin_cos();
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cf, -sf, 0.0, sf, cf);
    let ry = Matrix3::new(ct, 0.0, st, 0.0, 1.0, 0.0, -st, 0.0, ct);
    rx * z_rotation(yaw_rad) * ry
}

#[cfg(test)]
mod tests {
    use super::*;

    fn desdemona() -> Centrifuge {
        Centrifuge::new(
            &CentrifugeGeometry {
                neutral_radius_m: 3.0,
                radius_min_m: 1.0,
                radius_max_m: 4.0,
                heave_travel_m: 1.0,
                cab_yaw_limit_deg: 75.0,
            },
            &JointRateLimits {
                velocity: [155.0, 3.0, 2.0, 90.0, 160.0, 90.0],
                acceleration: [90.0, 10.0, 10.0, 180.0, 180.0, 180.0],
            },
        )
    }

    /// Joints → pose → joints is the identity (to 1e-12) away from the gimbal lock, for the arm
    /// anywhere round the circle and the cab yawed either way.
    #[test]
    fn joints_rebuild_the_pose() {
        let c = desdemona();
        let cases: [JointPositions; 4] = [
            [0.0, 3.0, 0.0, 0.0, 0.0, 0.0],
            [2.5, 1.5, -0.4, 0.3, -0.8, 0.2],
            [-2.9, 3.9, 0.9, -0.5, 1.2, -0.6],
            [1.0, 2.0, 0.1, 0.2, -1.4, 0.4],
        ];
        for joints in cases {
            let pose = c.pose_from_joints(&joints, &[0.0; 6]);
            let back = c.joints_at(&pose, &Attitude::new(&[pose[3], pose[4], pose[5]]));
            for (i, (b, j)) in back.iter().zip(&joints).enumerate() {
                assert!(
                    (b - j).abs() < 1e-12,
                    "joint {i}: {b} vs {j} for {joints:?}"
                );
            }
        }
    }

    /// Neutral is the arm at the neutral radius with every other joint at 0; the slack is the
    /// nearest end of the radial or heave travel.
    #[test]
    fn neutral_and_slack() {
        let c = desdemona();
        let neutral = c.joints_at(&[0.0; 6], &Attitude::neutral());
        assert_eq!(neutral, [0.0, 3.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            c.joint_slack_m(&neutral),
            1.0,
            "1 m to the 4 m end and to heave"
        );
        assert_eq!(c.joint_slack_m(&[0.0, 1.5, 0.2, 0.0, 0.0, 0.0]), 0.5);
        assert!(c.joint_slack_m(&[0.0, 4.2, 0.0, 0.0, 0.0, 0.0]) < 0.0);
        assert!(c.joint_slack_m(&[0.0, 3.0, -1.1, 0.0, 0.0, 0.0]) < 0.0);
        let near_lock = [0.0, 3.0, 0.0, 0.0, 80f64.to_radians(), 0.0];
        assert!(c.joint_slack_m(&near_lock) < 0.0, "cab yaw past 75 deg");
        // A quarter turn round the centre: 3 m left and 3 m back of neutral, still at 3 m.
        let quarter = c.joints_at(&[-3.0, -3.0, 0.0, 0.0, 0.0, 0.0], &Attitude::neutral());
        assert!((quarter[0] - std::f64::consts::FRAC_PI_2).abs() < 1e-15);
        assert!((quarter[1] - 3.0).abs() < 1e-15);
    }
}
