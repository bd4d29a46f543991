//! An independent judge of a command stream: what the servos are asked to do, checked from the
//! commands alone (time, pose, joints, servo pose) against the platform's declared limits — not
//! the envelope's own bookkeeping, nor the velocity and acceleration fields reported beside them.
//!
//! A stream starts at rest at neutral: its first command at the neutral pose, and before it a
//! rest segment as long as the first step. Consecutive commands `k−1, k` with
//! `0 < h = t_k − t_(k−1) ≤ max_step` are a step: the limited coordinates `c` of each pose sent —
//! the pose, and the servo pose where the platform has lead compensation — must satisfy
//!
//! - `lo ≤ c ≤ hi` (by [`POSITION_TOLERANCE`]),
//! - `|Δc/h| ≤ v_max` and `|2·(w_k − w_(k−1))/(h_(k−1) + h_k)| ≤ a_max` (by [`RATE_TOLERANCE`]),
//!   the segment velocity and the second divided difference: no motion inside the limits passes
//!   through points that break them.
//!
//! Any other time difference — none or backward (a repeated command, a simulator reset), or
//! longer than the largest accepted step (a time jump) — is a break, across which the poses and
//! joints must not change at all; the motion is judged as if no time had passed.
//!
//! The limited coordinates are the pose's DOF on a hexapod. On a serial platform (a gimbal
//! platform, a centrifuge) they are the joints, angles by their shortest turn: for the stream
//! the joints are sent for (the servo pose with lead compensation, else the pose) the joints
//! sent themselves, which is what the servos get; for a commanded pose whose joints are not sent,
//! its inverse kinematics.
//!
//! And on every command: every number finite; the joints sent are the kinematics of what is sent
//! (the servo pose when the platform has lead compensation, else the pose) and inside their
//! travel (legs in stroke); a servo pose exactly when the platform has lead compensation.

use crate::dof::Dof6;
use crate::frames::{nearest_turn, wrapped};
use crate::platform::{JointPositions, Platform};

/// Relative tolerance on the speed and acceleration limits: the rounding of positions (angles
/// are judged within half a turn of the last command's, so an ulp is at most 4.4e-16) and of time
/// stamps (1e-13 s at an hour's) over the shortest accepted step (0.1 ms) stays below 1e-7 of any
/// limit; the envelope enforces these very differences on the coordinates it limits, which are
/// the ones judged (the joints sent, on a serial platform: not the pose's inverse kinematics,
/// which near a singularity adds rounding of its own).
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

/// The motion of one pose stream's limited coordinates.
#[derive(Debug, Clone, Default)]
struct Track {
    /// The last command's coordinates, angles in (−π, π].
    coordinates: Option<Dof6>,
    /// The last step's segment velocity per coordinate.
    velocity: Dof6,
    /// Peak `[position, velocity, acceleration]` use per coordinate, fractions of each limit.
    peak: [[f64; 3]; 6],
}

/// The judge of one stream.
#[derive(Debug, Clone)]
pub struct Audit {
    platform: Platform,
    max_step_s: f64,
    index: u64,
    /// Time, pose, servo pose and joints of the last command.
    last: Option<(f64, Dof6, Option<Dof6>, JointPositions)>,
    /// The last step's length (`None` at the start).
    step_s: Option<f64>,
    pose: Track,
    servo: Track,
}

impl Audit {
    /// A judge for commands of `platform`, whose largest accepted step is `max_step_s`.
    pub fn new(platform: &Platform, max_step_s: f64) -> Self {
        Self {
            platform: platform.clone(),
            max_step_s,
            index: 0,
            last: None,
            step_s: None,
            pose: Track::default(),
            servo: Track::default(),
        }
    }

    /// Commands judged so far.
    pub fn commands(&self) -> u64 {
        self.index
    }

