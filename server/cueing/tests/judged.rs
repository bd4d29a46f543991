//! Every command the engine emits, judged from outside its own bookkeeping by
//! [`motion_cueing::audit`]: the finite-difference velocity and acceleration of the limited
//! coordinates (the pose on a hexapod, the joints on a gimbal platform or a centrifuge), the
//! travel of every joint, the joints' agreement with what is sent, no NaN — for every washout on
//! every platform preset it can drive, on every bundled maneuver and on synthetic ones (a chirp
//! at random 3–12 ms steps, a violent random walk then rest, force steps, a lateral G-load block,
//! severe turbulence, bad input of every kind), engaging from neutral as a session does and
//! parking to neutral at the end within the bound the envelope states. After the random walk
//! calms, the command must be back on the washout's output. Beside the audit: the velocity and
//! acceleration reported with each command are the pose's own divided differences, the cues are
//! finite, and every refused sample is counted. The tolerance is the audit's (1e-6 of a limit,
//! for rounding).

mod common;

use motion_cueing::audit::{Audit, Sent};
use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{Blend, Command, Engine, VehicleSample};
use proptest::prelude::*;

/// Every washout preset with the platforms it drives.
const PAIRS: &[(&str, &[&str])] = &[
    ("moog-mb-e", HEXAPODS_AND_SERIAL),
    ("classical-third-order", HEXAPODS_AND_SERIAL),
    ("coordinated-ames", HEXAPODS_AND_SERIAL),
    ("fixed-base", HEXAPODS_AND_SERIAL),
    ("spherical-desdemona", &["desdemona"]),
    ("spherical-desdemona-g-load", &["desdemona"]),
    (
        "classical-langley",
        &["langley-vms", "stewart-utias", "sph-utias"],
    ),
    ("classical-langley-ground", HEXAPODS_AND_SERIAL),
    (
        "coordinated-ames+ground",
        &["langley-vms", "stewart-utias", "ames-aamg"],
    ),
    ("adaptive-langley", HEXAPODS_AND_SERIAL),
    (
        "adaptive-langley-ground",
        &["langley-vms", "stewart-utias", "hpr-utias"],
    ),
    // Each kind of platform once (the plan costs more to fly than a filter).
    (
        "mpc-perceived",
        &[
            "stewart-utias+lead",
            "moog-mb-e-6dof-24",
            "sph-utias+hf",
            "langley-vms",
            "ames-aamg",
            "desdemona",
        ],
    ),
];

const HEXAPODS_AND_SERIAL: &[&str] = &[
    "stewart-utias",
    "stewart-utias+lead",
    "moog-mb-e-6dof-24",
    "sph-utias",
    "sph-utias+hf",
    "hpr-utias",
    "langley-vms",
    "ames-aamg",
    "ames-aamg+lead",
    "desdemona",
];

/// Engage time of a session by default, s.
const ENGAGE_S: f64 = 2.0;

/// Parking ticks, s: a session's default 100 Hz, and its fastest and slowest (10 kHz, 10 Hz).
const PARK_TICKS_S: [f64; 4] = [0.01, 0.0001, 0.001, 0.1];

/// Largest accepted step of the presets' input bounds, s.
const MAX_STEP_S: f64 = 0.1;

/// A strong lead compensation on every DOF (Schmidt & Conrad App. A, eq. A.1).
const LEAD: &str = "[motion.lead_compensation]\na1_s = [0.1, 0.1, 0.1, 0.1, 0.1, 0.1]\n\
                    a2_s2 = [0.005, 0.005, 0.005, 0.005, 0.005, 0.005]\n\n";

/// A platform preset's TOML; `+lead` adds [`LEAD`], `sph-utias+hf` is the SPH with the HF
/// emulator (its centre of rotation 1.25 m behind the head moves the reference point the most).
fn platform_text(name: &str) -> String {
    match name {
        "sph-utias+hf" => common::preset_with(
            PresetKind::Platform,
            "sph-utias",
            &[(
                "cg_m = [0.0, 0.0, -1.3]",
                "cg_m = [0.0, 0.0, -1.3]\nhf_emulator = { lever_arm_m = [1.25, 0.0, 0.0] }",
            )],
        ),
        "stewart-utias+lead" => common::preset_with(
            PresetKind::Platform,
            "stewart-utias",
            &[("[hexapod]", &format!("{LEAD}[hexapod]"))],
        ),
        "ames-aamg+lead" => common::preset_with(
            PresetKind::Platform,
            "ames-aamg",
            &[("[gimbal]", &format!("{LEAD}[gimbal]"))],
        ),
        preset => find(PresetKind::Platform, preset)
            .expect("preset")
            .toml
            .to_owned(),
    }
}

