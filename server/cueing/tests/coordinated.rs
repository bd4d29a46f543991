//! The coordinated washout (Schmidt & Conrad 1970, sec. 4.5) against the properties a–e the paper
//! lists for it and the analytic responses of its linearised loops (Fig. 4.8). The washout is
//! driven directly, as the paper analyses it ("a perfect servo except for the limits", App. A);
//! the whole engine with it is covered by the envelope proptest and the determinism test.
//!
//! Property b (anomalous rotation rates need tuning against the available travel) is a design
//! remark, not a behaviour to test.

mod common;

use common::preset_with;
use motion_cueing::config::CoordinatedConfig;
use motion_cueing::dof::Dof6;
use motion_cueing::frames::{Attitude, STANDARD_GRAVITY, gravity_in_fixed};
use motion_cueing::nalgebra::{Complex, Vector3};
use motion_cueing::presets::PresetKind;
use motion_cueing::washout::Washout;
use motion_cueing::washout::coordinated::{Coordinated, MAX_TILT_RAD};
use motion_cueing::{CueingConfig, VehicleSample};

/// 1 kHz: the felt force uses the second difference of the drive positions, an average
/// acceleration over two steps, so the step must be short next to the 2 Hz test signal (0.6% at
/// 1 kHz).
const DT: f64 = 0.001;

/// The preset with the force soft limit widened to [`FORCE_LIMIT`] on x and y (expected values
/// go through [`conditioned`]; over these inputs tanh bends them by under 0.3%), the inertial
/// washout `ω` replaced by `washout_omega`, and the paper's loop as it analyses it: no
/// `[tilt_limits]` (this project's addition, tested on its own below).
fn config(washout_omega: &str) -> CoordinatedConfig {
    let text = preset_with(
        PresetKind::Cueing,
        "coordinated-ames",
        &[
            ("limit = [2.0, 2.0, 3.0]", "limit = [10.0, 10.0, 1e6]"),
            ("omega = [0.2, 0.2, 0.2]", washout_omega),
            (TILT_LIMITS, ""),
        ],
    );
    match CueingConfig::from_toml(&text).expect("valid") {
        CueingConfig::Coordinated(c) => c,
        other => panic!("coordinated-ames is {other:?}"),
    }
}

/// The preset's `[tilt_limits]` table, removed where the paper's loop is analysed as published.
const TILT_LIMITS: &str = "[tilt_limits]\nrate_deg_s = 30.0\nacceleration_deg_s2 = 200.0\n";

/// The preset's force scale on x and y.
const FORCE_SCALE: f64 = 0.5;
/// The soft limit of [`config`] on x and y, m/s² (the widest whose sustained tilt the washout
/// accepts is g·tan 60° = 17 m/s² for both together).
const FORCE_LIMIT: f64 = 10.0;

/// The conditioned force `L·tanh(k·x/L)` of an x or y input under [`config`].
fn conditioned(x: f64) -> f64 {
    FORCE_LIMIT * (FORCE_SCALE * x / FORCE_LIMIT).tanh()
}

/// One run: `input(t)` → (time, desired pose) per step, from neutral at t = 0.
fn run(
    config: &CoordinatedConfig,
    duration_s: f64,
    input: impl Fn(f64) -> VehicleSample,
) -> Vec<(f64, Dof6)> {
    let mut washout = Coordinated::new(config);
    let steps = (duration_s / DT).round() as u32;
    std::iter::once((0.0, [0.0; 6]))
        .chain((1..=steps).map(|k| {
            let t = f64::from(k) * DT;
            (t, washout.step(&input(t), DT))
        }))
        .collect()
}

/// The velocity of DOF `i` over the last step of a run.
fn last_velocity(run: &[(f64, Dof6)], i: usize) -> f64 {
    let [.., (_, before), (_, last)] = run else {
        panic!("a run of two steps at least");
    };
    (last[i] - before[i]) / DT
}

fn with_force(t: f64, fx: f64, fy: f64) -> VehicleSample {
    let mut s = VehicleSample::at_rest(t);
    s.specific_force = Vector3::new(fx, fy, -STANDARD_GRAVITY);
    s
}

