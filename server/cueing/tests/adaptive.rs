//! The adaptive washout (`algorithm = "adaptive"`) judged on what the Langley ground-handling
//! paper (NASA TP 1983) says the steepest-descent adaptive washout does, to choose its tilt law
//! among the three candidates Table II admits and this project's combination of two of them:
//! each claim is a function, run on every candidate; the preset's law passes them all and every
//! other candidate fails at least one. Rates are the
//! washout's own angles' finite differences; thresholds are Machado & Góes Table 1 (roll 3.0 °/s,
//! pitch 3.6 °/s).

use motion_cueing::VehicleSample;
use motion_cueing::config::{CueingConfig, TiltLaw};
use motion_cueing::filter::FirstOrder;
use motion_cueing::frames::STANDARD_GRAVITY;
use motion_cueing::presets::{PresetKind, find};
use motion_cueing::washout::Washout;
use motion_cueing::washout::adaptive::{Adaptive, AdaptiveParameters};

const DT_S: f64 = 0.005;
const ROLL_THRESHOLD_RAD_S: f64 = 3.0 * std::f64::consts::PI / 180.0;
const PITCH_THRESHOLD_RAD_S: f64 = 3.6 * std::f64::consts::PI / 180.0;
const LAWS: [TiltLaw; 4] = [
    TiltLaw::ForceGain,
    TiltLaw::FirstOrderTilt,
    TiltLaw::RateAndForceGain,
    TiltLaw::RateGainAndFirstOrderTilt,
];

fn config(law: TiltLaw, adapting: bool) -> motion_cueing::config::AdaptiveConfig {
    let text = find(PresetKind::Cueing, "adaptive-langley")
        .expect("preset")
        .toml;
    let Ok(CueingConfig::Adaptive(mut c)) = CueingConfig::from_toml(text) else {
        panic!("adaptive-langley is adaptive");
    };
    c.tilt_law = law;
    if !adapting {
        for channel in [&mut c.longitudinal, &mut c.lateral] {
            channel.lambda.gain = 0.0;
            channel.delta.gain = 0.0;
        }
    }
    c
}

/// Poses and parameters of a run of `seconds` with the samples `at(t)`.
fn run(
    law: TiltLaw,
    adapting: bool,
    seconds: f64,
    at: impl Fn(f64) -> VehicleSample,
) -> (Vec<[f64; 6]>, Vec<AdaptiveParameters>) {
    let mut washout = Adaptive::new(&config(law, adapting));
    (0..(seconds / DT_S).round() as u32)
        .map(|k| {
            let pose = washout.step(&at(f64::from(k) * DT_S), DT_S);
            (pose, washout.parameters())
        })
        .unzip()
}

fn rates(poses: &[[f64; 6]], dof: usize) -> Vec<f64> {
    poses
        .windows(2)
        .map(|w| (w[1][dof] - w[0][dof]) / DT_S)
        .collect()
}

fn rate_pulse(axis: usize, rad_s: f64, from_s: f64, to_s: f64) -> impl Fn(f64) -> VehicleSample {
    move |t| {
        let mut s = VehicleSample::at_rest(t);
        if (from_s..to_s).contains(&t) {
            s.angular_velocity[axis] = rad_s;
        }
        s
    }
}

fn max(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(f64::MIN, f64::max)
}

fn min(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(f64::MAX, f64::min)
}

/// Fig. 3: a 1 s pulse of 0.1 rad/s in roll, then in pitch, is presented (at least 80 % of the
/// initial gain's share) and ends without a reversed rate above the threshold. (After the pulse
/// only the force-driven part of the tilt rate is left, which `[tilt]` holds to 2.5 °/s: the
/// reversal half holds for every law; the presenting half tells them apart.)
fn rate_pulses_end_without_a_reversed_cue(law: TiltLaw) -> Result<(), String> {
    let initial = config(law, true);
    for (axis, dof, gain, threshold) in [
        (0, 3, initial.lateral.lambda.initial, ROLL_THRESHOLD_RAD_S),
        (
            1,
            4,
            initial.longitudinal.lambda.initial,
            PITCH_THRESHOLD_RAD_S,
        ),
    ] {
        let (poses, _) = run(law, true, 12.0, rate_pulse(axis, 0.1, 1.0, 2.0));
        let r = rates(&poses, dof);
        let presented = max(r[..(2.0 / DT_S) as usize].iter().map(|v| v.abs()));
        if presented < 0.8 * gain * 0.1 {
            return Err(format!(
                "axis {axis}: the pulse is presented at {presented} rad/s"
            ));
        }
        let reversed = -min(r[(2.0 / DT_S) as usize..].iter().copied());
        if reversed > threshold {
            return Err(format!(
                "axis {axis}: reversed at {reversed} rad/s after the pulse"
            ));
        }
    }
    Ok(())
}

