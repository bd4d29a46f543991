//! An independent judge of a command stream: what the servos are asked to do, checked from the
//! commands alone (time, pose, joints, servo pose) against the platform's declared limits — not
//! the envelope's own bookkeeping, nor the velocity and acceleration fields reported beside them.
//!
//! Consecutive commands `k−1, k` with `0 < h = t_k − t_(k−1) ≤ max_step` are a step: the limited
//! coordinates `c` (the pose's DOF on a hexapod; the joints the pose stands for on a serial
//! platform, by inverse kinematics of the pose, angles by their shortest turn) must satisfy
//!
//! - `lo ≤ c ≤ hi` (by [`POSITION_TOLERANCE`]),
//! - `|Δc/h| ≤ v_max` and `|2·(w_k − w_(k−1))/(h_(k−1) + h_k)| ≤ a_max` (by [`RATE_TOLERANCE`]),
//!   the segment velocity and the second divided difference: no motion inside the limits passes
//!   through points that break them. The stream starts at rest: before its first command, a rest
//!   segment as long as the first step.
//!
//! Any other time difference — none or backward (a repeated command, a simulator reset), or
//! longer than the largest accepted step (a time jump) — is a break, across which the pose and
//! joints must not change at all; the motion is judged as if no time had passed.
//!
//! And on every command: every number finite; the joints sent are the kinematics of what is sent
//! (the servo pose when the platform has lead compensation, else the pose) and inside their
//! travel (legs in stroke); the servo pose inside the pose's position limits and no farther from
//! the pose than the lead could take it (`|a1|·v_max + |a2|·a_max` per DOF).

use crate::dof::Dof6;
use crate::platform::{JointPositions, Platform};

/// Relative tolerance on the speed and acceleration limits: the rounding of positions and
/// time stamps (1e-16 relative, 1e-13 s at an hour's time stamps) over the shortest accepted
/// step (0.1 ms) stays below 1e-7 of any limit; the envelope enforces these very differences.
pub const RATE_TOLERANCE: f64 = 1e-6;

/// Absolute tolerance on positions and on the joints' agreement with the pose, m or rad.
pub const POSITION_TOLERANCE: f64 = 1e-9;

/// A command that breaks a limit.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    /// Index of the command in the stream (from 0).
    pub index: u64,
    /// Its time, s.
    pub time_s: f64,
    /// What it broke, naming the coordinate, the value and the bound.
    pub what: String,
}

impl std::fmt::Display for Violation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "command {} at t = {} s: {}",
            self.index, self.time_s, self.what
        )
    }
}

/// One command as the servos get it.
#[derive(Debug, Clone, Copy)]
pub struct Sent<'a> {
    /// Its time, s.
    pub time_s: f64,
    /// The pose, m and rad.
    pub pose: &'a Dof6,
    /// The joints sent.
    pub joints: &'a JointPositions,
    /// The lead-compensated pose, if the platform has lead compensation.
    pub servo_pose: Option<&'a Dof6>,
}

/// The judge of one stream.
#[derive(Debug, Clone)]
pub struct Audit {
    platform: Platform,
    max_step_s: f64,
    index: u64,
    /// Time, pose, joints and limited coordinates of the last command.
    last: Option<(f64, Dof6, JointPositions, Dof6)>,
    /// The last step's segment velocity per coordinate and its length (`None` at the start).
    velocity: Dof6,
    step_s: Option<f64>,
    /// Peak `[position, velocity, acceleration]` use per coordinate, fractions of each limit.
    peak: [[f64; 3]; 6],
}

impl Audit {
    /// A judge for commands of `platform`, whose largest accepted step is `max_step_s`.
    pub fn new(platform: &Platform, max_step_s: f64) -> Self {
        Self {
            platform: platform.clone(),
            max_step_s,
            index: 0,
            last: None,
            velocity: [0.0; 6],
            step_s: None,
            peak: [[0.0; 3]; 6],
        }
    }

    /// Commands judged so far.
    pub fn commands(&self) -> u64 {
        self.index
    }

    /// Peak use of each limit so far, per coordinate `[position, velocity, acceleration]`, as
    /// fractions of the limit.
    pub fn peak_use(&self) -> &[[f64; 3]; 6] {
        &self.peak
    }

