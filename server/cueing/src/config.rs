//! Cueing and platform configuration, read from TOML.
//!
//! The keys are a public contract (users, scripts and other tools write them): unknown keys and
//! arrays of the wrong length are errors that name the key, and every value is checked against
//! its bound by [`CueingConfig::validate`] / [`PlatformConfig::validate`], whose errors name the
//! key, the value and the bound. Human-facing angles are in degrees only where the key says so
//! (`_deg`, and the rotational rows of `[limits]`); everything is converted to SI once, here.

use serde::{Deserialize, Serialize};

use crate::dof::{Dof, Dof6};

mod centrifuge;
mod coordinated;
mod spherical;
pub use centrifuge::{
    ANGULAR_JOINTS, CentrifugeConfig, CentrifugeGeometry, ENDLESS_DEG, JointRateLimits,
};
pub use coordinated::{
    CoordinatedConfig, ForceConditioning, InertialWashout, NormalChannel, RateConditioning,
    ShapingNetwork, TiltLimits,
};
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
pub enum CueingConfig {
    /// Classical washout (Reid & Nahon, as in Pouliot et al. Fig. 2).
    Classical(ClassicalConfig),
    /// Coordinated washout with cross-product residual-tilt feedback (Schmidt & Conrad 1970,
    /// sec. 4.5).
    Coordinated(CoordinatedConfig),
    /// Spherical washout for a centrifuge platform (Wentink et al. 2005, Fig. 3).
    Spherical(SphericalConfig),
}

/// The `algorithm` values [`CueingConfig::from_toml`] knows.
pub const ALGORITHMS: &[&str] = &["classical", "coordinated", "spherical"];

impl CueingConfig {
    /// Parses and validates a cueing TOML document.
    pub fn from_toml(text: &str) -> Result<Self, ConfigError> {
        let (algorithm, rest) = split_tag(text, "algorithm")?;
        let config = match algorithm.as_str() {
            "classical" => CueingConfig::Classical(parse(&rest)?),
            "coordinated" => CueingConfig::Coordinated(parse(&rest)?),
            "spherical" => CueingConfig::Spherical(parse(&rest)?),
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
        }
    }

    /// Bounds on incoming samples.
    pub fn input_bounds(&self) -> &InputBounds {
        match self {
            CueingConfig::Classical(c) => &c.input,
            CueingConfig::Coordinated(c) => &c.input,
            CueingConfig::Spherical(c) => &c.input,
        }
    }

    /// The one-line description, if the file has one.
    pub fn description(&self) -> Option<&str> {
        match self {
            CueingConfig::Classical(c) => c.description.as_deref(),
            CueingConfig::Coordinated(c) => c.description.as_deref(),
            CueingConfig::Spherical(c) => c.description.as_deref(),
        }
    }
}

/// Classical washout parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClassicalConfig {
    /// One-line description shown by `motion-server presets`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Input bounds; defaults when absent.
    #[serde(default)]
    pub input: InputBounds,
    /// Translational channel, per axis x, y, z.
    pub translational: TranslationalConfig,
    /// Tilt coordination.
    pub tilt: TiltConfig,
    /// Rotational channel, per axis roll, pitch, yaw.
    pub rotational: RotationalConfig,
}

/// `[translational]`: conditioning and the high-pass of the specific force, per axis `[x, y, z]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TranslationalConfig {
    /// Scale on the deviation from 1 g.
    pub scale: [f64; 3],
    /// Soft limit on the scaled deviation from 1 g, m/s².
    pub limit: [f64; 3],
    /// Natural frequency of the 2nd-order high-pass, rad/s.
    pub hp_omega: [f64; 3],
    /// Damping of the 2nd-order high-pass.
    pub hp_zeta: [f64; 3],
    /// Break frequency of the extra 1st-order high-pass (3rd order), rad/s; 0 = off.
    pub hp_break: [f64; 3],
}

/// `[tilt]`: tilt coordination of the low-frequency fx, fy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltConfig {
    /// Tilt coordination on or off.
    pub enabled: bool,
    /// Natural frequency of the 2nd-order low-pass on `[fx, fy]`, rad/s.
    pub lp_omega: [f64; 2],
    /// Damping of the low-pass on `[fx, fy]`.
    pub lp_zeta: [f64; 2],
    /// Largest tilt rate, deg/s (kept below the rotation perception threshold).
    pub rate_limit_deg_s: f64,
}

