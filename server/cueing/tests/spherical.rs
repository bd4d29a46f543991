//! The spherical washout on the Desdemona centrifuge against the step responses of Wentink,
//! Bles, Hosman & Mayrhofer 2005 (sec. III, Figs. 5 and 7), through the whole engine (envelope,
//! kinematics, cues), at 100 Hz. Every input has `f_z = −g` ("the z-component of the input
//! specific force is equal to gravity").
//!
//! What the paper gives and what is chosen: the paper fixes the structure, the initial high-pass
//! (2 or 1 rad/s), the 3 m base radius and the tilt-rate limits; the second-stage frequencies, the
//! low-pass, the feedback gain and the tilt-acceleration limit are the presets' choices (see
//! `presets/cueing/spherical-desdemona.toml`). The figures give lengths to 0.1 m and rates to the
//! degree per second, but the unknown parameters, chosen here, shape the responses far more than
//! that reading: hence 10% on the lengths and on the peak yaw rate of Fig. 5, and 20% on Fig. 6's
//! lengths, which the cross-coupling of the unknown radial spring and cab-yaw spring shapes
//! more (the preset: 4.5 m outward and 6.8 m inward against the paper's 5.3 m and 6 m).

mod common;

use common::{engine, preset_with};
use motion_cueing::frames::STANDARD_GRAVITY;
use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{Command, VehicleSample};

const DT: f64 = 0.01;
const G: f64 = STANDARD_GRAVITY;

/// The engine on Desdemona with `cueing`, fed `(f_x, f_y)(t)` for `duration_s`: one command per
/// sample.
fn run(cueing: &str, duration_s: f64, input: impl Fn(f64) -> (f64, f64)) -> Vec<Command> {
    let platform = find(PresetKind::Platform, "desdemona")
        .expect("preset")
        .toml;
    let mut engine = engine(cueing, platform);
    let steps = (duration_s / DT).round() as u32;
    (0..=steps)
        .map(|k| {
            let t = f64::from(k) * DT;
            let mut sample = VehicleSample::at_rest(t);
            let (fx, fy) = input(t);
            sample.specific_force.x = fx;
            sample.specific_force.y = fy;
            engine.step(&sample)
        })
        .collect()
}

/// Length of the cab's path in the horizontal plane, m.
fn trajectory_length_m(commands: &[Command]) -> f64 {
    commands
        .windows(2)
        .map(|w| (w[1].pose[0] - w[0].pose[0]).hypot(w[1].pose[1] - w[0].pose[1]))
        .sum()
}

/// Largest felt yaw rate, deg/s.
fn peak_yaw_rate_deg_s(commands: &[Command]) -> f64 {
    commands
        .iter()
        .map(|c| c.cues.angular_velocity.z.abs())
        .fold(0.0, f64::max)
        .to_degrees()
}

/// The `spherical-desdemona` preset with the initial high-pass on f_x at `omega` rad/s (f_y and
/// f_z at the paper's 2 rad/s).
fn tilt_preset(omega: &str) -> String {
    preset_with(
        PresetKind::Cueing,
        "spherical-desdemona",
        &[(
            "initial_hp_omega = [1.0, 2.0, 2.0]",
            &format!("initial_hp_omega = [{omega}, 2.0, 2.0]"),
        )],
    )
}

/// The longitudinal step of eq. 9: 0.3 g from t = 1 s.
fn longitudinal_step(t: f64) -> (f64, f64) {
    (if t >= 1.0 { 0.3 * G } else { 0.0 }, 0.0)
}

/// Fig. 5: the cab's path is 2.9 m long with a 2 rad/s initial high-pass and 5.5 m with 1 rad/s
/// (within 10%); no command is limited.
#[test]
fn a_longitudinal_step_travels_the_lengths_of_fig_5() {
    for (omega, paper_m) in [("2.0", 2.9), ("1.0", 5.5)] {
        let commands = run(&tilt_preset(omega), 10.0, longitudinal_step);
        let length = trajectory_length_m(&commands);
        assert!(
            (length - paper_m).abs() <= 0.1 * paper_m,
            "{omega} rad/s: {length:.2} m, the paper {paper_m} m"
        );
        assert!(
            commands.iter().all(|c| c.flags.is_empty()),
            "{omega} rad/s: the envelope had to limit"
        );
    }
}

