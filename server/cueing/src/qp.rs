//! A dense, allocation-free quadratic-program solver for the model-predictive washout
//! ([`crate::washout::mpc`]): `minimise ½·xᵀHx + gᵀx subject to l ≤ Ax ≤ u`, where `H` and `A`
//! are fixed when it is built and `g`, `l`, `u` change at every solve.
//!
//! The algorithm is OSQP's (Stellato, Banjac, Goulart, Bemporad & Boyd, "OSQP: an operator
//! splitting solver for quadratic programs", Math. Prog. Comp. 2020, Algorithm 1): ADMM on the
//! splitting `z = Ax`, with relaxation α = 1.6, a step `ρ` (× 10³ on equality rows) and
//! `σ` = 10⁻⁶. `ρ` adapts to the balance of the residuals as OSQP's does (sec. 5.2), but only
//! among five values a factor of 10 apart around the configured one, so the linear system of an
//! iteration, `H + σI + Aᵀdiag(ρ)A`, is factorised and inverted for each when the solver is
//! built, and an iteration is then three matrix–vector products into buffers the solver owns. The problem is
//! scaled first as OSQP scales it (sec. 5.1): ten passes of Ruiz equilibration of the variables
//! and the rows, then the cost by its mean column norm.
//!
//! Why not OSQP or Clarabel themselves: the `osqp` crate builds the C library with CMake, a
//! system tool the project's two-command set-up does not install, and Clarabel 0.11 (an interior
//! point method: no warm start) allocates in its timers on every solve, which the hot path must
//! not. `tests/qp.rs` checks this solver's answers against Clarabel's.
//!
//! Deterministic: the same problem data and warm start give the same iterates, bit for bit. The
//! iteration count is capped; termination is OSQP's (primal and dual residuals below
//! `ε_abs + ε_rel·scale`, checked every [`CHECK_EVERY`] iterations).

use nalgebra::{DMatrix, DVector};

/// The residuals are checked once in this many iterations (OSQP checks every 25 by default; the
/// washout's problems are small, and a check costs one product with `H`).
pub const CHECK_EVERY: u32 = 5;

const SIGMA: f64 = 1e-6;
const ALPHA: f64 = 1.6;
const EQUALITY_RHO_FACTOR: f64 = 1e3;
/// The steps ρ may take, as factors of the configured one: the system is inverted for each when
/// the solver is built, so adapting ρ costs nothing at solve time.
const RHO_LADDER: [f64; 5] = [0.01, 0.1, 1.0, 10.0, 100.0];
/// The configured ρ's place on the ladder.
const RHO_START: usize = 2;
const RUIZ_PASSES: usize = 10;

/// A problem the solver cannot be built for.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum QpError {
    /// The matrices' shapes do not agree.
    #[error("{what} is {rows}×{cols}, expected {expected}")]
    Shape {
        /// Which matrix.
        what: &'static str,
        /// Its rows.
        rows: usize,
        /// Its columns.
        cols: usize,
        /// What it should be.
        expected: String,
    },
    /// `H + σI + AᵀρA` is not positive definite (a non-finite entry, or `H` not positive
    /// semidefinite).
    #[error("the problem's Hessian is not positive semidefinite or has a non-finite entry")]
    NotConvex,
}

/// Settings fixed when the solver is built.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpSettings {
    /// The ADMM step on inequality rows, after scaling (OSQP's default 0.1).
    pub rho: f64,
    /// Iterations at most per solve.
    pub max_iterations: u32,
    /// Absolute tolerance on the scaled residuals.
    pub eps_abs: f64,
    /// Relative tolerance on the scaled residuals.
    pub eps_rel: f64,
}

impl Default for QpSettings {
    fn default() -> Self {
        Self {
            rho: 0.1,
            max_iterations: 400,
            eps_abs: 1e-4,
            eps_rel: 1e-4,
        }
    }
}

/// How a solve ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct QpOutcome {
    /// The residuals met the tolerances.
    pub converged: bool,
    /// Iterations taken.
    pub iterations: u32,
}

