//! The vestibular models of Machado & Góes (eqs. 1–2, Tables 2–3, after Gong et al. 2015): what
//! the pilot *perceives* of a cue, for the fidelity report's perceived-cue errors.
//!
//! - Semicircular canals, per rotation axis: `ω̂/ω = p1·p2·s² / ((p1·s + 1)(p2·s + 1)(p3·s + 1))`
//!   (eq. 1; Table 2: p1 = 6.1, 5.3, 10.2 s for roll, pitch, yaw; p2 = 30 s; p3 = 0.1 s). Unity
//!   gain between about 0.2 and 10 rad/s; a sustained rotation fades from perception.
//! - Otoliths, per specific-force axis: `f̂/f = K·(τ1·s + 1) / ((τ2·s + 1)(τ3·s + 1))` (eq. 2;
//!   Table 3: τ1 = 13.2 s, τ2 = 5.33 s, τ3 = 0.66 s, K = 0.4).
//!
//! Both are linear, so the perceived error is the model applied to the cue error
//! (simulated − vehicle), which needs no initial condition for gravity. The transfer functions
//! are realised as cascades of 1st-order sections from [`crate::filter`], each discretised exactly
//! for the actual step: the canal as high-pass(1/p1)·high-pass(1/p2)·low-pass(1/p3), the otolith
//! as `K·[r + (1 − r)·low-pass(1/τ2)]·low-pass(1/τ3)` with `r = τ1/τ2`.

use crate::filter::FirstOrder;

/// Table 2: `p1` per rotation axis `[roll, pitch, yaw]`, s.
pub const CANAL_P1_S: [f64; 3] = [6.1, 5.3, 10.2];
/// Table 2: `p2`, s (all axes).
pub const CANAL_P2_S: f64 = 30.0;
/// Table 2: `p3`, s (all axes).
pub const CANAL_P3_S: f64 = 0.1;
/// Table 3: `[τ1, τ2, τ3]`, s (all axes).
pub const OTOLITH_TAU_S: [f64; 3] = [13.2, 5.33, 0.66];
/// Table 3: `K` (all axes).
pub const OTOLITH_GAIN: f64 = 0.4;

/// Eq. 1 for one axis. Its states are the low-pass states of its three sections `c₁, c₂, c₃`:
/// `ċ₁ = (u − c₁)/p₁`, `ċ₂ = (u − c₁ − c₂)/p₂`, `ċ₃ = (u − c₁ − c₂ − c₃)/p₃`, output `c₃` (the
/// model-predictive washout predicts with exactly these).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Canal {
    high_pass: [FirstOrder; 2],
    low_pass: FirstOrder,
}

impl Canal {
    pub(crate) fn new(p1_s: f64) -> Self {
        Self {
            high_pass: [
                FirstOrder::new(p1_s.recip()),
                FirstOrder::new(CANAL_P2_S.recip()),
            ],
            low_pass: FirstOrder::new(CANAL_P3_S.recip()),
        }
    }

    pub(crate) fn step(&mut self, rate: f64, dt_s: f64) -> f64 {
        let u = self.high_pass[0].step_high_pass(rate, dt_s);
        let u = self.high_pass[1].step_high_pass(u, dt_s);
        self.low_pass.step_low_pass(u, dt_s)
    }

    /// `[c₁, c₂, c₃]`.
    pub(crate) fn states(&self) -> [f64; 3] {
        [
            self.high_pass[0].low_pass(),
            self.high_pass[1].low_pass(),
            self.low_pass.low_pass(),
        ]
    }
}

/// Eq. 2 for one axis. Its states are `s₁` (the lag) and `s₂` (the low-pass):
/// `ṡ₁ = (u − s₁)/τ₂`, `ṡ₂ = (r·u + (1 − r)·s₁ − s₂)/τ₃`, `r = τ₁/τ₂`, output `K·s₂`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Otolith {
    lag: FirstOrder,
    low_pass: FirstOrder,
}

impl Otolith {
    pub(crate) fn new() -> Self {
        Self {
            lag: FirstOrder::new(OTOLITH_TAU_S[1].recip()),
            low_pass: FirstOrder::new(OTOLITH_TAU_S[2].recip()),
        }
    }

    pub(crate) fn step(&mut self, force: f64, dt_s: f64) -> f64 {
        // (τ1·s + 1)/(τ2·s + 1) = r + (1 − r)/(τ2·s + 1), r = τ1/τ2.
        let r = OTOLITH_TAU_S[0] / OTOLITH_TAU_S[1];
        let lead_lag = r * force + (1.0 - r) * self.lag.step_low_pass(force, dt_s);
        OTOLITH_GAIN * self.low_pass.step_low_pass(lead_lag, dt_s)
    }

