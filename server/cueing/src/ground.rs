//! The ground regime (Langley, *Nonlinear coordinated adaptive washout applied to transport
//! ground handling*, NASA TP 1983): what changes in the cueing while the vehicle is on the
//! ground, for any washout whose configuration has a `[ground]` section.
//!
//! What the paper did, and how it is done here:
//!
//! - **The switch** ("Ground Regime"): parameters change "at touchdown/lift-off". Here the
//!   sample's `on_ground` decides, confirmed: the ground regime starts once `on_ground` has held
//!   `touchdown_confirm_s` (0 by default: at the first sample on the ground) and ends once it has
//!   been false for `liftoff_confirm_s` (1 s by default, so the bounce of a firm landing — the
//!   bundled 737 landing leaves the ground for 0.46 s — does not bring the flight parameters back
//!   for a moment). A session that starts on the ground starts in the ground regime.
//! - **Fairing** ("Fairing of Parameters", Table II's `*` and `†`): each parameter is either
//!   faired from its flight value to its ground value over `fair_s` (0.5 s) or set at once. The
//!   paper does not give the fairing law; here it is `½·(1 − cos(π·r))` of the elapsed fraction
//!   `r`, which has no slope step at either end (a linear ramp would put a step in the rate of
//!   what it fairs). A switch back during a fairing reverses it from where it is.
//! - **Translations off** ("only the rotational degrees of freedom were used once the aircraft
//!   had landed", with "the translational gain parameters fixed at zero"): the washout's
//!   translational input and its translational output are both faded to 0 over `fair_s`, so the
//!   translations are 0 from `fair_s` after the switch, and after a ground phase of a few of the
//!   channel's time constants its filters are at rest when lift-off fades them back in (after a
//!   shorter one, what is left of them is faded in with the rest). Never at once: a step in
//!   position is one no platform can follow.
//! - **Longitudinal input scale** (0.5 when the aircraft accelerates, 1.0 when it decelerates,
//!   "requested by the pilots" for braking): the washout's own scale on `f_x` is multiplied by
//!   the ground scale over it ([`GroundWeights::longitudinal_scale_ratio`]), so on the ground the
//!   washout scales `f_x` by `accelerating` while `f_x > 0` and by `decelerating` while
//!   `f_x < 0`, its soft limit or breakpoint unchanged. The scaled force is continuous where
//!   `f_x` changes sign.
//! - **Runway roughness** ("Runway Roughness"): the paper adds `RR = 0.00057 m ·
//!   sin[(k₀ + 0.1·V_g)·t]` (V_g in knots, k₀'s digit illegible) to each of the six actuator
//!   drive signals. Here the phase is the integral of that frequency, `φ̇ = k₀ + 0.1·V_g`: the
//!   paper's expression at constant ground speed, and without the frequency jumps that `t`
//!   times a changing speed gives late in a run. Equal extension of every actuator is a motion
//!   along the platform's heave axis, so `RR` enters the washout's pose as the heave that
//!   extends every leg of a hexapod by `RR` at neutral (the heave drive itself on other
//!   platforms), *before* the envelope, which judges it like any other motion: added after the
//!   envelope it could take an actuator past a limit the envelope had just reached. It is always
//!   faired in and out (the paper marks no change for it), so lift-off takes it away without a
//!   step. With a platform's lead compensation the servo pose leads it as any other motion.
//! - **Brake and throttle dynamics** ("Problems of Braking", "Problems of Reverse Thrust"): the
//!   paper added a 2nd-order low pass (ζ 0.707, 4 rad/s) between the brake pedals and the gear
//!   model and a 0.2 s lag between the throttles and the engine models of its aircraft
//!   simulation. The service sees only the specific force the simulator computes, so the two are
//!   offered as optional filters on `f_x` on the ground, for a simulator whose brakes and reverse
//!   thrust act at once: they are the paper's dynamics only when the force follows the pedal and
//!   the throttle without dynamics of its own.
//!
//! Deterministic and allocation-free, like the rest of the engine: it reads the samples' times,
//! no clock.

