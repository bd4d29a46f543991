//! A short human-readable table of a fidelity report (stderr of `replay`).

use std::fmt::Write as _;

use motion_cueing::FidelityReport;

/// Renders the report as a few aligned lines.
pub fn render(r: &FidelityReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "samples {}  accepted {}  rejected {}  limited {} (actuator stroke {})  duration {:.2} s",
        r.samples, r.accepted, r.rejected, r.limited, r.limited_by_actuator_stroke, r.duration_s
    );
    let _ = writeln!(s, "PI1 {:.4}  PI2 {:.4}", r.pi1, r.pi2);
    let _ = writeln!(
        s,
        "{:<8}{:>12}{:>12}{:>12}{:>14}",
        "channel", "rms error", "max error", "threshold", "above thr. s"
    );
    for c in &r.channels {
        let _ = writeln!(
            s,
            "{:<8}{:>12.4}{:>12.4}{:>12.4}{:>14.2}",
            c.channel,
            c.rms_error,
            c.max_abs_error,
            c.perception_threshold,
            c.time_above_threshold_s
        );
    }
    let _ = write!(s, "workspace used:");
    for d in &r.workspace {
        let _ = write!(s, "  {} {:.0}%", d.dof, d.percent_of_limit);
    }
    s.push('\n');
    s
}
