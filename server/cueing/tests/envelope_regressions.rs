//! One regression test per defect the outside audit found in the envelope: each checks the
//! emitted commands from outside ([`motion_cueing::audit`]) on the case that showed it.

mod common;

use motion_cueing::audit::{Audit, Sent};
use motion_cueing::frames::STANDARD_GRAVITY;
use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{Command, Engine, VehicleSample};

fn engine(cueing: &str, platform: &str) -> Engine {
    common::engine(
        find(PresetKind::Cueing, cueing).expect("preset").toml,
        find(PresetKind::Platform, platform).expect("preset").toml,
    )
}

/// Judges `c`, panicking with the violation.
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

/// Parks until neutral, judging each command; the time taken, s.
fn park(engine: &mut Engine, audit: &mut Audit) -> f64 {
    let (dt, bound) = (0.01, engine.parking_bound_s(0.01));
    let mut t = engine.last_command().time_s;
    let mut ticks = 0u32;
    while !engine.is_at_neutral() {
        ticks += 1;
        assert!(
            f64::from(ticks) * dt <= bound,
            "not parked within {bound} s"
        );
        t += dt;
        let c = engine.park(t);
        judge(audit, &c);
    }
    f64::from(ticks) * dt
}

/// (1) Rejoining the washout without a jump: in severe turbulence (the bundled turbulence, every
/// deviation tripled) the classical washout on the Ames generator and the UTIAS hexapod, and the
/// coordinated one on the Langley VMS, are limited and rejoin dozens of times; the rows where a
/// coordinate's flag cleared were where its position jumped back onto the washout (the
/// coordinated washout on the Ames generator, before its tilt was limited, by 1.79× the roll
/// acceleration limit). Every command inside, every rejoin too.
#[test]
fn rejoining_the_washout_keeps_the_differences_inside() {
    for (cueing, platform) in [
        ("moog-mb-e", "ames-aamg"),
        ("moog-mb-e", "stewart-utias"),
        ("coordinated-ames", "langley-vms"),
    ] {
        let mut engine = engine(cueing, platform);
        let mut audit = Audit::new(engine.platform(), 0.1);
        let mut rejoins = 0;
        let mut previous_flags = 0u8;
        for mut s in common::bundled("b747_turbulence") {
            s.specific_force.x *= 3.0;
            s.specific_force.y *= 3.0;
            s.specific_force.z = -STANDARD_GRAVITY + 3.0 * (s.specific_force.z + STANDARD_GRAVITY);
            s.angular_velocity *= 3.0;
            let c = engine.step(&s);
            judge(&mut audit, &c);
            rejoins += (previous_flags & !c.flags.0 & 0x3f).count_ones();
            previous_flags = c.flags.0;
        }
        assert!(
            rejoins > 20,
            "{cueing} on {platform}: rejoined {rejoins} times"
        );
    }
}

/// (2) The centrifuge brakes in its own joints. A 0.5 g lateral G-load block of 3 s and of 5 s
/// (the shape of Wentink et al. Fig. 7) on the G-load preset is presented without the envelope
/// limiting a single row (the pose-space envelope braked x and y at about 3.7 m and limited some
/// 1000 rows with 0.4–1.2 g of false longitudinal cue), the felt longitudinal force no larger
/// than the arm's spin-up gives (its 30°/s² centrifugal acceleration at up to 4 m: 0.21 g). A
/// 1.5 g block, far beyond the preset, drives the radius to the real 4 m stop.
#[test]
fn the_centrifuge_holds_a_g_load_until_its_real_stops() {
    for (g_load, seconds) in [(0.5, 3.0), (0.5, 5.0), (1.5, 5.0)] {
        let mut engine = engine("spherical-desdemona-g-load", "desdemona");
        let mut audit = Audit::new(engine.platform(), 0.1);
        let (mut limited, mut false_cue, mut radius) = (0, 0.0_f64, 0.0_f64);
        for k in 0..3000u32 {
            let t = f64::from(k) * 0.005;
            let mut s = VehicleSample::at_rest(t);
            if (1.0..1.0 + seconds).contains(&t) {
                s.specific_force.y = -g_load * STANDARD_GRAVITY;
            }
            let c = engine.step(&s);
            judge(&mut audit, &c);
            limited += usize::from(!c.flags.is_empty());
            false_cue = false_cue.max(c.cues.specific_force.x.abs() / STANDARD_GRAVITY);
            radius = radius.max(c.joints[1]);
        }
        if g_load < 1.0 {
            assert_eq!(limited, 0, "{g_load} g for {seconds} s: limited");
            assert!(
                false_cue < 0.21,
                "{g_load} g: {false_cue} g of false longitudinal cue"
            );
        } else {
            assert!(
                radius > 3.99,
                "{g_load} g: braked at {radius} m, short of the stop"
            );
        }
        park(&mut engine, &mut audit);
    }
}