use crate::config::{Change, GroundConfig};
use crate::dof::Dof6;
use crate::filter::{FirstOrder, SecondOrder};
use crate::input::VehicleSample;
use crate::platform::Platform;
use crate::washout::GroundWeights;

/// One knot, m/s.
pub const KNOT_M_S: f64 = 1852.0 / 3600.0;

/// Slack on the confirmation times, s.
const CONFIRM_SLACK_S: f64 = 1e-9;

/// A running ground regime.
#[derive(Debug, Clone, PartialEq)]
pub struct GroundRegime {
    touchdown_confirm_s: f64,
    liftoff_confirm_s: f64,
    fair_s: f64,
    translations_off: bool,
    longitudinal: Option<Longitudinal>,
    roughness: Option<RunwayRoughness>,
    brake_filter: Option<SecondOrder>,
    throttle_lag: Option<FirstOrder>,
    /// The confirmed regime: true on the ground.
    on_ground: bool,
    /// How long the samples' `on_ground` has disagreed with the confirmed regime, s.
    disagreeing_for_s: Option<f64>,
    /// This step's scale on `f_x` over the washout's own.
    longitudinal_ratio: f64,
    /// How far the faired parameters are toward their ground values, 0 (flight) to 1 (ground),
    /// linear in time.
    fairing: f64,
}

/// The longitudinal scale, as ratios to the washout's own.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Longitudinal {
    accelerating: f64,
    decelerating: f64,
    change: Change,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct RunwayRoughness {
    /// The heave that extends every actuator by the amplitude, m (signed).
    heave_amplitude_m: f64,
    base_rad_s: f64,
    per_knot_rad_s: f64,
    max_ground_speed_kt: f64,
    phase_rad: f64,
}

impl GroundRegime {
    /// From a validated configuration; `flight_longitudinal_scale` is the washout's own scale on
    /// `f_x` (> 0 when the configuration has a longitudinal scale), `platform` the platform the
    /// roughness moves.
    pub fn new(config: &GroundConfig, flight_longitudinal_scale: f64, platform: &Platform) -> Self {
        Self {
            touchdown_confirm_s: config.touchdown_confirm_s,
            liftoff_confirm_s: config.liftoff_confirm_s,
            fair_s: config.fair_s,
            translations_off: !config.translations,
            longitudinal: config.longitudinal_scale.as_ref().map(|s| Longitudinal {
                accelerating: s.accelerating / flight_longitudinal_scale,
                decelerating: s.decelerating / flight_longitudinal_scale,
                change: s.change,
            }),
            roughness: config.roughness.as_ref().map(|r| RunwayRoughness {
                heave_amplitude_m: r.amplitude_m * heave_per_actuator_extension(platform),
                base_rad_s: r.base_rad_s,
                per_knot_rad_s: r.per_knot_rad_s,
                max_ground_speed_kt: r.max_ground_speed_kt,
                phase_rad: 0.0,
            }),
            brake_filter: config
                .brake_filter
                .as_ref()
                .map(|b| SecondOrder::new(b.omega_rad_s, b.zeta)),
            throttle_lag: config
                .throttle_lag
                .as_ref()
                .map(|t| FirstOrder::new(1.0 / t.time_constant_s)),
            on_ground: false,
            disagreeing_for_s: None,
            longitudinal_ratio: 1.0,
            fairing: 0.0,
        }
    }

    /// Starts at the first accepted sample, in its regime, with nothing to fair.
    pub fn start(&mut self, sample: &VehicleSample) {
        self.on_ground = sample.on_ground;
        self.disagreeing_for_s = None;
        self.fairing = if sample.on_ground { 1.0 } else { 0.0 };
    }

    /// True while the ground regime is confirmed.
    pub fn on_ground(&self) -> bool {
        self.on_ground
    }

