//! The whole-body QP of section 4 of the paper, and where this planner goes beyond it.
//!
//! Decision variable: the generalized accelerations q̈ ∈ R⁷ of [x, y, z, α, θ1, θ2, θ3] (the
//! paper's problem), or q̈ ∈ R¹⁰ with θ4..θ6 (the whole arm, beyond the paper). Each cycle
//! [`Formulation`] turns the current state and the tool's task ([`ToolTask`]) into two problems
//! with fixed structure:
//!
//! * `hard` (section 4.2): the EE task J q̈ + J̇ q̇ = p̈_ref (eq. 8-9) as an equality;
//! * `soft` (section 4.1): the EE task as a weighted cost w ‖J q̈ + J̇ q̇ − p̈_ref‖², used for the
//!   `soft` mode and, with a much larger weight, for a relaxed `auto` cycle.
//!
//! The whole arm's problem adds three orientation rows to the tool's task (the angular part of
//! the pose Jacobian, about the tool's own axes, see [`crate::orientation`]): each an equality
//! of the hard problem, relaxed with the position, or a weighted cost in both problems. Rows a
//! mask leaves free are zero (the structure stays fixed).
//!
//! Both share:
//! * the redundancy term of eq. (6), Σ R_i (q⁺_i − q_pre,i)² on the prediction of eq. (7),
//!   plus an acceleration-level posture/damping task w ‖q̈ − q̈_des‖² with
//!   q̈_des = K_p (q_nom − q) − K_d q̇. The paper's term scales with Δt⁴ and cannot resolve the
//!   redundancy alone (the torso height drifted into its limit in a prototype); the posture task
//!   does, as in TSID-style controllers.
//! * the rolling constraint. Default: no lateral slip on the predicted velocity,
//!   −sin α⁺ ẋ⁺ + cos α⁺ ẏ⁺ = 0 with α⁺ = α + α̇Δt. The paper's eq. (12),
//!   x/cos α − y/sin α = 0, is singular at α = 0 and π/2 and constrains positions; it is kept,
//!   cross-multiplied (x⁺ sin α⁺ − y⁺ cos α⁺ = 0), as the option `rolling = "paper"`.
//! * one acceleration interval per bounded direction ([`bounds`]): forward (along the heading),
//!   height, yaw, and each arm joint (J1..J3, or J1..J6). It intersects eq. (11) on the
//!   predicted position, braking-distance bounds, velocity and acceleration limits, and the
//!   balance-continuity bound (13). Eq. (13) is
//!   applied to the forward acceleration in the heading frame rather than to world ẍ and ÿ: the
//!   world-frame acceleration of a turning base rotates, and bounding its change fights the
//!   rolling constraint. The lateral acceleration is fixed by the rolling constraint itself.

//!
//! Solvers ([`solver`] is their common interface): the dense Goldfarb-Idnani active-set method
//! ([`active_set`], the default), Clarabel's interior-point method ([`interior_point`], the
//! reference and the fallback), and the planner's combination of the two ([`backend`]).
//! [`record`] writes a solved instance for anyone to re-solve; [`dump`] hands solved cycles
//! from the real-time loop to a writer.

pub mod active_set;
pub mod backend;
pub mod bounds;
pub mod dump;
pub mod interior_point;
pub mod kkt;
pub mod problem;
pub mod record;
pub mod solver;

use nalgebra::{Rotation3, SMatrix, Vector3};
use shared_types::config::RollingForm;
use shared_types::{NQ, N_ARM};

use crate::orientation::OrientationMask;
use bounds::{
    approach_bound, braking_bound, continuity_bound, intersect_by_priority,
    jerk_limited_braking_bound, jerk_limited_velocity_bound, position_bound, velocity_bound,
    Interval,
};
use problem::{DenseQp, Pattern};
use tita_model::pose::coord;

/// Number of bounded directions of the paper's problem.
pub const N_DIR: usize = 6;
/// Number of variables of the whole arm's problem: torso x, y, z, yaw and J1..J6.
pub const NQ_ARM: usize = tita_model::pose::NQ_POSE;
/// Number of bounded directions of the whole arm's problem: forward, height, yaw, J1..J6.
pub const N_DIR_ARM: usize = 3 + N_ARM;

