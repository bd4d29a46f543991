//! `kind = "centrifuge"`: a centrifuge-type platform like Desdemona (Wentink, Bles, Hosman &
//! Mayrhofer 2005, sec. I): a central yaw arm, a radial and a heave drive, and a cab on three
//! gimbals. What each joint does is in [`crate::platform::centrifuge`].

use serde::{Deserialize, Serialize};

use super::{ConfigError, LimitsConfig, MotionConfig, check, check_all, validate_motion};

/// A centrifuge platform: the arm's geometry and its joints' limits. Unlike a hexapod's or a
/// gimbal platform's, a centrifuge's limits are its joints' (the arm, the drives, the gimbals):
/// the cab's pose is where they put it, and its per-DOF bounds ([`CentrifugeConfig::limits`])
/// follow from them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CentrifugeConfig {
    /// One-line description shown by `motion-server presets`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Pilot head relative to the motion reference point (the gimbals' centre), platform axes, m.
    #[serde(default)]
    pub pilot_head_m: [f64; 3],
    /// Active DOF, washout location, HF emulator, lead compensation; all optional.
    #[serde(default)]
    pub motion: MotionConfig,
    /// The arm.
    pub centrifuge: CentrifugeGeometry,
    /// The joints' speed and acceleration limits.
    pub joint_limits: JointRateLimits,
}

/// `[joint_limits]`: per joint, in joint order `[central_yaw, radius, heave, cab_roll, cab_yaw,
/// cab_pitch]`, the largest speed (deg/s for the arm and the gimbals, m/s for the drives) and
/// acceleration (deg/s², m/s²). The travel is the geometry's: the arm and the roll and pitch
/// gimbals turn without end, the radial and heave drives and the cab-yaw gimbal stop.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointRateLimits {
    /// Largest joint speeds: deg/s and m/s.
    pub velocity: [f64; 6],
    /// Largest joint accelerations: deg/s² and m/s².
    pub acceleration: [f64; 6],
}

/// Which of a centrifuge's joints are angles (deg in the config, rad in SI).
pub const ANGULAR_JOINTS: [bool; 6] = [true, false, false, true, true, true];

/// A pose rotation bound that stands for "turns without end", deg: 2,778 turns.
pub const ENDLESS_DEG: f64 = 1.0e6;

/// `[centrifuge]`: the arm, its radial drive and the heave drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CentrifugeGeometry {
    /// The radius of the cab at neutral, m: the centre of the arm is this far to the pilot's left.
    /// The spherical washout pulls the cab back to it (its base radius).
    pub neutral_radius_m: f64,
    /// Smallest radius the cab is commanded to, m (the axis itself, radius 0, is singular).
    pub radius_min_m: f64,
    /// Largest radius, m: the radial drive's travel.
    pub radius_max_m: f64,
    /// Heave drive travel about neutral, symmetric, m.
    pub heave_travel_m: f64,
    /// How far the cab-yaw (middle) gimbal may turn from the tangential, deg (< 90): at 90° the
    /// roll and pitch gimbals share an axis (the gimbal lock), where a small change of the cab's
    /// orientation needs an arbitrarily large turn of both.
    pub cab_yaw_limit_deg: f64,
}

impl JointRateLimits {
    /// `(velocity, acceleration)` per joint in SI (angles in rad).
    pub fn si(&self) -> ([f64; 6], [f64; 6]) {
        let to_si = |row: &[f64; 6]| -> [f64; 6] {
            std::array::from_fn(|i| {
                if ANGULAR_JOINTS[i] {
                    row[i].to_radians()
                } else {
                    row[i]
                }
            })
        };
        (to_si(&self.velocity), to_si(&self.acceleration))
    }
}

impl CentrifugeConfig {
    /// The cab pose's per-DOF bounds that the joints' limits imply (m and deg, as `[limits]`
    /// elsewhere): what the fidelity report normalises by and plots draw, never tighter than what
    /// the joints can do. Position: the arm's circle (`x` within `R_max`, `y` from `−(R_n + R_max)`
    /// to `R_max − R_n`) and the heave travel; rotations turn without end ([`ENDLESS_DEG`]).
    /// Speed: `R_max·ω + Ṙ` horizontally, `Ḣ` vertically, and the sum of the arm's and the
    /// gimbals' rates for any rotation. Acceleration: `R_max·(ω² + ω̇) + 2·Ṙ·ω + R̈`
    /// horizontally (centripetal, tangential, Coriolis, radial), `Ḧ`, and for rotations the sum
    /// of the joints' angular accelerations plus `(Σ ω)²/2`, which bounds the cross terms of a
    /// chain of rotations.
    pub fn limits(&self) -> LimitsConfig {
        let g = &self.centrifuge;
        let (v, a) = self.joint_limits.si();
        let rotation_rate: f64 = v[0] + v[3] + v[4] + v[5];
        let rotation_acceleration = a[0] + a[3] + a[4] + a[5] + 0.5 * rotation_rate * rotation_rate;
        let horizontal_speed = g.radius_max_m * v[0] + v[1];
        let horizontal_acceleration =
            g.radius_max_m * (v[0] * v[0] + a[0]) + 2.0 * v[1] * v[0] + a[1];
        let deg = f64::to_degrees;
        LimitsConfig {
            position: [
                g.radius_max_m,
                g.neutral_radius_m + g.radius_max_m,
                g.heave_travel_m,
                ENDLESS_DEG,
                ENDLESS_DEG,
                ENDLESS_DEG,
            ],
            velocity: [
                horizontal_speed,
                horizontal_speed,
                v[2],
                deg(rotation_rate),
                deg(rotation_rate),
                deg(rotation_rate),
            ],
            acceleration: [
                horizontal_acceleration,
                horizontal_acceleration,
                a[2],
                deg(rotation_acceleration),
                deg(rotation_acceleration),
                deg(rotation_acceleration),
            ],
        }
    }

    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        validate_motion(&self.motion, &self.pilot_head_m)?;
        check_all(
            "joint_limits.velocity",
            &self.joint_limits.velocity,
            |v| v > 0.0,
            "must be > 0",
        )?;
        check_all(
            "joint_limits.acceleration",
            &self.joint_limits.acceleration,
            |v| v > 0.0,
            "must be > 0",
        )?;
        let g = &self.centrifuge;
        check(
            "centrifuge.radius_min_m",
            None,
            g.radius_min_m,
            g.radius_min_m > 0.0,
            "must be > 0 (the central axis is singular)",
        )?;
        check(
            "centrifuge.radius_max_m",
            None,
            g.radius_max_m,
            g.radius_max_m > g.radius_min_m,
            "must be > centrifuge.radius_min_m",
        )?;
        check(
            "centrifuge.neutral_radius_m",
            None,
            g.neutral_radius_m,
            g.neutral_radius_m > g.radius_min_m && g.neutral_radius_m < g.radius_max_m,
            "must be strictly between centrifuge.radius_min_m and centrifuge.radius_max_m",
        )?;
        check(
            "centrifuge.heave_travel_m",
            None,
            g.heave_travel_m,
            g.heave_travel_m > 0.0,
            "must be > 0",
        )?;
        check(
            "centrifuge.cab_yaw_limit_deg",
            None,
            g.cab_yaw_limit_deg,
            g.cab_yaw_limit_deg > 0.0 && g.cab_yaw_limit_deg <= 85.0,
            "must be in (0, 85], clear of the gimbal lock at 90",
        )
    }
}