/// The specific force felt in the cab along the washout's own trajectory, at each point but the
/// first and last: the drives' acceleration the second difference of their positions there.
fn felt_forces(run: &[(f64, Dof6)]) -> Vec<(f64, Vector3<f64>)> {
    run.windows(3)
        .map(|w| {
            let ((_, before), (t, m), (_, after)) = (w[0], w[1], w[2]);
            let accel = Vector3::from_fn(|i, _| (after[i] - 2.0 * m[i] + before[i]) / (DT * DT));
            let attitude = Attitude::new(&[m[3], m[4], m[5]]);
            (
                t,
                attitude.fixed_from_platform().transpose() * (accel - gravity_in_fixed()),
            )
        })
        .collect()
}

/// Property c and the linearised pitch loop of Fig. 4.8: with a triple pole at 1 rad/s
/// (`g·K1 = g·K2 = 3`, `g·K3 = 1`) a longitudinal force step `f` gives the drive position
/// `x(t) = f·t²·e^(−t)/2`, back to the null position, while the cab pitches up to `asin(f/g)`
/// in the steady state. The inertial washout is all but removed (ω = 1e-4) to isolate the loop.
/// Tolerance: 1% of the 0.27·f peak, for the small-angle linearisation (f = 0.25 m/s², so the
/// tilt stays under 1.5° and sin differs from its argument by < 0.01%) and the 1 kHz
/// discretisation with its one-step feedback delay (0.06° of phase at the 1 rad/s loop).
#[test]
fn a_longitudinal_step_follows_the_linearised_loop_and_ends_tilted_at_the_null_position() {
    let fx = 0.5;
    let f = conditioned(fx);
    let motion = run(&config("omega = [1e-4, 1e-4, 1e-4]"), 40.0, |t| {
        with_force(t, fx, 0.0)
    });
    let peak = 2.0 * f * (-2.0f64).exp();
    for (t, m) in &motion {
        let expected = f * t * t * (-t).exp() / 2.0;
        assert!(
            (m[0] - expected).abs() <= 0.01 * peak,
            "t = {t}: x = {}, expected {expected}",
            m[0]
        );
    }
    let (_, end) = motion.last().expect("steps");
    assert!(end[0].abs() < 1e-4, "null position: {}", end[0]);
    assert!(last_velocity(&motion, 0).abs() < 1e-4);
    // Steady tilt: g along f* = (f, 0, −g), so tan θ = f/g.
    let theta = (f / STANDARD_GRAVITY).atan();
    assert!(
        (end[4] - theta).abs() < 1e-4 * theta,
        "pitch {} vs {theta}",
        end[4]
    );
    assert!(last_velocity(&motion, 4).abs() < 1e-6);
}

/// Property c with the preset's own inertial washout and a sustained lateral force of 0.1 g:
/// held by tilt (roll left, `tan φ = −f/g`), the cab back at the null position and at rest, the
/// felt lateral force `g·sin(atan(f/g))` (the magnitude of g cannot be scaled, sec. 4.3).
/// Tolerances: 1 mm and 1 mm/s at rest after 60 s (the slowest mode, the 0.2 rad/s washout,
/// has decayed by e^(−12)); 1e-4 relative on the angle and on the felt force.
#[test]
fn a_sustained_lateral_force_is_held_by_tilt_with_the_cab_back_at_null() {
    let fy = 0.1 * STANDARD_GRAVITY / FORCE_SCALE;
    let f = conditioned(fy);
    let motion = run(&config("omega = [0.2, 0.2, 0.2]"), 60.0, |t| {
        with_force(t, 0.0, fy)
    });
    let (_, end) = motion.last().expect("steps");
    for (i, position) in end[..3].iter().enumerate() {
        assert!(position.abs() < 1e-3, "drive {i} at {position}");
        let v = last_velocity(&motion, i);
        assert!(v.abs() < 1e-3, "drive {i} moving {v}");
    }
    let phi = -(f / STANDARD_GRAVITY).atan();
    assert!((end[3] - phi).abs() < 1e-4 * phi.abs(), "roll {}", end[3]);
    let felt = felt_forces(&motion);
    let felt_y = felt.last().expect("steps").1.y;
    let expected = STANDARD_GRAVITY * (f / STANDARD_GRAVITY).atan().sin();
    assert!(
        (felt_y - expected).abs() < 1e-4 * expected,
        "felt {felt_y} vs {expected}"
    );
}