/// The bounded directions, in the order of `shared_types::msg::bound_bits`; arm joint k
/// (0-based) is direction `J1 + k`.
pub mod dir {
    pub const FORWARD: usize = 0;
    pub const HEIGHT: usize = 1;
    pub const YAW: usize = 2;
    pub const J1: usize = 3;
    pub const J2: usize = 4;
    pub const J3: usize = 5;
}

/// Rows of the tool's task: position (eq. 8-9) and, in the whole arm's problem, orientation.
pub const MAX_TASK_ROWS: usize = 6;

/// Whether a problem of `n` variables is the whole arm's (it plans the tool's orientation) or
/// the paper's: the one rule every size-dependent choice follows.
pub const fn plans_orientation(n: usize) -> bool {
    n > NQ
}

/// Rows of the tool's task in a problem of `n` variables: the paper's 7 carry the position, the
/// whole arm's 10 the orientation too.
pub const fn task_rows(n: usize) -> usize {
    if plans_orientation(n) {
        MAX_TASK_ROWS
    } else {
        3
    }
}

/// Rows of the paper's hard problem: 3 EE equalities, 1 rolling equality, 2 per direction.
pub const HARD_ROWS: usize = 3 + 1 + 2 * N_DIR;
/// Rows of the paper's soft problem: 1 rolling equality, 2 per direction.
pub const SOFT_ROWS: usize = 1 + 2 * N_DIR;
/// First bound row of the paper's hard problem: direction `d` has +row ≤ hi at
/// `HARD_FIRST_BOUND + 2d` and −row ≤ −lo at the next row (in general [`hard_first_bound`]).
pub const HARD_FIRST_BOUND: usize = hard_first_bound(NQ);
/// First bound row of the soft problem (laid out as in the hard one).
pub const SOFT_FIRST_BOUND: usize = 1;

/// First bound row of the hard problem of `n` variables: after the task rows and rolling.
pub const fn hard_first_bound(n: usize) -> usize {
    task_rows(n) + 1
}

/// Limits of each of the `D` bounded directions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionLimits<const D: usize = N_DIR> {
    /// Position range for height and the arm joints (`None` for forward and yaw), m or rad.
    pub position: [Option<Interval>; D],
    /// Velocity limit, m/s or rad/s.
    pub velocity: [f64; D],
    /// Acceleration limit, m/s² or rad/s².
    pub accel: [f64; D],
    /// Fraction of `accel` the braking bounds assume.
    pub braking_fraction: f64,
}

/// Everything the formulation of `N` variables and `D` directions needs besides the state.
#[derive(Debug, Clone, PartialEq)]
pub struct QpParams<const N: usize = NQ, const D: usize = N_DIR> {
    /// Control period Δt, s.
    pub dt_s: f64,
    pub rolling: RollingForm,
    pub limits: DirectionLimits<D>,
    /// Eq. (13) bound per cycle for forward, height, yaw.
    pub epsilon: [f64; 3],
    /// Time constant of the torso height's approach to its limits, s (0: none).
    pub height_approach_s: f64,
    /// Time constant of the arm joints' approach to their limits, s (0: none, the paper's
    /// problem). With the orientation task a wrist joint runs into its limit while the tool
    /// still turns; slowed down over this time instead of braked at the last moment, it hands
    /// its share of the motion to the other joints gradually, and the hard task stays feasible.
    pub joint_approach_s: f64,
    pub posture_weight: [f64; N],
    pub posture_kp: [f64; N],
    pub posture_kd: [f64; N],
    /// Nominal posture (only coordinates with K_p > 0 are pulled toward it).
    pub q_nominal: [f64; N],
    /// R of eq. (6), per (Δt²)²: the term entered is R/Δt⁴ (q⁺ − q_pre)².
    pub redundancy_weight: [f64; N],
}

/// The state a cycle starts from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleState<const N: usize = NQ> {
    pub q: [f64; N],
    pub qd: [f64; N],
    /// The previous cycle's accelerations (q̈_pre of eq. 13).
    pub qdd_prev: [f64; N],
}