/// `[rotational]`: conditioning and the high-pass of the angular rates, per axis
/// `[roll, pitch, yaw]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotationalConfig {
    /// Scale on the angular rates.
    pub scale: [f64; 3],
    /// Soft limit on the scaled rates, rad/s.
    pub limit: [f64; 3],
    /// Natural frequency of the 2nd-order high-pass, rad/s.
    pub hp_omega: [f64; 3],
    /// Damping of the 2nd-order high-pass.
    pub hp_zeta: [f64; 3],
}

impl ClassicalConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        self.input.validate()?;
        let t = &self.translational;
        check_all(
            "translational.scale",
            &t.scale,
            |v| v >= 0.0,
            "must be >= 0",
        )?;
        check_all("translational.limit", &t.limit, |v| v > 0.0, "must be > 0")?;
        check_all(
            "translational.hp_omega",
            &t.hp_omega,
            |v| v > 0.0,
            "must be > 0",
        )?;
        check_all(
            "translational.hp_zeta",
            &t.hp_zeta,
            |v| v >= 0.0,
            "must be >= 0",
        )?;
        check_all(
            "translational.hp_break",
            &t.hp_break,
            |v| v >= 0.0,
            "must be >= 0 (0 = off)",
        )?;
        let tilt = &self.tilt;
        check_all("tilt.lp_omega", &tilt.lp_omega, |v| v > 0.0, "must be > 0")?;
        check_all("tilt.lp_zeta", &tilt.lp_zeta, |v| v >= 0.0, "must be >= 0")?;
        check(
            "tilt.rate_limit_deg_s",
            None,
            tilt.rate_limit_deg_s,
            tilt.rate_limit_deg_s > 0.0,
            "must be > 0",
        )?;
        let r = &self.rotational;
        check_all("rotational.scale", &r.scale, |v| v >= 0.0, "must be >= 0")?;
        check_all("rotational.limit", &r.limit, |v| v > 0.0, "must be > 0")?;
        check_all(
            "rotational.hp_omega",
            &r.hp_omega,
            |v| v > 0.0,
            "must be > 0",
        )?;
        check_all(
            "rotational.hp_zeta",
            &r.hp_zeta,
            |v| v >= 0.0,
            "must be >= 0",
        )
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

/// A hexapod: limits plus joint geometry and leg stroke.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HexapodConfig {
    /// One-line description shown by `motion-server presets`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Pilot head relative to the motion reference point, platform axes, m.
    #[serde(default)]
    pub pilot_head_m: [f64; 3],
    /// Per-DOF limits.
    pub limits: LimitsConfig,
    /// Active DOF, washout location, HF emulator, lead compensation; all optional.
    #[serde(default)]
    pub motion: MotionConfig,
    /// Joint geometry and stroke.
    pub hexapod: HexapodGeometry,
}

/// A gimbal platform: limits plus the gimbals' travel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GimbalConfig {
    /// One-line description shown by `motion-server presets`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Pilot head relative to the motion reference point (the gimbals' centre), platform axes, m.
    #[serde(default)]
    pub pilot_head_m: [f64; 3],
    /// Per-DOF limits; x, y, z are the drives' own travel.
    pub limits: LimitsConfig,
    /// Active DOF, washout location, HF emulator, lead compensation; all optional.
    #[serde(default)]
    pub motion: MotionConfig,
    /// The gimbals.
    pub gimbal: GimbalGeometry,
}

/// `[gimbal]`: gimbal order pitch (outer), yaw (middle), roll (inner).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GimbalGeometry {
    /// `[pitch, yaw, roll]` gimbal travel, symmetric, deg; the yaw (middle) gimbal must stay
    /// below the gimbal lock at 90°.
    pub gimbal_limits_deg: [f64; 3],
}

/// The keys every platform kind has: `[motion]` and `pilot_head_m`. (The kinds repeat them as
/// fields because `deny_unknown_fields`, which names a mistyped key, cannot be combined with a
/// flattened shared struct.)
fn validate_motion(motion: &MotionConfig, pilot_head_m: &[f64; 3]) -> Result<(), ConfigError> {
    motion.validate()?;
    check_all("pilot_head_m", pilot_head_m, |_| true, "must be finite")
}

