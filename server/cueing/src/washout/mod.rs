//! Washout (motion-cueing) algorithms: one trait, one type per algorithm.
//!
//! A washout turns a validated vehicle sample into the *desired* platform pose at the motion
//! reference point, step by step: a trajectory of poses, whose rates are their differences (the
//! envelope judges positions alone, as the servos follow them). It knows nothing of the
//! platform's limits: the envelope that follows is the last word on what is commanded.

pub mod adaptive;
pub mod classical;
pub mod coordinated;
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

    /// Scales the input of the translational channel from the next step on: 1 in flight, taken
    /// to 0 by a ground regime that turns the translations off ([`crate::ground`]), so the
    /// channel's filters come to rest on the ground and start from rest at lift-off. Only a
    /// washout whose configuration has a `[ground]` section is asked; the default, for the
    /// others (the spherical washout), keeps the channel as it is.
    fn set_translational_gain(&mut self, _gain: f64) {}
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
