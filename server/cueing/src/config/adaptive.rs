//! `algorithm = "adaptive"`: the steepest-descent adaptive washout after Parrish et al. (1975) as
//! far as the 1983 ground-handling paper documents it (Langley, NASA TP 1983, Table II); the tilt
//! law is this project's reconstruction. What each key drives is in
//! [`crate::washout::adaptive`].

use serde::{Deserialize, Serialize};

use super::{Change, ConfigError, GroundConfig, InputBounds, check, check_all};
use crate::frames::STANDARD_GRAVITY;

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
    /// The bounds on the force-driven part of the tilt rate (this project's).
    pub tilt: TiltBounds,
    /// The ground regime; absent, the washout runs as in flight on the ground too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground: Option<GroundConfig>,
    /// The washout's own parameters on the ground (Table II's ground column), each faired or set
    /// at once as the ground regime switches; needs `[ground]`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ground_parameters: Vec<GroundParameter>,
}

/// `[[ground_parameters]]`: one parameter's value on the ground.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundParameter {
    /// The parameter, as its key in this file: `input_conditioning.breakpoint[0]` … `[5]`, or
    /// `longitudinal.` / `lateral.` followed by `rate_weight`, `position_penalty`,
    /// `velocity_penalty`, `damping`, `stiffness`, `coordination`, or `lambda.` / `delta.`
    /// followed by `initial`, `gain` or `restoring`.
    pub key: String,
    /// Its value on the ground.
    pub value: f64,
    /// Faired over the regime's `fair_s` (Table II's `*`) or set at once (`†`).
    pub change: Change,
}

/// A parameter `[[ground_parameters]]` may change.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParameterKey {
    /// `input_conditioning.breakpoint[i]`.
    Breakpoint(usize),
    /// A field of `[longitudinal]` (`lateral` false) or `[lateral]`.
    Channel {
        /// The sway–roll channel.
        lateral: bool,
        /// Which field.
        field: ChannelField,
    },
}

/// A field of a coordinated channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ChannelField {
    /// `rate_weight`
    RateWeight,
    /// `position_penalty`
    PositionPenalty,
    /// `velocity_penalty`
    VelocityPenalty,
    /// `damping`
    Damping,
    /// `stiffness`
    Stiffness,
    /// `coordination`
    Coordination,
    /// `lambda.initial`, `lambda.gain`, `lambda.restoring`
    Lambda(ParameterField),
    /// `delta.initial`, `delta.gain`, `delta.restoring`
    Delta(ParameterField),
}

/// A field of an adaptive parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParameterField {
    /// `initial`
    Initial,
    /// `gain`
    Gain,
    /// `restoring`
    Restoring,
}

impl ParameterKey {
    /// The key a `[[ground_parameters]]` entry names, if it is one that may change.
    pub fn parse(key: &str) -> Option<Self> {
        if let Some(index) = key
            .strip_prefix("input_conditioning.breakpoint[")
            .and_then(|rest| rest.strip_suffix(']'))
        {
            return index
                .parse()
                .ok()
                .filter(|i| *i < 6)
                .map(ParameterKey::Breakpoint);
        }
        let (channel, field) = key.split_once('.')?;
        let lateral = match channel {
            "longitudinal" => false,
            "lateral" => true,
            _ => return None,
        };
        let parameter = |name: &str| match name {
            "initial" => Some(ParameterField::Initial),
            "gain" => Some(ParameterField::Gain),
            "restoring" => Some(ParameterField::Restoring),
            _ => None,
        };
        let field = match field.split_once('.') {
            Some(("lambda", name)) => ChannelField::Lambda(parameter(name)?),
            Some(("delta", name)) => ChannelField::Delta(parameter(name)?),
            Some(_) => return None,
            None => match field {
                "rate_weight" => ChannelField::RateWeight,
                "position_penalty" => ChannelField::PositionPenalty,
                "velocity_penalty" => ChannelField::VelocityPenalty,
                "damping" => ChannelField::Damping,
                "stiffness" => ChannelField::Stiffness,
                "coordination" => ChannelField::Coordination,
                _ => return None,
            },
        };
        Some(ParameterKey::Channel { lateral, field })
    }
}

