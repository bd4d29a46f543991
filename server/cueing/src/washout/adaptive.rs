//! Steepest-descent adaptive washout after Parrish, Dieudonne & Martin (1975) as far as the 1983
//! ground-handling paper documents it (Langley, NASA TP 1983: the principle in "Motion System",
//! the parameters in Table II); **the tilt law is this project's reconstruction**. The defining
//! equations are in Parrish et al. (J. Aircraft 12(1), 1975) and NASA TN D-7350, which this
//! project does not have: this is not "Parrish's algorithm", it is the structure the 1983 paper's
//! text and Table II imply, built so each unknown is a documented choice.
//!
//! What the paper states: the parameters change continuously to minimise a cost by steepest
//! descent, and the cues stay inside the base's envelope; sustained forces come from tilt reached
//! below the rotation threshold, onsets from translation; a rate pulse through the adaptive
//! first-order filter ends without the reversed rate a linear washout gives (Fig. 3); an aileron
//! pulse's roll-acceleration reversal is largely ignored (Fig. 4). What Table II implies (its
//! parameters' units): second-order translational washouts with an adaptive input gain, costs in
//! squared specific force, dimensionless adaptive parameters with restoring terms and limits.
//!
//! Per step, with `u` the conditioned force (the deviation from 1 g, `u' =
//! S·u₁·tanh(u/u₁)` per DOF: slope `S` near zero, saturating at `S·u₁` — the paper's breakpoint
//! `u₁` and scale `S`, whose exact shape it does not give) and `ω'` the conditioned aircraft
//! Euler rate of the channel's angle:
//!
//! - **Coordinated channels** (surge–pitch, sway–roll; `s` = +1 for pitch, which presents
//!   `+g·θ` of f_x, −1 for roll, which presents `−g·φ` of f_y):
//!   - tilt: one of the three laws Table II's units admit, or the combination of two of them
//!     that the presets use ([`TiltLaw`]: `θ̇ = λ·ω' + γ·(λ·s·u − g·θ)`, this project's), its
//!     force-driven (`γ`) part held to `max_coordination_deg_s` and changing by at most
//!     `max_coordination_acceleration_deg_s2` (this project's, below the rotation thresholds);
//!   - translation `ẍ = δ·(u − s·g·θ) − d·ẋ − e·x`, driven by the force the tilt does not
//!     present (exact discretisation, [`crate::filter`]);
//!   - cost `J = ½·[ε² + W·(ω' − θ̇)² + b·x² + c·ẋ²]`, `ε = u − (ẍ + s·g·θ)` the specific-force
//!     error;
//!   - update `ṗ = −K·∂J/∂p + K_i·(p(0) − p)`, held in `[min, max]`, for `p = δ, λ`. The gradient
//!     comes from sensitivity states integrated with `p` held: `σ = ∂x/∂δ` through the same
//!     second-order system driven by the residual force, and `∂θ/∂λ` as the exact derivative of
//!     the tilt's discrete recursion, through its bounds and clamp. The `λ` gradient leaves out
//!     the translation's dependence on `λ` (through the residual).
//! - **Vertical**: `z̈ = η_z·u − d·ż − e·z`, `J = ½·[(u − z̈)² + b·z² + c·ż²]`.
//! - **Yaw**: `ψ̇ = η_ψ·ω' − k·ψ`, `J = ½·[(ω' − ψ̇)² + b·ψ²]`.
//!
//! The updates are explicit Euler steps at the sample rate (the paper ran at 32 Hz; its
//! integration scheme is not given); the configuration keeps the first-order steps stable at the
//! longest step the input bounds accept. The pose is `[x, y, z, φ, θ, ψ]`; every state is finite
//! whatever the input, since the conditioning bounds every input, the angles are clamped and
//! each parameter is clamped.

use nalgebra::Vector3;

use crate::config::{
    AdaptiveConfig, AdaptiveParameter, Change, ChannelField, CoordinatedChannel, ParameterField,
    ParameterKey, TiltLaw,
};
use crate::dof::Dof6;
use crate::filter::{SecondOrder, SecondOrderOutput};
use crate::frames::{Attitude, STANDARD_GRAVITY, specific_force_at_rest};
use crate::input::VehicleSample;
use crate::washout::{GroundWeights, Washout};