/// Property a: small-amplitude forces are presented at every frequency. Linearised, the felt
/// horizontal force is the drive acceleration plus the tilt's `g·θ`, which is `f*` exactly but
/// for the inertial washout `W(s) = s²/(s² + 2ζωs + ω²)` on the drive: the error transfer is
/// `E(s) = (1 − W(s))·s³/(s + 1)³`. Sinusoids of 0.25 m/s² (scaled) at 0.05, 0.5 and 2 Hz: the
/// RMS error over the last 10 s is within the analytic `|E|·A/√2` plus 1% of the amplitude for
/// the one-step delay and the difference-quotient acceleration (that bound is largest at 0.5 Hz,
/// 9% of the amplitude).
#[test]
fn small_amplitude_forces_are_presented_at_every_frequency() {
    for hz in [0.05, 0.5, 2.0] {
        let omega = 2.0 * std::f64::consts::PI * hz;
        let amplitude = conditioned(0.5);
        let duration = 60.0;
        let motion = run(&config("omega = [0.2, 0.2, 0.2]"), duration, |t| {
            with_force(t, 0.5 * (omega * t).sin(), 0.0)
        });
        let tail: Vec<f64> = felt_forces(&motion)
            .iter()
            .filter(|(t, _)| *t > duration - 10.0)
            .map(|(t, f)| f.x - amplitude * (omega * t).sin())
            .collect();
        let rms = (tail.iter().map(|e| e * e).sum::<f64>() / tail.len() as f64).sqrt();

        let s = Complex::new(0.0, omega);
        let (w, zeta) = (0.2, 1.0);
        let washout = s * s / (s * s + 2.0 * zeta * w * s + w * w);
        let one = Complex::new(1.0, 0.0);
        let error = (one - washout) * s.powi(3) / (s + one).powi(3);
        let bound = error.norm() * amplitude / 2f64.sqrt() + 0.01 * amplitude;
        assert!(rms <= bound, "{hz} Hz: RMS error {rms} > {bound}");
    }
}

/// Property d: rotational rate commands are washed out. A roll-rate pulse (0.2 rad/s for 2 s, a
/// coordinated roll into a bank: no lateral force) first rolls the cab at `K_ω·p` (the cab's
/// initial roll rate is the scaled aircraft rate, within 2%), then the cross-product feedback
/// rolls it back, eliminating the false lateral force of the tilt: after 30 s the roll is under
/// 0.1° and the felt lateral force under 0.01 m/s².
#[test]
fn a_roll_rate_pulse_is_washed_out_and_its_false_force_removed() {
    let cfg = config("omega = [0.2, 0.2, 0.2]");
    let scaled =
        cfg.rotational.limit[0] * (cfg.rotational.scale[0] * 0.2 / cfg.rotational.limit[0]).tanh();
    let motion = run(&cfg, 32.0, |t| {
        let mut s = VehicleSample::at_rest(t);
        s.angular_velocity.x = if t <= 2.0 { 0.2 } else { 0.0 };
        s
    });
    let first_rate = last_velocity(&motion[..2], 3);
    assert!(
        (first_rate - scaled).abs() < 0.02 * scaled,
        "initial roll rate {first_rate} vs {scaled}"
    );
    let peak = motion.iter().map(|(_, m)| m[3].abs()).fold(0.0, f64::max);
    assert!(peak > 0.1 * scaled * 2.0, "the cab did roll: {peak}");
    let (_, end) = motion.last().expect("steps");
    assert!(end[3].abs() < 0.1f64.to_radians(), "roll {}", end[3]);
    let felt = felt_forces(&motion);
    assert!(felt.last().expect("steps").1.y.abs() < 0.01);
}

/// Property e: the third channel washes out the yaw angle about the g vector. With roll and pitch
/// at zero the yaw loop is exactly `ψ(s) = r·s/(s + 0.5)³` for a sustained yaw rate `r` (the
/// preset's triple pole at 0.5 rad/s): `ψ(t) = r·(t − 0.25·t²)·e^(−0.5·t)`, back to 0 although
/// the aircraft keeps turning. Tolerance: 0.5% of the peak for the 1 kHz discretisation.
#[test]
fn yaw_is_washed_out_about_the_g_vector_during_a_steady_turn() {
    let cfg = config("omega = [0.2, 0.2, 0.2]");
    let r =
        cfg.rotational.limit[2] * (cfg.rotational.scale[2] * 0.1 / cfg.rotational.limit[2]).tanh();
    let motion = run(&cfg, 60.0, |t| {
        let mut s = VehicleSample::at_rest(t);
        s.angular_velocity.z = 0.1;
        s
    });
    let expected = |t: f64| r * (t - 0.25 * t * t) * (-0.5 * t).exp();
    let peak = motion
        .iter()
        .map(|(t, _)| expected(*t).abs())
        .fold(0.0, f64::max);
    for (t, m) in &motion {
        assert!(
            (m[5] - expected(*t)).abs() <= 0.005 * peak,
            "t = {t}: ψ = {}, expected {}",
            m[5],
            expected(*t)
        );
        assert!(m[3].abs() < 1e-12 && m[4].abs() < 1e-12);
    }
    assert!(motion.last().expect("steps").1[5].abs() < 0.01 * peak);
}

