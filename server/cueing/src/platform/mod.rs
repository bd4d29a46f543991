//! Platforms: per-DOF limits, kinematics and the pilot-head offset.

pub mod centrifuge;
pub mod gimbal;
pub mod stewart;

use crate::config::PlatformConfig;
use crate::dof::Dof6;
use crate::frames::{Attitude, nearest_turn, wrapped};
use centrifuge::Centrifuge;
use gimbal::Gimbal;
use stewart::Hexapod;

/// A platform's six joint positions in its own order and units ([`Kinematics::joint_names`]):
/// leg lengths (m) for a hexapod; drives (m) and gimbal angles (rad) for a gimbal platform;
/// arm angle (rad), radius and heave (m) and gimbal angles (rad) for a centrifuge.
pub type JointPositions = [f64; 6];

/// Hexapod joint names: leg lengths, m.
pub const LEG_NAMES: [&str; 6] = ["l1", "l2", "l3", "l4", "l5", "l6"];

/// Per-DOF limits in SI (m, m/s, m/s², rad, rad/s, rad/s²), symmetric about neutral.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Largest excursion from neutral.
    pub position: Dof6,
    /// Largest speed.
    pub velocity: Dof6,
    /// Largest acceleration.
    pub acceleration: Dof6,
}

/// The limits of one coordinate the envelope limits — a pose DOF of a hexapod, a joint of a
/// gimbal or centrifuge platform — in SI (m, rad): travel `[lo, hi]` (infinite for a joint that
/// turns without end) around `neutral`, and the largest speed and acceleration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CoordinateLimits {
    /// Lower end of the travel.
    pub lo: f64,
    /// Upper end of the travel.
    pub hi: f64,
    /// The coordinate at the neutral pose.
    pub neutral: f64,
    /// Largest speed.
    pub velocity: f64,
    /// Largest acceleration.
    pub acceleration: f64,
}

impl CoordinateLimits {
    /// True for a joint that turns without end (no travel limit).
    pub fn is_endless(&self) -> bool {
        self.lo == f64::NEG_INFINITY && self.hi == f64::INFINITY
    }
}

/// The kinematics of a platform.
#[derive(Debug, Clone, PartialEq)]
// One per engine, matched by reference each step: inline joint tables keep the step free of a
// pointer chase, and the size difference costs nothing.
#[allow(clippy::large_enum_variant)]
pub enum Kinematics {
    /// Six legs.
    Hexapod(Hexapod),
    /// Three drives and three gimbals.
    Gimbal(Gimbal),
    /// A central yaw arm, radial and heave drives, three gimbals.
    Centrifuge(Centrifuge),
}

impl Kinematics {
    /// Joint positions for a pose.
    pub fn joints(&self, pose: &Dof6) -> JointPositions {
        self.joints_at(pose, &Attitude::new(&[pose[3], pose[4], pose[5]]))
    }

    /// Joint positions for a pose whose orientation is already at hand as `attitude`.
    pub fn joints_at(&self, pose: &Dof6, attitude: &Attitude) -> JointPositions {
        match self {
            Kinematics::Hexapod(h) => h.leg_lengths_at(pose, attitude),
            Kinematics::Gimbal(_) => Gimbal::joints_at(pose, attitude),
            Kinematics::Centrifuge(c) => c.joints_at(pose, attitude),
        }
    }

    /// True when every joint is inside its travel.
    pub fn is_feasible(&self, joints: &JointPositions) -> bool {
        self.joint_slack(joints) >= 0.0
    }

    /// How far the nearest joint is from either end of its travel, in the joints' unit (m of
    /// leg stroke, rad of gimbal travel, m of a centrifuge's radial or heave drive or of its
    /// cab-yaw gimbal's travel at the smallest radius); negative when one is out.
    pub fn joint_slack(&self, joints: &JointPositions) -> f64 {
        match self {
            Kinematics::Hexapod(h) => h.stroke_slack_m(joints),
            Kinematics::Gimbal(g) => g.joint_slack_rad(joints),
            Kinematics::Centrifuge(c) => c.joint_slack_m(joints),
        }
    }

