//! Same input and configuration → bit-identical commands, including across
//! refused samples and irregular steps.

mod common;

use motion_cueing::presets::{PresetKind, all, find};
use motion_cueing::{Command, VehicleSample};

fn bits(c: &Command) -> Vec<u64> {
    c.pose
        .iter()
        .chain(&c.velocity)
        .chain(&c.acceleration)
        .chain(&c.joints)
        .chain(c.cues.specific_force.iter())
        .chain(c.cues.angular_velocity.iter())
        .map(|v| v.to_bits())
        .chain([u64::from(c.flags.0), u64::from(c.rejection.is_some())])
        .collect()
}

/// The platform a cueing preset runs on here: the spherical washouts need the centrifuge.
fn platform_for(cueing: &str) -> &'static str {
    if cueing.starts_with("spherical") {
        "desdemona"
    } else {
        "stewart-utias"
    }
}

fn run(cueing: &str) -> Vec<Vec<u64>> {
    let mut engine = common::engine(
        find(PresetKind::Cueing, cueing).expect("preset").toml,
        find(PresetKind::Platform, platform_for(cueing))
            .expect("preset")
            .toml,
    );
    let mut t = 0.0;
    (0..5000u32)
        .map(|k| {
            t += 0.004 + 0.002 * f64::from(k % 3);
            let mut s = VehicleSample::at_rest(t);
            let phase = f64::from(k) * 0.01;
            s.specific_force = [
                3.0 * phase.sin(),
                2.0 * (1.3 * phase).cos(),
                -9.8 + phase.sin(),
            ]
            .into();
            s.angular_velocity = [0.3 * (0.7 * phase).sin(), 0.2 * phase.cos(), 0.1].into();
            if k % 97 == 0 {
                s.specific_force.x = f64::NAN;
            }
            // On and off the ground every 700 samples, at a changing speed.
            s.on_ground = (k / 700) % 2 == 1;
            s.ground_speed_m_s = 40.0 + 10.0 * phase.sin();
            bits(&engine.step(&s))
        })
        .collect()
}

#[test]
fn two_runs_are_bit_identical_for_every_cueing_preset() {
    for preset in all().iter().filter(|p| p.kind == PresetKind::Cueing) {
        let first = run(preset.name);
        // The fixed base commands neutral; every washout moves.
        let moved = first.iter().any(|bits| bits[..6] != [0.0f64.to_bits(); 6]);
        assert_eq!(moved, preset.name != "fixed-base", "{}", preset.name);
        assert_eq!(first, run(preset.name), "{}", preset.name);
    }
}
