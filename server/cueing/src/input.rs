//! Vehicle samples and their validation (step 1 of the pipeline, see the crate docs).
//!
//! A sample is refused — never fed to the filters — when a number is not finite, a magnitude is
//! out of its configured bound, or its time does not advance by a step inside
//! `[min_dt_s, max_dt_s]` from the previous received sample. A forward time jump is refused once:
//! the jumped sample becomes the new time reference, so the stream recovers on the next sample
//! instead of being refused forever. A sample refused for its values but with a good time also
//! moves the reference, so the next valid sample steps over one interval, not two. A backward
//! jump longer than `max_dt_s` (the simulator was reset) is likewise refused once and becomes the
//! reference; a small step back or a repeated time (a stale sample) and a non-finite time never
//! move it. Steps are compared with their bounds to a relative rounding tolerance of 1e-6. Every refusal names the field, the value and the bound.

use nalgebra::Vector3;

use crate::config::InputBounds;
use crate::frames::specific_force_at_rest;

/// One sample of the vehicle's motion at the pilot's head (vehicle body axes, SI).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VehicleSample {
    /// Simulation time, s.
    pub time_s: f64,
    /// Specific force `f = a − g`, body axes, m/s²; `(0, 0, −g)` at rest.
    pub specific_force: Vector3<f64>,
    /// Body angular velocity `(p, q, r)`, rad/s.
    pub angular_velocity: Vector3<f64>,
    /// Attitude `[roll, pitch, yaw]`, rad, if the simulator sends it.
    pub attitude: Option<[f64; 3]>,
    /// True while any gear carries weight.
    pub on_ground: bool,
    /// Ground speed, m/s.
    pub ground_speed_m_s: f64,
    /// Task error, in the task's unit, if the simulator sends it.
    pub task_error: Option<f64>,
}

impl VehicleSample {
    /// A vehicle at rest at `time_s`: `f = (0, 0, −g)`, no rotation.
    pub fn at_rest(time_s: f64) -> Self {
        Self {
            time_s,
            specific_force: specific_force_at_rest(),
            angular_velocity: Vector3::zeros(),
            attitude: None,
            on_ground: false,
            ground_speed_m_s: 0.0,
            task_error: None,
        }
    }
}

/// Why a sample was refused.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum RejectReason {
    /// A number is NaN or infinite.
    #[error("{field} = {value} is not finite")]
    NotFinite {
        /// The field, e.g. `specific_force.x`.
        field: &'static str,
        /// Its value.
        value: f64,
    },
    /// A magnitude exceeds its bound.
    #[error("|{field}| = {value} exceeds the bound {bound}")]
    OutOfBounds {
        /// The field, e.g. `specific_force`.
        field: &'static str,
        /// The magnitude.
        value: f64,
        /// The configured bound.
        bound: f64,
    },
    /// The time did not increase.
    #[error("time_s = {time_s} does not increase past the previous sample's {previous_s}")]
    TimeNotIncreasing {
        /// This sample's time, s.
        time_s: f64,
        /// The previous received sample's time, s.
        previous_s: f64,
    },
    /// The time step is shorter than the bound.
    #[error("time step {dt_s} s is shorter than the bound {bound_s} s")]
    StepTooShort {
        /// The step, s.
        dt_s: f64,
        /// The configured minimum, s.
        bound_s: f64,
    },
    /// A required field is absent (a wire message without it).
    #[error("{field} is missing")]
    Missing {
        /// The field, e.g. `specific_force`.
        field: &'static str,
    },
    /// The message could not be read as a vehicle state (a transport carrying raw bytes: not
    /// protobuf, another message, a payload marked with another schema).
    #[error("the message is not a motion.v1.VehicleState: {why}")]
    Unreadable {
        /// What is wrong with it.
        why: &'static str,
    },
    /// The time step is longer than the bound: a time jump, refused once.
    #[error("time step {dt_s} s is longer than the bound {bound_s} s (time jump)")]
    TimeJump {
        /// The step, s.
        dt_s: f64,
        /// The configured maximum, s.
        bound_s: f64,
    },
}

/// Steps are compared with their bounds to this relative tolerance: a step computed as the
/// difference of two time stamps carries their rounding (`0.8 − 0.7 = 0.10000000000000009`), and a
/// 10 Hz stream must not be refused as jumping, nor a 10 kHz one as too fast. Time stamps of a day
/// (1e5 s) at 0.1 ms steps still round to within 1e-7 of the step.
const BOUND_ROUNDING: f64 = 1e-6;