/// The solver, with its factorisation, its iterates (the warm start of the next solve) and its
/// work buffers.
#[derive(Debug, Clone)]
pub struct DenseQp {
    settings: QpSettings,
    /// `H` scaled by `cost_scale`.
    hessian: DMatrix<f64>,
    /// `A`, each row scaled by `row_scale`.
    constraints: DMatrix<f64>,
    /// `(H + σI + AᵀρA)⁻¹`, scaled, for each ρ of the ladder.
    inverses: Vec<DMatrix<f64>>,
    /// Which of them is in use (kept from one solve to the next, like the iterates).
    rho_index: usize,
    equality: Vec<bool>,
    cost_scale: f64,
    /// `x = D·x̂`: the solver iterates on `x̂`.
    var_scale: DVector<f64>,
    row_scale: DVector<f64>,
    /// The last solve's `x`, unscaled.
    solution: DVector<f64>,
    rho: DVector<f64>,
    x: DVector<f64>,
    z: DVector<f64>,
    y: DVector<f64>,
    // Work buffers.
    g: DVector<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
    rhs: DVector<f64>,
    x_tilde: DVector<f64>,
    z_tilde: DVector<f64>,
    row_work: DVector<f64>,
    col_work: DVector<f64>,
}

impl DenseQp {
    /// Builds the solver for `H` (n×n, symmetric positive semidefinite) and `A` (m×n); the rows
    /// flagged in `equality` are equalities (`l = u`) at every solve and get a stiffer step.
    pub fn new(
        hessian: &DMatrix<f64>,
        constraints: &DMatrix<f64>,
        equality: &[bool],
        settings: QpSettings,
    ) -> Result<Self, QpError> {
        let n = hessian.nrows();
        let m = constraints.nrows();
        if hessian.ncols() != n {
            return Err(QpError::Shape {
                what: "H",
                rows: n,
                cols: hessian.ncols(),
                expected: "square".into(),
            });
        }
        if constraints.ncols() != n || equality.len() != m {
            return Err(QpError::Shape {
                what: "A",
                rows: m,
                cols: constraints.ncols(),
                expected: format!("{}×{n}", equality.len()),
            });
        }
        // Ruiz equilibration of the KKT matrix [[H, Aᵀ], [A, 0]] (OSQP sec. 5.1): variables
        // scaled by D, rows by E, ten passes; then the cost by c.
        let mut var_scale = DVector::from_element(n, 1.0);
        let mut row_scale = DVector::from_element(m, 1.0);
        let mut scaled_hessian = hessian.clone();
        let mut scaled_constraints = constraints.clone();
        let inverse_sqrt = |norm: f64| {
            if norm > 1e-8 && norm.is_finite() {
                norm.sqrt().recip()
            } else {
                1.0
            }
        };
        for _ in 0..RUIZ_PASSES {
            let d = DVector::from_fn(n, |j, _| {
                let column = scaled_hessian
                    .column(j)
                    .amax()
                    .max(scaled_constraints.column(j).amax());
                inverse_sqrt(column)
            });
            let e = DVector::from_fn(m, |i, _| inverse_sqrt(scaled_constraints.row(i).amax()));
            for j in 0..n {
                for i in 0..n {
                    scaled_hessian[(i, j)] *= d[i] * d[j];
                }
                for i in 0..m {
                    scaled_constraints[(i, j)] *= e[i] * d[j];
                }
                var_scale[j] *= d[j];
            }
            for i in 0..m {
                row_scale[i] *= e[i];
            }
        }
        let mean_column =
            (0..n).map(|j| scaled_hessian.column(j).amax()).sum::<f64>() / n.max(1) as f64;
        let cost_scale = if mean_column > 1e-8 && mean_column.is_finite() {
            mean_column.recip()
        } else {
            1.0
        };
        scaled_hessian *= cost_scale;
        let rho_for = |factor: f64| {
            DVector::from_iterator(
                m,
                equality.iter().map(|&eq| {
                    let rho = settings.rho * factor;
                    if eq { rho * EQUALITY_RHO_FACTOR } else { rho }
                }),
            )
        };
        let inverses = RHO_LADDER
            .iter()
            .map(|&factor| {
                let rho = rho_for(factor);
                let mut kkt = scaled_hessian.clone();
                for i in 0..n {
                    kkt[(i, i)] += SIGMA;
                }
                let weighted = DMatrix::from_fn(m, n, |i, j| rho[i] * scaled_constraints[(i, j)]);
                kkt += scaled_constraints.transpose() * weighted;
                let inverse = kkt.cholesky().ok_or(QpError::NotConvex)?.inverse();
                if inverse.iter().any(|v| !v.is_finite()) {
                    return Err(QpError::NotConvex);
                }
                Ok(inverse)
            })
            .collect::<Result<Vec<_>, _>>()?;
        let rho = rho_for(RHO_LADDER[RHO_START]);
        Ok(Self {
            settings,
            hessian: scaled_hessian,
            constraints: scaled_constraints,
            inverses,
            rho_index: RHO_START,
            equality: equality.to_vec(),
            cost_scale,
            var_scale,
            row_scale,
            solution: DVector::zeros(n),
            rho,
            x: DVector::zeros(n),
            z: DVector::zeros(m),
            y: DVector::zeros(m),
            g: DVector::zeros(n),
            lower: DVector::zeros(m),
            upper: DVector::zeros(m),
            rhs: DVector::zeros(n),
            x_tilde: DVector::zeros(n),
            z_tilde: DVector::zeros(m),
            row_work: DVector::zeros(m),
            col_work: DVector::zeros(n),
        })
    }