    /// Peak use of each limit by the pose so far, per coordinate `[position, velocity,
    /// acceleration]`, as fractions of the limit.
    pub fn peak_use(&self) -> &[[f64; 3]; 6] {
        &self.pose.peak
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
        self.check_joints(c).map_err(fail)?;
        let servo = c.servo_pose.copied();
        let Some((t0, pose0, servo0, joints0)) = self.last else {
            for (what, pose) in [("pose", Some(c.pose)), ("servo pose", c.servo_pose)] {
                if let Some(pose) = pose {
                    self.at_neutral(pose)
                        .map_err(|e| fail(format!("the {what} starts {e}")))?;
                }
            }
            let (pose_joints, servo_joints) = self.joints_of_streams(c);
            self.pose.coordinates =
                Some(self.coordinates(c.pose, pose_joints, None).map_err(&fail)?);
            self.servo.coordinates = servo
                .map(|s| self.coordinates(&s, servo_joints, None))
                .transpose()
                .map_err(&fail)?;
            self.last = Some((c.time_s, *c.pose, servo, *c.joints));
            return Ok(());
        };
        let h = c.time_s - t0;
        if h <= 0.0 || h > self.max_step_s * (1.0 + RATE_TOLERANCE) {
            if (*c.pose, servo, *c.joints) != (pose0, servo0, joints0) {
                return Err(fail(format!(
                    "moved across a break of {h} s (no step in (0, {}] s): pose {pose0:?} → {:?}",
                    self.max_step_s, c.pose
                )));
            }
            self.last = Some((c.time_s, pose0, servo0, joints0));
            return Ok(());
        }
        let step_before = self.step_s.unwrap_or(h);
        let (pose_joints, servo_joints) = self.joints_of_streams(c);
        let mut pose = std::mem::take(&mut self.pose);
        self.judge(&mut pose, c.pose, pose_joints, h, step_before)
            .map_err(|e| fail(e.to_string()))?;
        self.pose = pose;
        if let Some(s) = &servo {
            let mut track = std::mem::take(&mut self.servo);
            self.judge(&mut track, s, servo_joints, h, step_before)
                .map_err(|e| fail(format!("servo pose: {e}")))?;
            self.servo = track;
        }
        self.step_s = Some(h);
        self.last = Some((c.time_s, *c.pose, servo, *c.joints));
        Ok(())
    }

