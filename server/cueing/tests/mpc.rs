//! The model-predictive washout (`algorithm = "mpc"`) from outside: its plans keep the platform
//! inside its limits whatever (valid) vehicle motion arrives, so the envelope has nothing to do;
//! a solver that cannot finish falls back to rest and says so; it beats the classical
//! `moog-mb-e` on the bundled maneuvers' perceived error.

mod common;

use motion_cueing::audit::{Audit, Sent};
use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{Engine, FidelityReport, VehicleSample};
use proptest::prelude::*;

/// Largest accepted step of the presets' input bounds, s.
const MAX_STEP_S: f64 = 0.1;

fn mpc_engine(cueing: &str, platform: &str) -> Engine {
    common::engine(
        cueing,
        find(PresetKind::Platform, platform).expect("preset").toml,
    )
}

fn preset(name: &str) -> &'static str {
    find(PresetKind::Cueing, name).expect("preset").toml
}

/// Flies `samples` at full blend; every command is judged from outside by the audit (finite
/// differences of the pose and the legs against the limits), and none may be limited by the
/// envelope.
fn fly_unlimited(
    cueing: &str,
    platform: &str,
    samples: &[VehicleSample],
) -> Result<FidelityReport, String> {
    let mut engine = mpc_engine(cueing, platform);
    let mut audit = Audit::new(engine.platform(), MAX_STEP_S);
    for s in samples {
        let c = engine.step(s);
        audit
            .check(&Sent {
                time_s: c.time_s,
                pose: &c.pose,
                joints: &c.joints,
                servo_pose: c.servo_pose.as_ref(),
            })
            .map_err(|v| v.to_string())?;
        if !c.flags.is_empty() {
            return Err(format!(
                "t = {}: the envelope limited the plan ({:#b}), pose {:?}",
                c.time_s, c.flags.0, c.pose
            ));
        }
    }
    Ok(engine.report())
}

/// Valid but violent vehicle motion: forces anywhere in ±30 m/s² (heave −40 to 20), rates in
/// ±5.7 rad/s per axis, held for random spells, at random steps up to the longest accepted one.
fn motion() -> impl Strategy<Value = Vec<VehicleSample>> {
    proptest::collection::vec(
        (
            0.0005..MAX_STEP_S,
            1..60usize,
            [-30.0..30.0f64, -30.0..30.0f64, -40.0..20.0f64],
            // Inside the default input bounds (|ω| ≤ 10 rad/s): valid input, none refused.
            [-5.7..5.7f64, -5.7..5.7f64, -5.7..5.7f64],
        ),
        1..12,
    )
    .prop_map(|spells| {
        let mut t = 0.0;
        let mut out = vec![VehicleSample::at_rest(0.0)];
        for (dt, count, force, rate) in spells {
            for _ in 0..count {
                t += dt;
                let mut s = VehicleSample::at_rest(t);
                s.specific_force = force.into();
                s.angular_velocity = rate.into();
                out.push(s);
            }
        }
        out
    })
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// On any valid input the plan alone keeps every command inside the platform's limits and
    /// its legs inside their stroke: the envelope never has to limit, and no converged plan is
    /// refused for leaving the limits (violent input can run a solve out of iterations: that
    /// fallback is counted, and the command stays inside too).
    #[test]
    fn the_plans_keep_every_command_inside_so_the_envelope_has_nothing_to_do(
        samples in motion(),
        platform in proptest::sample::select(vec!["stewart-utias", "moog-mb-e-6dof-24", "langley-vms"]),
    ) {
        let report = fly_unlimited(preset("mpc-perceived"), platform, &samples)
            .map_err(|e| TestCaseError::fail(format!("on {platform}: {e}")))?;
        prop_assert_eq!(report.rejected, 0);
        prop_assert_eq!(report.limited, 0);
        let solver = report.solver.expect("the mpc reports its solver");
        prop_assert!(solver.solves > 0);
        // A converged plan is never refused for leaving the limits: the only fallbacks on
        // violent input are solves that ran out of iterations (counted, and safe).
        prop_assert_eq!(solver.fallbacks, solver.out_of_iterations, "{:?}", solver);
    }
}

