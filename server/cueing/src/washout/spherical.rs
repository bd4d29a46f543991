//! Spherical washout for a centrifuge platform (Wentink, Bles, Hosman & Mayrhofer 2005, sec. II,
//! Fig. 3, eqs. 1–8), on the kinematics of [`crate::platform::centrifuge`].
//!
//! Instead of washing the cab back to a point, the filter washes it back to a *circle*, the base
//! radius (the platform's neutral radius): a damper on the central yaw, a spring on the radius
//! and a spring turning the cab to the tangential direction (Fig. 2 right). Per step:
//!
//! - **B, onset channel.** The scaled, limited specific force minus the DFS block's G-load
//!   (gravity and the centripetal acceleration of `ω_centr`, arm axes) is the acceleration
//!   demand; each cab axis passes the initial 1st-order high-pass
//!   (the 2 and 1 rad/s of Fig. 5), is turned into the arm frame ψ₃ by the cab's orientation
//!   `R₃₆`, and becomes polar accelerations by `T_CP = diag(1/R, 1, 1)` (eq. 3):
//!   `ψ̈_centr = −a_x/R` (forward is `ψ̇ < 0` with the centre on the pilot's left), `R̈ = a_y`,
//!   `Ḧ = a_z`. Those pass the second high-pass — 1st order on `ψ̈_centr` (the damper: its
//!   integral is `ψ̇ = ψ̈/(s + ω)`), 2nd order on `R̈` and `Ḧ` (springs; position and speed are
//!   the filter's own states, [`crate::filter`]) — and are integrated to drive commands.
//! - **C, coordination channel.** The low-passed force is the sustained force. A share `k_centr`
//!   of its part toward the centre (to the left of a tangential cab, `f_y < 0`) is presented by
//!   centripetal acceleration at `ω_centr = −√(k_centr·(−f_y)/R)`, added to the central yaw rate
//!   (eq. 4); the rest by tilt. `ω_centr` moves toward that value at no more than a centrifugal
//!   acceleration limit (this project's: the square root's slope is unbounded where `f_y`
//!   crosses 0), and tilt covers what it has not reached yet. The specific force the cab should
//!   feel keeps the sustained horizontal components and the magnitude of the simulator's G-load
//!   `G` (below), `|G|² ≈ g² + (ω_centr²·R)²` (eq. 7): `f_S = (f_x, f_y, −√(|G|² − f_x² − f_y²))`.
//! - **A, cab yaw.** `ψ_cab = HP(s)·(−ψ_centr)` with a 2nd-order high-pass (eq. 5): the cab keeps
//!   its heading at the onset, so the first metres are a straight line, then turns tangential.
//! - **D, Jacobian feedback.** The G-load in the arm frame — gravity, the centripetal
//!   acceleration of the whole central yaw rate, the tangential accelerations of `ω̇_centr` and
//!   of Coriolis — felt in cab axes, `f = R₃₆ᵀ·G`, is compared with `f_S`; the tilt error is
//!   `Δ(φ, θ) = J⁺·Δf` with `J = ∂f/∂(φ_cab, θ_cab)` (eq. 8; a rotation can only turn `f`, so
//!   `J` is 3 × 2 and `J⁺` its least-squares inverse), and `K(s)` is a gain: the tilt rate is
//!   `K·Δ(φ, θ)`, limited to the tilt-rate limit (5°/s, 25°/s for G-load cueing, sec. III.A)
//!   and, this project's addition, to a tilt-acceleration limit; roll and pitch stay within
//!   ±[`MAX_TILT_RAD`].
//!   Feeding the computed G-load back is what tilts the cab against the centripetal false cue
//!   of a curved trajectory.
//!
//! The paper gives the structure, the initial high-pass frequencies, the base radius and the
//! tilt-rate limits, not the second-stage frequencies, the low-pass or `K`; the
//! `spherical-desdemona` preset says how those were chosen (to reproduce Fig. 5). The paper's
//! filter cues specific force only ("the paper describes the simulation of specific force
//! only"): aircraft angular rates are not cued, and their error shows in the fidelity report.
//!
//! Output: the cab's position relative to neutral in I, `(−R·sin ψ_centr, R·cos ψ_centr − R_n,
//! H)`, and the Z-Y-X angles of `Rz(ψ_centr)·R₃₆` with yaw unwrapped (it turns without end).
//! The washout's own radius may leave the drive's travel (the envelope
//! keeps the command inside); divisions by it use at least [`MIN_POLAR_RADIUS_M`], so every
//! output stays finite whatever arrives.

