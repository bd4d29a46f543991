//! Frames and Euler-angle kinematics (Schmidt & Conrad 1970, sec. 2.2–2.3).
//!
//! Orientation is roll φ, pitch θ, yaw ψ in the Z-Y-X sequence: `R_IS = Rz(ψ)·Ry(θ)·Rx(φ)` maps
//! platform-frame vectors into the fixed frame I (x forward, y right, z down). Specific force felt
//! on the platform is `f_S = R_ISᵀ·(a_I − g_I)` with `g_I = (0, 0, +g)`.

use nalgebra::{Matrix3, Vector3};

/// Standard gravity, m/s².
pub const STANDARD_GRAVITY: f64 = 9.806_65;

/// Gravity in the fixed frame I (z down), m/s².
pub fn gravity_in_fixed() -> Vector3<f64> {
    Vector3::new(0.0, 0.0, STANDARD_GRAVITY)
}

/// Specific force at rest, level: `(0, 0, −g)`, m/s². The "1 g" reference of conditioning.
pub fn specific_force_at_rest() -> Vector3<f64> {
    -gravity_in_fixed()
}

/// An orientation `[roll, pitch, yaw]` (rad) with its sines, cosines and rotation matrix
/// computed once, for the several transforms one step needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attitude {
    sin: [f64; 3],
    cos: [f64; 3],
    fixed_from_platform: Matrix3<f64>,
}

impl Attitude {
    /// The orientation with Euler angles `[roll, pitch, yaw]`, rad.
    pub fn new(euler_rad: &[f64; 3]) -> Self {
        let [(sf, cf), (st, ct), (sp, cp)] = euler_rad.map(f64::sin_cos);
        let fixed_from_platform = Matrix3::new(
            cp * ct,
            cp * st * sf - sp * cf,
            cp * st * cf + sp * sf,
            sp * ct,
            sp * st * sf + cp * cf,
            sp * st * cf - cp * sf,
            -st,
            ct * sf,
            ct * cf,
        );
        Self {
            sin: [sf, st, sp],
            cos: [cf, ct, cp],
            fixed_from_platform,
        }
    }

    /// The sines and the cosines of `[roll, pitch, yaw]`.
    pub fn sin_cos(&self) -> ([f64; 3], [f64; 3]) {
        (self.sin, self.cos)
    }

    /// The neutral orientation.
    pub fn neutral() -> Self {
        Self::new(&[0.0; 3])
    }

    /// `R_IS = Rz(ψ)·Ry(θ)·Rx(φ)`: platform-frame vectors into the fixed frame I.
    pub fn fixed_from_platform(&self) -> &Matrix3<f64> {
        &self.fixed_from_platform
    }

    /// Euler-angle rates `[φ̇, θ̇, ψ̇]` from body rates `ω = (p, q, r)`:
    /// `φ̇ = p + (q·sφ + r·cφ)·tθ`, `θ̇ = q·cφ − r·sφ`, `ψ̇ = (q·sφ + r·cφ)/cθ`.
    ///
    /// Singular at θ = ±90°; platform pitch limits are far inside that (config refuses ≥ 90°).
    pub fn euler_rates_from_body_rates(&self, body_rad_s: &Vector3<f64>) -> [f64; 3] {
        let ([sf, st, _], [cf, ct, _]) = (self.sin, self.cos);
        let (p, q, r) = (body_rad_s.x, body_rad_s.y, body_rad_s.z);
        let qr = q * sf + r * cf;
        [p + qr * st / ct, q * cf - r * sf, qr / ct]
    }

    /// Body rates `ω = (p, q, r)` from Euler-angle rates: the inverse of
    /// [`Attitude::euler_rates_from_body_rates`], regular everywhere.
    pub fn body_rates_from_euler_rates(&self, euler_rates_rad_s: &[f64; 3]) -> Vector3<f64> {
        let ([sf, st, _], [cf, ct, _]) = (self.sin, self.cos);
        let [dphi, dtheta, dpsi] = *euler_rates_rad_s;
        Vector3::new(
            dphi - dpsi * st,
            dtheta * cf + dpsi * sf * ct,
            -dtheta * sf + dpsi * cf * ct,
        )
    }
}