    /// Variables.
    pub fn variables(&self) -> usize {
        self.x.len()
    }

    /// Constraint rows.
    pub fn rows(&self) -> usize {
        self.z.len()
    }

    /// The last solve's `x` (all zeros before the first).
    pub fn solution(&self) -> &DVector<f64> {
        &self.solution
    }

    /// Caps the iterations of the next solves (tests make a solver that cannot finish).
    #[cfg(test)]
    pub(crate) fn set_max_iterations(&mut self, max_iterations: u32) {
        self.settings.max_iterations = max_iterations;
    }

    /// Forgets the warm start: the next solve starts from zero.
    pub fn reset(&mut self) {
        self.x.fill(0.0);
        self.solution.fill(0.0);
        self.z.fill(0.0);
        self.y.fill(0.0);
    }

    /// Solves with linear cost `g` and bounds `l ≤ Ax ≤ u` (entries may be infinite), starting
    /// from the last solve's iterates. Allocates nothing.
    ///
    /// # Panics
    /// If a vector's length is not the problem's (a programming error, not data).
    pub fn solve(&mut self, g: &[f64], lower: &[f64], upper: &[f64]) -> QpOutcome {
        assert_eq!(g.len(), self.x.len(), "g has the problem's n entries");
        assert_eq!(lower.len(), self.z.len(), "l has the problem's m entries");
        assert_eq!(upper.len(), self.z.len(), "u has the problem's m entries");
        for (j, &raw) in g.iter().enumerate() {
            self.g[j] = raw * self.cost_scale * self.var_scale[j];
        }
        for i in 0..self.z.len() {
            self.lower[i] = lower[i] * self.row_scale[i];
            self.upper[i] = upper[i] * self.row_scale[i];
            self.z[i] = self.z[i].clamp(self.lower[i], self.upper[i].max(self.lower[i]));
        }
        let max_iterations = self.settings.max_iterations.max(1);
        for iteration in 1..=max_iterations {
            self.iterate();
            if (iteration % CHECK_EVERY == 0 || iteration == max_iterations) && self.converged() {
                self.unscale();
                return QpOutcome {
                    converged: true,
                    iterations: iteration,
                };
            }
        }
        self.unscale();
        QpOutcome {
            converged: false,
            iterations: max_iterations,
        }
    }

    fn unscale(&mut self) {
        for j in 0..self.x.len() {
            self.solution[j] = self.x[j] * self.var_scale[j];
        }
    }

    /// One ADMM iteration (OSQP Algorithm 1, steps 3–6).
    fn iterate(&mut self) {
        // rhs = σx − g + Aᵀ(ρ∘z − y)
        for i in 0..self.z.len() {
            self.row_work[i] = self.rho[i] * self.z[i] - self.y[i];
        }
        self.rhs
            .gemv_tr(1.0, &self.constraints, &self.row_work, 0.0);
        for j in 0..self.x.len() {
            self.rhs[j] += SIGMA * self.x[j] - self.g[j];
        }
        self.x_tilde
            .gemv(1.0, &self.inverses[self.rho_index], &self.rhs, 0.0);
        self.z_tilde
            .gemv(1.0, &self.constraints, &self.x_tilde, 0.0);
        for j in 0..self.x.len() {
            self.x[j] = ALPHA * self.x_tilde[j] + (1.0 - ALPHA) * self.x[j];
        }
        for i in 0..self.z.len() {
            let relaxed = ALPHA * self.z_tilde[i] + (1.0 - ALPHA) * self.z[i];
            let z_next = (relaxed + self.y[i] / self.rho[i]).clamp(self.lower[i], self.upper[i]);
            self.y[i] += self.rho[i] * (relaxed - z_next);
            self.z[i] = z_next;
        }
    }

