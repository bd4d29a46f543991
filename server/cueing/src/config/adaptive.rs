//! `algorithm = "adaptive"`: the steepest-descent adaptive washout after Parrish et al. (1975) as
//! far as the 1983 ground-handling paper documents it (Langley, NASA TP 1983, Table II); the tilt
//! law is this project's reconstruction. What each key drives is in
//! [`crate::washout::adaptive`].

use serde::{Deserialize, Serialize};

use super::{ConfigError, GroundConfig, InputBounds, check, check_all};

/// Adaptive washout parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveConfig {
    /// One-line description shown by `motion-server presets`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Input bounds; defaults when absent.
    #[serde(default)]
    pub input: InputBounds,
    /// Which of the three candidate tilt laws the coordinated channels use.
    pub tilt_law: TiltLaw,
    /// Breakpoint and scale per DOF (Table II's inputs).
    pub input_conditioning: InputConditioning,
    /// The surge–pitch channel.
    pub longitudinal: CoordinatedChannel,
    /// The sway–roll channel.
    pub lateral: CoordinatedChannel,
    /// The heave channel.
    pub vertical: VerticalChannel,
    /// The yaw channel.
    pub yaw: YawChannel,
    /// The return of the tilt angles and the bound on the rate of coordination (this project's).
    pub tilt: TiltBounds,
    /// The ground regime; absent, the washout runs as in flight on the ground too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground: Option<GroundConfig>,
}

/// The three tilt laws the paper's Table II admits (the notes' E4): the rate of a coordinated
/// channel's angle `θ` from the conditioned force `u`, the channel's aircraft Euler rate `ω'`, the
/// adaptive gain `λ` and the coordination gain `γ`; `s` is +1 for pitch (a pitch up presents +f_x)
/// and −1 for roll (a roll right presents −f_y).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TiltLaw {
    /// `θ̇ = λ·γ·s·u + ω'`: the adaptive gain on the coordination only, the aircraft rate
    /// passed as it is.
    ForceGain,
    /// `θ̇ = γ·(λ·s·u − g·θ)`: a first-order tilt toward `λ·s·u/g`, no aircraft rate.
    FirstOrderTilt,
    /// `θ̇ = λ·(ω' + γ·s·u)`: the adaptive gain on the aircraft rate and the coordination rate
    /// together.
    RateAndForceGain,
    /// `θ̇ = λ·ω' + γ·(λ·s·u − g·θ)`: the rate path of `rate-and-force-gain` with the
    /// coordination of `first-order-tilt` (this project's combination of the two).
    RateGainAndFirstOrderTilt,
}

/// `[input_conditioning]`: per DOF `[x, y, z, roll, pitch, yaw]`, `u' = scale·breakpoint·
/// tanh(u/breakpoint)` of the force's deviation from 1 g (m/s²) and of the body rates (rad/s).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputConditioning {
    /// Breakpoints: m/s² for the forces, rad/s for the rates.
    pub breakpoint: [f64; 6],
    /// Scales.
    pub scale: [f64; 6],
}

/// One adaptive parameter `p`: `ṗ = −gain·∂J/∂p + restoring·(initial − p)`, held in
/// `[min, max]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptiveParameter {
    /// `p(0)`, and where the restoring term pulls it.
    pub initial: f64,
    /// The steepest-descent gain `K`, s³/m² on a force channel (s/rad² on yaw).
    pub gain: f64,
    /// The gain on the initial parameter `K_i`, 1/s.
    pub restoring: f64,
    /// The smallest value.
    pub min: f64,
    /// The largest value.
    pub max: f64,
}

/// `[longitudinal]`, `[lateral]`: a coordinated channel, translation `ẍ = δ·u − d·ẋ − e·x` and
/// tilt, with the cost `J = ½·[ε² + W·(ω' − θ̇)² + b·x² + c·ẋ²]`, `ε` the specific-force error.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoordinatedChannel {
    /// `W`: the weight of the rate error, m²/(rad²·s²).
    pub rate_weight: f64,
    /// `b`: the position penalty, 1/s⁴.
    pub position_penalty: f64,
    /// `c`: the velocity penalty, 1/s².
    pub velocity_penalty: f64,
    /// `d`: the translation's damping term, 1/s (2ζω).
    pub damping: f64,
    /// `e`: the translation's stiffness term, 1/s² (ω²).
    pub stiffness: f64,
    /// `γ`: the coordination gain, rad·s/m.
    pub coordination: f64,
    /// `λ`: the adaptive gain of the tilt law.
    pub lambda: AdaptiveParameter,
    /// `δ`: the adaptive input gain of the translation.
    pub delta: AdaptiveParameter,
}

/// `[vertical]`: `z̈ = η·u − d·ż − e·z`, `J = ½·[(u − z̈)² + b·z² + c·ż²]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VerticalChannel {
    /// `b`, 1/s⁴.
    pub position_penalty: f64,
    /// `c`, 1/s².
    pub velocity_penalty: f64,
    /// `d`, 1/s.
    pub damping: f64,
    /// `e`, 1/s².
    pub stiffness: f64,
    /// `η_z`.
    pub eta: AdaptiveParameter,
}