/// The largest roll and pitch the washout's own angles may take, rad (60°): the Euler-rate
/// transform stays regular.
const MAX_TILT_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// One adaptive parameter and its update law.
#[derive(Debug, Clone, PartialEq)]
struct Parameter {
    value: f64,
    initial: f64,
    gain: f64,
    restoring: f64,
    min: f64,
    max: f64,
}

impl Parameter {
    fn new(config: &AdaptiveParameter) -> Self {
        Self {
            value: config.initial,
            initial: config.initial,
            gain: config.gain,
            restoring: config.restoring,
            min: config.min,
            max: config.max,
        }
    }

    /// One steepest-descent step with the restoring term, clamped.
    fn update(&mut self, gradient: f64, dt_s: f64) {
        let rate = -self.gain * gradient + self.restoring * (self.initial - self.value);
        let next = self.value + rate * dt_s;
        // max/min rather than clamp: a NaN step keeps the value inside.
        self.value = next.max(self.min).min(self.max);
        if !self.value.is_finite() {
            self.value = self.initial;
        }
    }
}

/// A second-order translation `ẍ = p·u − d·ẋ − e·x` and its sensitivity to `p`.
#[derive(Debug, Clone, PartialEq)]
struct Translation {
    damping: f64,
    stiffness: f64,
    motion: SecondOrder,
    sensitivity: SecondOrder,
}

/// `(ω, ζ)` of `s² + d·s + e`.
fn omega_zeta(damping: f64, stiffness: f64) -> (f64, f64) {
    let omega = stiffness.sqrt();
    (omega, damping / (2.0 * omega))
}

impl Translation {
    fn new(damping: f64, stiffness: f64) -> Self {
        let (omega, zeta) = omega_zeta(damping, stiffness);
        Self {
            damping,
            stiffness,
            motion: SecondOrder::new(omega, zeta),
            sensitivity: SecondOrder::new(omega, zeta),
        }
    }

    /// New `d` and `e`, the position and velocity kept.
    fn retune(&mut self, damping: f64, stiffness: f64) {
        self.damping = damping;
        self.stiffness = stiffness;
        let (omega, zeta) = omega_zeta(damping, stiffness);
        self.motion.retune(omega, zeta);
        self.sensitivity.retune(omega, zeta);
    }

    /// `(motion, ∂motion/∂p)` after a step with gain `p` on input `u`.
    fn step(&mut self, p: f64, u: f64, dt_s: f64) -> (SecondOrderOutput, SecondOrderOutput) {
        (
            self.motion.step(p * u, dt_s),
            self.sensitivity.step(u, dt_s),
        )
    }
}

/// `∂J/∂p` of a second-order channel: `−ε·σ̈ + b·x·σ + c·ẋ·σ̇`.
fn translation_gradient(
    error: f64,
    motion: &SecondOrderOutput,
    sensitivity: &SecondOrderOutput,
    position_penalty: f64,
    velocity_penalty: f64,
) -> f64 {
    -error * sensitivity.high_pass
        + position_penalty
            * motion.high_pass_double_integral
            * sensitivity.high_pass_double_integral
        + velocity_penalty * motion.high_pass_integral * sensitivity.high_pass_integral
}

/// A coordinated channel: translation and tilt.
#[derive(Debug, Clone, PartialEq)]
struct Coordinated {
    /// +1 for pitch (presents `+g·θ`), −1 for roll (presents `−g·φ`).
    sign: f64,
    rate_weight: f64,
    position_penalty: f64,
    velocity_penalty: f64,
    coordination: f64,
    translation: Translation,
    lambda: Parameter,
    delta: Parameter,
    angle_rad: f64,
    /// `∂θ/∂λ`, rad.
    angle_sensitivity: f64,
    /// The force-driven part of the last step's tilt rate, rad/s, and its `∂/∂λ`.
    coordination_rad_s: f64,
    coordination_sensitivity: f64,
}

