//! The fidelity report: how well the simulated cues match the vehicle's.
//!
//! Per channel (fx, fy, fz in m/s²; p, q, r in rad/s) over the accepted samples: RMS and maximum
//! absolute error of simulated against vehicle cue at the same instant (a sample's simulated cues
//! are known once the next command is, see [`crate::cues`]), and the time the error stays above the
//! perception threshold of Machado & Góes Table 1 (an error below it passes unnoticed). The
//! performance indicators of Pouliot, Nahon & Gosselin sec. 4.1: PI1 is the mean absolute cue
//! error and PI2 the mean absolute error of the cues' rate of change (first backward difference),
//! each channel normalised by the platform's limit — acceleration limit for forces, angular
//! velocity limit for rates — and the six channels averaged with equal weight. Also: use of each
//! DOF as a percentage of its position limit; per coordinate the envelope limits (the pose's DOF
//! on a hexapod, the joints on a serial platform) the fraction of samples it limited and the peak
//! use of its position, velocity and acceleration limits, over every command the envelope made
//! (refused samples coasting and parking included); counts of limited and refused samples (by
//! reason), and the task error's mean and standard deviation where the simulator sends one
//! (Schmidt & Conrad 1970, sec. 5.3).
//!
//! A sample is *limited* when the envelope shaped its command: a limit bound the step, or the
//! command was still closing the gap the limits had opened to the washout's output. The limited
//! fraction is how much of a run the washout's own output did not reach the platform as it was.
//!
//! Beside each channel's raw error the report gives the *perceived* error: the cue error through
//! the vestibular models of Machado & Góes eqs. 1–2 ([`crate::vestibular`]), its RMS, maximum
//! and time above the same Table 1 threshold, so an error the pilot's otoliths or canals do not
//! pass (a slow tilt, a sustained rotation) is not counted against the washout as if felt.
//!
//! Accumulating is allocation-free; only building the [`FidelityReport`] allocates.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::cues::Cues;
use crate::dof::{Dof, Dof6};
use crate::envelope::LimitFlags;
use crate::input::RejectReason;
use crate::platform::Limits;
use crate::vestibular::VestibularModel;
use crate::washout::mpc::SolverStats;

/// Channel names, in order.
pub const CHANNELS: [&str; 6] = ["fx", "fy", "fz", "p", "q", "r"];

/// Perception thresholds of Machado & Góes Table 1 per channel: surge, sway, heave specific force
/// (m/s²), then roll, pitch, yaw rate (3.0, 3.6, 2.6 deg/s, in rad/s).
pub const PERCEPTION_THRESHOLDS: [f64; 6] = [
    0.17,
    0.17,
    0.28,
    3.0 * std::f64::consts::PI / 180.0,
    3.6 * std::f64::consts::PI / 180.0,
    2.6 * std::f64::consts::PI / 180.0,
];

/// Refusal kinds, for counting without allocating.
const REJECT_KINDS: [&str; 7] = [
    "not_finite",
    "out_of_bounds",
    "time_not_increasing",
    "step_too_short",
    "time_jump",
    "missing",
    "unreadable",
];

fn reject_kind(reason: &RejectReason) -> usize {
    match reason {
        RejectReason::NotFinite { .. } => 0,
        RejectReason::OutOfBounds { .. } => 1,
        RejectReason::TimeNotIncreasing { .. } => 2,
        RejectReason::StepTooShort { .. } => 3,
        RejectReason::TimeJump { .. } => 4,
        RejectReason::Missing { .. } => 5,
        RejectReason::Unreadable { .. } => 6,
    }
}

