//! `motion-cueing`: the motion-cueing engine of the service. Pure, synchronous, deterministic.
//!
//! A remote simulator's vehicle state (specific force and angular rates at the pilot's head)
//! goes in, one sample at a time; a platform command comes out: pose, velocity and acceleration
//! of the motion reference point, actuator lengths, and the cues the pilot will feel. The crate
//! depends on nalgebra, serde, toml and thiserror only — no I/O, no clocks, no async — so the
//! same samples and configuration give bit-identical commands live, replayed or in a test.
//!
//! The pipeline and where each stage lives:
//! [`input`] validation → [`ground`] regime (when configured) → [`condition`] scaling and soft
//! limits → [`washout`] (classical: [`washout::classical`], built from [`filter`]s; coordinated,
//! spherical, adaptive; model-predictive, [`washout::mpc`], solved by [`qp`]) → [`envelope`] (per-DOF limits, braking
//! boundary, actuator stroke) → [`platform`] kinematics → [`cues`] → [`fidelity`] (with the
//! [`vestibular`] models for perceived cues). [`engine`]
//! strings them together; [`config`] and [`presets`] describe them in TOML; [`report_table`]
//! prints a fidelity report (or several side by side) as a table.

pub mod audit;
pub mod condition;
pub mod config;
pub mod cues;
pub mod dof;
pub mod engine;
pub mod envelope;
pub mod fidelity;
pub mod filter;
pub mod frames;
pub mod ground;
pub mod input;
pub mod placement;
pub mod platform;
pub mod presets;
pub mod qp;
pub mod report_table;
pub mod vestibular;
pub mod washout;

pub use config::{ConfigError, CueingConfig, PlatformConfig};
pub use engine::{Blend, Command, Engine};
pub use fidelity::FidelityReport;
pub use input::{RejectReason, VehicleSample};
/// The linear-algebra crate of the engine's public types (`Vector3`).
pub use nalgebra;