/// The same sustained lateral force through the whole engine on the platform the washout was
/// designed for, the Ames All-Axis Motion Generator (App. A): the commanded cab ends at the null
/// position and rolled to hold the force, which the pilot feels (to 1%), and the roll gimbal
/// carries the roll (pitch and yaw stay 0, so the gimbal roll is the Euler roll).
#[test]
fn on_the_ames_generator_the_force_is_held_by_the_roll_gimbal_at_the_null_position() {
    let mut engine = ames_engine(
        motion_cueing::presets::find(PresetKind::Cueing, "coordinated-ames")
            .expect("preset")
            .toml,
    );
    let fy = 0.1 * STANDARD_GRAVITY / FORCE_SCALE;
    let mut last = None;
    for k in 0..=6000u32 {
        last = Some(engine.step(&with_force(f64::from(k) * 0.01, 0.0, fy)));
    }
    let c = last.expect("steps");
    assert!(c.pose[1].abs() < 0.01, "lateral drive at {}", c.pose[1]);
    // The soft limit (2 m/s², scale 0.5) turns the 1.96 m/s² request into 2·tanh(0.49).
    let f = 2.0 * (FORCE_SCALE * fy / 2.0).tanh();
    let felt = STANDARD_GRAVITY * (f / STANDARD_GRAVITY).atan().sin();
    assert!(
        (c.cues.specific_force.y - felt).abs() < 0.01 * felt,
        "felt {} vs {felt}",
        c.cues.specific_force.y
    );
    assert!(!c.joints_are_legs);
    assert!(
        (c.joints[5] - c.pose[3]).abs() < 1e-9,
        "roll gimbal {} vs roll {}",
        c.joints[5],
        c.pose[3]
    );
}

/// At the tilt clamp the loop still washes out: a roll rate held above what the proportional
/// term can restore (a 10 rad/s rate limit, so the scaled rate is 5 rad/s against the loop's 3/s)
/// drives the washout's cab to its 60° clamp ([`MAX_TILT_RAD`]), the networks' integrals bring
/// it back upright while the rate is still held (property d). Stopping the rate is a step of the
/// opposite sign, which swings the cab to the opposite clamp the same way, and 50 s later it is
/// within 1° of neutral: the clamp leaves the loop's washout working in both directions.
#[test]
fn the_loop_washes_out_even_from_the_tilt_clamp() {
    let text = preset_with(
        PresetKind::Cueing,
        "coordinated-ames",
        &[
            ("limit = [1.0, 1.0, 1.0]", "limit = [10.0, 10.0, 10.0]"),
            (TILT_LIMITS, ""),
        ],
    );
    let CueingConfig::Coordinated(cfg) = CueingConfig::from_toml(&text).expect("valid") else {
        panic!("coordinated-ames is coordinated");
    };
    let motion = run(&cfg, 70.0, |t| {
        let mut s = VehicleSample::at_rest(t);
        s.angular_velocity.x = if t <= 20.0 { 10.0 } else { 0.0 };
        s
    });
    let roll = |from: f64, to: f64| {
        motion
            .iter()
            .filter(move |(t, _)| (from..to).contains(t))
            .map(|(_, m)| m[3])
    };
    let peak = roll(0.0, 20.0).fold(0.0, f64::max);
    assert!(
        (peak - MAX_TILT_RAD).abs() < 1e-12,
        "reached the clamp: {peak}"
    );
    let at_release = roll(19.9, 20.0).next_back().expect("steps");
    assert!(
        at_release.abs() < 1f64.to_radians(),
        "upright under the rate: {at_release}"
    );
    let swing = roll(20.0, 70.0).fold(0.0, f64::min);
    assert!(
        (swing + MAX_TILT_RAD).abs() < 1e-12,
        "the opposite clamp: {swing}"
    );
    let end = roll(69.9, 70.1).next_back().expect("steps");
    assert!(
        end.abs() < 1f64.to_radians(),
        "roll {end} 50 s after release"
    );
}

