//! Where the washout runs and which DOF it may move (Pouliot, Nahon & Gosselin 1996,
//! sec. 3.2–3.4): the washout location, reduced-DOF platforms (SPH, HPR) and the
//! high-frequency emulator. It wraps any washout, for every platform.
//!
//! - **Location** (sec. 3.2). The washout runs at a point WF, `w` from the motion reference point
//!   (platform axes): the reference point itself ("@CP", the usual convention), the pilot's head
//!   ("@PH") or the centre of gravity ("@CG"). The head is `R_o = h − w` from WF, the same
//!   vector in aircraft and simulator (the paper found any other choice gives spurious
//!   translational cues). The vehicle's specific force at WF follows from the one at the head,
//!   `f_WF = f_head − ω̇ × R_o − ω × (ω × R_o)` (ω̇ the backward difference of the vehicle's body
//!   rates), and the washout's output is the pose of WF, which puts the reference point at
//!   `p = d + (I − Q)·w`.
//! - **Reduced DOF** (sec. 3.3). An SPH moves only the three rotations, an HPR heave, roll and
//!   pitch: the inactive DOF of WF's motion are set to 0 ("the linear displacements are
//!   systematically set to zero and WF will then not be allowed to move").
//! - **HF emulator** (sec. 3.4, eqs. 4–5). The platform rotates about a centre `R_o` behind or
//!   below the pilot's head (the paper's (1.25, 0, 0) for SPH, (0, 0, −1.25) for HPR), which is
//!   then the washout point: `w = h − R_o`, so the lever arm is the real one from the centre of
//!   rotation to the head. The high-frequency acceleration of the translations the platform lacks,
//!   `a = Qᵀ·a_s` in platform axes, loses its component along `R_o` (`a⊥ = a − (a·R̂_o)·R̂_o`,
//!   eq. 4) and becomes the angular acceleration `α = R_o × a⊥ / |R_o|²` (eq. 5, for which
//!   `α × R_o = a⊥` at the head). The paper integrates α twice; this module uses the closed form
//!   of that double integral, the rotation `ρ = R_o × x⊥ / |R_o|²` from the translational channel's
//!   position `x` (platform axes), added to the washout's angles (small-angle). It has no
//!   integrator to drift: the emulated rotation is back to 0
//!   whenever the translational channel is, and bounded by its travel over `|R_o|`.
//!
//! With all DOF active, the washout at the reference point, the pilot's head there too and no
//! emulator, every step is the washout's own output untouched, bit for bit. (With a head offset
//! the vehicle's force is carried from the head to the reference point, which engines before
//! this module did not do.)

use nalgebra::Vector3;

use crate::config::{MotionConfig, WashoutLocation};
use crate::dof::Dof6;
use crate::frames::Attitude;
use crate::input::VehicleSample;

/// The HF emulator: the lever arm and the translations it emulates.
#[derive(Debug, Clone, PartialEq)]
struct HfEmulator {
    lever_arm_m: Vector3<f64>,
    /// Translations it emulates (the inactive ones).
    emulated: [bool; 3],
}

impl HfEmulator {
    /// The emulated rotation for the washout's translational position at WF (fixed frame).
    fn rotation(&self, position_in_fixed: &Vector3<f64>, attitude: &Attitude) -> Vector3<f64> {
        let mut x = *position_in_fixed;
        for (i, emulated) in self.emulated.iter().enumerate() {
            if !emulated {
                x[i] = 0.0;
            }
        }
        let x = attitude.fixed_from_platform().transpose() * x;
        let arm = &self.lever_arm_m;
        let arm_squared = arm.norm_squared();
        let perpendicular = x - arm * (x.dot(arm) / arm_squared);
        arm.cross(&perpendicular) / arm_squared
    }
}

/// The washout location, active DOF and HF emulator of one platform.
#[derive(Debug, Clone, PartialEq)]
pub struct Placement {
    /// `w`: WF from the motion reference point, platform axes, m.
    washout_point_m: Vector3<f64>,
    /// `R_o`: the pilot's head from WF, platform axes, m.
    head_from_washout_point_m: Vector3<f64>,
    active_dofs: [bool; 6],
    hf_emulator: Option<HfEmulator>,
    previous_vehicle_rate: Option<Vector3<f64>>,
    identity: bool,
}

