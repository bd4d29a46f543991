//! The safety envelope: the last word on every command.
//!
//! It limits what the platform's actuators do: on a hexapod the pose's six DOF (each inside
//! its per-DOF limits) and, coupled, the six legs' stroke; on a serial platform — a gimbal
//! platform or a centrifuge — each joint inside its own travel, speed and acceleration, the pose
//! being where the joints put the cab. Each limited coordinate is an [`axis::Axis`], judged on its
//! positions alone, as a servo that follows them is: every new position keeps the segment
//! velocity and the second divided difference inside the limits and the coordinate able to stop
//! inside its travel, whatever the time steps (the axis module says why that is enough). So the
//! emitted sequence itself — not only the velocity and acceleration fields reported beside it —
//! stays inside the limits, at irregular steps as at regular ones, through the washout's own
//! output (passed through unchanged, bit for bit, while it is inside), through the limits when it
//! is not, and back.
//!
//! The hexapod's legs come last, with the same braking idea in leg space: a step is *allowed*
//! when, braking every DOF from it, no leg could leave its stroke
//! ([`crate::platform::stewart::Hexapod::can_brake`], direction-aware: a leg at the end of its
//! stroke may always move back). The bound is additive along a braking path, so braking from an
//! allowed step is allowed, and by induction from neutral at rest every command can brake. When
//! the per-DOF step is not allowed, it is blended toward the braking step by the largest allowed
//! fraction (bisection), which keeps every per-DOF limit (the allowed velocities of each axis
//! form an interval); then each DOF in turn — the one with the most time still to go to its
//! target first — takes as much more of its own step as the legs allow, so a DOF whose move
//! relieves the legs goes on while one that would press a leg further waits (one fraction for
//! all would stop them all, and a platform at the stroke with its washout asking the way back
//! would never move again), and the DOF that sets how long parking takes is served first. Only if even braking were refused (rounding at the boundary) does the
//! envelope fall back to the braking step itself while its legs are in their stroke, else to
//! stopping where the command is (a pose that was allowed) — a last resort no test reaches.
//!
//! Besides the washout's target, the envelope steers to two others: *coasting* (the target's
//! last motion carried on, for a state refused with a usable time) and *parking* (neutral, by
//! whole turns for a joint that turns without end). Either way the target is tracked with the same
//! law, so every command sequence — engage, active, refused states, parking — is judged alike.
//!
//! The velocity and acceleration reported with a command are the pose's own divided
//! differences (the last segment's velocity; the second difference at the previous point), so
//! what the cues and a lead compensation see is what the servos will do.

pub mod axis;

use crate::dof::Dof6;
use crate::frames::Attitude;
use crate::platform::{JointPositions, Kinematics, Platform};
use axis::{Axis, Move};

/// Bit flags of what the envelope limited in one step: bit `i` per limited coordinate (the
/// pose's DOF `x, y, z, roll, pitch, yaw` on a hexapod, the joints in the platform's order on a
/// serial platform), and [`LimitFlags::ACTUATOR_STROKE`] when the legs' stroke limited the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LimitFlags(pub u8);

impl LimitFlags {
    /// The legs' stroke limited the step: it was blended toward braking so the legs can stop.
    pub const ACTUATOR_STROKE: u8 = 1 << 6;

    /// True when nothing was limited.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// True when bit `bit` is set.
    pub fn contains(self, bit: u8) -> bool {
        self.0 & bit != 0
    }
}

/// Bisection steps when blending a refused step toward braking: λ to 2⁻²⁰ ≈ 1e-6.
const BLEND_BISECTION_STEPS: u32 = 20;

/// Bisection steps of each DOF's own share after the common blend: to 2⁻¹² ≈ 2.4e-4 of what is
/// left of its step (the common blend already took the bulk).
const DOF_BISECTION_STEPS: u32 = 12;

/// One step's command from the envelope.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Enveloped {
    /// Pose relative to neutral (m, rad).
    pub pose: Dof6,
    /// Its velocity over the last step (m/s, rad/s).
    pub velocity: Dof6,
    /// Its second divided difference at the previous command (m/s², rad/s²).
    pub acceleration: Dof6,
    /// Joint positions: a hexapod's leg lengths, a serial platform's joints.
    pub joints: JointPositions,
    /// The pose's orientation, its trigonometry done once for the kinematics and the cues.
    pub attitude: Attitude,
    /// What was limited.
    pub flags: LimitFlags,
    /// Per limited coordinate, `[position, velocity, acceleration]` as fractions of its limits.
    pub use_of_limits: [[f64; 3]; 6],
}