/// Running sums of the report.
#[derive(Debug, Clone, PartialEq)]
pub struct FidelityAccumulator {
    /// 1 / the platform limit that normalises each channel.
    inverse_normalisation: [f64; 6],
    position_limits: Dof6,
    /// The limited coordinates' names.
    coordinates: &'static [&'static str; 6],
    /// Per coordinate, the peak `[position, velocity, acceleration]` use of its limits.
    peak_use: [[f64; 3]; 6],
    accepted: u64,
    /// Accepted samples compared with their simulated cues.
    compared: u64,
    rejected_by_kind: [u64; REJECT_KINDS.len()],
    limited: u64,
    limited_by_flag: [u64; 7],
    duration_s: f64,
    sum_squared_error: [f64; 6],
    max_abs_error: [f64; 6],
    time_above_threshold_s: [f64; 6],
    sum_normalised_error: [f64; 6],
    sum_normalised_rate_error: [f64; 6],
    rate_samples: u64,
    /// Time, vehicle and simulated cues of the previous compared sample.
    previous: Option<(f64, [f64; 6], [f64; 6])>,
    /// The last accepted sample, waiting for its simulated cues: time, step, vehicle cues.
    pending: Option<(f64, Option<f64>, [f64; 6])>,
    max_abs_pose: Dof6,
    task_error: Welford,
    vestibular: VestibularModel,
    perceived_sum_squared_error: [f64; 6],
    perceived_max_abs_error: [f64; 6],
    perceived_time_above_threshold_s: [f64; 6],
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Welford {
    count: u64,
    mean: f64,
    m2: f64,
}

impl Welford {
    fn push(&mut self, x: f64) {
        self.count += 1;
        let delta = x - self.mean;
        self.mean += delta / self.count as f64;
        self.m2 += delta * (x - self.mean);
    }
}

fn channels(force: &Vector3<f64>, rate: &Vector3<f64>) -> [f64; 6] {
    [force.x, force.y, force.z, rate.x, rate.y, rate.z]
}

/// One accepted sample as the report sees it.
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// The sample's time, s.
    pub time_s: f64,
    /// The step the engine advanced by, s (`None` for the first sample): the time this sample
    /// stands for in time-above-threshold and duration.
    pub dt_s: Option<f64>,
    /// Vehicle specific force, m/s².
    pub vehicle_force: &'a Vector3<f64>,
    /// Vehicle angular velocity, rad/s.
    pub vehicle_rate: &'a Vector3<f64>,
    /// Commanded pose.
    pub pose: &'a Dof6,
    /// What the envelope limited.
    pub flags: LimitFlags,
    /// The sample's task error, if any.
    pub task_error: Option<f64>,
}

