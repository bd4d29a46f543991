//! `algorithm = "coordinated"`: the coordinated washout of Schmidt & Conrad 1970, sec. 4.5
//! (Fig. 4.7–4.9). What each key drives is in [`crate::washout::coordinated`].

use serde::{Deserialize, Serialize};

use super::{ConfigError, GroundConfig, InputBounds, check, check_all};
use crate::frames::STANDARD_GRAVITY;
use crate::washout::coordinated::MAX_TILT_RAD;

/// Coordinated washout parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoordinatedConfig {
    /// One-line description shown by `motion-server presets`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Input bounds; defaults when absent.
    #[serde(default)]
    pub input: InputBounds,
    /// Conditioning of the specific force.
    pub force: ForceConditioning,
    /// The cab-reference high-pass of the normal-force variation (Fig. 4.9).
    pub normal: NormalChannel,
    /// The residual-tilt shaping network `K1 + K2/s + K3/s²` on the cross product (Fig. 4.7).
    pub tilt_feedback: ShapingNetwork,
    /// The same network on the yaw angle: washout about the g vector (sec. 4.5, property e).
    pub yaw_feedback: ShapingNetwork,
    /// Conditioning of the body rates (the scale `K_ω` of sec. 4.5).
    pub rotational: RateConditioning,
    /// Inertial washout around the drives' double integration (`K_ṙ`, `K_r` of Fig. 4.9).
    pub inertial_washout: InertialWashout,
    /// Rate and acceleration limits on the cab's roll and pitch (this project's: the paper's
    /// loop has none); absent, the loop's rotation is unlimited and the envelope alone limits it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tilt_limits: Option<TiltLimits>,
    /// The ground regime; absent, the washout runs as in flight on the ground too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground: Option<GroundConfig>,
}

/// `[tilt_limits]`: the roll and pitch the loop commands move at most this fast and accelerate at
/// most this hard, so the envelope need not: what the tilt has not reached yet stays in the cross
/// product, which the drives present (the residual of sec. 4.5).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltLimits {
    /// Largest roll and pitch rate, deg/s.
    pub rate_deg_s: f64,
    /// Largest roll and pitch acceleration, deg/s².
    pub acceleration_deg_s2: f64,
}

/// `[force]`: scale and soft limit of the deviation from 1 g, per axis `[x, y, z]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForceConditioning {
    /// Scale on the deviation from 1 g (`k1`, `k2` of eq. 4.15 for x and y).
    pub scale: [f64; 3],
    /// Soft limit on the scaled deviation, m/s² (sec. 4.5: x and y kept under about 0.2 g so
    /// the residual tilts stay modest).
    pub limit: [f64; 3],
}

/// `[normal]`: 2nd-order high-pass `s²/(s² + 2ζωs + ω²)` on the normal-force variation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NormalChannel {
    /// Natural frequency, rad/s.
    pub hp_omega: f64,
    /// Damping.
    pub hp_zeta: f64,
}

/// A shaping network `K1 + K2/s + K3/s²` (Schmidt & Conrad Fig. 4.7: "a shaping network with an
/// s² in the denominator"). In `[tilt_feedback]` its input is a horizontal drive acceleration
/// (m/s²) and its output a washout rate (rad/s); in `[yaw_feedback]` the input is the yaw angle
/// (rad).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShapingNetwork {
    /// `[K1, K2, K3]`: proportional, single- and double-integral gains.
    pub gains: [f64; 3],
}

/// `[rotational]`: scale and soft limit of the body rates `[p, q, r]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RateConditioning {
    /// Scale `K_ω`.
    pub scale: [f64; 3],
    /// Soft limit on the scaled rates, rad/s.
    pub limit: [f64; 3],
}

/// `[inertial_washout]`: each drive is `ẍ = a − 2ζω·ẋ − ω²·x`, per axis `[x, y, z]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InertialWashout {
    /// ω, rad/s (sec. 4.5: "set experimentally at their lowest permissible values").
    pub omega: [f64; 3],
    /// ζ.
    pub zeta: [f64; 3],
}

