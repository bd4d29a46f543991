//! Continuous-time 1st- and 2nd-order filters, discretised exactly for the actual step.
//!
//! Each step holds the newest input constant over the interval that ends at its sample
//! (zero-order hold on `(t_{k-1}, t_k]`) and advances the state with the exact solution of the
//! continuous system for that interval, `x_k = Φ(dt)·x_{k-1} + Γ(dt)·u_k`. The coefficients are
//! recomputed only when `dt` changes by more than [`SAME_STEP`] (relative), so a regular stream
//! costs one multiply-add per state, and an irregular one stays exact. The
//! tolerance absorbs the last-bit jitter of steps computed as differences of time stamps
//! (`0.0150 − 0.0100` is not exactly `0.0100 − 0.0050` in binary); reusing coefficients for a step
//! that differs by 1e-9 shifts the filter's time base by at most that fraction and keeps its fixed
//! point, since Φ and Γ remain a consistent pair.
//!
//! [`SecondOrder`] realises `ω²/(s² + 2ζωs + ω²)` in controllable canonical form whose two states
//! are the *double integral* and the *integral* of the high-pass output `s²/(s² + 2ζωs + ω²)`.
//! A translational washout channel reads position and velocity straight from those states instead
//! of integrating the high-passed acceleration numerically: the exact discretisation has the
//! continuous system's fixed point, so a constant input `u` settles at position `u/ω²` with zero
//! velocity and stays there — no velocity bias, no position drift (Schmidt & Conrad 1970, sec.
//! 3.1: steady position `K·f/ω²`). The high-pass and low-pass outputs are the Machado & Góes
//! eqs. 4–5.

/// Steps within this relative difference share coefficients (see the module docs).
pub const SAME_STEP: f64 = 1e-9;

fn same_step(cached_s: f64, dt_s: f64) -> bool {
    (cached_s - dt_s).abs() <= SAME_STEP * dt_s
}

/// Coefficients of a 1st-order section for one `dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FirstOrderCoefficients {
    dt_s: f64,
    /// e^(−ω·dt)
    decay: f64,
}

/// `ω/(s + ω)` (low-pass) and `s/(s + ω)` (high-pass) sharing one state.
#[derive(Debug, Clone, PartialEq)]
pub struct FirstOrder {
    cutoff_rad_s: f64,
    low: f64,
    cache: FirstOrderCoefficients,
}

impl FirstOrder {
    /// A filter with break frequency `cutoff_rad_s` (> 0), at rest.
    pub fn new(cutoff_rad_s: f64) -> Self {
        Self {
            cutoff_rad_s,
            low: 0.0,
            cache: FirstOrderCoefficients {
                dt_s: 0.0,
                decay: 1.0,
            },
        }
    }

    /// Advances by `dt_s` with input `u` held over the interval; returns the high-pass output.
    pub fn step_high_pass(&mut self, u: f64, dt_s: f64) -> f64 {
        u - self.step_low_pass(u, dt_s)
    }

    /// Advances by `dt_s` with input `u` held over the interval; returns the low-pass output.
    pub fn step_low_pass(&mut self, u: f64, dt_s: f64) -> f64 {
        if !same_step(self.cache.dt_s, dt_s) {
            self.cache = FirstOrderCoefficients {
                dt_s,
                decay: (-self.cutoff_rad_s * dt_s).exp(),
            };
        }
        // low ← u + (low − u)·e^(−ω·dt): the exact response to a held input.
        self.low = u + (self.low - u) * self.cache.decay;
        self.low
    }

    /// The low-pass state.
    pub fn low_pass(&self) -> f64 {
        self.low
    }
}

/// Coefficients of a 2nd-order section for one `dt`: `x ← Φ·x + Γ·u`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SecondOrderCoefficients {
    dt_s: f64,
    phi: [[f64; 2]; 2],
    gamma: [f64; 2],
}

/// Outputs of one [`SecondOrder`] step, all at the end of the interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondOrderOutput {
    /// `ω²/(s² + 2ζωs + ω²)·u`
    pub low_pass: f64,
    /// `s²/(s² + 2ζωs + ω²)·u`
    pub high_pass: f64,
    /// `s/(s² + 2ζωs + ω²)·u`: the integral of the high-pass output.
    pub high_pass_integral: f64,
    /// `1/(s² + 2ζωs + ω²)·u`: the double integral of the high-pass output.
    pub high_pass_double_integral: f64,
}

