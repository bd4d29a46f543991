//! The ground regime (Langley, NASA TP 1983, "Ground Regime", "Runway Roughness", "Fairing of
//! Parameters") judged on the commands it emits: the `classical-langley-ground` preset on the
//! `langley-vms` platform, the adaptive `adaptive-langley-ground` and the coordinated washout with
//! the same `[ground]` section — on the bundled 737 landing, take-off and rollout (JSBSim, 200 Hz) and on synthetic
//! samples whose answer is known in closed form.

mod common;

use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{Command, Engine, PlatformConfig, VehicleSample};

const GROUND: &str = "classical-langley-ground";
const FLIGHT: &str = "classical-langley";
/// One knot, m/s.
const KNOT_M_S: f64 = 1852.0 / 3600.0;

/// The Langley VMS, where the study ran.
const VMS: &str = "langley-vms";

fn platform_text(name: &str) -> &'static str {
    find(PresetKind::Platform, name).expect("preset").toml
}

/// The washouts with the ground regime: the preset, and its `[ground]` section on the others.
/// (The coordinated preset's tilt, 30 °/s and 200 °/s², is sized for larger bases than the
/// VMS: it runs on the UTIAS hexapod, whose rotations allow 34 °/s and 400 °/s².)
const WITH_GROUND: [(&str, &str); 3] = [
    (GROUND, VMS),
    ("adaptive-langley-ground", VMS),
    ("coordinated-ames+ground", "stewart-utias"),
];

fn engine_on(cueing: &str, platform: &str) -> Engine {
    common::engine(&common::cueing_text(cueing), platform_text(platform))
}

fn engine(cueing: &str) -> Engine {
    engine_on(cueing, VMS)
}

fn fly(cueing: &str, platform: &str, samples: &[VehicleSample]) -> Vec<Command> {
    let mut engine = engine_on(cueing, platform);
    samples.iter().map(|s| engine.step(s)).collect()
}

/// The pose's own finite differences inside the platform's limits, to rounding: velocity
/// `(p_k − p_{k−1})/dt`, acceleration the difference of two velocities over the mean step.
fn assert_inside(commands: &[Command], platform: &str, what: &str) {
    let (position, velocity, acceleration) = PlatformConfig::from_toml(platform_text(platform))
        .expect("valid")
        .limits()
        .si();
    let tolerance = |limit: f64| limit * 1e-9 + 1e-12;
    let mut previous_velocity: Option<(f64, [f64; 6])> = None;
    for pair in commands.windows(2) {
        let (a, b) = (&pair[0], &pair[1]);
        let dt = b.time_s - a.time_s;
        assert!(dt > 0.0, "{what}: time does not advance at {}", b.time_s);
        let v: [f64; 6] = std::array::from_fn(|i| (b.pose[i] - a.pose[i]) / dt);
        for i in 0..6 {
            assert!(
                b.pose[i].abs() <= position[i] + tolerance(position[i]),
                "{what}: DOF {i} at {} is {} past ±{}",
                b.time_s,
                b.pose[i],
                position[i]
            );
            assert!(
                v[i].abs() <= velocity[i] + tolerance(velocity[i]),
                "{what}: DOF {i} moves at {} at {}, limit ±{}",
                v[i],
                b.time_s,
                velocity[i]
            );
        }
        if let Some((previous_dt, previous)) = previous_velocity {
            let mean_dt = 0.5 * (dt + previous_dt);
            for i in 0..6 {
                let acc = (v[i] - previous[i]) / mean_dt;
                assert!(
                    acc.abs() <= acceleration[i] * (1.0 + 1e-6) + 1e-9,
                    "{what}: DOF {i} accelerates at {acc} at {}, limit ±{}",
                    a.time_s,
                    acceleration[i]
                );
            }
        }
        previous_velocity = Some((dt, v));
    }
}

fn largest_translation(commands: &[Command]) -> f64 {
    commands
        .iter()
        .flat_map(|c| c.pose[..3].iter())
        .fold(0.0f64, |m, p| m.max(p.abs()))
}

/// Every first sample on the ground after one in the air.
fn touchdowns(samples: &[VehicleSample]) -> Vec<f64> {
    samples
        .windows(2)
        .filter(|w| w[1].on_ground && !w[0].on_ground)
        .map(|w| w[1].time_s)
        .collect()
}

