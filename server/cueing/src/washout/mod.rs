//! Washout (motion-cueing) algorithms: one trait, one type per algorithm.
//!
//! A washout turns a validated vehicle sample into the *desired* platform pose at the motion
//! reference point, step by step: a trajectory of poses, whose rates are their differences (the
//! envelope judges positions alone, as the servos follow them). It knows nothing of the
//! platform's limits: the envelope that follows is the last word on what is commanded.

pub mod adaptive;
pub mod classical;
pub mod coordinated;
pub mod mpc;
pub mod spherical;

use crate::config::{ConfigError, CueingConfig};
use crate::dof::Dof6;
use crate::input::VehicleSample;
use crate::platform::{Kinematics, Platform};

/// A washout algorithm. Implementations are pure and deterministic: same samples and steps,
/// same output, bit for bit; `step` allocates nothing.
pub trait Washout: Send {
    /// Advances by `dt_s` (> 0) with a validated sample and returns the desired pose relative to
    /// neutral: `[x, y, z]` in I (m), `[roll, pitch, yaw]` Z-Y-X Euler angles (rad).
    fn step(&mut self, sample: &VehicleSample, dt_s: f64) -> Dof6;

    /// Where a ground regime stands ([`crate::ground`]), for the step about to run: the gain on
    /// the translational channel's input (1 in flight, taken to 0 when the translations are off
    /// on the ground, so the channel's filters come to rest there), the factor on the washout's
    /// own scale on `f_x`, and the weights of the washout's own ground parameters. Only a
    /// washout whose configuration has a `[ground]` section is told; the default, for the
    /// others (the spherical washout), ignores it.
    fn set_ground(&mut self, _ground: &GroundWeights) {}

    /// How an optimising washout's solver fared so far (the model-predictive washout); `None`
    /// for the filter washouts.
    fn solver_stats(&self) -> Option<mpc::SolverStats> {
        None
    }
}

/// Where a ground regime stands, for the washout it wraps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundWeights {
    /// Gain on the translational channel's input: 1 in flight, 0 on the ground with the
    /// translations off, faired between.
    pub translational_gain: f64,
    /// Factor on the washout's own scale on `f_x`: 1 in flight; on the ground the ground scale of
    /// this sample's `f_x` sign over the washout's own, faired or set at once.
    pub longitudinal_scale_ratio: f64,
    /// Weight of a faired parameter's ground value, 0 (flight) to 1 (ground).
    pub faired: f64,
    /// Weight of an instantly set parameter's ground value: 0 or 1.
    pub instant: f64,
}

impl GroundWeights {
    /// In flight, or without a ground regime.
    pub const FLIGHT: GroundWeights = GroundWeights {
        translational_gain: 1.0,
        longitudinal_scale_ratio: 1.0,
        faired: 0.0,
        instant: 0.0,
    };
}

/// Builds the washout a configuration describes for `platform`. Only the spherical washout
/// reads the platform, for its geometry (the centre it curves the cab around); it refuses any
/// platform but a centrifuge.
pub fn from_config(
    config: &CueingConfig,
    platform: &Platform,
) -> Result<Box<dyn Washout>, ConfigError> {
    Ok(match config {
        CueingConfig::Classical(c) => Box::new(classical::Classical::new(c)),
        CueingConfig::Coordinated(c) => Box::new(coordinated::Coordinated::new(c)),
        CueingConfig::Adaptive(c) => Box::new(adaptive::Adaptive::new(c)),
        CueingConfig::Mpc(c) => {
            Box::new(
                mpc::Mpc::new(c, platform).map_err(|e| ConfigError::Inconsistent {
                    key: "solver".into(),
                    message: format!("the plan's quadratic program cannot be built: {e}"),
                })?,
            )
        }
        CueingConfig::Spherical(c) => {
            let Kinematics::Centrifuge(centrifuge) = &platform.kinematics else {
                return Err(ConfigError::Inconsistent {
                    key: "algorithm".into(),
                    message: "the spherical washout curves the cab around a centrifuge's centre: \
                              it needs a platform of kind = \"centrifuge\" (e.g. the desdemona \
                              preset)"
                        .into(),
                });
            };
            Box::new(spherical::Spherical::new(c, centrifuge))
        }
    })
}