/// The per-direction intervals of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionBounds<const N: usize = NQ, const D: usize = N_DIR> {
    /// Row vector of each direction in q̈ (forward: [cos α⁺, sin α⁺, 0, ...]).
    pub rows: [[f64; N]; D],
    /// The admissible acceleration interval of each direction.
    pub intervals: [Interval; D],
    /// Bit `d` set: direction `d`'s intervals contradicted each other.
    pub conflicts: u32,
    /// The predicted heading α⁺ used for the forward and rolling rows, rad.
    pub heading_rad: f64,
}

/// The tool's task of one cycle, row by row: row k asks `jacobian[k] · q̈ = rhs[k]`, as an
/// equality of the hard problem (`hard[k]`) or as the cost
/// `weight[k] (jacobian[k] · q̈ − rhs[k])²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolTask<const N: usize = NQ> {
    pub jacobian: [[f64; N]; MAX_TASK_ROWS],
    pub rhs: [f64; MAX_TASK_ROWS],
    pub hard: [bool; MAX_TASK_ROWS],
    /// The cost weight of a row that is not an equality; in the soft problem a hard row's
    /// weight is multiplied by the problem's EE weight (the relaxation).
    pub weight: [f64; MAX_TASK_ROWS],
}

impl<const N: usize> ToolTask<N> {
    /// The position task of eq. (8-9), J q̈ = p̈_ref − J̇ q̇, hard, relaxed with weight 1;
    /// no orientation rows.
    pub fn position(
        jacobian: &SMatrix<f64, 3, N>,
        jdot_qd: &Vector3<f64>,
        accel_ref: &Vector3<f64>,
    ) -> Self {
        let mut task = Self {
            jacobian: [[0.0; N]; MAX_TASK_ROWS],
            rhs: [0.0; MAX_TASK_ROWS],
            hard: [true; MAX_TASK_ROWS],
            weight: [1.0; MAX_TASK_ROWS],
        };
        let r = accel_ref - jdot_qd;
        for k in 0..3 {
            for j in 0..N {
                task.jacobian[k][j] = jacobian[(k, j)];
            }
            task.rhs[k] = r[k];
        }
        task
    }

    /// Adds the orientation rows (3..6): for each tool axis a = R e_k that `mask` controls,
    /// aᵀ J_ω q̈ = aᵀ (ω̇_ref − J̇_ω q̇); the other rows stay zero. `hard`: equalities relaxed
    /// with weight `weight`; otherwise costs of weight `weight` in both problems.
    #[allow(clippy::too_many_arguments)]
    pub fn with_orientation(
        mut self,
        angular_jacobian: &SMatrix<f64, 3, N>,
        angular_jdot_qd: &Vector3<f64>,
        rotation: &Rotation3<f64>,
        mask: OrientationMask,
        angular_accel_ref: &Vector3<f64>,
        hard: bool,
        weight: f64,
    ) -> Self {
        let r = angular_accel_ref - angular_jdot_qd;
        for k in 0..3 {
            let row = 3 + k;
            self.hard[row] = hard;
            self.weight[row] = weight;
            self.jacobian[row] = [0.0; N];
            self.rhs[row] = 0.0;
            if !mask.controls(k) {
                continue;
            }
            let axis = rotation * Vector3::ith(k, 1.0);
            let a_row = axis.transpose() * angular_jacobian;
            for j in 0..N {
                self.jacobian[row][j] = a_row[j];
            }
            self.rhs[row] = axis.dot(&r);
        }
        self
    }

    /// Whether an orientation row is an equality of the hard problem.
    pub fn has_hard_orientation(&self) -> bool {
        (3..MAX_TASK_ROWS).any(|k| self.hard[k] && self.jacobian[k].iter().any(|&v| v != 0.0))
    }

    /// The same task with its orientation rows as costs of weight `weight` (the position's
    /// rows unchanged): what a cycle tries when the hard problem with both is infeasible.
    pub fn orientation_weighted(mut self, weight: f64) -> Self {
        for k in 3..MAX_TASK_ROWS {
            self.hard[k] = false;
            self.weight[k] = weight;
        }
        self
    }
}