/// Envelope state for one platform.
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    axes: [Axis; 6],
    /// The last pose, its velocity and how long its step was (`None` at rest since the start).
    pose: Dof6,
    pose_velocity: Dof6,
    pose_step_s: Option<f64>,
}

impl Envelope {
    /// At neutral, at rest.
    pub fn new(platform: &Platform) -> Self {
        Self {
            axes: platform.coordinates.map(Axis::new),
            pose: [0.0; 6],
            pose_velocity: [0.0; 6],
            pose_step_s: None,
        }
    }

    /// One step of `dt_s` (> 0) toward the washout's desired pose.
    pub fn step(&mut self, desired_pose: &Dof6, dt_s: f64, platform: &Platform) -> Enveloped {
        let previous: Dof6 = std::array::from_fn(|i| self.axes[i].coasting_target(0.0));
        let desired = platform.kinematics.coordinates_of(desired_pose, &previous);
        self.step_toward(&desired, dt_s, platform)
    }

    /// One step of `dt_s` carrying on the target's last motion (a state was refused).
    pub fn coast(&mut self, dt_s: f64, platform: &Platform) -> Enveloped {
        let desired = std::array::from_fn(|i| self.axes[i].coasting_target(dt_s));
        self.step_toward(&desired, dt_s, platform)
    }

    /// One step of `dt_s` toward neutral.
    pub fn park(&mut self, dt_s: f64, platform: &Platform) -> Enveloped {
        let desired = std::array::from_fn(|i| self.axes[i].neutral_target());
        self.step_toward(&desired, dt_s, platform)
    }

    /// An upper bound on how long parking at steps of `dt_s` takes from any state the envelope
    /// allows (the slowest coordinate's [`Axis::parking_bound_s`]), s.
    pub fn parking_bound_s(&self, dt_s: f64) -> f64 {
        self.axes
            .iter()
            .map(|a| a.parking_bound_s(dt_s))
            .fold(0.0, f64::max)
    }

    /// True when every coordinate is at neutral and at rest.
    pub fn is_at_neutral(&self) -> bool {
        self.axes.iter().all(Axis::is_at_neutral)
    }

    fn step_toward(&mut self, desired: &Dof6, dt: f64, platform: &Platform) -> Enveloped {
        let mut flags = LimitFlags::default();
        let mut moves = [Move {
            position: 0.0,
            velocity: 0.0,
        }; 6];
        for (i, axis) in self.axes.iter().enumerate() {
            let (m, limited) = axis.track(desired[i], dt);
            moves[i] = m;
            if limited {
                flags.0 |= 1 << i;
            }
        }
        // The candidate's attitude, which is the command's unless the legs refuse it.
        let mut attitude = None;
        if let Kinematics::Hexapod(hexapod) = &platform.kinematics {
            let candidate = orientation(&moves);
            if self.legs_can_brake(hexapod, &moves, &candidate, dt) {
                attitude = Some(candidate);
            } else {
                flags.0 |= LimitFlags::ACTUATOR_STROKE;
                moves = self.blended_toward_braking(hexapod, platform, &moves, desired, dt);
            }
        }
        let mut use_of_limits = [[0.0; 3]; 6];
        for (i, axis) in self.axes.iter_mut().enumerate() {
            let c = axis.commit(&moves[i], desired[i], dt);
            use_of_limits[i] = axis.use_of_limits(c.acceleration);
        }
        let coordinates = moves.map(|m| m.position);
        let pose = platform.kinematics.pose_of(&coordinates, &self.pose);
        let velocity: Dof6 = std::array::from_fn(|i| (pose[i] - self.pose[i]) / dt);
        let half_span = 0.5 * (self.pose_step_s.unwrap_or(dt) + dt);
        let acceleration =
            std::array::from_fn(|i| (velocity[i] - self.pose_velocity[i]) / half_span);
        self.pose = pose;
        self.pose_velocity = velocity;
        self.pose_step_s = Some(dt);
        let attitude = attitude.unwrap_or_else(|| Attitude::new(&[pose[3], pose[4], pose[5]]));
        Enveloped {
            pose,
            velocity,
            acceleration,
            joints: platform
                .kinematics
                .joints_of(&coordinates, &pose, &attitude),
            attitude,
            flags,
            use_of_limits,
        }
    }