/// Checks samples against [`InputBounds`] and keeps the time reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Validator {
    bounds: InputBounds,
    previous_time_s: Option<f64>,
}

impl Validator {
    /// A validator with no time reference yet.
    pub fn new(bounds: InputBounds) -> Self {
        Self {
            bounds,
            previous_time_s: None,
        }
    }

    /// The time reference: the last received sample's time that moved it (see the module docs),
    /// `None` before any.
    pub fn reference_time_s(&self) -> Option<f64> {
        self.previous_time_s
    }

    /// Moves the time reference to `time_s` (a parking step the engine took on its own clock),
    /// so a later sample is stepped from there, and an earlier one refused.
    pub fn advance_to(&mut self, time_s: f64) {
        self.previous_time_s = Some(time_s);
    }

    /// True for a step inside `[min_dt_s, max_dt_s]`, to the same rounding tolerance as a
    /// sample's.
    pub fn accepts_step(&self, dt_s: f64) -> bool {
        dt_s >= self.bounds.min_dt_s * (1.0 - BOUND_ROUNDING)
            && dt_s <= self.bounds.max_dt_s * (1.0 + BOUND_ROUNDING)
    }

    /// Checks a sample. `Ok(None)` for the first sample (nothing to step from), `Ok(Some(dt))`
    /// for a valid sample with the step in s since the previous received one.
    pub fn check(&mut self, s: &VehicleSample) -> Result<Option<f64>, RejectReason> {
        finite("time_s", s.time_s)?;
        let dt = match self.previous_time_s {
            None => None,
            Some(previous_s) if s.time_s <= previous_s => {
                // A simulator reset (time back by more than a step) is a jump too: refused
                // once, then the new time is the reference. A small step back is a stale or
                // reordered sample and moves nothing.
                if previous_s - s.time_s > self.bounds.max_dt_s * (1.0 + BOUND_ROUNDING) {
                    self.previous_time_s = Some(s.time_s);
                }
                return Err(RejectReason::TimeNotIncreasing {
                    time_s: s.time_s,
                    previous_s,
                });
            }
            Some(previous_s) => Some(s.time_s - previous_s),
        };
        if let Some(dt_s) = dt
            && dt_s < self.bounds.min_dt_s * (1.0 - BOUND_ROUNDING)
        {
            return Err(RejectReason::StepTooShort {
                dt_s,
                bound_s: self.bounds.min_dt_s,
            });
        }
        // From here on the time is usable as the next reference, whatever the values say.
        self.previous_time_s = Some(s.time_s);
        if let Some(dt_s) = dt
            && dt_s > self.bounds.max_dt_s * (1.0 + BOUND_ROUNDING)
        {
            return Err(RejectReason::TimeJump {
                dt_s,
                bound_s: self.bounds.max_dt_s,
            });
        }
        finite_vector("specific_force", &s.specific_force)?;
        finite_vector("angular_velocity", &s.angular_velocity)?;
        if let Some([roll, pitch, yaw]) = s.attitude {
            finite("attitude.roll", roll)?;
            finite("attitude.pitch", pitch)?;
            finite("attitude.yaw", yaw)?;
        }
        finite("ground_speed", s.ground_speed_m_s)?;
        if let Some(e) = s.task_error {
            finite("task_error", e)?;
        }
        bounded(
            "specific_force",
            s.specific_force.norm(),
            self.bounds.max_specific_force,
        )?;
        bounded(
            "angular_velocity",
            s.angular_velocity.norm(),
            self.bounds.max_angular_velocity,
        )?;
        Ok(dt)
    }
}

fn finite(field: &'static str, value: f64) -> Result<(), RejectReason> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(RejectReason::NotFinite { field, value })
    }
}

fn finite_vector(field: &'static str, v: &Vector3<f64>) -> Result<(), RejectReason> {
    // Field names are static so a refusal allocates nothing.
    let names: [&'static str; 3] = match field {
        "specific_force" => ["specific_force.x", "specific_force.y", "specific_force.z"],
        _ => [
            "angular_velocity.x",
            "angular_velocity.y",
            "angular_velocity.z",
        ],
    };
    names
        .iter()
        .zip(v.iter())
        .try_for_each(|(name, &value)| finite(name, value))
}