/// Builds the per-cycle QPs of `N` variables and `D` bounded directions (the paper's: 7 and 6;
/// the whole arm's: [`NQ_ARM`] and [`N_DIR_ARM`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Formulation<const N: usize = NQ, const D: usize = N_DIR> {
    pub params: QpParams<N, D>,
}

impl<const N: usize, const D: usize> Formulation<N, D> {
    /// Rows of the tool's task in this problem.
    const TASK_ROWS: usize = task_rows(N);

    /// The formulation of `params`. `N` and `D` must be the paper's (7, 6) or the whole arm's
    /// (10, 9): checked at compile time.
    pub fn new(params: QpParams<N, D>) -> Self {
        const {
            assert!(
                (N == NQ && D == N_DIR) || (N == NQ_ARM && D == N_DIR_ARM),
                "a formulation is the paper's (7, 6) or the whole arm's (10, 9)"
            )
        };
        Self { params }
    }

    /// The predicted heading α⁺ = α + α̇ Δt.
    fn heading(&self, s: &CycleState<N>) -> f64 {
        s.q[coord::YAW] + s.qd[coord::YAW] * self.params.dt_s
    }

    /// Intersected acceleration intervals of every direction.
    pub fn direction_bounds(&self, s: &CycleState<N>) -> DirectionBounds<N, D> {
        let p = &self.params;
        let dt = p.dt_s;
        let heading = self.heading(s);
        let (sin_a, cos_a) = heading.sin_cos();
        let mut rows = [[0.0; N]; D];
        rows[dir::FORWARD][coord::X] = cos_a;
        rows[dir::FORWARD][coord::Y] = sin_a;
        rows[dir::HEIGHT][coord::Z] = 1.0;
        rows[dir::YAW][coord::YAW] = 1.0;
        for (d, row) in rows.iter_mut().enumerate().skip(dir::J1) {
            row[coord::J1 + d - dir::J1] = 1.0;
        }
        let dot = |r: &[f64; N], v: &[f64; N]| r.iter().zip(v).map(|(a, b)| a * b).sum::<f64>();

        let mut intervals = [Interval::new(0.0, 0.0); D];
        let mut conflicts = 0;
        for d in 0..D {
            let pos = dot(&rows[d], &s.q);
            let vel = dot(&rows[d], &s.qd);
            let acc_prev = dot(&rows[d], &s.qdd_prev);
            let a_max = p.limits.accel[d];
            let brake = p.limits.braking_fraction * a_max;
            // The torso directions carry eq. (13).
            let epsilon = match d {
                dir::FORWARD => Some(p.epsilon[0]),
                dir::HEIGHT => Some(p.epsilon[1]),
                dir::YAW => Some(p.epsilon[2]),
                _ => None,
            };
            // Priority order: actuator, position (11), braking, velocity, continuity (13).
            // Under eq. (13) the acceleration changes at most ε per cycle, so braking and
            // velocity bounds take that jerk limit into account (see `bounds`).
            let mut list = [Interval::new(f64::NEG_INFINITY, f64::INFINITY); 5];
            list[0] = Interval::symmetric(a_max);
            let v_max = p.limits.velocity[d];
            match epsilon {
                Some(e) => {
                    let jerk = e / dt;
                    if let Some(range) = p.limits.position[d] {
                        list[1] = position_bound(pos, vel, range.lo, range.hi, dt);
                        list[2] = jerk_limited_braking_bound(
                            pos, vel, range.lo, range.hi, brake, e, a_max, dt,
                        );
                    }
                    list[3] = jerk_limited_velocity_bound(vel, v_max, jerk, dt);
                    list[4] = continuity_bound(acc_prev, e);
                }
                None => {
                    if let Some(range) = p.limits.position[d] {
                        list[1] = position_bound(pos, vel, range.lo, range.hi, dt);
                        list[2] = braking_bound(pos, vel, range.lo, range.hi, brake, 0.0, dt);
                    }
                    list[3] = velocity_bound(vel, v_max, dt);
                }
            }
            let (mut iv, conflict) = intersect_by_priority(&list);
            // Last and softest: the torso's height (and the arm's joints, if so configured) slow
            // down toward their limits (see `approach_bound`); never overrules the bounds
            // above, nor counts as a conflict.
            let approach_s = match d {
                dir::HEIGHT => p.height_approach_s,
                dir::FORWARD | dir::YAW => 0.0,
                _ => p.joint_approach_s,
            };
            if let (true, Some(range)) = (approach_s > 0.0, p.limits.position[d]) {
                let approach = approach_bound(pos, vel, range.lo, range.hi, approach_s, dt);
                iv = iv.nearest_part(&approach);
            }
            intervals[d] = iv;
            if conflict {
                conflicts |= 1 << d;
            }
        }
        DirectionBounds {
            rows,
            intervals,
            conflicts,
            heading_rad: heading,
        }
    }

