//! One limited coordinate of the envelope, judged on its positions alone.
//!
//! A servo sees a sequence of positions `p_k` at times `t_k`; what it is asked to do is what their
//! differences say. With `h_k = t_k − t_(k−1)` the step and `w_k = (p_k − p_(k−1))/h_k` the
//! velocity of the segment ending at `t_k`, the acceleration at `t_(k−1)` is the second divided
//! difference `a = 2·(w_k − w_(k−1))/(h_(k−1) + h_k)` — by the mean value theorem for divided
//! differences, no motion with `|p̈| ≤ a_max` passes through three points for which `|a| > a_max`,
//! and none with `|ṗ| ≤ v_max` through two for which `|w| > v_max`. So the axis chooses each new
//! segment velocity inside
//!
//! - `|w'| ≤ v_max`,
//! - `|w' − w| ≤ a_max·(h + h')/2`,
//! - and the braking boundary (Schmidt & Conrad 1970, sec. 2.4, Fig. 2.4, in discrete form): from
//!   the new point it must still be able to stop inside its travel, whatever steps come next.
//!
//! The braking boundary: braking at `a_max` from `(p, w)` after a step `h` makes each later
//! segment's velocity the value at its midpoint of `u(t) = |w| − a_max·(t − m)`, `m` the midpoint
//! of the last segment (the second-difference bound met exactly), and 0 once that crosses 0.
//! Each segment then travels no more than `u` integrates to over it (the midpoint rule under-counts
//! a convex function), so the whole stop travels at most `s(w, h) = (|w| − a_max·h/2)⁺²/(2·a_max)`,
//! for *any* later steps: the condition is `p + sign(w)·s(w, h) ∈ [lo, hi]`. It is monotone in
//! `w'`, so with `p' = p + w'·h'` it bounds `w'` by the approach speed
//! `√(2·a_max·room) − a_max·h'/2` (or `room/h'` when `room < a_max·h'²/2`), `room` the travel
//! left. Braking keeps the condition (it is exactly the travel `u` integrates to), so the interval
//! is never empty: by induction from rest at neutral, every command can stop.
//!
//! Inside the interval the axis tracks its target (the washout's output) with the same law: the
//! gap between where it is and where the target is closes at no more than the approach speed for
//! half the acceleration limit ([`TRACKING_SHARE`]), so it never overshoots, and once the gap is
//! small enough to close in one step it lands on the target exactly. On the target the step *is*
//! the target's own (pass-through, bit for bit). Rejoining after a limit is the same law, so the
//! positions stay as smooth as the limits say whichever way the axis came back.

use crate::platform::CoordinateLimits;

/// The share of the acceleration limit the axis spends closing a gap to its target; the rest is
/// left for the target's own motion.
pub const TRACKING_SHARE: f64 = 0.5;

/// Travel kept back from each end by the braking boundary, m or rad. Each step re-derives the
/// velocity from rounded positions, so the braking invariant drifts by about an ulp of the
/// position per step (1e-13 m, seen over the 20,000 steps a full-stroke brake takes at 0.1 ms):
/// unchecked, it reached the end of the travel and emptied the allowed interval. 10 nm covers
/// braking at 0.1 ms steps for far longer than any preset takes to stop.
pub const BRAKING_MARGIN: f64 = 1e-8;

/// A candidate step: the position at its end and the segment's velocity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Move {
    /// Position at the end of the step.
    pub position: f64,
    /// `(position − current position)/h`.
    pub velocity: f64,
}

/// What a committed step did: the segment's velocity and the second difference it made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Committed {
    /// Velocity of the new segment.
    pub velocity: f64,
    /// Second divided difference at the previous point.
    pub acceleration: f64,
}

/// One coordinate's state: the last point, the last segment, and the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    limits: CoordinateLimits,
    position: f64,
    /// Velocity of the last segment.
    velocity: f64,
    /// Duration of the last segment; `None` at rest since the start, when the first step is
    /// judged against a rest segment as long as itself.
    step_s: Option<f64>,
    /// Where the target was at the last point (by the same whole turns as `position` for an
    /// endless axis).
    desired: f64,
    /// The target's velocity over its last step (for coasting).
    desired_velocity: f64,
}

impl Axis {
    /// At neutral, at rest, on target.
    pub fn new(limits: CoordinateLimits) -> Self {
        Self {
            limits,
            position: limits.neutral,
            velocity: 0.0,
            step_s: None,
            desired: limits.neutral,
            desired_velocity: 0.0,
        }
    }

    /// The last point.
    pub fn position(&self) -> f64 {
        self.position
    }

