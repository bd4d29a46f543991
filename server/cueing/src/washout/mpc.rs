//! Model-predictive cueing (`algorithm = "mpc"`): at every solver sample the washout plans the
//! platform's accelerations over a horizon so that what the pilot would *perceive* — the cue
//! error through the vestibular models of Machado & Góes eqs. 1–2 ([`crate::vestibular`]) —
//! is smallest, within the platform's position, velocity and acceleration limits.
//!
//! The idea is the optimal and model-predictive washouts of the literature (Sivan, Ish-Shalom &
//! Huang 1982; Telban & Cardullo 2005; the MPC cueing of the MPI CyberMotion simulator, Daimler's,
//! Renault's and SIMONA's): none of the project's five papers gives such an algorithm, so the
//! structure below is this project's, built from their pieces — Machado & Góes' vestibular
//! models (their Tables 2–3) and thresholds (Table 1), tilt coordination through gravity as in
//! Pouliot et al. sec. 2.
//!
//! **The model.** Four decoupled channels, each linear (small angles):
//!
//! | channel | platform states | input | simulated cue | vestibular error states |
//! |---|---|---|---|---|
//! | longitudinal | x, ẋ; pitch θ, θ̇ | ẍ, θ̈ | `f_x = ẍ + g·θ`, `q = θ̇` | otolith on `f_x`, canal on `q` |
//! | lateral | y, ẏ; roll φ, φ̇ | ÿ, φ̈ | `f_y = ÿ − g·φ`, `p = φ̇` | otolith on `f_y`, canal on `p` |
//! | vertical | z, ż | z̈ | `f_z + g = z̈` | otolith |
//! | yaw | ψ, ψ̇ | ψ̈ | `r = ψ̇` | canal |
//!
//! Every platform coordinate is a double integrator of the input. The vestibular models are
//! linear, so they run on the *error* (simulated − vehicle): the otolith `K(τ₁s+1)/((τ₂s+1)(τ₃s+1))`
//! as two first-order states, the canal `p₁p₂s²/((p₁s+1)(p₂s+1)(p₃s+1))` as three, the same
//! cascades as [`crate::vestibular`]. The vehicle's cue enters as a disturbance, predicted over
//! the horizon from the sample the plan is solved at: held, or decaying with
//! `prediction.decay_time_s` (`[prediction]`).
//!
//! **The plan.** Every `sample_time_s` (T) the washout solves, per channel, a quadratic program
//! over the horizon's N = `horizon_s`/T samples of piecewise-constant input. It minimises, summed
//! over the samples, `w_f·(f̂/thr_f)² + w_ω·(ω̂/thr_ω)²` (the perceived errors over their Table 1
//! thresholds) plus, per DOF, `w_p·(p/p_max)² + w_v·(v/v_max)² + w_a·(u/a_max)²`. It keeps every
//! sample's `|p| ≤ s·p_max`, `|v| ≤ s·v_max` and `|u| ≤ s·a_max` (s = `limit_share`), and the
//! platform at rest at the horizon's end (`v_N = 0`), so the rest of a plan is always a feasible
//! plan. The prediction is exact for the platform (a double integrator with the input held over
//! T, discretised by the matrix exponential); the program is condensed (only the inputs are
//! variables) and solved by [`crate::qp::DenseQp`] (OSQP's algorithm, warm-started from the last
//! solve, at most `solver.max_iterations`). The position limits are those of the
//! [`reachable_box`]: a hexapod cannot put every DOF at its limit at once.
//!
//! **Between solves** the plan's first input is held; the engine's steps, whatever their
//! length, are cut at the solver samples, so the plan is solved at exact multiples of T of the
//! washout's own time and what the platform does between two of them is what the plan
//! predicted. The four channels solve a quarter of T apart (the longitudinal channel at the
//! start, the lateral T/4 later, …; each is at rest until its first plan), so a session step no
//! longer than T/4 carries at most one channel's solve, not four (a longer one carries each
//! solve its span holds). The vestibular error states follow the simulated and the vehicle's
//! cues at every engine step.
//!
//! **Safety.** A plan is used only if the solver converged and the plan, checked afresh, keeps
//! every sample inside the platform's *full* limits and ends within 1 % of the velocity limit of
//! rest. Otherwise — the solver ran out of iterations, or its answer is outside — the step falls
//! back to the rest of the last plan that passed, shifted by the samples since it was made (it
//! ends at rest, so it stays feasible), the solver's warm start is dropped, and once that plan is
//! used up what velocity is left is braked toward rest (within one sample where the planned
//! acceleration share allows); each fallback is counted ([`SolverStats`], the fidelity report's
//! `solver`). Between samples a position can pass its sample values by at most `a·T²/8` (where
//! the velocity changes sign mid-sample), which the share `1 − s` of the limits absorbs for the
//! presets. The envelope stays the last line of defence: the channels are planned per DOF, so a
//! hexapod's legs are kept in their stroke by the reachable box, not by a leg-stroke constraint
//! of the plan (the box's corners are reached; a pose inside it could in principle not be, and
//! the envelope would then limit it — `tests/mpc.rs` finds none).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::config::{MpcConfig, PredictionModel};
use crate::dof::Dof6;
use crate::fidelity::PERCEPTION_THRESHOLDS;
use crate::frames::STANDARD_GRAVITY;
use crate::input::VehicleSample;
use crate::platform::{Limits, Platform};
use crate::qp::{DenseQp, QpError, QpSettings};
use crate::vestibular::{
    CANAL_P1_S, CANAL_P2_S, CANAL_P3_S, Canal, OTOLITH_GAIN, OTOLITH_TAU_S, Otolith,
};
use crate::washout::Washout;