    /// The rolling row's coefficients on (ẍ, ÿ) and its right-hand side.
    fn rolling_row(&self, s: &CycleState<N>, heading: f64) -> ([f64; 2], f64) {
        let dt = self.params.dt_s;
        let (sin_a, cos_a) = heading.sin_cos();
        let (x, y) = (s.q[coord::X], s.q[coord::Y]);
        let (xd, yd) = (s.qd[coord::X], s.qd[coord::Y]);
        match self.params.rolling {
            // −sin α⁺ (ẋ + ẍΔt) + cos α⁺ (ẏ + ÿΔt) = 0, divided by Δt.
            RollingForm::Velocity => ([-sin_a, cos_a], (sin_a * xd - cos_a * yd) / dt),
            // sin α⁺ x⁺ − cos α⁺ y⁺ = 0 with x⁺ = x + (ẋ + ẍΔt)Δt, divided by Δt².
            RollingForm::Paper => (
                [sin_a, -cos_a],
                -(sin_a * (x + xd * dt) - cos_a * (y + yd * dt)) / (dt * dt),
            ),
        }
    }

    /// Cost terms shared by both problems: posture/damping and eq. (6).
    fn fill_common_cost(&self, s: &CycleState<N>, qp: &mut DenseQp) {
        let p = &self.params;
        for i in 0..N {
            let w = p.posture_weight[i];
            let a_des = p.posture_kp[i] * (p.q_nominal[i] - s.q[i]) - p.posture_kd[i] * s.qd[i];
            // R/Δt⁴ ((q̇ + q̈Δt)Δt)² = R (q̈ + q̇/Δt)².
            let r = p.redundancy_weight[i];
            qp.p[(i, i)] += 2.0 * (w + r);
            qp.c[i] += -2.0 * w * a_des + 2.0 * r * s.qd[i] / p.dt_s;
        }
    }

    /// Adds w ‖row · q̈ − rhs‖² to the cost.
    fn add_weighted_row(row: &[f64; N], rhs: f64, w: f64, qp: &mut DenseQp) {
        for i in 0..N {
            for j in 0..N {
                qp.p[(i, j)] += 2.0 * w * row[i] * row[j];
            }
            qp.c[i] += -2.0 * w * rhs * row[i];
        }
    }

    /// Writes rows `first..first + 2 D` of direction bounds: +row ≤ hi, −row ≤ −lo.
    fn fill_bounds(bounds: &DirectionBounds<N, D>, first: usize, qp: &mut DenseQp) {
        for d in 0..D {
            let (up, down) = (first + 2 * d, first + 2 * d + 1);
            for j in 0..N {
                qp.a[(up, j)] = bounds.rows[d][j];
                qp.a[(down, j)] = -bounds.rows[d][j];
            }
            qp.b[up] = bounds.intervals[d].hi;
            qp.b[down] = -bounds.intervals[d].lo;
        }
    }