    /// True when the envelope limits the joints themselves (serial platforms: gimbal,
    /// centrifuge), false when it limits the pose and checks the legs (hexapod).
    pub fn limits_joints(&self) -> bool {
        !matches!(self, Kinematics::Hexapod(_))
    }

    /// Which joints are angles (rad), which the envelope keeps continuous across whole turns.
    pub fn angular_joints(&self) -> [bool; 6] {
        match self {
            Kinematics::Hexapod(_) => [false; 6],
            Kinematics::Gimbal(_) => [false, false, false, true, true, true],
            Kinematics::Centrifuge(_) => crate::config::ANGULAR_JOINTS,
        }
    }

    /// The limits of the coordinates the envelope limits: the pose's per-DOF `limits` on a
    /// hexapod, each joint's own on a serial platform.
    pub fn coordinate_limits(&self, limits: &Limits) -> [CoordinateLimits; 6] {
        match self {
            Kinematics::Hexapod(_) => std::array::from_fn(|i| CoordinateLimits {
                lo: -limits.position[i],
                hi: limits.position[i],
                neutral: 0.0,
                velocity: limits.velocity[i],
                acceleration: limits.acceleration[i],
            }),
            Kinematics::Gimbal(g) => g.coordinate_limits(limits),
            Kinematics::Centrifuge(c) => c.coordinate_limits(),
        }
    }

    /// The limited coordinates of a pose (the pose itself on a hexapod, its joints on a serial
    /// platform), angles moved by whole turns to be continuous with `previous`.
    pub fn coordinates_of(&self, pose: &Dof6, previous: &Dof6) -> Dof6 {
        if !self.limits_joints() {
            return *pose;
        }
        let joints = self.joints(pose);
        let angular = self.angular_joints();
        std::array::from_fn(|j| {
            if angular[j] {
                nearest_turn(joints[j], previous[j])
            } else {
                joints[j]
            }
        })
    }

    /// The pose the limited coordinates stand for, angles continuous with `previous`.
    pub fn pose_of(&self, coordinates: &Dof6, previous: &Dof6) -> Dof6 {
        match self {
            Kinematics::Hexapod(_) => *coordinates,
            Kinematics::Gimbal(_) => Gimbal::pose_from_joints(coordinates, previous),
            Kinematics::Centrifuge(c) => c.pose_from_joints(coordinates, previous),
        }
    }

    /// The joint positions sent with a command whose limited coordinates are `coordinates` and
    /// pose `pose`: a hexapod's leg lengths, a serial platform's joints with their angles in
    /// (−π, π].
    pub fn joints_of(
        &self,
        coordinates: &Dof6,
        pose: &Dof6,
        attitude: &Attitude,
    ) -> JointPositions {
        if !self.limits_joints() {
            return self.joints_at(pose, attitude);
        }
        let angular = self.angular_joints();
        std::array::from_fn(|j| {
            if angular[j] {
                wrapped(coordinates[j])
            } else {
                coordinates[j]
            }
        })
    }

    /// The joints' names, in order, with their unit: the CSV columns of a replay.
    pub fn joint_names(&self) -> &'static [&'static str; 6] {
        match self {
            Kinematics::Hexapod(_) => &LEG_NAMES,
            Kinematics::Gimbal(_) => &gimbal::JOINT_NAMES,
            Kinematics::Centrifuge(_) => &centrifuge::JOINT_NAMES,
        }
    }

    /// The names of the coordinates the envelope limits: the pose's DOF on a hexapod, the
    /// joints on a serial platform.
    pub fn coordinate_names(&self) -> &'static [&'static str; 6] {
        if self.limits_joints() {
            self.joint_names()
        } else {
            &crate::dof::DOF_NAMES
        }
    }

    /// True for leg lengths (the wire's `actuator_lengths_m`), false for other joints (the wire's
    /// `joint_positions`).
    pub fn has_legs(&self) -> bool {
        matches!(self, Kinematics::Hexapod(_))
    }
}