/// How the solver fared over a session, per channel solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SolverStats {
    /// Channel plans solved (four channels per solver sample).
    pub solves: u64,
    /// Solves whose plan was not used (no convergence within the cap, or outside the limits):
    /// the step fell back to the last plan's rest.
    pub fallbacks: u64,
    /// Of those, the solves that ran out of iterations.
    pub out_of_iterations: u64,
    /// The most iterations any solve took.
    pub max_iterations: u32,
    /// Iterations over all solves.
    pub total_iterations: u64,
}

/// One channel's layout: which platform coordinates and cues it carries.
#[derive(Debug, Clone, Copy)]
struct Layout {
    /// The pose index of the translation and the tilt's gain on the force (`g` for pitch on
    /// `f_x`, `−g` for roll on `f_y`, 0 for yaw), if any.
    translation: Option<usize>,
    rotation: Option<(usize, f64)>,
    /// The body axis of the specific force and of the angular velocity it cues, if any.
    force_axis: Option<usize>,
    rate_axis: Option<usize>,
}

const CHANNELS: [Layout; 4] = [
    Layout {
        translation: Some(0),
        rotation: Some((4, STANDARD_GRAVITY)),
        force_axis: Some(0),
        rate_axis: Some(1),
    },
    Layout {
        translation: Some(1),
        rotation: Some((3, -STANDARD_GRAVITY)),
        force_axis: Some(1),
        rate_axis: Some(0),
    },
    Layout {
        translation: Some(2),
        rotation: None,
        force_axis: Some(2),
        rate_axis: None,
    },
    Layout {
        translation: None,
        rotation: Some((5, 0.0)),
        force_axis: None,
        rate_axis: Some(2),
    },
];

/// Where each part of a channel's state sits in its state vector.
#[derive(Debug, Clone, Copy)]
struct Indices {
    translation: Option<usize>,
    rotation: Option<usize>,
    otolith: Option<usize>,
    canal: Option<usize>,
    states: usize,
    inputs: usize,
    disturbances: usize,
}

impl Indices {
    fn of(layout: &Layout) -> Self {
        let mut next = 0;
        let mut take = |present: bool, size: usize| {
            present.then(|| {
                next += size;
                next - size
            })
        };
        let translation = take(layout.translation.is_some(), 2);
        let rotation = take(layout.rotation.is_some(), 2);
        let otolith = take(layout.force_axis.is_some(), 2);
        let canal = take(layout.rate_axis.is_some(), 3);
        Self {
            translation,
            rotation,
            otolith,
            canal,
            states: next,
            inputs: usize::from(layout.translation.is_some())
                + usize::from(layout.rotation.is_some()),
            disturbances: usize::from(layout.force_axis.is_some())
                + usize::from(layout.rate_axis.is_some()),
        }
    }
}

/// A bound of the plan: a row of the condensed constraint matrix with its limit.
#[derive(Debug, Clone, Copy)]
struct Row {
    /// The plan may use `±share·limit`; a plan is used only within `±limit`. On a terminal
    /// rest row (an equality, `v_N = 0`), the velocity limit: a plan is used only with
    /// `|v_N| ≤` [`TERMINAL_REST_SHARE`] of it.
    limit: f64,
    equality: bool,
}

/// How close to rest a plan must end to be used, as a share of the velocity limit: the ADMM meets
/// the equality `v_N = 0` to its tolerance only, and a plan ending faster would leave the
/// platform drifting once it is used up.
const TERMINAL_REST_SHARE: f64 = 0.01;