impl CoordinatedChannel {
    /// The value of `field`.
    pub fn field_mut(&mut self, field: ChannelField) -> &mut f64 {
        fn of(p: &mut AdaptiveParameter, f: ParameterField) -> &mut f64 {
            match f {
                ParameterField::Initial => &mut p.initial,
                ParameterField::Gain => &mut p.gain,
                ParameterField::Restoring => &mut p.restoring,
            }
        }
        match field {
            ChannelField::RateWeight => &mut self.rate_weight,
            ChannelField::PositionPenalty => &mut self.position_penalty,
            ChannelField::VelocityPenalty => &mut self.velocity_penalty,
            ChannelField::Damping => &mut self.damping,
            ChannelField::Stiffness => &mut self.stiffness,
            ChannelField::Coordination => &mut self.coordination,
            ChannelField::Lambda(f) => of(&mut self.lambda, f),
            ChannelField::Delta(f) => of(&mut self.delta, f),
        }
    }
}

/// The tilt laws: the three the paper's Table II admits (`force-gain`, `first-order-tilt`,
/// `rate-and-force-gain`) and this project's combination of two of them, which the presets use
/// because it is the only one that does what the paper says the washout does (`tests/adaptive.rs`).
/// Each gives the rate of a coordinated channel's angle `θ` from the conditioned force `u`, the
/// channel's aircraft Euler rate `ω'`, the adaptive gain `λ` and the coordination gain `γ`; `s`
/// is +1 for pitch (a pitch up presents +f_x) and −1 for roll (a roll right presents −f_y).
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