impl Placement {
    /// From a validated configuration and the pilot head (platform axes, m).
    pub fn new(config: &MotionConfig, pilot_head_m: [f64; 3]) -> Self {
        let head = Vector3::from(pilot_head_m);
        let washout_point_m = match (&config.hf_emulator, config.washout_location) {
            // The emulator's centre of rotation is the washout point (validated: the location is
            // then the default).
            (Some(hf), _) => head - Vector3::from(hf.lever_arm_m),
            (None, WashoutLocation::ReferencePoint) => Vector3::zeros(),
            (None, WashoutLocation::PilotHead) => head,
            (None, WashoutLocation::Cg) => Vector3::from(config.cg_m.unwrap_or_default()),
        };
        let hf_emulator = config.hf_emulator.as_ref().map(|hf| HfEmulator {
            lever_arm_m: Vector3::from(hf.lever_arm_m),
            emulated: std::array::from_fn(|i| !config.active_dofs[i]),
        });
        let head_from_washout_point_m = head - washout_point_m;
        let identity = washout_point_m == Vector3::zeros()
            && head_from_washout_point_m == Vector3::zeros()
            && config.active_dofs == [true; 6]
            && hf_emulator.is_none();
        Self {
            washout_point_m,
            head_from_washout_point_m,
            active_dofs: config.active_dofs,
            hf_emulator,
            previous_vehicle_rate: None,
            identity,
        }
    }

    /// The vehicle sample as the washout sees it: the specific force at WF. `dt_s` is the step
    /// since the previous accepted sample (`None` for the first, whose angular acceleration is
    /// taken as 0).
    pub fn vehicle_at_washout_point(
        &mut self,
        sample: &VehicleSample,
        dt_s: Option<f64>,
    ) -> VehicleSample {
        let rate = sample.angular_velocity;
        let previous = self.previous_vehicle_rate.replace(rate);
        if self.head_from_washout_point_m == Vector3::zeros() {
            return *sample;
        }
        let angular_acceleration = match (previous, dt_s) {
            (Some(p), Some(dt)) => (rate - p) / dt,
            _ => Vector3::zeros(),
        };
        let arm = &self.head_from_washout_point_m;
        let lever = angular_acceleration.cross(arm) + rate.cross(&rate.cross(arm));
        VehicleSample {
            specific_force: sample.specific_force - lever,
            ..*sample
        }
    }