/// One channel: its online state, its prediction matrices and its solver.
#[derive(Debug, Clone)]
struct Channel {
    layout: Layout,
    at: Indices,
    /// `[position, velocity]` of the translation, then of the rotation.
    translation: [f64; 2],
    rotation: [f64; 2],
    /// The vestibular models on the cue errors (their states are the prediction's).
    otolith: Option<Otolith>,
    canal: Option<Canal>,
    /// The input held now: `[translation, rotation]` acceleration.
    held: [f64; 2],
    /// Washout time until this channel's next solve, s.
    until_solve_s: f64,
    sample_time_s: f64,
    /// The largest acceleration of each input (translation, rotation), as planned.
    input_limits: [f64; 2],
    /// The last plan that passed, `inputs` per sample, and the samples since it was made.
    plan: DVector<f64>,
    plan_age: usize,
    samples: usize,
    share: f64,
    /// `g = G_x·x₀ + G_d·d₀`.
    cost_from_state: DMatrix<f64>,
    cost_from_disturbance: DMatrix<f64>,
    /// `A·U + O·x₀` is each row's value.
    rows: Vec<Row>,
    constraints: DMatrix<f64>,
    offset_from_state: DMatrix<f64>,
    qp: DenseQp,
    // Buffers.
    x0: DVector<f64>,
    d0: DVector<f64>,
    g: DVector<f64>,
    offset: DVector<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
    check: DVector<f64>,
}

/// What a channel is built from.
struct ChannelSpec<'a> {
    layout: Layout,
    config: &'a MpcConfig,
    limits: &'a Limits,
    /// Its place among the channels: it first solves `phase/4` of a sample time after the start.
    phase: usize,
}

impl Channel {
    fn new(spec: &ChannelSpec<'_>) -> Result<Self, QpError> {
        let ChannelSpec {
            layout,
            config,
            limits,
            phase,
        } = *spec;
        let at = Indices::of(&layout);
        let t = config.sample_time_s;
        let n_samples = config.horizon_samples();
        let (a_c, b_c, e_c) = continuous_model(&layout, &at);
        let (phi, gamma, lambda) = discretise(&a_c, &b_c, &e_c, t);
        let decay = match config.prediction.model {
            PredictionModel::Held => 1.0,
            PredictionModel::Decaying => (-t / config.prediction.decay_time_s).exp(),
        };
        let (nx, nu, nd) = (at.states, at.inputs, at.disturbances);
        let n = nu * n_samples;

        // Stacked prediction X = Sx·x₀ + Su·U + Sd·d₀ over samples 1..=N.
        let mut sx = DMatrix::zeros(nx * n_samples, nx);
        let mut su = DMatrix::zeros(nx * n_samples, n);
        let mut sd = DMatrix::zeros(nx * n_samples, nd);
        let mut power = phi.clone();
        let mut disturbance = lambda.clone();
        let mut decay_k = 1.0;
        for k in 0..n_samples {
            sx.view_mut((k * nx, 0), (nx, nx)).copy_from(&power);
            if k > 0 {
                let previous = su.view(((k - 1) * nx, 0), (nx, n)).clone_owned();
                su.view_mut((k * nx, 0), (nx, n))
                    .copy_from(&(&phi * previous));
                let previous = sd.view(((k - 1) * nx, 0), (nx, nd)).clone_owned();
                decay_k *= decay;
                disturbance = &phi * previous + &lambda * decay_k;
            }
            su.view_mut((k * nx, k * nu), (nx, nu)).copy_from(&gamma);
            sd.view_mut((k * nx, 0), (nx, nd)).copy_from(&disturbance);
            power = &phi * &power;
        }

        // Weights on the states and the inputs, each term scaled to be dimensionless.
        let w = &config.weights;
        let mut q = DVector::zeros(nx);
        let mut r = DVector::zeros(n);
        let mut input_limits = [0.0; 2];
        let mut input = 0;
        if let (Some(i), Some(dof)) = (at.translation, layout.translation) {
            q[i] = w.position[dof] / limits.position[dof].powi(2);
            q[i + 1] = w.velocity[dof] / limits.velocity[dof].powi(2);
            input_limits[input] = limits.acceleration[dof];
            for k in 0..n_samples {
                r[k * nu + input] = w.acceleration[dof] / limits.acceleration[dof].powi(2);
            }
            input += 1;
        }
        if let (Some(i), Some((dof, _))) = (at.rotation, layout.rotation) {
            q[i] = w.position[dof] / limits.position[dof].powi(2);
            q[i + 1] = w.velocity[dof] / limits.velocity[dof].powi(2);
            input_limits[input] = limits.acceleration[dof];
            for k in 0..n_samples {
                r[k * nu + input] = w.acceleration[dof] / limits.acceleration[dof].powi(2);
            }
        }
        if let (Some(i), Some(axis)) = (at.otolith, layout.force_axis) {
            q[i + 1] =
                w.perceived_force[axis] * (OTOLITH_GAIN / PERCEPTION_THRESHOLDS[axis]).powi(2);
        }
        if let (Some(i), Some(axis)) = (at.canal, layout.rate_axis) {
            q[i + 2] = w.perceived_rate[axis] / PERCEPTION_THRESHOLDS[3 + axis].powi(2);
        }
        let q_stacked = DVector::from_fn(nx * n_samples, |row, _| q[row % nx]);
        let weighted_su = DMatrix::from_fn(nx * n_samples, n, |i, j| q_stacked[i] * su[(i, j)]);
        let mut hessian = su.transpose() * &weighted_su;
        for j in 0..n {
            hessian[(j, j)] += r[j];
        }
        let cost_from_state = weighted_su.transpose() * &sx;
        let cost_from_disturbance = weighted_su.transpose() * &sd;

        // Constraint rows: each sample's platform positions and velocities, each input, and rest
        // at the horizon's end.
        let mut rows = Vec::new();
        let mut selected: Vec<usize> = Vec::new();
        let platform_parts = [
            at.translation.zip(layout.translation),
            at.rotation.zip(layout.rotation.map(|(dof, _)| dof)),
        ];
        for k in 0..n_samples {
            for (i, dof) in platform_parts.into_iter().flatten() {
                selected.push(k * nx + i);
                rows.push(Row {
                    limit: limits.position[dof],
                    equality: false,
                });
                selected.push(k * nx + i + 1);
                rows.push(Row {
                    limit: limits.velocity[dof],
                    equality: false,
                });
            }
        }
        for (i, dof) in platform_parts.into_iter().flatten() {
            selected.push((n_samples - 1) * nx + i + 1);
            rows.push(Row {
                limit: limits.velocity[dof],
                equality: true,
            });
        }
        let m = selected.len() + n;
        let mut constraints = DMatrix::zeros(m, n);
        let mut offset_from_state = DMatrix::zeros(m, nx);
        for (row, &source) in selected.iter().enumerate() {
            constraints.row_mut(row).copy_from(&su.row(source));
            offset_from_state.row_mut(row).copy_from(&sx.row(source));
        }
        for j in 0..n {
            constraints[(selected.len() + j, j)] = 1.0;
            rows.push(Row {
                limit: input_limits[j % nu],
                equality: false,
            });
        }
        debug_assert_eq!(rows.len(), m);
        let equality: Vec<bool> = rows.iter().map(|row| row.equality).collect();
        let qp = DenseQp::new(
            &hessian,
            &constraints,
            &equality,
            QpSettings {
                rho: config.solver.rho,
                max_iterations: config.solver.max_iterations,
                eps_abs: config.solver.tolerance,
                eps_rel: config.solver.tolerance,
            },
        )?;
        let p1 = layout
            .rate_axis
            .map_or(CANAL_P1_S[0], |axis| CANAL_P1_S[axis]);
        Ok(Self {
            layout,
            at,
            translation: [0.0; 2],
            rotation: [0.0; 2],
            otolith: layout.force_axis.map(|_| Otolith::new()),
            canal: layout.rate_axis.map(|_| Canal::new(p1)),
            held: [0.0; 2],
            until_solve_s: t * phase as f64 / CHANNELS.len() as f64,
            sample_time_s: t,
            input_limits,
            plan: DVector::zeros(n),
            plan_age: n_samples,
            samples: n_samples,
            share: config.limit_share,
            cost_from_state,
            cost_from_disturbance,
            rows,
            constraints,
            offset_from_state,
            qp,
            x0: DVector::zeros(nx),
            d0: DVector::zeros(nd),
            g: DVector::zeros(n),
            offset: DVector::zeros(m),
            lower: DVector::zeros(m),
            upper: DVector::zeros(m),
            check: DVector::zeros(m),
        })
    }

