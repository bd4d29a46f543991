//! The tuner (`motion_server::tuning`, `motion-server tune`) on bundled maneuvers: it improves a
//! deliberately bad washout, never returns a configuration outside its bounds (checked by
//! replaying what it wrote, not by its own bookkeeping), says so when nothing meets them, and
//! gives the same result for the same seed whatever the thread count.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{CueingConfig, PlatformConfig};
use motion_server::tuning::{self, Bounds, Maneuver, Parameter, TuneError, TuneSpec};

fn bundled(name: &str) -> Maneuver {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../client/maneuvers")
        .join(format!("{name}.csv"));
    Maneuver::from_file(&path).expect("a bundled maneuver")
}

fn platform() -> PlatformConfig {
    PlatformConfig::from_toml(
        find(PresetKind::Platform, "stewart-utias")
            .expect("preset")
            .toml,
    )
    .expect("valid")
}

/// `moog-mb-e` made deliberately bad: every scale 0.1, so the platform barely moves.
fn bad_classical() -> String {
    find(PresetKind::Cueing, "moog-mb-e")
        .expect("preset")
        .toml
        .replace("scale = [0.5, 0.5, 0.5]", "scale = [0.1, 0.1, 0.1]")
        .replace("scale = [1.0, 1.0, 1.0]", "scale = [0.1, 0.1, 0.1]")
}

fn spec(cueing_toml: String, evaluations: usize, threads: usize) -> TuneSpec {
    TuneSpec {
        cueing_toml,
        platform: platform(),
        parameters: [
            "translational.scale[0]=0.05..1",
            "rotational.scale[0]=0.05..1",
            "rotational.scale[2]=0.05..1",
        ]
        .iter()
        .map(|p| Parameter::parse(p).expect("a parameter"))
        .collect(),
        maneuvers: vec![
            bundled("b747_throttle_impulse"),
            bundled("b747_turn_entries"),
        ],
        held_out: vec![bundled("b747_turbulence")],
        bounds: Bounds {
            max_limited_fraction: 0.0,
            max_limit_use_percent: 100.0,
        },
        evaluations,
        seed: 3,
        threads,
    }
}

fn run(spec: &TuneSpec) -> Result<tuning::Tuned, TuneError> {
    tuning::tune(spec, &|_, _, _| {}, &AtomicBool::new(false))
}

/// From scales of 0.1 the search finds a configuration perceived at least 10 % closer on the
/// tuning maneuvers, and what it wrote, replayed afresh, is within the bounds (no row limited)
/// with the score it reported.
#[test]
fn the_tuner_improves_a_bad_washout_and_stays_within_its_bounds() {
    let spec = spec(bad_classical(), 40, 2);
    let tuned = run(&spec).expect("tunes");
    assert!(
        tuned.result.score <= 0.9 * tuned.start.score,
        "{:.4} -> {:.4}",
        tuned.start.score,
        tuned.result.score
    );
    let config = CueingConfig::from_toml(&tuned.cueing_toml).expect("the result validates");
    let again = tuning::evaluate(&config, &spec.platform, &spec.maneuvers, 1).expect("replays");
    assert_eq!(again.limited_fraction, 0.0, "within the bound");
    assert_eq!(again.score, tuned.result.score, "the score it reported");
    assert!(tuned.held_out.is_some());
    let annotated = tuning::annotated(&tuned, &spec, "a bad moog-mb-e");
    assert!(annotated.starts_with("# Tuned by `motion-server tune` from a bad moog-mb-e (seed 3"));
    CueingConfig::from_toml(&annotated).expect("the written file validates");
    let table = tuning::table(&tuned, &spec);
    assert!(table.contains("held out: b747_turbulence.csv"), "{table}");
}

/// The same seed gives the same configuration, bit for bit, on one thread or two.
#[test]
fn the_same_seed_gives_the_same_result_whatever_the_threads() {
    let one = run(&spec(bad_classical(), 12, 1)).expect("tunes");
    let two = run(&spec(bad_classical(), 12, 2)).expect("tunes");
    assert_eq!(one.cueing_toml, two.cueing_toml);
    assert_eq!(one.result, two.result);
}

/// A bound nothing meets (no limit used past 0.001 %) is an error that names it, never a
/// configuration outside it.
#[test]
fn a_bound_nothing_meets_is_an_error_not_a_result() {
    let mut spec = spec(bad_classical(), 6, 2);
    spec.bounds.max_limit_use_percent = 0.001;
    match run(&spec) {
        Err(TuneError::NoneFeasible {
            max_limit_use_percent,
            ..
        }) => assert_eq!(max_limit_use_percent, 0.001),
        other => panic!("expected NoneFeasible, got {:?}", other.map(|t| t.result)),
    }
}

/// A budget smaller than the first simplex (two evaluations for three parameters) ends the
/// search cleanly with the best of what it tried, the start included (argmin's Nelder–Mead
/// unwraps the costs of its first simplex: a cost that failed there once panicked).
#[test]
fn a_budget_smaller_than_the_first_simplex_ends_cleanly() {
    let spec = spec(bad_classical(), 2, 1);
    let tuned = run(&spec).expect("tunes");
    assert_eq!(tuned.evaluations, 2);
    assert!(tuned.result.score <= tuned.start.score);
}