impl FidelityAccumulator {
    /// Empty, normalised by `limits` (Pouliot sec. 4.1), with the limited coordinates named
    /// `coordinates`.
    pub fn new(limits: &Limits, coordinates: &'static [&'static str; 6]) -> Self {
        let a = limits.acceleration;
        let v = limits.velocity;
        Self {
            inverse_normalisation: [a[0], a[1], a[2], v[3], v[4], v[5]].map(f64::recip),
            position_limits: limits.position,
            coordinates,
            peak_use: [[0.0; 3]; 6],
            accepted: 0,
            compared: 0,
            rejected_by_kind: [0; REJECT_KINDS.len()],
            limited: 0,
            limited_by_flag: [0; 7],
            duration_s: 0.0,
            sum_squared_error: [0.0; 6],
            max_abs_error: [0.0; 6],
            time_above_threshold_s: [0.0; 6],
            sum_normalised_error: [0.0; 6],
            sum_normalised_rate_error: [0.0; 6],
            rate_samples: 0,
            previous: None,
            pending: None,
            max_abs_pose: [0.0; 6],
            task_error: Welford::default(),
            vestibular: VestibularModel::new(),
            perceived_sum_squared_error: [0.0; 6],
            perceived_max_abs_error: [0.0; 6],
            perceived_time_above_threshold_s: [0.0; 6],
        }
    }

    /// Notes one envelope step's use of the limits (per coordinate `[position, velocity,
    /// acceleration]` as fractions of each limit).
    pub fn note_limits(&mut self, use_of_limits: &[[f64; 3]; 6]) {
        for (peak, used) in self.peak_use.iter_mut().zip(use_of_limits) {
            for (p, u) in peak.iter_mut().zip(used) {
                *p = p.max(*u);
            }
        }
    }

    /// Counts a refused sample.
    pub fn reject(&mut self, reason: &RejectReason) {
        self.rejected_by_kind[reject_kind(reason)] += 1;
    }

    /// Adds an accepted sample and what its command did; its cues are compared once known
    /// ([`FidelityAccumulator::observe_cues`]).
    pub fn observe(&mut self, o: &Observation<'_>) {
        self.accepted += 1;
        self.duration_s += o.dt_s.unwrap_or(0.0);
        self.pending = Some((o.time_s, o.dt_s, channels(o.vehicle_force, o.vehicle_rate)));
        if !o.flags.is_empty() {
            self.limited += 1;
            for (bit, count) in self.limited_by_flag.iter_mut().enumerate() {
                if o.flags.contains(1 << bit) {
                    *count += 1;
                }
            }
        }
        for i in 0..6 {
            self.max_abs_pose[i] = self.max_abs_pose[i].max(o.pose[i].abs());
        }
        if let Some(e) = o.task_error {
            self.task_error.push(e);
        }
    }

    /// Compares simulated cues with the accepted sample of their instant, if there is one.
    pub fn observe_cues(&mut self, cues: &Cues) {
        let Some((time_s, dt_s, vehicle)) = self.pending else {
            return;
        };
        if cues.time_s != time_s {
            return;
        }
        self.pending = None;
        self.compared += 1;
        let simulated = channels(&cues.specific_force, &cues.angular_velocity);
        let dt = dt_s.unwrap_or(0.0);
        for k in 0..6 {
            let error = (simulated[k] - vehicle[k]).abs();
            self.sum_squared_error[k] += error * error;
            self.max_abs_error[k] = self.max_abs_error[k].max(error);
            if error > PERCEPTION_THRESHOLDS[k] {
                self.time_above_threshold_s[k] += dt;
            }
            self.sum_normalised_error[k] += error * self.inverse_normalisation[k];
        }
        // The first sample only starts the clock: the models are at rest and perceive nothing.
        if let Some(dt) = dt_s {
            let errors: [f64; 6] = std::array::from_fn(|k| simulated[k] - vehicle[k]);
            let perceived = self.vestibular.step(&errors, dt);
            for k in 0..6 {
                let error = perceived[k].abs();
                self.perceived_sum_squared_error[k] += error * error;
                self.perceived_max_abs_error[k] = self.perceived_max_abs_error[k].max(error);
                if error > PERCEPTION_THRESHOLDS[k] {
                    self.perceived_time_above_threshold_s[k] += dt;
                }
            }
        }
        // Backward differences span the compared samples, even across refused ones (not across a
        // simulator reset, where time went back).
        if let Some((prev_time, prev_vehicle, prev_simulated)) = self.previous
            && time_s > prev_time
        {
            let inverse_dt = (time_s - prev_time).recip();
            self.rate_samples += 1;
            for k in 0..6 {
                // |Δsimulated/Δt − Δvehicle/Δt|, first backward differences (Pouliot eqs. 10–11).
                let rate_error = ((simulated[k] - prev_simulated[k])
                    - (vehicle[k] - prev_vehicle[k]))
                    * inverse_dt;
                self.sum_normalised_rate_error[k] +=
                    rate_error.abs() * self.inverse_normalisation[k];
            }
        }
        self.previous = Some((time_s, vehicle, simulated));
    }

    /// The report so far.
    pub fn report(&self) -> FidelityReport {
        let n = self.compared.max(1) as f64;
        let accepted = self.accepted.max(1) as f64;
        let channels = (0..6)
            .map(|k| ChannelReport {
                channel: CHANNELS[k].to_owned(),
                rms_error: (self.sum_squared_error[k] / n).sqrt(),
                max_abs_error: self.max_abs_error[k],
                perception_threshold: PERCEPTION_THRESHOLDS[k],
                time_above_threshold_s: self.time_above_threshold_s[k],
                perceived_rms_error: (self.perceived_sum_squared_error[k] / n).sqrt(),
                perceived_max_abs_error: self.perceived_max_abs_error[k],
                perceived_time_above_threshold_s: self.perceived_time_above_threshold_s[k],
            })
            .collect();
        let pi1 = self.sum_normalised_error.iter().sum::<f64>() / (6.0 * n);
        let pi2 = self.sum_normalised_rate_error.iter().sum::<f64>()
            / (6.0 * self.rate_samples.max(1) as f64);
        let workspace = Dof::ALL
            .iter()
            .map(|d| DofUse {
                dof: d.name().to_owned(),
                max_abs: self.max_abs_pose[d.index()],
                percent_of_limit: 100.0 * self.max_abs_pose[d.index()]
                    / self.position_limits[d.index()],
            })
            .collect();
        let limits = (0..6)
            .map(|i| LimitUse {
                coordinate: self.coordinates[i].to_owned(),
                limited_samples: self.limited_by_flag[i],
                limited_fraction: self.limited_by_flag[i] as f64 / accepted,
                peak_position_percent: 100.0 * self.peak_use[i][0],
                peak_velocity_percent: 100.0 * self.peak_use[i][1],
                peak_acceleration_percent: 100.0 * self.peak_use[i][2],
            })
            .collect();
        let task_error = (self.task_error.count > 0).then(|| TaskErrorStats {
            samples: self.task_error.count,
            mean: self.task_error.mean,
            std_dev: if self.task_error.count > 1 {
                (self.task_error.m2 / (self.task_error.count - 1) as f64).sqrt()
            } else {
                0.0
            },
        });
        FidelityReport {
            samples: self.accepted + self.rejected_by_kind.iter().sum::<u64>(),
            accepted: self.accepted,
            rejected: self.rejected_by_kind.iter().sum(),
            rejected_by_reason: REJECT_KINDS
                .iter()
                .zip(self.rejected_by_kind)
                .map(|(kind, count)| ReasonCount {
                    reason: (*kind).to_owned(),
                    count,
                })
                .collect(),
            limited: self.limited,
            limited_fraction: self.limited as f64 / accepted,
            limited_by_actuator_stroke: self.limited_by_flag[6],
            duration_s: self.duration_s,
            pi1,
            pi2,
            channels,
            workspace,
            limits,
            task_error,
            solver: None,
        }
    }
}