/// (3) With lead compensation the legs sent are the servo pose's, not the pose's (they were the
/// uncompensated pose's), inside their stroke; the audit checks every command's joints against
/// the kinematics of what is sent.
#[test]
fn with_lead_compensation_the_legs_follow_the_servo_pose() {
    let platform = common::preset_with(
        PresetKind::Platform,
        "stewart-utias",
        &[(
            "[hexapod]",
            "[motion.lead_compensation]\na1_s = [0.05, 0.05, 0.05, 0.05, 0.05, 0.05]\n\
             a2_s2 = [0.002, 0.002, 0.002, 0.002, 0.002, 0.002]\n\n[hexapod]",
        )],
    );
    let mut engine = common::engine(
        find(PresetKind::Cueing, "moog-mb-e").expect("preset").toml,
        &platform,
    );
    let mut audit = Audit::new(engine.platform(), 0.1);
    let mut compensated = 0;
    for s in common::bundled("b747_turn_entries") {
        let c = engine.step(&s);
        judge(&mut audit, &c);
        let servo = c.servo_pose.expect("lead compensation");
        let kinematics = &engine.platform().kinematics;
        assert_eq!(c.joints, kinematics.joints(&servo));
        compensated += usize::from(c.joints != kinematics.joints(&c.pose));
    }
    assert!(
        compensated > 1000,
        "the lead moved the legs on {compensated} rows"
    );
}

/// (7) No stuck poses. A violent random walk drove the UTIAS hexapod to about 17° of roll with
/// every flag set, and neither parking nor the washout ever moved it again (a leg at the end of
/// its stroke could not move back). Now, after 25 s at rest the command is back on the washout's
/// output (no flag), and parking from right after the walk reaches neutral within the bound the
/// envelope states.
#[test]
fn after_a_violent_random_walk_the_platform_rejoins_the_washout_and_parks() {
    let walk = |seed: u64| {
        let mut state = seed;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (mut f, mut w) = ([0.0; 3], [0.0; 3]);
        (1..=4000u32)
            .map(|k| {
                for i in 0..3 {
                    f[i] = (f[i] + 6.0 * next()).clamp(-40.0, 40.0);
                    w[i] = (w[i] + 0.6 * next()).clamp(-3.0, 3.0);
                }
                let mut s = VehicleSample::at_rest(f64::from(k) * 0.005);
                s.specific_force = [f[0], f[1], f[2] - 9.81].into();
                s.angular_velocity = w.into();
                s
            })
            .collect::<Vec<_>>()
    };
    for seed in 1..=6u64 {
        for platform in ["stewart-utias", "moog-mb-e-6dof-24", "langley-vms"] {
            let samples = walk(seed);
            // Parking straight after the walk.
            let mut engine = engine("coordinated-ames", platform);
            let mut audit = Audit::new(engine.platform(), 0.1);
            for s in &samples {
                judge(&mut audit, &engine.step(s));
            }
            park(&mut engine, &mut audit);
            // Or 25 s at rest first: back on the washout's output.
            let mut engine = self::engine("coordinated-ames", platform);
            let mut audit = Audit::new(engine.platform(), 0.1);
            let mut last = None;
            for k in 0..9000u32 {
                let s = samples
                    .get(k as usize)
                    .copied()
                    .unwrap_or_else(|| VehicleSample::at_rest(f64::from(k + 1) * 0.005));
                let c = engine.step(&s);
                judge(&mut audit, &c);
                last = Some(c);
            }
            let last = last.expect("commands");
            assert!(
                last.flags.is_empty(),
                "{platform} seed {seed}: still limited {:#b}",
                last.flags.0
            );
        }
    }
}

/// (7) Parking from a 0.5 g orbit on Desdemona (it froze at the 1 m inner radius) reaches neutral,
/// the arm by whole turns, within the bound.
#[test]
fn parking_from_an_orbit_reaches_neutral() {
    let mut engine = engine("spherical-desdemona-g-load", "desdemona");
    let mut audit = Audit::new(engine.platform(), 0.1);
    for k in 0..2000u32 {
        let mut s = VehicleSample::at_rest(f64::from(k) * 0.005);
        s.specific_force.y = -0.5 * STANDARD_GRAVITY;
        judge(&mut audit, &engine.step(&s));
    }
    assert!(
        engine.last_command().cues.angular_velocity.z.abs() > 1.0,
        "orbiting"
    );
    let took = park(&mut engine, &mut audit);
    assert!(took > 0.5, "parking took {took} s");
}

