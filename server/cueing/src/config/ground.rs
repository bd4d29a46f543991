//! `[ground]`: the ground regime of the Langley ground-handling study (Langley, NASA TP 1983,
//! "Ground Regime", "Runway Roughness", "Fairing of Parameters", "Problems of Braking",
//! "Problems of Reverse Thrust"), for any washout whose configuration has the section (classical,
//! coordinated and adaptive). What each key does on the way is in [`crate::ground`].

use serde::{Deserialize, Serialize};

use super::{ConfigError, check};

/// `[ground]`: what changes while the vehicle is on the ground, and how the change is made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundConfig {
    /// How long `on_ground` must hold before the ground parameters apply, s (0: at the first
    /// sample on the ground, the paper's "at touchdown").
    #[serde(default)]
    pub touchdown_confirm_s: f64,
    /// How long `on_ground` must stay false before the flight parameters return, s: a bounce
    /// after touchdown shorter than this keeps the ground regime (default 1 s).
    #[serde(default = "default_liftoff_confirm_s")]
    pub liftoff_confirm_s: f64,
    /// The fairing period of every `faired` parameter, s (the paper's 0.5 s).
    #[serde(default = "default_fair_s")]
    pub fair_s: f64,
    /// The translational DOF on the ground: `false` (the paper: "only the rotational degrees of
    /// freedom were used once the aircraft had landed") fades them out over `fair_s`, `true`
    /// keeps them as in flight.
    pub translations: bool,
    /// The longitudinal input scale on the ground, in place of the washout's own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub longitudinal_scale: Option<LongitudinalScale>,
    /// Runway roughness added to every actuator.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roughness: Option<Roughness>,
    /// A 2nd-order low pass on the longitudinal specific force on the ground.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub brake_filter: Option<BrakeFilter>,
    /// A 1st-order lag on the longitudinal specific force on the ground.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub throttle_lag: Option<ThrottleLag>,
}

fn default_liftoff_confirm_s() -> f64 {
    1.0
}

fn default_fair_s() -> f64 {
    0.5
}

/// How a parameter goes from its flight value to its ground value and back (Table II's `*` and
/// `†`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Change {
    /// Faired over `fair_s` (`*`).
    Faired,
    /// Set at once at the switch (`†`).
    Instant,
}

/// `[ground.longitudinal_scale]`: the scale on the longitudinal specific force `f_x` on the
/// ground, by its sign (the paper: 0.5 accelerating, 1.0 decelerating, "requested by the
/// pilots").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LongitudinalScale {
    /// Scale while `f_x > 0` (accelerating).
    pub accelerating: f64,
    /// Scale while `f_x < 0` (decelerating).
    pub decelerating: f64,
    /// How it replaces the flight scale.
    pub change: Change,
}

/// `[ground.roughness]`: `RR = amplitude · sin φ`, `φ̇ = base + per_knot · V_g` (V_g the ground
/// speed in knots, held to `max_ground_speed_kt`), added to every actuator, faired in and out
/// with the regime. Every key has a default: the paper's value, or this project's where the
/// paper gives none (`base_rad_s`, `max_ground_speed_kt`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Roughness {
    /// Amplitude per actuator, m (default: the paper's 0.00057 m).
    pub amplitude_m: f64,
    /// Frequency at standstill, rad/s. Its digit is illegible in the paper ("?0 rad/sec": 10, 20
    /// or 30); the default, 20, is this project's choice.
    pub base_rad_s: f64,
    /// Frequency per knot of ground speed, rad/(s·kt) (default: the paper's 0.1).
    pub per_knot_rad_s: f64,
    /// The ground speed the frequency stops growing at, kt (default 200, this project's).
    pub max_ground_speed_kt: f64,
}

impl Default for Roughness {
    fn default() -> Self {
        Self {
            amplitude_m: 0.00057,
            base_rad_s: 20.0,
            per_knot_rad_s: 0.1,
            max_ground_speed_kt: 200.0,
        }
    }
}

/// `[ground.brake_filter]`: `ω²/(s² + 2ζωs + ω²)` (the paper's ζ = 0.707, ω = 4 rad/s between
/// the brake pedals and the gear model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BrakeFilter {
    /// Natural frequency, rad/s.
    pub omega_rad_s: f64,
    /// Damping.
    pub zeta: f64,
}

/// `[ground.throttle_lag]`: `1/(τs + 1)` (the paper's τ = 0.2 s between the throttles and the
/// engine model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThrottleLag {
    /// Time constant τ, s.
    pub time_constant_s: f64,
}