    /// The target extrapolated by its last velocity over `h` (where it would be had it kept on).
    pub fn coasting_target(&self, h: f64) -> f64 {
        self.desired + self.desired_velocity * h
    }

    /// Neutral, by whole turns nearest to where the axis is for one that turns without end: the
    /// neutral plus a whole number of turns, so that once the axis is there the target is where
    /// it is, bit for bit (parking ends).
    pub fn neutral_target(&self) -> f64 {
        let l = &self.limits;
        if l.is_endless() {
            let turns = ((self.position - l.neutral) / std::f64::consts::TAU).round();
            l.neutral + turns * std::f64::consts::TAU
        } else {
            l.neutral
        }
    }

    /// At neutral (by whole turns for an endless axis) and at rest.
    pub fn is_at_neutral(&self) -> bool {
        self.position == self.neutral_target() && self.velocity == 0.0
    }

    /// The interval of segment velocities allowed for a step of `h` (module docs).
    fn allowed(&self, h: f64) -> (f64, f64) {
        let l = &self.limits;
        let change = l.acceleration * 0.5 * (self.step_s.unwrap_or(h) + h);
        let upper = l.velocity.min(self.velocity + change).min(approach_speed(
            l.hi - BRAKING_MARGIN - self.position,
            l.acceleration,
            h,
        ));
        let lower = (-l.velocity)
            .max(self.velocity - change)
            .max(-approach_speed(
                self.position - l.lo - BRAKING_MARGIN,
                l.acceleration,
                h,
            ));
        (lower, upper)
    }

    /// The step that brakes as hard as allowed, stopping when it can.
    pub fn braking(&self, h: f64) -> Move {
        let change = self.limits.acceleration * 0.5 * (self.step_s.unwrap_or(h) + h);
        let speed = (self.velocity.abs() - change).max(0.0);
        self.moving_at(speed.copysign(self.velocity), h)
    }

    /// The step at segment velocity `w`.
    pub fn moving_at(&self, velocity: f64, h: f64) -> Move {
        Move {
            position: (self.position + velocity * h).clamp(self.limits.lo, self.limits.hi),
            velocity,
        }
    }

    /// The step of `h` toward a target that will be at `desired` at its end, inside the limits;
    /// and whether the limits or a gap to the target shaped it.
    pub fn track(&self, desired: f64, h: f64) -> (Move, bool) {
        let gap = self.position - self.desired;
        let share = TRACKING_SHARE * self.limits.acceleration;
        let lands = gap.abs() <= 0.5 * share * h * h;
        let closing = if lands {
            gap.abs() / h
        } else {
            approach_speed(gap.abs(), share, h)
        };
        let wanted = (desired - self.desired) / h - closing.copysign(gap);
        let (lower, upper) = self.allowed(h);
        if lower > upper {
            // Only rounding at the braking boundary can get here: brake.
            return (self.braking(h), true);
        }
        let velocity = wanted.clamp(lower, upper);
        if velocity == wanted && lands {
            let position = desired.clamp(self.limits.lo, self.limits.hi);
            return (
                Move {
                    position,
                    velocity: (position - self.position) / h,
                },
                position != desired,
            );
        }
        (self.moving_at(velocity, h), true)
    }

    /// How far braking from a step `m` of `h` could still move the axis, signed by its direction:
    /// `sign(w)·s(w, h)` of the module docs.
    pub fn braking_travel(&self, m: &Move, h: f64) -> f64 {
        let a = self.limits.acceleration;
        let speed = (m.velocity.abs() - 0.5 * a * h).max(0.0);
        (speed * speed / (2.0 * a)).copysign(m.velocity)
    }

    /// Takes the step `m` of `h` with the target at `desired`. An axis that turns without end is
    /// then moved back by whole turns, target too, to within half a turn of 0: its differences
    /// keep the precision of a small angle however many turns it has made.
    pub fn commit(&mut self, m: &Move, desired: f64, h: f64) -> Committed {
        let velocity = (m.position - self.position) / h;
        let acceleration = (velocity - self.velocity) / (0.5 * (self.step_s.unwrap_or(h) + h));
        self.desired_velocity = (desired - self.desired) / h;
        self.desired = desired;
        self.position = m.position;
        self.velocity = velocity;
        self.step_s = Some(h);
        if self.limits.is_endless() && self.position.abs() > std::f64::consts::PI {
            let turns = std::f64::consts::TAU * (self.position / std::f64::consts::TAU).round();
            self.position -= turns;
            self.desired -= turns;
        }
        Committed {
            velocity,
            acceleration,
        }
    }