use nalgebra::{Matrix2, Vector2, Vector3};

use crate::condition::{SoftLimit, condition_specific_force};
use crate::config::SphericalConfig;
use crate::dof::Dof6;
use crate::filter::{FirstOrder, SecondOrder};
use crate::frames::{STANDARD_GRAVITY, euler_from_matrix, nearest_turn};
use crate::input::VehicleSample;
use crate::platform::centrifuge::{Centrifuge, cab_from_gimbals, z_rotation};
use crate::washout::Washout;

/// The largest cab roll and pitch the washout commands, each, rad (40°): the pose's Z-Y-X pitch
/// then stays below 80°, clear of its singularity, at any cab yaw.
pub const MAX_TILT_RAD: f64 = 40.0 * std::f64::consts::PI / 180.0;

/// Smallest radius the polar transform divides by, m.
pub const MIN_POLAR_RADIUS_M: f64 = 0.5;

/// A determinant of `JᵀJ` below this (m⁴/s⁸; near upright it is about g⁴ ≈ 9e3) leaves the
/// tilt at rest for the step: `f` along a tilt axis, which no tilt can turn.
const SINGULAR_JACOBIAN: f64 = 1e-9;

/// Spherical washout state.
#[derive(Debug, Clone, PartialEq)]
pub struct Spherical {
    force_limit: SoftLimit,
    initial_high_pass: [FirstOrder; 3],
    /// Low-pass of `ψ̈_centr` at the damper's frequency: `ψ̇ = LP/ω`.
    central_yaw_damper: FirstOrder,
    central_yaw_hp_omega: f64,
    radius_spring: SecondOrder,
    heave_spring: SecondOrder,
    /// Fed `−ψ̇_centr`: its high-pass integral is `HP(s)·(−ψ_centr)` (eq. 5).
    cab_yaw_spring: SecondOrder,
    /// Low-pass of the conditioned `f_x`, `f_y`: the sustained force.
    sustained: [SecondOrder; 2],
    k_centr: f64,
    tilt_gain_per_s: f64,
    tilt_rate_limit_rad_s: f64,
    tilt_acceleration_limit_rad_s2: f64,
    centrifugal_acceleration_limit_rad_s2: f64,
    neutral_radius_m: f64,
    central_yaw_rad: f64,
    central_yaw_rate_rad_s: f64,
    /// `ω_centr` of the DFS block (≤ 0: the cab orbits forward) and its rate of change.
    centrifugal_rate_rad_s: f64,
    centrifugal_accel_rad_s2: f64,
    radius_m: f64,
    radius_rate_m_s: f64,
    heave_m: f64,
    /// `[roll, yaw, pitch]` gimbal angles of the cab relative to the arm, rad.
    gimbals_rad: [f64; 3],
    /// `[roll, pitch]` tilt rates of the last step, rad/s.
    tilt_rates_rad_s: [f64; 2],
    /// The pose of the last step (its yaw is the next one's reference).
    previous: Dof6,
}

impl Spherical {
    /// From a validated configuration, at neutral on `centrifuge`.
    pub fn new(config: &SphericalConfig, centrifuge: &Centrifuge) -> Self {
        let t = &config.translational;
        let c = &config.coordination;
        Self {
            force_limit: SoftLimit::new(config.force.scale, config.force.limit),
            initial_high_pass: t.initial_hp_omega.map(FirstOrder::new),
            central_yaw_damper: FirstOrder::new(t.central_yaw_hp_omega),
            central_yaw_hp_omega: t.central_yaw_hp_omega,
            radius_spring: SecondOrder::new(t.radius_hp_omega, t.radius_hp_zeta),
            heave_spring: SecondOrder::new(t.heave_hp_omega, t.heave_hp_zeta),
            cab_yaw_spring: SecondOrder::new(config.cab_yaw.hp_omega, config.cab_yaw.hp_zeta),
            sustained: std::array::from_fn(|_| SecondOrder::new(c.lp_omega, c.lp_zeta)),
            k_centr: c.k_centr,
            tilt_gain_per_s: c.tilt_gain_per_s,
            tilt_rate_limit_rad_s: c.tilt_rate_limit_deg_s.to_radians(),
            tilt_acceleration_limit_rad_s2: c.tilt_acceleration_limit_deg_s2.to_radians(),
            centrifugal_acceleration_limit_rad_s2: c
                .centrifugal_acceleration_limit_deg_s2
                .to_radians(),
            neutral_radius_m: centrifuge.neutral_radius_m,
            central_yaw_rad: 0.0,
            central_yaw_rate_rad_s: 0.0,
            centrifugal_rate_rad_s: 0.0,
            centrifugal_accel_rad_s2: 0.0,
            radius_m: centrifuge.neutral_radius_m,
            radius_rate_m_s: 0.0,
            heave_m: 0.0,
            gimbals_rad: [0.0; 3],
            tilt_rates_rad_s: [0.0; 2],
            previous: [0.0; 6],
        }
    }

