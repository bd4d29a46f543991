//! The engine: one session's cueing pipeline, one sample at a time.
//!
//! validate → ground regime ([`crate::ground`], when the washout has one) → washout (which
//! conditions its input) at its location, blended while engaging →
//! placement on the platform's active DOF ([`crate::placement`]) → envelope → kinematics →
//! simulated cues → fidelity. The first accepted sample only sets the clock: it is answered with
//! the neutral pose. `step` allocates nothing, reads no clock and no randomness, so the same
//! samples and configuration give bit-identical commands on every run.
//!
//! The commands form one time series, the one the servos follow, and every command in it is
//! judged by the envelope against the one before. A refused sample never reaches the washout:
//!
//! - refused for its values but with a usable time (the validator takes it as the new time
//!   reference), it is answered at that time by *coasting*: the envelope carries on the
//!   washout's last motion, inside the limits, so a bad sample does not stop the platform dead;
//! - refused for its time, or unreadable, it is answered by the command in force repeated — its
//!   pose, at its time, or at the new reference time after a time jump or a simulator reset,
//!   which the motion continues from as if no time had passed (a jump in simulation time is not
//!   one in the servos').
//!
//! Either way the answer is counted with its reason.

use crate::config::{ConfigError, CueingConfig, PlatformConfig};
use crate::cues::{CueModel, Cues};
use crate::dof::Dof6;
use crate::envelope::{Envelope, Enveloped, LimitFlags};
use crate::fidelity::{FidelityAccumulator, FidelityReport, Observation};
use crate::ground::GroundRegime;
use crate::input::{RejectReason, Validator, VehicleSample};
use crate::placement::Placement;
use crate::platform::JointPositions;
use crate::platform::Platform;
use crate::washout::{self, Washout};

/// One command: the platform's target for one sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// Time of the command: the sample's it answers (for a refused sample, the time reference
    /// the engine went on from), s.
    pub time_s: f64,
    /// Pose of the motion reference point relative to neutral (m, rad).
    pub pose: Dof6,
    /// Its velocity over the step to it, `(pose − previous pose)/dt` (m/s, rad/s).
    pub velocity: Dof6,
    /// Its acceleration: the second divided difference of the pose at the previous command
    /// (m/s², rad/s²).
    pub acceleration: Dof6,
    /// Joint positions in the platform's order and units ([`Kinematics::joint_names`]) of what
    /// is sent to the servos (`servo_pose` when the platform has lead compensation): leg lengths
    /// (m) of a hexapod, drives (m) and gimbals (rad) of a gimbal platform, arm angle (rad),
    /// radial and heave drives (m) and gimbals (rad) of a centrifuge.
    ///
    /// [`Kinematics::joint_names`]: crate::platform::Kinematics::joint_names
    pub joints: JointPositions,
    /// True when `joints` are leg lengths.
    pub joints_are_legs: bool,
    /// `pose` with the platform's lead compensation, for the servos; `None` when the platform has
    /// none.
    pub servo_pose: Option<Dof6>,
    /// Cues at the pilot head if the servos follow.
    pub cues: Cues,
    /// What the envelope limited (empty on a repeated command).
    pub flags: LimitFlags,
    /// Why the sample was refused; `None` when it was accepted.
    pub rejection: Option<RejectReason>,
}

/// How much of the washout's motion reaches the envelope while engaging: the washout's pose at
/// its washout point is scaled by `gain` before it is placed on the platform, so the blend
/// keeps the washout point where the washout puts it (a cab rotating about the pilot's head
/// keeps the head still while it engages).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blend {
    /// Scale on the desired pose, 0 (neutral) to 1 (all of it).
    pub gain: f64,
}

impl Blend {
    /// All of the washout's motion.
    pub const FULL: Blend = Blend { gain: 1.0 };

    /// A smooth engage ramp `½·(1 − cos(π·t/T))` over `engage_s` (T), at `elapsed_s` (t) after
    /// the first sample: zero slope at both ends, so engaging adds no acceleration step.
    pub fn engaging(elapsed_s: f64, engage_s: f64) -> Blend {
        if engage_s <= 0.0 || elapsed_s >= engage_s {
            return Blend::FULL;
        }
        let x = std::f64::consts::PI * elapsed_s.max(0.0) / engage_s;
        Blend {
            gain: 0.5 * (1.0 - x.cos()),
        }
    }

    fn apply(&self, pose: &Dof6) -> Dof6 {
        if *self == Blend::FULL {
            return *pose;
        }
        pose.map(|p| p * self.gain)
    }
}