/// Sec. IV.B on Fig. 5: no acceleration reversal — the felt longitudinal force never turns
/// negative after the step, since the 1st-order damper lets the onset fade without braking the
/// cab back and the tilt builds meanwhile; the cab starts in a straight line (heading within 5°
/// for the first second); by the end of the paper's 10 s the sustained 0.3 g is felt by tilt (the
/// pitch gimbal at asin(0.3) within 0.5°), the cab is back on the base radius (within 2 cm) and
/// all but stopped (under 0.1 m/s); the cab-yaw spring, slow so the onset runs straight, has it
/// tangential (within 3°) by 30 s. With the 1 rad/s high-pass the yaw rate peaks at the paper's
/// 17°/s (within 10%).
#[test]
fn a_longitudinal_step_has_no_acceleration_reversal_and_ends_tangential_on_the_base_radius() {
    for omega in ["2.0", "1.0"] {
        let commands = run(&tilt_preset(omega), 30.0, longitudinal_step);
        let min_fx = commands
            .iter()
            .filter(|c| c.time_s > 1.0)
            .map(|c| c.cues.specific_force.x)
            .fold(f64::INFINITY, f64::min);
        assert!(min_fx > 0.0, "{omega} rad/s: f_x reversed to {min_fx}");
        let onset_heading = commands
            .iter()
            .filter(|c| c.time_s <= 2.0)
            .map(|c| c.pose[5].abs())
            .fold(0.0, f64::max);
        assert!(
            onset_heading < 5f64.to_radians(),
            "{omega} rad/s: heading {onset_heading} rad in the first second"
        );
        let at_10 = commands
            .iter()
            .find(|c| (c.time_s - 10.0).abs() < DT / 2.0)
            .expect("t = 10 s");
        let [_, radius, _, _, _, cab_pitch] = at_10.joints;
        assert!(
            (radius - 3.0).abs() < 0.02,
            "{omega} rad/s: radius {radius}"
        );
        let speed = at_10.velocity[0].hypot(at_10.velocity[1]);
        assert!(speed < 0.1, "{omega} rad/s: still moving at {speed} m/s");
        assert!(
            (cab_pitch - 0.3f64.asin()).abs() < 0.5f64.to_radians(),
            "{omega} rad/s: tilt {cab_pitch}"
        );
        let cab_yaw = commands.last().expect("commands").joints[4];
        assert!(
            cab_yaw.abs() < 3f64.to_radians(),
            "{omega} rad/s: cab yaw {cab_yaw} at 30 s"
        );
    }
    let peak = peak_yaw_rate_deg_s(&run(&tilt_preset("1.0"), 10.0, longitudinal_step));
    assert!((peak - 17.0).abs() <= 1.7, "peak yaw rate {peak} deg/s");
}

/// Fig. 6 (eq. 10): the longitudinal step of Fig. 5 with the 1 rad/s high-pass, and a 0.3 g
/// lateral step from 3 s — to the right, away from the centre (the paper's "negative", top:
/// 5.3 m), and to the left, toward it (bottom: 6 m, "the sudden decrease in the radius at the
/// start of the lateral onset cue"): the paths over the figure's 10 s within 20% of the paper's,
/// the inward one longer, the radius first down in the inward case and up in the outward one,
/// no command limited. The f_y high-pass is the paper's 2 rad/s: the paper varies only f_x's
/// (with f_y at 1 rad/s too the paths are 3.7 m and 8.6 m).
#[test]
fn a_lateral_step_added_travels_the_lengths_of_fig_6() {
    let preset = tilt_preset("1.0");
    let mut lengths = Vec::new();
    for (lateral, paper_m) in [(0.3 * G, 5.3), (-0.3 * G, 6.0)] {
        let commands = run(&preset, 10.0, |t| {
            (longitudinal_step(t).0, if t >= 3.0 { lateral } else { 0.0 })
        });
        let length = trajectory_length_m(&commands);
        assert!(
            (length - paper_m).abs() <= 0.2 * paper_m,
            "f_y {lateral}: {length:.2} m, the paper {paper_m} m"
        );
        assert!(commands.iter().all(|c| c.flags.is_empty()), "limited");
        let radius_at = |t: f64| {
            commands
                .iter()
                .find(|c| (c.time_s - t).abs() < DT / 2.0)
                .expect("sampled")
                .joints[1]
        };
        let change = radius_at(3.5) - radius_at(3.0);
        assert!(
            change * lateral > 0.0,
            "f_y {lateral}: the radius moved by {change} at the onset"
        );
        lengths.push(length);
    }
    assert!(
        lengths[1] > lengths[0],
        "inward {} vs outward {}",
        lengths[1],
        lengths[0]
    );
}

