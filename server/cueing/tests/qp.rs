//! The engine's QP solver ([`motion_cueing::qp::DenseQp`]) against Clarabel, an interior-point
//! solver kept by the Oxford Control group (the OSQP authors), on random convex problems with
//! inequality and equality rows: the same optimum, to the tolerance the ADMM iterates are asked
//! for; and the same answer, bit for bit, when asked twice.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus, ZeroConeT,
};
use motion_cueing::nalgebra::{DMatrix, DVector};
use motion_cueing::qp::{DenseQp, QpSettings};

/// A deterministic generator (splitmix64), so every run checks the same problems.
struct Random(u64);

impl Random {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// `min ½xᵀHx + gᵀx` with `l ≤ Ax ≤ u` on `inequalities` rows and `Ax = b` on `equalities`,
/// feasible by construction (the bounds are built around a point).
struct Problem {
    h: DMatrix<f64>,
    g: DVector<f64>,
    a: DMatrix<f64>,
    lower: DVector<f64>,
    upper: DVector<f64>,
    equality: Vec<bool>,
}

fn problem(random: &mut Random, n: usize, inequalities: usize, equalities: usize) -> Problem {
    let m = inequalities + equalities;
    let root = DMatrix::from_fn(n, n, |_, _| random.next());
    let h = root.transpose() * &root + DMatrix::identity(n, n) * 0.1;
    let g = DVector::from_fn(n, |_, _| 10.0 * random.next());
    let a = DMatrix::from_fn(m, n, |_, _| random.next());
    let point = DVector::from_fn(n, |_, _| 0.3 * random.next());
    let at_point = &a * &point;
    let equality: Vec<bool> = (0..m).map(|i| i >= inequalities).collect();
    let lower = DVector::from_fn(m, |i, _| {
        if equality[i] {
            at_point[i]
        } else {
            at_point[i] - 0.5 * (random.next() + 1.0)
        }
    });
    let upper = DVector::from_fn(m, |i, _| {
        if equality[i] {
            at_point[i]
        } else {
            at_point[i] + 0.5 * (random.next() + 1.0)
        }
    });
    Problem {
        h,
        g,
        a,
        lower,
        upper,
        equality,
    }
}

fn cost(p: &Problem, x: &DVector<f64>) -> f64 {
    0.5 * x.dot(&(&p.h * x)) + p.g.dot(x)
}

/// Clarabel's answer: `Ax ≤ u` and `−Ax ≤ −l` as nonnegative slacks, `Ax = b` as a zero cone.
fn clarabel(p: &Problem) -> DVector<f64> {
    let (n, m) = (p.h.nrows(), p.a.nrows());
    let mut triplets = (Vec::new(), Vec::new(), Vec::new());
    for j in 0..n {
        for i in 0..=j {
            triplets.0.push(i);
            triplets.1.push(j);
            triplets.2.push(p.h[(i, j)]);
        }
    }
    let hessian = CscMatrix::new_from_triplets(n, n, triplets.0, triplets.1, triplets.2);
    let inequalities: Vec<usize> = (0..m).filter(|&i| !p.equality[i]).collect();
    let equalities: Vec<usize> = (0..m).filter(|&i| p.equality[i]).collect();
    let mut rows = Vec::new();
    let mut b = Vec::new();
    for &i in &inequalities {
        rows.push((i, 1.0));
        b.push(p.upper[i]);
    }
    for &i in &inequalities {
        rows.push((i, -1.0));
        b.push(-p.lower[i]);
    }
    for &i in &equalities {
        rows.push((i, 1.0));
        b.push(p.lower[i]);
    }
    let mut triplets = (Vec::new(), Vec::new(), Vec::new());
    for (row, &(i, sign)) in rows.iter().enumerate() {
        for j in 0..n {
            triplets.0.push(row);
            triplets.1.push(j);
            triplets.2.push(sign * p.a[(i, j)]);
        }
    }
    let constraints =
        CscMatrix::new_from_triplets(rows.len(), n, triplets.0, triplets.1, triplets.2);
    let cones = [
        NonnegativeConeT(2 * inequalities.len()),
        ZeroConeT(equalities.len()),
    ];
    let settings = DefaultSettingsBuilder::default()
        .verbose(false)
        .build()
        .expect("settings");
    let q: Vec<f64> = p.g.iter().copied().collect();
    let mut solver = DefaultSolver::new(&hessian, &q, &constraints, &b, &cones, settings)
        .expect("a valid problem");
    solver.solve();
    assert_eq!(solver.solution.status, SolverStatus::Solved);
    DVector::from_vec(solver.solution.x.clone())
}

/// On 40 random problems (8 to 40 variables, up to 60 inequality and 4 equality rows) the
/// ADMM's optimum matches Clarabel's: cost within 1e-4 relative, solution within 1e-3 of its
/// largest entry, every row within 1e-4 of its bounds (the tolerance asked: 1e-6 on scaled
/// residuals, which the problem's scaling turns into about this).
#[test]
fn the_admm_optimum_is_clarabels() {
    let mut random = Random(7);
    for case in 0..40 {
        let n = 8 + case % 33;
        let p = problem(&mut random, n, (3 * n / 2).min(60), case % 5);
        let mut qp = DenseQp::new(
            &p.h,
            &p.a,
            &p.equality,
            QpSettings {
                rho: 0.1,
                max_iterations: 20_000,
                eps_abs: 1e-6,
                eps_rel: 1e-6,
            },
        )
        .expect("builds");
        let outcome = qp.solve(p.g.as_slice(), p.lower.as_slice(), p.upper.as_slice());
        assert!(outcome.converged, "case {case}: {outcome:?}");
        let ours = qp.solution().clone();
        let reference = clarabel(&p);
        let (c_ours, c_ref) = (cost(&p, &ours), cost(&p, &reference));
        assert!(
            (c_ours - c_ref).abs() <= 1e-4 * (1.0 + c_ref.abs()),
            "case {case}: cost {c_ours} vs Clarabel's {c_ref}"
        );
        let scale = reference.amax().max(1.0);
        assert!(
            (&ours - &reference).amax() <= 1e-3 * scale,
            "case {case}: solutions differ by {}",
            (&ours - &reference).amax()
        );
        let rows = &p.a * &ours;
        for i in 0..rows.len() {
            assert!(
                rows[i] >= p.lower[i] - 1e-4 && rows[i] <= p.upper[i] + 1e-4,
                "case {case}: row {i} = {} outside [{}, {}]",
                rows[i],
                p.lower[i],
                p.upper[i]
            );
        }
    }
}

/// Determinism: a fresh solver on the same problem gives the same bits, and so does the same
/// sequence of warm-started solves.
#[test]
fn the_same_problem_gives_the_same_bits() {
    let mut random = Random(11);
    let p = problem(&mut random, 30, 45, 2);
    let run = || {
        let mut qp = DenseQp::new(&p.h, &p.a, &p.equality, QpSettings::default()).expect("builds");
        let mut bits = Vec::new();
        for k in 0..5 {
            let g: Vec<f64> = p.g.iter().map(|v| v * (1.0 + 0.1 * f64::from(k))).collect();
            let outcome = qp.solve(&g, p.lower.as_slice(), p.upper.as_slice());
            bits.push(u64::from(outcome.iterations));
            bits.extend(qp.solution().iter().map(|v| v.to_bits()));
        }
        bits
    };
    assert_eq!(run(), run());
}