    /// Advances by `dt_s` with an accepted sample and returns the sample the washout gets (`f_x`
    /// through the input filters); [`GroundRegime::weights`] then says how the washout scales it.
    pub fn condition(&mut self, sample: &VehicleSample, dt_s: f64) -> VehicleSample {
        self.confirm(sample, dt_s);
        let step = dt_s / self.fair_s;
        self.fairing = if self.on_ground {
            (self.fairing + step).min(1.0)
        } else {
            (self.fairing - step).max(0.0)
        };
        let faired = self.faired();

        let raw = sample.specific_force.x;
        let mut filtered = raw;
        if let Some(brake) = &mut self.brake_filter {
            filtered = brake.step(filtered, dt_s).low_pass;
        }
        if let Some(lag) = &mut self.throttle_lag {
            filtered = lag.step_low_pass(filtered, dt_s);
        }
        let f_x = raw + (filtered - raw) * faired;
        self.longitudinal_ratio = match self.longitudinal {
            Some(l) => {
                let ground = if f_x > 0.0 {
                    l.accelerating
                } else {
                    l.decelerating
                };
                1.0 + (ground - 1.0) * self.weight(l.change)
            }
            None => 1.0,
        };

        if let Some(r) = &mut self.roughness {
            let speed_kt = (sample.ground_speed_m_s.abs() / KNOT_M_S).min(r.max_ground_speed_kt);
            // In flight the phase waits at 0.
            r.phase_rad = if faired > 0.0 {
                (r.phase_rad + (r.base_rad_s + r.per_knot_rad_s * speed_kt) * dt_s)
                    .rem_euclid(std::f64::consts::TAU)
            } else {
                0.0
            };
        }

        let mut out = *sample;
        out.specific_force.x = f_x;
        out
    }

    /// The gain on the washout's translational input and output: 1 in flight, faded to 0 on the
    /// ground when the translations are off.
    pub fn translational_gain(&self) -> f64 {
        if self.translations_off {
            1.0 - self.faired()
        } else {
            1.0
        }
    }

    /// Where the regime stands, for the washout ([`Washout::set_ground`]).
    ///
    /// [`Washout::set_ground`]: crate::washout::Washout::set_ground
    pub fn weights(&self) -> GroundWeights {
        GroundWeights {
            translational_gain: self.translational_gain(),
            longitudinal_scale_ratio: self.longitudinal_ratio,
            faired: self.faired(),
            instant: self.weight(Change::Instant),
        }
    }

    /// The washout's pose with the translations faded and the runway roughness added.
    pub fn finish(&self, mut pose: Dof6) -> Dof6 {
        let gain = self.translational_gain();
        if gain != 1.0 {
            for p in &mut pose[..3] {
                *p *= gain;
            }
        }
        if let Some(r) = &self.roughness {
            pose[2] += self.faired() * r.heave_amplitude_m * r.phase_rad.sin();
        }
        pose
    }

    /// Moves the confirmed regime to the samples' once they have disagreed with it long enough,
    /// counted in accepted steps (not time stamps, which a simulator reset sends back).
    fn confirm(&mut self, sample: &VehicleSample, dt_s: f64) {
        if sample.on_ground == self.on_ground {
            self.disagreeing_for_s = None;
            return;
        }
        let elapsed = match self.disagreeing_for_s {
            Some(s) => s + dt_s,
            None => 0.0,
        };
        let needed = if sample.on_ground {
            self.touchdown_confirm_s
        } else {
            self.liftoff_confirm_s
        };
        // 1 ns of slack for sums of steps (0.01 + … + 0.01 is not exactly 0.1).
        if elapsed + CONFIRM_SLACK_S >= needed {
            self.on_ground = sample.on_ground;
            self.disagreeing_for_s = None;
        } else {
            self.disagreeing_for_s = Some(elapsed);
        }
    }

    /// The faired parameters' weight of their ground values: `½·(1 − cos(π·r))`.
    fn faired(&self) -> f64 {
        0.5 * (1.0 - (std::f64::consts::PI * self.fairing).cos())
    }

    fn weight(&self, change: Change) -> f64 {
        match change {
            Change::Faired => self.faired(),
            Change::Instant if self.on_ground => 1.0,
            Change::Instant => 0.0,
        }
    }
}