/// The whole engine on the Ames generator with the cueing TOML `cueing`.
fn ames_engine(cueing: &str) -> motion_cueing::Engine {
    common::engine(
        cueing,
        motion_cueing::presets::find(PresetKind::Platform, "ames-aamg")
            .expect("preset")
            .toml,
    )
}

/// `[tilt_limits]`: on a 0.2 g lateral force step the K1 term asks a step in roll rate, which
/// the Ames generator's gimbals (6 rad/s²) cannot follow. Without the limits the envelope limits
/// the roll for some twenty rows; with the preset's, the washout's own tilt stays inside the
/// limits and the drives present what it has not reached yet, so no row is limited and the cab
/// feels what the washout asks: the felt lateral force equals the force of the washout's own
/// trajectory (its poses' second differences, at the same attitude) to 1e-9, while the tilt
/// stays under 30 °/s and its second difference under 200 °/s².
#[test]
fn tilt_limits_keep_a_force_step_inside_the_platform_so_the_envelope_passes_it_through() {
    let limited = |cueing: &str| {
        let mut engine = ames_engine(cueing);
        (0..=2000u32)
            .filter(|&k| {
                let t = f64::from(k) * 0.005;
                let fy = if t >= 1.0 {
                    -0.2 * STANDARD_GRAVITY
                } else {
                    0.0
                };
                !engine.step(&with_force(t, 0.0, fy)).flags.is_empty()
            })
            .count()
    };
    let preset = motion_cueing::presets::find(PresetKind::Cueing, "coordinated-ames")
        .expect("preset")
        .toml;
    let without = preset_with(PresetKind::Cueing, "coordinated-ames", &[(TILT_LIMITS, "")]);
    assert!(
        limited(&without) > 10,
        "without the limits the envelope acts"
    );
    assert_eq!(
        limited(preset),
        0,
        "with them it passes the washout through"
    );

    let CueingConfig::Coordinated(cfg) = CueingConfig::from_toml(preset).expect("valid") else {
        panic!("coordinated-ames is coordinated");
    };
    let mut washout = Coordinated::new(&cfg);
    let mut engine = ames_engine(preset);
    let dt = 0.005;
    let mut poses = vec![[0.0; 6]];
    let mut felt = Vec::new();
    for k in 1..=2000u32 {
        let t = f64::from(k) * dt;
        let fy = if t >= 1.0 {
            -0.2 * STANDARD_GRAVITY
        } else {
            0.0
        };
        poses.push(washout.step(&with_force(t, 0.0, fy), dt));
        felt.push(engine.step(&with_force(t, 0.0, fy)).cues);
    }
    for (k, w) in poses.windows(3).enumerate() {
        let accel = Vector3::from_fn(|i, _| (w[2][i] - 2.0 * w[1][i] + w[0][i]) / (dt * dt));
        let attitude = Attitude::new(&[w[1][3], w[1][4], w[1][5]]);
        let expected = attitude.fixed_from_platform().transpose() * (accel - gravity_in_fixed());
        // The engine's cue at its command k + 2 is the one at the washout's pose k + 1.
        let cue = &felt[k + 1];
        assert!((cue.specific_force.y - expected.y).abs() < 1e-9, "step {k}");
        let rate = (w[2][3] - w[1][3]) / dt;
        let acceleration = (w[2][3] - 2.0 * w[1][3] + w[0][3]) / (dt * dt);
        assert!(
            rate.abs() <= 30f64.to_radians() * (1.0 + 1e-9),
            "roll rate {rate}"
        );
        assert!(
            acceleration.abs() <= 200f64.to_radians() * (1.0 + 1e-6),
            "roll acceleration {acceleration}"
        );
    }
}

/// On every bundled maneuver the preset on the platform it was designed for is limited on under
/// 1% of the rows (the fidelity report's limited fraction; 23–52% before the envelope judged
/// positions and the tilt was limited in the washout): the envelope is a last resort, not the
/// usual path.
#[test]
fn on_the_bundled_maneuvers_the_envelope_is_a_last_resort() {
    let preset = motion_cueing::presets::find(PresetKind::Cueing, "coordinated-ames")
        .expect("preset")
        .toml;
    for name in common::BUNDLED {
        let mut engine = ames_engine(preset);
        for s in common::bundled(name) {
            engine.step(&s);
        }
        let fraction = engine.report().limited_fraction;
        assert!(
            fraction < 0.01,
            "{name}: limited on {:.1}% of the rows",
            100.0 * fraction
        );
    }
}