/// The tilt law and the bounds on its force-driven part, rad/s and rad/s².
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bounds {
    law: TiltLaw,
    max_coordination_rad_s: f64,
    max_coordination_acceleration_rad_s2: f64,
}

impl Coordinated {
    fn new(config: &CoordinatedChannel, sign: f64) -> Self {
        Self {
            sign,
            rate_weight: config.rate_weight,
            position_penalty: config.position_penalty,
            velocity_penalty: config.velocity_penalty,
            coordination: config.coordination,
            translation: Translation::new(config.damping, config.stiffness),
            lambda: Parameter::new(&config.lambda),
            delta: Parameter::new(&config.delta),
            angle_rad: 0.0,
            angle_sensitivity: 0.0,
            coordination_rad_s: 0.0,
            coordination_sensitivity: 0.0,
        }
    }

    /// Sets `field` to `value`.
    fn set(&mut self, field: ChannelField, value: f64) {
        fn of(p: &mut Parameter, f: ParameterField, value: f64) {
            match f {
                ParameterField::Initial => p.initial = value,
                ParameterField::Gain => p.gain = value,
                ParameterField::Restoring => p.restoring = value,
            }
        }
        let t = &mut self.translation;
        match field {
            ChannelField::RateWeight => self.rate_weight = value,
            ChannelField::PositionPenalty => self.position_penalty = value,
            ChannelField::VelocityPenalty => self.velocity_penalty = value,
            ChannelField::Coordination => self.coordination = value,
            ChannelField::Damping if value != t.damping => t.retune(value, t.stiffness),
            ChannelField::Stiffness if value != t.stiffness => t.retune(t.damping, value),
            ChannelField::Damping | ChannelField::Stiffness => {}
            ChannelField::Lambda(f) => of(&mut self.lambda, f, value),
            ChannelField::Delta(f) => of(&mut self.delta, f, value),
        }
    }

    /// Advances with conditioned force `u` (m/s²) and aircraft Euler rate `rate` (rad/s), the
    /// translation's input scaled by `translational_gain`; returns the translation, m.
    fn step(
        &mut self,
        u: f64,
        rate: f64,
        translational_gain: f64,
        bounds: &Bounds,
        dt_s: f64,
    ) -> f64 {
        // The tilt law, its force-driven part bounded, and ∂θ/∂λ through the bounds: the exact
        // derivative of this discrete recursion.
        let lambda = self.lambda.value;
        let force_rate = self.sign * self.coordination * u;
        let g = STANDARD_GRAVITY;
        let first_order = self.coordination * (lambda * self.sign * u - g * self.angle_rad);
        let tilt = -self.coordination * g;
        // (the aircraft-rate part and its ∂/∂λ, the force-driven part wanted and its ∂/∂λ with
        // the angle's dependence on λ)
        let sigma = self.angle_sensitivity;
        let (rate_part, d_rate_part, wanted, d_wanted) = match bounds.law {
            TiltLaw::ForceGain => (rate, 0.0, lambda * force_rate, force_rate),
            TiltLaw::FirstOrderTilt => (0.0, 0.0, first_order, force_rate + tilt * sigma),
            TiltLaw::RateAndForceGain => (lambda * rate, rate, lambda * force_rate, force_rate),
            TiltLaw::RateGainAndFirstOrderTilt => {
                (lambda * rate, rate, first_order, force_rate + tilt * sigma)
            }
        };
        // max/min rather than clamp, whose bounds must not be NaN.
        let change = bounds.max_coordination_acceleration_rad_s2 * dt_s;
        let previous = self.coordination_rad_s;
        let by_acceleration = wanted.max(previous - change).min(previous + change);
        self.coordination_rad_s = by_acceleration
            .max(-bounds.max_coordination_rad_s)
            .min(bounds.max_coordination_rad_s);
        self.coordination_sensitivity = if self.coordination_rad_s != by_acceleration {
            0.0
        } else if by_acceleration != wanted {
            self.coordination_sensitivity
        } else {
            d_wanted
        };
        let angle_rate = rate_part + self.coordination_rad_s;
        let d_angle_rate = d_rate_part + self.coordination_sensitivity;
        let next = self.angle_rad + angle_rate * dt_s;
        self.angle_rad = next.clamp(-MAX_TILT_RAD, MAX_TILT_RAD);
        self.angle_sensitivity = if self.angle_rad == next {
            sigma + d_angle_rate * dt_s
        } else {
            0.0
        };

        // The translation presents what the tilt does not.
        let residual = (u - self.sign * g * self.angle_rad) * translational_gain;
        let (motion, sensitivity) = self.translation.step(self.delta.value, residual, dt_s);

        // The cost's gradients.
        let error = u - (motion.high_pass + self.sign * g * self.angle_rad);
        let rate_error = rate - angle_rate;
        let d_j_d_delta = translation_gradient(
            error,
            &motion,
            &sensitivity,
            self.position_penalty,
            self.velocity_penalty,
        );
        let d_j_d_lambda = -error * self.sign * g * self.angle_sensitivity
            - self.rate_weight * rate_error * d_angle_rate;
        self.delta.update(d_j_d_delta, dt_s);
        self.lambda.update(d_j_d_lambda, dt_s);
        motion.high_pass_double_integral
    }
}