/// The fidelity of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FidelityReport {
    /// Samples received.
    pub samples: u64,
    /// Samples that reached the filters.
    pub accepted: u64,
    /// Samples refused.
    pub rejected: u64,
    /// Refusals by reason.
    pub rejected_by_reason: Vec<ReasonCount>,
    /// Accepted samples on which the envelope limited anything (module docs).
    pub limited: u64,
    /// `limited` as a fraction of the accepted samples.
    #[serde(default)]
    pub limited_fraction: f64,
    /// Samples on which the actuators' stroke limited the step.
    pub limited_by_actuator_stroke: u64,
    /// Time covered by the accepted samples, s.
    pub duration_s: f64,
    /// Pouliot et al. PI1: mean absolute cue error, normalised by the platform limits.
    pub pi1: f64,
    /// Pouliot et al. PI2: mean absolute error of the cues' rate of change, normalised likewise
    /// (per second).
    pub pi2: f64,
    /// Per-channel errors.
    pub channels: Vec<ChannelReport>,
    /// Per-DOF use of the workspace.
    pub workspace: Vec<DofUse>,
    /// Per limited coordinate: how often the envelope limited it, and its peak use of each limit.
    #[serde(default)]
    pub limits: Vec<LimitUse>,
    /// Task error statistics, where the simulator sent task errors.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task_error: Option<TaskErrorStats>,
    /// How an optimising washout's solver fared (`algorithm = "mpc"`): solves, fallbacks to the
    /// last plan, iterations.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver: Option<SolverStats>,
}

impl FidelityReport {
    /// The perceived-cue error in one number: the root mean square over the channels of each
    /// channel's perceived RMS error divided by its perception threshold (1: an error at the
    /// threshold of perception on every channel). What `motion-server tune` minimises.
    pub fn perceived_score(&self) -> f64 {
        let n = self.channels.len().max(1) as f64;
        let squares: f64 = self
            .channels
            .iter()
            .map(|c| (c.perceived_rms_error / c.perception_threshold).powi(2))
            .sum();
        (squares / n).sqrt()
    }
}

