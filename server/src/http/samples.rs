//! Selecting a session's samples (`from`, `to`, `every`) and writing them as CSV, for
//! `GET /api/v1/sessions/{id}/samples`.

use std::fmt::Write as _;

use motion_proto::samples::Sample;
use serde::Deserialize;
use utoipa::IntoParams;

use super::problem::Problem;

/// Most samples one response carries: an hour at 200 Hz, twice (states' answers and parking).
pub const MAX_SAMPLES: usize = 1_500_000;

/// The format of the samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum SampleFormat {
    /// `{"session_id", "samples": [...]}`.
    #[default]
    Json,
    /// One row per sample with a header (see the README for the columns).
    Csv,
}

/// Which samples, in which format.
#[derive(Debug, Default, Deserialize, IntoParams)]
#[serde(deny_unknown_fields)]
#[into_params(parameter_in = Query)]
pub struct SamplesQuery {
    /// First sample time, s (inclusive).
    pub from: Option<f64>,
    /// Last sample time, s (inclusive).
    pub to: Option<f64>,
    /// Keep every N-th sample of those in range (1 = all).
    pub every: Option<u32>,
    /// `json` (default) or `csv`.
    pub format: Option<SampleFormat>,
}

/// A checked [`SamplesQuery`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Selection {
    from_s: f64,
    to_s: f64,
    every: usize,
    /// The format.
    pub format: SampleFormat,
}

impl SamplesQuery {
    /// Checks the parameters.
    pub fn selection(&self) -> Result<Selection, Problem> {
        let time = |name: &str, v: Option<f64>, default: f64| match v {
            Some(t) if !t.is_finite() => Err(Problem::bad_request(format!(
                "query parameter {name} = {t} is not a finite time in s"
            ))),
            Some(t) => Ok(t),
            None => Ok(default),
        };
        let from_s = time("from", self.from, f64::NEG_INFINITY)?;
        let to_s = time("to", self.to, f64::INFINITY)?;
        if from_s > to_s {
            return Err(Problem::bad_request(format!(
                "query parameter from = {from_s} is after to = {to_s}"
            )));
        }
        let every = self.every.unwrap_or(1);
        if every == 0 {
            return Err(Problem::bad_request(
                "query parameter every = 0 must be at least 1 (1 keeps every sample)",
            ));
        }
        Ok(Selection {
            from_s,
            to_s,
            every: every as usize,
            format: self.format.unwrap_or_default(),
        })
    }
}

/// The samples in range, every N-th of them.
pub fn select(samples: Vec<Sample>, selection: &Selection) -> Vec<Sample> {
    samples
        .into_iter()
        .filter(|s| (selection.from_s..=selection.to_s).contains(&s.time_s))
        .step_by(selection.every)
        .take(MAX_SAMPLES)
        .collect()
}

/// The CSV header for samples with `legs` leg lengths and `joints` other joint positions, and
/// the servo pose when `servo`.
fn header(servo: bool, legs: usize, joints: usize) -> String {
    let mut h = String::from(
        "time_s,seq,phase,rejected,\
         vehicle_fx_mps2,vehicle_fy_mps2,vehicle_fz_mps2,vehicle_p_radps,vehicle_q_radps,vehicle_r_radps,\
         simulated_time_s,simulated_fx_mps2,simulated_fy_mps2,simulated_fz_mps2,simulated_p_radps,simulated_q_radps,simulated_r_radps,\
         x_m,y_m,z_m,roll_rad,pitch_rad,yaw_rad",
    );
    if servo {
        h.push_str(",servo_x_m,servo_y_m,servo_z_m,servo_roll_rad,servo_pitch_rad,servo_yaw_rad");
    }
    for i in 1..=legs {
        let _ = write!(h, ",leg{i}_m");
    }
    for i in 1..=joints {
        let _ = write!(h, ",joint{i}");
    }
    h.push('\n');
    h
}

