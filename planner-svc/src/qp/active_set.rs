//! A dense dual active-set QP solver (Goldfarb & Idnani, "A numerically stable dual method for
//! solving strictly convex quadratic programs", Math. Programming 27, 1983) for the planner's
//! problems: `N` variables (7 for the paper's problem, 10 for the whole arm), a few equalities
//! (the EE task of eq. 8-9, the orientation task, rolling eq. 12) and one acceleration interval
//! per bounded direction (eq. 11, 13 and the braking/velocity bounds).
//!
//! The method starts from the unconstrained minimum of ½ xᵀPx + cᵀx (P is positive definite:
//! the posture weights are), takes the equalities into the active set first, then repeatedly
//! adds the most violated bound, dropping bounds whose multiplier would turn negative. Every
//! iterate is dual feasible, so the first primal feasible one is the optimum; a violated bound
//! that no step can satisfy proves infeasibility (its normal lies in the cone of the active
//! normals). Each interval enters as one constraint with a side (l ≤ cᵀx or cᵀx ≤ u): at most
//! one side is active, and the solver never sees the pair of opposite rows as two constraints.
//!
//! Linear algebra: nalgebra's fixed-size `SMatrix<f64, N, N>` (Cholesky of P, the factor
//! J = L⁻ᵀ updated by Givens reflections, the triangular R of the active normals), all on the
//! stack: the shapes are known at compile time, so nothing allocates and the loops unroll.
//! nalgebra is already the planner's algebra type; faer's dense routines work on heap-allocated,
//! dynamically sized matrices and pay off for far larger problems than 10 × 10.

// The factor updates index several arrays in step, as the paper writes them.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Cholesky, SMatrix, SVector};
use shared_types::config::SolverConfig;
use shared_types::msg::SolverOutcome;
use shared_types::N_ARM;

use super::problem::DenseQp;
use super::solver::{QpSolver, SolveReport, SolverError};

/// Largest number of equality rows: the tool's position and orientation (3 + 3), rolling, and
/// one to spare.
pub const MAX_EQ: usize = 8;
/// Largest number of intervals: one per bounded direction of the whole arm (forward, height,
/// yaw, J1..J6), with room for every row unpaired.
pub const MAX_INTERVALS: usize = 2 * (3 + N_ARM);
/// Largest number of constraint rows of a [`DenseQp`].
pub const MAX_ROWS: usize = MAX_EQ + 2 * MAX_INTERVALS;

/// ‖component of a normal outside the active normals' span‖ / ‖normal‖ (in the metric of P)
/// below which the normal counts as dependent on them.
const DEPENDENT_REL: f64 = 1e-11;

type Mat<const N: usize> = SMatrix<f64, N, N>;
type Vector<const N: usize> = SVector<f64, N>;

/// Which side of an interval a constraint is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// l ≤ cᵀx.
    Lower,
    /// cᵀx ≤ u.
    Upper,
}

/// A constraint of the active set.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Constraint {
    Equality(usize),
    Bound(usize, Side),
}

/// What went numerically wrong.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Trouble {
    /// The problem holds NaN (or an infinite cost or equality).
    NonFinite,
    /// P is not (numerically) positive definite.
    NotPositiveDefinite,
    /// The equality rows are (numerically) linearly dependent.
    DependentEqualities,
    /// A bound to be added was (numerically) dependent on the active set.
    DependentBound,
}

/// The typed outcome of one solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActiveSetOutcome {
    /// Optimal: x and the multipliers satisfy the KKT conditions.
    Solved,
    /// No point satisfies the constraints. `rows` has bit `i` set for each [`DenseQp`] row of
    /// the proof: the violated bound and the active rows its normal is a combination of.
    Infeasible { rows: u64 },
    /// The solve could not proceed reliably.
    NumericalTrouble(Trouble),
    /// More additions and removals than the configured cap.
    IterationCap,
}

