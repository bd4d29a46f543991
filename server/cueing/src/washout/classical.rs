//! Classical washout (Reid & Nahon, as drawn in Pouliot, Nahon & Gosselin 1996, Fig. 2; filter
//! forms of Machado & Góes eqs. 4–5; Schmidt & Conrad 1970, sec. 3).
//!
//! Three parallel channels:
//! - **Translational** (Pouliot boxes 1–4): the conditioned specific force is rotated into the
//!   fixed frame with the current simulator orientation, gravity is added (`a_I = R_IS·f + g_I`),
//!   and each axis passes a 2nd-order high-pass `s²/(s² + 2ζωs + ω²)`, optionally preceded by a
//!   1st-order break `s/(s + ω_b)` (3rd order). Position and velocity are the filter's own states
//!   (see [`crate::filter`]), so a held input settles at `f/ω²` (2nd order) or returns to 0
//!   (3rd order) without drift.
//! - **Tilt coordination** (boxes 5–6): the conditioned `f_x`, `f_y` (body axes) pass a 2nd-order
//!   low-pass `ω²/(s² + 2ζωs + ω²)` and become tilt angles `θ = asin(f_x/g)`,
//!   `φ = −asin(f_y/(g·cos θ))` ([`crate::frames`]' signs), each moved toward its target at no more
//!   than the tilt-rate limit so the rotation stays below the perception threshold.
//! - **Rotational** (boxes 7–10): the conditioned body rates become Euler-angle rates at the
//!   current orientation (`T_s` of Pouliot box 8), pass a 2nd-order high-pass and are integrated
//!   once — the filter's integral state — so a rate pulse returns the angle to 0.
//!
//! The simulator orientation is the rotational angle plus the tilt angle. The channels run in
//! the order rotational → tilt → translational, so the translational channel rotates with this
//! step's orientation and the rotational channel with the previous step's (no algebraic loop).

use nalgebra::Vector3;

use crate::condition::{SoftLimit, condition_specific_force};
use crate::config::ClassicalConfig;
use crate::dof::Dof6;
use crate::filter::{FirstOrder, SecondOrder};
use crate::frames::{Attitude, STANDARD_GRAVITY, gravity_in_fixed};
use crate::input::VehicleSample;
use crate::washout::{GroundWeights, Washout};

/// Classical washout state.
#[derive(Debug, Clone, PartialEq)]
pub struct Classical {
    force_limit: SoftLimit,
    rate_limit: SoftLimit,
    /// Optional 1st-order break per axis (3rd-order translational high-pass).
    translational_break: [Option<FirstOrder>; 3],
    translational: [SecondOrder; 3],
    tilt: Option<Tilt>,
    rotational: [SecondOrder; 3],
    /// Simulator orientation after the last step.
    attitude: Attitude,
    /// Scale on the translational channel's input ([`Washout::set_ground`]).
    translational_gain: f64,
    /// Factor on the scale of `f_x` ([`Washout::set_ground`]).
    longitudinal_scale_ratio: f64,
}

#[derive(Debug, Clone, PartialEq)]
struct Tilt {
    low_pass: [SecondOrder; 2],
    rate_limit_rad_s: f64,
    /// `[roll, pitch]` tilt angles, rad.
    angles_rad: [f64; 2],
}

impl Classical {
    /// From a validated configuration, at neutral.
    pub fn new(config: &ClassicalConfig) -> Self {
        let t = &config.translational;
        let r = &config.rotational;
        let tilt = config.tilt.enabled.then(|| Tilt {
            low_pass: std::array::from_fn(|i| {
                SecondOrder::new(config.tilt.lp_omega[i], config.tilt.lp_zeta[i])
            }),
            rate_limit_rad_s: config.tilt.rate_limit_deg_s.to_radians(),
            angles_rad: [0.0; 2],
        });
        Self {
            force_limit: SoftLimit::new(t.scale, t.limit),
            rate_limit: SoftLimit::new(r.scale, r.limit),
            translational_break: std::array::from_fn(|i| {
                (t.hp_break[i] > 0.0).then(|| FirstOrder::new(t.hp_break[i]))
            }),
            translational: std::array::from_fn(|i| SecondOrder::new(t.hp_omega[i], t.hp_zeta[i])),
            tilt,
            rotational: std::array::from_fn(|i| SecondOrder::new(r.hp_omega[i], r.hp_zeta[i])),
            attitude: Attitude::neutral(),
            translational_gain: 1.0,
            longitudinal_scale_ratio: 1.0,
        }
    }
}

impl Tilt {
    /// Advances the tilt with body-axis `f_x`, `f_y`.
    fn step(&mut self, f_x: f64, f_y: f64, dt_s: f64) {
        let fx_low = self.low_pass[0].step(f_x, dt_s).low_pass;
        let fy_low = self.low_pass[1].step(f_y, dt_s).low_pass;
        let max_change = self.rate_limit_rad_s * dt_s;
        let move_toward = |angle: &mut f64, target: f64| {
            *angle += (target - *angle).clamp(-max_change, max_change);
        };
        let [roll, pitch] = &mut self.angles_rad;
        move_toward(pitch, (fx_low / STANDARD_GRAVITY).clamp(-1.0, 1.0).asin());
        // Roll from the pitch the cab actually has, so f_y = −g·sinφ·cosθ holds during a pitch
        // build-up too.
        let roll_target = -(fy_low / (STANDARD_GRAVITY * pitch.cos()))
            .clamp(-1.0, 1.0)
            .asin();
        move_toward(roll, roll_target);
    }
}

impl Washout for Classical {
    fn step(&mut self, sample: &VehicleSample, dt_s: f64) -> Dof6 {
        let mut pose = [0.0; 6];
        // A factor on f_x, its deviation from 1 g, is one on its scale: L·tanh(r·k·f_x/L).
        let mut specific_force = sample.specific_force;
        specific_force.x *= self.longitudinal_scale_ratio;
        let force = condition_specific_force(&self.force_limit, &specific_force);
        let body_rates = self.rate_limit.apply(&sample.angular_velocity);

        // Rotational channel, at the previous orientation.
        let euler_rates = self.attitude.euler_rates_from_body_rates(&body_rates);
        for (i, filter) in self.rotational.iter_mut().enumerate() {
            pose[3 + i] = filter.step(euler_rates[i], dt_s).high_pass_integral;
        }

        // Tilt coordination adds to roll and pitch.
        if let Some(tilt) = &mut self.tilt {
            tilt.step(force.x, force.y, dt_s);
            for (i, angle) in tilt.angles_rad.iter().enumerate() {
                pose[3 + i] += angle;
            }
        }
        self.attitude = Attitude::new(&[pose[3], pose[4], pose[5]]);

        // Translational channel, in the fixed frame at this step's orientation.
        let accel_in_fixed: Vector3<f64> = (self.attitude.fixed_from_platform() * force
            + gravity_in_fixed())
            * self.translational_gain;
        for i in 0..3 {
            let u = match &mut self.translational_break[i] {
                Some(b) => b.step_high_pass(accel_in_fixed[i], dt_s),
                None => accel_in_fixed[i],
            };
            pose[i] = self.translational[i]
                .step(u, dt_s)
                .high_pass_double_integral;
        }
        pose
    }

    fn set_ground(&mut self, ground: &GroundWeights) {
        self.translational_gain = ground.translational_gain;
        self.longitudinal_scale_ratio = ground.longitudinal_scale_ratio;
    }
}