/// A 2nd-order section with natural frequency ω and damping ζ (any ζ ≥ 0: under-, critically or
/// over-damped).
#[derive(Debug, Clone, PartialEq)]
pub struct SecondOrder {
    omega_rad_s: f64,
    zeta: f64,
    /// [double integral of the high-pass output, its derivative]
    state: [f64; 2],
    cache: SecondOrderCoefficients,
}

impl SecondOrder {
    /// A section with natural frequency `omega_rad_s` (> 0) and damping `zeta` (≥ 0), at rest.
    pub fn new(omega_rad_s: f64, zeta: f64) -> Self {
        Self {
            omega_rad_s,
            zeta,
            state: [0.0; 2],
            cache: SecondOrderCoefficients {
                dt_s: 0.0,
                phi: [[1.0, 0.0], [0.0, 1.0]],
                gamma: [0.0; 2],
            },
        }
    }

    /// Gives the section a new natural frequency and damping, keeping its two states (the
    /// double integral and the integral of the high-pass output: a washout's position and
    /// velocity stay where they are). The next step computes its coefficients afresh.
    pub fn retune(&mut self, omega_rad_s: f64, zeta: f64) {
        if (omega_rad_s, zeta) != (self.omega_rad_s, self.zeta) {
            self.omega_rad_s = omega_rad_s;
            self.zeta = zeta;
            self.cache.dt_s = 0.0;
        }
    }

    /// Advances by `dt_s` with input `u` held over the interval.
    pub fn step(&mut self, u: f64, dt_s: f64) -> SecondOrderOutput {
        if !same_step(self.cache.dt_s, dt_s) {
            self.cache = self.coefficients(dt_s);
        }
        let [[p11, p12], [p21, p22]] = self.cache.phi;
        let [x1, x2] = self.state;
        self.state = [
            p11 * x1 + p12 * x2 + self.cache.gamma[0] * u,
            p21 * x1 + p22 * x2 + self.cache.gamma[1] * u,
        ];
        self.output(u)
    }

    /// The outputs for input `u` at the current state, without advancing.
    pub fn output(&self, u: f64) -> SecondOrderOutput {
        let w2 = self.omega_rad_s * self.omega_rad_s;
        let [x1, x2] = self.state;
        SecondOrderOutput {
            low_pass: w2 * x1,
            high_pass: u - 2.0 * self.zeta * self.omega_rad_s * x2 - w2 * x1,
            high_pass_integral: x2,
            high_pass_double_integral: x1,
        }
    }

    /// Exact ZOH discretisation of `ẋ1 = x2, ẋ2 = u − ω²·x1 − 2ζω·x2`.
    ///
    /// `Φ = e^(A·dt) = e^(σ·dt)·[(c − σ·S)·I + S·A]` with `σ = −ζω`, `q² = σ² − ω²`,
    /// `c = cosh(q·dt)` and `S = sinh(q·dt)/q` (their circular forms when q² < 0, and the limits
    /// when q → 0, so ζ = 1 is exact). With `B = [0, 1]ᵀ`, `Γ = A⁻¹(Φ − I)·B` reduces to
    /// `Γ = [(1 − Φ22 − 2ζω·Φ12)/ω², Φ12]`.
    fn coefficients(&self, dt_s: f64) -> SecondOrderCoefficients {
        let w = self.omega_rad_s;
        let sigma = -self.zeta * w;
        let q2 = sigma * sigma - w * w;
        let (c, s_over_q) = hyperbolic_pair(q2, dt_s);
        let e = (sigma * dt_s).exp();
        // A = [[0, 1], [−ω², 2σ]]
        let diag = c - sigma * s_over_q;
        let phi = [
            [e * diag, e * s_over_q],
            [e * s_over_q * (-w * w), e * (diag + s_over_q * 2.0 * sigma)],
        ];
        let gamma = [
            (1.0 - phi[1][1] + 2.0 * sigma * phi[0][1]) / (w * w),
            phi[0][1],
        ];
        SecondOrderCoefficients { dt_s, phi, gamma }
    }
}

