//! Writing commands as CSV.
//!
//! One row per input row: `t`, the pose of the motion reference point relative to neutral
//! (`x,y,z` m, `roll,pitch,yaw` rad), leg lengths `l1..l6` (m), the simulated cues
//! `sim_fx,sim_fy,sim_fz` (m/s²) and `sim_p,sim_q,sim_r` (rad/s), `limited` (bit flags: bit 0 x …
//! bit 5 yaw, bit 6 the actuator stroke limited the step) and `rejected` (1 where the input
//! row was refused and the previous command held). Numbers are written in Rust's shortest
//! round-trip form, so the same commands always give the same bytes and parse back exactly.

use std::io::Write;

use crate::v1::PlatformCommand;

/// The output header.
pub const HEADER: &str = "t,x,y,z,roll,pitch,yaw,l1,l2,l3,l4,l5,l6,sim_fx,sim_fy,sim_fz,sim_p,sim_q,sim_r,limited,rejected";

/// Writes the header row.
pub fn write_header(out: &mut impl Write) -> std::io::Result<()> {
    writeln!(out, "{HEADER}")
}

/// Writes one command row. Missing messages write zeros; leg lengths beyond the sixth are
/// dropped and missing ones left empty (other kinematics name their own columns).
pub fn write_row(out: &mut impl Write, c: &PlatformCommand) -> std::io::Result<()> {
    write!(out, "{}", c.time_s)?;
    let pose = c.pose.unwrap_or_default();
    for v in [pose.x, pose.y, pose.z, pose.roll, pose.pitch, pose.yaw] {
        write!(out, ",{v}")?;
    }
    for i in 0..6 {
        match c.actuator_lengths_m.get(i) {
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