impl ActiveSetOutcome {
    /// The outcome in the planner's wire vocabulary.
    pub fn solver_outcome(self) -> SolverOutcome {
        match self {
            Self::Solved => SolverOutcome::Solved,
            Self::Infeasible { .. } => SolverOutcome::PrimalInfeasible,
            Self::NumericalTrouble(_) => SolverOutcome::NumericalError,
            Self::IterationCap => SolverOutcome::MaxIterations,
        }
    }
}

/// One interval l ≤ cᵀx ≤ u and the [`DenseQp`] rows it came from.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Bound<const N: usize> {
    c: Vector<N>,
    lo: f64,
    hi: f64,
    upper_row: usize,
    lower_row: Option<usize>,
}

/// The Goldfarb-Idnani solver for problems of `N` variables, with fixed-capacity storage for
/// problems of one shape.
#[derive(Debug, Clone)]
pub struct ActiveSetSolver<const N: usize> {
    max_iter: u32,
    feas_tol: f64,
    // Shape fixed at construction.
    m: usize,
    n_eq: usize,
    n_bounds: usize,
    // The problem.
    g: Mat<N>,
    a: Vector<N>,
    eq: [Vector<N>; MAX_EQ],
    eq_rhs: [f64; MAX_EQ],
    bounds: [Bound<N>; MAX_INTERVALS],
    // The iteration.
    j: Mat<N>,
    r: Mat<N>,
    active: [Constraint; N],
    u: [f64; N],
    q: usize,
    bound_active: [Option<Side>; MAX_INTERVALS],
    // The result.
    x: [f64; N],
    z: [f64; MAX_ROWS],
    outcome: ActiveSetOutcome,
}

impl<const N: usize> ActiveSetSolver<N> {
    /// A solver for problems shaped like `qp` (`N` variables, its rows paired into intervals as
    /// [`DenseQp::intervals`] reads them).
    pub fn new(qp: &DenseQp, cfg: &SolverConfig) -> Result<Self, SolverError> {
        let n_bounds = qp.intervals().count();
        if qp.n() != N || qp.n_eq > MAX_EQ || n_bounds > MAX_INTERVALS {
            return Err(SolverError::Capacity {
                n: qp.n(),
                n_eq: qp.n_eq,
                intervals: n_bounds,
                max_n: N,
                max_eq: MAX_EQ,
                max_intervals: MAX_INTERVALS,
            });
        }
        let empty = Bound {
            c: Vector::<N>::zeros(),
            lo: 0.0,
            hi: 0.0,
            upper_row: 0,
            lower_row: None,
        };
        Ok(Self {
            max_iter: cfg.active_set_max_iter,
            feas_tol: cfg.active_set_feas_tol,
            m: qp.m(),
            n_eq: qp.n_eq,
            n_bounds,
            g: Mat::<N>::zeros(),
            a: Vector::<N>::zeros(),
            eq: [Vector::<N>::zeros(); MAX_EQ],
            eq_rhs: [0.0; MAX_EQ],
            bounds: [empty; MAX_INTERVALS],
            j: Mat::<N>::zeros(),
            r: Mat::<N>::zeros(),
            active: [Constraint::Equality(0); N],
            u: [0.0; N],
            q: 0,
            bound_active: [None; MAX_INTERVALS],
            x: [0.0; N],
            z: [0.0; MAX_ROWS],
            outcome: ActiveSetOutcome::NumericalTrouble(Trouble::NonFinite),
        })
    }

    /// The typed outcome of the last solve.
    pub fn outcome(&self) -> ActiveSetOutcome {
        self.outcome
    }