/// The heave channel.
#[derive(Debug, Clone, PartialEq)]
struct Vertical {
    position_penalty: f64,
    velocity_penalty: f64,
    translation: Translation,
    eta: Parameter,
}

/// The yaw channel.
#[derive(Debug, Clone, PartialEq)]
struct Yaw {
    position_penalty: f64,
    washout_rad_s: f64,
    eta: Parameter,
    angle_rad: f64,
    /// `∂ψ/∂η`, rad.
    sensitivity: f64,
}

/// Adaptive washout state.
#[derive(Debug, Clone, PartialEq)]
pub struct Adaptive {
    breakpoint: [f64; 6],
    scale: [f64; 6],
    bounds: Bounds,
    longitudinal: Coordinated,
    lateral: Coordinated,
    vertical: Vertical,
    yaw: Yaw,
    /// The parameters that change on the ground.
    ground_parameters: Vec<GroundParameter>,
    ground: GroundWeights,
    attitude: Attitude,
}

/// A parameter's flight and ground values.
#[derive(Debug, Clone, Copy, PartialEq)]
struct GroundParameter {
    key: ParameterKey,
    flight: f64,
    ground: f64,
    change: Change,
}

/// The adaptive parameters' current values.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdaptiveParameters {
    /// `λ_x`, `δ_x`.
    pub longitudinal: [f64; 2],
    /// `λ_y`, `δ_y`.
    pub lateral: [f64; 2],
    /// `η_z`.
    pub vertical: f64,
    /// `η_ψ`.
    pub yaw: f64,
}

impl Adaptive {
    /// From a validated configuration, at neutral with every parameter at its initial value.
    pub fn new(config: &AdaptiveConfig) -> Self {
        let v = &config.vertical;
        let mut flight = config.clone();
        Self {
            breakpoint: config.input_conditioning.breakpoint,
            scale: config.input_conditioning.scale,
            bounds: Bounds {
                law: config.tilt_law,
                max_coordination_rad_s: config.tilt.max_coordination_deg_s.to_radians(),
                max_coordination_acceleration_rad_s2: config
                    .tilt
                    .max_coordination_acceleration_deg_s2
                    .to_radians(),
            },
            longitudinal: Coordinated::new(&config.longitudinal, 1.0),
            lateral: Coordinated::new(&config.lateral, -1.0),
            vertical: Vertical {
                position_penalty: v.position_penalty,
                velocity_penalty: v.velocity_penalty,
                translation: Translation::new(v.damping, v.stiffness),
                eta: Parameter::new(&v.eta),
            },
            yaw: Yaw {
                position_penalty: config.yaw.position_penalty,
                washout_rad_s: config.yaw.washout_rad_s,
                eta: Parameter::new(&config.yaw.eta),
                angle_rad: 0.0,
                sensitivity: 0.0,
            },
            ground_parameters: config
                .ground_parameters
                .iter()
                .filter_map(|p| {
                    let key = ParameterKey::parse(&p.key)?;
                    let flight = *flight.parameter_mut(key);
                    Some(GroundParameter {
                        key,
                        flight,
                        ground: p.value,
                        change: p.change,
                    })
                })
                .collect(),
            ground: GroundWeights::FLIGHT,
            attitude: Attitude::neutral(),
        }
    }