/// One refusal reason and its count.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReasonCount {
    /// `not_finite`, `out_of_bounds`, `time_not_increasing`, `step_too_short`, `time_jump` or
    /// `missing`.
    pub reason: String,
    /// How many samples.
    pub count: u64,
}

/// Errors of one cue channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ChannelReport {
    /// `fx`, `fy`, `fz` (m/s²) or `p`, `q`, `r` (rad/s).
    pub channel: String,
    /// RMS of simulated − vehicle.
    pub rms_error: f64,
    /// Largest |simulated − vehicle|.
    pub max_abs_error: f64,
    /// Machado & Góes Table 1 threshold, same unit.
    pub perception_threshold: f64,
    /// Time the error was above the threshold, s.
    pub time_above_threshold_s: f64,
    /// RMS of the perceived error (the error through the vestibular model of this channel,
    /// Machado & Góes eqs. 1–2). Absent (0) in reports written before it existed.
    #[serde(default)]
    pub perceived_rms_error: f64,
    /// Largest |perceived error|.
    #[serde(default)]
    pub perceived_max_abs_error: f64,
    /// Time the perceived error was above the threshold, s.
    #[serde(default)]
    pub perceived_time_above_threshold_s: f64,
}

/// Use of one DOF.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DofUse {
    /// `x` … `yaw`.
    pub dof: String,
    /// Largest |pose| commanded, m or rad.
    pub max_abs: f64,
    /// `max_abs` as % of the position limit.
    pub percent_of_limit: f64,
}

/// How one limited coordinate (a hexapod's pose DOF, a serial platform's joint) used its limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LimitUse {
    /// The coordinate: `x` … `yaw`, or the joint's name.
    pub coordinate: String,
    /// Accepted samples on which the envelope limited it.
    pub limited_samples: u64,
    /// `limited_samples` as a fraction of the accepted samples.
    pub limited_fraction: f64,
    /// Largest excursion from neutral, % of the travel toward that end (0 for a joint that turns
    /// without end).
    pub peak_position_percent: f64,
    /// Largest speed, % of its limit.
    pub peak_velocity_percent: f64,
    /// Largest acceleration (second divided difference), % of its limit.
    pub peak_acceleration_percent: f64,
}

