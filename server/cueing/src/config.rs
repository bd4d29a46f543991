//! Cueing and platform configuration, read from TOML.
//!
//! The keys are a public contract (users, scripts and other tools write them): unknown keys and
//! arrays of the wrong length are errors that name the key, and every value is checked against
//! its bound by [`CueingConfig::validate`] / [`PlatformConfig::validate`], whose errors name the
//! key, the value and the bound. Human-facing angles are in degrees only where the key says so
//! (`_deg`, and the rotational rows of `[limits]`); everything is converted to SI once, here.
//!
//! Here the two tagged enums (`algorithm = …`, `kind = …`), their error and the checks every
//! table uses; each washout (`classical.rs`, `coordinated.rs`, `spherical.rs`) and platform kind
//! (`hexapod.rs`, `gimbal.rs`, `centrifuge.rs`) has its module under `config/`, and what every
//! platform shares (`[limits]`, `[motion]`) is `motion.rs`.

use serde::{Deserialize, Serialize};

mod adaptive;
mod centrifuge;
mod classical;
mod coordinated;
mod gimbal;
mod ground;
mod hexapod;
mod motion;
mod mpc;
mod spherical;
pub use adaptive::{
    AdaptiveConfig, AdaptiveParameter, ChannelField, CoordinatedChannel, GroundParameter,
    InputConditioning, ParameterField, ParameterKey, TiltBounds, TiltLaw, VerticalChannel,
    YawChannel,
};
pub use centrifuge::{
    ANGULAR_JOINTS, CentrifugeConfig, CentrifugeGeometry, ENDLESS_DEG, JointRateLimits,
};
pub use classical::{ClassicalConfig, RotationalConfig, TiltConfig, TranslationalConfig};
pub use coordinated::{
    CoordinatedConfig, ForceConditioning, InertialWashout, NormalChannel, RateConditioning,
    ShapingNetwork, TiltLimits,
};
pub use gimbal::{GimbalConfig, GimbalGeometry};
pub use ground::{BrakeFilter, Change, GroundConfig, LongitudinalScale, Roughness, ThrottleLag};
pub use hexapod::{HexapodConfig, HexapodGeometry};
use motion::validate_motion;
pub use motion::{
    HfEmulatorConfig, LeadCompensationConfig, LimitsConfig, MotionConfig, WashoutLocation,
};
pub use mpc::{MAX_HORIZON_SAMPLES, MpcConfig, Prediction, PredictionModel, SolverConfig, Weights};
pub use spherical::{CabYawWashout, Coordination, SphericalConfig, SphericalTranslational};

/// A configuration that could not be read or is out of bounds.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ConfigError {
    /// The TOML did not parse or did not match the schema (unknown key, wrong length, wrong type).
    #[error("{0}")]
    Toml(String),
    /// A value is outside its allowed range.
    #[error("{key} = {value} is out of range: {bound}")]
    OutOfRange {
        /// Dotted key, with the index for arrays (`translational.hp_omega[1]`).
        key: String,
        /// The offending value.
        value: f64,
        /// The rule it broke, e.g. `must be > 0`.
        bound: &'static str,
    },
    /// The configuration is inconsistent in a way no single key shows.
    #[error("{key}: {message}")]
    Inconsistent {
        /// The key the problem is reported on.
        key: String,
        /// What is wrong.
        message: String,
    },
}

fn parse<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| ConfigError::Toml(e.to_string()))
}

fn unknown_tag(key: &str, value: &str, known: &[&str]) -> ConfigError {
    ConfigError::Inconsistent {
        key: key.into(),
        message: format!("unknown {key} `{value}`, expected one of {known:?}"),
    }
}

/// Reads the top-level tag `key` (`algorithm`, `kind`) and blanks its line, so the variant's own
/// struct parses the rest of the *same* text: its errors (unknown key, wrong length, wrong type)
/// keep their line, column and key, which serde's buffered tagged enums lose.
fn split_tag(text: &str, key: &str) -> Result<(String, String), ConfigError> {
    let top: std::collections::BTreeMap<String, toml::Spanned<toml::Value>> = parse(text)?;
    let Some(tag) = top.get(key) else {
        return Err(ConfigError::Inconsistent {
            key: key.into(),
            message: "missing; it selects the variant".into(),
        });
    };
    let Some(value) = tag.get_ref().as_str() else {
        return Err(ConfigError::Inconsistent {
            key: key.into(),
            message: "must be a string".into(),
        });
    };
    let span = tag.span();
    let line_start = text[..span.start].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[span.end..]
        .find('\n')
        .map_or(text.len(), |i| span.end + i);
    let mut rest = String::with_capacity(text.len());
    rest.push_str(&text[..line_start]);
    rest.extend(std::iter::repeat_n(
        ' ',
        text[line_start..line_end].chars().count(),
    ));
    rest.push_str(&text[line_end..]);
    Ok((value.to_owned(), rest))
}