    /// Roughly how long the axis still needs to reach `target` from where it is (gap at the top
    /// speed, plus stopping from its speed), s: to rank the axes when they share what the legs
    /// allow.
    pub fn time_to_target_s(&self, target: f64) -> f64 {
        let l = &self.limits;
        (target - self.position).abs() / l.velocity + self.velocity.abs() / l.acceleration
    }

    /// An upper bound on how long parking at steps of `h` takes from any state the envelope
    /// allows, s: braking from the top speed (`v/a`), then the farthest approach to neutral (the
    /// farther end of the travel, half a turn for an endless axis) at the top speed with the
    /// tracking law's braking (`d/v + v/α`, or `2·√(d/α)` when the top speed is not reached, `α`
    /// the tracking share of the acceleration), and two steps to land and stop.
    pub fn parking_bound_s(&self, h: f64) -> f64 {
        let l = &self.limits;
        let distance = if l.is_endless() {
            std::f64::consts::PI
        } else {
            (l.hi - l.neutral).max(l.neutral - l.lo)
        };
        let alpha = TRACKING_SHARE * l.acceleration;
        let approach = if distance >= l.velocity * l.velocity / alpha {
            distance / l.velocity + l.velocity / alpha
        } else {
            2.0 * (distance / alpha).sqrt()
        };
        l.velocity / l.acceleration + approach + 2.0 * h
    }

    /// Use of the limits by the last step: `[position, velocity, acceleration]` as fractions of
    /// each limit (position from neutral toward the end it moves to; 0 for an endless axis).
    pub fn use_of_limits(&self, acceleration: f64) -> [f64; 3] {
        let l = &self.limits;
        let from_neutral = self.position - l.neutral;
        let position = if l.is_endless() {
            0.0
        } else if from_neutral >= 0.0 {
            from_neutral / (l.hi - l.neutral)
        } else {
            -from_neutral / (l.neutral - l.lo)
        };
        [
            position,
            self.velocity.abs() / l.velocity,
            acceleration.abs() / l.acceleration,
        ]
    }
}