/// The heave (pose `z`, m, down positive) per metre of equal extension of every actuator: from
/// the legs of a hexapod at neutral, and the heave drive itself (up) on other platforms.
fn heave_per_actuator_extension(platform: &Platform) -> f64 {
    if !platform.kinematics.has_legs() {
        return -1.0;
    }
    let step_m = 1e-4;
    let neutral = platform.kinematics.joints(&[0.0; 6]);
    let raised = platform
        .kinematics
        .joints(&[0.0, 0.0, -step_m, 0.0, 0.0, 0.0]);
    let extension_per_m =
        neutral.iter().zip(&raised).map(|(n, r)| r - n).sum::<f64>() / (6.0 * step_m);
    -1.0 / extension_per_m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{
        BrakeFilter, GroundConfig, LongitudinalScale, PlatformConfig, ThrottleLag,
    };
    use crate::presets::{PresetKind, find};

    fn platform() -> Platform {
        Platform::new(
            &PlatformConfig::from_toml(
                find(PresetKind::Platform, "langley-vms")
                    .expect("preset")
                    .toml,
            )
            .expect("valid"),
        )
    }

    fn config() -> GroundConfig {
        GroundConfig {
            touchdown_confirm_s: 0.0,
            liftoff_confirm_s: 1.0,
            fair_s: 0.5,
            translations: false,
            longitudinal_scale: Some(LongitudinalScale {
                accelerating: 0.5,
                decelerating: 1.0,
                change: Change::Faired,
            }),
            roughness: None,
            brake_filter: None,
            throttle_lag: None,
        }
    }

    fn sample(time_s: f64, f_x: f64, on_ground: bool) -> VehicleSample {
        let mut s = VehicleSample::at_rest(time_s);
        s.specific_force.x = f_x;
        s.on_ground = on_ground;
        s
    }

    /// On the ground the washout's scale on `f_x` (0.5 here) is multiplied by the ground scale
    /// over it: ×1 accelerating, ×2 decelerating; in flight ×1; `f_x` itself passes untouched.
    #[test]
    fn the_longitudinal_scale_replaces_the_washouts_by_the_sign_of_f_x() {
        let mut regime = GroundRegime::new(&config(), 0.5, &platform());
        regime.start(&sample(0.0, 0.0, true));
        // Twice over: a regime that is where it should be stays there.
        for (k, (f_x, ratio)) in [(1.0, 1.0), (-1.0, 2.0), (0.0, 2.0), (-1.0, 2.0)]
            .into_iter()
            .enumerate()
        {
            let out = regime.condition(&sample(0.01 * (k + 1) as f64, f_x, true), 0.01);
            assert_eq!(out.specific_force.x, f_x);
            assert_eq!(
                regime.weights().longitudinal_scale_ratio,
                ratio,
                "f_x {f_x}"
            );
        }
        regime.start(&sample(1.0, 0.0, false));
        regime.condition(&sample(1.01, -1.0, false), 0.01);
        assert_eq!(regime.weights().longitudinal_scale_ratio, 1.0);
    }

    /// A bounce shorter than `liftoff_confirm_s` keeps the ground regime; a lift-off that lasts
    /// it ends it at that time, not a step later; `touchdown_confirm_s` delays the touchdown.
    #[test]
    fn the_regime_switches_only_when_on_ground_has_held() {
        let mut config = config();
        config.touchdown_confirm_s = 0.1;
        let mut regime = GroundRegime::new(&config, 0.5, &platform());
        regime.start(&sample(0.0, 0.0, false));
        let mut t = 0.0;
        let mut run = |regime: &mut GroundRegime, on_ground: bool, seconds: f64| {
            let mut switched_at = None;
            for _ in 0..(seconds / 0.01).round() as u32 {
                t += 0.01;
                let before = regime.on_ground();
                regime.condition(&sample(t, 0.0, on_ground), 0.01);
                if regime.on_ground() != before && switched_at.is_none() {
                    switched_at = Some(t);
                }
            }
            switched_at
        };
        // Touchdown at 0.01 s, confirmed 0.1 s later.
        let touchdown = run(&mut regime, true, 0.5).expect("touches down");
        assert!((touchdown - 0.11).abs() < 1e-9, "{touchdown}");
        // A 0.46 s bounce (the bundled landing's): still on the ground.
        assert_eq!(run(&mut regime, false, 0.46), None);
        assert_eq!(run(&mut regime, true, 0.2), None);
        assert!(regime.on_ground());
        // A real lift-off from 1.17 s, confirmed 1 s later.
        let lift_off = run(&mut regime, false, 2.0).expect("lifts off");
        assert!((lift_off - 2.17).abs() < 1e-9, "{lift_off}");
    }

    /// Faired: the translational gain follows `½·(1 + cos(π·t/0.5 s))` from the switch and is 0
    /// from 0.5 s on; set at once, the longitudinal scale is the ground's from the first
    /// sample on the ground.
    #[test]
    fn faired_parameters_follow_the_smooth_ramp_and_instant_ones_switch_at_once() {
        let mut config = config();
        if let Some(s) = &mut config.longitudinal_scale {
            s.change = Change::Instant;
        }
        let mut regime = GroundRegime::new(&config, 0.5, &platform());
        regime.start(&sample(0.0, 0.0, false));
        for k in 1..=100u32 {
            let t = f64::from(k) * 0.01;
            regime.condition(&sample(t, -1.0, true), 0.01);
            assert_eq!(regime.weights().longitudinal_scale_ratio, 2.0, "at {t}");
            let r = (t / 0.5).min(1.0);
            let expected = 0.5 * (1.0 + (std::f64::consts::PI * r).cos());
            assert!(
                (regime.translational_gain() - expected).abs() < 1e-12,
                "at {t}: {}",
                regime.translational_gain()
            );
        }
        assert_eq!(regime.translational_gain(), 0.0);
    }

    fn filtered_step(config: GroundConfig) -> Vec<f64> {
        let mut regime = GroundRegime::new(&config, 0.5, &platform());
        regime.start(&sample(0.0, 0.0, true));
        (1..=400u32)
            .map(|k| {
                let out = regime.condition(&sample(f64::from(k) * 0.005, -1.0, true), 0.005);
                out.specific_force.x
            })
            .collect()
    }

    /// The brake filter's response to a −1 m/s² step is the 2nd-order low pass's,
    /// `1 − e^(−ζωt)·(cos ω_d t + ζω/ω_d·sin ω_d t)` with ω = 4 rad/s, ζ = 0.707; the throttle
    /// lag's `1 − e^(−t/τ)` with τ = 0.2 s. Both are discretised exactly for a held input, so
    /// the only error is rounding (1e-12).
    #[test]
    fn the_input_filters_have_the_papers_step_responses() {
        let mut brake = config();
        brake.brake_filter = Some(BrakeFilter {
            omega_rad_s: 4.0,
            zeta: 0.707,
        });
        let (w, z) = (4.0f64, 0.707f64);
        let wd = w * (1.0 - z * z).sqrt();
        for (k, y) in filtered_step(brake).into_iter().enumerate() {
            let t = (k + 1) as f64 * 0.005;
            let expected =
                1.0 - (-z * w * t).exp() * ((wd * t).cos() + z * w / wd * (wd * t).sin());
            assert!(
                (y + expected).abs() < 1e-12,
                "brake at {t}: {y}, expected −{expected}"
            );
        }
        let mut throttle = config();
        throttle.throttle_lag = Some(ThrottleLag {
            time_constant_s: 0.2,
        });
        for (k, y) in filtered_step(throttle).into_iter().enumerate() {
            let t = (k + 1) as f64 * 0.005;
            let expected = 1.0 - (-t / 0.2).exp();
            assert!(
                (y + expected).abs() < 1e-12,
                "throttle at {t}: {y}, expected −{expected}"
            );
        }
    }
}
