//! The classical washout through the whole engine against analytic responses (Schmidt & Conrad
//! 1970, sec. 3.1; Pouliot et al. Fig. 2). The platform is `stewart-utias`, whose limits these
//! inputs stay inside, so the envelope passes the washout through and "platform x" is the
//! washout's own trajectory.

mod common;

use common::{engine, preset_with, surge};
use motion_cueing::VehicleSample;
use motion_cueing::frames::STANDARD_GRAVITY;
use motion_cueing::presets::PresetKind;

const DT: f64 = 0.005;

/// Scale 1, a soft limit so wide that `L·tanh(x/L)` equals x to 1e-13, and tilt off.
fn unit_scale_no_tilt(hp_break: &str) -> String {
    preset_with(
        PresetKind::Cueing,
        "moog-mb-e",
        &[
            ("scale = [0.5, 0.5, 0.5]", "scale = [1.0, 1.0, 1.0]"),
            ("limit = [5.0, 5.0, 5.0]", "limit = [1e6, 1e6, 1e6]"),
            ("enabled = true", "enabled = false"),
            ("hp_break = [0.0, 0.0, 0.0]", hp_break),
        ],
    )
}

fn utias() -> String {
    preset_with(PresetKind::Platform, "stewart-utias", &[])
}

/// Unit-step position of 1/(s² + 2ωs + ω²) (ζ = 1).
fn critically_damped_step(omega: f64, t: f64) -> f64 {
    (1.0 - (-omega * t).exp() * (1.0 + omega * t)) / (omega * omega)
}

#[test]
fn surge_step_follows_the_analytic_response_and_settles_at_f_over_omega_squared() {
    let (omega, fx) = (2.95, 1.0);
    let mut e = engine(&unit_scale_no_tilt("hp_break = [0.0, 0.0, 0.0]"), &utias());
    e.step(&VehicleSample::at_rest(0.0));
    // The step is first seen at sample 1; its value is held over (t0, t1], so the analytic step
    // starts at t0 = 0.
    let mut x = 0.0;
    for k in 1..=6000 {
        let t = f64::from(k) * DT;
        let c = e.step(&surge(t, fx));
        assert!(c.flags.is_empty(), "envelope transparent at t={t}");
        x = c.pose[0];
        // Exact discretisation: rounding only (1e-12 m).
        assert!(
            (x - fx * critically_damped_step(omega, t)).abs() < 1e-12,
            "t={t}: {x}"
        );
        assert_eq!(c.pose[1..], [0.0; 5], "no other DOF moves");
    }
    assert!((x - fx / (omega * omega)).abs() < 1e-12, "settled at {x}");
}

#[test]
fn third_order_break_washes_the_surge_step_back_to_neutral() {
    let mut e = engine(&unit_scale_no_tilt("hp_break = [0.5, 0.5, 0.5]"), &utias());
    e.step(&VehicleSample::at_rest(0.0));
    let mut peak: f64 = 0.0;
    let mut x = 0.0;
    for k in 1..=12_000 {
        x = e.step(&surge(f64::from(k) * DT, 1.0)).pose[0];
        peak = peak.max(x);
    }
    assert!(peak > 0.05, "moved first: {peak}");
    // After 60 s the slowest pole (0.5 rad/s) has decayed by e^-30: back to neutral.
    assert!(x.abs() < 1e-9, "at 60 s: {x}");
}

#[test]
fn sustained_surge_is_held_by_tilt_within_the_rate_limit() {
    let (scale, fx) = (0.5, 2.0);
    let cueing = preset_with(
        PresetKind::Cueing,
        "moog-mb-e",
        &[("limit = [5.0, 5.0, 5.0]", "limit = [1e6, 1e6, 1e6]")],
    );
    let mut e = engine(&cueing, &utias());
    e.step(&VehicleSample::at_rest(0.0));
    let rate_limit = 3.0_f64.to_radians();
    let mut previous_pitch = 0.0;
    let mut last = None;
    for k in 1..=6000 {
        let c = e.step(&surge(f64::from(k) * DT, fx));
        let pitch = c.pose[4];
        assert!(
            (pitch - previous_pitch).abs() <= rate_limit * DT * (1.0 + 1e-9),
            "tilt rate at step {k}"
        );
        previous_pitch = pitch;
        last = Some(c);
    }
    let c = last.expect("ran");
    let expected = (scale * fx / STANDARD_GRAVITY).asin();
    // 30 s after the step the low-pass (e^-2.95·30) and the washout have settled: 1e-9 rad.
    assert!(
        (c.pose[4] - expected).abs() < 1e-9,
        "pitch {} vs {expected}",
        c.pose[4]
    );
    assert!(
        (c.cues.specific_force.x - scale * fx).abs() < 1e-9,
        "sim fx {}",
        c.cues.specific_force.x
    );
}

#[test]
fn a_roll_rate_pulse_returns_roll_to_neutral() {
    let mut e = engine(&unit_scale_no_tilt("hp_break = [0.0, 0.0, 0.0]"), &utias());
    e.step(&VehicleSample::at_rest(0.0));
    let mut peak: f64 = 0.0;
    let mut roll = 0.0;
    for k in 1..=4000 {
        let t = f64::from(k) * DT;
        let mut s = VehicleSample::at_rest(t);
        s.angular_velocity.x = if t <= 1.0 { 0.2 } else { 0.0 };
        let c = e.step(&s);
        roll = c.pose[3];
        peak = peak.max(roll);
        if t <= 0.1 {
            assert!(
                c.cues.angular_velocity.x > 0.0,
                "onset felt in the right direction"
            );
        }
    }
    assert!(peak > 0.02, "rolled right first: {peak}");
    // 19 s after the pulse, e^(-0.9·2.45·19) ≈ 1e-18 of the excursion is left.
    assert!(roll.abs() < 1e-9, "roll at 20 s: {roll}");
}
