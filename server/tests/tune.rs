//! The tuner (`motion_server::tuning`, `motion-server tune`) on bundled maneuvers: it improves a
//! deliberately bad washout, never returns a configuration outside its bounds (checked by
//! replaying what it wrote, not by its own bookkeeping), says so when nothing meets them, and
//! gives the same result for the same seed whatever the thread count — with either search; and
//! the tuned washouts the tuning chapter's table was made with still meet the goal they were
//! tuned for.

use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{CueingConfig, PlatformConfig};
use motion_server::tuning::{self, Bounds, Maneuver, Parameter, SearchMethod, TuneError, TuneSpec};

fn bundled(name: &str) -> Maneuver {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../client/maneuvers")
        .join(format!("{name}.csv"));
    Maneuver::from_file(&path).expect("a bundled maneuver")
}

/// Every maneuver of a folder of `client/maneuvers`, in file-name order.
fn maneuvers_in(folder: &str) -> Vec<Maneuver> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../client/maneuvers")
        .join(folder);
    let mut paths: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("the maneuvers' folder")
        .map(|e| e.expect("an entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .collect();
    paths.sort();
    paths
        .iter()
        .map(|p| Maneuver::from_file(p).expect("a maneuver"))
        .collect()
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
            max_limited_fraction: Some(0.0),
            max_limit_use_percent: 100.0,
        },
        evaluations,
        search: SearchMethod::NelderMead,
        seed: 3,
        threads,
    }
}

fn run(spec: &TuneSpec) -> Result<tuning::Tuned, TuneError> {
    tuning::tune(spec, &|_, _, _| {}, &AtomicBool::new(false))
}

const SEARCHES: [SearchMethod; 2] = [SearchMethod::NelderMead, SearchMethod::CmaEs];

/// From scales of 0.1 either search finds a configuration perceived at least 10 % closer on the
/// tuning maneuvers, and what it wrote, replayed afresh, is within the bounds (no row limited)
/// with the score it reported.
#[test]
fn the_tuner_improves_a_bad_washout_and_stays_within_its_bounds() {
    for search in SEARCHES {
        let mut spec = spec(bad_classical(), 40, 2);
        spec.search = search;
        let tuned = run(&spec).expect("tunes");
        assert!(
            tuned.result.score <= 0.9 * tuned.start.score,
            "{search:?}: {:.4} -> {:.4}",
            tuned.start.score,
            tuned.result.score
        );
        let config = CueingConfig::from_toml(&tuned.cueing_toml).expect("the result validates");
        let again = tuning::evaluate(&config, &spec.platform, &spec.maneuvers, 1).expect("replays");
        assert_eq!(
            again.limited_fraction(),
            0.0,
            "{search:?}: within the bound"
        );
        assert!(
            again.limit_use_percent <= 100.0 * (1.0 + 1e-9),
            "{search:?}: {} % of a limit",
            again.limit_use_percent
        );
        assert_eq!(
            again.score, tuned.result.score,
            "{search:?}: the score it reported"
        );
    }
    let spec = spec(bad_classical(), 40, 2);
    let tuned = run(&spec).expect("tunes");
    assert!(tuned.held_out.is_some());
    let annotated = tuning::annotated(&tuned, &spec, "a bad moog-mb-e");
    assert!(annotated.starts_with(
        "# Tuned by `motion-server tune` from a bad moog-mb-e (seed 3, nelder-mead, 40 evaluations)"
    ));
    CueingConfig::from_toml(&annotated).expect("the written file validates");
    let table = tuning::table(&tuned, &spec);
    assert!(table.contains("held out: b747_turbulence.csv"), "{table}");
    assert!(
        table
            .lines()
            .any(|l| l.starts_with("rows limited") && l.ends_with(" 0")),
        "no row limited, as bound: {table}"
    );
}

/// The same seed gives the same configuration, bit for bit, on one thread or two, with either
/// search; another seed draws another CMA-ES search.
#[test]
fn the_same_seed_gives_the_same_result_whatever_the_threads() {
    for search in SEARCHES {
        let mut one = spec(bad_classical(), 12, 1);
        one.search = search;
        let mut two = spec(bad_classical(), 12, 2);
        two.search = search;
        let (one, two) = (run(&one).expect("tunes"), run(&two).expect("tunes"));
        assert_eq!(one.cueing_toml, two.cueing_toml, "{search:?}");
        assert_eq!(one.result, two.result, "{search:?}");
    }
    let mut first = spec(bad_classical(), 12, 2);
    first.search = SearchMethod::CmaEs;
    let mut other = first.clone();
    other.seed += 1;
    assert_ne!(
        run(&first).expect("tunes").cueing_toml,
        run(&other).expect("tunes").cueing_toml
    );
}

/// By default no maneuver may end with more rows limited than the start has on it: `moog-mb-e`
/// is limited on 3 of the take-off's 5000 rows and 24 of the turn entries' 8000, and the tuned
/// washout, replayed afresh, on no more of either, with either search — though a bound on the
/// worst maneuver's share (0.3 %) would let the take-off have 15 (tried: Nelder–Mead then took
/// 6).
#[test]
fn by_default_no_maneuver_gains_a_limited_row() {
    for search in SEARCHES {
        no_maneuver_gains_a_limited_row(search);
    }
}