/// The 737 touches down at 2.975 s, bounces off the ground from 3.495 to 3.955 s and rolls
/// out. For the classical, the adaptive and the coordinated washout with the ground regime: from
/// 0.5 s after the first touch the translations are 0 but for the runway roughness (0.57 mm
/// per actuator, 0.66 mm of heave on the VMS: under 1 mm); the switch steps nothing (no command
/// is limited from 0.5 s before to 1.5 s after it, so the washout's own motion was inside);
/// every finite difference is inside. Without the ground regime the same landing moves the base
/// by centimetres on the ground.
#[test]
fn landing_translations_are_off_half_a_second_after_touchdown_and_nothing_steps() {
    let samples = common::bundled("b737_landing");
    let touchdown_s = touchdowns(&samples)[0];
    assert!((touchdown_s - 2.975).abs() < 1e-9, "{touchdown_s}");
    for (cueing, platform) in WITH_GROUND {
        let commands = fly(cueing, platform, &samples);
        assert_inside(&commands, platform, cueing);
        let on_ground: Vec<Command> = commands
            .iter()
            .filter(|c| c.time_s >= touchdown_s + 0.5)
            .copied()
            .collect();
        let largest = largest_translation(&on_ground);
        assert!(
            largest <= 1e-3,
            "{cueing}: {largest} m of translation on the ground"
        );
        let limited: Vec<f64> = commands
            .iter()
            .filter(|c| (touchdown_s - 0.5..=touchdown_s + 1.5).contains(&c.time_s))
            .filter(|c| !c.flags.is_empty())
            .map(|c| c.time_s)
            .collect();
        assert!(limited.is_empty(), "{cueing}: limited at {limited:?}");
    }
    let without: Vec<Command> = fly(FLIGHT, VMS, &samples)
        .into_iter()
        .filter(|c| c.time_s >= touchdown_s + 0.5)
        .collect();
    assert!(largest_translation(&without) > 0.01);
}

/// The take-off starts on the ground (translations 0 but for the roughness), lifts off at
/// 15.45 s; the flight parameters return once it has been airborne for 1 s and are faired in
/// over 0.5 s: no command is limited around it, and the translations come back.
#[test]
fn take_off_brings_the_translations_back_after_lift_off_without_a_step() {
    let samples = common::bundled("b737_takeoff");
    let lift_off_s = samples
        .iter()
        .find(|s| !s.on_ground)
        .expect("lifts off")
        .time_s;
    assert!((lift_off_s - 15.45).abs() < 1e-9, "{lift_off_s}");
    let mut engine = engine(GROUND);
    let mut commands = Vec::new();
    for s in &samples {
        commands.push(engine.step(s));
        let confirmed = s.time_s - lift_off_s >= 1.0;
        assert_eq!(engine.on_ground(), !confirmed, "at {}", s.time_s);
    }
    assert_inside(&commands, VMS, "take-off");
    let (rolling, flying): (Vec<Command>, Vec<Command>) =
        commands.iter().partition(|c| c.time_s < lift_off_s + 1.0);
    assert!(largest_translation(&rolling) <= 1e-3);
    assert!(largest_translation(&flying) > 0.01);
    for c in &commands {
        if (lift_off_s..=lift_off_s + 3.0).contains(&c.time_s) {
            assert!(
                c.flags.is_empty(),
                "limited at {}: {:#b}",
                c.time_s,
                c.flags.0
            );
        }
    }
}

/// On the ground from the first sample to the stop: no translation (within 1 mm), every command
/// inside.
#[test]
fn rollout_stays_on_the_rotations() {
    let samples = common::bundled("b737_ground_rollout");
    assert!(samples.iter().all(|s| s.on_ground));
    let commands = fly(GROUND, VMS, &samples);
    assert_inside(&commands, VMS, "rollout");
    let largest = largest_translation(&commands);
    assert!(largest <= 1e-3, "{largest}");
}

fn on_ground_at(time_s: f64, f_x: f64, ground_speed_m_s: f64) -> VehicleSample {
    let mut s = common::surge(time_s, f_x);
    s.on_ground = true;
    s.ground_speed_m_s = ground_speed_m_s;
    s
}

/// The tilt a held `f_x` settles at: `asin(L·tanh(k·f_x/L)/g)` with the preset's soft limit
/// `L` = 2.8 m/s² and scale `k`.
fn settled_pitch(scale: f64, f_x: f64) -> f64 {
    let limit = 2.8;
    (limit * (scale * f_x / limit).tanh() / 9.80665).asin()
}

/// A held ±1 m/s² on the ground tilts the cab by the ground scale of its sign (0.5
/// accelerating, 1.0 decelerating); in flight by the washout's 0.5 either way. After 30 s the
/// tilt's low pass (1.5 rad/s, ζ 1) and the rotational high pass have settled to rounding:
/// 1e-9 rad.
#[test]
fn the_longitudinal_scale_follows_the_sign_of_the_force_on_the_ground() {
    for (f_x, ground, scale) in [
        (1.0, true, 0.5),
        (-1.0, true, 1.0),
        (1.0, false, 0.5),
        (-1.0, false, 0.5),
    ] {
        let mut engine = engine(GROUND);
        let mut last = None;
        for k in 0..6000 {
            let mut s = on_ground_at(f64::from(k) * 0.005, f_x, 0.0);
            s.on_ground = ground;
            last = Some(engine.step(&s));
        }
        let pitch = last.expect("stepped").pose[4];
        let expected = settled_pitch(scale, f_x);
        assert!(
            (pitch - expected).abs() < 1e-9,
            "f_x {f_x}, on the ground {ground}: pitch {pitch}, expected {expected}"
        );
    }
}