    fn polar_radius_m(&self) -> f64 {
        self.radius_m.max(MIN_POLAR_RADIUS_M)
    }

    /// The G-load of the DFS block: gravity and the centripetal acceleration of `ω_centr`
    /// alone, which the onset channel does not present again, in the arm frame (the frame the
    /// cab's tangential heading settles to; turning it by the cab's yaw would close a loop
    /// through the cab-yaw spring that a large G-load destabilises).
    fn dfs_g_load(&self) -> Vector3<f64> {
        let r = self.polar_radius_m();
        Vector3::new(
            0.0,
            -self.centrifugal_rate_rad_s * self.centrifugal_rate_rad_s * r,
            -STANDARD_GRAVITY,
        )
    }

    /// The simulator's whole G-load (the specific force of gravity and of the arm's motion but
    /// the onset channel's own tangential and radial accelerations) in the arm frame: the
    /// centripetal acceleration of the whole central yaw rate, the tangential accelerations of
    /// `ω̇_centr` and of Coriolis `2·Ṙ·ψ̇`, gravity.
    fn g_load_in_arm(&self) -> Vector3<f64> {
        let r = self.polar_radius_m();
        let rate = self.central_yaw_rate_rad_s;
        Vector3::new(
            -r * self.centrifugal_accel_rad_s2 - 2.0 * self.radius_rate_m_s * rate,
            -rate * rate * r,
            -STANDARD_GRAVITY,
        )
    }

    /// The cab's gimbal rotation relative to the arm, `R₃₆`.
    fn cab_in_arm(&self) -> nalgebra::Matrix3<f64> {
        let [roll, yaw, pitch] = self.gimbals_rad;
        cab_from_gimbals(roll, yaw, pitch)
    }

    /// Eq. 7: the sustained specific force the cab should feel, cab axes: the sustained
    /// horizontal force with the magnitude of the simulator's G-load `G` (a rotation cannot
    /// change it). Only a horizontal force beyond `|G|·sin 80°`, which no tilt the clamp allows
    /// could present, is scaled down, so the vertical component stays real; the tilt clamp itself
    /// bounds what the feedback commands.
    fn desired_force(&self, sustained: Vector2<f64>, g_load: &Vector3<f64>) -> Vector3<f64> {
        let g_load_sq = g_load.norm_squared();
        let reachable = g_load_sq.sqrt() * 80f64.to_radians().sin();
        let norm = sustained.norm();
        let horizontal = if norm > reachable {
            sustained * (reachable / norm)
        } else {
            sustained
        };
        Vector3::new(
            horizontal.x,
            horizontal.y,
            -(g_load_sq - horizontal.norm_squared()).sqrt(),
        )
    }

