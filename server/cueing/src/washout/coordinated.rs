//! Coordinated washout with cross-product residual-tilt feedback (Schmidt & Conrad 1970,
//! sec. 4.5, Fig. 4.7–4.9).
//!
//! The translational drives and the rotations are coordinated in one feedback loop, so the
//! longitudinal and lateral force cues are right at every frequency and the cab ends tilted, at
//! the null position, under a sustained force:
//!
//! - The conditioned specific force is split in two (sec. 4.5): the normal-force variation from
//!   1 g, a scalar, and `f*_c = (k1·f_x, k2·f_y, −g)` (eq. 4.15), the scaled lateral and
//!   longitudinal forces with a constant 1 g normal force.
//! - `f*_i = T_i/c·f*_c` (eq. 4.18) is the inertial drive acceleration that would present `f*_c`
//!   (eq. 4.16) with its vertical component forced to zero (eq. 4.17). Its horizontal components
//!   are also the cross product `−ĝ × f*_i` (eq. 4.19–4.20), so a rotation that nulls the cross
//!   product — tilting the cab until g lies along `f*` — nulls the drive acceleration too.
//! - Each horizontal component passes the shaping network `K1 + K2/s + K3/s²` (Fig. 4.7); the
//!   outputs are washout rates about the fixed frame's axes (the x acceleration pitches the cab
//!   up, the y acceleration rolls it left, with [`crate::frames`]' signs), transformed to cab axes and
//!   added to the scaled aircraft body rates `K_ω·ω_c`. The gimbal (here Euler-angle) rates follow
//!   from the body rates through the attitude's rate matrix (eq. 2.6 for a gimbal cab). Linearised
//!   (Fig. 4.8), the pitch loop is `s³ + g·K1·s² + g·K2·s + g·K3`: a step force `f` gives a drive
//!   position `x(s) = f/(s³ + g·K1·s² + g·K2·s + g·K3)`, which returns to 0 when `K3 > 0`
//!   (property c), while the cab settles at the tilt that presents `f`.
//! - The third channel feeds the yaw angle through the same network, so yaw is washed out about
//!   the g vector (property e), which the cross product alone never commands.
//! - The normal-force variation passes a 2nd-order high-pass in cab reference and is multiplied by
//!   the third column of `T_i/c` (Fig. 4.9): a 3-component inertial acceleration added to the
//!   horizontal ones. The sum is integrated twice with the low inertial-washout gains of Fig. 4.9
//!   around the integrators, `ẍ = a − 2ζω·ẋ − ω²·x`, which keep the drives from drifting.
//!
//! The paper gives the structure, not the gains ("set to obtain an appropriate transient
//! response"); the `coordinated-ames` preset says how its gains were chosen.
//!
//! Each step rotates the cab first, with the washout rates the networks gave last step (the
//! feedback, one step late as any explicit discretisation), then forms the cross product at the
//! new attitude, which both the drives and the networks integrate, so the force is presented at
//! the attitude actually commanded. With `[tilt_limits]` the roll and pitch rates are first held
//! to a rate and an acceleration limit: the K1 term makes a force step a step in tilt rate, which
//! no platform follows, so the limited tilt lags the loop's and the part of the force it does not
//! present yet stays in the cross product, which the drives present instead (this project's
//! addition; it keeps the envelope a last resort rather than the usual path). The loop is designed for the modest tilts of forces under
//! about 0.2 g (the configuration refuses force limits whose sustained tilt would pass
//! [`MAX_TILT_RAD`]); whatever arrives, its roll and pitch are kept within ±[`MAX_TILT_RAD`] so
//! the Euler-rate transform stays regular and every output finite (the envelope limits the
//! command far inside). A clamped angle leaves its cross product unnulled, and the network's
//! integrals keep working on it: that is the loop's washout, which brings the cab back upright
//! even under a sustained rate (property d); with the force limits the configuration accepts,
//! no sustained input leaves the cross product unnullable, so they cannot wind up for good.

use nalgebra::Vector3;

use crate::condition::{SoftLimit, condition_specific_force};
use crate::config::{CoordinatedConfig, ShapingNetwork};
use crate::dof::Dof6;
use crate::filter::SecondOrder;
use crate::frames::{Attitude, STANDARD_GRAVITY};
use crate::input::VehicleSample;
use crate::washout::{GroundWeights, Washout};

/// The largest roll and pitch the washout's own attitude may take, rad (60°).
pub const MAX_TILT_RAD: f64 = std::f64::consts::FRAC_PI_3;

/// `K1·u + K2·∫u + K3·∫∫u`, with the integrals exact for `u` held over each step.
#[derive(Debug, Clone, PartialEq)]
struct Shaping {
    gains: [f64; 3],
    integral: f64,
    double_integral: f64,
}

impl Shaping {
    fn new(config: &ShapingNetwork) -> Self {
        Self {
            gains: config.gains,
            integral: 0.0,
            double_integral: 0.0,
        }
    }

    fn step(&mut self, u: f64, dt_s: f64) -> f64 {
        self.double_integral += self.integral * dt_s + 0.5 * u * dt_s * dt_s;
        self.integral += u * dt_s;
        let [k1, k2, k3] = self.gains;
        k1 * u + k2 * self.integral + k3 * self.double_integral
    }
}

