//! Writing commands as CSV.
//!
//! One row per command: `t`, the pose of the motion reference point relative to neutral
//! (`x,y,z` m, `roll,pitch,yaw` rad), on a platform with lead compensation the servo pose sent
//! (`servo_x … servo_yaw`, the pose with the lead), the six joints sent — leg lengths `l1..l6` (m)
//! of a hexapod, or the columns the [`Layout`] names for other kinematics; of the servo pose where
//! there is one — the simulated cues `sim_fx,sim_fy,sim_fz` (m/s²) and `sim_p,sim_q,sim_r` (rad/s;
//! the cues at the previous row's time, the latest instant the commanded positions determine),
//! `limited` (bit flags: bit `i` the `i`-th coordinate the envelope limits — the pose's DOF
//! `x … yaw` on a hexapod, the joints in their order on a gimbal platform or a centrifuge — bit 6
//! the legs' stroke) and `rejected` (1 where the input row was refused: the platform coasted on,
//! or the command in force was repeated). Numbers are written in Rust's shortest round-trip form,
//! so the same commands always give the same bytes and parse back exactly.

use std::io::Write;

use crate::v1::PlatformCommand;

/// The header of a hexapod's commands without lead compensation.
pub const HEADER: &str = "t,x,y,z,roll,pitch,yaw,l1,l2,l3,l4,l5,l6,sim_fx,sim_fy,sim_fz,sim_p,sim_q,sim_r,limited,rejected";

/// The names of the servo-pose columns.
const SERVO_COLUMNS: &str = "servo_x,servo_y,servo_z,servo_roll,servo_pitch,servo_yaw";

/// The hexapod's leg columns.
const LEGS: [&str; 6] = ["l1", "l2", "l3", "l4", "l5", "l6"];

/// What a command CSV's columns are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout<'a> {
    /// The six joint columns' names (`l1..l6` for a hexapod, `x_drive_m, …, roll_gimbal_rad` for
    /// a gimbal platform, the arm's and the gimbals' for a centrifuge).
    pub joints: &'a [&'a str; 6],
    /// True on a platform with lead compensation: the servo pose follows the pose.
    pub servo_pose: bool,
}

impl Layout<'static> {
    /// A hexapod's, without lead compensation: [`HEADER`].
    pub const HEXAPOD: Layout<'static> = Layout {
        joints: &LEGS,
        servo_pose: false,
    };
}

/// Writes the header row.
pub fn write_header(out: &mut impl Write, layout: &Layout<'_>) -> std::io::Result<()> {
    let servo = if layout.servo_pose {
        format!("{SERVO_COLUMNS},")
    } else {
        String::new()
    };
    writeln!(
        out,
        "t,x,y,z,roll,pitch,yaw,{servo}{},sim_fx,sim_fy,sim_fz,sim_p,sim_q,sim_r,limited,rejected",
        layout.joints.join(",")
    )
}

/// Writes one command row in `layout`. Missing messages write zeros. The joint columns hold the
/// leg lengths, or the other joint positions when there are no legs; beyond the sixth are dropped
/// and missing ones left empty.
pub fn write_row(
    out: &mut impl Write,
    layout: &Layout<'_>,
    c: &PlatformCommand,
) -> std::io::Result<()> {
    write!(out, "{}", c.time_s)?;
    let pose = c.pose.unwrap_or_default();
    for v in [pose.x, pose.y, pose.z, pose.roll, pose.pitch, pose.yaw] {
        write!(out, ",{v}")?;
    }
    if layout.servo_pose {
        let s = c.servo_pose.unwrap_or_default();
        for v in [s.x, s.y, s.z, s.roll, s.pitch, s.yaw] {
            write!(out, ",{v}")?;
        }
    }
    let joints = if c.actuator_lengths_m.is_empty() {
        &c.joint_positions
    } else {
        &c.actuator_lengths_m
    };
    for i in 0..6 {
        match joints.get(i) {
            Some(v) => write!(out, ",{v}")?,
            None => write!(out, ",")?,
        }
    }
    let force = c.simulated_specific_force.unwrap_or_default();
    let rate = c.simulated_angular_velocity.unwrap_or_default();
    for v in [force.x, force.y, force.z, rate.x, rate.y, rate.z] {
        write!(out, ",{v}")?;
    }
    writeln!(out, ",{},{}", c.limit_flags, u8::from(c.rejected))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::v1::Dof6;

    /// The servo columns come after the pose, named, and hold the servo pose.
    #[test]
    fn a_platform_with_lead_compensation_gets_its_servo_pose_columns() {
        let layout = Layout {
            servo_pose: true,
            ..Layout::HEXAPOD
        };
        let mut out = Vec::new();
        write_header(&mut out, &layout).expect("writes");
        let command = PlatformCommand {
            time_s: 1.5,
            pose: Some(Dof6 {
                x: 0.1,
                ..Default::default()
            }),
            servo_pose: Some(Dof6 {
                x: 0.125,
                ..Default::default()
            }),
            actuator_lengths_m: vec![2.0; 6],
            ..Default::default()
        };
        write_row(&mut out, &layout, &command).expect("writes");
        let text = String::from_utf8(out).expect("utf-8");
        let mut lines = text.lines();
        assert_eq!(
            lines.next(),
            Some(
                "t,x,y,z,roll,pitch,yaw,servo_x,servo_y,servo_z,servo_roll,servo_pitch,servo_yaw,\
                 l1,l2,l3,l4,l5,l6,sim_fx,sim_fy,sim_fz,sim_p,sim_q,sim_r,limited,rejected"
            )
        );
        assert_eq!(
            lines.next(),
            Some("1.5,0.1,0,0,0,0,0,0.125,0,0,0,0,0,2,2,2,2,2,2,0,0,0,0,0,0,0,0")
        );
        let mut plain = Vec::new();
        write_header(&mut plain, &Layout::HEXAPOD).expect("writes");
        assert_eq!(
            String::from_utf8(plain).expect("utf-8"),
            format!("{HEADER}\n")
        );
    }
}
