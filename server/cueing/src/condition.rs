//! Input conditioning (step 2 of the pipeline, see the crate docs): scaling and soft limiting.
//!
//! Specific force is conditioned as its deviation from 1 g, `f − f_ref` with
//! `f_ref = (0, 0, −g)`, so scaling never removes gravity: a scale of 0.5 halves a 0.3 g
//! longitudinal push, not the pilot's weight. Each scaled component passes a soft limit
//! `L·tanh(k·x/L)`: slope `k` (the scale) near zero, smoothly saturating at `±L`, with no corner
//! for the filters to ring on. Angular rates are conditioned the same way about zero.

use nalgebra::Vector3;

use crate::frames::specific_force_at_rest;

/// Per-axis scale and soft limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftLimit {
    scale: [f64; 3],
    limit: [f64; 3],
}

impl SoftLimit {
    /// `scale ≥ 0`, `limit > 0` per axis (validated by the config).
    pub fn new(scale: [f64; 3], limit: [f64; 3]) -> Self {
        Self { scale, limit }
    }

    /// `L·tanh(k·x/L)` per axis.
    pub fn apply(&self, x: &Vector3<f64>) -> Vector3<f64> {
        Vector3::from_fn(|i, _| self.limit[i] * (self.scale[i] * x[i] / self.limit[i]).tanh())
    }
}

/// Conditions specific force: the soft-limited, scaled deviation from 1 g, added back to 1 g.
pub fn condition_specific_force(limit: &SoftLimit, specific_force: &Vector3<f64>) -> Vector3<f64> {
    let reference = specific_force_at_rest();
    reference + limit.apply(&(specific_force - reference))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frames::STANDARD_GRAVITY;

    #[test]
    fn scaling_keeps_gravity() {
        let limit = SoftLimit::new([0.5; 3], [5.0; 3]);
        let at_rest = condition_specific_force(&limit, &specific_force_at_rest());
        assert_eq!(at_rest, specific_force_at_rest());
        // A 2 m/s² push at scale 0.5: ≈ 1 m/s², with gravity untouched.
        let pushed = condition_specific_force(&limit, &Vector3::new(2.0, 0.0, -STANDARD_GRAVITY));
        assert!((pushed.x - 5.0 * (0.2f64).tanh()).abs() < 1e-15);
        assert!((pushed.z + STANDARD_GRAVITY).abs() < 1e-15);
    }

    #[test]
    fn soft_limit_is_linear_near_zero_and_bounded() {
        let limit = SoftLimit::new([1.0; 3], [2.0; 3]);
        let small = limit.apply(&Vector3::new(1e-4, -1e-4, 0.0));
        assert!((small.x - 1e-4).abs() < 1e-12 && (small.y + 1e-4).abs() < 1e-12);
        let huge = limit.apply(&Vector3::new(1e300, -1e300, 50.0));
        assert_eq!(huge.x, 2.0);
        assert_eq!(huge.y, -2.0);
        assert!(huge.z <= 2.0);
    }
}