/// A running cueing pipeline.
pub struct Engine {
    validator: Validator,
    washout: Box<dyn Washout>,
    ground: Option<GroundRegime>,
    placement: Placement,
    envelope: Envelope,
    /// The servo pose's own envelope, on a platform with lead compensation.
    servo_envelope: Option<Envelope>,
    platform: Platform,
    cue_model: CueModel,
    fidelity: FidelityAccumulator,
    last: Command,
}

impl Engine {
    /// Builds the pipeline at neutral; checks both configurations first.
    pub fn new(cueing: &CueingConfig, platform: &PlatformConfig) -> Result<Self, ConfigError> {
        cueing.validate()?;
        platform.validate()?;
        let placement = Placement::new(platform.motion(), platform.pilot_head_m());
        let platform = Platform::new(platform);
        let washout = washout::from_config(cueing, &platform)?;
        let ground = cueing
            .ground()
            .map(|(ground, scale)| GroundRegime::new(ground, scale, &platform));
        let cue_model = CueModel::new(platform.pilot_head_m, 0.0);
        let neutral = [0.0; 6];
        let envelope = Envelope::new(&platform);
        let servo_envelope = platform.lead_compensation.map(|_| Envelope::new(&platform));
        let last = Command {
            time_s: 0.0,
            pose: neutral,
            velocity: neutral,
            acceleration: neutral,
            joints: platform.kinematics.joints(&neutral),
            joints_are_legs: platform.kinematics.has_legs(),
            servo_pose: platform.lead_compensation.map(|_| neutral),
            cues: Cues::at_rest(0.0),
            flags: LimitFlags::default(),
            rejection: None,
        };
        Ok(Self {
            validator: Validator::new(cueing.input_bounds().clone()),
            washout,
            ground,
            placement,
            envelope,
            servo_envelope,
            fidelity: FidelityAccumulator::new(
                &platform.limits,
                platform.kinematics.coordinate_names(),
            ),
            platform,
            cue_model,
            last,
        })
    }

    /// Runs one sample through the pipeline.
    pub fn step(&mut self, sample: &VehicleSample) -> Command {
        self.step_blended(sample, Blend::FULL)
    }

    /// Refuses a sample that could not even be read (a wire message missing a field): counted and
    /// answered with the command in force repeated (module docs).
    pub fn refuse(&mut self, reason: RejectReason) -> Command {
        self.fidelity.reject(&reason);
        self.repeated(self.last.time_s, reason)
    }

    /// Runs one sample through the pipeline with the washout's pose scaled by `blend` before it
    /// is placed on the platform (engaging from neutral).
    pub fn step_blended(&mut self, sample: &VehicleSample, blend: Blend) -> Command {
        let reference = self.validator.reference_time_s();
        let dt = match self.validator.check(sample) {
            Ok(dt) => dt,
            Err(reason) => return self.refused(reference, reason),
        };
        let at_washout_point = self.placement.vehicle_at_washout_point(sample, dt);
        let command = match dt {
            None => {
                if let Some(ground) = &mut self.ground {
                    ground.start(sample);
                }
                self.cue_model.restart_at(sample.time_s);
                Command {
                    time_s: sample.time_s,
                    cues: Cues::at_rest(sample.time_s),
                    ..self.last
                }
            }
            Some(dt_s) => {
                let at_washout_point = match &mut self.ground {
                    Some(ground) => {
                        let input = ground.condition(&at_washout_point, dt_s);
                        self.washout.set_ground(&ground.weights());
                        ground.finish(self.washout.step(&input, dt_s))
                    }
                    None => self.washout.step(&at_washout_point, dt_s),
                };
                let desired = self
                    .placement
                    .reference_pose(&blend.apply(&at_washout_point));
                let e = self.envelope.step(&desired, dt_s, &self.platform);
                self.command(sample.time_s, dt_s, &e, None)
            }
        };
        self.fidelity.observe(&Observation {
            time_s: sample.time_s,
            dt_s: dt,
            vehicle_force: &sample.specific_force,
            vehicle_rate: &sample.angular_velocity,
            pose: &command.pose,
            flags: command.flags,
            task_error: sample.task_error,
        });
        self.last = command;
        command
    }