    /// Sets `key` to `value`.
    fn set(&mut self, key: ParameterKey, value: f64) {
        match key {
            ParameterKey::Breakpoint(i) => self.breakpoint[i] = value,
            ParameterKey::Channel { lateral, field } => {
                let channel = if lateral {
                    &mut self.lateral
                } else {
                    &mut self.longitudinal
                };
                channel.set(field, value);
            }
        }
    }

    /// The adaptive parameters now.
    pub fn parameters(&self) -> AdaptiveParameters {
        AdaptiveParameters {
            longitudinal: [
                self.longitudinal.lambda.value,
                self.longitudinal.delta.value,
            ],
            lateral: [self.lateral.lambda.value, self.lateral.delta.value],
            vertical: self.vertical.eta.value,
            yaw: self.yaw.eta.value,
        }
    }

    /// `S·u₁·tanh(u/u₁)` for DOF `i`, the ground regime's factor on `S` of `f_x` included.
    fn condition(&self, i: usize, u: f64) -> f64 {
        let ratio = if i == 0 {
            self.ground.longitudinal_scale_ratio
        } else {
            1.0
        };
        ratio * self.scale[i] * self.breakpoint[i] * (u / self.breakpoint[i]).tanh()
    }
}

impl Washout for Adaptive {
    fn step(&mut self, sample: &VehicleSample, dt_s: f64) -> Dof6 {
        let deviation: Vector3<f64> = sample.specific_force - specific_force_at_rest();
        let force: [f64; 3] = std::array::from_fn(|i| self.condition(i, deviation[i]));
        let body_rates = Vector3::from_fn(|i, _| self.condition(3 + i, sample.angular_velocity[i]));
        let [roll_rate, pitch_rate, yaw_rate] =
            self.attitude.euler_rates_from_body_rates(&body_rates);
        let gain = self.ground.translational_gain;

        let x = self
            .longitudinal
            .step(force[0], pitch_rate, gain, &self.bounds, dt_s);
        let y = self
            .lateral
            .step(force[1], roll_rate, gain, &self.bounds, dt_s);

        let v = &mut self.vertical;
        let (motion, sensitivity) = v.translation.step(v.eta.value, force[2] * gain, dt_s);
        let error = force[2] - motion.high_pass;
        v.eta.update(
            translation_gradient(
                error,
                &motion,
                &sensitivity,
                v.position_penalty,
                v.velocity_penalty,
            ),
            dt_s,
        );
        let z = motion.high_pass_double_integral;

        let w = &mut self.yaw;
        let yaw_rate_out = w.eta.value * yaw_rate - w.washout_rad_s * w.angle_rad;
        let d_yaw_rate = yaw_rate - w.washout_rad_s * w.sensitivity;
        w.angle_rad += yaw_rate_out * dt_s;
        w.sensitivity += d_yaw_rate * dt_s;
        let gradient = -(yaw_rate - yaw_rate_out) * d_yaw_rate
            + w.position_penalty * w.angle_rad * w.sensitivity;
        w.eta.update(gradient, dt_s);

        let pose = [
            x,
            y,
            z,
            self.lateral.angle_rad,
            self.longitudinal.angle_rad,
            self.yaw.angle_rad,
        ];
        self.attitude = Attitude::new(&[pose[3], pose[4], pose[5]]);
        pose
    }