impl GroundConfig {
    /// Checks every value; `flight_longitudinal_scale` is the washout's own scale on `f_x`, which
    /// the ground scale replaces (it must not be 0 then).
    pub(super) fn validate(&self, flight_longitudinal_scale: f64) -> Result<(), ConfigError> {
        let non_negative = "must be >= 0";
        check(
            "ground.touchdown_confirm_s",
            None,
            self.touchdown_confirm_s,
            self.touchdown_confirm_s >= 0.0,
            non_negative,
        )?;
        check(
            "ground.liftoff_confirm_s",
            None,
            self.liftoff_confirm_s,
            self.liftoff_confirm_s >= 0.0,
            non_negative,
        )?;
        check(
            "ground.fair_s",
            None,
            self.fair_s,
            self.fair_s > 0.0,
            "must be > 0",
        )?;
        if let Some(s) = &self.longitudinal_scale {
            check(
                "ground.longitudinal_scale.accelerating",
                None,
                s.accelerating,
                s.accelerating >= 0.0,
                non_negative,
            )?;
            check(
                "ground.longitudinal_scale.decelerating",
                None,
                s.decelerating,
                s.decelerating >= 0.0,
                non_negative,
            )?;
            if flight_longitudinal_scale <= 0.0 {
                return Err(ConfigError::Inconsistent {
                    key: "ground.longitudinal_scale".into(),
                    message: "replaces the washout's own scale on f_x, which is 0 here: \
                              give the washout a longitudinal scale > 0"
                        .into(),
                });
            }
        }
        if let Some(r) = &self.roughness {
            check(
                "ground.roughness.amplitude_m",
                None,
                r.amplitude_m,
                (0.0..=0.01).contains(&r.amplitude_m),
                "must be in [0, 0.01] m",
            )?;
            check(
                "ground.roughness.base_rad_s",
                None,
                r.base_rad_s,
                (0.0..=1000.0).contains(&r.base_rad_s),
                "must be in [0, 1000] rad/s",
            )?;
            check(
                "ground.roughness.per_knot_rad_s",
                None,
                r.per_knot_rad_s,
                (0.0..=10.0).contains(&r.per_knot_rad_s),
                "must be in [0, 10] rad/(s·kt)",
            )?;
            check(
                "ground.roughness.max_ground_speed_kt",
                None,
                r.max_ground_speed_kt,
                (0.0..=1000.0).contains(&r.max_ground_speed_kt),
                "must be in [0, 1000] kt",
            )?;
        }
        if let Some(b) = &self.brake_filter {
            check(
                "ground.brake_filter.omega_rad_s",
                None,
                b.omega_rad_s,
                b.omega_rad_s > 0.0,
                "must be > 0",
            )?;
            check(
                "ground.brake_filter.zeta",
                None,
                b.zeta,
                b.zeta > 0.0,
                "must be > 0 (0 would ring for ever)",
            )?;
        }
        if let Some(t) = &self.throttle_lag {
            check(
                "ground.throttle_lag.time_constant_s",
                None,
                t.time_constant_s,
                t.time_constant_s > 0.0,
                "must be > 0",
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::config::{ConfigError, CueingConfig};
    use crate::presets::{PresetKind, find};

    fn ground_text() -> &'static str {
        find(PresetKind::Cueing, "classical-langley-ground")
            .expect("preset")
            .toml
    }

    #[test]
    fn the_ground_preset_reads_back_from_its_own_rendering() {
        let config = CueingConfig::from_toml(ground_text()).expect("valid");
        let (ground, flight_scale) = config.ground().expect("a ground regime");
        assert_eq!(flight_scale, 0.5);
        assert!(!ground.translations);
        let again = CueingConfig::from_toml(&config.to_toml().expect("renders")).expect("reads");
        assert_eq!(again, config);
    }

    #[test]
    fn a_value_out_of_range_names_its_key_and_bound() {
        let text = ground_text().replace("amplitude_m = 0.00057", "amplitude_m = 0.5");
        assert_eq!(
            CueingConfig::from_toml(&text),
            Err(ConfigError::OutOfRange {
                key: "ground.roughness.amplitude_m".into(),
                value: 0.5,
                bound: "must be in [0, 0.01] m",
            })
        );
        let text = ground_text().replace("fair_s = 0.5 ", "fair_s = 0.0 ");
        let err = CueingConfig::from_toml(&text).expect_err("no fairing period");
        assert_eq!(
            err.to_string(),
            "ground.fair_s = 0 is out of range: must be > 0"
        );
    }

    #[test]
    fn a_ground_scale_needs_a_flight_scale_to_replace() {
        let text = ground_text().replace("scale = [0.5, 0.5, 0.5]", "scale = [0.0, 0.5, 0.5]");
        let err = CueingConfig::from_toml(&text).expect_err("nothing to replace");
        assert!(
            err.to_string().starts_with("ground.longitudinal_scale: "),
            "{err}"
        );
    }

    #[test]
    fn the_spherical_washout_has_no_ground_regime() {
        let spherical = find(PresetKind::Cueing, "spherical-desdemona")
            .expect("preset")
            .toml;
        let text = format!("{spherical}\n[ground]\ntranslations = false\n");
        let err = CueingConfig::from_toml(&text).expect_err("no [ground] here");
        assert!(err.to_string().contains("ground"), "{err}");
    }

    /// An empty `[ground.roughness]` is the paper's roughness (and this project's two values);
    /// an undamped brake filter is refused.
    #[test]
    fn roughness_defaults_and_an_undamped_brake_filter() {
        let text = format!(
            "{}\n[ground.brake_filter]\nomega_rad_s = 4.0\nzeta = 0.0\n",
            ground_text()
        );
        let err = CueingConfig::from_toml(&text).expect_err("undamped");
        assert_eq!(
            err.to_string(),
            "ground.brake_filter.zeta = 0 is out of range: must be > 0 (0 would ring for ever)"
        );
        // The preset's roughness table is its last.
        let start = ground_text().find("[ground.roughness]").expect("roughness");
        assert!(!ground_text()[start + 1..].contains("\n["));
        let empty = format!("{}[ground.roughness]\n", &ground_text()[..start]);
        let config = CueingConfig::from_toml(&empty).expect("valid");
        let roughness = config.ground().expect("ground").0.roughness.clone();
        assert_eq!(roughness, Some(crate::config::Roughness::default()));
        assert_eq!(
            crate::config::Roughness::default().amplitude_m,
            0.00057,
            "the paper's amplitude"
        );
    }
}