impl GimbalConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        self.limits.validate()?;
        validate_motion(&self.motion, &self.pilot_head_m)?;
        let travel = &self.gimbal.gimbal_limits_deg;
        check_all(
            "gimbal.gimbal_limits_deg",
            travel,
            |v| v > 0.0 && v <= 180.0,
            "must be in (0, 180]",
        )?;
        check(
            "gimbal.gimbal_limits_deg",
            Some(1),
            travel[1],
            travel[1] < 80.0,
            "the yaw (middle) gimbal must stay below 80 deg, clear of the gimbal lock at 90",
        )
    }
}

/// `[motion]`: which DOF a platform moves and where the washout runs (Pouliot et al. 1996,
/// sec. 3.2–3.4). Every key is optional: all six DOF, washout at the motion reference point, no
/// HF emulator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MotionConfig {
    /// `[x, y, z, roll, pitch, yaw]`: the DOF the platform moves. A 3-DOF SPH moves the three
    /// rotations, an HPR heave, roll and pitch; the others stay at 0 at the washout point.
    pub active_dofs: [bool; 6],
    /// Where the washout runs: `reference-point` (the platform centroid, the usual convention),
    /// `pilot-head` or `cg`.
    pub washout_location: WashoutLocation,
    /// Centre of gravity of platform and cockpit relative to the motion reference point, platform
    /// axes, m; required by `washout_location = "cg"`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cg_m: Option<[f64; 3]>,
    /// The high-frequency emulator (Pouliot et al. sec. 3.4), for platforms without some
    /// translations; absent = off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hf_emulator: Option<HfEmulatorConfig>,
    /// Lead compensation of the servo command (Schmidt & Conrad App. A, eq. A.1); absent = off.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lead_compensation: Option<LeadCompensationConfig>,
}

/// `[motion.lead_compensation]`: `y_c = a2·ÿ + a1·ẏ + y` per DOF `[x, y, z, roll, pitch, yaw]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LeadCompensationConfig {
    /// `a1`, s.
    pub a1_s: Dof6,
    /// `a2`, s².
    pub a2_s2: Dof6,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            active_dofs: [true; 6],
            washout_location: WashoutLocation::ReferencePoint,
            cg_m: None,
            hf_emulator: None,
            lead_compensation: None,
        }
    }
}

/// Where the washout is computed (Pouliot et al. sec. 3.2).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WashoutLocation {
    /// The motion reference point (platform centroid): "@CP".
    ReferencePoint,
    /// The pilot's head: "@PH", no spurious translational cues at the head.
    PilotHead,
    /// The centre of gravity of platform and cockpit: "@CG".
    Cg,
}

/// `[motion.hf_emulator]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HfEmulatorConfig {
    /// `R_o`: the pilot's head relative to the centre the platform rotates about, platform axes,
    /// m (Pouliot: (1.25, 0, 0) for SPH, (0, 0, −1.25) for HPR). That centre is then the washout
    /// point, so `washout_location` must be left at its default.
    pub lever_arm_m: [f64; 3],
}

impl MotionConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        if let Some(lead) = &self.lead_compensation {
            check_all(
                "motion.lead_compensation.a1_s",
                &lead.a1_s,
                |v| v >= 0.0,
                "must be >= 0",
            )?;
            check_all(
                "motion.lead_compensation.a2_s2",
                &lead.a2_s2,
                |v| v >= 0.0,
                "must be >= 0",
            )?;
        }
        if let Some(cg) = &self.cg_m {
            check_all("motion.cg_m", cg, |_| true, "must be finite")?;
        }
        if self.washout_location == WashoutLocation::Cg && self.cg_m.is_none() {
            return Err(ConfigError::Inconsistent {
                key: "motion.cg_m".into(),
                message: "required by washout_location = \"cg\"".into(),
            });
        }
        if let Some(hf) = &self.hf_emulator {
            check_all(
                "motion.hf_emulator.lever_arm_m",
                &hf.lever_arm_m,
                |_| true,
                "must be finite",
            )?;
            let length = hf.lever_arm_m.iter().map(|v| v * v).sum::<f64>().sqrt();
            check(
                "motion.hf_emulator.lever_arm_m",
                None,
                length,
                length >= 0.1,
                "must be at least 0.1 m long",
            )?;
            if self.active_dofs[..3].iter().all(|&active| active) {
                return Err(ConfigError::Inconsistent {
                    key: "motion.hf_emulator".into(),
                    message: "emulates translations the platform lacks, but every translation \
                              is active"
                        .into(),
                });
            }
            if self.washout_location != WashoutLocation::ReferencePoint {
                return Err(ConfigError::Inconsistent {
                    key: "motion.washout_location".into(),
                    message: "the HF emulator's centre of rotation (pilot head − lever_arm_m) is \
                              the washout point; leave washout_location at \"reference-point\""
                        .into(),
                });
            }
        }
        Ok(())
    }
}