fn engine(cueing: &str, platform: &str) -> Engine {
    common::engine(&common::cueing_text(cueing), &platform_text(platform))
}

/// The command's reported velocity and acceleration are the pose's divided differences from the
/// previous command (a repeated command, across a break, repeats them), and its cues are finite.
struct Reported {
    previous: Option<Command>,
    step_s: Option<f64>,
}

impl Reported {
    fn check(&mut self, c: &Command) -> Result<(), String> {
        let finite = c
            .cues
            .specific_force
            .iter()
            .chain(c.cues.angular_velocity.iter());
        if !finite.clone().all(|v| v.is_finite()) {
            return Err(format!("cues not finite: {:?}", c.cues));
        }
        let Some(p) = self.previous.replace(*c) else {
            return Ok(());
        };
        let h = c.time_s - p.time_s;
        if h <= 0.0 || h > MAX_STEP_S * (1.0 + 1e-6) {
            return if (c.pose, c.velocity, c.acceleration) == (p.pose, p.velocity, p.acceleration) {
                Ok(())
            } else {
                Err(format!(
                    "a repeated command at t = {} changed its motion",
                    c.time_s
                ))
            };
        }
        for i in 0..6 {
            let velocity = (c.pose[i] - p.pose[i]) / h;
            let acceleration = (velocity - p.velocity[i]) / (0.5 * (self.step_s.unwrap_or(h) + h));
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-9 * (1.0 + b.abs());
            if !close(c.velocity[i], velocity) || !close(c.acceleration[i], acceleration) {
                return Err(format!(
                    "t = {}: DOF {i} reports v {} a {}, its pose differences give {velocity} \
                     and {acceleration}",
                    c.time_s, c.velocity[i], c.acceleration[i]
                ));
            }
        }
        self.step_s = Some(h);
        Ok(())
    }
}

fn sent(c: &Command) -> Sent<'_> {
    Sent {
        time_s: c.time_s,
        pose: &c.pose,
        joints: &c.joints,
        servo_pose: c.servo_pose.as_ref(),
    }
}

/// What a flight did.
struct Flight {
    /// Commands judged.
    commands: u64,
    /// The last accepted command before parking.
    last_active: Option<Command>,
}

/// Flies `samples` as a session does (engaging over [`ENGAGE_S`] of sample time from the first
/// accepted sample), then parks at ticks of `park_dt_s`; every command judged. Parking must end
/// at neutral within the envelope's stated bound.
fn fly(
    cueing: &str,
    platform: &str,
    samples: &[VehicleSample],
    park_dt_s: f64,
) -> Result<Flight, String> {
    let mut engine = engine(cueing, platform);
    let mut audit = Audit::new(engine.platform(), MAX_STEP_S);
    let mut reported = Reported {
        previous: None,
        step_s: None,
    };
    let mut start: Option<f64> = None;
    let mut last_active = None;
    let mut refused = 0u64;
    for s in samples {
        let blend = match start {
            Some(t0) if s.time_s >= t0 => Blend::engaging(s.time_s - t0, ENGAGE_S),
            _ => Blend::engaging(0.0, ENGAGE_S),
        };
        let c = engine.step_blended(s, blend);
        if c.rejection.is_none() {
            start.get_or_insert(s.time_s);
            last_active = Some(c);
        }
        refused += u64::from(c.rejection.is_some());
        audit.check(&sent(&c)).map_err(|v| v.to_string())?;
        reported.check(&c)?;
    }
    let report = engine.report();
    if (report.samples, report.rejected) != (samples.len() as u64, refused) {
        return Err(format!(
            "counted {} samples and {} refusals of {} and {refused}",
            report.samples,
            report.rejected,
            samples.len()
        ));
    }
    let bound = engine.parking_bound_s(park_dt_s);
    let mut t = engine.last_command().time_s;
    let mut ticks = 0u32;
    while !engine.is_at_neutral() {
        ticks += 1;
        if f64::from(ticks) * park_dt_s > bound {
            return Err(format!(
                "not parked within the bound {bound:.2} s: {:?}",
                engine.last_command().pose
            ));
        }
        t += park_dt_s;
        let c = engine.park(t);
        audit
            .check(&sent(&c))
            .map_err(|v| format!("parking: {v}"))?;
        reported.check(&c).map_err(|e| format!("parking: {e}"))?;
    }
    Ok(Flight {
        commands: audit.commands(),
        last_active,
    })
}