    /// The pose of the motion reference point from the washout's pose of WF: inactive DOF
    /// zeroed, the HF emulator's rotation added, and WF's offset carried.
    pub fn reference_pose(&self, at_washout_point: &Dof6) -> Dof6 {
        if self.identity {
            return *at_washout_point;
        }
        let mut m = *at_washout_point;
        if let Some(hf) = &self.hf_emulator {
            let position = Vector3::new(m[0], m[1], m[2]);
            let attitude = Attitude::new(&[m[3], m[4], m[5]]);
            let rotation = hf.rotation(&position, &attitude);
            for i in 0..3 {
                m[3 + i] += rotation[i];
            }
        }
        for (i, active) in self.active_dofs.iter().enumerate() {
            if !active {
                m[i] = 0.0;
            }
        }
        if self.washout_point_m != Vector3::zeros() {
            let q = *Attitude::new(&[m[3], m[4], m[5]]).fixed_from_platform();
            let offset = self.washout_point_m - q * self.washout_point_m;
            for i in 0..3 {
                m[i] += offset[i];
            }
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::HfEmulatorConfig;

    fn motion(active_dofs: [bool; 6], location: WashoutLocation) -> MotionConfig {
        MotionConfig {
            active_dofs,
            washout_location: location,
            cg_m: Some([0.0, 0.0, -1.3]),
            hf_emulator: None,
            lead_compensation: None,
        }
    }

    #[test]
    fn the_default_is_the_washout_untouched() {
        let mut p = Placement::new(&MotionConfig::default(), [0.0; 3]);
        let m = [0.1, -0.2, 0.3, 0.01, 0.02, 0.03];
        assert_eq!(p.reference_pose(&m), m);
        let mut s = VehicleSample::at_rest(0.0);
        s.angular_velocity = Vector3::new(0.3, 0.2, 0.1);
        assert_eq!(p.vehicle_at_washout_point(&s, None), s);
    }

    /// Washout at the pilot's head: a pitch of the washout point with no translation rotates
    /// the cab about the head, so the head stays where it was.
    #[test]
    fn at_the_pilot_head_the_cab_rotates_about_the_head() {
        let head = [-0.02, -0.465, -1.783];
        let p = Placement::new(&motion([true; 6], WashoutLocation::PilotHead), head);
        let theta = 0.2;
        let r = p.reference_pose(&[0.0, 0.0, 0.0, 0.0, theta, 0.0]);
        let attitude = Attitude::new(&[0.0, theta, 0.0]);
        let head = Vector3::from(head);
        let head_now = Vector3::new(r[0], r[1], r[2]) + attitude.fixed_from_platform() * head;
        assert!((head_now - head).norm() < 1e-15, "head moved to {head_now}");
    }

    /// The specific force at the washout point: in a steady yaw at 0.5 rad/s, a head 1.783 m above
    /// and 0.465 m left of the centroid feels the extra centripetal `ω × (ω × R_o)`, which the
    /// centroid does not: `f_WF = f_head + ω²·(R_o,x, R_o,y, 0)`.
    #[test]
    fn the_vehicle_force_is_carried_from_the_head_to_the_washout_point() {
        let head = [-0.02, -0.465, -1.783];
        let mut p = Placement::new(&motion([true; 6], WashoutLocation::ReferencePoint), head);
        let mut s = VehicleSample::at_rest(0.0);
        s.angular_velocity = Vector3::new(0.0, 0.0, 0.5);
        p.vehicle_at_washout_point(&s, None);
        let at_centroid = p.vehicle_at_washout_point(&s, Some(0.01));
        let expected = s.specific_force + Vector3::new(0.25 * head[0], 0.25 * head[1], 0.0);
        assert!((at_centroid.specific_force - expected).norm() < 1e-15);
    }

    /// An SPH keeps the washout point still: only rotations pass.
    #[test]
    fn an_sph_zeroes_the_translations() {
        let p = Placement::new(
            &motion(
                [false, false, false, true, true, true],
                WashoutLocation::ReferencePoint,
            ),
            [0.0; 3],
        );
        let r = p.reference_pose(&[0.1, -0.2, 0.3, 0.01, 0.02, 0.03]);
        assert_eq!(r, [0.0, 0.0, 0.0, 0.01, 0.02, 0.03]);
    }

    /// Eqs. 4–5 in closed form: a sway `y` the SPH cannot make, with the lever arm
    /// `R_o = (1.25, 0, 0)`, becomes the yaw `y/1.25`, which moves the head (1.25 m ahead of the
    /// centre) sideways by `y` for small angles; a surge along `R_o` is dropped. The rotation is
    /// about the emulator's centre: the washout point is the head minus the lever arm, so the
    /// head's displacement by the rotation alone is `Q·R_o − R_o`. And when the channel is back
    /// at 0, so is the emulated rotation.
    #[test]
    fn the_hf_emulator_turns_a_missing_translation_into_a_rotation_about_its_centre() {
        let head = [-0.02, -0.465, -1.783];
        let mut config = motion(
            [false, false, false, true, true, true],
            WashoutLocation::ReferencePoint,
        );
        config.hf_emulator = Some(HfEmulatorConfig {
            lever_arm_m: [1.25, 0.0, 0.0],
        });
        let p = Placement::new(&config, head);
        let r = p.reference_pose(&[0.05, 0.01, 0.0, 0.0, 0.0, 0.0]);
        assert!((r[5] - 0.01 / 1.25).abs() < 1e-15, "yaw {}", r[5]);
        assert!(r[3].abs() < 1e-15 && r[4].abs() < 1e-15, "surge dropped");
        let q = *Attitude::new(&[0.0, 0.0, r[5]]).fixed_from_platform();
        let head = Vector3::from(head);
        let centre = head - Vector3::new(1.25, 0.0, 0.0);
        let head_now = Vector3::new(r[0], r[1], r[2]) + q * head;
        let expected = centre + q * Vector3::new(1.25, 0.0, 0.0);
        assert!(
            (head_now - expected).norm() < 1e-12,
            "rotation about the centre"
        );
        assert!(
            (head_now.y - head.y - 0.01).abs() < 1e-4,
            "head moved sideways by y"
        );
        let back = p.reference_pose(&[0.0; 6]);
        assert!(back[3..].iter().all(|a| a.abs() < 1e-15), "{back:?}");
    }
}