/// Fig. 7 and sec. IV.D: with `k_centr = 1` a block of 0.5 g toward the centre (left, from 1 s)
/// is presented by centripetal acceleration. The cab moves inward at the onset and outward at
/// the end (by more than 0.3 m each way). While the arm spins up (its rate of change limited),
/// tilt helps ("at first the Jacobian feedback structure uses both tilt and centripetal
/// acceleration"): the cab rolls by more than 2°. Sustained, the felt lateral force is the
/// conditioned input (within 1%), the yaw rate the centripetal `√(f/R)` at the cab's radius
/// (within 1%; 72.5°/s at 3 m, the paper's "up to 70°/s") and the cab upright in roll (within
/// 0.1°: no tilt left). The block lasts 24 s, longer than the paper's, for the onset's yaw
/// transient to fade through the 0.5 rad/s damper before the check at 24 s. No command is
/// limited.
#[test]
fn a_lateral_g_load_is_presented_by_centripetal_acceleration() {
    let cueing = find(PresetKind::Cueing, "spherical-desdemona-g-load")
        .expect("preset")
        .toml;
    let input = -0.5 * G;
    let commands = run(cueing, 28.0, |t| {
        (0.0, if (1.0..25.0).contains(&t) { input } else { 0.0 })
    });
    assert!(commands.iter().all(|c| c.flags.is_empty()), "limited");
    let between = |from: f64, to: f64| {
        commands
            .iter()
            .filter(move |c| c.time_s > from && c.time_s < to)
    };
    let inward = between(1.0, 3.0)
        .map(|c| c.joints[1])
        .fold(f64::INFINITY, f64::min);
    assert!(inward < 2.7, "onset: radius {inward}");
    let outward = between(25.0, 27.0).map(|c| c.joints[1]).fold(0.0, f64::max);
    assert!(outward > 3.3, "end: radius {outward}");
    let building_roll = between(1.0, 5.0)
        .map(|c| c.joints[3].abs())
        .fold(0.0, f64::max);
    assert!(
        building_roll > 2f64.to_radians(),
        "roll while building {building_roll}"
    );

    // The conditioned input: the preset's soft limit of 20 m/s² on y, scale 1.
    let conditioned = 20.0 * (input / 20.0).tanh();
    let sustained = commands
        .iter()
        .find(|c| (c.time_s - 24.0).abs() < DT / 2.0)
        .expect("t = 24 s");
    let felt = sustained.cues.specific_force.y;
    assert!(
        (felt - conditioned).abs() <= 0.01 * conditioned.abs(),
        "felt {felt} vs {conditioned}"
    );
    let radius = sustained.joints[1];
    let centripetal_rate = (conditioned.abs() / radius).sqrt();
    let yaw_rate = sustained.cues.angular_velocity.z.abs();
    assert!(
        (yaw_rate - centripetal_rate).abs() <= 0.01 * centripetal_rate,
        "yaw rate {yaw_rate} vs {centripetal_rate} at {radius} m"
    );
    assert!(
        sustained.joints[3].abs() < 0.1f64.to_radians(),
        "roll {}",
        sustained.joints[3]
    );
}

/// The washout curves the cab round a centrifuge's centre: on any other platform the engine
/// refuses it, naming the kind it needs.
#[test]
fn the_spherical_washout_needs_a_centrifuge() {
    let cueing = motion_cueing::CueingConfig::from_toml(
        find(PresetKind::Cueing, "spherical-desdemona")
            .expect("preset")
            .toml,
    )
    .expect("valid");
    let hexapod = motion_cueing::PlatformConfig::from_toml(
        find(PresetKind::Platform, "stewart-utias")
            .expect("preset")
            .toml,
    )
    .expect("valid");
    let err = motion_cueing::Engine::new(&cueing, &hexapod)
        .err()
        .expect("refused")
        .to_string();
    assert!(err.contains("centrifuge"), "{err}");
}