/// Washout: 20 s after those pulses the cab is level again (within 0.1°); a cab left tilted
/// presents a false sustained force.
fn the_cab_comes_back_level(law: TiltLaw) -> Result<(), String> {
    for (axis, dof) in [(0, 3), (1, 4)] {
        let (poses, _) = run(law, true, 22.0, rate_pulse(axis, 0.1, 1.0, 2.0));
        let left = poses.last().expect("stepped")[dof];
        if left.abs() > 0.1f64.to_radians() {
            return Err(format!("axis {axis}: left at {:.2}°", left.to_degrees()));
        }
    }
    Ok(())
}

/// Fig. 4: an aileron pulse, a half sine of roll rate (0.15 rad/s over 4 s: its acceleration
/// reverses at the middle, as the paper's at 8 s). The aircraft's roll-acceleration reversal is
/// as large as its onset; the washout's is at most 0.8 of its own onset.
fn an_aileron_pulses_reversal_is_largely_ignored(law: TiltLaw) -> Result<(), String> {
    let (poses, _) = run(law, true, 16.0, |t| {
        let mut s = VehicleSample::at_rest(t);
        if (6.0..10.0).contains(&t) {
            s.angular_velocity.x = 0.15 * (std::f64::consts::PI * (t - 6.0) / 4.0).sin();
        }
        s
    });
    let r = rates(&poses, 3);
    let acceleration: Vec<f64> = r.windows(2).map(|w| (w[1] - w[0]) / DT_S).collect();
    let onset = max(acceleration.iter().copied());
    let reversal = -min(acceleration.iter().copied());
    if onset <= 0.0 || reversal > 0.8 * onset {
        return Err(format!("onset {onset:.4}, reversal {reversal:.4} rad/s²"));
    }
    Ok(())
}

/// "Sustained translational cues ... by tilting the pilot ... with a rate below the pilot's
/// sense threshold; the onset ... by translational motion until the tilt angle is obtained": a
/// held 1 m/s² surge is, after 40 s, presented by tilt alone (g·θ within 1 % of the conditioned
/// force, the translation back within 1 cm), and the tilt never turned faster than the
/// threshold.
fn a_sustained_force_is_held_by_tilt_below_the_threshold(law: TiltLaw) -> Result<(), String> {
    let (poses, _) = run(law, true, 40.0, |t| {
        let mut s = VehicleSample::at_rest(t);
        if t >= 1.0 {
            s.specific_force.x = 1.0;
        }
        s
    });
    let c = config(law, true).input_conditioning;
    let demand = c.scale[0] * c.breakpoint[0] * (1.0 / c.breakpoint[0]).tanh();
    let last = poses.last().expect("stepped");
    let by_tilt = STANDARD_GRAVITY * last[4];
    let fastest = max(rates(&poses, 4).iter().map(|v| v.abs()));
    if (by_tilt - demand).abs() > 0.01 * demand || last[0].abs() > 0.01 {
        return Err(format!(
            "tilt presents {by_tilt:.4} of {demand:.4} m/s², surge left at {:.4} m",
            last[0]
        ));
    }
    if fastest > PITCH_THRESHOLD_RAD_S {
        return Err(format!("the tilt turned at {:.2}°/s", fastest.to_degrees()));
    }
    Ok(())
}

/// A claim of the paper, checked on one tilt law.
type Claim = fn(TiltLaw) -> Result<(), String>;