    /// Copies `qp` into the solver's storage (P from its upper triangle, as Clarabel reads it).
    fn load(&mut self, qp: &DenseQp) -> Result<bool, SolverError> {
        if qp.n() != N || qp.m() != self.m || qp.n_eq != self.n_eq {
            return Err(SolverError::Shape);
        }
        let mut finite = true;
        for i in 0..N {
            for k in 0..N {
                let v = qp.p[(i.min(k), i.max(k))];
                finite &= v.is_finite();
                self.g[(i, k)] = v;
            }
            self.a[i] = qp.c[i];
            finite &= qp.c[i].is_finite();
        }
        for e in 0..self.n_eq {
            for k in 0..N {
                self.eq[e][k] = qp.a[(e, k)];
                finite &= qp.a[(e, k)].is_finite();
            }
            self.eq_rhs[e] = qp.b[e];
            finite &= qp.b[e].is_finite();
        }
        let mut count = 0;
        for (slot, iv) in self.bounds.iter_mut().zip(qp.intervals()) {
            for k in 0..N {
                slot.c[k] = qp.a[(iv.upper_row, k)];
                finite &= slot.c[k].is_finite();
            }
            slot.lo = iv.lo;
            slot.hi = iv.hi;
            slot.upper_row = iv.upper_row;
            slot.lower_row = iv.lower_row;
            finite &= !iv.lo.is_nan() && !iv.hi.is_nan();
            count += 1;
        }
        if count != self.n_bounds {
            return Err(SolverError::Shape);
        }
        Ok(finite)
    }

    /// d = Jᵀ n.
    fn coordinates(&self, normal: &Vector<N>) -> Vector<N> {
        self.j.tr_mul(normal)
    }

    /// The primal step direction z = J₂ d₂ (columns q.. of J).
    fn primal_direction(&self, d: &Vector<N>) -> Vector<N> {
        let mut z = Vector::<N>::zeros();
        for k in self.q..N {
            z.axpy(d[k], &self.j.column(k), 1.0);
        }
        z
    }

    /// The dual step direction r = R⁻¹ d₁ over the active set.
    fn dual_direction(&self, d: &Vector<N>) -> [f64; N] {
        let mut r = [0.0; N];
        for i in (0..self.q).rev() {
            let mut s = d[i];
            for k in i + 1..self.q {
                s -= self.r[(i, k)] * r[k];
            }
            r[i] = s / self.r[(i, i)];
        }
        r
    }

    /// Adds the constraint whose coordinates are `d` (= Jᵀ n) to the factorisation: Givens
    /// reflections on J zero d below position q, d's head becomes R's new column. Returns
    /// `false` if the normal is dependent on the active ones.
    fn add(&mut self, mut d: Vector<N>, c: Constraint) -> bool {
        if self.q >= N {
            return false;
        }
        let norm = d.norm();
        for k in (self.q + 1..N).rev() {
            let h = d[k - 1].hypot(d[k]);
            if h == 0.0 {
                continue;
            }
            let (mut cc, mut ss) = (d[k - 1] / h, d[k] / h);
            d[k] = 0.0;
            if cc < 0.0 {
                cc = -cc;
                ss = -ss;
                d[k - 1] = -h;
            } else {
                d[k - 1] = h;
            }
            reflect_columns(&mut self.j, k - 1, k, cc, ss, 0..N);
        }
        if d[self.q].abs() <= DEPENDENT_REL * norm {
            return false;
        }
        for i in 0..=self.q {
            self.r[(i, self.q)] = d[i];
        }
        self.active[self.q] = c;
        if let Constraint::Bound(b, side) = c {
            self.bound_active[b] = Some(side);
        }
        self.q += 1;
        true
    }

