//! The whole-body QP of section 4 of the paper, and where this planner goes beyond it.
//!
//! Decision variable: the generalized accelerations q̈ ∈ R⁷ of [x, y, z, α, θ1, θ2, θ3].
//! Each cycle [`Formulation`] turns the current state into two problems with fixed structure:
//!
//! * `hard` (section 4.2): the EE task J q̈ + J̇ q̇ = p̈_ref (eq. 8-9) as an equality;
//! * `soft` (section 4.1): the EE task as a weighted cost w ‖J q̈ + J̇ q̇ − p̈_ref‖², used for the
//!   `soft` mode and, with a much larger weight, for a relaxed `auto` cycle.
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
//!   height, yaw, J1..J3. It intersects eq. (11) on the predicted position, braking-distance
//!   bounds, velocity and acceleration limits, and the balance-continuity bound (13). Eq. (13) is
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

use nalgebra::{SMatrix, Vector3};
use shared_types::config::RollingForm;
use shared_types::NQ;

use bounds::{
    approach_bound, braking_bound, continuity_bound, intersect_by_priority,
    jerk_limited_braking_bound, jerk_limited_velocity_bound, position_bound, velocity_bound,
    Interval,
};
use problem::{DenseQp, Pattern};
use tita_model::kinematics::{coord, EeKinematics};

/// Number of bounded directions.
pub const N_DIR: usize = 6;

/// The bounded directions, in the order of `shared_types::msg::bound_bits`.
pub mod dir {
    pub const FORWARD: usize = 0;
    pub const HEIGHT: usize = 1;
    pub const YAW: usize = 2;
    pub const J1: usize = 3;
    pub const J2: usize = 4;
    pub const J3: usize = 5;
}

/// Rows of the hard problem: 3 EE equalities, 1 rolling equality, 2 per direction.
pub const HARD_ROWS: usize = 3 + 1 + 2 * N_DIR;
/// Rows of the soft problem: 1 rolling equality, 2 per direction.
pub const SOFT_ROWS: usize = 1 + 2 * N_DIR;
/// First bound row of the hard problem: direction `d` has +row ≤ hi at `HARD_FIRST_BOUND + 2d`
/// and −row ≤ −lo at the next row.
pub const HARD_FIRST_BOUND: usize = 4;
/// First bound row of the soft problem (laid out as in the hard one).
pub const SOFT_FIRST_BOUND: usize = 1;

/// Limits of each bounded direction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionLimits {
    /// Position range for height and J1..J3 (`None` for forward and yaw), m or rad.
    pub position: [Option<Interval>; N_DIR],
    /// Velocity limit, m/s or rad/s.
    pub velocity: [f64; N_DIR],
    /// Acceleration limit, m/s² or rad/s².
    pub accel: [f64; N_DIR],
    /// Fraction of `accel` the braking bounds assume.
    pub braking_fraction: f64,
}

/// Everything the formulation needs besides the state.
#[derive(Debug, Clone, PartialEq)]
pub struct QpParams {
    /// Control period Δt, s.
    pub dt_s: f64,
    pub rolling: RollingForm,
    pub limits: DirectionLimits,
    /// Eq. (13) bound per cycle for forward, height, yaw.
    pub epsilon: [f64; 3],
    /// Time constant of the torso height's approach to its limits, s (0: none).
    pub height_approach_s: f64,
    pub posture_weight: [f64; NQ],
    pub posture_kp: [f64; NQ],
    pub posture_kd: [f64; NQ],
    /// Nominal posture (only coordinates with K_p > 0 are pulled toward it).
    pub q_nominal: [f64; NQ],
    /// R of eq. (6), per (Δt²)²: the term entered is R/Δt⁴ (q⁺ − q_pre)².
    pub redundancy_weight: [f64; NQ],
}

/// The state a cycle starts from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleState {
    pub q: [f64; NQ],
    pub qd: [f64; NQ],
    /// The previous cycle's accelerations (q̈_pre of eq. 13).
    pub qdd_prev: [f64; NQ],
}