    /// `[s₁, s₂]`.
    pub(crate) fn states(&self) -> [f64; 2] {
        [self.lag.low_pass(), self.low_pass.low_pass()]
    }
}

/// The six perception channels `[fx, fy, fz, p, q, r]`: otoliths for the forces, canals for the
/// rates.
#[derive(Debug, Clone, PartialEq)]
pub struct VestibularModel {
    otoliths: [Otolith; 3],
    canals: [Canal; 3],
}

impl Default for VestibularModel {
    fn default() -> Self {
        Self::new()
    }
}

impl VestibularModel {
    /// At rest (no perceived signal).
    pub fn new() -> Self {
        Self {
            otoliths: std::array::from_fn(|_| Otolith::new()),
            canals: std::array::from_fn(|i| Canal::new(CANAL_P1_S[i])),
        }
    }

    /// Advances by `dt_s` with `cues` (m/s², rad/s) held over the step; returns what is perceived.
    pub fn step(&mut self, cues: &[f64; 6], dt_s: f64) -> [f64; 6] {
        std::array::from_fn(|k| {
            if k < 3 {
                self.otoliths[k].step(cues[k], dt_s)
            } else {
                self.canals[k - 3].step(cues[k], dt_s)
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Step response of `c·Π(τ_n·s + 1)/(s·Π(s + a_i))` by residues, for distinct poles `a_i`:
    /// `numerator(s)` evaluated at each pole.
    fn step_response(t: f64, poles: &[f64], numerator: impl Fn(f64) -> f64) -> f64 {
        let at_zero = numerator(0.0) / poles.iter().product::<f64>();
        at_zero
            + poles
                .iter()
                .enumerate()
                .map(|(i, &a)| {
                    let others: f64 = poles
                        .iter()
                        .enumerate()
                        .filter(|(j, _)| *j != i)
                        .map(|(_, &b)| b - a)
                        .product();
                    numerator(-a) / (-a * others) * (-a * t).exp()
                })
                .sum::<f64>()
    }

    /// Eq. 1, pitch axis, against its analytic step response `(1/p3)·s/((s+a1)(s+a2)(s+a3))·1/s`.
    /// Tolerance 0.5% of the peak: the cascade of exactly discretised sections at 1 kHz passes
    /// each section's input on as held, an O(dt·a3) = 1% error of the fastest (10 rad/s) section
    /// at its edge, far less on the response.
    #[test]
    fn the_canal_model_follows_its_step_response_and_forgets_a_sustained_rotation() {
        let dt = 0.001;
        let poles = [
            CANAL_P1_S[1].recip(),
            CANAL_P2_S.recip(),
            CANAL_P3_S.recip(),
        ];
        let mut model = VestibularModel::new();
        let mut peak = 0.0f64;
        let mut worst = 0.0f64;
        for k in 1..=120_000 {
            let t = f64::from(k) * dt;
            let perceived = model.step(&[0.0, 0.0, 0.0, 0.0, 1.0, 0.0], dt)[4];
            // (1/p3)·s²/((s+a1)(s+a2)(s+a3)) times 1/s: numerator s²/p3 over s·Π(s+a_i).
            let expected = step_response(t, &poles, |s| s * s / CANAL_P3_S);
            peak = peak.max(expected.abs());
            worst = worst.max((perceived - expected).abs());
        }
        assert!(peak > 0.8, "mid-band gain near 1: peak {peak}");
        assert!(worst < 0.005 * peak, "worst error {worst} of peak {peak}");
        let last = model.step(&[0.0, 0.0, 0.0, 0.0, 1.0, 0.0], dt)[4];
        assert!(last.abs() < 0.05, "a sustained rotation fades: {last}");
    }

    /// Eq. 2 against its analytic step response; DC gain K = 0.4. Tolerance 0.1% of K.
    #[test]
    fn the_otolith_model_follows_its_step_response_with_gain_k() {
        let dt = 0.001;
        let [tau1, tau2, tau3] = OTOLITH_TAU_S;
        let poles = [tau2.recip(), tau3.recip()];
        let scale = OTOLITH_GAIN * tau1 / (tau2 * tau3);
        let mut model = VestibularModel::new();
        for k in 1..=60_000 {
            let t = f64::from(k) * dt;
            let perceived = model.step(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], dt)[0];
            let expected = step_response(t, &poles, |s| scale * (s + tau1.recip()));
            assert!(
                (perceived - expected).abs() < 1e-3 * OTOLITH_GAIN,
                "t = {t}: {perceived} vs {expected}"
            );
        }
        let last = model.step(&[1.0, 0.0, 0.0, 0.0, 0.0, 0.0], dt)[0];
        assert!((last - OTOLITH_GAIN).abs() < 1e-3, "DC gain {last}");
    }
}