/// Lift-off restores the flight parameters exactly: after 10 s at rest on the ground (which
/// leaves the filters as they were, so only the parameters can differ), 1.0 s of air to confirm
/// and 0.5 s of fairing, a surge step gives the same surge and pitch, to rounding, as an engine
/// that was in flight all along: the translational gain, the longitudinal scale and the
/// roughness are the flight ones again.
#[test]
fn lift_off_restores_the_flight_washout() {
    let mut landed = engine(GROUND);
    let mut flying = engine(GROUND);
    let step_at_s = 12.0;
    let mut compared = 0;
    for k in 0..6000 {
        let t = f64::from(k) * 0.005;
        let f_x = if t >= step_at_s { 1.5 } else { 0.0 };
        let mut ground = on_ground_at(t, f_x, 40.0);
        ground.on_ground = t < 10.0;
        let mut air = ground;
        air.on_ground = false;
        let (a, b) = (landed.step(&ground), flying.step(&air));
        if t >= step_at_s {
            assert!((a.pose[0] - b.pose[0]).abs() < 1e-12, "surge at {t}");
            assert!((a.pose[4] - b.pose[4]).abs() < 1e-12, "pitch at {t}");
            compared += 1;
        }
    }
    assert!(compared > 3000);
}

/// Runway roughness, `RR = 0.00057 m · sin[(k₀ + 0.1·V_g)·t]` (k₀ = 20 rad/s) on every leg, at
/// rest on the ground at 30 and 60 m/s: each leg's length around neutral has that amplitude
/// (the sampled peaks of a 4–5 Hz sine at 200 Hz are within 0.4 % of it: 1 %), and that
/// frequency, counted from its sign changes over 20 s (±1 change of about 180: 1 %).
#[test]
fn runway_roughness_has_the_papers_amplitude_and_frequency_on_every_leg() {
    let neutral = engine(GROUND).last_command().joints;
    for speed_m_s in [30.0, 60.0] {
        let expected_rad_s = 20.0 + 0.1 * speed_m_s / KNOT_M_S;
        let mut engine = engine(GROUND);
        let mut extensions: Vec<[f64; 6]> = Vec::new();
        for k in 0..6000 {
            let t = f64::from(k) * 0.005;
            let c = engine.step(&on_ground_at(t, 0.0, speed_m_s));
            assert!(c.flags.is_empty());
            if t >= 10.0 {
                extensions.push(std::array::from_fn(|i| c.joints[i] - neutral[i]));
            }
        }
        for leg in 0..6 {
            let series: Vec<f64> = extensions.iter().map(|e| e[leg]).collect();
            let amplitude = series.iter().fold(0.0f64, |m, e| m.max(e.abs()));
            assert!(
                (amplitude - 0.00057).abs() < 0.01 * 0.00057,
                "{speed_m_s} m/s, leg {leg}: amplitude {amplitude}"
            );
            let changes = series
                .windows(2)
                .filter(|w| (w[0] < 0.0) != (w[1] < 0.0))
                .count();
            let measured_rad_s = std::f64::consts::PI * changes as f64 / 20.0;
            assert!(
                (measured_rad_s - expected_rad_s).abs() < 0.01 * expected_rad_s,
                "{speed_m_s} m/s, leg {leg}: {measured_rad_s} rad/s, expected {expected_rad_s}"
            );
        }
    }
}

/// Table II's ground column favours tilt in the sway–roll channel (λ_y(0) 0.2 → 0.4, γ_y
/// doubled, K_λ,y six times): a lateral force held for 20 s on the ground is presented by roll
/// more than twice as much as the same force in flight.
#[test]
fn the_adaptive_washout_presents_a_lateral_force_by_more_roll_on_the_ground() {
    let roll_after = |on_ground: bool| {
        let mut engine = engine("adaptive-langley-ground");
        let mut last = None;
        for k in 0..4000 {
            let mut s = on_ground_at(f64::from(k) * 0.005, 0.0, 0.0);
            s.on_ground = on_ground;
            s.specific_force.y = 1.0;
            last = Some(engine.step(&s));
        }
        last.expect("stepped").pose[3]
    };
    let (ground, flight) = (roll_after(true), roll_after(false));
    // A rightward force is presented by a roll to the left (−g·φ = f_y).
    assert!(ground < 0.0 && flight < 0.0, "{ground}, {flight}");
    assert!(
        ground < 2.0 * flight,
        "on the ground {ground} rad, in flight {flight} rad"
    );
}