/// The per-direction intervals of one cycle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DirectionBounds {
    /// Row vector of each direction in q̈ (forward: [cos α⁺, sin α⁺, 0, ...]).
    pub rows: [[f64; NQ]; N_DIR],
    /// The admissible acceleration interval of each direction.
    pub intervals: [Interval; N_DIR],
    /// Bit `d` set: direction `d`'s intervals contradicted each other.
    pub conflicts: u32,
    /// The predicted heading α⁺ used for the forward and rolling rows, rad.
    pub heading_rad: f64,
}

/// Builds the per-cycle QPs.
#[derive(Debug, Clone, PartialEq)]
pub struct Formulation {
    pub params: QpParams,
}

impl Formulation {
    pub fn new(params: QpParams) -> Self {
        Self { params }
    }

    /// The predicted heading α⁺ = α + α̇ Δt.
    fn heading(&self, s: &CycleState) -> f64 {
        s.q[coord::YAW] + s.qd[coord::YAW] * self.params.dt_s
    }

    /// Intersected acceleration intervals of every direction.
    pub fn direction_bounds(&self, s: &CycleState) -> DirectionBounds {
        let p = &self.params;
        let dt = p.dt_s;
        let heading = self.heading(s);
        let (sin_a, cos_a) = heading.sin_cos();
        let mut rows = [[0.0; NQ]; N_DIR];
        rows[dir::FORWARD][coord::X] = cos_a;
        rows[dir::FORWARD][coord::Y] = sin_a;
        rows[dir::HEIGHT][coord::Z] = 1.0;
        rows[dir::YAW][coord::YAW] = 1.0;
        rows[dir::J1][coord::J1] = 1.0;
        rows[dir::J2][coord::J2] = 1.0;
        rows[dir::J3][coord::J3] = 1.0;
        let dot = |r: &[f64; NQ], v: &[f64; NQ]| r.iter().zip(v).map(|(a, b)| a * b).sum::<f64>();

        let mut intervals = [Interval::new(0.0, 0.0); N_DIR];
        let mut conflicts = 0;
        for d in 0..N_DIR {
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
            // Last and softest: the torso's height slows down toward its limits (see
            // `approach_bound`); never overrules the bounds above, nor counts as a conflict.
            if let (dir::HEIGHT, Some(range)) = (d, p.limits.position[d]) {
                if p.height_approach_s > 0.0 {
                    let approach =
                        approach_bound(pos, vel, range.lo, range.hi, p.height_approach_s, dt);
                    iv = iv.nearest_part(&approach);
                }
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
    fn rolling_row(&self, s: &CycleState, heading: f64) -> ([f64; 2], f64) {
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
    fn fill_common_cost(&self, s: &CycleState, qp: &mut DenseQp) {
        let p = &self.params;
        for i in 0..NQ {
            let w = p.posture_weight[i];
            let a_des = p.posture_kp[i] * (p.q_nominal[i] - s.q[i]) - p.posture_kd[i] * s.qd[i];
            // R/Δt⁴ ((q̇ + q̈Δt)Δt)² = R (q̈ + q̇/Δt)².
            let r = p.redundancy_weight[i];
            qp.p[(i, i)] += 2.0 * (w + r);
            qp.c[i] += -2.0 * w * a_des + 2.0 * r * s.qd[i] / p.dt_s;
        }
    }

    /// Writes rows `first..first + 2 N_DIR` of direction bounds: +row ≤ hi, −row ≤ −lo.
    fn fill_bounds(bounds: &DirectionBounds, first: usize, qp: &mut DenseQp) {
        for d in 0..N_DIR {
            let (up, down) = (first + 2 * d, first + 2 * d + 1);
            for j in 0..NQ {
                qp.a[(up, j)] = bounds.rows[d][j];
                qp.a[(down, j)] = -bounds.rows[d][j];
            }
            qp.b[up] = bounds.intervals[d].hi;
            qp.b[down] = -bounds.intervals[d].lo;
        }
    }

    /// The EE task's right-hand side r = p̈_ref − J̇ q̇.
    fn ee_rhs(ee: &EeKinematics, accel_ref: &Vector3<f64>) -> Vector3<f64> {
        accel_ref - ee.jdot_qd
    }

    /// The hard problem (EE task as equality).
    pub fn fill_hard(
        &self,
        s: &CycleState,
        ee: &EeKinematics,
        accel_ref: &Vector3<f64>,
        bounds: &DirectionBounds,
        qp: &mut DenseQp,
    ) {
        qp.clear();
        self.fill_common_cost(s, qp);
        let r = Self::ee_rhs(ee, accel_ref);
        for k in 0..3 {
            for j in 0..NQ {
                qp.a[(k, j)] = ee.jacobian[(k, j)];
            }
            qp.b[k] = r[k];
        }
        let (coef, rhs) = self.rolling_row(s, bounds.heading_rad);
        qp.a[(3, coord::X)] = coef[0];
        qp.a[(3, coord::Y)] = coef[1];
        qp.b[3] = rhs;
        Self::fill_bounds(bounds, HARD_FIRST_BOUND, qp);
    }

    /// The soft problem (EE task as a cost with weight `ee_weight`).
    pub fn fill_soft(
        &self,
        s: &CycleState,
        ee: &EeKinematics,
        accel_ref: &Vector3<f64>,
        bounds: &DirectionBounds,
        ee_weight: f64,
        qp: &mut DenseQp,
    ) {
        qp.clear();
        self.fill_common_cost(s, qp);
        let r = Self::ee_rhs(ee, accel_ref);
        let jt: SMatrix<f64, NQ, 3> = ee.jacobian.transpose();
        let jtj = jt * ee.jacobian;
        let jtr = jt * r;
        for i in 0..NQ {
            for j in 0..NQ {
                qp.p[(i, j)] += 2.0 * ee_weight * jtj[(i, j)];
            }
            qp.c[i] += -2.0 * ee_weight * jtr[i];
        }
        let (coef, rhs) = self.rolling_row(s, bounds.heading_rad);
        qp.a[(0, coord::X)] = coef[0];
        qp.a[(0, coord::Y)] = coef[1];
        qp.b[0] = rhs;
        Self::fill_bounds(bounds, SOFT_FIRST_BOUND, qp);
    }
}

/// Column of each direction's entries in a bound row (forward has two: x and y).
fn direction_columns(d: usize, col: usize) -> bool {
    match d {
        dir::FORWARD => col == coord::X || col == coord::Y,
        dir::HEIGHT => col == coord::Z,
        dir::YAW => col == coord::YAW,
        dir::J1 => col == coord::J1,
        dir::J2 => col == coord::J2,
        _ => col == coord::J3,
    }
}

/// An empty hard problem and its fixed sparsity patterns (P diagonal, A as laid out above).
pub fn hard_structure() -> (DenseQp, Pattern, Pattern) {
    let qp = DenseQp::zeros(NQ, HARD_ROWS, 4);
    let p = Pattern::new(NQ, NQ, |r, c| r == c);
    let a = Pattern::new(HARD_ROWS, NQ, |r, c| match r {
        0..=2 => true,
        3 => c == coord::X || c == coord::Y,
        _ => direction_columns((r - 4) / 2, c),
    });
    (qp, p, a)
}

/// An empty soft problem and its fixed sparsity patterns (P dense upper triangle).
pub fn soft_structure() -> (DenseQp, Pattern, Pattern) {
    let qp = DenseQp::zeros(NQ, SOFT_ROWS, 1);
    let p = Pattern::new(NQ, NQ, |r, c| r <= c);
    let a = Pattern::new(SOFT_ROWS, NQ, |r, c| match r {
        0 => c == coord::X || c == coord::Y,
        _ => direction_columns((r - 1) / 2, c),
    });
    (qp, p, a)
}