    /// Eq. 8: moves the cab roll and pitch toward `desired` by the Jacobian feedback, at most at
    /// the tilt-rate limit.
    fn tilt_toward(&mut self, desired: &Vector3<f64>, dt_s: f64) {
        let [roll, yaw, pitch] = self.gimbals_rad;
        let g_load = self.g_load_in_arm();
        let after_roll = cab_from_gimbals(roll, 0.0, 0.0).transpose() * g_load;
        let after_yaw_pitch = (z_rotation(yaw) * cab_from_gimbals(0.0, 0.0, pitch)).transpose();
        let felt = after_yaw_pitch * after_roll;
        let d_roll = after_yaw_pitch * -Vector3::x().cross(&after_roll);
        let d_pitch = -Vector3::y().cross(&felt);
        let error = desired - felt;
        let normal = Matrix2::new(
            d_roll.dot(&d_roll),
            d_roll.dot(&d_pitch),
            d_pitch.dot(&d_roll),
            d_pitch.dot(&d_pitch),
        );
        let inverse = if normal.determinant().abs() > SINGULAR_JACOBIAN {
            normal.try_inverse()
        } else {
            None
        };
        let Some(inverse) = inverse else {
            self.tilt_rates_rad_s = [0.0; 2];
            return;
        };
        let correction = inverse * Vector2::new(d_roll.dot(&error), d_pitch.dot(&error));
        let limit = self.tilt_rate_limit_rad_s;
        let change = self.tilt_acceleration_limit_rad_s2 * dt_s;
        for (i, (angle, delta)) in [(0, correction.x), (2, correction.y)]
            .into_iter()
            .enumerate()
        {
            let previous = self.tilt_rates_rad_s[i];
            // max/min rather than clamp, whose bounds must not be NaN (the inputs' bounds keep
            // them finite; this keeps a step from panicking if they ever were not).
            let rate = (self.tilt_gain_per_s * delta)
                .max(-limit)
                .min(limit)
                .max(previous - change)
                .min(previous + change);
            let next = (self.gimbals_rad[angle] + rate * dt_s).clamp(-MAX_TILT_RAD, MAX_TILT_RAD);
            self.tilt_rates_rad_s[i] = (next - self.gimbals_rad[angle]) / dt_s;
            self.gimbals_rad[angle] = next;
        }
    }

    /// The pose of the current state, relative to neutral, yaw unwrapped next to the last one.
    fn pose(&self) -> Dof6 {
        let (s, c) = self.central_yaw_rad.sin_cos();
        let r = self.radius_m;
        let orientation = z_rotation(self.central_yaw_rad) * self.cab_in_arm();
        let [roll, pitch, yaw] = euler_from_matrix(&orientation);
        let yaw = nearest_turn(yaw, self.previous[5]);
        [
            -r * s,
            r * c - self.neutral_radius_m,
            self.heave_m,
            roll,
            pitch,
            yaw,
        ]
    }
}

impl Washout for Spherical {
    fn step(&mut self, sample: &VehicleSample, dt_s: f64) -> Dof6 {
        let force = condition_specific_force(&self.force_limit, &sample.specific_force);

        // B: the onset channel, against the DFS block's G-load of the last step.
        let cab = self.cab_in_arm();
        let demand = force - self.dfs_g_load();
        let high_passed =
            Vector3::from_fn(|i, _| self.initial_high_pass[i].step_high_pass(demand[i], dt_s));
        let in_arm = cab * high_passed;
        let central_yaw_accel = -in_arm.x / self.polar_radius_m();
        let onset_rate = self
            .central_yaw_damper
            .step_low_pass(central_yaw_accel, dt_s)
            / self.central_yaw_hp_omega;
        let radial = self.radius_spring.step(in_arm.y, dt_s);
        self.radius_m = self.neutral_radius_m + radial.high_pass_double_integral;
        self.radius_rate_m_s = radial.high_pass_integral;
        self.heave_m = self
            .heave_spring
            .step(in_arm.z, dt_s)
            .high_pass_double_integral;

        // C: the sustained force, and the centrifugal rate for the share toward the centre.
        let sustained = Vector2::new(
            self.sustained[0].step(force.x, dt_s).low_pass,
            self.sustained[1].step(force.y, dt_s).low_pass,
        );
        let centripetal = self.k_centr * (-sustained.y).max(0.0);
        let change = self.centrifugal_acceleration_limit_rad_s2 * dt_s;
        let centrifugal_rate = (-(centripetal / self.polar_radius_m()).sqrt())
            .max(self.centrifugal_rate_rad_s - change)
            .min(self.centrifugal_rate_rad_s + change);
        self.centrifugal_accel_rad_s2 = (centrifugal_rate - self.centrifugal_rate_rad_s) / dt_s;
        self.centrifugal_rate_rad_s = centrifugal_rate;
        let rate = onset_rate + centrifugal_rate;
        self.central_yaw_rad += 0.5 * (self.central_yaw_rate_rad_s + rate) * dt_s;
        self.central_yaw_rate_rad_s = rate;

        // A: the cab yaw back to tangential (eq. 5).
        self.gimbals_rad[1] = self.cab_yaw_spring.step(-rate, dt_s).high_pass_integral;

        // D: tilt so the G-load is felt as the sustained force (eqs. 7–8).
        let desired = self.desired_force(sustained, &self.g_load_in_arm());
        self.tilt_toward(&desired, dt_s);

        let pose = self.pose();
        self.previous = pose;
        pose
    }
}
