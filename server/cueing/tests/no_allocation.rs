//! A step allocates nothing: a counting global allocator sees zero allocations
//! over thousands of steps, accepted and refused, limited and not.
#![allow(unsafe_code)] // a global allocator is unsafe by definition; it only forwards to System.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use motion_cueing::presets::{PresetKind, find};
use motion_cueing::{CueingConfig, Engine, PlatformConfig, VehicleSample};

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

struct Counting;

// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: same contract as the caller's.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.with(|a| a.set(a.get() + 1));
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn steps_allocate_nothing() {
    let runs = ["moog-mb-e", "coordinated-ames"]
        .into_iter()
        .flat_map(|cueing| ["stewart-utias", "moog-mb-e-6dof-24"].map(|p| (cueing, p)))
        .chain([
            ("spherical-desdemona", "desdemona"),
            ("spherical-desdemona-g-load", "desdemona"),
            ("classical-langley-ground", "langley-vms"),
            ("adaptive-langley", "langley-vms"),
            ("adaptive-langley-ground", "langley-vms"),
            ("mpc-perceived", "stewart-utias"),
        ]);
    for (cueing, platform) in runs {
        let mut engine = Engine::new(
            &CueingConfig::from_toml(find(PresetKind::Cueing, cueing).expect("preset").toml)
                .expect("valid"),
            &PlatformConfig::from_toml(find(PresetKind::Platform, platform).expect("preset").toml)
                .expect("valid"),
        )
        .expect("engine");
        let before = allocations();
        let mut limited = 0;
        let mut rejected = 0;
        for k in 0..20_000u32 {
            let t = f64::from(k) * 0.005;
            let mut s = VehicleSample::at_rest(t);
            let big = if (k / 200) % 2 == 0 { 30.0 } else { -30.0 };
            s.specific_force = [big, -big, -9.8].into();
            s.angular_velocity = [0.5 * (t).sin(), 0.5, -0.5].into();
            if k % 101 == 0 {
                s.angular_velocity.y = f64::NAN;
            }
            // On and off the ground every 3 s (a ground regime switches, fairs and roughens).
            s.on_ground = (k / 600) % 2 == 1;
            s.ground_speed_m_s = 40.0;
            let c = engine.step(&s);
            limited += u32::from(!c.flags.is_empty());
            rejected += u32::from(c.rejection.is_some());
        }
        assert_eq!(
            allocations() - before,
            0,
            "{cueing} on {platform}: allocations during steps"
        );
        assert!(
            limited > 0 && rejected > 0,
            "exercised the limiting and refusing paths"
        );
    }
}