    /// The vehicle's cues this channel follows: `[force, rate]` as the disturbance vector orders
    /// them (heave: the deviation from 1 g).
    fn disturbance(&self, sample: &VehicleSample) -> [f64; 2] {
        let mut d = [0.0; 2];
        let mut next = 0;
        if let Some(axis) = self.layout.force_axis {
            d[next] = sample.specific_force[axis] + if axis == 2 { STANDARD_GRAVITY } else { 0.0 };
            next += 1;
        }
        if let Some(axis) = self.layout.rate_axis {
            d[next] = sample.angular_velocity[axis];
        }
        d
    }

    /// Advances by `dt_s`, cut at this channel's solver samples: every plan starts at its own
    /// multiple of `sample_time_s` of the washout's time and is followed for exactly that long.
    fn step(&mut self, sample: &VehicleSample, dt_s: f64, stats: &mut SolverStats) {
        let mut remaining = dt_s;
        loop {
            if self.until_solve_s <= 1e-12 * self.sample_time_s {
                self.plan(sample, stats);
                self.until_solve_s = self.sample_time_s;
            }
            let h = self.until_solve_s.min(remaining);
            self.advance(sample, h);
            self.until_solve_s -= h;
            remaining -= h;
            if remaining <= 1e-12 * dt_s {
                break;
            }
        }
    }