    /// OSQP's termination test on the scaled problem; if it fails, ρ adapts to the residuals'
    /// balance (OSQP sec. 5.2: `ρ·√(r̂_prim/r̂_dual)`, each residual relative to its scale): by
    /// whole steps of the ladder toward that value, once it is a step or more away (moving on
    /// smaller imbalances made the iterations oscillate between steps).
    fn converged(&mut self) -> bool {
        let QpSettings {
            eps_abs, eps_rel, ..
        } = self.settings;
        // Primal: ‖Ax − z‖∞ ≤ ε_abs + ε_rel·max(‖Ax‖∞, ‖z‖∞).
        self.row_work.gemv(1.0, &self.constraints, &self.x, 0.0);
        let primal_scale = self.row_work.amax().max(self.z.amax());
        let mut primal: f64 = 0.0;
        for i in 0..self.z.len() {
            primal = primal.max((self.row_work[i] - self.z[i]).abs());
        }
        // Dual: ‖Hx + g + Aᵀy‖∞ ≤ ε_abs + ε_rel·max(‖Hx‖∞, ‖Aᵀy‖∞, ‖g‖∞).
        self.col_work.gemv(1.0, &self.hessian, &self.x, 0.0);
        let hx_norm = self.col_work.amax();
        self.rhs.gemv_tr(1.0, &self.constraints, &self.y, 0.0);
        let dual_scale = hx_norm.max(self.rhs.amax()).max(self.g.amax());
        let mut dual: f64 = 0.0;
        for j in 0..self.x.len() {
            dual = dual.max((self.col_work[j] + self.g[j] + self.rhs[j]).abs());
        }
        let primal_met = primal <= eps_abs + eps_rel * primal_scale;
        let dual_met = dual <= eps_abs + eps_rel * dual_scale;
        if primal_met && dual_met {
            return true;
        }
        let ratio = (primal / primal_scale.max(1e-30)) / (dual / dual_scale.max(1e-30)).max(1e-30);
        if ratio.is_finite() && ratio > 0.0 {
            // log10 of the ideal factor on ρ, in ladder steps (a factor of 10 each).
            let steps = (0.5 * ratio.log10()).trunc();
            let wanted = (self.rho_index as f64 + steps).clamp(0.0, (RHO_LADDER.len() - 1) as f64);
            let wanted = wanted as usize;
            if wanted != self.rho_index {
                self.set_rho(wanted);
            }
        }
        false
    }

    /// Moves ρ to step `index` of the ladder; the iterates stay.
    fn set_rho(&mut self, index: usize) {
        self.rho_index = index;
        let rho = self.settings.rho * RHO_LADDER[index];
        for (r, &eq) in self.rho.iter_mut().zip(&self.equality) {
            *r = if eq { rho * EQUALITY_RHO_FACTOR } else { rho };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `min ½‖x − c‖²` over the box `|x| ≤ 1`: the clamp of `c`.
    #[test]
    fn a_box_projection_is_the_clamp() {
        let n = 4;
        let h = DMatrix::identity(n, n);
        let a = DMatrix::identity(n, n);
        let mut qp = DenseQp::new(&h, &a, &[false; 4], QpSettings::default()).expect("builds");
        let c = [0.3, -2.0, 5.0, -0.9];
        let g: Vec<f64> = c.iter().map(|v| -v).collect();
        let outcome = qp.solve(&g, &[-1.0; 4], &[1.0; 4]);
        assert!(outcome.converged, "{outcome:?}");
        for (x, c) in qp.solution().iter().zip(c) {
            assert!((x - f64::clamp(c, -1.0, 1.0)).abs() < 1e-3, "{x} vs {c}");
        }
    }

    /// An equality row holds to the tolerance: `min x₁² + x₂²` with `x₁ + x₂ = 1` is `(½, ½)`.
    #[test]
    fn an_equality_row_holds() {
        let h = DMatrix::identity(2, 2) * 2.0;
        let a = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        let mut qp = DenseQp::new(&h, &a, &[true], QpSettings::default()).expect("builds");
        let outcome = qp.solve(&[0.0, 0.0], &[1.0], &[1.0]);
        assert!(outcome.converged, "{outcome:?}");
        assert!((qp.solution()[0] - 0.5).abs() < 1e-3);
        assert!((qp.solution()[1] - 0.5).abs() < 1e-3);
    }

    #[test]
    fn shapes_that_do_not_agree_are_refused() {
        let h = DMatrix::identity(2, 2);
        let a = DMatrix::identity(3, 3);
        assert!(matches!(
            DenseQp::new(&h, &a, &[false; 3], QpSettings::default()),
            Err(QpError::Shape { what: "A", .. })
        ));
        let not_convex = -DMatrix::identity(2, 2);
        assert_eq!(
            DenseQp::new(
                &not_convex,
                &DMatrix::zeros(0, 2),
                &[],
                QpSettings::default()
            )
            .err(),
            Some(QpError::NotConvex)
        );
    }
}
