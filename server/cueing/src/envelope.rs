//! The safety envelope: the last word on every command (DESIGN.md §4, step 4).
//!
//! Per DOF the command is a trajectory of constant acceleration between samples that never
//! leaves `|p| ≤ p_max`, `|v| ≤ v_max`, `|a| ≤ a_max`, and never enters the region from which the
//! DOF could not stop before its position limit — the braking boundary of Schmidt & Conrad 1970,
//! sec. 2.4, Fig. 2.4 (boundary 1): moving toward a limit, `v² ≤ 2·a_max·(p_max − |p|)`.
//!
//! While the washout's desired trajectory satisfies all of that, the envelope passes it through
//! unchanged (the command *is* the washout output, and the reported acceleration is the average
//! over the step, `(v_d − v_prev)/dt`). When it does not, the DOF is *governed*: its acceleration
//! is a critically damped tracking law toward the desired trajectory (clamped into the limits),
//! cut to the interval that keeps speed, braking boundary and position satisfied after the step,
//! and integrated exactly. Once the desired trajectory is feasible again and the command is within
//! `REJOIN_FRACTION` of the position limit from it, the DOF rejoins pass-through.
//!
//! The platform's own feasibility comes last: if the actuators cannot reach the pose (hexapod
//! legs out of stroke), the whole pose — with its velocity and acceleration — is scaled toward
//! neutral by the largest factor that is feasible (bisection; neutral is feasible by
//! construction), and every DOF is governed from there. Scaling by a factor in [0, 1] keeps every
//! per-DOF limit, so the final command is inside the whole envelope.

use crate::dof::Dof6;
use crate::frames::Attitude;
use crate::platform::stewart::LegLengths;
use crate::platform::{Limits, Platform};
use crate::washout::DesiredMotion;

/// Bit flags of what the envelope limited in one step: bit `Dof::index()` per DOF, and
/// [`LimitFlags::ACTUATOR_STROKE`] when the pose was pulled toward neutral.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LimitFlags(pub u8);

impl LimitFlags {
    /// The pose was scaled toward neutral to keep the actuators in stroke.
    pub const ACTUATOR_STROKE: u8 = 1 << 6;

    /// True when nothing was limited.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// True when bit `bit` is set.
    pub fn contains(self, bit: u8) -> bool {
        self.0 & bit != 0
    }
}

/// A DOF rejoins pass-through when within this fraction of its position limit from the desired
/// position (0.065 mm on a ±0.65 m surge axis): the step it makes then is far below what a
/// servo resolves.
const REJOIN_FRACTION: f64 = 1e-4;

/// Bisection steps when pulling an infeasible pose toward neutral: 2⁻⁴⁰ of the pose.
const SCALE_BISECTION_STEPS: u32 = 40;

/// One step's command from the envelope.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Enveloped {
    /// Pose relative to neutral (m, rad).
    pub pose: Dof6,
    /// Its rate (m/s, rad/s).
    pub velocity: Dof6,
    /// Its acceleration over the step (m/s², rad/s²).
    pub acceleration: Dof6,
    /// Actuator lengths for the pose, m.
    pub actuators_m: LegLengths,
    /// The pose's orientation, with its trigonometry done once for kinematics and cues.
    pub attitude: Attitude,
    /// What was limited.
    pub flags: LimitFlags,
}

#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct DofState {
    position: f64,
    velocity: f64,
    /// Desired velocity of the previous step (for the acceleration feed-forward).
    desired_velocity: f64,
    governed: bool,
}

/// Envelope state for one platform.
#[derive(Debug, Clone, PartialEq)]
pub struct Envelope {
    limits: Limits,
    /// Natural frequency of the governed tracking law per DOF, rad/s: `2·√(a_max/p_max)`, fast
    /// enough to rejoin within about a second, slow enough not to chatter on the bounds.
    tracking_rad_s: Dof6,
    dofs: [DofState; 6],
}

impl Envelope {
    /// At neutral, at rest.
    pub fn new(limits: Limits) -> Self {
        let tracking_rad_s =
            std::array::from_fn(|i| 2.0 * (limits.acceleration[i] / limits.position[i]).sqrt());
        Self {
            limits,
            tracking_rad_s,
            dofs: [DofState::default(); 6],
        }
    }

