//! A fidelity report as a short human-readable table, and several side by side: what
//! `motion-server replay` and `compare`, the REST API's comparisons and `motion-cli` print.

use std::fmt::Write as _;

use crate::FidelityReport;

/// Renders the report as a few aligned lines.
pub fn render(r: &FidelityReport) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "samples {}  accepted {}  rejected {}  limited {} = {:.1}% (actuator stroke {})  \
         duration {:.2} s",
        r.samples,
        r.accepted,
        r.rejected,
        r.limited,
        100.0 * r.limited_fraction,
        r.limited_by_actuator_stroke,
        r.duration_s
    );
    let _ = writeln!(s, "PI1 {:.4}  PI2 {:.4}", r.pi1, r.pi2);
    if let Some(solver) = &r.solver {
        let _ = writeln!(
            s,
            "plans {}  fell back {} ({} out of iterations)  iterations mean {:.1} max {}",
            solver.solves,
            solver.fallbacks,
            solver.out_of_iterations,
            solver.total_iterations as f64 / solver.solves.max(1) as f64,
            solver.max_iterations
        );
    }
    let _ = writeln!(
        s,
        "{:<8}{:>12}{:>12}{:>12}{:>14}{:>16}{:>16}",
        "channel",
        "rms error",
        "max error",
        "threshold",
        "above thr. s",
        "perceived rms",
        "perc. above s"
    );
    for c in &r.channels {
        let _ = writeln!(
            s,
            "{:<8}{:>12.4}{:>12.4}{:>12.4}{:>14.2}{:>16.4}{:>16.2}",
            c.channel,
            c.rms_error,
            c.max_abs_error,
            c.perception_threshold,
            c.time_above_threshold_s,
            c.perceived_rms_error,
            c.perceived_time_above_threshold_s
        );
    }
    let _ = write!(s, "workspace used:");
    for d in &r.workspace {
        let _ = write!(s, "  {} {:.0}%", d.dof, d.percent_of_limit);
    }
    s.push('\n');
    if !r.limits.is_empty() {
        let _ = writeln!(
            s,
            "{:<16}{:>10}{:>12}{:>12}{:>12}",
            "limited", "rows %", "peak pos %", "peak vel %", "peak acc %"
        );
        for l in &r.limits {
            let _ = writeln!(
                s,
                "{:<16}{:>10.1}{:>12.0}{:>12.0}{:>12.0}",
                l.coordinate,
                100.0 * l.limited_fraction,
                l.peak_position_percent,
                l.peak_velocity_percent,
                l.peak_acceleration_percent
            );
        }
    }
    s
}

/// Renders several reports side by side, one column per configuration (`motion-server
/// compare`): PI1 and PI2, limited samples and their fraction, the plans that fell back (a
/// model-predictive washout's), RMS error and time above threshold
/// per channel (raw and perceived through the vestibular models), workspace use per DOF, and per
/// limited coordinate the fraction of rows limited and the peak use of each of its limits.
pub fn compare(names: &[String], reports: &[FidelityReport]) -> String {
    let width = names.iter().map(|n| n.len() + 2).max().unwrap_or(0).max(12);
    let mut s = String::new();
    let _ = write!(s, "{:<22}", "");
    for name in names {
        let _ = write!(s, "{name:>width$}");
    }
    s.push('\n');
    let mut row = |label: &str, values: Vec<String>| {
        let _ = write!(s, "{label:<22}");
        for v in values {
            let _ = write!(s, "{v:>width$}");
        }
        s.push('\n');
    };
    row(
        "PI1",
        reports.iter().map(|r| format!("{:.4}", r.pi1)).collect(),
    );
    row(
        "PI2",
        reports.iter().map(|r| format!("{:.4}", r.pi2)).collect(),
    );
    row(
        "limited samples",
        reports.iter().map(|r| r.limited.to_string()).collect(),
    );
    row(
        "limited %",
        reports
            .iter()
            .map(|r| format!("{:.1}", 100.0 * r.limited_fraction))
            .collect(),
    );
    if reports.iter().any(|r| r.solver.is_some()) {
        row(
            "plans fallen back",
            reports
                .iter()
                .map(|r| r.solver.map_or("-".into(), |v| v.fallbacks.to_string()))
                .collect(),
        );
    }
    let channels = reports.first().map_or(0, |r| r.channels.len());
    for k in 0..channels {
        let name = &reports[0].channels[k].channel;
        row(
            &format!("rms error {name}"),
            reports
                .iter()
                .map(|r| format!("{:.4}", r.channels[k].rms_error))
                .collect(),
        );
    }
    for k in 0..channels {
        let name = &reports[0].channels[k].channel;
        row(
            &format!("above threshold {name} s"),
            reports
                .iter()
                .map(|r| format!("{:.2}", r.channels[k].time_above_threshold_s))
                .collect(),
        );
    }
    for k in 0..channels {
        let name = &reports[0].channels[k].channel;
        row(
            &format!("perceived above {name} s"),
            reports
                .iter()
                .map(|r| format!("{:.2}", r.channels[k].perceived_time_above_threshold_s))
                .collect(),
        );
    }
    let dofs = reports.first().map_or(0, |r| r.workspace.len());
    for k in 0..dofs {
        let name = &reports[0].workspace[k].dof;
        row(
            &format!("workspace {name} %"),
            reports
                .iter()
                .map(|r| format!("{:.0}", r.workspace[k].percent_of_limit))
                .collect(),
        );
    }
    // The same platform, so the same coordinates, in every column.
    let coordinates = reports.first().map_or(0, |r| r.limits.len());
    for k in 0..coordinates {
        let name = &reports[0].limits[k].coordinate;
        let of = |f: fn(&crate::fidelity::LimitUse) -> f64| -> Vec<String> {
            reports
                .iter()
                .map(|r| {
                    r.limits
                        .get(k)
                        .map_or_else(String::new, |l| format!("{:.0}", f(l)))
                })
                .collect()
        };
        row(
            &format!("limited {name} %"),
            reports
                .iter()
                .map(|r| {
                    r.limits.get(k).map_or_else(String::new, |l| {
                        format!("{:.1}", 100.0 * l.limited_fraction)
                    })
                })
                .collect(),
        );
        row(
            &format!("peak {name} pos %"),
            of(|l| l.peak_position_percent),
        );
        row(
            &format!("peak {name} vel %"),
            of(|l| l.peak_velocity_percent),
        );
        row(
            &format!("peak {name} acc %"),
            of(|l| l.peak_acceleration_percent),
        );
    }
    s
}