const CLAIMS: [(&str, Claim); 4] = [
    (
        "rate pulses end without a reversed cue",
        rate_pulses_end_without_a_reversed_cue,
    ),
    ("the cab comes back level", the_cab_comes_back_level),
    (
        "an aileron pulse's reversal is largely ignored",
        an_aileron_pulses_reversal_is_largely_ignored,
    ),
    (
        "a sustained force is held by tilt",
        a_sustained_force_is_held_by_tilt_below_the_threshold,
    ),
];

/// The preset's law does what the paper says; each other candidate fails something it says.
#[test]
fn the_presets_tilt_law_is_the_one_candidate_that_does_what_the_paper_says() {
    let preset = config(TiltLaw::RateGainAndFirstOrderTilt, true).tilt_law;
    let mut report = Vec::new();
    for law in LAWS {
        let failed: Vec<String> = CLAIMS
            .iter()
            .filter_map(|(name, claim)| claim(law).err().map(|e| format!("{name}: {e}")))
            .collect();
        println!("{law:?}: {failed:?}");
        report.push((law, failed));
    }
    for (law, failed) in &report {
        if *law == preset {
            assert!(failed.is_empty(), "the preset's {law:?} fails: {failed:?}");
        } else {
            assert!(!failed.is_empty(), "{law:?} passes every claim too");
        }
    }
}

/// The contrast of Fig. 3: a linear first-order washout (break 1 rad/s) of the same pulse
/// reverses by `0.1·(1 − e^(−1))` = 0.063 rad/s when the pulse ends, above the roll threshold.
#[test]
fn a_linear_first_order_washout_reverses_above_the_threshold() {
    let mut linear = FirstOrder::new(1.0);
    let mut after = 0.0f64;
    for k in 0..2400u32 {
        let t = f64::from(k) * DT_S;
        let out = linear.step_high_pass(if (1.0..2.0).contains(&t) { 0.1 } else { 0.0 }, DT_S);
        if t >= 2.0 {
            after = after.min(out);
        }
    }
    let expected = -0.1 * (1.0 - (-1.0f64).exp());
    assert!((after - expected).abs() < 1e-3, "{after}");
    assert!(-after > ROLL_THRESHOLD_RAD_S);
}

/// The adaptation shrinks the motion as it grows and relaxes back: a 2 m/s² lateral block for
/// 5 s moves the base less than the same washout with its adaptive gains frozen, δ_y falls
/// below its initial value while it lasts, and 60 s later all six parameters are back within
/// 1 %.
#[test]
fn the_adaptation_shrinks_large_motion_and_relaxes_back() {
    let block = |t: f64| {
        let mut s = VehicleSample::at_rest(t);
        if (1.0..6.0).contains(&t) {
            s.specific_force.y = 2.0;
        }
        s
    };
    let law = TiltLaw::RateGainAndFirstOrderTilt;
    let (adapting, parameters) = run(law, true, 66.0, block);
    let (frozen, _) = run(law, false, 66.0, block);
    let peak = |poses: &[[f64; 6]]| max(poses.iter().map(|p| p[1].abs()));
    println!(
        "peak sway {} adapting, {} frozen",
        peak(&adapting),
        peak(&frozen)
    );
    assert!(peak(&adapting) < 0.95 * peak(&frozen));
    let initial = config(law, true);
    let lowest = min(parameters.iter().map(|p| p.lateral[1]));
    println!("lowest delta_y {lowest}");
    assert!(lowest < 0.95 * initial.lateral.delta.initial);
    let last = parameters.last().expect("stepped");
    for (now, at_start) in [
        (last.lateral[0], initial.lateral.lambda.initial),
        (last.lateral[1], initial.lateral.delta.initial),
        (last.longitudinal[0], initial.longitudinal.lambda.initial),
        (last.longitudinal[1], initial.longitudinal.delta.initial),
        (last.vertical, initial.vertical.eta.initial),
        (last.yaw, initial.yaw.eta.initial),
    ] {
        assert!(
            (now - at_start).abs() <= 0.01 * at_start,
            "{now} vs {at_start}"
        );
    }
}