    /// Limits the desired motion over a step of `dt_s` (> 0) and checks it against the platform.
    pub fn step(&mut self, desired: &DesiredMotion, dt_s: f64, platform: &Platform) -> Enveloped {
        let mut out = Enveloped {
            pose: [0.0; 6],
            velocity: [0.0; 6],
            acceleration: [0.0; 6],
            actuators_m: [0.0; 6],
            attitude: Attitude::neutral(),
            flags: LimitFlags::default(),
        };
        for i in 0..6 {
            let bounds = DofBounds {
                position: self.limits.position[i],
                velocity: self.limits.velocity[i],
                acceleration: self.limits.acceleration[i],
            };
            let state = &mut self.dofs[i];
            let (acceleration, limited) = step_dof(
                state,
                &bounds,
                self.tracking_rad_s[i],
                desired.position[i],
                desired.velocity[i],
                dt_s,
            );
            if limited {
                out.flags.0 |= 1 << i;
            }
            out.pose[i] = state.position;
            out.velocity[i] = state.velocity;
            out.acceleration[i] = acceleration;
        }
        out.attitude = Attitude::new(&[out.pose[3], out.pose[4], out.pose[5]]);
        out.actuators_m = platform.kinematics.actuators_at(&out.pose, &out.attitude);
        if !platform.kinematics.is_feasible(&out.actuators_m) {
            let scale = largest_feasible_scale(platform, &out.pose);
            for i in 0..6 {
                out.pose[i] *= scale;
                out.velocity[i] *= scale;
                out.acceleration[i] *= scale;
                let state = &mut self.dofs[i];
                state.position = out.pose[i];
                state.velocity = out.velocity[i];
                state.governed = true;
            }
            out.attitude = Attitude::new(&[out.pose[3], out.pose[4], out.pose[5]]);
            out.actuators_m = platform.kinematics.actuators_at(&out.pose, &out.attitude);
            out.flags.0 |= LimitFlags::ACTUATOR_STROKE;
        }
        out
    }
}

/// Can a DOF at `p` moving at `v` stop inside `±p_max` braking at `a_max`?
fn can_stop(p: f64, v: f64, p_max: f64, a_max: f64) -> bool {
    let stop = p + v * v.abs() / (2.0 * a_max);
    (-p_max..=p_max).contains(&stop)
}

/// Largest velocity after a step of `dt` from `(p, v)` that keeps `p + v²/(2a) ≤ p_max` (the
/// braking boundary on the positive side, with `p` advanced by the trapezoid of the step).
fn max_velocity_after_step(p: f64, v: f64, p_max: f64, a_max: f64, dt: f64) -> f64 {
    // x²/(2a) + x·dt/2 + (p + v·dt/2 − p_max) ≤ 0, largest root.
    let c = p + v * dt / 2.0 - p_max;
    let discriminant = dt * dt / 4.0 - 2.0 * c / a_max;
    if discriminant >= 0.0 {
        let root = a_max * (-dt / 2.0 + discriminant.sqrt());
        if root >= 0.0 {
            return root;
        }
    }
    // Must already move away from the limit: only the position bound constrains.
    (2.0 * (p_max - p) / dt - v).min(0.0)
}

/// Symmetric limits of one DOF.
#[derive(Debug, Clone, Copy)]
struct DofBounds {
    position: f64,
    velocity: f64,
    acceleration: f64,
}

/// One DOF over one step of `dt` toward the desired `(p_d, v_d)`; returns the acceleration over
/// the step and whether the DOF was limited.
fn step_dof(
    state: &mut DofState,
    b: &DofBounds,
    omega: f64,
    p_d: f64,
    v_d: f64,
    dt: f64,
) -> (f64, bool) {
    let (p, v) = (state.position, state.velocity);
    let pass_acceleration = (v_d - v) / dt;
    let feasible = p_d.abs() <= b.position
        && v_d.abs() <= b.velocity
        && pass_acceleration.abs() <= b.acceleration
        && can_stop(p_d, v_d, b.position, b.acceleration);
    let desired_acceleration = (v_d - state.desired_velocity) / dt;
    state.desired_velocity = v_d;
    let close = (p - p_d).abs() <= REJOIN_FRACTION * b.position;
    if feasible && (!state.governed || close) {
        state.position = p_d;
        state.velocity = v_d;
        state.governed = false;
        return (pass_acceleration, false);
    }

    // Governed: critically damped tracking of the desired trajectory, inside the limits.
    let target_p = p_d.clamp(-b.position, b.position);
    let target_v = v_d.clamp(-b.velocity, b.velocity);
    let tracking =
        desired_acceleration + omega * omega * (target_p - p) + 2.0 * omega * (target_v - v);
    let v_upper = max_velocity_after_step(p, v, b.position, b.acceleration, dt).min(b.velocity);
    let v_lower =
        (-max_velocity_after_step(-p, -v, b.position, b.acceleration, dt)).max(-b.velocity);
    let a_upper = ((v_upper - v) / dt).min(b.acceleration);
    let a_lower = ((v_lower - v) / dt).max(-b.acceleration);
    let a = if a_lower <= a_upper {
        tracking.clamp(a_lower, a_upper)
    } else {
        // No acceleration satisfies every bound (only reachable from a state the scaling toward
        // neutral produced): brake toward rest as hard as allowed.
        (-v / dt).clamp(-b.acceleration, b.acceleration)
    };
    let v_next = (v + a * dt).clamp(-b.velocity, b.velocity);
    state.position = (p + v * dt + 0.5 * a * dt * dt).clamp(-b.position, b.position);
    state.velocity = v_next;
    state.governed = true;
    (a, true)
}