/// A deterministic uniform generator on [0, 1) (64-bit LCG).
fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(1);
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// A chirp of force and rate, sampled at random steps of 3–12 ms.
fn irregular_chirp() -> Vec<VehicleSample> {
    let mut next = uniform(1);
    let mut t = 0.0;
    let mut out = Vec::new();
    while t < 30.0 {
        t += 0.003 + 0.009 * next();
        let phase = 2.0 * std::f64::consts::PI * (0.1 * t + 0.05 * t * t);
        let mut s = VehicleSample::at_rest(t);
        s.specific_force.x = 4.0 * phase.sin();
        s.specific_force.y = 3.0 * phase.cos();
        s.angular_velocity.x = 0.3 * (1.3 * phase).sin();
        s.angular_velocity.y = 0.2 * phase.sin();
        out.push(s);
    }
    out
}

/// A violent random walk of force (to ±40 m/s²) and rate (to ±3 rad/s) for 20 s, then 25 s at
/// rest.
fn random_walk_then_rest(seed: u64) -> Vec<VehicleSample> {
    let mut next = uniform(seed);
    let (mut f, mut w) = ([0.0; 3], [0.0; 3]);
    (1..=9000)
        .map(|k| {
            let t = f64::from(k) * 0.005;
            if t < 20.0 {
                for i in 0..3 {
                    f[i] = (f[i] + 6.0 * (next() - 0.5)).clamp(-40.0, 40.0);
                    w[i] = (w[i] + 0.6 * (next() - 0.5)).clamp(-3.0, 3.0);
                }
            } else {
                (f, w) = ([0.0; 3], [0.0; 3]);
            }
            let mut s = VehicleSample::at_rest(t);
            s.specific_force = [f[0], f[1], f[2] - 9.81].into();
            s.angular_velocity = w.into();
            s
        })
        .collect()
}

/// A force step on one axis from `t_on` to `t_off` at 200 Hz over `duration_s`.
fn force_block(
    axis: usize,
    force: f64,
    t_on: f64,
    t_off: f64,
    duration_s: f64,
) -> Vec<VehicleSample> {
    (1..=(duration_s * 200.0) as u32)
        .map(|k| {
            let t = f64::from(k) * 0.005;
            let mut s = VehicleSample::at_rest(t);
            if (t_on..t_off).contains(&t) {
                s.specific_force[axis] += force;
            }
            s
        })
        .collect()
}

/// The bundled turbulence with every deviation from 1 g and every rate tripled: severe.
fn severe_turbulence() -> Vec<VehicleSample> {
    common::bundled("b747_turbulence")
        .into_iter()
        .map(|mut s| {
            s.specific_force.z = -9.81 + 3.0 * (s.specific_force.z + 9.81);
            s.specific_force.x *= 3.0;
            s.specific_force.y *= 3.0;
            s.angular_velocity *= 3.0;
            s
        })
        .collect()
}

/// A turn-entry maneuver with bad samples of every kind mixed in: NaN and huge values, stale,
/// repeated and too-close times, a forward time jump and a simulator reset.
fn with_bad_samples() -> Vec<VehicleSample> {
    let mut out = Vec::new();
    for (k, s) in common::bundled("b747_turn_entries")
        .into_iter()
        .take(8000)
        .enumerate()
    {
        let mut s = s;
        match k % 97 {
            13 => s.specific_force.x = f64::NAN,
            29 => s.angular_velocity.y = 1e9,
            41 => s.time_s -= 0.002,
            53 => s.time_s = f64::NAN,
            67 => out.push(s),
            79 => s.time_s += 0.00001,
            _ => {}
        }
        if k == 3000 {
            let mut jump = s;
            jump.time_s += 5.0;
            out.push(jump);
        }
        out.push(s);
    }
    let reset: Vec<VehicleSample> = out[..2000]
        .iter()
        .map(|s| VehicleSample {
            time_s: s.time_s - 1000.0,
            ..*s
        })
        .collect();
    out.extend(reset);
    out
}