impl CoordinatedConfig {
    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        self.input.validate()?;
        let f = &self.force;
        check_all("force.scale", &f.scale, |v| v >= 0.0, "must be >= 0")?;
        check_all("force.limit", &f.limit, |v| v > 0.0, "must be > 0")?;
        if let Some(ground) = &self.ground {
            ground.validate(f.scale[0])?;
        }
        // The sustained tilt `atan(|f|/g)` must stay inside the washout's tilt clamp.
        let horizontal = f.limit[0].hypot(f.limit[1]);
        let reachable = STANDARD_GRAVITY * MAX_TILT_RAD.tan();
        if horizontal >= reachable {
            return Err(ConfigError::Inconsistent {
                key: "force.limit".into(),
                message: format!(
                    "x and y limits allow a sustained force of {horizontal:.2} m/s², whose tilt \
                     would pass {:.0}° (g·tan = {reachable:.2} m/s²)",
                    MAX_TILT_RAD.to_degrees()
                ),
            });
        }
        check(
            "normal.hp_omega",
            None,
            self.normal.hp_omega,
            self.normal.hp_omega > 0.0,
            "must be > 0",
        )?;
        check(
            "normal.hp_zeta",
            None,
            self.normal.hp_zeta,
            self.normal.hp_zeta >= 0.0,
            "must be >= 0",
        )?;
        // The tilt loop closes through gravity: s³ + g·K1·s² + g·K2·s + g·K3. Without K2 a force
        // step leaves the drive a constant velocity (x = f/(s²·(s + g·K1))): refused.
        self.tilt_feedback
            .validate("tilt_feedback.gains", STANDARD_GRAVITY)?;
        let k2 = self.tilt_feedback.gains[1];
        check(
            "tilt_feedback.gains",
            Some(1),
            k2,
            k2 > 0.0,
            "must be > 0: without it a force step leaves the drives moving",
        )?;
        // The yaw loop closes directly: s³ + K1·s² + K2·s + K3.
        self.yaw_feedback.validate("yaw_feedback.gains", 1.0)?;
        let r = &self.rotational;
        check_all("rotational.scale", &r.scale, |v| v >= 0.0, "must be >= 0")?;
        check_all("rotational.limit", &r.limit, |v| v > 0.0, "must be > 0")?;
        if let Some(t) = &self.tilt_limits {
            check(
                "tilt_limits.rate_deg_s",
                None,
                t.rate_deg_s,
                t.rate_deg_s > 0.0,
                "must be > 0",
            )?;
            check(
                "tilt_limits.acceleration_deg_s2",
                None,
                t.acceleration_deg_s2,
                t.acceleration_deg_s2 > 0.0,
                "must be > 0",
            )?;
        }
        let w = &self.inertial_washout;
        check_all(
            "inertial_washout.omega",
            &w.omega,
            |v| v > 0.0,
            "must be > 0",
        )?;
        check_all(
            "inertial_washout.zeta",
            &w.zeta,
            |v| v >= 0.0,
            "must be >= 0",
        )
    }
}

impl ShapingNetwork {
    /// Gains non-negative, `K1 > 0`, and, when `K3 > 0`, the closed loop
    /// `s³ + b·K1·s² + b·K2·s + b·K3` stable (Routh–Hurwitz: `b·K1·K2 > K3`). `K3 = 0` leaves
    /// the position offset of property c; `K2 = K3 = 0` a first-order loop (the caller decides
    /// whether that is enough).
    fn validate(&self, key: &str, loop_gain: f64) -> Result<(), ConfigError> {
        let [k1, k2, k3] = self.gains;
        check_all(key, &self.gains, |v| v >= 0.0, "must be >= 0")?;
        check(key, Some(0), k1, k1 > 0.0, "must be > 0")?;
        if k3 > 0.0 && loop_gain * k1 * k2 <= k3 {
            return Err(ConfigError::Inconsistent {
                key: key.into(),
                message: format!(
                    "the feedback loop is unstable: K3 = {k3} must be below {loop_gain}·K1·K2 = {}",
                    loop_gain * k1 * k2
                ),
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{ConfigError, CueingConfig};
    use crate::presets::{PresetKind, find};

    fn preset() -> &'static str {
        find(PresetKind::Cueing, "coordinated-ames")
            .expect("preset")
            .toml
    }

    #[test]
    fn the_preset_parses_as_coordinated() {
        let CueingConfig::Coordinated(c) = CueingConfig::from_toml(preset()).expect("valid") else {
            panic!("coordinated-ames is coordinated");
        };
        assert_eq!(c.tilt_feedback.gains, [0.305915, 0.305915, 0.101972]);
        assert_eq!(c.force.limit, [2.0, 2.0, 3.0]);
    }

    #[test]
    fn an_unstable_feedback_loop_is_refused_with_the_bound() {
        let text = preset().replace("gains = [1.5, 0.75, 0.125]", "gains = [0.1, 0.1, 0.125]");
        let err = CueingConfig::from_toml(&text).expect_err("unstable yaw loop");
        assert_eq!(
            err.to_string(),
            "yaw_feedback.gains: the feedback loop is unstable: K3 = 0.125 must be below \
             1·K1·K2 = 0.010000000000000002"
        );
    }

    #[test]
    fn a_negative_gain_is_named() {
        let text = preset().replace(
            "gains = [0.305915, 0.305915, 0.101972]",
            "gains = [0.305915, -0.3, 0.101972]",
        );
        assert_eq!(
            CueingConfig::from_toml(&text).expect_err("negative gain"),
            ConfigError::OutOfRange {
                key: "tilt_feedback.gains[1]".into(),
                value: -0.3,
                bound: "must be >= 0"
            }
        );
    }

    #[test]
    fn force_limits_beyond_the_tilt_clamp_and_a_missing_k2_are_refused() {
        let text = preset().replace("limit = [2.0, 2.0, 3.0]", "limit = [15.0, 15.0, 3.0]");
        let err = CueingConfig::from_toml(&text)
            .expect_err("beyond 60 degrees")
            .to_string();
        assert!(
            err.starts_with("force.limit: x and y limits allow a sustained force of 21.21 m/s²"),
            "{err}"
        );
        let text = preset().replace(
            "gains = [0.305915, 0.305915, 0.101972]",
            "gains = [0.305915, 0.0, 0.0]",
        );
        let err = CueingConfig::from_toml(&text)
            .expect_err("no K2")
            .to_string();
        assert!(
            err.starts_with("tilt_feedback.gains[1] = 0 is out of range"),
            "{err}"
        );
    }
}