/// `[yaw]`: `ψ̇ = η·ω' − k·ψ`, `J = ½·[(ω' − ψ̇)² + b·ψ²]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YawChannel {
    /// `b`, 1/s².
    pub position_penalty: f64,
    /// `k`, 1/s (the inverse of Table II's yaw "time constant").
    pub washout_rad_s: f64,
    /// `η_ψ`.
    pub eta: AdaptiveParameter,
}

/// `[tilt]` (this project's, for every tilt law): the force-driven part of a tilt rate — the
/// `γ` terms, which tilt the cab toward a sustained force and back — is held to
/// `max_coordination_deg_s`, below the rotation thresholds, so it is not felt as a rotation, and
/// changes by at most `max_coordination_acceleration_deg_s2`: a force step would otherwise be a
/// step in tilt rate, which no base follows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltBounds {
    /// deg/s.
    pub max_coordination_deg_s: f64,
    /// deg/s².
    pub max_coordination_acceleration_deg_s2: f64,
}

impl AdaptiveParameter {
    fn validate(&self, key: &str) -> Result<(), ConfigError> {
        for (name, value) in [("gain", self.gain), ("restoring", self.restoring)] {
            check(
                &format!("{key}.{name}"),
                None,
                value,
                value >= 0.0,
                "must be >= 0",
            )?;
        }
        check(
            &format!("{key}.max"),
            None,
            self.max,
            self.max >= self.min && self.min.is_finite(),
            "must be >= min",
        )?;
        check(
            &format!("{key}.initial"),
            None,
            self.initial,
            (self.min..=self.max).contains(&self.initial),
            "must be in [min, max]",
        )?;
        check(
            &format!("{key}.max"),
            None,
            self.max,
            self.max.abs() <= 10.0 && self.min.abs() <= 10.0,
            "min and max must be within ±10",
        )
    }
}

fn positive(key: &str, value: f64) -> Result<(), ConfigError> {
    check(key, None, value, value > 0.0, "must be > 0")
}

fn non_negative(key: &str, value: f64) -> Result<(), ConfigError> {
    check(key, None, value, value >= 0.0, "must be >= 0")
}

impl CoordinatedChannel {
    fn validate(&self, key: &str) -> Result<(), ConfigError> {
        for (name, value) in [
            ("rate_weight", self.rate_weight),
            ("position_penalty", self.position_penalty),
            ("velocity_penalty", self.velocity_penalty),
            ("coordination", self.coordination),
        ] {
            non_negative(&format!("{key}.{name}"), value)?;
        }
        positive(&format!("{key}.damping"), self.damping)?;
        positive(&format!("{key}.stiffness"), self.stiffness)?;
        self.lambda.validate(&format!("{key}.lambda"))?;
        self.delta.validate(&format!("{key}.delta"))
    }
}

impl AdaptiveConfig {
    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        self.input.validate()?;
        let c = &self.input_conditioning;
        check_all(
            "input_conditioning.breakpoint",
            &c.breakpoint,
            |v| v > 0.0,
            "must be > 0",
        )?;
        check_all(
            "input_conditioning.scale",
            &c.scale,
            |v| v >= 0.0,
            "must be >= 0",
        )?;
        self.longitudinal.validate("longitudinal")?;
        self.lateral.validate("lateral")?;
        let v = &self.vertical;
        non_negative("vertical.position_penalty", v.position_penalty)?;
        non_negative("vertical.velocity_penalty", v.velocity_penalty)?;
        positive("vertical.damping", v.damping)?;
        positive("vertical.stiffness", v.stiffness)?;
        v.eta.validate("vertical.eta")?;
        non_negative("yaw.position_penalty", self.yaw.position_penalty)?;
        positive("yaw.washout_rad_s", self.yaw.washout_rad_s)?;
        self.yaw.eta.validate("yaw.eta")?;
        positive(
            "tilt.max_coordination_deg_s",
            self.tilt.max_coordination_deg_s,
        )?;
        positive(
            "tilt.max_coordination_acceleration_deg_s2",
            self.tilt.max_coordination_acceleration_deg_s2,
        )?;
        if let Some(ground) = &self.ground {
            ground.validate(c.scale[0])?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{ConfigError, CueingConfig};
    use crate::presets::{PresetKind, find};

    fn text() -> &'static str {
        find(PresetKind::Cueing, "adaptive-langley")
            .expect("preset")
            .toml
    }

    #[test]
    fn the_preset_reads_back_from_its_own_rendering() {
        let config = CueingConfig::from_toml(text()).expect("valid");
        let again = CueingConfig::from_toml(&config.to_toml().expect("renders")).expect("reads");
        assert_eq!(again, config);
    }

    #[test]
    fn an_initial_value_outside_its_limits_is_named() {
        let bad = text().replace("initial = 0.2 ", "initial = 1.2 ");
        assert_eq!(
            CueingConfig::from_toml(&bad),
            Err(ConfigError::OutOfRange {
                key: "lateral.lambda.initial".into(),
                value: 1.2,
                bound: "must be in [min, max]",
            })
        );
    }

    #[test]
    fn an_unknown_tilt_law_lists_the_candidates() {
        let bad = text().replace(
            "tilt_law = \"rate-gain-and-first-order-tilt\"",
            "tilt_law = \"parrish\"",
        );
        let err = CueingConfig::from_toml(&bad).expect_err("no such law");
        assert!(
            err.to_string().contains("rate-gain-and-first-order-tilt"),
            "{err}"
        );
    }
}