/// Coordinated washout state.
#[derive(Debug, Clone, PartialEq)]
pub struct Coordinated {
    force_limit: SoftLimit,
    rate_limit: SoftLimit,
    normal_high_pass: SecondOrder,
    /// Shaping networks on the fixed-frame x and y drive accelerations.
    tilt_feedback: [Shaping; 2],
    yaw_feedback: Shaping,
    /// Each drive's double integration with inertial washout, per fixed-frame axis.
    drives: [SecondOrder; 3],
    /// `[roll, pitch, yaw]`, rad.
    euler_rad: [f64; 3],
    /// `[roll, pitch]` rates of the last step, rad/s, and their limits (rad/s, rad/s²).
    tilt_rates_rad_s: [f64; 2],
    tilt_limits: Option<(f64, f64)>,
    attitude: Attitude,
    /// The networks' washout rates about the fixed frame's axes, applied next step, rad/s.
    washout_in_fixed: Vector3<f64>,
    /// Scale on the drives' input ([`Washout::set_ground`]); the networks keep the
    /// whole cross product, so the tilt still nulls it.
    translational_gain: f64,
    /// Factor on the scale of `f_x` ([`Washout::set_ground`]).
    longitudinal_scale_ratio: f64,
}

impl Coordinated {
    /// From a validated configuration, at neutral.
    pub fn new(config: &CoordinatedConfig) -> Self {
        let w = &config.inertial_washout;
        Self {
            force_limit: SoftLimit::new(config.force.scale, config.force.limit),
            rate_limit: SoftLimit::new(config.rotational.scale, config.rotational.limit),
            normal_high_pass: SecondOrder::new(config.normal.hp_omega, config.normal.hp_zeta),
            tilt_feedback: std::array::from_fn(|_| Shaping::new(&config.tilt_feedback)),
            yaw_feedback: Shaping::new(&config.yaw_feedback),
            drives: std::array::from_fn(|i| SecondOrder::new(w.omega[i], w.zeta[i])),
            euler_rad: [0.0; 3],
            tilt_rates_rad_s: [0.0; 2],
            tilt_limits: config.tilt_limits.as_ref().map(|t| {
                (
                    t.rate_deg_s.to_radians(),
                    t.acceleration_deg_s2.to_radians(),
                )
            }),
            attitude: Attitude::neutral(),
            washout_in_fixed: Vector3::zeros(),
            translational_gain: 1.0,
            longitudinal_scale_ratio: 1.0,
        }
    }
}

impl Washout for Coordinated {
    fn step(&mut self, sample: &VehicleSample, dt_s: f64) -> Dof6 {
        // A factor on f_x, its deviation from 1 g, is one on its scale: L·tanh(r·k·f_x/L).
        let mut specific_force = sample.specific_force;
        specific_force.x *= self.longitudinal_scale_ratio;
        let force = condition_specific_force(&self.force_limit, &specific_force);
        let body_rates = self.rate_limit.apply(&sample.angular_velocity);
        // Eq. 4.15, and the normal-force variation (z down: more than 1 g is negative).
        let tilt_force = Vector3::new(force.x, force.y, -STANDARD_GRAVITY);
        let normal_variation = force.z + STANDARD_GRAVITY;

        // Rotations, with the washout rates the shaping networks gave last step (the feedback).
        let rates =
            body_rates + self.attitude.fixed_from_platform().transpose() * self.washout_in_fixed;
        let euler_rates = self.attitude.euler_rates_from_body_rates(&rates);
        let mut pose = [0.0; 6];
        for (i, (angle, rate)) in self.euler_rad.iter_mut().zip(euler_rates).enumerate() {
            if i == 2 {
                *angle += rate * dt_s;
                pose[5] = *angle;
                continue;
            }
            let rate = match self.tilt_limits {
                // max/min rather than clamp, whose bounds must not be NaN.
                Some((limit, acceleration)) => {
                    let previous = self.tilt_rates_rad_s[i];
                    rate.max(previous - acceleration * dt_s)
                        .min(previous + acceleration * dt_s)
                        .max(-limit)
                        .min(limit)
                }
                None => rate,
            };
            let next = (*angle + rate * dt_s).clamp(-MAX_TILT_RAD, MAX_TILT_RAD);
            self.tilt_rates_rad_s[i] = (next - *angle) / dt_s;
            *angle = next;
            pose[3 + i] = next;
        }
        self.attitude = Attitude::new(&self.euler_rad);

        // The cross product at this step's attitude (eq. 4.18–4.19) is the horizontal drive
        // acceleration (eq. 4.16, the vertical forced to 0), to which the high-passed normal force
        // along the cab's z axis is added (Fig. 4.9). The shaping networks integrate the very
        // value the drives integrate, so with no inertial washout a drive's position is exactly
        // its network's double integral: no drift between the two.
        let fixed_from_platform = self.attitude.fixed_from_platform();
        let cross = fixed_from_platform * tilt_force;
        let normal = self.normal_high_pass.step(normal_variation, dt_s).high_pass;
        let accel_in_fixed =
            Vector3::new(cross.x, cross.y, 0.0) + fixed_from_platform.column(2) * normal;
        for (i, drive) in self.drives.iter_mut().enumerate() {
            pose[i] = drive
                .step(accel_in_fixed[i] * self.translational_gain, dt_s)
                .high_pass_double_integral;
        }
        let pitch_washout = self.tilt_feedback[0].step(cross.x, dt_s);
        let roll_washout = self.tilt_feedback[1].step(cross.y, dt_s);
        let yaw_washout = self.yaw_feedback.step(self.euler_rad[2], dt_s);
        self.washout_in_fixed = Vector3::new(-roll_washout, pitch_washout, -yaw_washout);
        pose
    }

    fn set_ground(&mut self, ground: &GroundWeights) {
        self.translational_gain = ground.translational_gain;
        self.longitudinal_scale_ratio = ground.longitudinal_scale_ratio;
    }
}