/// Body rates `ω = (p, q, r)` from Euler-angle rates at roll `roll_rad` and pitch `pitch_rad`
/// (the yaw does not enter): [`Attitude::body_rates_from_euler_rates`] without building the
/// whole attitude.
pub fn body_rates_at(roll_rad: f64, pitch_rad: f64, euler_rates_rad_s: &[f64; 3]) -> Vector3<f64> {
    let ((sf, cf), (st, ct)) = (roll_rad.sin_cos(), pitch_rad.sin_cos());
    let [dphi, dtheta, dpsi] = *euler_rates_rad_s;
    Vector3::new(
        dphi - dpsi * st,
        dtheta * cf + dpsi * sf * ct,
        -dtheta * sf + dpsi * cf * ct,
    )
}

/// The Z-Y-X angles `[roll, pitch, yaw]` of a rotation matrix `R_IS` (pitch in [−90°, 90°],
/// roll and yaw in (−π, π]); at pitch ±90° (gimbal lock) any split of roll and yaw is right.
pub fn euler_from_matrix(r: &Matrix3<f64>) -> [f64; 3] {
    [
        r[(2, 1)].atan2(r[(2, 2)]),
        (-r[(2, 0)]).clamp(-1.0, 1.0).asin(),
        r[(1, 0)].atan2(r[(0, 0)]),
    ]
}

/// `angle` moved by whole turns to within half a turn of `reference`: an angle that turns
/// without end, kept continuous from one step to the next. An angle already that close comes back
/// unchanged, bit for bit.
pub fn nearest_turn(angle_rad: f64, reference_rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if (angle_rad - reference_rad).abs() <= PI {
        return angle_rad;
    }
    reference_rad + (angle_rad - reference_rad + PI).rem_euclid(TAU) - PI
}

/// `angle` in (−π, π]; unchanged, bit for bit, when it already is.
pub fn wrapped(angle_rad: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if angle_rad > -PI && angle_rad <= PI {
        return angle_rad;
    }
    let turned = (angle_rad + PI).rem_euclid(TAU) - PI;
    if turned == -PI { PI } else { turned }
}

/// A rotation about axis 0 (x), 1 (y) or 2 (z) by `angle` rad.
pub(crate) fn axis_rotation(axis: usize, angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    match axis {
        0 => Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c),
        1 => Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c),
        _ => Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotation_is_z_y_x_product() {
        let e = [0.3, -0.2, 1.1];
        let expected = axis_rotation(2, e[2]) * axis_rotation(1, e[1]) * axis_rotation(0, e[0]);
        assert!(
            (Attitude::new(&e).fixed_from_platform() - expected)
                .abs()
                .max()
                < 1e-15
        );
    }

    #[test]
    fn tilt_gives_the_design_signs() {
        // The signs of the module docs: f_x = g·sinθ (pitch up), f_y = −g·sinφ·cosθ.
        let (phi, theta) = (0.1, 0.2);
        let f = Attitude::new(&[phi, theta, 0.4])
            .fixed_from_platform()
            .transpose()
            * (-gravity_in_fixed());
        assert!((f.x - STANDARD_GRAVITY * theta.sin()).abs() < 1e-12);
        assert!((f.y + STANDARD_GRAVITY * phi.sin() * theta.cos()).abs() < 1e-12);
    }

    #[test]
    fn euler_angles_rebuild_the_matrix_and_turns_stay_continuous() {
        for e in [[0.3, -0.2, 1.1], [-2.9, 1.2, -3.0], [3.1, -0.01, 2.5]] {
            let back = euler_from_matrix(Attitude::new(&e).fixed_from_platform());
            for (b, a) in back.iter().zip(&e) {
                assert!((b - a).abs() < 1e-12, "{back:?} vs {e:?}");
            }
        }
        let pi = std::f64::consts::PI;
        assert!((nearest_turn(-3.1, 3.0) - (2.0 * pi - 3.1)).abs() < 1e-15);
        assert!((nearest_turn(0.5, 13.0) - (0.5 + 4.0 * pi)).abs() < 1e-12);
        assert_eq!(wrapped(pi), pi, "π stays π, (−π, π]");
        assert_eq!(wrapped(-pi), pi);
        assert_eq!(
            wrapped(-1.3089969389957472),
            -1.3089969389957472,
            "in range: untouched"
        );
        assert!((wrapped(7.0) - (7.0 - 2.0 * pi)).abs() < 1e-15);
    }

    #[test]
    fn euler_rate_transforms_are_inverse() {
        let e = [0.3, -0.4, 2.0];
        let w = Vector3::new(0.2, -0.1, 0.5);
        let attitude = Attitude::new(&e);
        let rates = attitude.euler_rates_from_body_rates(&w);
        assert!(
            (attitude.body_rates_from_euler_rates(&rates) - w)
                .abs()
                .max()
                < 1e-15
        );
    }
}