fn largest_feasible_scale(platform: &Platform, pose: &Dof6) -> f64 {
    let (mut feasible, mut infeasible) = (0.0_f64, 1.0_f64);
    for _ in 0..SCALE_BISECTION_STEPS {
        let mid = 0.5 * (feasible + infeasible);
        let scaled: Dof6 = std::array::from_fn(|i| pose[i] * mid);
        if platform
            .kinematics
            .is_feasible(&platform.kinematics.actuators(&scaled))
        {
            feasible = mid;
        } else {
            infeasible = mid;
        }
    }
    feasible
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PlatformConfig;
    use crate::presets::{PresetKind, find};

    fn utias() -> Platform {
        let text = find(PresetKind::Platform, "stewart-utias")
            .expect("preset")
            .toml;
        Platform::new(&PlatformConfig::from_toml(text).expect("valid"))
    }

    fn desired_surge(position: f64, velocity: f64) -> DesiredMotion {
        let mut d = DesiredMotion::default();
        d.position[0] = position;
        d.velocity[0] = velocity;
        d
    }

    #[test]
    fn a_feasible_trajectory_passes_through_unchanged() {
        let platform = utias();
        let mut envelope = Envelope::new(platform.limits);
        let dt = 0.01;
        for k in 1..=300 {
            let t = f64::from(k) * dt;
            let d = desired_surge(0.2 * (1.0 - t.cos()), 0.2 * t.sin());
            let out = envelope.step(&d, dt, &platform);
            assert_eq!(out.pose[0], d.position[0]);
            assert_eq!(out.velocity[0], d.velocity[0]);
            assert!(out.flags.is_empty(), "t={t}");
        }
    }

    #[test]
    fn a_desired_excursion_past_the_limit_brakes_inside_the_boundary_and_rejoins() {
        let platform = utias();
        let (p_max, v_max, a_max) = (
            platform.limits.position[0],
            platform.limits.velocity[0],
            platform.limits.acceleration[0],
        );
        let mut envelope = Envelope::new(platform.limits);
        let dt = 0.005;
        let mut reached = 0.0_f64;
        for k in 1..=2000 {
            // Desired: ramp out at 0.6 m/s to 2 m (far past 0.65 m), hold, then back to 0.1 m.
            let t = f64::from(k) * dt;
            let (p_d, v_d) = if t < 2.0 / 0.6 {
                (0.6 * t, 0.6)
            } else if t < 6.0 {
                (2.0, 0.0)
            } else {
                (0.1, 0.0)
            };
            let out = envelope.step(&desired_surge(p_d, v_d), dt, &platform);
            let (p, v, a) = (out.pose[0], out.velocity[0], out.acceleration[0]);
            assert!(
                p.abs() <= p_max && v.abs() <= v_max && a.abs() <= a_max,
                "t={t}: {p} {v} {a}"
            );
            // Schmidt & Conrad Fig. 2.4 boundary: it can always stop before the limit.
            assert!(
                p + v * v.abs() / (2.0 * a_max) <= p_max * (1.0 + 1e-12),
                "t={t}: p={p} v={v}"
            );
            reached = reached.max(p);
            if t > 9.0 {
                assert!(out.flags.is_empty(), "rejoined pass-through by t={t}");
                assert_eq!(p, 0.1);
            }
        }
        assert!(reached > 0.99 * p_max, "used the travel: {reached}");
    }

    #[test]
    fn an_infeasible_combination_is_pulled_toward_neutral_into_stroke() {
        let platform = utias();
        let mut envelope = Envelope::new(platform.limits);
        // Every DOF at 99 % of its limit at once: inside each per-DOF limit, beyond the legs.
        let target: Dof6 = std::array::from_fn(|i| 0.99 * platform.limits.position[i]);
        let mut last = None;
        for _ in 0..4000 {
            let d = DesiredMotion {
                position: target,
                velocity: [0.0; 6],
            };
            let out = envelope.step(&d, 0.005, &platform);
            assert!(
                platform.kinematics.is_feasible(&out.actuators_m),
                "{:?}",
                out.actuators_m
            );
            last = Some(out);
        }
        let last = last.expect("ran");
        assert!(last.flags.contains(LimitFlags::ACTUATOR_STROKE));
        assert!(
            last.pose
                .iter()
                .zip(&target)
                .all(|(p, t)| p.abs() < t.abs()),
            "{:?}",
            last.pose
        );
    }
}
