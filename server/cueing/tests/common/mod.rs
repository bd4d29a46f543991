//! Helpers shared by the engine's integration tests.
#![allow(dead_code)]

use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{CueingConfig, Engine, PlatformConfig, VehicleSample};

/// A preset's TOML with `edits` applied as (from, to) replacements; panics if one does not apply.
pub fn preset_with(kind: PresetKind, name: &str, edits: &[(&str, &str)]) -> String {
    let mut text = find(kind, name).expect("preset exists").toml.to_owned();
    for (from, to) in edits {
        assert!(text.contains(from), "{name} has no `{from}`");
        text = text.replace(from, to);
    }
    text
}

/// A cueing preset's TOML; `NAME+ground` is the preset with the `[ground]` section of
/// `classical-langley-ground`.
pub fn cueing_text(name: &str) -> String {
    let preset = |name: &str| find(PresetKind::Cueing, name).expect("preset").toml;
    match name.strip_suffix("+ground") {
        Some(base) => {
            let ground = preset("classical-langley-ground");
            let section = &ground[ground.find("[ground]").expect("a ground section")..];
            format!("{}\n{section}", preset(base))
        }
        None => preset(name).to_owned(),
    }
}

/// An engine from cueing and platform TOML.
pub fn engine(cueing: &str, platform: &str) -> Engine {
    Engine::new(
        &CueingConfig::from_toml(cueing).expect("valid cueing"),
        &PlatformConfig::from_toml(platform).expect("valid platform"),
    )
    .expect("valid engine")
}

/// The default presets.
pub fn default_engine() -> Engine {
    engine(
        find(PresetKind::Cueing, "moog-mb-e").expect("preset").toml,
        find(PresetKind::Platform, "stewart-utias")
            .expect("preset")
            .toml,
    )
}

/// A sample at rest with `f_x` added, at `time_s`.
pub fn surge(time_s: f64, fx: f64) -> VehicleSample {
    let mut s = VehicleSample::at_rest(time_s);
    s.specific_force.x = fx;
    s
}

/// The bundled maneuvers (`client/maneuvers/{name}.csv`).
pub const BUNDLED: [&str; 6] = [
    "b737_ground_rollout",
    "b737_landing",
    "b737_takeoff",
    "b747_throttle_impulse",
    "b747_turbulence",
    "b747_turn_entries",
];

/// The samples of the bundled maneuver `name` (`client/maneuvers/{name}.csv`).
pub fn bundled(name: &str) -> Vec<VehicleSample> {
    let path = format!(
        "{}/../../client/maneuvers/{name}.csv",
        env!("CARGO_MANIFEST_DIR")
    );
    maneuver_samples(&std::fs::read_to_string(&path).expect("bundled maneuver"))
}

/// The samples of a bundled maneuver (`client/maneuvers/*.csv`: `t, fx, fy, fz, p, q, r, phi,
/// theta, psi, on_ground, ground_speed`).
pub fn maneuver_samples(csv: &str) -> Vec<VehicleSample> {
    csv.lines()
        .skip(1)
        .map(|line| {
            let v: Vec<f64> = line
                .split(',')
                .map(|f| f.parse().expect("bundled data is numeric"))
                .collect();
            let mut s = VehicleSample::at_rest(v[0]);
            s.specific_force = [v[1], v[2], v[3]].into();
            s.angular_velocity = [v[4], v[5], v[6]].into();
            s.attitude = Some([v[7], v[8], v[9]]);
            s.on_ground = v[10] != 0.0;
            s.ground_speed_m_s = v[11];
            s
        })
        .collect()
}