/// `(cosh(q·t), sinh(q·t)/q)` for `q = √q2`, continued to `(cos, sin/|q|)` for `q2 < 0` and to
/// `(1, t)` at `q2 = 0`, without cancellation near zero.
fn hyperbolic_pair(q2: f64, t: f64) -> (f64, f64) {
    let x2 = q2 * t * t; // (q·t)², signed
    if x2.abs() < 1e-6 {
        // Taylor series: cosh x = 1 + x²/2 + x⁴/24, sinh(x)/x = 1 + x²/6 + x⁴/120; error < 1e-20.
        (
            1.0 + x2 / 2.0 + x2 * x2 / 24.0,
            t * (1.0 + x2 / 6.0 + x2 * x2 / 120.0),
        )
    } else if q2 > 0.0 {
        let q = q2.sqrt();
        ((q * t).cosh(), (q * t).sinh() / q)
    } else {
        let q = (-q2).sqrt();
        ((q * t).cos(), (q * t).sin() / q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Analytic unit-step responses of `1/(s² + 2ζωs + ω²)` (position) and its derivative.
    fn step_position(omega: f64, zeta: f64, t: f64) -> (f64, f64) {
        let w2 = omega * omega;
        if (zeta - 1.0).abs() < 1e-12 {
            let e = (-omega * t).exp();
            ((1.0 - e * (1.0 + omega * t)) / w2, t * e)
        } else if zeta < 1.0 {
            let wd = omega * (1.0 - zeta * zeta).sqrt();
            let e = (-zeta * omega * t).exp();
            let pos = (1.0 - e * ((wd * t).cos() + zeta * omega / wd * (wd * t).sin())) / w2;
            (pos, e * (wd * t).sin() / wd)
        } else {
            let r = omega * (zeta * zeta - 1.0).sqrt();
            let (s1, s2) = (-zeta * omega + r, -zeta * omega - r);
            let pos = (1.0 + (s2 * (s1 * t).exp() - s1 * (s2 * t).exp()) / (s1 - s2)) / w2;
            (pos, ((s1 * t).exp() - (s2 * t).exp()) / (s1 - s2))
        }
    }

    /// The discretisation is exact for a held input, so the only error is rounding: 1e-12
    /// absolute (the responses are O(1/ω²) ≈ 0.1) over a few thousand steps.
    const EXACT: f64 = 1e-12;

    #[test]
    fn second_order_step_matches_analytic_for_all_damping_regimes() {
        for &(omega, zeta) in &[
            (2.95, 1.0),
            (2.45, 0.9),
            (1.0, 0.3),
            (7.05, 1.6),
            (3.0, 1.0 + 1e-9),
        ] {
            let mut f = SecondOrder::new(omega, zeta);
            let mut t = 0.0;
            for _ in 0..2000 {
                let out = f.step(1.0, 0.005);
                t += 0.005;
                let (pos, vel) = step_position(omega, zeta, t);
                assert!(
                    (out.high_pass_double_integral - pos).abs() < EXACT,
                    "ω={omega} ζ={zeta} t={t}"
                );
                assert!(
                    (out.high_pass_integral - vel).abs() < EXACT,
                    "ω={omega} ζ={zeta} t={t}"
                );
            }
        }
    }

    #[test]
    fn second_order_is_exact_for_irregular_steps() {
        let (omega, zeta) = (2.95, 0.7);
        let mut f = SecondOrder::new(omega, zeta);
        let mut t = 0.0;
        // A deterministic irregular sequence between 1 ms and 40 ms.
        for k in 0..3000u32 {
            let dt = 0.001 + 0.039 * f64::from((k * 7919) % 97) / 96.0;
            let out = f.step(2.0, dt);
            t += dt;
            let (pos, vel) = step_position(omega, zeta, t);
            assert!(
                (out.high_pass_double_integral - 2.0 * pos).abs() < EXACT * 2.0,
                "t={t}"
            );
            assert!(
                (out.high_pass_integral - 2.0 * vel).abs() < EXACT * 2.0,
                "t={t}"
            );
            // High-pass output is the second derivative of the double integral: u − 2ζω·v − ω²·p.
            let hp = 2.0
                - 2.0 * zeta * omega * out.high_pass_integral
                - omega * omega * out.high_pass_double_integral;
            assert!((out.high_pass - hp).abs() < 1e-12);
        }
    }

    #[test]
    fn held_input_settles_exactly_at_k_over_omega_squared_and_stays() {
        let (omega, k_f) = (2.95, 3.0);
        let expected = k_f / (omega * omega);
        let mut f = SecondOrder::new(omega, 1.0);
        let run = |f: &mut SecondOrder, steps: u32| {
            let mut position = 0.0;
            for _ in 0..steps {
                position = f.step(k_f, 0.005).high_pass_double_integral;
            }
            position
        };
        let at_500_s = run(&mut f, 100_000);
        let at_1000_s = run(&mut f, 100_000);
        // Settled to the rounding of the fixed point (a few ulp of 0.34 m) ...
        assert!(
            (at_500_s - expected).abs() < 1e-14,
            "{at_500_s} vs {expected}"
        );
        // ... and not moving at all for the next 500 s: no velocity bias accumulates.
        assert_eq!(at_1000_s, at_500_s, "position drifted");
        let velocity = f.output(k_f).high_pass_integral;
        assert!(velocity.abs() < 1e-14, "velocity {velocity}");
    }

    #[test]
    fn second_order_frequency_response_matches_transfer_function() {
        // Drive with a unit sine sampled at 200 Hz and compare the steady amplitudes with
        // |H_lp(jw)| = ω²/D and |H_hp(jw)| = w²/D, D = √((ω²−w²)² + (2ζωw)²). The held input
        // advances the signal by dt/2 (phase only) and, through the high-pass's direct
        // feed-through, adds up to |u'|·dt/2 = w·dt/2 at the sample instants; the low-pass has
        // no feed-through. Tolerances: 1e-3 relative, plus w·dt/2 absolute on the high-pass.
        let (omega, zeta, dt) = (2.06, 0.9, 0.005);
        for &w in &[0.5, 2.0, 8.0] {
            let mut f = SecondOrder::new(omega, zeta);
            let (mut peak_low, mut peak_high): (f64, f64) = (0.0, 0.0);
            let steps = (60.0 / dt) as usize;
            for k in 1..=steps {
                let t = k as f64 * dt;
                let out = f.step((w * t).sin(), dt);
                if t > 40.0 {
                    peak_low = peak_low.max(out.low_pass.abs());
                    peak_high = peak_high.max(out.high_pass.abs());
                }
            }
            let d = ((omega * omega - w * w).powi(2) + (2.0 * zeta * omega * w).powi(2)).sqrt();
            let (low, high) = (omega * omega / d, w * w / d);
            assert!(
                (peak_low - low).abs() < 1e-3 * low,
                "w={w}: low {peak_low} vs {low}"
            );
            assert!(
                (peak_high - high).abs() < 1e-3 * high + w * dt / 2.0,
                "w={w}: high {peak_high} vs {high}"
            );
        }
    }

    #[test]
    fn frequency_response_holds_for_irregular_steps() {
        // Steps jittering between 2 and 8 ms (a simulator on a busy host). The low-pass has no
        // feed-through, so its amplitude stays within 2e-3 of |H(jw)| whatever the step.
        let (omega, zeta, w) = (2.95, 1.0, 3.0);
        let mut f = SecondOrder::new(omega, zeta);
        let mut lp = FirstOrder::new(omega);
        let (mut t, mut peak2, mut peak1): (f64, f64, f64) = (0.0, 0.0, 0.0);
        let mut k = 0u32;
        while t < 60.0 {
            let dt = 0.002 + 0.006 * f64::from((k * 7919) % 101) / 100.0;
            t += dt;
            k += 1;
            let u = (w * t).sin();
            let second = f.step(u, dt).low_pass;
            let first = lp.step_low_pass(u, dt);
            if t > 40.0 {
                peak2 = peak2.max(second.abs());
                peak1 = peak1.max(first.abs());
            }
        }
        let d = ((omega * omega - w * w).powi(2) + (2.0 * zeta * omega * w).powi(2)).sqrt();
        let (expected2, expected1) = (omega * omega / d, omega / (omega * omega + w * w).sqrt());
        assert!(
            (peak2 - expected2).abs() < 2e-3 * expected2,
            "2nd order: {peak2} vs {expected2}"
        );
        assert!(
            (peak1 - expected1).abs() < 2e-3 * expected1,
            "1st order: {peak1} vs {expected1}"
        );
    }

    #[test]
    fn first_order_step_and_irregular_steps_are_exact() {
        let cutoff = 0.8;
        let mut f = FirstOrder::new(cutoff);
        let mut t = 0.0;
        for k in 0..500u32 {
            let dt = 0.002 + 0.02 * f64::from(k % 5);
            let hp = f.step_high_pass(1.0, dt);
            t += dt;
            assert!((hp - (-cutoff * t).exp()).abs() < 1e-13, "t={t}");
            assert!((f.low_pass() - (1.0 - (-cutoff * t).exp())).abs() < 1e-13);
        }
    }

    #[test]
    fn first_order_frequency_response_matches_transfer_function() {
        let (cutoff, dt, w) = (2.0, 0.005, 2.0);
        let mut f = FirstOrder::new(cutoff);
        let mut peak: f64 = 0.0;
        for k in 1..=12_000 {
            let t = f64::from(k) * dt;
            let lp = f.step_low_pass((w * t).sin(), dt);
            if t > 30.0 {
                peak = peak.max(lp.abs());
            }
        }
        let expected = cutoff / (cutoff * cutoff + w * w).sqrt();
        assert!(
            (peak - expected).abs() < 2e-3 * expected,
            "{peak} vs {expected}"
        );
    }
}
