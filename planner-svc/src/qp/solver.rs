//! The Clarabel interior-point solver, built once and updated in place every cycle.

use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, SolverStatus, SupportedConeT,
};
use shared_types::config::SolverConfig;
use shared_types::msg::SolverOutcome;

use super::problem::{DenseQp, Pattern};

/// Errors setting up or updating the solver (configuration or formulation defects, never a
/// per-cycle numerical outcome: those are [`SolverOutcome`]s).
#[derive(Debug, thiserror::Error)]
pub enum SolverError {
    #[error("Clarabel settings rejected: {0}")]
    Settings(String),
    #[error("Clarabel setup failed: {0}")]
    Setup(String),
    #[error("Clarabel in-place update failed: {0}")]
    Update(String),
    #[error("problem has a non-zero outside the fixed sparsity pattern (formulation bug)")]
    OutsidePattern,
}

/// The result of one solve. (Clarabel's own `solve_time` is not used: its timers accumulate
/// over the solves of a reused solver.)
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    pub outcome: SolverOutcome,
    pub iterations: u32,
}

/// One Clarabel solver with a fixed problem structure.
pub struct QpSolver {
    solver: DefaultSolver<f64>,
    p_pattern: Pattern,
    a_pattern: Pattern,
    p_values: Vec<f64>,
    a_values: Vec<f64>,
    c_values: Vec<f64>,
    b_values: Vec<f64>,
}

impl std::fmt::Debug for QpSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpSolver")
            .field("p_nnz", &self.p_pattern.nnz())
            .field("a_nnz", &self.a_pattern.nnz())
            .finish()
    }
}

/// Clarabel settings for a reusable solver with a fixed pattern.
///
/// Presolve and zero-dropping are off (chordal decomposition only acts on SDP cones), or in-place updates would be
/// refused. `time_limit` stays infinite: a finite limit's timer accumulates over the solves of
/// a reused solver and reports spurious time-outs; the iteration cap bounds the work instead.
fn settings(cfg: &SolverConfig) -> Result<DefaultSettings<f64>, SolverError> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .max_iter(cfg.max_iter)
        .tol_gap_abs(cfg.tol_gap_abs)
        .tol_gap_rel(cfg.tol_gap_rel)
        .tol_feas(cfg.tol_feas)
        .equilibrate_enable(cfg.equilibrate)
        .presolve_enable(false)
        .input_sparse_dropzeros(false)
        .max_threads(1)
        .build()
        .map_err(|e| SolverError::Settings(e.to_string()))
}

fn outcome(status: SolverStatus) -> SolverOutcome {
    match status {
        SolverStatus::Solved => SolverOutcome::Solved,
        SolverStatus::AlmostSolved => SolverOutcome::AlmostSolved,
        SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
            SolverOutcome::PrimalInfeasible
        }
        SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
            SolverOutcome::DualInfeasible
        }
        SolverStatus::MaxIterations => SolverOutcome::MaxIterations,
        SolverStatus::NumericalError | SolverStatus::InsufficientProgress => {
            SolverOutcome::NumericalError
        }
        _ => SolverOutcome::Other,
    }
}

impl QpSolver {
    /// Builds the solver for problems shaped like `qp`, whose Hessian's upper triangle and
    /// constraint matrix are stored at `p_pattern` and `a_pattern`.
    pub fn new(
        qp: &DenseQp,
        p_pattern: Pattern,
        a_pattern: Pattern,
        cfg: &SolverConfig,
    ) -> Result<Self, SolverError> {
        let p = p_pattern.to_csc(&qp.p);
        let a = a_pattern.to_csc(&qp.a);
        let cones = [
            SupportedConeT::ZeroConeT(qp.n_eq),
            SupportedConeT::NonnegativeConeT(qp.m() - qp.n_eq),
        ];
        let c_values: Vec<f64> = qp.c.iter().copied().collect();
        let b_values: Vec<f64> = qp.b.iter().copied().collect();
        let solver = DefaultSolver::new(&p, &c_values, &a, &b_values, &cones, settings(cfg)?)
            .map_err(|e| SolverError::Setup(e.to_string()))?;
        Ok(Self {
            solver,
            p_values: p.nzval.clone(),
            a_values: a.nzval.clone(),
            p_pattern,
            a_pattern,
            c_values,
            b_values,
        })
    }

    /// Loads `qp`'s numbers into the solver (no allocation) and solves.
    pub fn solve(&mut self, qp: &DenseQp) -> Result<SolveReport, SolverError> {
        if !self.a_pattern.covers(&qp.a) {
            return Err(SolverError::OutsidePattern);
        }
        self.p_pattern.gather(&qp.p, &mut self.p_values);
        self.a_pattern.gather(&qp.a, &mut self.a_values);
        for (dst, src) in self.c_values.iter_mut().zip(qp.c.iter()) {
            *dst = *src;
        }
        for (dst, src) in self.b_values.iter_mut().zip(qp.b.iter()) {
            *dst = *src;
        }
        let upd = |e: clarabel::solver::DataUpdateError| SolverError::Update(e.to_string());
        self.solver.update_P(&self.p_values).map_err(upd)?;
        self.solver.update_A(&self.a_values).map_err(upd)?;
        self.solver.update_q(&self.c_values).map_err(upd)?;
        self.solver.update_b(&self.b_values).map_err(upd)?;
        self.solver.solve();
        let sol = &self.solver.solution;
        let mut out = outcome(sol.status);
        if out.is_success() && !sol.x.iter().all(|v| v.is_finite()) {
            out = SolverOutcome::Other;
        }
        Ok(SolveReport {
            outcome: out,
            iterations: sol.iterations,
        })
    }

    /// The last solution's primal variables.
    pub fn x(&self) -> &[f64] {
        &self.solver.solution.x
    }

    /// The last solution's dual variables (one per constraint row).
    pub fn z(&self) -> &[f64] {
        &self.solver.solution.z
    }
}