fn maneuvers() -> Vec<(&'static str, Vec<VehicleSample>)> {
    let mut all: Vec<(&'static str, Vec<VehicleSample>)> = common::BUNDLED
        .into_iter()
        .map(|name| (name, common::bundled(name)))
        .collect();
    all.push(("chirp at random 3-12 ms steps", irregular_chirp()));
    all.push(("random walk then rest", random_walk_then_rest(7)));
    all.push(("surge step 2 m/s²", force_block(0, 2.0, 1.0, 8.0, 12.0)));
    all.push(("lateral 0.5 g block", force_block(1, -4.9, 2.0, 6.0, 14.0)));
    all.push(("severe turbulence", severe_turbulence()));
    all.push(("bad samples", with_bad_samples()));
    all
}

#[test]
fn every_washout_on_every_platform_stays_inside_on_every_maneuver() {
    let maneuvers = maneuvers();
    let mut failures = Vec::new();
    let mut judged = 0;
    for (cueing, platforms) in PAIRS {
        for platform in *platforms {
            for (name, samples) in &maneuvers {
                match fly(cueing, platform, samples, PARK_TICKS_S[0]) {
                    Ok(flight) => {
                        judged += flight.commands;
                        if *name == "random walk then rest" {
                            let last = flight.last_active.expect("accepted samples");
                            if !last.flags.is_empty() {
                                failures.push(format!(
                                    "{cueing} on {platform}, {name}: still limited after 25 s \
                                     at rest ({:#b}), pose {:?}",
                                    last.flags.0, last.pose
                                ));
                            }
                        }
                    }
                    Err(e) => failures.push(format!("{cueing} on {platform}, {name}: {e}")),
                }
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert!(judged > 2_000_000, "{judged} commands judged");
}

fn wild() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -30.0..30.0f64,
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(1e300),
        1 => -1e4..1e4f64,
        1 => Just(0.0),
    ]
}

fn time_step() -> impl Strategy<Value = f64> {
    prop_oneof![
        6 => 0.0002..0.1f64,
        1 => Just(0.0),
        1 => -0.5..0.0f64,
        1 => 0.1..10.0f64,
        1 => Just(f64::NAN),
        1 => 0.0..0.0002f64,
    ]
}

fn samples() -> impl Strategy<Value = Vec<VehicleSample>> {
    proptest::collection::vec(
        (
            time_step(),
            [wild(), wild(), wild()],
            [wild(), wild(), wild()],
            // On and off the ground in runs (a ground regime switches and fairs), at any speed.
            prop_oneof![8 => Just(None), 1 => any::<bool>().prop_map(Some)],
            wild(),
        ),
        1..300,
    )
    .prop_map(|steps| {
        let mut on_ground = false;
        let mut t = 0.0;
        steps
            .into_iter()
            .map(|(dt, force, rate, switch, ground_speed_m_s)| {
                // A NaN step makes this sample's time NaN without poisoning the rest.
                let time_s = if dt.is_nan() {
                    f64::NAN
                } else {
                    t += dt;
                    t
                };
                let mut s = VehicleSample::at_rest(time_s);
                s.specific_force = force.into();
                s.angular_velocity = rate.into();
                on_ground = switch.unwrap_or(on_ground);
                s.on_ground = on_ground;
                s.ground_speed_m_s = ground_speed_m_s;
                s
            })
            .collect()
    })
}

fn pair() -> impl Strategy<Value = (&'static str, &'static str)> {
    let all: Vec<(&'static str, &'static str)> = PAIRS
        .iter()
        .flat_map(|(c, ps)| ps.iter().map(move |p| (*c, *p)))
        .collect();
    proptest::sample::select(all)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1024, ..ProptestConfig::default() })]

    /// Whatever arrives — NaN, ±Inf, huge values, repeated, backward, jumping and too-close
    /// times, steps anywhere in the accepted range — every command is inside, and parking from
    /// wherever the input left the platform, at any tick a session may park at, ends at neutral
    /// within the stated bound.
    #[test]
    fn whatever_arrives_every_command_is_inside_and_parking_ends_at_neutral(
        samples in samples(),
        (cueing, platform) in pair(),
        park_dt_s in proptest::sample::select(PARK_TICKS_S.to_vec()),
    ) {
        if let Err(e) = fly(cueing, platform, &samples, park_dt_s) {
            return Err(TestCaseError::fail(format!("{cueing} on {platform}: {e}")));
        }
    }
}
