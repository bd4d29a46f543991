//! Valid but violent input, judged from outside by [`motion_cueing::audit`]: the Desdemona
//! centrifuge under random forces to 10 g and rates to 5 rad/s switched every 5 ms to 0.5 s,
//! through every washout that can drive it, and under a 1 g lateral G-load, which drives the
//! cab-yaw gimbal to its limit; the UTIAS hexapod under full-scale reversals. Every command inside
//! the limits, and no endless gimbal turning by more than 10° in a 5 ms step (the cab-yaw gimbal
//! is kept clear of the lock where roll and pitch would flip). Deterministic seeds, so a failure
//! reproduces. The envelope must have worked: these inputs are far beyond the platforms.

mod common;

use motion_cueing::audit::{Audit, Sent};
use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{Command, Engine, VehicleSample};

fn judge(audit: &mut Audit, c: &Command) {
    let sent = Sent {
        time_s: c.time_s,
        pose: &c.pose,
        joints: &c.joints,
        servo_pose: c.servo_pose.as_ref(),
    };
    if let Err(v) = audit.check(&sent) {
        panic!("{v}");
    }
}

/// No endless or angular joint of a centrifuge turns by more than 10° from one 5 ms command to
/// the next (by the shortest turn).
fn assert_smooth(previous: &Command, c: &Command, what: &str) {
    for j in [0, 3, 4, 5] {
        let turn = (c.joints[j] - previous.joints[j]).rem_euclid(std::f64::consts::TAU);
        let turn = turn.min(std::f64::consts::TAU - turn);
        assert!(
            turn <= 10f64.to_radians(),
            "{what}: joint {j} {:?} → {:?}",
            previous.joints,
            c.joints
        );
    }
}

fn engine(cueing: &str, platform: &str) -> Engine {
    common::engine(
        find(PresetKind::Cueing, cueing).expect("preset").toml,
        find(PresetKind::Platform, platform).expect("preset").toml,
    )
}

#[test]
fn violent_input_on_the_centrifuge_stays_inside_and_smooth() {
    let dt = 0.005;
    for cueing in [
        "moog-mb-e",
        "coordinated-ames",
        "spherical-desdemona",
        "spherical-desdemona-g-load",
    ] {
        let mut limited = 0u64;
        for seed in 0..12u64 {
            let mut engine = engine(cueing, "desdemona");
            let mut audit = Audit::new(engine.platform(), 0.1);
            let mut state = seed.wrapping_mul(7919).wrapping_add(1);
            let mut next = move || {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
            };
            let period = 1 + (seed % 6) as u32 * 20;
            let (mut force, mut rate) = ([0.0; 3], [0.0; 3]);
            let mut previous: Option<Command> = None;
            for k in 0..3000u32 {
                if k % period == 0 {
                    force = std::array::from_fn(|_| 100.0 * next());
                    rate = std::array::from_fn(|_| 10.0 * next());
                    force[2] -= 9.81;
                }
                let mut sample = VehicleSample::at_rest(f64::from(k + 1) * dt);
                sample.specific_force = force.into();
                sample.angular_velocity = rate.into();
                let c = engine.step(&sample);
                judge(&mut audit, &c);
                limited += u64::from(!c.flags.is_empty());
                if let Some(p) = &previous {
                    assert_smooth(p, &c, &format!("{cueing} seed {seed} k {k}"));
                }
                previous = Some(c);
            }
        }
        assert!(
            limited > 1000,
            "{cueing}: the input drove the envelope ({limited})"
        );
    }
    // A 1 g lateral G-load, beyond what the centrifugal preset presents: the arm spins up to
    // the 1.8 rad/s that holds 1 g at the 3 m radius, two thirds of its speed limit.
    let mut engine = engine("spherical-desdemona-g-load", "desdemona");
    let mut audit = Audit::new(engine.platform(), 0.1);
    let mut previous: Option<Command> = None;
    for k in 0..6000u32 {
        let t = f64::from(k + 1) * dt;
        let mut sample = VehicleSample::at_rest(t);
        sample.specific_force.y = if (1.0..20.0).contains(&t) { -9.81 } else { 0.0 };
        let c = engine.step(&sample);
        judge(&mut audit, &c);
        if let Some(p) = &previous {
            assert_smooth(p, &c, &format!("1 g, k {k}"));
        }
        previous = Some(c);
    }
    let arm_speed = audit.peak_use()[0][1];
    assert!(
        arm_speed > 0.6,
        "the arm spun up: {arm_speed} of its speed limit"
    );
}

/// Full-scale force and rate reversals every 37 steps drive every DOF into its limits; the
/// commands still stay inside.
#[test]
fn bang_bang_input_stays_inside() {
    let mut engine = common::default_engine();
    let mut audit = Audit::new(engine.platform(), 0.1);
    for k in 0..20_000u32 {
        let sign = if (k / 37) % 2 == 0 { 1.0 } else { -1.0 };
        let mut s = VehicleSample::at_rest(f64::from(k) * 0.005);
        s.specific_force = [40.0 * sign, -40.0 * sign, -9.8 + 30.0 * sign].into();
        s.angular_velocity = [3.0 * sign, -3.0 * sign, 3.0 * sign].into();
        judge(&mut audit, &engine.step(&s));
    }
    assert!(engine.report().limited > 1000, "the envelope did work");
    assert!(
        audit.peak_use().iter().any(|u| u[1] > 0.99 && u[2] > 0.99),
        "a DOF used its whole speed and acceleration: {:?}",
        audit.peak_use()
    );
}