/// Task-error statistics (Schmidt & Conrad 1970, sec. 5.3: mean and variance of tracking error).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskErrorStats {
    /// Samples with a task error.
    pub samples: u64,
    /// Mean.
    pub mean: f64,
    /// Sample standard deviation.
    pub std_dev: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An accumulator for a platform whose every limit is 1.
    fn unit_accumulator() -> FidelityAccumulator {
        let ones: Dof6 = [1.0; 6];
        FidelityAccumulator::new(
            &Limits {
                position: ones,
                velocity: ones,
                acceleration: ones,
            },
            &crate::dof::DOF_NAMES,
        )
    }

    #[test]
    fn every_refusal_kind_is_counted_under_its_name() {
        let mut acc = unit_accumulator();
        let reasons = [
            RejectReason::NotFinite {
                field: "time_s",
                value: f64::NAN,
            },
            RejectReason::OutOfBounds {
                field: "specific_force",
                value: 1e3,
                bound: 1e2,
            },
            RejectReason::TimeNotIncreasing {
                time_s: 0.0,
                previous_s: 1.0,
            },
            RejectReason::StepTooShort {
                dt_s: 1e-6,
                bound_s: 1e-4,
            },
            RejectReason::TimeJump {
                dt_s: 1.0,
                bound_s: 0.1,
            },
            RejectReason::Missing {
                field: "specific_force",
            },
            RejectReason::Unreadable {
                why: "not protobuf",
            },
        ];
        for (k, reason) in reasons.iter().enumerate() {
            for _ in 0..=k {
                acc.reject(reason);
            }
        }
        let report = acc.report();
        let counts: Vec<(&str, u64)> = report
            .rejected_by_reason
            .iter()
            .map(|r| (r.reason.as_str(), r.count))
            .collect();
        assert_eq!(
            counts,
            [
                ("not_finite", 1),
                ("out_of_bounds", 2),
                ("time_not_increasing", 3),
                ("step_too_short", 4),
                ("time_jump", 5),
                ("missing", 6),
                ("unreadable", 7),
            ]
        );
        assert_eq!(report.rejected, 28);
    }

    /// A sustained 5 °/s yaw-rate error is above the 2.6 °/s threshold all along, but the canal
    /// model (eq. 1) forgets a sustained rotation: for t ≫ p3 its step response is
    /// `Σ_i −a_i/(p3·Π_{j≠i}(a_j − a_i))·e^(−a_i·t)` over the poles a = 1/p1, 1/p2, 1/p3
    /// (≈ 1.53·e^(−t/10.2) − 0.52·e^(−t/30)), so the perceived error is above the threshold
    /// while that response is above 2.6/5, between its two crossings found here by bisection
    /// (tolerance 0.05 s for the 1 ms step of the exactly discretised sections). A constant 0.2 m/s² surge error (above 0.17) is
    /// perceived at the otolith's DC gain K = 0.4, 0.08 m/s², below the threshold once settled,
    /// and peaks under 0.2·K·τ1/τ2 = 0.198 m/s² on its lead.
    #[test]
    fn perceived_errors_follow_the_vestibular_models() {
        let mut acc = unit_accumulator();
        let dt = 0.001;
        let vehicle_force = Vector3::new(0.0, 0.0, -9.8);
        let simulated_force = Vector3::new(0.2, 0.0, -9.8);
        let vehicle_rate = Vector3::zeros();
        let simulated_rate = Vector3::new(0.0, 0.0, 5f64.to_radians());
        for k in 0..60_000u32 {
            let time_s = f64::from(k) * dt;
            acc.observe(&Observation {
                time_s,
                dt_s: (k > 0).then_some(dt),
                vehicle_force: &vehicle_force,
                vehicle_rate: &vehicle_rate,
                pose: &[0.0; 6],
                flags: LimitFlags::default(),
                task_error: None,
            });
            acc.observe_cues(&Cues {
                time_s,
                specific_force: simulated_force,
                angular_velocity: simulated_rate,
            });
        }
        let report = acc.report();
        let yaw = &report.channels[5];
        assert!((yaw.time_above_threshold_s - 59.999).abs() < 1e-6);
        let poles = [1.0 / 10.2, 1.0 / 30.0, 1.0 / 0.1];
        let response = |t: f64| {
            (0..3)
                .map(|i| {
                    let others: f64 = (0..3)
                        .filter(|&j| j != i)
                        .map(|j| poles[j] - poles[i])
                        .product();
                    -poles[i] / (0.1 * others) * (-poles[i] * t).exp()
                })
                .sum::<f64>()
        };
        // The response rises through the threshold within the first 0.5 s (the 0.1 s canal lag)
        // and falls back through it later: the time above is the span between.
        let crossing = |mut low: f64, mut high: f64| {
            let rising = response(low) < response(high);
            for _ in 0..60 {
                let mid = 0.5 * (low + high);
                if (response(mid) > 2.6 / 5.0) == rising {
                    high = mid;
                } else {
                    low = mid;
                }
            }
            low
        };
        let expected = crossing(0.5, 30.0) - crossing(0.0, 0.5);
        assert!(
            (yaw.perceived_time_above_threshold_s - expected).abs() < 0.05,
            "perceived yaw above threshold {} s, expected ≈ {expected}",
            yaw.perceived_time_above_threshold_s
        );
        let surge = &report.channels[0];
        assert!((surge.time_above_threshold_s - 59.999).abs() < 1e-6);
        assert!(surge.perceived_time_above_threshold_s < 5.0);
        assert!(surge.perceived_max_abs_error < 0.2 && surge.perceived_max_abs_error > 0.15);
        assert!(surge.perceived_rms_error < surge.rms_error);
    }
}
