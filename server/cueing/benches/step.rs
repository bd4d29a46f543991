//! One engine step — each washout (classical, coordinated on the hexapod; spherical and classical
//! on the Desdemona centrifuge) + envelope + inverse kinematics + cues + fidelity — and each
//! washout's step alone, on a real maneuver (JSBSim 747 turn entries, bundled in
//! `client/maneuvers/`), against a baseline measured in the same run: the hexapod inverse
//! kinematics alone on the same poses.
//!
//! `cargo bench -p motion-cueing` prints the time per step; steps/s = 1 / that.

use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use motion_cueing::platform::Platform;
use motion_cueing::presets::{PresetKind, find};
use motion_cueing::washout;
use motion_cueing::{CueingConfig, Engine, PlatformConfig};

const MANEUVER: &str = include_str!("../../../client/maneuvers/b747_turn_entries.csv");

#[path = "../tests/common/mod.rs"]
mod common;

fn cueing_config(name: &str) -> CueingConfig {
    CueingConfig::from_toml(find(PresetKind::Cueing, name).expect("preset").toml).expect("valid")
}

fn platform_config(name: &str) -> PlatformConfig {
    PlatformConfig::from_toml(find(PresetKind::Platform, name).expect("preset").toml)
        .expect("valid")
}

fn engine(cueing: &str, platform: &str) -> Engine {
    Engine::new(&cueing_config(cueing), &platform_config(platform)).expect("engine")
}

fn bench(c: &mut Criterion) {
    let samples = common::maneuver_samples(MANEUVER);
    let mut group = c.benchmark_group("step");
    group.throughput(Throughput::Elements(samples.len() as u64));

    // One engine per washout, all on the same platform and maneuver: the classical washout is
    // the reference the others are compared with.
    for (name, cueing, platform) in [
        (
            "engine_step_classical_stewart",
            "moog-mb-e",
            "stewart-utias",
        ),
        (
            "engine_step_coordinated_stewart",
            "coordinated-ames",
            "stewart-utias",
        ),
        (
            "engine_step_spherical_desdemona",
            "spherical-desdemona",
            "desdemona",
        ),
        ("engine_step_classical_desdemona", "moog-mb-e", "desdemona"),
        (
            "engine_step_adaptive_stewart",
            "adaptive-langley",
            "stewart-utias",
        ),
        (
            "engine_step_classical_langley_ground_vms",
            "classical-langley-ground",
            "langley-vms",
        ),
    ] {
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                || engine(cueing, platform),
                |e| {
                    for s in &samples {
                        black_box(e.step(black_box(s)));
                    }
                },
                criterion::BatchSize::LargeInput,
            );
        });
    }

    // The washouts alone, without envelope, kinematics, cues or fidelity: the algorithms' own
    // cost per step on the same samples.
    for (name, cueing, platform) in [
        ("washout_only_classical", "moog-mb-e", "stewart-utias"),
        (
            "washout_only_coordinated",
            "coordinated-ames",
            "stewart-utias",
        ),
        ("washout_only_spherical", "spherical-desdemona", "desdemona"),
        ("washout_only_adaptive", "adaptive-langley", "stewart-utias"),
    ] {
        let config = cueing_config(cueing);
        let platform = Platform::new(&platform_config(platform));
        group.bench_function(name, |b| {
            b.iter_batched_ref(
                || washout::from_config(&config, &platform).expect("washout"),
                |w| {
                    for pair in samples.windows(2) {
                        let dt = pair[1].time_s - pair[0].time_s;
                        black_box(w.step(black_box(&pair[1]), dt));
                    }
                },
                criterion::BatchSize::LargeInput,
            );
        });
    }

    // Baseline: the inverse kinematics alone, on the poses the engine commands.
    let mut e = engine("moog-mb-e", "stewart-utias");
    let poses: Vec<_> = samples.iter().map(|s| e.step(s).pose).collect();
    let platform = e.platform().clone();
    group.bench_function("baseline_hexapod_ik_only", |b| {
        b.iter(|| {
            for p in &poses {
                black_box(platform.kinematics.joints(black_box(p)));
            }
        });
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