    /// The hard problem: the task's hard rows as equalities, its other rows as costs.
    pub fn fill_hard(
        &self,
        s: &CycleState<N>,
        task: &ToolTask<N>,
        bounds: &DirectionBounds<N, D>,
        qp: &mut DenseQp,
    ) {
        qp.clear();
        self.fill_common_cost(s, qp);
        for k in 0..Self::TASK_ROWS {
            if task.hard[k] {
                for j in 0..N {
                    qp.a[(k, j)] = task.jacobian[k][j];
                }
                qp.b[k] = task.rhs[k];
            } else {
                Self::add_weighted_row(&task.jacobian[k], task.rhs[k], task.weight[k], qp);
            }
        }
        let roll = Self::TASK_ROWS;
        let (coef, rhs) = self.rolling_row(s, bounds.heading_rad);
        qp.a[(roll, coord::X)] = coef[0];
        qp.a[(roll, coord::Y)] = coef[1];
        qp.b[roll] = rhs;
        Self::fill_bounds(bounds, hard_first_bound(N), qp);
    }

    /// The soft problem: every task row a cost, the hard ones with weight `ee_weight` times
    /// their own.
    pub fn fill_soft(
        &self,
        s: &CycleState<N>,
        task: &ToolTask<N>,
        bounds: &DirectionBounds<N, D>,
        ee_weight: f64,
        qp: &mut DenseQp,
    ) {
        qp.clear();
        self.fill_common_cost(s, qp);
        for k in 0..Self::TASK_ROWS {
            let w = if task.hard[k] {
                ee_weight * task.weight[k]
            } else {
                task.weight[k]
            };
            Self::add_weighted_row(&task.jacobian[k], task.rhs[k], w, qp);
        }
        let (coef, rhs) = self.rolling_row(s, bounds.heading_rad);
        qp.a[(0, coord::X)] = coef[0];
        qp.a[(0, coord::Y)] = coef[1];
        qp.b[0] = rhs;
        Self::fill_bounds(bounds, SOFT_FIRST_BOUND, qp);
    }

    /// Whether direction `d`'s bound rows hold column `col` (forward has two: x and y).
    fn direction_column(d: usize, col: usize) -> bool {
        match d {
            dir::FORWARD => col == coord::X || col == coord::Y,
            dir::HEIGHT => col == coord::Z,
            dir::YAW => col == coord::YAW,
            _ => col == coord::J1 + d - dir::J1,
        }
    }

    /// An empty hard problem and its fixed sparsity patterns: P diagonal when every task row
    /// is an equality (the paper's problem), its upper triangle when orientation rows may be
    /// costs; A as laid out above.
    pub fn hard_structure() -> (DenseQp, Pattern, Pattern) {
        let rows = Self::TASK_ROWS + 1 + 2 * D;
        let qp = DenseQp::zeros(N, rows, Self::TASK_ROWS + 1);
        let dense_p = Self::TASK_ROWS > 3;
        let p = Pattern::new(N, N, |r, c| r == c || (dense_p && r <= c));
        let a = Pattern::new(rows, N, |r, c| {
            if r < Self::TASK_ROWS {
                true
            } else if r == Self::TASK_ROWS {
                c == coord::X || c == coord::Y
            } else {
                Self::direction_column((r - hard_first_bound(N)) / 2, c)
            }
        });
        (qp, p, a)
    }

    /// An empty soft problem and its fixed sparsity patterns (P dense upper triangle).
    pub fn soft_structure() -> (DenseQp, Pattern, Pattern) {
        let rows = 1 + 2 * D;
        let qp = DenseQp::zeros(N, rows, 1);
        let p = Pattern::new(N, N, |r, c| r <= c);
        let a = Pattern::new(rows, N, |r, c| match r {
            0 => c == coord::X || c == coord::Y,
            _ => Self::direction_column((r - SOFT_FIRST_BOUND) / 2, c),
        });
        (qp, p, a)
    }
}

/// An empty hard problem of the paper's size and its patterns ([`Formulation::hard_structure`]).
pub fn hard_structure() -> (DenseQp, Pattern, Pattern) {
    Formulation::<NQ, N_DIR>::hard_structure()
}

/// An empty soft problem of the paper's size and its patterns ([`Formulation::soft_structure`]).
pub fn soft_structure() -> (DenseQp, Pattern, Pattern) {
    Formulation::<NQ, N_DIR>::soft_structure()
}