fn check(
    key: &str,
    index: Option<usize>,
    value: f64,
    ok: bool,
    bound: &'static str,
) -> Result<(), ConfigError> {
    if ok && value.is_finite() {
        return Ok(());
    }
    let key = match index {
        Some(i) => format!("{key}[{i}]"),
        None => key.to_owned(),
    };
    Err(ConfigError::OutOfRange { key, value, bound })
}

fn check_all(
    key: &str,
    values: &[f64],
    ok: impl Fn(f64) -> bool,
    bound: &'static str,
) -> Result<(), ConfigError> {
    values
        .iter()
        .enumerate()
        .try_for_each(|(i, &v)| check(key, Some(i), v, ok(v), bound))
}

/// Bounds on incoming vehicle samples (step 1 of the pipeline). Table `[input]`, optional.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InputBounds {
    /// Largest accepted specific-force magnitude, m/s² (default 100 ≈ 10 g: a fighter pull is
    /// not refused).
    pub max_specific_force: f64,
    /// Largest accepted angular-rate magnitude, rad/s (default 10).
    pub max_angular_velocity: f64,
    /// Shortest accepted time step, s (default 0.1 ms).
    pub min_dt_s: f64,
    /// Longest accepted time step, s (default 100 ms); a longer one is a time jump, refused once.
    pub max_dt_s: f64,
}

impl Default for InputBounds {
    fn default() -> Self {
        Self {
            max_specific_force: 100.0,
            max_angular_velocity: 10.0,
            min_dt_s: 1e-4,
            max_dt_s: 0.1,
        }
    }
}

impl InputBounds {
    fn validate(&self) -> Result<(), ConfigError> {
        check(
            "input.max_specific_force",
            None,
            self.max_specific_force,
            self.max_specific_force > 0.0,
            "must be > 0",
        )?;
        check(
            "input.max_angular_velocity",
            None,
            self.max_angular_velocity,
            self.max_angular_velocity > 0.0,
            "must be > 0",
        )?;
        check(
            "input.min_dt_s",
            None,
            self.min_dt_s,
            self.min_dt_s > 0.0,
            "must be > 0",
        )?;
        check(
            "input.max_dt_s",
            None,
            self.max_dt_s,
            self.max_dt_s > self.min_dt_s,
            "must be > input.min_dt_s",
        )
    }
}

/// A washout configuration; the `algorithm` key selects the variant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "algorithm", rename_all = "kebab-case")]
// One per session, built once: the adaptive washout's parameter tables inline cost nothing that
// boxing would save.
#[allow(clippy::large_enum_variant)]
pub enum CueingConfig {
    /// Classical washout (Reid & Nahon, as in Pouliot et al. Fig. 2).
    Classical(ClassicalConfig),
    /// Coordinated washout with cross-product residual-tilt feedback (Schmidt & Conrad 1970,
    /// sec. 4.5).
    Coordinated(CoordinatedConfig),
    /// Spherical washout for a centrifuge platform (Wentink et al. 2005, Fig. 3).
    Spherical(SphericalConfig),
    /// Steepest-descent adaptive washout after Parrish et al. (1975) as far as the 1983
    /// ground-handling paper documents it; the tilt law is this project's reconstruction.
    Adaptive(AdaptiveConfig),
    /// Model-predictive cueing with the vestibular models in the prediction (this project's,
    /// after the optimal and model-predictive washouts of the literature).
    Mpc(MpcConfig),
}

/// The `algorithm` values [`CueingConfig::from_toml`] knows.
pub const ALGORITHMS: &[&str] = &["classical", "coordinated", "spherical", "adaptive", "mpc"];