    /// Removes active constraint `pos` and restores R's triangular form.
    fn drop_active(&mut self, pos: usize) {
        if let Constraint::Bound(b, _) = self.active[pos] {
            self.bound_active[b] = None;
        }
        for i in pos..self.q - 1 {
            self.active[i] = self.active[i + 1];
            self.u[i] = self.u[i + 1];
            for row in 0..N {
                self.r[(row, i)] = self.r[(row, i + 1)];
            }
        }
        for row in 0..N {
            self.r[(row, self.q - 1)] = 0.0;
        }
        self.u[self.q - 1] = 0.0;
        self.q -= 1;
        for k in pos..self.q {
            let h = self.r[(k, k)].hypot(self.r[(k + 1, k)]);
            if h == 0.0 {
                continue;
            }
            let (mut cc, mut ss) = (self.r[(k, k)] / h, self.r[(k + 1, k)] / h);
            self.r[(k + 1, k)] = 0.0;
            if cc < 0.0 {
                cc = -cc;
                ss = -ss;
                self.r[(k, k)] = -h;
            } else {
                self.r[(k, k)] = h;
            }
            let xny = ss / (1.0 + cc);
            for col in k + 1..self.q {
                let (t1, t2) = (self.r[(k, col)], self.r[(k + 1, col)]);
                self.r[(k, col)] = t1 * cc + t2 * ss;
                self.r[(k + 1, col)] = xny * (t1 + self.r[(k, col)]) - t2;
            }
            reflect_columns(&mut self.j, k, k + 1, cc, ss, 0..N);
        }
    }

    /// The most violated inactive bound: (bound, side, violation).
    fn most_violated(&self, x: &Vector<N>) -> Option<(usize, Side)> {
        let mut best: Option<(usize, Side)> = None;
        let mut worst = 0.0;
        for (i, b) in self.bounds[..self.n_bounds].iter().enumerate() {
            if self.bound_active[i].is_some() {
                continue;
            }
            let v = b.c.dot(x);
            let below = b.lo - v;
            let above = v - b.hi;
            if below > self.feas_tol * (1.0 + b.lo.abs()) && below > worst {
                worst = below;
                best = Some((i, Side::Lower));
            }
            if above > self.feas_tol * (1.0 + b.hi.abs()) && above > worst {
                worst = above;
                best = Some((i, Side::Upper));
            }
        }
        best
    }

    /// The [`DenseQp`] row of a constraint.
    fn row_of(&self, c: Constraint) -> usize {
        match c {
            Constraint::Equality(e) => e,
            Constraint::Bound(b, Side::Upper) => self.bounds[b].upper_row,
            Constraint::Bound(b, Side::Lower) => self.bounds[b].lower_row.unwrap_or(0),
        }
    }