/// A platform model built from a validated [`PlatformConfig`].
#[derive(Debug, Clone, PartialEq)]
pub struct Platform {
    /// Per-DOF limits of the pose (on a centrifuge, the bounds its joints' limits imply).
    pub limits: Limits,
    /// The limits of what the envelope limits: the pose's DOF on a hexapod, the joints on a
    /// serial platform ([`Kinematics::coordinate_limits`]).
    pub coordinates: [CoordinateLimits; 6],
    /// Kinematics.
    pub kinematics: Kinematics,
    /// Pilot head relative to the motion reference point, platform axes, m.
    pub pilot_head_m: [f64; 3],
    /// Lead compensation `(a1 s, a2 s²)` per DOF, if any.
    pub lead_compensation: Option<(Dof6, Dof6)>,
}

impl Platform {
    /// Builds the model.
    pub fn new(config: &PlatformConfig) -> Self {
        let (position, velocity, acceleration) = config.limits().si();
        let kinematics = match config {
            PlatformConfig::Hexapod(h) => Kinematics::Hexapod(Hexapod::new(&h.hexapod)),
            PlatformConfig::Gimbal(g) => Kinematics::Gimbal(Gimbal::new(&g.gimbal)),
            PlatformConfig::Centrifuge(c) => {
                Kinematics::Centrifuge(Centrifuge::new(&c.centrifuge, &c.joint_limits))
            }
        };
        let limits = Limits {
            position,
            velocity,
            acceleration,
        };
        Self {
            coordinates: kinematics.coordinate_limits(&limits),
            limits,
            kinematics,
            pilot_head_m: config.pilot_head_m(),
            lead_compensation: config
                .motion()
                .lead_compensation
                .as_ref()
                .map(|l| (l.a1_s, l.a2_s2)),
        }
    }

    /// The servo command a commanded trajectory asks for: with lead compensation
    /// `y_c = a2·ÿ + a1·ẏ + y` per DOF (Schmidt & Conrad App. A, eq. A.1: the lead cancels the
    /// servo's lag so the cab follows `y`); `None` without it. Eq. A.1 is stated for the
    /// translational drives; on the rotations it applies to the Euler angles, which for a gimbal
    /// cab approximates a lead on the gimbal angles near neutral. The engine sends it through an
    /// envelope of its own, so what the servos get stays inside the limits too.
    pub fn lead_target(&self, pose: &Dof6, velocity: &Dof6, acceleration: &Dof6) -> Option<Dof6> {
        let (a1, a2) = self.lead_compensation.as_ref()?;
        Some(std::array::from_fn(|i| {
            pose[i] + a2[i] * acceleration[i] + a1[i] * velocity[i]
        }))
    }
}

/// A deterministic uniform generator on [−0.5, 0.5) for the kinematics' randomised tests (a
/// 64-bit LCG: no dependency, the same draws on every run).
#[cfg(test)]
pub(crate) fn test_uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::{PresetKind, find};

    /// Eq. A.1 per DOF on the Ames generator with a lead on the longitudinal drive.
    #[test]
    fn lead_compensation_adds_a2_acceleration_and_a1_velocity() {
        let text = find(PresetKind::Platform, "ames-aamg")
            .expect("preset")
            .toml
            .replace(
                "[gimbal]",
                "[motion.lead_compensation]\na1_s = [0.05, 0.0, 0.0, 0.0, 0.0, 0.0]\n\
             a2_s2 = [0.002, 0.0, 0.0, 0.0, 0.0, 0.0]\n\n[gimbal]",
            );
        let platform = Platform::new(&PlatformConfig::from_toml(&text).expect("valid"));
        let pose = [1.0, 0.5, 0.0, 0.1, 0.0, 0.0];
        let velocity = [2.0, 1.0, 0.0, 0.3, 0.0, 0.0];
        let acceleration = [1.5, 0.0, 0.0, 0.0, 0.0, 0.0];
        let target = platform
            .lead_target(&pose, &velocity, &acceleration)
            .expect("compensated");
        assert_eq!(target[0], 0.002 * 1.5 + 0.05 * 2.0 + 1.0);
        assert_eq!(&target[1..], &pose[1..], "no lead on the other DOF");
        let plain = Platform::new(
            &PlatformConfig::from_toml(
                find(PresetKind::Platform, "ames-aamg")
                    .expect("preset")
                    .toml,
            )
            .expect("valid"),
        );
        assert_eq!(plain.lead_target(&pose, &velocity, &acceleration), None);
    }
}