    /// Judges the next command.
    pub fn check(&mut self, c: &Sent<'_>) -> Result<(), Violation> {
        let index = self.index;
        self.index += 1;
        let fail = |what: String| Violation {
            index,
            time_s: c.time_s,
            what,
        };
        let numbers = c
            .pose
            .iter()
            .chain(c.joints)
            .chain(c.servo_pose.into_iter().flatten());
        if !c.time_s.is_finite() || numbers.clone().any(|v| !v.is_finite()) {
            return Err(fail(format!(
                "not finite: time {}, pose {:?}, joints {:?}, servo {:?}",
                c.time_s, c.pose, c.joints, c.servo_pose
            )));
        }
        self.check_joints_and_servo(c).map_err(fail)?;
        let k = &self.platform.kinematics;
        let previous_coordinates = self.last.map_or([0.0; 6], |l| l.3);
        let coordinates = k.coordinates_of(c.pose, &previous_coordinates);
        for (i, (value, l)) in coordinates
            .iter()
            .zip(&self.platform.coordinates)
            .enumerate()
        {
            if *value < l.lo - POSITION_TOLERANCE || *value > l.hi + POSITION_TOLERANCE {
                return Err(fail(format!(
                    "{} = {value} is outside its travel [{}, {}]",
                    k.coordinate_names()[i],
                    l.lo,
                    l.hi
                )));
            }
        }
        let Some((t0, pose0, joints0, coordinates0)) = self.last else {
            self.last = Some((c.time_s, *c.pose, *c.joints, coordinates));
            self.note_positions(&coordinates);
            return Ok(());
        };
        let h = c.time_s - t0;
        if h <= 0.0 || h > self.max_step_s * (1.0 + RATE_TOLERANCE) {
            if *c.pose != pose0 || *c.joints != joints0 {
                return Err(fail(format!(
                    "moved across a break of {h} s (no step in (0, {}] s): pose {pose0:?} → {:?}",
                    self.max_step_s, c.pose
                )));
            }
            self.last = Some((c.time_s, pose0, joints0, coordinates0));
            return Ok(());
        }
        let half_span = 0.5 * (self.step_s.unwrap_or(h) + h);
        for (i, l) in self.platform.coordinates.iter().enumerate() {
            let w = (coordinates[i] - coordinates0[i]) / h;
            let a = (w - self.velocity[i]) / half_span;
            let name = k.coordinate_names()[i];
            if w.abs() > l.velocity * (1.0 + RATE_TOLERANCE) {
                return Err(fail(format!(
                    "{name} moves at {w} over {h} s, beyond its speed limit {}",
                    l.velocity
                )));
            }
            if a.abs() > l.acceleration * (1.0 + RATE_TOLERANCE) {
                return Err(fail(format!(
                    "{name} accelerates at {a} (second difference over {h} s after {} s), \
                     beyond its limit {}",
                    self.step_s.unwrap_or(h),
                    l.acceleration
                )));
            }
            self.velocity[i] = w;
            self.peak[i][1] = self.peak[i][1].max(w.abs() / l.velocity);
            self.peak[i][2] = self.peak[i][2].max(a.abs() / l.acceleration);
        }
        self.step_s = Some(h);
        self.last = Some((c.time_s, *c.pose, *c.joints, coordinates));
        self.note_positions(&coordinates);
        Ok(())
    }

    fn note_positions(&mut self, coordinates: &Dof6) {
        for (i, l) in self.platform.coordinates.iter().enumerate() {
            if l.is_endless() {
                continue;
            }
            let from_neutral = coordinates[i] - l.neutral;
            let share = if from_neutral >= 0.0 {
                from_neutral / (l.hi - l.neutral)
            } else {
                -from_neutral / (l.neutral - l.lo)
            };
            self.peak[i][0] = self.peak[i][0].max(share);
        }
    }

    /// The joints sent are the kinematics of what is sent, inside their travel; the servo pose
    /// is inside the position limits and within the lead's reach of the pose.
    fn check_joints_and_servo(&self, c: &Sent<'_>) -> Result<(), String> {
        let p = &self.platform;
        let sent = c.servo_pose.unwrap_or(c.pose);
        let expected = p.kinematics.joints(sent);
        let angular = p.kinematics.angular_joints();
        for j in 0..6 {
            let mut difference = c.joints[j] - expected[j];
            if angular[j] {
                difference = crate::frames::wrapped(difference);
            }
            if difference.abs() > POSITION_TOLERANCE {
                return Err(format!(
                    "joint {} = {} is not the kinematics of the pose sent ({})",
                    p.kinematics.joint_names()[j],
                    c.joints[j],
                    expected[j]
                ));
            }
        }
        if !p.kinematics.is_feasible(c.joints) {
            return Err(format!("joints {:?} outside their travel", c.joints));
        }
        match (c.servo_pose, &p.lead_compensation) {
            (None, None) => Ok(()),
            (Some(_), None) => Err("a servo pose on a platform without lead compensation".into()),
            (None, Some(_)) => Err("no servo pose on a platform with lead compensation".into()),
            (Some(servo), Some((a1, a2))) => (0..6).try_for_each(|i| {
                let l = &p.limits;
                let reach = a1[i].abs() * l.velocity[i] + a2[i].abs() * l.acceleration[i];
                if servo[i].abs() > l.position[i] + POSITION_TOLERANCE
                    || (servo[i] - c.pose[i]).abs() > reach + POSITION_TOLERANCE
                {
                    Err(format!(
                        "servo pose[{i}] = {} (pose {}): outside ±{} or farther than the lead's \
                         {reach}",
                        servo[i], c.pose[i], l.position[i]
                    ))
                } else {
                    Ok(())
                }
            }),
        }
    }
}