fn bounded(field: &'static str, value: f64, bound: f64) -> Result<(), RejectReason> {
    if value <= bound {
        Ok(())
    } else {
        Err(RejectReason::OutOfBounds {
            field,
            value,
            bound,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(time_s: f64) -> VehicleSample {
        VehicleSample {
            time_s,
            specific_force: Vector3::new(0.0, 0.0, -9.81),
            angular_velocity: Vector3::zeros(),
            attitude: None,
            on_ground: false,
            ground_speed_m_s: 0.0,
            task_error: None,
        }
    }

    #[test]
    fn first_sample_has_no_step_then_steps_follow() {
        let mut v = Validator::new(InputBounds::default());
        assert_eq!(v.check(&at(1.0)), Ok(None));
        let dt = v.check(&at(1.005)).expect("valid").expect("has a step");
        assert!((dt - 0.005).abs() < 1e-12);
    }

    #[test]
    fn refusals_name_field_value_and_bound() {
        let mut v = Validator::new(InputBounds::default());
        v.check(&at(0.0)).expect("first");
        let mut s = at(0.01);
        s.specific_force.y = f64::NAN;
        let err = v.check(&s).expect_err("NaN");
        assert!(matches!(
            err,
            RejectReason::NotFinite {
                field: "specific_force.y",
                ..
            }
        ));
        assert_eq!(err.to_string(), "specific_force.y = NaN is not finite");
        let mut s = at(0.02);
        s.angular_velocity.z = 11.0;
        assert_eq!(
            v.check(&s).expect_err("too fast").to_string(),
            "|angular_velocity| = 11 exceeds the bound 10"
        );
        assert_eq!(
            v.check(&at(0.02)).expect_err("repeat"),
            RejectReason::TimeNotIncreasing {
                time_s: 0.02,
                previous_s: 0.02
            }
        );
        assert!(matches!(
            v.check(&at(0.01)),
            Err(RejectReason::TimeNotIncreasing { .. })
        ));
        assert!(matches!(
            v.check(&at(0.02005)),
            Err(RejectReason::StepTooShort { .. })
        ));
        let mut s = at(f64::INFINITY);
        s.time_s = f64::INFINITY;
        assert!(matches!(
            v.check(&s),
            Err(RejectReason::NotFinite {
                field: "time_s",
                ..
            })
        ));
    }

    #[test]
    fn a_time_jump_is_refused_once_not_forever() {
        let mut v = Validator::new(InputBounds::default());
        v.check(&at(0.0)).expect("first");
        assert!(matches!(
            v.check(&at(5.0)),
            Err(RejectReason::TimeJump { .. })
        ));
        assert!(v.check(&at(5.01)).expect("recovers").is_some());
    }

    #[test]
    fn steps_at_the_bounds_are_not_refused_for_rounding() {
        // 10 Hz: 0.8 − 0.7 = 0.10000000000000009 is the 100 ms bound, not a jump.
        let mut v = Validator::new(InputBounds::default());
        for k in 0..200 {
            assert!(v.check(&at(f64::from(k) * 0.1)).is_ok(), "10 Hz sample {k}");
        }
        // 10 kHz: steps of 1e-4 that round a little short are the 0.1 ms bound, not too short.
        let mut v = Validator::new(InputBounds::default());
        for k in 0..20_000 {
            assert!(
                v.check(&at(f64::from(k) * 1e-4)).is_ok(),
                "10 kHz sample {k}"
            );
        }
    }

    #[test]
    fn a_simulator_reset_is_refused_once_then_followed() {
        let mut v = Validator::new(InputBounds::default());
        v.check(&at(100.0)).expect("first");
        v.check(&at(100.01)).expect("valid");
        // A stale sample slightly in the past is refused and changes nothing.
        assert!(matches!(
            v.check(&at(100.005)),
            Err(RejectReason::TimeNotIncreasing { .. })
        ));
        assert!(v.check(&at(100.02)).expect("continues").is_some());
        // The simulator restarts at 0: refused once, then its new clock is followed.
        assert!(matches!(
            v.check(&at(0.0)),
            Err(RejectReason::TimeNotIncreasing { .. })
        ));
        let dt = v
            .check(&at(0.01))
            .expect("follows the new clock")
            .expect("a step");
        assert!((dt - 0.01).abs() < 1e-12);
    }
}