/// Samples as CSV: vehicle columns are empty where the command answered no state (parking);
/// the servo pose's columns (lead compensation) come after the pose when any sample has one, and
/// the legs or joints are those sent (of the servo pose where there is one).
pub fn to_csv(samples: &[Sample]) -> String {
    let servo = samples.iter().any(|s| s.servo_pose.is_some());
    let legs = samples.iter().map(|s| s.legs_m.len()).max().unwrap_or(0);
    let joints = samples
        .iter()
        .map(|s| s.joint_positions.len())
        .max()
        .unwrap_or(0);
    let mut out = header(servo, legs, joints);
    for s in samples {
        let _ = write!(
            out,
            "{},{},{},{}",
            s.time_s,
            s.seq,
            s.phase,
            u8::from(s.rejected)
        );
        match &s.vehicle {
            Some(v) => {
                for x in v
                    .specific_force_mps2
                    .iter()
                    .chain(&v.angular_velocity_radps)
                {
                    let _ = write!(out, ",{x}");
                }
            }
            None => out.push_str(",,,,,,"),
        }
        let simulated = &s.simulated;
        let pose = &s.pose;
        let _ = write!(out, ",{}", s.simulated_time_s);
        for x in simulated
            .specific_force_mps2
            .iter()
            .chain(&simulated.angular_velocity_radps)
            .chain(&pose.position_m)
            .chain(&pose.attitude_rad)
        {
            let _ = write!(out, ",{x}");
        }
        if servo {
            match &s.servo_pose {
                Some(p) => {
                    for x in p.position_m.iter().chain(&p.attitude_rad) {
                        let _ = write!(out, ",{x}");
                    }
                }
                None => out.push_str(",,,,,,"),
            }
        }
        for (values, count) in [(&s.legs_m, legs), (&s.joint_positions, joints)] {
            for i in 0..count {
                match values.get(i) {
                    Some(v) => {
                        let _ = write!(out, ",{v}");
                    }
                    None => out.push(','),
                }
            }
        }
        out.push('\n');
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use motion_proto::samples::{Cues, Pose};

    fn sample(legs_m: Vec<f64>, joint_positions: Vec<f64>) -> Sample {
        Sample {
            time_s: 1.0,
            seq: 7,
            phase: "ACTIVE".into(),
            rejected: false,
            vehicle: None,
            simulated: Cues {
                specific_force_mps2: [0.0, 0.0, -9.8],
                angular_velocity_radps: [0.0; 3],
            },
            simulated_time_s: 0.995,
            pose: Pose {
                position_m: [0.1, 0.2, 0.3],
                attitude_rad: [0.01, 0.02, 0.03],
            },
            servo_pose: None,
            legs_m,
            joint_positions,
        }
    }

    /// With lead compensation the servo pose sent has its own named columns after the pose,
    /// before the legs (which are the servo pose's).
    #[test]
    fn the_servo_pose_gets_named_columns() {
        let mut s = sample(vec![1.6; 6], vec![]);
        s.servo_pose = Some(Pose {
            position_m: [0.11, 0.2, 0.3],
            attitude_rad: [0.01, 0.025, 0.03],
        });
        let csv = to_csv(&[s]);
        let (header, row) = csv.split_once('\n').expect("two lines");
        assert!(
            header.ends_with(
                ",yaw_rad,servo_x_m,servo_y_m,servo_z_m,servo_roll_rad,servo_pitch_rad,\
                 servo_yaw_rad,leg1_m,leg2_m,leg3_m,leg4_m,leg5_m,leg6_m"
            ),
            "{header}"
        );
        assert!(
            row.ends_with(",0.03,0.11,0.2,0.3,0.01,0.025,0.03,1.6,1.6,1.6,1.6,1.6,1.6\n"),
            "{row}"
        );
    }

    /// A gimbal platform's samples carry its joints as `joint1..joint6`; a hexapod's its legs.
    #[test]
    fn legs_and_other_joints_get_their_own_columns() {
        let gimbal = to_csv(&[sample(vec![], vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6])]);
        let (header, row) = gimbal.split_once('\n').expect("two lines");
        assert!(
            header.ends_with(",yaw_rad,joint1,joint2,joint3,joint4,joint5,joint6"),
            "{header}"
        );
        assert!(row.ends_with(",0.1,0.2,0.3,0.4,0.5,0.6\n"), "{row}");
        let hexapod = to_csv(&[sample(vec![1.6; 6], vec![])]);
        let header = hexapod.lines().next().expect("header");
        assert!(
            header.ends_with(",leg6_m") && !header.contains("joint"),
            "{header}"
        );
    }
}