    /// The answer to a sample the validator refused, `reference` its time reference before.
    fn refused(&mut self, reference: Option<f64>, reason: RejectReason) -> Command {
        self.fidelity.reject(&reason);
        let now = self.validator.reference_time_s();
        let coasts = !matches!(
            reason,
            RejectReason::TimeJump { .. } | RejectReason::TimeNotIncreasing { .. }
        );
        match (reference, now) {
            (Some(before), Some(after)) if coasts && after > before => {
                let dt_s = after - before;
                let e = self.envelope.coast(dt_s, &self.platform);
                self.last = self.command(after, dt_s, &e, Some(reason));
                self.last
            }
            (_, Some(after)) => self.repeated(after, reason),
            (_, None) => self.repeated(self.last.time_s, reason),
        }
    }

    /// The command in force, at `time_s`, answering a refused sample.
    fn repeated(&mut self, time_s: f64, reason: RejectReason) -> Command {
        if time_s != self.last.time_s {
            self.cue_model.restart_at(time_s);
        }
        self.last.time_s = time_s;
        Command {
            flags: LimitFlags::default(),
            rejection: Some(reason),
            ..self.last
        }
    }

    /// The command for an envelope step of `dt_s` ending at `time_s`: the servo pose with the
    /// platform's lead compensation (its own envelope tracking eq. A.1's target, so it stays
    /// inside the limits), the joints of what is sent, the cues (those of the previous command's
    /// instant, which the fidelity report compares).
    fn command(
        &mut self,
        time_s: f64,
        dt_s: f64,
        e: &Enveloped,
        rejection: Option<RejectReason>,
    ) -> Command {
        let servo = match (
            &mut self.servo_envelope,
            self.platform
                .lead_target(&e.pose, &e.velocity, &e.acceleration),
        ) {
            (Some(envelope), Some(target)) => Some(envelope.step(&target, dt_s, &self.platform)),
            _ => None,
        };
        let joints = servo.as_ref().map_or(e.joints, |s| s.joints);
        let servo_pose = servo.map(|s| s.pose);
        self.fidelity.note_limits(&e.use_of_limits);
        let cues = self
            .cue_model
            .cues(time_s, &e.pose, &e.attitude, &e.velocity, &e.acceleration);
        self.fidelity.observe_cues(&cues);
        Command {
            time_s,
            pose: e.pose,
            velocity: e.velocity,
            acceleration: e.acceleration,
            joints,
            joints_are_legs: self.last.joints_are_legs,
            servo_pose,
            cues,
            flags: e.flags,
            rejection,
        }
    }

    /// One parking step ending at `time_s`: the envelope brings the platform back to neutral
    /// inside its limits, with no sample (the washout is not stepped and the fidelity report
    /// counts no sample). The step must be one a sample could make — `time_s` after the last
    /// command by a step the input bounds accept — or the command in force is repeated; a sample
    /// after parking is judged from the last parking step.
    pub fn park(&mut self, time_s: f64) -> Command {
        let dt_s = time_s - self.last.time_s;
        if !self.validator.accepts_step(dt_s) {
            return self.last;
        }
        self.validator.advance_to(time_s);
        let e = self.envelope.park(dt_s, &self.platform);
        self.last = self.command(time_s, dt_s, &e, None);
        self.last
    }

    /// An upper bound on how long parking at steps of `dt_s` takes from any state the envelope
    /// allows, s ([`Envelope::parking_bound_s`]).
    pub fn parking_bound_s(&self, dt_s: f64) -> f64 {
        // The servo pose parks after the pose at worst: its target is still once the pose is.
        let servo = self
            .servo_envelope
            .as_ref()
            .map_or(0.0, |s| s.parking_bound_s(dt_s));
        self.envelope.parking_bound_s(dt_s) + servo
    }

    /// True when the platform is at neutral and at rest (a joint that turns without end, by
    /// whole turns), and so is the servo pose where there is one.
    pub fn is_at_neutral(&self) -> bool {
        self.envelope.is_at_neutral()
            && self
                .servo_envelope
                .as_ref()
                .is_none_or(Envelope::is_at_neutral)
    }

    /// The last command that answered an accepted sample or a parking step.
    pub fn last_command(&self) -> &Command {
        &self.last
    }

    /// The fidelity report so far.
    pub fn report(&self) -> FidelityReport {
        FidelityReport {
            solver: self.washout.solver_stats(),
            ..self.fidelity.report()
        }
    }

    /// True while a ground regime is in force (`[ground]`, `on_ground` confirmed); false
    /// without one.
    pub fn on_ground(&self) -> bool {
        self.ground.as_ref().is_some_and(GroundRegime::on_ground)
    }

    /// The platform model.
    pub fn platform(&self) -> &Platform {
        &self.platform
    }
}