    /// Solves a new plan from the state now and holds its first input. Allocates nothing.
    fn plan(&mut self, sample: &VehicleSample, stats: &mut SolverStats) {
        let at = self.at;
        if let Some(i) = at.translation {
            self.x0[i] = self.translation[0];
            self.x0[i + 1] = self.translation[1];
        }
        if let Some(i) = at.rotation {
            self.x0[i] = self.rotation[0];
            self.x0[i + 1] = self.rotation[1];
        }
        if let (Some(i), Some(o)) = (at.otolith, &self.otolith) {
            let [s1, s2] = o.states();
            self.x0[i] = s1;
            self.x0[i + 1] = s2;
        }
        if let (Some(i), Some(c)) = (at.canal, &self.canal) {
            let [c1, c2, c3] = c.states();
            self.x0[i] = c1;
            self.x0[i + 1] = c2;
            self.x0[i + 2] = c3;
        }
        let d = self.disturbance(sample);
        for (k, value) in self.d0.iter_mut().enumerate() {
            *value = d[k];
        }
        self.g.gemv(1.0, &self.cost_from_state, &self.x0, 0.0);
        self.g.gemv(1.0, &self.cost_from_disturbance, &self.d0, 1.0);
        self.offset
            .gemv(1.0, &self.offset_from_state, &self.x0, 0.0);
        for (i, row) in self.rows.iter().enumerate() {
            let bound = if row.equality {
                0.0
            } else {
                self.share * row.limit
            };
            self.lower[i] = -bound - self.offset[i];
            self.upper[i] = bound - self.offset[i];
        }
        let outcome = self.qp.solve(
            self.g.as_slice(),
            self.lower.as_slice(),
            self.upper.as_slice(),
        );
        stats.solves += 1;
        stats.total_iterations += u64::from(outcome.iterations);
        stats.max_iterations = stats.max_iterations.max(outcome.iterations);
        let passed = outcome.converged && self.within_limits();
        if passed {
            self.plan.copy_from(self.qp.solution());
            self.plan_age = 0;
        } else {
            stats.fallbacks += 1;
            stats.out_of_iterations += u64::from(!outcome.converged);
            self.plan_age = self.plan_age.saturating_add(1);
            // The iterates of a failed solve are no start for the next one.
            self.qp.reset();
        }
        let nu = self.at.inputs;
        if self.plan_age < self.samples {
            for k in 0..nu {
                self.held[k] = self.plan[self.plan_age * nu + k];
            }
        } else {
            // The last plan is used up: brake what velocity is left to rest over one sample,
            // within the plan's acceleration share.
            let velocities = [
                self.layout.translation.map(|_| self.translation[1]),
                self.layout.rotation.map(|_| self.rotation[1]),
            ];
            for (k, v) in velocities.into_iter().flatten().enumerate() {
                let most = self.share * self.input_limits[k];
                self.held[k] = (-v / self.sample_time_s).clamp(-most, most);
            }
        }
    }

    /// The solver's answer, checked afresh: every sample inside the platform's full limits.
    fn within_limits(&mut self) -> bool {
        let solution = self.qp.solution();
        if solution.iter().any(|v| !v.is_finite()) {
            return false;
        }
        self.check.gemv(1.0, &self.constraints, solution, 0.0);
        self.rows.iter().enumerate().all(|(i, row)| {
            let value = (self.check[i] + self.offset[i]).abs();
            if row.equality {
                value <= TERMINAL_REST_SHARE * row.limit
            } else {
                value <= row.limit
            }
        })
    }

    /// Advances by `dt_s` with the held input and the vehicle's cues of `sample`.
    fn advance(&mut self, sample: &VehicleSample, dt_s: f64) {
        let mut input = 0;
        let mut force_error = 0.0;
        let mut rate_error = 0.0;
        if self.layout.translation.is_some() {
            let a = self.held[input];
            let [p, v] = self.translation;
            self.translation = [p + v * dt_s + 0.5 * a * dt_s * dt_s, v + a * dt_s];
            force_error += a;
            input += 1;
        }
        if let Some((_, tilt_gain)) = self.layout.rotation {
            let alpha = self.held[input];
            let [angle, rate] = self.rotation;
            // The step's mean angle and rate, which the error filters take as held.
            let mean_angle = angle + rate * dt_s / 2.0 + alpha * dt_s * dt_s / 6.0;
            let mean_rate = rate + alpha * dt_s / 2.0;
            self.rotation = [
                angle + rate * dt_s + 0.5 * alpha * dt_s * dt_s,
                rate + alpha * dt_s,
            ];
            force_error += tilt_gain * mean_angle;
            rate_error += mean_rate;
        }
        let d = self.disturbance(sample);
        if let Some(otolith) = &mut self.otolith {
            otolith.step(force_error - d[0], dt_s);
        }
        if let Some(canal) = &mut self.canal {
            let index = usize::from(self.layout.force_axis.is_some());
            canal.step(rate_error - d[index], dt_s);
        }
    }

