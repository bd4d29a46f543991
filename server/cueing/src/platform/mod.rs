//! Platforms: per-DOF limits, kinematics and the pilot-head offset (DESIGN.md §6).

pub mod stewart;

use crate::config::PlatformConfig;
use crate::dof::Dof6;
use crate::frames::Attitude;
use stewart::{Hexapod, LegLengths};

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

/// The kinematics of a platform.
#[derive(Debug, Clone, PartialEq)]
pub enum Kinematics {
    /// Six legs.
    Hexapod(Hexapod),
}

impl Kinematics {
    /// Actuator lengths for a pose.
    pub fn actuators(&self, pose: &Dof6) -> LegLengths {
        self.actuators_at(pose, &Attitude::new(&[pose[3], pose[4], pose[5]]))
    }

    /// Actuator lengths for a pose whose orientation is already at hand as `attitude`.
    pub fn actuators_at(&self, pose: &Dof6, attitude: &Attitude) -> LegLengths {
        match self {
            Kinematics::Hexapod(h) => h.leg_lengths_at(pose, attitude),
        }
    }

    /// True when the actuators can reach the pose.
    pub fn is_feasible(&self, actuators: &LegLengths) -> bool {
        self.stroke_slack_m(actuators) >= 0.0
    }

    /// How far the nearest actuator is from either end of its stroke, m (negative when one is
    /// out of stroke).
    pub fn stroke_slack_m(&self, actuators: &LegLengths) -> f64 {
        match self {
            Kinematics::Hexapod(h) => h.stroke_slack_m(actuators),
        }
    }

    /// An upper bound on how far any actuator's length can change while the DOFs move by at most
    /// `travel` (m, rad) each, m.
    pub fn joint_travel_bound_m(&self, travel: &Dof6) -> f64 {
        match self {
            Kinematics::Hexapod(h) => h.joint_travel_bound_m(travel),
        }
    }
}

/// A platform model built from a validated [`PlatformConfig`].
#[derive(Debug, Clone, PartialEq)]
pub struct Platform {
    /// Per-DOF limits.
    pub limits: Limits,
    /// Kinematics.
    pub kinematics: Kinematics,
    /// Pilot head relative to the motion reference point, platform axes, m.
    pub pilot_head_m: [f64; 3],
}

impl Platform {
    /// Builds the model.
    pub fn new(config: &PlatformConfig) -> Self {
        let (position, velocity, acceleration) = config.limits().si();
        let kinematics = match config {
            PlatformConfig::Hexapod(h) => Kinematics::Hexapod(Hexapod::new(&h.hexapod)),
        };
        Self {
            limits: Limits {
                position,
                velocity,
                acceleration,
            },
            kinematics,
            pilot_head_m: config.pilot_head_m(),
        }
    }
}