impl CueingConfig {
    /// Parses and validates a cueing TOML document.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let (algorithm, rest) = split_tag(text, "algorithm")?;
        let config = match algorithm.as_str() {
            "classical" => CueingConfig::Classical(parse(&rest)?),
            "coordinated" => CueingConfig::Coordinated(parse(&rest)?),
            "spherical" => CueingConfig::Spherical(parse(&rest)?),
            "adaptive" => CueingConfig::Adaptive(parse(&rest)?),
            "mpc" => CueingConfig::Mpc(parse(&rest)?),
            other => return Err(unknown_tag("algorithm", other, ALGORITHMS)),
        };
        config.validate()?;
        Ok(config)
    }

    /// Renders the configuration as TOML that [`CueingConfig::from_toml`] reads back.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string(self).map_err(|e| ConfigError::Toml(e.to_string()))
    }

    /// Checks every value against its bound.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self {
            CueingConfig::Classical(c) => c.validate(),
            CueingConfig::Coordinated(c) => c.validate(),
            CueingConfig::Spherical(c) => c.validate(),
            CueingConfig::Adaptive(c) => c.validate(),
            CueingConfig::Mpc(c) => c.validate(),
        }
    }

    /// Bounds on incoming samples.
    pub fn input_bounds(&self) -> &InputBounds {
        match self {
            CueingConfig::Classical(c) => &c.input,
            CueingConfig::Coordinated(c) => &c.input,
            CueingConfig::Spherical(c) => &c.input,
            CueingConfig::Adaptive(c) => &c.input,
            CueingConfig::Mpc(c) => &c.input,
        }
    }

    /// The ground regime, if the washout has one (`[ground]`; the spherical washout has none),
    /// with the washout's own scale on the longitudinal specific force `f_x` (its deviation from
    /// 1 g), which the regime's `longitudinal_scale` replaces on the ground.
    pub fn ground(&self) -> Option<(&GroundConfig, f64)> {
        match self {
            CueingConfig::Classical(c) => c.ground.as_ref().map(|g| (g, c.translational.scale[0])),
            CueingConfig::Coordinated(c) => c.ground.as_ref().map(|g| (g, c.force.scale[0])),
            CueingConfig::Spherical(_) => None,
            CueingConfig::Adaptive(c) => c
                .ground
                .as_ref()
                .map(|g| (g, c.input_conditioning.scale[0])),
            CueingConfig::Mpc(_) => None,
        }
    }

    /// The one-line description, if the file has one.
    pub fn description(&self) -> Option<&str> {
        match self {
            CueingConfig::Classical(c) => c.description.as_deref(),
            CueingConfig::Coordinated(c) => c.description.as_deref(),
            CueingConfig::Spherical(c) => c.description.as_deref(),
            CueingConfig::Adaptive(c) => c.description.as_deref(),
            CueingConfig::Mpc(c) => c.description.as_deref(),
        }
    }
}

/// A platform; the `kind` key selects the kinematics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
// One per session, built once and never moved on the hot path: the hexapod's joint tables
// inline cost nothing that boxing would save.
#[allow(clippy::large_enum_variant)]
pub enum PlatformConfig {
    /// A six-legged Stewart platform.
    Hexapod(HexapodConfig),
    /// Three translational drives carrying a three-gimbal cab (the Ames All-Axis Motion
    /// Generator, Schmidt & Conrad App. A).
    Gimbal(GimbalConfig),
    /// A central yaw arm with radial and heave drives carrying a three-gimbal cab (Desdemona,
    /// Wentink et al. 2005).
    Centrifuge(CentrifugeConfig),
}

/// The `kind` values [`PlatformConfig::from_toml`] knows.
pub const PLATFORM_KINDS: &[&str] = &["hexapod", "gimbal", "centrifuge"];