    /// The Goldfarb-Idnani iteration; leaves x and the active set with their multipliers.
    fn iterate(&mut self, x: &mut Vector<N>, iterations: &mut u32) -> ActiveSetOutcome {
        let Some(chol) = Cholesky::new(self.g) else {
            return ActiveSetOutcome::NumericalTrouble(Trouble::NotPositiveDefinite);
        };
        let Some(l_inv) = chol.l().solve_lower_triangular(&Mat::<N>::identity()) else {
            return ActiveSetOutcome::NumericalTrouble(Trouble::NotPositiveDefinite);
        };
        self.j = l_inv.transpose();
        self.r = Mat::<N>::zeros();
        self.q = 0;
        self.u = [0.0; N];
        self.bound_active = [None; MAX_INTERVALS];
        // Unconstrained minimum x = −P⁻¹ c = −J Jᵀ c.
        *x = -(self.j * self.j.tr_mul(&self.a));

        // Equalities: full steps, never dropped.
        for e in 0..self.n_eq {
            let normal = self.eq[e];
            if normal.iter().all(|&v| v == 0.0) {
                // 0 = b: redundant, or a proof of infeasibility by itself.
                if self.eq_rhs[e].abs() <= self.feas_tol {
                    continue;
                }
                return ActiveSetOutcome::Infeasible { rows: 1 << e };
            }
            let d = self.coordinates(&normal);
            let z = self.primal_direction(&d);
            let r = self.dual_direction(&d);
            let curvature = z.dot(&normal);
            if curvature <= (DEPENDENT_REL * d.norm()).powi(2) {
                return ActiveSetOutcome::NumericalTrouble(Trouble::DependentEqualities);
            }
            let t = (self.eq_rhs[e] - normal.dot(x)) / curvature;
            x.axpy(t, &z, 1.0);
            for k in 0..self.q {
                self.u[k] -= t * r[k];
            }
            if !self.add(d, Constraint::Equality(e)) {
                return ActiveSetOutcome::NumericalTrouble(Trouble::DependentEqualities);
            }
            self.u[self.q - 1] = t;
        }

        // Bounds: add the most violated until none is.
        while let Some((b, side)) = self.most_violated(x) {
            let bound = self.bounds[b];
            let (normal, rhs) = match side {
                Side::Lower => (bound.c, bound.lo),
                Side::Upper => (-bound.c, -bound.hi),
            };
            let mut u_new = 0.0;
            loop {
                *iterations += 1;
                if *iterations > self.max_iter {
                    return ActiveSetOutcome::IterationCap;
                }
                let d = self.coordinates(&normal);
                let z = self.primal_direction(&d);
                let r = self.dual_direction(&d);
                let outside = d.rows(self.q, N - self.q).norm();
                // Full step: the new bound becomes satisfied with equality.
                let t_full = if outside > DEPENDENT_REL * d.norm() {
                    (rhs - normal.dot(x)) / z.dot(&normal)
                } else {
                    f64::INFINITY
                };
                // Partial step: the first active bound whose multiplier reaches zero.
                let mut t_partial = f64::INFINITY;
                let mut leaving = None;
                for k in 0..self.q {
                    if matches!(self.active[k], Constraint::Bound(..)) && r[k] > 0.0 {
                        let t = self.u[k] / r[k];
                        if t < t_partial {
                            t_partial = t;
                            leaving = Some(k);
                        }
                    }
                }
                if t_full.is_infinite() && t_partial.is_infinite() {
                    let mut rows = 1u64 << self.row_of(Constraint::Bound(b, side));
                    for k in 0..self.q {
                        if r[k] != 0.0 {
                            rows |= 1 << self.row_of(self.active[k]);
                        }
                    }
                    return ActiveSetOutcome::Infeasible { rows };
                }
                let t = t_full.min(t_partial);
                if t_full.is_finite() {
                    x.axpy(t, &z, 1.0);
                }
                for k in 0..self.q {
                    self.u[k] -= t * r[k];
                }
                u_new += t;
                match leaving {
                    Some(k) if t_partial < t_full => self.drop_active(k),
                    _ => {
                        if !self.add(d, Constraint::Bound(b, side)) {
                            return ActiveSetOutcome::NumericalTrouble(Trouble::DependentBound);
                        }
                        self.u[self.q - 1] = u_new;
                        break;
                    }
                }
            }
        }
        ActiveSetOutcome::Solved
    }
}

/// Applies the Givens reflection [[cc, ss], [ss, −cc]] to columns `a` and `b` of `m` over
/// `rows` (the update of Goldfarb & Idnani's section 4, in the form that saves a multiply).
fn reflect_columns<const N: usize>(
    m: &mut Mat<N>,
    a: usize,
    b: usize,
    cc: f64,
    ss: f64,
    rows: std::ops::Range<usize>,
) {
    let xny = ss / (1.0 + cc);
    for row in rows {
        let (t1, t2) = (m[(row, a)], m[(row, b)]);
        m[(row, a)] = t1 * cc + t2 * ss;
        m[(row, b)] = xny * (t1 + m[(row, a)]) - t2;
    }
}

impl<const N: usize> QpSolver for ActiveSetSolver<N> {
    fn solve(&mut self, qp: &DenseQp) -> Result<SolveReport, SolverError> {
        let finite = self.load(qp)?;
        let mut x = Vector::<N>::zeros();
        let mut iterations = 0;
        self.outcome = if finite {
            self.iterate(&mut x, &mut iterations)
        } else {
            ActiveSetOutcome::NumericalTrouble(Trouble::NonFinite)
        };
        self.z = [0.0; MAX_ROWS];
        if self.outcome == ActiveSetOutcome::Solved {
            if x.iter().all(|v| v.is_finite()) {
                for k in 0..self.q {
                    let c = self.active[k];
                    let row = self.row_of(c);
                    // P x + c = Σ u n over the active normals n; rows hold +c (upper side,
                    // n = −c), −c (lower side, n = c) and the equality's own normal.
                    self.z[row] = match c {
                        Constraint::Equality(_) => -self.u[k],
                        Constraint::Bound(..) => self.u[k],
                    };
                }
            } else {
                self.outcome = ActiveSetOutcome::NumericalTrouble(Trouble::NonFinite);
            }
        }
        self.x.copy_from_slice(x.as_slice());
        Ok(SolveReport {
            outcome: self.outcome.solver_outcome(),
            iterations,
        })
    }

