//! `algorithm = "mpc"`: model-predictive cueing with the vestibular models in the prediction.
//! What each key drives is in [`crate::washout::mpc`].

use serde::{Deserialize, Serialize};

use super::{ConfigError, InputBounds, check, check_all};

/// The longest horizon, in solver samples: the solver's matrices grow with its square and its
/// iterations with it.
pub const MAX_HORIZON_SAMPLES: usize = 400;

/// Model-predictive washout parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MpcConfig {
    /// One-line description shown by `motion-server presets`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Input bounds; defaults when absent.
    #[serde(default)]
    pub input: InputBounds,
    /// How often the plan is solved again, s; between solves the plan's input is held.
    pub sample_time_s: f64,
    /// How far the plan looks ahead, s (a whole number of samples, at least 2).
    pub horizon_s: f64,
    /// What the vehicle is assumed to do over the horizon.
    pub prediction: Prediction,
    /// The share of each of the platform's position, velocity and acceleration limits the plan
    /// may use (the rest absorbs the solver's tolerance and the motion between samples).
    pub limit_share: f64,
    /// How the platform's workspace is shared among the DOF `[x, y, z, roll, pitch, yaw]`: the
    /// planned position box is each DOF's limit times `c·weight` (at most 1), `c` the largest
    /// whose every corner the joints reach (a hexapod's legs with all six DOF at their ends).
    pub workspace_weights: [f64; 6],
    /// The cost's weights.
    pub weights: Weights,
    /// The solver.
    pub solver: SolverConfig,
}

/// `[prediction]`: the vehicle's specific force and angular velocity over the horizon, from the
/// sample the plan is solved at.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Prediction {
    /// Held, or decaying to zero (`decaying`; heave: to 1 g) with `decay_time_s`.
    pub model: PredictionModel,
    /// Time constant of the decay, s (read with `model = "decaying"`).
    #[serde(default = "default_decay_time_s")]
    pub decay_time_s: f64,
}

fn default_decay_time_s() -> f64 {
    1.0
}

/// The vehicle's cues over the horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PredictionModel {
    /// As at the sample, for the whole horizon.
    Held,
    /// Decaying exponentially from the sample's value.
    Decaying,
}

/// `[weights]`: each term of the cost is squared after division by its scale, so the weights are
/// dimensionless. Perceived errors are divided by Machado & Góes' Table 1 thresholds, the
/// platform's motion by its limits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Weights {
    /// On the perceived specific-force error `[x, y, z]`.
    pub perceived_force: [f64; 3],
    /// On the perceived angular-rate error `[roll, pitch, yaw]`.
    pub perceived_rate: [f64; 3],
    /// On each DOF's position `[x, y, z, roll, pitch, yaw]`.
    pub position: [f64; 6],
    /// On each DOF's velocity.
    pub velocity: [f64; 6],
    /// On each DOF's acceleration (the plan's input).
    pub acceleration: [f64; 6],
}

/// `[solver]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SolverConfig {
    /// Iterations at most per solve: a fixed cap, so the worst case is bounded.
    pub max_iterations: u32,
    /// Relative and absolute tolerance of the residuals (OSQP's `eps_rel`, `eps_abs`).
    pub tolerance: f64,
    /// The ADMM step.
    pub rho: f64,
}

impl MpcConfig {
    /// Solver samples in the horizon.
    pub fn horizon_samples(&self) -> usize {
        (self.horizon_s / self.sample_time_s).round() as usize
    }

    pub(super) fn validate(&self) -> Result<(), ConfigError> {
        self.input.validate()?;
        let t = self.sample_time_s;
        check(
            "sample_time_s",
            None,
            t,
            (0.001..=0.5).contains(&t),
            "must be in [0.001, 0.5] s",
        )?;
        let h = self.horizon_s;
        check("horizon_s", None, h, h > 0.0, "must be > 0")?;
        let samples = h / t;
        check(
            "horizon_s",
            None,
            h,
            (samples - samples.round()).abs() < 1e-6 * samples.max(1.0),
            "must be a whole number of sample_time_s",
        )?;
        check(
            "horizon_s",
            None,
            h,
            (2.0..=MAX_HORIZON_SAMPLES as f64).contains(&samples.round()),
            "must be 2 to 400 samples of sample_time_s",
        )?;
        let d = self.prediction.decay_time_s;
        check("prediction.decay_time_s", None, d, d > 0.0, "must be > 0")?;
        let s = self.limit_share;
        check(
            "limit_share",
            None,
            s,
            s > 0.0 && s <= 1.0,
            "must be in (0, 1]",
        )?;
        check_all(
            "workspace_weights",
            &self.workspace_weights,
            |v| v > 0.0 && v <= 1e6,
            "must be in (0, 1e6]",
        )?;
        let w = &self.weights;
        let non_negative = |v: f64| v >= 0.0;
        check_all(
            "weights.perceived_force",
            &w.perceived_force,
            non_negative,
            "must be >= 0",
        )?;
        check_all(
            "weights.perceived_rate",
            &w.perceived_rate,
            non_negative,
            "must be >= 0",
        )?;
        check_all(
            "weights.position",
            &w.position,
            non_negative,
            "must be >= 0",
        )?;
        check_all(
            "weights.velocity",
            &w.velocity,
            non_negative,
            "must be >= 0",
        )?;
        check_all(
            "weights.acceleration",
            &w.acceleration,
            |v| v > 0.0,
            "must be > 0 (the plan's input needs a cost to be unique)",
        )?;
        let n = f64::from(self.solver.max_iterations);
        check(
            "solver.max_iterations",
            None,
            n,
            (1.0..=100_000.0).contains(&n),
            "must be in [1, 100000]",
        )?;
        let e = self.solver.tolerance;
        check(
            "solver.tolerance",
            None,
            e,
            e > 0.0 && e < 1.0,
            "must be in (0, 1)",
        )?;
        let r = self.solver.rho;
        check("solver.rho", None, r, r > 0.0, "must be > 0")?;
        Ok(())
    }
}
