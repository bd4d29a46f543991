//! The classical washout's parameters (`algorithm = "classical"`): per-axis scale, soft limit and
//! high-pass of the translational and rotational channels, and tilt coordination.

use serde::{Deserialize, Serialize};

use super::{ConfigError, GroundConfig, InputBounds, check, check_all};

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
    /// The ground regime; absent, the washout runs as in flight on the ground too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground: Option<GroundConfig>,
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
    pub(super) fn validate(&self) -> Result<(), ConfigError> {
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
        if let Some(ground) = &self.ground {
            ground.validate(t.scale[0])?;
        }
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
