//! Engaging from neutral and parking back to it, through the envelope.

mod common;

use motion_cueing::audit::RATE_TOLERANCE;
use motion_cueing::{Blend, Command, Engine, VehicleSample};

/// Inside the limits; the reported velocity and acceleration are divided differences of the
/// positions, so to within their rounding ([`RATE_TOLERANCE`] of a limit).
fn inside(engine: &Engine, c: &Command) {
    let l = engine.platform().limits;
    let slack = 1.0 + RATE_TOLERANCE;
    for i in 0..6 {
        assert!(
            c.pose[i].abs() <= l.position[i] && c.velocity[i].abs() <= l.velocity[i] * slack,
            "{c:?}"
        );
        assert!(
            c.acceleration[i].abs() <= l.acceleration[i] * slack,
            "{c:?}"
        );
    }
    assert!(engine.platform().kinematics.is_feasible(&c.joints));
}

fn pushed(time_s: f64) -> VehicleSample {
    let mut s = VehicleSample::at_rest(time_s);
    s.specific_force = [2.0, -1.5, -9.0].into();
    s.angular_velocity = [0.2, -0.1, 0.15].into();
    s
}

#[test]
fn the_engage_ramp_is_smooth_and_complete() {
    assert_eq!(Blend::engaging(0.0, 2.0).gain, 0.0);
    assert_eq!(Blend::engaging(2.0, 2.0), Blend::FULL);
    assert_eq!(Blend::engaging(5.0, 0.0), Blend::FULL);
    let mid = Blend::engaging(1.0, 2.0);
    assert!((mid.gain - 0.5).abs() < 1e-15);
    // The slope is ½·(π/T)·sin(π·t/T): π/4 per second at mid-ramp, falling to 0 at both ends
    // (central differences, to 1e-6: their error is (π/T)³·h²/12 ≈ 3e-9).
    let pi = std::f64::consts::PI;
    for t in [1e-4, 0.3, 1.0, 1.7, 2.0 - 1e-4] {
        let slope =
            (Blend::engaging(t + 1e-4, 2.0).gain - Blend::engaging(t - 1e-4, 2.0).gain) / 2e-4;
        let expected = 0.5 * (pi / 2.0) * (pi * t / 2.0).sin();
        assert!(
            (slope - expected).abs() < 1e-6,
            "t = {t}: {slope} vs {expected}"
        );
    }
}

/// An SPH with its washout at the pilot's head rotates the cab about the head: the head stays
/// where it is at neutral while the blend engages too (the blend scales the washout's motion at
/// its washout point, before it is placed on the platform; scaling the placed pose moved the head
/// by micrometres).
#[test]
fn engaging_at_the_pilot_head_keeps_the_head_still() {
    let platform = common::preset_with(
        motion_cueing::presets::PresetKind::Platform,
        "sph-utias",
        &[(
            "washout_location = \"reference-point\"",
            "washout_location = \"pilot-head\"",
        )],
    );
    let mut engine = common::engine(
        motion_cueing::presets::find(motion_cueing::presets::PresetKind::Cueing, "moog-mb-e")
            .expect("preset")
            .toml,
        &platform,
    );
    let head = nalgebra::Vector3::from(engine.platform().pilot_head_m);
    let mut turned = 0.0_f64;
    for k in 0..=400 {
        let t = f64::from(k) * 0.005;
        // Rates well inside the SPH's limits, so the envelope passes the washout through.
        let mut s = VehicleSample::at_rest(t);
        s.angular_velocity = [0.1, -0.05, 0.08].into();
        s.specific_force.x = 0.5;
        let c = engine.step_blended(&s, Blend::engaging(t, 2.0));
        assert!(c.flags.is_empty(), "t = {t}: limited");
        let attitude = motion_cueing::frames::Attitude::new(&[c.pose[3], c.pose[4], c.pose[5]]);
        let head_now = nalgebra::Vector3::new(c.pose[0], c.pose[1], c.pose[2])
            + attitude.fixed_from_platform() * head;
        assert!(
            (head_now - head).norm() < 1e-12,
            "t = {t}: head moved to {head_now}"
        );
        turned = turned.max(c.pose[3].abs());
    }
    assert!(
        turned > 0.003,
        "the cab rotated while engaging: {turned} rad"
    );
}

#[test]
fn engaging_into_a_sustained_input_starts_at_neutral_and_stays_inside() {
    let mut engine = common::default_engine();
    let first = engine.step_blended(&pushed(0.0), Blend::engaging(0.0, 2.0));
    assert_eq!(first.pose, [0.0; 6]);
    for k in 1..=1000 {
        let t = f64::from(k) * 0.005;
        let c = engine.step_blended(&pushed(t), Blend::engaging(t, 2.0));
        inside(&engine, &c);
    }
}

#[test]
fn parking_returns_exactly_to_neutral_inside_the_envelope() {
    let mut engine = common::default_engine();
    for k in 0..=600 {
        engine.step(&pushed(f64::from(k) * 0.005));
    }
    assert!(!engine.is_at_neutral(), "moved away first");
    let dt = 0.01;
    let mut t = 3.0;
    let mut previous = *engine.last_command();
    let mut previous_step = 0.005;
    for step in 1..=1000 {
        t += dt;
        let c = engine.park(t);
        inside(&engine, &c);
        // The reported motion is the pose's own: velocity over the step, second difference.
        for i in 0..6 {
            let velocity = (c.pose[i] - previous.pose[i]) / dt;
            let acceleration = (velocity - previous.velocity[i]) / (0.5 * (previous_step + dt));
            assert!((c.velocity[i] - velocity).abs() < 1e-12, "velocity {i}");
            assert!(
                (c.acceleration[i] - acceleration).abs() < 1e-9,
                "acceleration {i}"
            );
        }
        previous = c;
        previous_step = dt;
        if engine.is_at_neutral() {
            assert!(step < 500, "parked within 5 s, took {step} steps");
            assert_eq!(c.pose, [0.0; 6]);
            return;
        }
    }
    panic!("never reached neutral: {:?}", engine.last_command());
}