    fn set_ground(&mut self, ground: &GroundWeights) {
        self.ground = *ground;
        for i in 0..self.ground_parameters.len() {
            let p = self.ground_parameters[i];
            let weight = match p.change {
                Change::Faired => ground.faired,
                Change::Instant => ground.instant,
            };
            self.set(p.key, p.flight + (p.ground - p.flight) * weight);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::CueingConfig;
    use crate::presets::{PresetKind, find};

    fn adaptive_preset(name: &str) -> AdaptiveConfig {
        let text = find(PresetKind::Cueing, name).expect("preset").toml;
        let Ok(CueingConfig::Adaptive(c)) = CueingConfig::from_toml(text) else {
            panic!("{name} is adaptive");
        };
        c
    }

    fn preset() -> AdaptiveConfig {
        adaptive_preset("adaptive-langley")
    }

    /// A channel with its parameters frozen at `lambda`, `delta`, run over a force and rate
    /// input with the coordination `bounds`, returning its last translation and angle, the
    /// channel, and how many steps the rate bound and the acceleration bound held the
    /// coordination.
    fn frozen_run(lambda: f64, delta: f64, bounds: &Bounds) -> (f64, f64, Coordinated, [u32; 2]) {
        let config = preset();
        let mut channel = Coordinated::new(&config.longitudinal, 1.0);
        for p in [&mut channel.lambda, &mut channel.delta] {
            p.gain = 0.0;
            p.restoring = 0.0;
            p.min = -10.0;
            p.max = 10.0;
        }
        channel.lambda.value = lambda;
        channel.delta.value = delta;
        let mut x = 0.0;
        let mut held = [0; 2];
        for k in 0..1000u32 {
            let t = f64::from(k) * 0.005;
            let before = channel.coordination_rad_s;
            x = channel.step(0.05 * t.sin(), 0.01 * (2.0 * t).cos(), 1.0, bounds, 0.005);
            let c = channel.coordination_rad_s;
            if c.abs() == bounds.max_coordination_rad_s {
                held[0] += 1;
            } else if (c - before).abs()
                >= bounds.max_coordination_acceleration_rad_s2 * 0.005 * (1.0 - 1e-12)
            {
                held[1] += 1;
            }
        }
        (x, channel.angle_rad, channel, held)
    }

    /// The gradient rests on sensitivity states: each is the derivative it stands for, to the
    /// finite difference's own error (h = 1e-6: 1e-6 relative), for every tilt law, with the
    /// coordination free, held by its rate bound and held by its acceleration bound for much of
    /// the run.
    #[test]
    fn the_sensitivities_are_the_derivatives_of_the_motion() {
        for law in [
            TiltLaw::ForceGain,
            TiltLaw::FirstOrderTilt,
            TiltLaw::RateAndForceGain,
            TiltLaw::RateGainAndFirstOrderTilt,
        ] {
            let free = Bounds {
                law,
                max_coordination_rad_s: 1.0,
                max_coordination_acceleration_rad_s2: 100.0,
            };
            let rate_held = Bounds {
                max_coordination_rad_s: 0.002,
                ..free
            };
            let acceleration_held = Bounds {
                max_coordination_acceleration_rad_s2: 0.002,
                ..free
            };
            for (bounds, which) in [
                (free, None),
                (rate_held, Some(0)),
                (acceleration_held, Some(1)),
            ] {
                let (lambda, delta, h) = (0.8, 0.5, 1e-6);
                let (x, angle, channel, held) = frozen_run(lambda, delta, &bounds);
                for (i, steps) in held.iter().enumerate() {
                    assert_eq!(*steps > 100, which == Some(i), "{law:?}: held {held:?}");
                }
                let (x_delta, _, _, _) = frozen_run(lambda, delta + h, &bounds);
                let (_, angle_lambda, _, _) = frozen_run(lambda + h, delta, &bounds);
                let d_x_d_delta = (x_delta - x) / h;
                let sigma = channel
                    .translation
                    .sensitivity
                    .output(0.0)
                    .high_pass_double_integral;
                assert!(
                    (sigma - d_x_d_delta).abs() <= 1e-6 * d_x_d_delta.abs(),
                    "{law:?} {which:?}: {sigma} vs {d_x_d_delta}"
                );
                let d_angle_d_lambda = (angle_lambda - angle) / h;
                assert!(
                    (channel.angle_sensitivity - d_angle_d_lambda).abs()
                        <= 1e-6 * d_angle_d_lambda.abs().max(1e-9),
                    "{law:?} {which:?}: {} vs {d_angle_d_lambda}",
                    channel.angle_sensitivity
                );
            }
        }
    }

    /// With its gain frozen, the vertical channel is `z̈ = η·u − d·ż − e·z`: a held
    /// `u` ≈ 0.41 m/s² (the conditioned 1 m/s²) settles at `η·u/e` (0.5 · 0.41 / 0.81), the
    /// second-order system's fixed point, to rounding.
    #[test]
    fn a_frozen_vertical_channel_settles_where_the_second_order_system_does() {
        let mut config = preset();
        config.vertical.eta.gain = 0.0;
        let mut washout = Adaptive::new(&config);
        let mut sample = VehicleSample::at_rest(0.0);
        sample.specific_force.z += 1.0;
        let mut z = 0.0;
        for _ in 0..20_000 {
            z = washout.step(&sample, 0.005)[2];
        }
        let c = &config.input_conditioning;
        let u = c.scale[2] * c.breakpoint[2] * (1.0 / c.breakpoint[2]).tanh();
        let expected = config.vertical.eta.initial * u / config.vertical.stiffness;
        assert!((z - expected).abs() < 1e-9, "{z} vs {expected}");
    }

    /// A parameter never leaves its limits and is not poisoned by a NaN gradient.
    #[test]
    fn a_parameter_stays_inside_its_limits() {
        let mut p = Parameter::new(&preset().longitudinal.lambda);
        p.update(-1e12, 0.01);
        assert_eq!(p.value, p.max);
        p.update(1e12, 0.01);
        assert_eq!(p.value, p.min);
        p.update(f64::NAN, 0.01);
        assert!((p.min..=p.max).contains(&p.value));
    }

    /// A faired ground parameter is the weighted mean of its two values, an instant one is
    /// either, and the flight weights bring back the flight values exactly; a retuned
    /// translation keeps its position and velocity.
    #[test]
    fn ground_weights_set_the_ground_column() {
        let config = adaptive_preset("adaptive-langley-ground");
        let mut washout = Adaptive::new(&config);
        let mut sample = VehicleSample::at_rest(0.0);
        sample.specific_force.y = 1.0;
        for _ in 0..200 {
            washout.step(&sample, 0.005);
        }
        let before = washout.lateral.translation.motion.output(0.0);
        washout.set_ground(&GroundWeights {
            translational_gain: 1.0,
            longitudinal_scale_ratio: 2.0,
            faired: 0.5,
            instant: 1.0,
        });
        // The ground scale multiplies S, not the breakpoint (here faired halfway, 3.048 m/s²):
        // the saturation is 2·S·u₁.
        let u1: f64 = 0.5 * (3.6576 + 2.4384);
        let expected = 2.0 * 0.5 * u1 * (-3.0 / u1).tanh();
        assert!((washout.condition(0, -3.0) - expected).abs() < 1e-15);
        // Faired: b_y halfway from 0.1 to 0.01; γ_y from 0.0328 to 0.0656. Instant: d_y, e_y
        // and λ_y(0) at their ground values.
        assert!((washout.lateral.position_penalty - 0.055).abs() < 1e-15);
        assert!((washout.lateral.coordination - 0.0492).abs() < 1e-15);
        assert_eq!(washout.lateral.translation.damping, 0.707);
        assert_eq!(washout.lateral.translation.stiffness, 0.25);
        assert_eq!(washout.lateral.lambda.initial, 0.4);
        assert_eq!(washout.breakpoint[2], 4.572);
        let after = washout.lateral.translation.motion.output(0.0);
        assert_eq!(
            (before.high_pass_double_integral, before.high_pass_integral),
            (after.high_pass_double_integral, after.high_pass_integral)
        );
        washout.set_ground(&GroundWeights::FLIGHT);
        let flight = Adaptive::new(&preset());
        assert_eq!(
            washout.lateral.position_penalty,
            flight.lateral.position_penalty
        );
        assert_eq!(
            washout.lateral.translation.damping,
            flight.lateral.translation.damping
        );
        assert_eq!(
            washout.lateral.lambda.initial,
            flight.lateral.lambda.initial
        );
        assert_eq!(washout.breakpoint, flight.breakpoint);
        assert_eq!(
            washout.longitudinal.lambda.gain,
            flight.longitudinal.lambda.gain
        );
    }
}