/// The largest segment velocity toward an end `room` away that can still stop there braking at
/// `a`, for a step of `h` (module docs).
fn approach_speed(room: f64, a: f64, h: f64) -> f64 {
    if room >= 0.5 * a * h * h {
        (2.0 * a * room).sqrt() - 0.5 * a * h
    } else {
        room / h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: CoordinateLimits = CoordinateLimits {
        lo: -0.5,
        hi: 0.5,
        neutral: 0.0,
        velocity: 0.8,
        acceleration: 10.0,
    };

    /// Positions and times of a run toward `desired(t)` at steps `steps`.
    fn run(desired: impl Fn(f64) -> f64, steps: &[f64]) -> Vec<(f64, f64, bool)> {
        let mut axis = Axis::new(LIMITS);
        let mut t = 0.0;
        let mut out = vec![(0.0, 0.0, false)];
        for &h in steps {
            t += h;
            let d = desired(t);
            let (m, limited) = axis.track(d, h);
            axis.commit(&m, d, h);
            out.push((t, m.position, limited));
        }
        out
    }

    /// The divided differences of a run, checked against the limits from outside: positions,
    /// segment velocities and second differences (starting from rest).
    fn assert_inside(points: &[(f64, f64, bool)]) {
        let (mut w_prev, mut h_prev) = (0.0, None);
        for pair in points.windows(2) {
            let ((t0, p0, _), (t1, p1, _)) = (pair[0], pair[1]);
            let h = t1 - t0;
            let w = (p1 - p0) / h;
            let a = 2.0 * (w - w_prev) / (h_prev.unwrap_or(h) + h);
            assert!(p1.abs() <= LIMITS.hi + 1e-12, "t={t1}: p={p1}");
            assert!(w.abs() <= LIMITS.velocity * (1.0 + 1e-9), "t={t1}: w={w}");
            assert!(
                a.abs() <= LIMITS.acceleration * (1.0 + 1e-9),
                "t={t1}: a={a}"
            );
            (w_prev, h_prev) = (w, Some(h));
        }
    }

    #[test]
    fn a_feasible_target_passes_through_bit_for_bit() {
        let desired = |t: f64| 0.2 * (1.0 - t.cos());
        let points = run(desired, &[0.01; 300]);
        for (t, p, limited) in &points[1..] {
            assert_eq!(*p, desired(*t), "t={t}");
            assert!(!limited, "t={t}");
        }
    }

    /// A target that jumps far past the travel and back: the axis brakes at its end, then
    /// returns and lands on the target exactly, at regular and at irregular steps, every
    /// difference inside the limits.
    #[test]
    fn jumps_are_followed_inside_the_limits_and_rejoined() {
        let desired = |t: f64| if (1.0..3.0).contains(&t) { 2.0 } else { 0.1 };
        let mut next = crate::platform::test_uniform(5);
        let irregular: Vec<f64> = (0..800).map(|_| 0.0075 + 0.009 * next()).collect();
        for steps in [vec![0.005; 1200], irregular, vec![0.1; 60]] {
            let points = run(desired, &steps);
            assert_inside(&points);
            let reached = points.iter().map(|p| p.1).fold(0.0, f64::max);
            assert!(reached > 0.99 * LIMITS.hi, "used the travel: {reached}");
            let (t, p, limited) = *points.last().expect("points");
            assert!(t > 5.5 && p == 0.1 && !limited, "rejoined by t={t}: {p}");
        }
    }

    /// Braking from the boundary, at any later steps: positions stay inside the travel.
    #[test]
    fn braking_stops_inside_the_travel_whatever_the_steps() {
        let mut next = crate::platform::test_uniform(9);
        for _ in 0..2000 {
            let mut axis = Axis::new(LIMITS);
            // Drive toward the end as fast as allowed, then brake with random steps.
            let h0 = 0.0002 + 0.1 * (next() + 0.5);
            for _ in 0..40 {
                let (m, _) = axis.track(100.0, h0);
                axis.commit(&m, 100.0, h0);
            }
            for _ in 0..400 {
                let h = 0.0002 + 0.1 * (next() + 0.5);
                let m = axis.braking(h);
                // Unclamped: where the braking velocity itself takes the axis.
                let reached = axis.position() + m.velocity * h;
                assert!(
                    reached <= LIMITS.hi * (1.0 + 1e-12),
                    "{reached} after a step {h}"
                );
                axis.commit(&m, 100.0, h);
            }
            assert_eq!(axis.velocity, 0.0, "stopped");
        }
    }

    /// An axis that turns without end parks to the neutral nearest by whole turns, and ends
    /// there: wound any number of turns, the target is a fixed point once reached, and the axis
    /// is kept within half a turn of 0.
    #[test]
    fn an_endless_axis_parks_by_whole_turns_and_ends() {
        let endless = CoordinateLimits {
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
            neutral: 0.0,
            velocity: 2.7,
            acceleration: 1.6,
        };
        for turns in [-21.0, -5.0, 1.0, 6.0, 20.0, 1000.0] {
            let mut axis = Axis::new(endless);
            axis.position = turns * std::f64::consts::TAU + 0.4;
            axis.desired = axis.position;
            let h = 0.01;
            let mut steps = 0;
            while !axis.is_at_neutral() {
                steps += 1;
                assert!(
                    steps < 1000,
                    "{turns} turns: never parked, at {}",
                    axis.position
                );
                let target = axis.neutral_target();
                let (m, _) = axis.track(target, h);
                axis.commit(&m, target, h);
            }
            // The nearest whole turn (the 0.4 rad back), kept within half a turn of 0.
            assert_eq!(axis.position, 0.0, "{turns}: at {}", axis.position);
            assert!(steps < 200, "{turns}: took {steps} steps for 0.4 rad");
        }
    }

    /// Braking the whole stroke at 0.1 ms and 0.2 ms steps (the Ames generator's x drive: ±2.743
    /// m, 4.298 m/s, 2.134 m/s²): the rounding of thousands of steps does not creep past the end
    /// of the travel, so the second differences stay inside the limit all the way (it broke it by
    /// 0.7 % at the stop without the margin).
    #[test]
    fn a_full_stroke_brake_at_the_finest_steps_stays_inside() {
        let drive = CoordinateLimits {
            lo: -2.743,
            hi: 2.743,
            neutral: 0.0,
            velocity: 4.298,
            acceleration: 2.134,
        };
        for h in [1e-4, 2e-4] {
            let mut axis = Axis::new(drive);
            let (mut w_prev, mut worst) = (0.0_f64, 0.0_f64);
            for _ in 0..(6.0 / h) as u32 {
                let before = axis.position;
                let (m, _) = axis.track(1e3, h);
                axis.commit(&m, 1e3, h);
                let w = (axis.position - before) / h;
                worst = worst.max((w - w_prev).abs() / h / drive.acceleration);
                w_prev = w;
                assert!(axis.position <= drive.hi, "{h}: {}", axis.position);
            }
            assert!(
                worst <= 1.0 + 1e-6,
                "{h}: second difference {worst} of the limit"
            );
            assert!(
                axis.position > drive.hi - 1e-6,
                "{h}: reached the end: {}",
                axis.position
            );
        }
    }
}