    /// On a serial platform, the joints sent as the limited coordinates of the stream they belong
    /// to: `(pose's, servo pose's)` — the servo pose's with lead compensation, else the pose's.
    /// On a hexapod the limited coordinates are the pose's own DOF, so neither.
    fn joints_of_streams<'c>(
        &self,
        c: &Sent<'c>,
    ) -> (Option<&'c JointPositions>, Option<&'c JointPositions>) {
        match (self.platform.kinematics.limits_joints(), c.servo_pose) {
            (false, _) => (None, None),
            (true, None) => (Some(c.joints), None),
            (true, Some(_)) => (None, Some(c.joints)),
        }
    }

    /// The limited coordinates of a stream, angles by their shortest turn from `previous` (if
    /// any), checked against their travel: the joints sent where given (a serial platform's
    /// joints are what its servos get, bit for bit what the envelope limited), else those of
    /// `pose` — its DOF on a hexapod, its inverse kinematics on a serial platform whose joints
    /// follow the servo pose. The inverse kinematics is judged only there because it can lose
    /// digits: near an Euler angle's singularity (a centrifuge's cab pitched 90°) a pose's
    /// rounding of 1e-16 becomes joint errors of 1e-14 rad, which over a 0.1 ms step are
    /// accelerations of 1e-6 of a limit — noise in the pose, not motion of a servo.
    fn coordinates(
        &self,
        pose: &Dof6,
        joints: Option<&JointPositions>,
        previous: Option<&Dof6>,
    ) -> Result<Dof6, String> {
        let k = &self.platform.kinematics;
        let previous = previous.unwrap_or(&[0.0; 6]);
        let continuous = match joints {
            Some(joints) => {
                let angular = k.angular_joints();
                std::array::from_fn(|j| {
                    if angular[j] {
                        nearest_turn(joints[j], previous[j])
                    } else {
                        joints[j]
                    }
                })
            }
            None => k.coordinates_of(pose, previous),
        };
        for (i, (value, l)) in continuous
            .iter()
            .zip(&self.platform.coordinates)
            .enumerate()
        {
            if *value < l.lo - POSITION_TOLERANCE || *value > l.hi + POSITION_TOLERANCE {
                return Err(format!(
                    "{} = {value} is outside its travel [{}, {}]",
                    k.coordinate_names()[i],
                    l.lo,
                    l.hi
                ));
            }
        }
        Ok(continuous)
    }

    /// A stream's first pose must be neutral (by whole turns for an endless joint).
    fn at_neutral(&self, pose: &Dof6) -> Result<(), String> {
        let coordinates = self.coordinates(pose, None, None)?;
        let angular = self.platform.kinematics.angular_joints();
        for (i, (c, l)) in coordinates
            .iter()
            .zip(&self.platform.coordinates)
            .enumerate()
        {
            let off = if angular[i] {
                wrapped(c - l.neutral)
            } else {
                c - l.neutral
            };
            if off.abs() > POSITION_TOLERANCE {
                return Err(format!(
                    "away from neutral: {} = {c}, neutral {}",
                    self.platform.kinematics.coordinate_names()[i],
                    l.neutral
                ));
            }
        }
        Ok(())
    }

    /// One step of `h` of a pose stream, after a step of `step_before`.
    fn judge(
        &self,
        track: &mut Track,
        pose: &Dof6,
        joints: Option<&JointPositions>,
        h: f64,
        step_before: f64,
    ) -> Result<(), String> {
        let previous = track.coordinates.unwrap_or([0.0; 6]);
        let continuous = self.coordinates(pose, joints, Some(&previous))?;
        let half_span = 0.5 * (step_before + h);
        let k = &self.platform.kinematics;
        let angular = k.angular_joints();
        for (i, l) in self.platform.coordinates.iter().enumerate() {
            let w = (continuous[i] - previous[i]) / h;
            let a = (w - track.velocity[i]) / half_span;
            let name = k.coordinate_names()[i];
            if w.abs() > l.velocity * (1.0 + RATE_TOLERANCE) {
                return Err(format!(
                    "{name} moves at {w} over {h} s, beyond its speed limit {}",
                    l.velocity
                ));
            }
            if a.abs() > l.acceleration * (1.0 + RATE_TOLERANCE) {
                return Err(format!(
                    "{name} accelerates at {a} (second difference over {h} s after \
                     {step_before} s), beyond its limit {}",
                    l.acceleration
                ));
            }
            track.velocity[i] = w;
            let peak = &mut track.peak[i];
            peak[1] = peak[1].max(w.abs() / l.velocity);
            peak[2] = peak[2].max(a.abs() / l.acceleration);
            if !l.is_endless() {
                let from_neutral = continuous[i] - l.neutral;
                let share = if from_neutral >= 0.0 {
                    from_neutral / (l.hi - l.neutral)
                } else {
                    -from_neutral / (l.neutral - l.lo)
                };
                peak[0] = peak[0].max(share);
            }
        }
        track.coordinates = Some(std::array::from_fn(|i| {
            if angular[i] {
                wrapped(continuous[i])
            } else {
                continuous[i]
            }
        }));
        Ok(())
    }

    /// The joints sent are the kinematics of what is sent, inside their travel; a servo pose
    /// exactly when the platform has lead compensation.
    fn check_joints(&self, c: &Sent<'_>) -> Result<(), String> {
        let p = &self.platform;
        match (c.servo_pose.is_some(), p.lead_compensation.is_some()) {
            (true, false) => {
                return Err("a servo pose on a platform without lead compensation".into());
            }
            (false, true) => {
                return Err("no servo pose on a platform with lead compensation".into());
            }
            _ => {}
        }
        let sent = c.servo_pose.unwrap_or(c.pose);
        let expected = p.kinematics.joints(sent);
        let angular = p.kinematics.angular_joints();
        for j in 0..6 {
            let mut difference = c.joints[j] - expected[j];
            if angular[j] {
                difference = wrapped(difference);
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
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PlatformConfig;
    use crate::presets::{PresetKind, find};

    fn platform(name: &str, edit: Option<(&str, &str)>) -> Platform {
        let mut text = find(PresetKind::Platform, name)
            .expect("preset")
            .toml
            .to_owned();
        if let Some((from, to)) = edit {
            text = text.replace(from, to);
        }
        Platform::new(&PlatformConfig::from_toml(&text).expect("valid"))
    }

    fn judge(
        audit: &mut Audit,
        p: &Platform,
        t: f64,
        pose: &Dof6,
        servo: Option<&Dof6>,
    ) -> Result<(), Violation> {
        let joints = p.kinematics.joints(servo.unwrap_or(pose));
        audit.check(&Sent {
            time_s: t,
            pose,
            joints: &joints,
            servo_pose: servo,
        })
    }

    /// A smooth surge inside the limits passes; the same with one position moved by a millimetre
    /// (a hidden jump), a first command away from neutral, or a pose moved across a break does
    /// not.
    #[test]
    fn the_audit_passes_smooth_motion_and_catches_jumps() {
        let p = platform("stewart-utias", None);
        let surge = |t: f64| [0.1 * (1.0 - (2.0 * t).cos()), 0.0, 0.0, 0.0, 0.0, 0.0];
        let mut audit = Audit::new(&p, 0.1);
        for k in 0..500 {
            let t = f64::from(k) * 0.01;
            judge(&mut audit, &p, t, &surge(t), None).expect("smooth");
        }
        let mut audit = Audit::new(&p, 0.1);
        let jumped = (0..500).find_map(|k| {
            let t = f64::from(k) * 0.01;
            let mut pose = surge(t);
            if k == 300 {
                pose[0] += 1e-3;
            }
            judge(&mut audit, &p, t, &pose, None).err()
        });
        assert!(jumped.is_some_and(|v| v.index == 300 && v.what.contains("accelerates")));
        let mut audit = Audit::new(&p, 0.1);
        let away = judge(&mut audit, &p, 0.0, &[0.6, 0.0, 0.0, 0.0, 0.0, 0.0], None);
        assert!(away.is_err_and(|v| v.what.contains("away from neutral")));
        let mut audit = Audit::new(&p, 0.1);
        judge(&mut audit, &p, 0.0, &[0.0; 6], None).expect("neutral");
        let across = judge(&mut audit, &p, 5.0, &surge(0.01), None);
        assert!(across.is_err_and(|v| v.what.contains("break")));
    }

    /// With lead compensation the servo pose is judged like the pose: a pose at rest with a servo
    /// pose swinging ±0.13 m every 0.1 ms (legs asked for a kilometre a second) does not pass.
    #[test]
    fn the_servo_pose_is_judged_too() {
        let p = platform(
            "stewart-utias",
            Some((
                "[hexapod]",
                "[motion.lead_compensation]\na1_s = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]\n\
                 a2_s2 = [0.005, 0.005, 0.005, 0.005, 0.005, 0.005]\n\n[hexapod]",
            )),
        );
        let mut audit = Audit::new(&p, 0.1);
        judge(&mut audit, &p, 0.0, &[0.0; 6], Some(&[0.0; 6])).expect("neutral");
        let swing = [0.129, 0.0, 0.0, 0.0, 0.0, 0.0];
        let caught = judge(&mut audit, &p, 1e-4, &[0.0; 6], Some(&swing));
        assert!(caught.is_err_and(|v| v.what.starts_with("servo pose:")));
        let missing = judge(&mut Audit::new(&p, 0.1), &p, 0.0, &[0.0; 6], None);
        assert!(missing.is_err_and(|v| v.what.contains("no servo pose")));
    }

    /// The centrifuge's arm far along a G-load orbit — 9000 turns at 2.6 rad/s, over six hours —
    /// judged for a second of 0.1 ms steps: no false alarm, since its angles are judged within
    /// half a turn of the last command's, not as the thousands of radians they add up to.
    #[test]
    fn an_arm_that_has_turned_for_hours_is_judged_without_rounding_alarms() {
        let p = platform("desdemona", None);
        let Kinematics::Centrifuge(c) = &p.kinematics else {
            panic!("a centrifuge");
        };
        let omega = 2.6;
        let start = 9000.0 * std::f64::consts::TAU / omega;
        let pose_at = |t: f64| c.pose_from_joints(&[omega * t, 3.0, 0.0, 0.0, 0.0, 0.0], &[0.0; 6]);
        // The judge's state as after the orbit so far: at the last command, at speed.
        let mut audit = Audit::new(&p, 0.1);
        let first = pose_at(start);
        audit.last = Some((start, first, None, p.kinematics.joints(&first)));
        audit.pose.coordinates = Some([wrapped(omega * start), 3.0, 0.0, 0.0, 0.0, 0.0]);
        audit.pose.velocity = [omega, 0.0, 0.0, 0.0, 0.0, 0.0];
        audit.step_s = Some(1e-4);
        for k in 1..=10_000 {
            let t = start + f64::from(k) * 1e-4;
            judge(&mut audit, &p, t, &pose_at(t), None).expect("steady orbit");
        }
    }

    /// A centrifuge's cab pitching through 90° at its acceleration limit, 0.1 ms steps, its
    /// joints sent exactly as the envelope limits them: no false alarm. Near that singularity of
    /// the pose's Euler angles the joints the pose's inverse kinematics gives back are off by up
    /// to 1e-10 rad, which over these steps reads as more than the limit — the same stream with
    /// those joints sent is refused, so judging the pose's inverse kinematics would refuse this
    /// one. A step of a millimetre in the arm's radius is still caught.
    #[test]
    fn a_cab_pitched_through_ninety_degrees_is_judged_on_the_joints_sent() {
        let p = platform("desdemona", None);
        let Kinematics::Centrifuge(c) = &p.kinematics else {
            panic!("a centrifuge");
        };
        let a_max = p.coordinates[5].acceleration;
        let start_pitch = std::f64::consts::FRAC_PI_2 - 0.003;
        let joints_at = |t: f64| [0.0, 3.0, 0.0, 0.0, 0.0, start_pitch + 0.5 * a_max * t * t];
        let run = |inverse_kinematics: bool, jump_at: Option<u32>| -> Result<(), Violation> {
            let mut audit = Audit::new(&p, 0.1);
            let first = joints_at(0.0);
            let pose = c.pose_from_joints(&first, &[0.0; 6]);
            // The judge's state as at rest at the start pitch.
            audit.last = Some((0.0, pose, None, first));
            audit.pose.coordinates = Some(first);
            audit.step_s = Some(1e-4);
            let mut previous_pose = pose;
            for k in 1..=1_000 {
                let t = f64::from(k) * 1e-4;
                let mut joints = joints_at(t);
                if Some(k) == jump_at {
                    joints[1] += 1e-3;
                }
                let pose = c.pose_from_joints(&joints, &previous_pose);
                if inverse_kinematics {
                    joints = p.kinematics.coordinates_of(&pose, &joints);
                }
                audit.check(&Sent {
                    time_s: t,
                    pose: &pose,
                    joints: &joints,
                    servo_pose: None,
                })?;
                previous_pose = pose;
            }
            Ok(())
        };
        run(false, None).expect("a smooth pitch through 90 degrees");
        let noisy = run(true, None).expect_err("the inverse kinematics' rounding");
        assert!(noisy.what.contains("cab_pitch_rad accelerates"), "{noisy}");
        let caught = run(false, Some(500)).expect_err("a hidden jump");
        assert_eq!(caught.index, 499, "{caught}");
        assert!(caught.what.contains("radius_m"), "{caught}");
    }

    use crate::platform::Kinematics;
}