/// A solver stopped after one iteration cannot plan a surge force: the longitudinal channel's
/// every solve falls back, and with no plan ever passed the fallback is rest, so the platform
/// stays at neutral. (The other channels, with nothing to present, converge at once to rest.)
#[test]
fn a_solver_that_cannot_finish_falls_back_to_rest_and_counts_it() {
    let cueing = common::preset_with(
        PresetKind::Cueing,
        "mpc-perceived",
        &[("max_iterations = 1000", "max_iterations = 1")],
    );
    let mut engine = mpc_engine(&cueing, "stewart-utias");
    for k in 0..2000u32 {
        let t = f64::from(k) * 0.001;
        let c = engine.step(&common::surge(t, 3.0));
        assert!(
            c.pose.iter().all(|&p| p == 0.0),
            "t = {t}: at rest, pose {:?}",
            c.pose
        );
    }
    let report = engine.report();
    let solver = report.solver.expect("solver stats");
    assert_eq!(
        solver.solves,
        4 * 40,
        "four channels every 50 ms for 2 s: {solver:?}, {} accepted",
        report.accepted
    );
    assert_eq!(solver.fallbacks, 40, "{solver:?}");
    assert_eq!(solver.out_of_iterations, 40, "{solver:?}");
}

/// A step of surge force is presented at once by acceleration and held by tilt: the platform
/// pitches nose up toward `asin(f/g)` while the surge motion washes out, within the limits.
#[test]
fn a_held_surge_force_is_presented_by_acceleration_then_held_by_tilt() {
    let mut engine = mpc_engine(preset("mpc-perceived"), "stewart-utias");
    let mut first_second_peak_accel: f64 = 0.0;
    let mut last = None;
    for k in 0..20_000u32 {
        let t = f64::from(k) * 0.001;
        let c = engine.step(&common::surge(t, if t >= 1.0 { 1.0 } else { 0.0 }));
        if (1.0..1.5).contains(&t) {
            first_second_peak_accel = first_second_peak_accel.max(c.acceleration[0]);
        }
        last = Some(c);
    }
    let last = last.expect("commands");
    assert!(
        first_second_peak_accel > 0.2,
        "the onset is presented by surge acceleration ({first_second_peak_accel} m/s²)"
    );
    let tilt_force = motion_cueing::frames::STANDARD_GRAVITY * last.pose[4].sin();
    assert!(
        (0.5..1.05).contains(&tilt_force),
        "after 19 s the tilt presents most of the 1 m/s² ({tilt_force} m/s², pitch {} rad)",
        last.pose[4]
    );
    assert!(
        last.pose[0].abs() < 0.05,
        "the surge is washed out ({} m)",
        last.pose[0]
    );
    let report = engine.report();
    assert_eq!(report.limited, 0);
    assert_eq!(report.solver.expect("stats").fallbacks, 0);
}

/// On every bundled maneuver, flown on `stewart-utias`, the plan's perceived error is below the
/// classical `moog-mb-e`'s with no more samples limited, and by a quarter over the six
/// maneuvers together (the table in `docs/src/configuration.md`).
#[test]
fn on_the_bundled_maneuvers_the_plan_is_perceived_closer_than_the_classical_washout() {
    let mut total = [0.0, 0.0];
    let mut table = String::new();
    for name in common::BUNDLED {
        let samples = common::bundled(name);
        let fly = |cueing: &str| {
            let mut engine = mpc_engine(preset(cueing), "stewart-utias");
            for s in &samples {
                engine.step(s);
            }
            engine.report()
        };
        let classical = fly("moog-mb-e");
        let planned = fly("mpc-perceived");
        let (c, p) = (classical.perceived_score(), planned.perceived_score());
        table += &format!(
            "{name:24} moog-mb-e {c:.3} ({} limited)  mpc-perceived {p:.3} ({} limited)  {:+.1} %\n",
            classical.limited,
            planned.limited,
            100.0 * (p / c - 1.0)
        );
        assert!(p < c, "{name}: the plan is perceived farther off\n{table}");
        assert_eq!(
            planned.solver.expect("solver stats").fallbacks,
            0,
            "{name}: every plan on a real maneuver converges"
        );
        assert!(
            planned.limited <= classical.limited,
            "{name}: more limited\n{table}"
        );
        total[0] += c;
        total[1] += p;
    }
    println!("{table}");
    assert!(
        total[1] <= 0.75 * total[0],
        "together the plan cuts the perceived error by {:.1} %, not 25 %\n{table}",
        100.0 * (1.0 - total[1] / total[0])
    );
}