/// `[longitudinal]`, `[lateral]`: a coordinated channel, tilt and translation
/// `ẍ = δ·(u − s·g·θ) − d·ẋ − e·x`, with the cost `J = ½·[ε² + W·(ω' − θ̇)² + b·x² + c·ẋ²]`, `ε`
/// the specific-force error.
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
    /// Checks the parameter; `longest_step_s` is the longest step the input bounds accept, at
    /// which the explicit restoring step must not overshoot.
    fn validate(&self, key: &str, longest_step_s: f64) -> Result<(), ConfigError> {
        check(
            &format!("{key}.restoring"),
            None,
            self.restoring,
            self.restoring * longest_step_s < 1.0,
            "must be < 1 / input.max_dt_s",
        )?;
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
    fn validate(&self, key: &str, longest_step_s: f64) -> Result<(), ConfigError> {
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
        self.lambda
            .validate(&format!("{key}.lambda"), longest_step_s)?;
        self.delta.validate(&format!("{key}.delta"), longest_step_s)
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
        let longest = self.input.max_dt_s;
        self.longitudinal.validate("longitudinal", longest)?;
        self.lateral.validate("lateral", longest)?;
        let v = &self.vertical;
        non_negative("vertical.position_penalty", v.position_penalty)?;
        non_negative("vertical.velocity_penalty", v.velocity_penalty)?;
        positive("vertical.damping", v.damping)?;
        positive("vertical.stiffness", v.stiffness)?;
        v.eta.validate("vertical.eta", longest)?;
        non_negative("yaw.position_penalty", self.yaw.position_penalty)?;
        positive("yaw.washout_rad_s", self.yaw.washout_rad_s)?;
        // The explicit first-order steps (the yaw washout, the first-order tilt's return `γ·g`)
        // must decay without overshoot at the longest step the input bounds accept.
        check(
            "yaw.washout_rad_s",
            None,
            self.yaw.washout_rad_s,
            self.yaw.washout_rad_s * longest < 1.0,
            "must be < 1 / input.max_dt_s",
        )?;
        let first_order = matches!(
            self.tilt_law,
            TiltLaw::FirstOrderTilt | TiltLaw::RateGainAndFirstOrderTilt
        );
        for (key, channel) in [
            ("longitudinal.coordination", &self.longitudinal),
            ("lateral.coordination", &self.lateral),
        ]
        .into_iter()
        .filter(|_| first_order)
        {
            check(
                key,
                None,
                channel.coordination,
                channel.coordination * STANDARD_GRAVITY * longest < 1.0,
                "must be < 1 / (g · input.max_dt_s)",
            )?;
        }
        self.yaw.eta.validate("yaw.eta", longest)?;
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
        self.validate_ground_parameters()
    }

    /// The value at `key` in this configuration.
    pub fn parameter_mut(&mut self, key: ParameterKey) -> &mut f64 {
        match key {
            ParameterKey::Breakpoint(i) => &mut self.input_conditioning.breakpoint[i],
            ParameterKey::Channel { lateral, field } => {
                let channel = if lateral {
                    &mut self.lateral
                } else {
                    &mut self.longitudinal
                };
                channel.field_mut(field)
            }
        }
    }

    /// The configuration with every `[[ground_parameters]]` value in place (and none left).
    pub fn on_the_ground(&self) -> AdaptiveConfig {
        let mut ground = self.clone();
        ground.ground_parameters.clear();
        for p in &self.ground_parameters {
            if let Some(key) = ParameterKey::parse(&p.key) {
                *ground.parameter_mut(key) = p.value;
            }
        }
        ground
    }

    /// Each ground parameter names a parameter that may change, once, with a `[ground]` section
    /// to switch it, and the configuration on the ground passes every check too.
    fn validate_ground_parameters(&self) -> Result<(), ConfigError> {
        if self.ground_parameters.is_empty() {
            return Ok(());
        }
        let inconsistent = |message: String| ConfigError::Inconsistent {
            key: "ground_parameters".into(),
            message,
        };
        if self.ground.is_none() {
            return Err(inconsistent(
                "needs a [ground] section, whose regime switches them".into(),
            ));
        }
        for (i, p) in self.ground_parameters.iter().enumerate() {
            let Some(key) = ParameterKey::parse(&p.key) else {
                return Err(inconsistent(format!(
                    "`{}` is not a parameter that may change on the ground (see the \
                     configuration reference)",
                    p.key
                )));
            };
            if self.ground_parameters[..i]
                .iter()
                .any(|q| ParameterKey::parse(&q.key) == Some(key))
            {
                return Err(inconsistent(format!("`{}` is given twice", p.key)));
            }
        }
        self.on_the_ground()
            .validate()
            .map_err(|e| inconsistent(format!("on the ground: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{ConfigError, CueingConfig};
    use crate::presets::{PresetKind, find};

    fn preset(name: &str) -> &'static str {
        find(PresetKind::Cueing, name).expect("preset").toml
    }

    fn text() -> &'static str {
        preset("adaptive-langley")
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

    fn ground_text() -> &'static str {
        preset("adaptive-langley-ground")
    }

    fn ground_parameters_error(text: &str) -> String {
        match CueingConfig::from_toml(text) {
            Err(ConfigError::Inconsistent { key, message }) if key == "ground_parameters" => {
                message
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn ground_parameters_are_checked_on_the_ground_too() {
        let config = CueingConfig::from_toml(ground_text()).expect("valid");
        let again = CueingConfig::from_toml(&config.to_toml().expect("renders")).expect("reads");
        assert_eq!(again, config);

        let unknown = ground_text().replace(
            "key = \"lateral.coordination\"",
            "key = \"lateral.coordinaton\"",
        );
        assert!(ground_parameters_error(&unknown).contains("`lateral.coordinaton`"));

        let twice = ground_text().replace(
            "key = \"lateral.velocity_penalty\"",
            "key = \"lateral.position_penalty\"",
        );
        assert!(ground_parameters_error(&twice).contains("given twice"));

        let negative = ground_text().replace("value = 0.707", "value = -0.707");
        let message = ground_parameters_error(&negative);
        assert!(
            message.starts_with("on the ground: lateral.damping = -0.707"),
            "{message}"
        );

        let without_regime = format!(
            "{}\n[[ground_parameters]]\nkey = \"lateral.damping\"\nvalue = 0.7\nchange = \"instant\"\n",
            text()
        );
        assert!(ground_parameters_error(&without_regime).contains("needs a [ground] section"));
    }

    /// The explicit steps that would overshoot at the longest accepted step (100 ms by
    /// default) are refused by key, value and bound.
    #[test]
    fn steps_that_would_overshoot_are_refused() {
        for (from, to, key) in [
            (
                "washout_rad_s = 0.1 ",
                "washout_rad_s = 10.0 ",
                "yaw.washout_rad_s",
            ),
            (
                "coordination = 0.164",
                "coordination = 1.1",
                "longitudinal.coordination",
            ),
            (
                "restoring = 0.5 ",
                "restoring = 12.0 ",
                "longitudinal.delta.restoring",
            ),
        ] {
            let bad = text().replace(from, to);
            match CueingConfig::from_toml(&bad) {
                Err(ConfigError::OutOfRange { key: named, .. }) => assert_eq!(named, key),
                other => panic!("{key}: {other:?}"),
            }
        }
        // The force-gain law has no first-order return: its γ is not bound by the step.
        let force_gain = text()
            .replace(
                "tilt_law = \"rate-gain-and-first-order-tilt\"",
                "tilt_law = \"force-gain\"",
            )
            .replace("coordination = 0.164", "coordination = 1.1");
        assert!(CueingConfig::from_toml(&force_gain).is_ok());
    }

    /// Two entries naming the same parameter, however written, are refused.
    #[test]
    fn a_ground_parameter_named_twice_in_two_spellings_is_refused() {
        let twice = format!(
            "{}\n[[ground_parameters]]\nkey = \"input_conditioning.breakpoint[00]\"\nvalue = 3.0\nchange = \"faired\"\n",
            ground_text()
        );
        assert!(ground_parameters_error(&twice).contains("given twice"));
    }
}