/// `[limits]`, each `[x, y, z, roll, pitch, yaw]` in m, m/s, m/s² and deg, deg/s, deg/s².
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimitsConfig {
    /// Largest excursion from neutral, symmetric: m and deg.
    pub position: Dof6,
    /// Largest speed: m/s and deg/s.
    pub velocity: Dof6,
    /// Largest acceleration: m/s² and deg/s².
    pub acceleration: Dof6,
}

impl LimitsConfig {
    /// The limits in SI (angles in rad), per DOF: `(position, velocity, acceleration)`.
    pub fn si(&self) -> (Dof6, Dof6, Dof6) {
        let to_si = |row: &Dof6| {
            let mut out = *row;
            for dof in Dof::ALL.iter().filter(|d| d.is_rotation()) {
                out[dof.index()] = row[dof.index()].to_radians();
            }
            out
        };
        (
            to_si(&self.position),
            to_si(&self.velocity),
            to_si(&self.acceleration),
        )
    }

    /// Every row > 0; rotations < 90° (the Z-Y-X pose is singular at pitch ±90°).
    fn validate(&self) -> Result<(), ConfigError> {
        check_all(
            "limits.position",
            &self.position,
            |v| v > 0.0,
            "must be > 0",
        )?;
        check_all(
            "limits.velocity",
            &self.velocity,
            |v| v > 0.0,
            "must be > 0",
        )?;
        check_all(
            "limits.acceleration",
            &self.acceleration,
            |v| v > 0.0,
            "must be > 0",
        )?;
        for rot in 3..6 {
            check(
                "limits.position",
                Some(rot),
                self.position[rot],
                self.position[rot] < 90.0,
                "rotations must be < 90 deg",
            )?;
        }
        Ok(())
    }
}

/// `[hexapod]`: joint centres and leg stroke.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HexapodGeometry {
    /// Base joints B_i in the fixed frame I, m (z down, so below the platform is positive z).
    pub base_joints_m: [[f64; 3]; 6],
    /// Platform joints A_i in the platform frame, relative to the motion reference point, m.
    pub platform_joints_m: [[f64; 3]; 6],
    /// Shortest leg, joint centre to joint centre, m.
    pub leg_min_m: f64,
    /// Longest leg, m.
    pub leg_max_m: f64,
}

impl HexapodConfig {
    fn validate(&self) -> Result<(), ConfigError> {
        self.limits.validate()?;
        validate_motion(&self.motion, &self.pilot_head_m)?;
        let g = &self.hexapod;
        for (i, joint) in g
            .base_joints_m
            .iter()
            .chain(&g.platform_joints_m)
            .enumerate()
        {
            let key = if i < 6 {
                "hexapod.base_joints_m"
            } else {
                "hexapod.platform_joints_m"
            };
            check_all(key, joint, |_| true, "must be finite").map_err(|_| {
                ConfigError::Inconsistent {
                    key: format!("{key}[{}]", i % 6),
                    message: "joint coordinates must be finite".into(),
                }
            })?;
        }
        check(
            "hexapod.leg_min_m",
            None,
            g.leg_min_m,
            g.leg_min_m > 0.0,
            "must be > 0",
        )?;
        check(
            "hexapod.leg_max_m",
            None,
            g.leg_max_m,
            g.leg_max_m > g.leg_min_m,
            "must be > hexapod.leg_min_m",
        )?;
        let neutral = crate::platform::stewart::Hexapod::new(g).leg_lengths(&[0.0; 6]);
        if let Some((leg, length)) = neutral
            .iter()
            .enumerate()
            .find(|(_, l)| **l <= g.leg_min_m || **l >= g.leg_max_m)
        {
            return Err(ConfigError::Inconsistent {
                key: "hexapod".into(),
                message: format!(
                    "leg {} is {length:.4} m in the neutral pose, outside the stroke [{}, {}] m",
                    leg + 1,
                    g.leg_min_m,
                    g.leg_max_m
                ),
            });
        }
        Ok(())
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