impl PlatformConfig {
    /// Parses and validates a platform TOML document.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let (kind, rest) = split_tag(text, "kind")?;
        let config = match kind.as_str() {
            "hexapod" => PlatformConfig::Hexapod(parse(&rest)?),
            "gimbal" => PlatformConfig::Gimbal(parse(&rest)?),
            "centrifuge" => PlatformConfig::Centrifuge(parse(&rest)?),
            other => return Err(unknown_tag("kind", other, PLATFORM_KINDS)),
        };
        config.validate()?;
        Ok(config)
    }

    /// Renders the configuration as TOML that [`PlatformConfig::from_toml`] reads back.
    pub fn to_toml(&self) -> Result<String, ConfigError> {
        toml::to_string(self).map_err(|e| ConfigError::Toml(e.to_string()))
    }

    /// Checks every value against its bound.
    pub fn validate(&self) -> Result<(), ConfigError> {
        match self {
            PlatformConfig::Hexapod(h) => h.validate(),
            PlatformConfig::Gimbal(g) => g.validate(),
            PlatformConfig::Centrifuge(c) => c.validate(),
        }
    }

    /// Per-DOF limits of the pose: a hexapod's and a gimbal platform's `[limits]`, and for a
    /// centrifuge the bounds its joints' limits imply ([`CentrifugeConfig::limits`]).
    pub fn limits(&self) -> LimitsConfig {
        match self {
            PlatformConfig::Hexapod(h) => h.limits.clone(),
            PlatformConfig::Gimbal(g) => g.limits.clone(),
            PlatformConfig::Centrifuge(c) => c.limits(),
        }
    }

    /// Pilot head relative to the motion reference point, platform axes, m.
    pub fn pilot_head_m(&self) -> [f64; 3] {
        match self {
            PlatformConfig::Hexapod(h) => h.pilot_head_m,
            PlatformConfig::Gimbal(g) => g.pilot_head_m,
            PlatformConfig::Centrifuge(c) => c.pilot_head_m,
        }
    }

    /// Which DOF the platform moves, where the washout runs, and the HF emulator.
    pub fn motion(&self) -> &MotionConfig {
        match self {
            PlatformConfig::Hexapod(h) => &h.motion,
            PlatformConfig::Gimbal(g) => &g.motion,
            PlatformConfig::Centrifuge(c) => &c.motion,
        }
    }

    /// The one-line description, if the file has one.
    pub fn description(&self) -> Option<&str> {
        match self {
            PlatformConfig::Hexapod(h) => h.description.as_deref(),
            PlatformConfig::Gimbal(g) => g.description.as_deref(),
            PlatformConfig::Centrifuge(c) => c.description.as_deref(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets;

    fn moog_text() -> &'static str {
        presets::find(presets::PresetKind::Cueing, "moog-mb-e")
            .expect("preset")
            .toml
    }

    #[test]
    fn the_documented_classical_keys_parse() {
        let CueingConfig::Classical(c) = CueingConfig::from_toml(moog_text()).expect("valid")
        else {
            panic!("moog-mb-e is classical");
        };
        assert_eq!(c.translational.hp_omega, [2.95, 7.05, 7.05]);
        assert_eq!(c.rotational.hp_omega, [2.45, 2.06, 1.85]);
        assert_eq!(c.tilt.rate_limit_deg_s, 3.0);
        assert_eq!(c.input, InputBounds::default());
    }

    #[test]
    fn unknown_key_is_named() {
        let text = moog_text().replace(
            "hp_zeta = [1.0, 1.0, 1.0]",
            "hp_zeta = [1.0, 1.0, 1.0]\nhp_omgea = 3",
        );
        let err = CueingConfig::from_toml(&text).expect_err("unknown key");
        assert!(err.to_string().contains("hp_omgea"), "{err}");
    }

    #[test]
    fn wrong_length_is_named() {
        let text = moog_text().replace("hp_omega = [2.95, 7.05, 7.05]", "hp_omega = [2.95, 7.05]");
        let err = CueingConfig::from_toml(&text)
            .expect_err("wrong length")
            .to_string();
        assert!(err.contains("hp_omega") && err.contains("length"), "{err}");
    }

    #[test]
    fn out_of_range_names_key_value_and_bound() {
        let text = moog_text().replace(
            "hp_omega = [2.45, 2.06, 1.85]",
            "hp_omega = [2.45, -2.0, 1.85]",
        );
        let err = CueingConfig::from_toml(&text).expect_err("negative ω");
        assert_eq!(
            err,
            ConfigError::OutOfRange {
                key: "rotational.hp_omega[1]".into(),
                value: -2.0,
                bound: "must be > 0"
            }
        );
        assert_eq!(
            err.to_string(),
            "rotational.hp_omega[1] = -2 is out of range: must be > 0"
        );
    }

    #[test]
    fn unknown_algorithm_is_refused() {
        let text = moog_text().replace("algorithm = \"classical\"", "algorithm = \"optimal\"");
        let err = CueingConfig::from_toml(&text)
            .expect_err("unknown algorithm")
            .to_string();
        assert!(err.contains("optimal"), "{err}");
    }

    #[test]
    fn configs_round_trip_through_toml() {
        for preset in presets::all() {
            match preset.kind {
                presets::PresetKind::Cueing => {
                    let c = CueingConfig::from_toml(preset.toml).expect("valid");
                    assert_eq!(
                        CueingConfig::from_toml(&c.to_toml().expect("renders"))
                            .expect("round trip"),
                        c,
                        "{}",
                        preset.name
                    );
                }
                presets::PresetKind::Platform => {
                    let p = PlatformConfig::from_toml(preset.toml).expect("valid");
                    assert_eq!(
                        PlatformConfig::from_toml(&p.to_toml().expect("renders"))
                            .expect("round trip"),
                        p,
                        "{}",
                        preset.name
                    );
                }
            }
        }
    }

    #[test]
    fn platform_unknown_key_and_wrong_length_are_named() {
        let text = presets::find(presets::PresetKind::Platform, "stewart-utias")
            .expect("preset")
            .toml;
        let typo = text.replace("leg_min_m = 1.70", "leg_minimum_m = 1.70");
        let err = PlatformConfig::from_toml(&typo)
            .expect_err("unknown key")
            .to_string();
        assert!(err.contains("leg_minimum_m"), "{err}");
        let short = text.replace(
            "velocity = [0.8, 0.8, 0.8, 34.4, 34.4, 34.4]",
            "velocity = [0.8, 0.8, 0.8]",
        );
        let err = PlatformConfig::from_toml(&short)
            .expect_err("wrong length")
            .to_string();
        assert!(
            err.contains("velocity") && err.contains("length 6"),
            "{err}"
        );
        let kind = text.replace("kind = \"hexapod\"", "kind = \"carousel\"");
        let err = PlatformConfig::from_toml(&kind)
            .expect_err("unknown kind")
            .to_string();
        assert!(
            err.contains("carousel") && err.contains("centrifuge"),
            "{err}"
        );
    }

    #[test]
    fn platform_with_neutral_outside_stroke_is_refused() {
        let text = presets::find(presets::PresetKind::Platform, "stewart-utias")
            .expect("preset")
            .toml;
        let text = text.replace("leg_max_m = 2.66", "leg_max_m = 2.0");
        let err = PlatformConfig::from_toml(text.as_str())
            .expect_err("neutral outside stroke")
            .to_string();
        assert!(
            err.contains("neutral pose") && err.contains("leg 1"),
            "{err}"
        );
    }

    #[test]
    fn motion_settings_are_checked_with_their_key() {
        let sph = presets::find(presets::PresetKind::Platform, "sph-utias")
            .expect("preset")
            .toml;
        let cg_missing = sph
            .replace(
                "washout_location = \"reference-point\"",
                "washout_location = \"cg\"",
            )
            .replace("cg_m = [0.0, 0.0, -1.3]", "");
        let err = PlatformConfig::from_toml(&cg_missing).expect_err("cg without cg_m");
        assert_eq!(
            err.to_string(),
            "motion.cg_m: required by washout_location = \"cg\""
        );
        let hf_on_stewart = presets::find(presets::PresetKind::Platform, "stewart-utias")
            .expect("preset")
            .toml
            .replace(
                "[hexapod]",
                "[motion.hf_emulator]\nlever_arm_m = [1.25, 0.0, 0.0]\n\n[hexapod]",
            );
        let err = PlatformConfig::from_toml(&hf_on_stewart).expect_err("nothing to emulate");
        assert!(
            err.to_string().starts_with("motion.hf_emulator: emulates"),
            "{err}"
        );
        let hf_at_head = sph
            .replace(
                "washout_location = \"reference-point\"",
                "washout_location = \"pilot-head\"",
            )
            .replace(
                "cg_m = [0.0, 0.0, -1.3]",
                "cg_m = [0.0, 0.0, -1.3]\nhf_emulator = { lever_arm_m = [1.25, 0.0, 0.0] }",
            );
        let err = PlatformConfig::from_toml(&hf_at_head).expect_err("two washout points");
        assert!(
            err.to_string()
                .starts_with("motion.washout_location: the HF emulator's"),
            "{err}"
        );
        let unknown = sph.replace(
            "washout_location = \"reference-point\"",
            "washout_location = \"seat\"",
        );
        let err = PlatformConfig::from_toml(&unknown)
            .expect_err("unknown location")
            .to_string();
        assert!(err.contains("seat") && err.contains("pilot-head"), "{err}");
    }
}