    fn write_pose(&self, pose: &mut Dof6) {
        if let Some(dof) = self.layout.translation {
            pose[dof] = self.translation[0];
        }
        if let Some((dof, _)) = self.layout.rotation {
            pose[dof] = self.rotation[0];
        }
    }
}

/// `ẋ = A·x + B·u + E·d` of one channel (module docs).
fn continuous_model(layout: &Layout, at: &Indices) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (nx, nu, nd) = (at.states, at.inputs, at.disturbances);
    let mut a = DMatrix::zeros(nx, nx);
    let mut b = DMatrix::zeros(nx, nu);
    let mut e = DMatrix::zeros(nx, nd);
    // The force error e_f = (input of the translation) + gain·angle − d_f, as a row over
    // (state, input, disturbance); the rate error e_ω = angular rate − d_ω likewise.
    let mut force_state = DVector::zeros(nx);
    let mut force_input = DVector::zeros(nu);
    let mut rate_state = DVector::zeros(nx);
    let mut input = 0;
    if let Some(i) = at.translation {
        a[(i, i + 1)] = 1.0;
        b[(i + 1, input)] = 1.0;
        force_input[input] = 1.0;
        input += 1;
    }
    if let (Some(i), Some((_, gain))) = (at.rotation, layout.rotation) {
        a[(i, i + 1)] = 1.0;
        b[(i + 1, input)] = 1.0;
        force_state[i] = gain;
        rate_state[i + 1] = 1.0;
    }
    if let Some(o) = at.otolith {
        let [_, tau2, tau3] = OTOLITH_TAU_S;
        let r = OTOLITH_TAU_S[0] / tau2;
        // ṡ₁ = (e − s₁)/τ₂
        for j in 0..nx {
            a[(o, j)] += force_state[j] / tau2;
            a[(o + 1, j)] += r * force_state[j] / tau3;
        }
        for j in 0..nu {
            b[(o, j)] += force_input[j] / tau2;
            b[(o + 1, j)] += r * force_input[j] / tau3;
        }
        e[(o, 0)] = -1.0 / tau2;
        e[(o + 1, 0)] = -r / tau3;
        a[(o, o)] -= 1.0 / tau2;
        // ṡ₂ = (r·e + (1 − r)·s₁ − s₂)/τ₃
        a[(o + 1, o)] += (1.0 - r) / tau3;
        a[(o + 1, o + 1)] -= 1.0 / tau3;
    }
    if let (Some(c), Some(axis)) = (at.canal, layout.rate_axis) {
        let d_index = usize::from(layout.force_axis.is_some());
        let rates = [
            CANAL_P1_S[axis].recip(),
            CANAL_P2_S.recip(),
            CANAL_P3_S.recip(),
        ];
        // ċₖ = ωₖ·(e − c₁ − … − cₖ)
        for (k, omega) in rates.into_iter().enumerate() {
            for j in 0..nx {
                a[(c + k, j)] += omega * rate_state[j];
            }
            for earlier in 0..=k {
                a[(c + k, c + earlier)] -= omega;
            }
            e[(c + k, d_index)] = -omega;
        }
    }
    (a, b, e)
}

/// Exact discretisation over `t` with the input and the disturbance held:
/// `exp([[A, B, E], [0, 0, 0]]·t)` holds `Φ`, `Γ` and `Λ`.
fn discretise(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    e: &DMatrix<f64>,
    t: f64,
) -> (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>) {
    let (nx, nu, nd) = (a.nrows(), b.ncols(), e.ncols());
    let size = nx + nu + nd;
    let mut augmented = DMatrix::zeros(size, size);
    augmented.view_mut((0, 0), (nx, nx)).copy_from(&(a * t));
    augmented.view_mut((0, nx), (nx, nu)).copy_from(&(b * t));
    augmented
        .view_mut((0, nx + nu), (nx, nd))
        .copy_from(&(e * t));
    let exp = augmented.exp();
    (
        exp.view((0, 0), (nx, nx)).clone_owned(),
        exp.view((0, nx), (nx, nu)).clone_owned(),
        exp.view((0, nx + nu), (nx, nd)).clone_owned(),
    )
}

/// The model-predictive washout.
#[derive(Debug, Clone)]
pub struct Mpc {
    channels: Vec<Channel>,
    stats: SolverStats,
}

