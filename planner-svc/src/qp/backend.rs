//! The solver a planner cycle uses: the configured backend (`planner.solver.backend`) and, for
//! the active-set backend, Clarabel as the fallback of any solve it does not finish cleanly.
//!
//! "Cleanly" means an optimum or an infeasibility verdict (the proof of
//! [`ActiveSetOutcome::Infeasible`]); an iteration cap or numerical trouble hands the same
//! problem to Clarabel, and the hand-over is counted.

use shared_types::config::{SolverBackend, SolverConfig};

use super::active_set::{ActiveSetOutcome, ActiveSetSolver};
use super::interior_point::ClarabelSolver;
use super::problem::{DenseQp, Pattern};
use super::solver::{QpSolver, SolveReport, SolverError};

/// The configured backend with its Clarabel fallback, for problems of `N` variables.
#[derive(Debug)]
pub struct CycleSolver<const N: usize> {
    active_set: Option<ActiveSetSolver<N>>,
    clarabel: ClarabelSolver,
    used: SolverBackend,
    fallbacks: u64,
}

impl<const N: usize> CycleSolver<N> {
    /// Both solvers for problems shaped like `representative`, whose numbers also set
    /// Clarabel's equilibration (see [`ClarabelSolver::new`]).
    pub fn new(
        representative: &DenseQp,
        p_pattern: Pattern,
        a_pattern: Pattern,
        cfg: &SolverConfig,
    ) -> Result<Self, SolverError> {
        let active_set = match cfg.backend {
            SolverBackend::ActiveSet => Some(ActiveSetSolver::new(representative, cfg)?),
            SolverBackend::Clarabel => None,
        };
        Ok(Self {
            active_set,
            clarabel: ClarabelSolver::new(representative, p_pattern, a_pattern, cfg)?,
            used: cfg.backend,
            fallbacks: 0,
        })
    }

    /// The solver whose result the last solve reports.
    pub fn used(&self) -> SolverBackend {
        self.used
    }

    /// Solves handed to Clarabel because the active-set solver did not finish cleanly.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    /// The active-set solver's typed outcome of the last solve (`None` for the Clarabel
    /// backend).
    pub fn active_set_outcome(&self) -> Option<ActiveSetOutcome> {
        self.active_set.as_ref().map(ActiveSetSolver::outcome)
    }

    fn current(&self) -> &dyn QpSolver {
        match (&self.active_set, self.used) {
            (Some(s), SolverBackend::ActiveSet) => s,
            _ => &self.clarabel,
        }
    }
}

impl<const N: usize> QpSolver for CycleSolver<N> {
    fn solve(&mut self, qp: &DenseQp) -> Result<SolveReport, SolverError> {
        let mut iterations = 0;
        if let Some(s) = &mut self.active_set {
            let report = s.solve(qp)?;
            match s.outcome() {
                ActiveSetOutcome::Solved | ActiveSetOutcome::Infeasible { .. } => {
                    self.used = SolverBackend::ActiveSet;
                    return Ok(report);
                }
                ActiveSetOutcome::NumericalTrouble(_) | ActiveSetOutcome::IterationCap => {
                    self.fallbacks += 1;
                    iterations = report.iterations;
                }
            }
        }
        let report = self.clarabel.solve(qp)?;
        self.used = SolverBackend::Clarabel;
        Ok(SolveReport {
            outcome: report.outcome,
            iterations: iterations + report.iterations,
        })
    }

    fn x(&self) -> &[f64] {
        self.current().x()
    }

    fn z(&self) -> &[f64] {
        self.current().z()
    }

    fn row_active(&self, row: usize) -> bool {
        self.current().row_active(row)
    }
}