    /// [`Envelope::legs_can_brake`] of `moves`, its orientation worked out.
    fn can_take(
        &self,
        hexapod: &crate::platform::stewart::Hexapod,
        moves: &[Move; 6],
        dt: f64,
    ) -> bool {
        self.legs_can_brake(hexapod, moves, &orientation(moves), dt)
    }

    /// The DOFs, the one with the most time still to go to its target first (ties by index): the
    /// order in which they take what the legs let them, so the DOF that sets how long parking
    /// takes is not the one left waiting.
    fn longest_to_target_first(&self, desired: &Dof6) -> [usize; 6] {
        let time_to_go: [f64; 6] =
            std::array::from_fn(|i| self.axes[i].time_to_target_s(desired[i]));
        let mut order = [0, 1, 2, 3, 4, 5];
        order.sort_by(|&a, &b| time_to_go[b].total_cmp(&time_to_go[a]).then(a.cmp(&b)));
        order
    }

    /// True when braking every DOF from the step `moves`, whose pose's orientation is
    /// `attitude`, keeps every leg in its stroke.
    fn legs_can_brake(
        &self,
        hexapod: &crate::platform::stewart::Hexapod,
        moves: &[Move; 6],
        attitude: &Attitude,
        dt: f64,
    ) -> bool {
        let pose = moves.map(|m| m.position);
        let travel = std::array::from_fn(|i| self.axes[i].braking_travel(&moves[i], dt));
        hexapod.can_brake(&pose, attitude, &travel)
    }

    /// The refused step `candidate` toward `desired` blended toward braking by the largest
    /// allowed fraction, then each DOF's own share.
    fn blended_toward_braking(
        &self,
        hexapod: &crate::platform::stewart::Hexapod,
        platform: &Platform,
        candidate: &[Move; 6],
        desired: &Dof6,
        dt: f64,
    ) -> [Move; 6] {
        let braking: [Move; 6] = std::array::from_fn(|i| self.axes[i].braking(dt));
        let blend = |lambda: f64| -> [Move; 6] {
            std::array::from_fn(|i| {
                let (b, c) = (&braking[i], &candidate[i]);
                self.axes[i].moving_at(b.velocity + lambda * (c.velocity - b.velocity), dt)
            })
        };
        if !self.legs_can_brake(hexapod, &braking, &orientation(&braking), dt) {
            // Rounding at the boundary: brake while the legs are in their stroke, else stop.
            let pose = braking.map(|m| m.position);
            return if platform
                .kinematics
                .is_feasible(&platform.kinematics.joints(&pose))
            {
                braking
            } else {
                std::array::from_fn(|i| self.axes[i].moving_at(0.0, dt))
            };
        }
        let (mut allowed, mut refused) = (0.0_f64, 1.0_f64);
        for _ in 0..BLEND_BISECTION_STEPS {
            let mid = 0.5 * (allowed + refused);
            if self.can_take(hexapod, &blend(mid), dt) {
                allowed = mid;
            } else {
                refused = mid;
            }
        }
        let mut chosen = blend(allowed);
        for i in self.longest_to_target_first(desired) {
            let with = |share: f64| {
                let mut moves = chosen;
                let (b, c) = (&braking[i], &candidate[i]);
                moves[i] =
                    self.axes[i].moving_at(b.velocity + share * (c.velocity - b.velocity), dt);
                moves
            };
            if self.can_take(hexapod, &with(1.0), dt) {
                chosen = with(1.0);
                continue;
            }
            let (mut low, mut high) = (allowed, 1.0_f64);
            for _ in 0..DOF_BISECTION_STEPS {
                let mid = 0.5 * (low + high);
                if self.can_take(hexapod, &with(mid), dt) {
                    low = mid;
                } else {
                    high = mid;
                }
            }
            chosen = with(low);
        }
        chosen
    }
}

/// The orientation of the pose the moves end at.
fn orientation(moves: &[Move; 6]) -> Attitude {
    Attitude::new(&[moves[3].position, moves[4].position, moves[5].position])
}