    fn x(&self) -> &[f64] {
        &self.x
    }

    fn z(&self) -> &[f64] {
        &self.z[..self.m]
    }

    /// Active: the bound is in the final active set with a positive multiplier.
    fn row_active(&self, row: usize) -> bool {
        row >= self.n_eq && row < self.m && self.z[row] > 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::kkt::KktResiduals;
    use shared_types::config::Config;

    /// The paper's problem size.
    const N: usize = shared_types::NQ;

    fn cfg() -> SolverConfig {
        Config::default().planner.solver
    }

    /// min ½‖x − t‖² with 1 equality and bounds: the solution is known in closed form.
    #[test]
    fn projection_onto_a_box_with_an_equality() {
        // x0 + x1 = 1, each xi in [-1, 0.2] for i >= 2 and x0 <= 0.3.
        let mut qp = DenseQp::zeros(N, 1 + 2 * 6, 1);
        let target = [2.0, 0.0, 1.0, -3.0, 0.1, 0.0, 0.5];
        for i in 0..N {
            qp.p[(i, i)] = 1.0;
            qp.c[i] = -target[i];
        }
        qp.a[(0, 0)] = 1.0;
        qp.a[(0, 1)] = 1.0;
        qp.b[0] = 1.0;
        // Bound 0: x0 in [-1, 0.3]; bounds 1..5: x2..x6 in [-1, 0.2].
        let cols = [0, 2, 3, 4, 5, 6];
        for (d, &col) in cols.iter().enumerate() {
            let (up, down) = (1 + 2 * d, 2 + 2 * d);
            qp.a[(up, col)] = 1.0;
            qp.a[(down, col)] = -1.0;
            qp.b[up] = if d == 0 { 0.3 } else { 0.2 };
            qp.b[down] = 1.0;
        }
        let mut s = ActiveSetSolver::<N>::new(&qp, &cfg()).expect("solver");
        let rep = s.solve(&qp).expect("solve");
        assert_eq!(s.outcome(), ActiveSetOutcome::Solved);
        assert_eq!(rep.outcome, SolverOutcome::Solved);
        let want = [0.3, 0.7, 0.2, -1.0, 0.1, 0.0, 0.2];
        for (got, want) in s.x().iter().zip(want) {
            assert!((got - want).abs() < 1e-14, "{:?}", s.x());
        }
        let res = KktResiduals::evaluate(&qp, s.x(), s.z());
        assert!(res.holds(&qp, s.x(), 1e-13), "{res:?}");
        // Active: x0 upper (row 1), x2 upper (3), x3 lower (6), x6 upper (11).
        let active: Vec<usize> = (0..qp.m()).filter(|&r| s.row_active(r)).collect();
        assert_eq!(active, vec![1, 3, 6, 11]);
    }

    #[test]
    fn contradictory_equality_and_bound_are_infeasible() {
        let mut qp = DenseQp::zeros(N, 1 + 2, 1);
        for i in 0..N {
            qp.p[(i, i)] = 1.0;
        }
        // x0 + x1 = 4 with x0 <= 1 and x1 free... and x1 = 4 - x0 >= 3; add x0 + x1 <= 2 instead.
        qp.a[(0, 0)] = 1.0;
        qp.a[(0, 1)] = 1.0;
        qp.b[0] = 4.0;
        qp.a[(1, 0)] = 1.0;
        qp.a[(1, 1)] = 1.0;
        qp.a[(2, 0)] = -1.0;
        qp.a[(2, 1)] = -1.0;
        qp.b[1] = 2.0;
        qp.b[2] = 0.0;
        let mut s = ActiveSetSolver::<N>::new(&qp, &cfg()).expect("solver");
        let rep = s.solve(&qp).expect("solve");
        assert_eq!(rep.outcome, SolverOutcome::PrimalInfeasible);
        assert_eq!(s.outcome(), ActiveSetOutcome::Infeasible { rows: 0b011 });
    }

    #[test]
    fn indefinite_cost_and_nan_are_numerical_trouble() {
        let mut qp = DenseQp::zeros(N, 2, 0);
        qp.a[(0, 0)] = 1.0;
        qp.a[(1, 0)] = -1.0;
        let mut s = ActiveSetSolver::<N>::new(&qp, &cfg()).expect("solver");
        s.solve(&qp).expect("solve");
        assert_eq!(
            s.outcome(),
            ActiveSetOutcome::NumericalTrouble(Trouble::NotPositiveDefinite)
        );
        for i in 0..N {
            qp.p[(i, i)] = 1.0;
        }
        qp.c[3] = f64::NAN;
        s.solve(&qp).expect("solve");
        assert_eq!(
            s.outcome(),
            ActiveSetOutcome::NumericalTrouble(Trouble::NonFinite)
        );
    }

    #[test]
    fn iteration_cap_is_reported() {
        let mut qp = DenseQp::zeros(N, 2 * 3, 0);
        for i in 0..N {
            qp.p[(i, i)] = 1.0;
            qp.c[i] = -5.0;
        }
        for d in 0..3 {
            qp.a[(2 * d, d)] = 1.0;
            qp.a[(2 * d + 1, d)] = -1.0;
            qp.b[2 * d] = 1.0;
            qp.b[2 * d + 1] = 1.0;
        }
        let mut c = cfg();
        c.active_set_max_iter = 2;
        let mut s = ActiveSetSolver::<N>::new(&qp, &c).expect("solver");
        let rep = s.solve(&qp).expect("solve");
        assert_eq!(s.outcome(), ActiveSetOutcome::IterationCap);
        assert_eq!(rep.outcome, SolverOutcome::MaxIterations);
        c.active_set_max_iter = 3;
        let mut s = ActiveSetSolver::<N>::new(&qp, &c).expect("solver");
        s.solve(&qp).expect("solve");
        assert_eq!(s.outcome(), ActiveSetOutcome::Solved);
        for (got, want) in s.x().iter().zip([1.0, 1.0, 1.0, 5.0]) {
            assert!((got - want).abs() < 1e-14, "{:?}", s.x());
        }
    }

    #[test]
    fn zero_equality_rows_are_redundant_or_infeasible() {
        let mut qp = DenseQp::zeros(N, 2, 2);
        for i in 0..N {
            qp.p[(i, i)] = 1.0;
            qp.c[i] = 1.0;
        }
        qp.a[(0, 0)] = 1.0;
        let mut s = ActiveSetSolver::<N>::new(&qp, &cfg()).expect("solver");
        s.solve(&qp).expect("solve");
        assert_eq!(s.outcome(), ActiveSetOutcome::Solved);
        assert_eq!(s.x()[0], 0.0);
        assert_eq!(s.x()[1], -1.0);
        qp.b[1] = 1.0;
        s.solve(&qp).expect("solve");
        assert_eq!(s.outcome(), ActiveSetOutcome::Infeasible { rows: 0b10 });
    }

    #[test]
    fn too_large_problems_are_refused() {
        let qp = DenseQp::zeros(N, MAX_EQ + 1, MAX_EQ + 1);
        assert!(matches!(
            ActiveSetSolver::<N>::new(&qp, &cfg()),
            Err(SolverError::Capacity { .. })
        ));
    }
}
