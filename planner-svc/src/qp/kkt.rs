//! An independent check of a QP solution: the Karush-Kuhn-Tucker conditions, computed from the
//! planner's own dense problem data, not from the solver's internal (scaled) copy or its report.
//!
//! For min ½xᵀPx + cᵀx s.t. A x + s = b, s ∈ {0}^{n_eq} × R₊^{m−n_eq}, a point (x, z) is optimal
//! iff P x + c + Aᵀ z = 0 (stationarity), A x = b on equality rows and A x ≤ b on the others
//! (primal feasibility), z ≥ 0 on inequality rows (dual feasibility) and z_i (b − A x)_i = 0
//! (complementary slackness).

use super::problem::DenseQp;
use nalgebra::DVector;

/// Largest violation of each KKT condition (absolute, in the problem's units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KktResiduals {
    pub stationarity: f64,
    pub primal: f64,
    pub dual: f64,
    pub complementarity: f64,
}

impl KktResiduals {
    /// Evaluates the conditions at primal `x` and dual `z`.
    pub fn evaluate(qp: &DenseQp, x: &[f64], z: &[f64]) -> Self {
        let x = DVector::from_column_slice(x);
        let z = DVector::from_column_slice(z);
        let stat = &qp.p * &x + &qp.c + qp.a.transpose() * &z;
        let ax = &qp.a * &x;
        let mut primal: f64 = 0.0;
        let mut dual: f64 = 0.0;
        let mut comp: f64 = 0.0;
        for i in 0..qp.m() {
            let slack = qp.b[i] - ax[i];
            if i < qp.n_eq {
                primal = primal.max(slack.abs());
            } else {
                primal = primal.max(-slack);
                dual = dual.max(-z[i]);
                comp = comp.max((z[i] * slack).abs());
            }
        }
        Self {
            stationarity: stat.amax(),
            primal,
            dual: dual.max(0.0),
            complementarity: comp,
        }
    }

    /// Whether every residual is below its tolerance. Stationarity is judged relative to the
    /// size of the gradient terms, the others absolutely.
    pub fn holds(&self, qp: &DenseQp, x: &[f64], tol: f64) -> bool {
        let x = DVector::from_column_slice(x);
        let scale = 1.0 + (&qp.p * &x).amax() + qp.c.amax();
        self.stationarity <= tol * scale
            && self.primal <= tol * (1.0 + qp.b.amax())
            && self.dual <= tol
            && self.complementarity <= tol * (1.0 + qp.b.amax())
    }
}