/// (8) Irregular steps: a chirp sampled at random 3–12 ms steps broke the acceleration limits on
/// most pairs (by up to 1.75×). The classical washouts on the UTIAS hexapod and the coordinated
/// one on the Langley VMS, which the chirp drives into their limits, judged.
#[test]
fn irregular_steps_keep_every_difference_inside() {
    let mut state = 11u64;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut t = 0.0;
    let mut samples = Vec::new();
    while t < 30.0 {
        t += 0.003 + 0.009 * next();
        let phase = 2.0 * std::f64::consts::PI * (0.1 * t + 0.05 * t * t);
        let mut s = VehicleSample::at_rest(t);
        s.specific_force.x = 4.0 * phase.sin();
        s.specific_force.y = 3.0 * phase.cos();
        s.angular_velocity.x = 0.3 * (1.3 * phase).sin();
        samples.push(s);
    }
    for (cueing, platform) in [
        ("moog-mb-e", "stewart-utias"),
        ("classical-third-order", "stewart-utias"),
        ("coordinated-ames", "langley-vms"),
    ] {
        let mut engine = engine(cueing, platform);
        let mut audit = Audit::new(engine.platform(), 0.1);
        let mut limited = 0;
        for s in &samples {
            let c = engine.step(s);
            judge(&mut audit, &c);
            limited += usize::from(!c.flags.is_empty());
        }
        assert!(
            limited > 100,
            "{cueing} on {platform}: limited on {limited} rows"
        );
    }
}

/// (7) Parking from the legs' stroke in a corner stays within the stated bound at any tick: the
/// classical washout blasts the Langley VMS into a corner for 0.3 s and coasts there on refused
/// samples, then parks. The legs' first box bound never credited the DOFs that relieve them, and
/// yaw, which sets the bound, was served last: parking took 1.8× the bound at 0.1 ms ticks.
#[test]
fn parking_from_the_stroke_stays_within_the_bound_at_any_tick() {
    for tick in [0.01, 0.001, 0.0001] {
        let mut engine = engine("classical-third-order", "langley-vms");
        let mut audit = Audit::new(engine.platform(), 0.1);
        let mut t = 0.0;
        for _ in 0..60 {
            t += 0.005;
            let mut s = VehicleSample::at_rest(t);
            s.specific_force = [-20.0, -20.0, -15.81].into();
            s.angular_velocity = [-1.0, -1.0, -1.0].into();
            judge(&mut audit, &engine.step(&s));
        }
        for _ in 0..200 {
            t += 0.1;
            let mut s = VehicleSample::at_rest(t);
            s.specific_force.x = f64::NAN;
            judge(&mut audit, &engine.step(&s));
        }
        let bound = engine.parking_bound_s(tick);
        let mut ticks = 0u32;
        let mut stroke_limited = 0u32;
        while !engine.is_at_neutral() {
            ticks += 1;
            assert!(
                f64::from(ticks) * tick <= bound,
                "tick {tick}: not parked within {bound} s"
            );
            t += tick;
            let c = engine.park(t);
            stroke_limited += u32::from(c.flags.contains(64));
            judge(&mut audit, &c);
        }
        assert!(stroke_limited > 0, "tick {tick}: started at the stroke");
    }
}

/// (8) The finest steps a session may use: a violent random walk at 10 kHz (forces to ±55 m/s²,
/// rates to ±5.5 rad/s, changed every 5 ms) on the Ames generator, the Langley VMS and Desdemona.
/// Braking over a whole stroke at 0.1 ms steps let rounding creep past the end of the travel and
/// broke the acceleration limit by up to 4 %.
#[test]
fn ten_kilohertz_keeps_every_difference_inside() {
    for (cueing, platform) in [
        ("coordinated-ames", "ames-aamg"),
        ("moog-mb-e", "langley-vms"),
        ("spherical-desdemona", "desdemona"),
    ] {
        let mut engine = engine(cueing, platform);
        let mut audit = Audit::new(engine.platform(), 0.1);
        let mut state = 100u64;
        let mut next = move || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (mut f, mut w) = ([0.0; 3], [0.0; 3]);
        for k in 1..=150_000u32 {
            if k % 50 == 0 {
                for i in 0..3 {
                    f[i] = (f[i] + 12.0 * next()).clamp(-55.0, 55.0);
                    w[i] = (w[i] + 1.2 * next()).clamp(-5.5, 5.5);
                }
            }
            let mut s = VehicleSample::at_rest(f64::from(k) * 1e-4);
            s.specific_force = [f[0], f[1], f[2] - 9.81].into();
            s.angular_velocity = w.into();
            judge(&mut audit, &engine.step(&s));
        }
        assert!(
            engine.report().limited > 1000,
            "{cueing} on {platform}: driven into the limits"
        );
    }
}