/// The planned position box: each DOF's position limit times `c·weight` (at most 1), with `c`
/// the largest for which the box's 64 corners are all inside the platform's joint travel — on a
/// hexapod, every leg inside its stroke with every DOF at its planned end at once. Returns the
/// share of each DOF's limit.
pub fn reachable_box(platform: &Platform, weights: &[f64; 6]) -> [f64; 6] {
    let shares = |c: f64| weights.map(|w| (c * w).min(1.0));
    let corners_reached = |share: &[f64; 6]| {
        (0..64u32).all(|corner| {
            let pose: Dof6 = std::array::from_fn(|dof| {
                let sign = if corner & (1 << dof) == 0 { -1.0 } else { 1.0 };
                sign * share[dof] * platform.limits.position[dof]
            });
            let joints = platform.kinematics.joints(&pose);
            platform.kinematics.is_feasible(&joints)
        })
    };
    let widest = weights
        .iter()
        .copied()
        .fold(f64::INFINITY, f64::min)
        .recip();
    if corners_reached(&shares(widest)) {
        return shares(widest);
    }
    let (mut reached, mut missed) = (0.0, widest);
    for _ in 0..50 {
        let mid = 0.5 * (reached + missed);
        if corners_reached(&shares(mid)) {
            reached = mid;
        } else {
            missed = mid;
        }
    }
    shares(reached)
}