fn no_maneuver_gains_a_limited_row(search: SearchMethod) {
    let mut spec = spec(
        find(PresetKind::Cueing, "moog-mb-e")
            .expect("preset")
            .toml
            .to_owned(),
        60,
        2,
    );
    spec.parameters = [
        "translational.scale[0]=0.1..1",
        "translational.hp_omega[0]=0.3..10:log",
        "tilt.rate_limit_deg_s=1..10",
    ]
    .iter()
    .map(|p| Parameter::parse(p).expect("a parameter"))
    .collect();
    spec.maneuvers = vec![bundled("b737_takeoff"), bundled("b747_turn_entries")];
    spec.bounds.max_limited_fraction = None;
    spec.search = search;
    let tuned = run(&spec).expect("tunes");
    assert!(
        tuned.result.score < tuned.start.score,
        "{search:?}: it improved"
    );
    let config = CueingConfig::from_toml(&tuned.cueing_toml).expect("the result validates");
    let start = CueingConfig::from_toml(&spec.cueing_toml).expect("the start validates");
    for (maneuver, start_rows) in spec.maneuvers.iter().zip([3, 24]) {
        let rows = |c: &CueingConfig| {
            let one = std::slice::from_ref(maneuver);
            tuning::evaluate(c, &spec.platform, one, 1)
                .expect("replays")
                .limited_rows[0]
        };
        let (before, after) = (rows(&start), rows(&config));
        assert_eq!(
            before, start_rows,
            "{}: the start's rows limited",
            maneuver.name
        );
        assert!(
            after <= before,
            "{search:?}, {}: {before} -> {after} rows limited",
            maneuver.name
        );
    }
}

/// A bound nothing meets (no limit used past 0.001 %) is an error that names it, never a
/// configuration outside it, with either search.
#[test]
fn a_bound_nothing_meets_is_an_error_not_a_result() {
    for search in SEARCHES {
        let mut spec = spec(bad_classical(), 6, 2);
        spec.bounds.max_limit_use_percent = 0.001;
        spec.search = search;
        match run(&spec) {
            Err(e @ TuneError::NoneFeasible { .. }) => {
                let message = e.to_string();
                assert!(
                    message.starts_with(
                        "no configuration within the bounds was found (limited share ≤ 0, \
                         limit use ≤ 0.001 %); the start has"
                    ),
                    "{search:?}: {message}"
                );
            }
            other => panic!(
                "{search:?}: expected NoneFeasible, got {:?}",
                other.map(|t| t.result)
            ),
        }
    }
}

/// A budget smaller than the first simplex (two evaluations for three parameters) or than
/// CMA-ES's first population (seven) ends the search cleanly with the best of what it tried, the
/// start included (argmin's Nelder–Mead unwraps the costs of its first simplex: a cost that
/// failed there once panicked).
#[test]
fn a_budget_smaller_than_the_first_simplex_ends_cleanly() {
    for search in SEARCHES {
        let mut spec = spec(bad_classical(), 2, 1);
        spec.search = search;
        let tuned = run(&spec).expect("tunes");
        assert_eq!(tuned.evaluations, 2, "{search:?}");
        assert!(tuned.result.score <= tuned.start.score, "{search:?}");
    }
}

/// The tuned washouts of the tuning chapter's table (`tests/tuned/`, written by `tune` with the
/// chapter's commands), replayed afresh on `stewart-utias`, still meet the goal they were made
/// for and score what the chapter says (to its four digits): each cuts `moog-mb-e`'s mean
/// perceived error on the bundled maneuvers by at least 25 % with no maneuver limited on more
/// rows, the model-predictive one beats the classical one, and on the held-out maneuvers both
/// are better than `moog-mb-e`.
#[test]
fn the_tuned_washouts_of_the_table_meet_the_goal() {
    let tuning_set = maneuvers_in("");
    let held = maneuvers_in("held-out");
    assert_eq!(
        (tuning_set.len(), held.len()),
        (6, 3),
        "the table's maneuvers"
    );
    let tuned = |file: &str| {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/tuned")
            .join(file);
        CueingConfig::from_toml(&std::fs::read_to_string(&path).expect("a tuned washout"))
            .expect("it validates")
    };
    let start =
        CueingConfig::from_toml(find(PresetKind::Cueing, "moog-mb-e").expect("preset").toml)
            .expect("valid");
    let classical = tuned("moog-mb-e-tuned.toml");
    let mpc = tuned("mpc-perceived-tuned.toml");
    let platform = platform();
    let on = |config: &CueingConfig, maneuvers: &[Maneuver]| {
        tuning::evaluate(config, &platform, maneuvers, 2).expect("replays")
    };
    let start_on_tuning_set = on(&start, &tuning_set);
    let mut tuned_scores = Vec::new();
    for (name, config, table) in [("classical", &classical, 1.4090), ("mpc", &mpc, 1.2514)] {
        let e = on(config, &tuning_set);
        assert!(
            (e.score - table).abs() < 5e-5,
            "{name}: {:.4}, the table says {table}",
            e.score
        );
        assert!(
            e.score <= 0.75 * start_on_tuning_set.score,
            "{name}: {:.4} against {:.4}",
            e.score,
            start_on_tuning_set.score
        );
        for ((m, rows), start_rows) in tuning_set
            .iter()
            .zip(&e.limited_rows)
            .zip(&start_on_tuning_set.limited_rows)
        {
            assert!(
                rows <= start_rows,
                "{name} on {}: {start_rows} -> {rows} rows limited",
                m.name
            );
        }
        let h = on(config, &held);
        let start_held = on(&start, &held);
        assert!(
            h.score < start_held.score,
            "{name} held out: {:.4} against {:.4}",
            h.score,
            start_held.score
        );
        tuned_scores.push(e.score);
    }
    assert!(
        tuned_scores[1] < tuned_scores[0],
        "the model-predictive washout beats the classical one"
    );
}
