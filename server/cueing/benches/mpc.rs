//! Real time of the model-predictive washout: the engine's step at 1 kHz through `mpc-perceived`
//! at horizons of 0.5, 1, 2 and 3 s and solver sample times of 10, 20 and 50 ms, beside the
//! classical `moog-mb-e` measured in the same run, on the 747 turn entries (`client/maneuvers`,
//! each 200 Hz sample held for five 1 ms steps). Per configuration: the step's median, its 99th
//! percentile and its worst (a step that solves takes the whole solve), the median and worst of
//! the solving steps alone, the share of a 1 kHz session's time the washout takes, and the
//! largest session rate at which the worst solve still fits in one step.
//!
//! `cargo bench -p motion-cueing --bench mpc`; `BENCH_SOLVES` (default 200) caps the solver
//! samples per configuration, so the slowest ones end in seconds.

use std::time::Instant;

use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{CueingConfig, Engine, PlatformConfig, VehicleSample};

const MANEUVER: &str = include_str!("../../../client/maneuvers/b747_turn_entries.csv");

#[path = "../tests/common/mod.rs"]
mod common;

/// The 1 kHz stream: every sample of the 200 Hz maneuver held for five 1 ms steps.
fn at_1khz(samples: &[VehicleSample]) -> Vec<VehicleSample> {
    samples
        .iter()
        .flat_map(|s| std::iter::repeat_n(s, 5))
        .enumerate()
        .map(|(k, s)| VehicleSample {
            time_s: k as f64 * 0.001,
            ..*s
        })
        .collect()
}

fn engine(cueing: &str) -> Engine {
    Engine::new(
        &CueingConfig::from_toml(cueing).expect("valid"),
        &PlatformConfig::from_toml(
            find(PresetKind::Platform, "stewart-utias")
                .expect("preset")
                .toml,
        )
        .expect("valid"),
    )
    .expect("engine")
}

struct Timing {
    steps: Vec<f64>,
    solving: Vec<f64>,
    build_s: f64,
    fallbacks: u64,
}

/// Steps `stream` until `max_solves` solver samples have passed (all of it for a filter).
fn time(cueing: &str, stream: &[VehicleSample], max_solves: u64) -> Timing {
    let built = Instant::now();
    let mut engine = engine(cueing);
    let build_s = built.elapsed().as_secs_f64();
    let mut steps = Vec::with_capacity(stream.len());
    let mut solving = Vec::new();
    let mut solves_before = 0;
    for s in stream {
        let start = Instant::now();
        std::hint::black_box(engine.step(s));
        let took = start.elapsed().as_secs_f64();
        steps.push(took);
        let solves = engine.report().solver.map_or(0, |v| v.solves);
        if solves > solves_before {
            solving.push(took);
            solves_before = solves;
            if solves >= 4 * max_solves {
                break;
            }
        }
    }
    let fallbacks = engine.report().solver.map_or(0, |v| v.fallbacks);
    Timing {
        steps,
        solving,
        build_s,
        fallbacks,
    }
}

fn percentile(values: &[f64], p: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    let mut sorted = values.to_vec();
    sorted.sort_by(f64::total_cmp);
    sorted[((p / 100.0) * (sorted.len() - 1) as f64).round() as usize]
}

fn main() {
    // `cargo bench` passes `--bench`; a plain `cargo test --benches` run passes nothing and only
    // checks that this builds and runs one configuration.
    let full = std::env::args().any(|a| a == "--bench");
    let max_solves = std::env::var("BENCH_SOLVES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(if full { 200 } else { 5 });
    let stream = at_1khz(&common::maneuver_samples(MANEUVER));
    let classical = time(
        find(PresetKind::Cueing, "moog-mb-e").expect("preset").toml,
        &stream,
        0,
    );
    let baseline = percentile(&classical.steps, 50.0);
    println!(
        "date {}; 1 kHz steps of the 747 turn entries on stewart-utias",
        std::env::var("BENCH_DATE").unwrap_or_else(|_| "(set BENCH_DATE)".into())
    );
    println!(
        "{:<24}{:>10}{:>11}{:>11}{:>12}{:>12}{:>10}{:>12}{:>8}{:>10}",
        "washout",
        "median",
        "p99",
        "worst",
        "solve med.",
        "solve worst",
        "÷ classic",
        "1 kHz load",
        "max Hz",
        "fallbacks"
    );
    let us = |s: f64| format!("{:.1} µs", s * 1e6);
    println!(
        "{:<24}{:>10}{:>11}{:>11}{:>12}{:>12}{:>10}{:>12}{:>8}{:>10}",
        "moog-mb-e (classical)",
        us(baseline),
        us(percentile(&classical.steps, 99.0)),
        us(percentile(&classical.steps, 100.0)),
        "-",
        "-",
        "1.0",
        format!(
            "{:.2} %",
            100.0 * classical.steps.iter().sum::<f64>() / classical.steps.len() as f64 / 1e-3
        ),
        "-",
        "-"
    );
    let preset = find(PresetKind::Cueing, "mpc-perceived")
        .expect("preset")
        .toml;
    let horizons: &[f64] = if full { &[0.5, 1.0, 2.0, 3.0] } else { &[1.0] };
    let sample_times: &[f64] = if full { &[0.05, 0.02, 0.01] } else { &[0.05] };
    for &horizon in horizons {
        for &sample_time in sample_times {
            let text = common::preset_with(
                PresetKind::Cueing,
                "mpc-perceived",
                &[
                    (
                        "sample_time_s = 0.05",
                        &format!("sample_time_s = {sample_time}"),
                    ),
                    ("horizon_s = 1.0", &format!("horizon_s = {horizon}")),
                ],
            );
            debug_assert!(text.len() > preset.len() / 2);
            let t = time(&text, &stream, max_solves);
            let worst_solve = percentile(&t.solving, 100.0);
            let mean = t.steps.iter().sum::<f64>() / t.steps.len() as f64;
            println!(
                "{:<24}{:>10}{:>11}{:>11}{:>12}{:>12}{:>10}{:>12}{:>8}{:>10}",
                format!("mpc {horizon} s / {} ms", sample_time * 1e3),
                us(percentile(&t.steps, 50.0)),
                us(percentile(&t.steps, 99.0)),
                us(percentile(&t.steps, 100.0)),
                us(percentile(&t.solving, 50.0)),
                us(worst_solve),
                format!(
                    "{:.1}",
                    mean / classical.steps.iter().sum::<f64>() * classical.steps.len() as f64
                ),
                format!("{:.1} %", 100.0 * mean / 1e-3),
                format!("{:.0}", 1.0 / worst_solve),
                t.fallbacks
            );
            eprintln!(
                "  built in {:.2} s; {} steps, {} solving",
                t.build_s,
                t.steps.len(),
                t.solving.len()
            );
        }
    }
}