impl Mpc {
    /// Builds the washout for `platform`'s limits, its positions cut to the
    /// [`reachable_box`] of `workspace_weights`.
    pub fn new(config: &MpcConfig, platform: &Platform) -> Result<Self, QpError> {
        let shares = reachable_box(platform, &config.workspace_weights);
        let mut limits = platform.limits;
        for (position, share) in limits.position.iter_mut().zip(shares) {
            *position *= share;
        }
        let channels = CHANNELS
            .iter()
            .enumerate()
            .map(|(phase, &layout)| {
                Channel::new(&ChannelSpec {
                    layout,
                    config,
                    limits: &limits,
                    phase,
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Self {
            channels,
            stats: SolverStats::default(),
        })
    }

    /// How the solver fared so far.
    pub fn stats(&self) -> SolverStats {
        self.stats
    }
}

impl Washout for Mpc {
    fn step(&mut self, sample: &VehicleSample, dt_s: f64) -> Dof6 {
        let mut pose = [0.0; 6];
        for channel in &mut self.channels {
            channel.step(sample, dt_s, &mut self.stats);
            channel.write_pose(&mut pose);
        }
        pose
    }

    fn solver_stats(&self) -> Option<SolverStats> {
        Some(self.stats)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{CueingConfig, PlatformConfig};
    use crate::presets::{PresetKind, find};

    fn preset_mpc() -> (MpcConfig, Platform) {
        let text = find(PresetKind::Cueing, "mpc-perceived")
            .expect("preset")
            .toml;
        let Ok(CueingConfig::Mpc(config)) = CueingConfig::from_toml(text) else {
            panic!("mpc-perceived is an mpc preset");
        };
        let platform = find(PresetKind::Platform, "stewart-utias")
            .expect("preset")
            .toml;
        let platform = Platform::new(&PlatformConfig::from_toml(platform).expect("valid"));
        (config, platform)
    }

    /// Machado & Góes eq. 2's unit step response, by partial fractions:
    /// `K·[1 + (τ₁−τ₂)/(τ₂−τ₃)·e^(−t/τ₂) + (τ₁−τ₃)/(τ₃−τ₂)·e^(−t/τ₃)]`.
    fn otolith_step(t: f64) -> f64 {
        let [t1, t2, t3] = OTOLITH_TAU_S;
        OTOLITH_GAIN
            * (1.0
                + (t1 - t2) / (t2 - t3) * (-t / t2).exp()
                + (t1 - t3) / (t3 - t2) * (-t / t3).exp())
    }

    /// Eq. 1's unit step response `p₁p₂·s/((p₁s+1)(p₂s+1)(p₃s+1))`, by its residues at `−1/pᵢ`.
    fn canal_step(p1: f64, t: f64) -> f64 {
        let p = [p1, CANAL_P2_S, CANAL_P3_S];
        (0..3)
            .map(|i| {
                let s = -1.0 / p[i];
                let others: f64 = (0..3).filter(|&j| j != i).map(|j| p[j] * s + 1.0).product();
                p1 * CANAL_P2_S * s / (p[i] * others) * (s * t).exp()
            })
            .sum()
    }

    /// The hand-checked case: the platform held still while the vehicle's `f_x` steps by
    /// 1 m/s² (and, separately, its pitch rate by 1 rad/s). The plan's prediction of the
    /// perceived error is the negated step response of eqs. 1–2 at every sample, to 1e-12 (the
    /// discretisation is exact for a held input; the rest is rounding).
    #[test]
    fn the_predicted_perceived_error_of_a_step_is_the_vestibular_step_response() {
        let layout = CHANNELS[0];
        let at = Indices::of(&layout);
        let (a, b, e) = continuous_model(&layout, &at);
        let t = 0.05;
        let (phi, _, lambda) = discretise(&a, &b, &e, t);
        let otolith = at.otolith.expect("the longitudinal channel has an otolith");
        let canal = at.canal.expect("and a canal");
        for (d, check) in [([1.0, 0.0], 0), ([0.0, 1.0], 1)] {
            let d = DVector::from_row_slice(&d);
            let mut x = DVector::zeros(at.states);
            for k in 1..=200 {
                x = &phi * x + &lambda * &d;
                let time = t * f64::from(k);
                let (predicted, expected) = if check == 0 {
                    (OTOLITH_GAIN * x[otolith + 1], -otolith_step(time))
                } else {
                    (x[canal + 2], -canal_step(CANAL_P1_S[1], time))
                };
                assert!(
                    (predicted - expected).abs() < 1e-12,
                    "t = {time}: predicted {predicted}, eq. {} gives {expected}",
                    2 - check
                );
            }
        }
    }

    /// The error filters that follow the session are the prediction's model: on a held error
    /// they give the same step response, to 1e-4 of its peak at 0.1 ms steps (each section is
    /// exact for its own held input; the cascade's inner inputs move within a step).
    #[test]
    fn the_online_error_filters_follow_the_same_step_responses() {
        let mut otolith = Otolith::new();
        let mut canal = Canal::new(CANAL_P1_S[1]);
        let dt = 1e-4;
        for k in 1..=50_000u32 {
            otolith.step(1.0, dt);
            canal.step(1.0, dt);
            let t = dt * f64::from(k);
            let f = OTOLITH_GAIN * otolith.states()[1];
            let w = canal.states()[2];
            assert!(
                (f - otolith_step(t)).abs() < 1e-4 * OTOLITH_GAIN * 2.5,
                "t = {t}: {f}"
            );
            assert!(
                (w - canal_step(CANAL_P1_S[1], t)).abs() < 1e-4,
                "t = {t}: {w}"
            );
        }
    }

    /// The planned box: its 64 corners are inside the legs' stroke, and 0.1 % more is not, in
    /// the proportions of the weights.
    #[test]
    fn the_reachable_box_is_the_largest_whose_corners_the_legs_reach() {
        let (config, platform) = preset_mpc();
        let shares = reachable_box(&platform, &config.workspace_weights);
        let ratio = shares[3] / config.workspace_weights[3];
        for (share, weight) in shares.iter().zip(config.workspace_weights) {
            assert!((share / weight - ratio).abs() < 1e-9 * ratio, "{shares:?}");
        }
        let reached = |scale: f64| {
            (0..64u32).all(|corner| {
                let pose: Dof6 = std::array::from_fn(|dof| {
                    let sign = if corner & (1 << dof) == 0 { -1.0 } else { 1.0 };
                    sign * scale * shares[dof] * platform.limits.position[dof]
                });
                platform
                    .kinematics
                    .is_feasible(&platform.kinematics.joints(&pose))
            })
        };
        assert!(reached(1.0));
        assert!(!reached(1.001));
    }

    /// A solver that stops converging mid-flight: the platform follows the rest of the last
    /// plan, then brakes what velocity is left, and comes to rest inside its limits instead of
    /// drifting; every failed solve is counted.
    #[test]
    fn a_solver_that_stops_converging_brings_the_platform_to_rest() {
        let (config, platform) = preset_mpc();
        let mut mpc = Mpc::new(&config, &platform).expect("builds");
        let dt = 0.001;
        let mut surge = VehicleSample::at_rest(0.0);
        surge.specific_force.x = 3.0;
        surge.angular_velocity = [0.3, -0.2, 0.4].into();
        for _ in 0..1200 {
            mpc.step(&surge, dt);
        }
        let moving: f64 = mpc
            .channels
            .iter()
            .map(|c| c.translation[1].abs().max(c.rotation[1].abs()))
            .fold(0.0, f64::max);
        assert!(
            moving > 1e-3,
            "the platform moves when the solver stops ({moving})"
        );
        for channel in &mut mpc.channels {
            channel.qp.set_max_iterations(1);
        }
        let before = mpc.stats;
        let mut pose = [0.0; 6];
        let mut previous = [0.0; 6];
        for k in 0..3000 {
            previous = pose;
            pose = mpc.step(&surge, dt);
            for (dof, (p, limit)) in pose.iter().zip(platform.limits.position).enumerate() {
                assert!(
                    p.abs() <= limit,
                    "step {k}: DOF {dof} at {p} past its limit"
                );
            }
        }
        for (dof, (p, q)) in pose.iter().zip(previous).enumerate() {
            assert!(
                (p - q).abs() < 1e-12,
                "DOF {dof} still moving after 3 s of failed solves"
            );
        }
        let after = mpc.stats;
        // Three channels have something to present (the heave channel, at 1 g, converges at
        // once to rest even in one iteration): each of their 60 solves falls back.
        assert_eq!(
            after.fallbacks - before.fallbacks,
            3 * 60,
            "{before:?} → {after:?}"
        );
    }
}
