//! One planner cycle: state in, whole-body command out.
//!
//! wake on a state → EE kinematics and reference → bounds → QP (hard / soft / relaxed) →
//! integrate (eq. 7) → command. A cycle whose solve fails never publishes the solver's output:
//! it brakes with bounded deceleration and says so.
//!
//! [`Planner`] is generic over its problem: `Planner<7, 6>` ([`Planner::new`]) plans the
//! paper's 7 coordinates (torso x, y, z, yaw and J1..J3, J4..J6 held) for the tool's position;
//! `Planner<10, 9>` ([`Planner::whole_arm`], beyond the paper) plans all six arm joints for the
//! tool's position and, when a task gives one, its orientation ([`crate::orientation`]).

use nalgebra::{Rotation3, SMatrix, Vector3};
use shared_types::config::{Config, EeTaskMode, OrientationMode};
use shared_types::msg::{task_flags, CycleMode, SolverOutcome, TaskKind, WholeBodyCommand};
use shared_types::{NQ, N_ARM};

use crate::orientation::{
    masked_goal, orientation_error, orientation_reference, rotation_log, OrientationGains,
    OrientationMask, OrientationSample, OrientationTrajectory,
};
use crate::qp::backend::CycleSolver;
use crate::qp::bounds::Interval;
use crate::qp::dump::CycleProblems;
use crate::qp::problem::DenseQp;
use crate::qp::record::{QpKind, QpRecord};
use crate::qp::solver::{QpSolver, SolveReport, SolverError};
use crate::qp::{
    dir, hard_first_bound, plans_orientation, CycleState, DirectionBounds, DirectionLimits,
    Formulation, QpParams, ToolTask, NQ_ARM, N_DIR, N_DIR_ARM, SOFT_FIRST_BOUND,
};
use crate::reach::ReachableHeights;
use crate::stream::{StreamLimits, TargetTracker};
use crate::trajectory::{ee_reference, EeReferenceGains, EeSample, MinimumJerk};
use shared_types::clock::{MonotonicClock, NoClock};
use tita_model::kinematics::WholeBodyKinematics;
use tita_model::pose::{coord, PoseKinematics, Tilt, NQ_POSE};
use tita_model::robot::PostureMismatch;
use tita_model::{ModelError, RobotModel};

/// Errors of the planner.
#[derive(Debug, thiserror::Error)]
pub enum PlannerError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    Config(#[from] PostureMismatch),
    #[error(transparent)]
    Solver(#[from] SolverError),
    #[error("state holds a non-finite value (coordinate {0}); cycle skipped")]
    NonFiniteState(usize),
    #[error("task target {0:?} is not finite")]
    NonFiniteTarget([f64; 3]),
    #[error("task duration {0} s is negative or not finite")]
    BadDuration(f64),
    #[error("task orientation is not a finite rotation")]
    NonFiniteOrientation,
    #[error("state's torso pitch or roll is not finite; cycle skipped")]
    NonFiniteTilt,
    #[error(
        "task asks for an orientation, which the paper's problem (J1..J3, J4..J6 held) cannot \
         plan; the whole arm's problem can"
    )]
    OrientationNeedsWholeArm,
}

/// The state a cycle plans from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannerInput<const N: usize = NQ> {
    /// Robot clock of the state, s.
    pub time_s: f64,
    /// Generalized coordinates [x, y, z, yaw, J1, ..]: J1..J3 (the paper's problem) or J1..J6.
    pub q: [f64; N],
    /// Their velocities.
    pub qd: [f64; N],
    /// The torso's measured pitch and roll: they place the arm in the whole arm's problem; the
    /// paper's takes the torso level.
    pub tilt: Tilt,
}

/// The tool orientation a task asks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ToolOrientation {
    /// The tool frame's orientation in the world.
    pub rotation: Rotation3<f64>,
    /// The rotations about the tool's axes that count (the others are free).
    pub mask: OrientationMask,
}

/// An order to the planner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskRequest {
    pub id: u64,
    pub kind: TaskKind,
    /// EE target in the world (ignored for `Stand`), m.
    pub target_m: [f64; 3],
    /// Trajectory duration; 0 lets the planner choose.
    pub duration_s: f64,
    /// EE-task formulation; `None` keeps the configured default.
    pub mode: Option<EeTaskMode>,
    /// When the sender sent it, on the sender's clock (any origin; a `Task`'s header stamp),
    /// s; `None` unknown. A stream's speed is estimated over these intervals.
    pub sent_s: Option<f64>,
    /// The tool's orientation (whole arm only); `None` leaves it free.
    pub orientation: Option<ToolOrientation>,
}

/// A running stream's next target (see [`Planner::stream_target`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StreamTarget {
    /// EE target in the world, m.
    pub target_m: [f64; 3],
    /// When the sender sent it, as [`TaskRequest::sent_s`], s.
    pub sent_s: Option<f64>,
    /// The stream's last target: it ends there.
    pub last: bool,
    /// The tool's orientation from this target on (whole arm only); `None` keeps the stream's.
    pub orientation: Option<ToolOrientation>,
}

/// What one cycle produced.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CycleOutput<const N: usize = NQ, const D: usize = N_DIR> {
    /// The accelerations applied (the QP's solution, or the braking fallback).
    pub qdd: [f64; N],
    /// Predicted position and velocity after the period, eq. (7).
    pub q_next: [f64; N],
    pub qd_next: [f64; N],
    pub mode: CycleMode,
    /// Outcome of the solve whose result was used (or of the last one tried).
    pub outcome: SolverOutcome,
    /// Iterations over all solves of the cycle.
    pub iterations: u32,
    /// Solver time over all solves of the cycle (by the clock given to
    /// [`Planner::step_timed`]), ns.
    pub solve_ns: u64,
    /// Bit `d`: direction `d`'s lower (upper) bound is active, i.e. its multiplier is positive
    /// at the solution used (none in a fallback cycle).
    pub active_lower: u32,
    pub active_upper: u32,
    pub bound_conflicts: u32,
    /// The intervals the QP was given (for independent checks).
    pub bounds: DirectionBounds<N, D>,
    pub ee_desired_m: [f64; 3],
    pub ee_position_m: [f64; 3],
    /// The measured tool orientation's error against the reference, about the axes the task's
    /// mask controls (0 without an orientation task), rad.
    pub orientation_error_rad: f64,
    /// The orientation reference of this cycle (`None` without an orientation task).
    pub orientation_desired: Option<Rotation3<f64>>,
    pub progress: f64,
}

/// Cycle counters since start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CycleCounters {
    pub solved: u64,
    pub relaxed: u64,
    pub failed: u64,
    /// Solves the active-set solver handed to Clarabel (see [`crate::qp::backend`]).
    pub solver_fallbacks: u64,
}

/// Where a task's EE reference comes from.
// By value, not boxed: a task starts on the real-time path, which allocates nothing.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
enum EeSource {
    /// A planned trajectory (a reach, a stand).
    Trajectory(MinimumJerk),
    /// A streamed target (`TaskKind::Track`).
    Stream(TargetTracker),
}

/// A task's orientation reference.
#[derive(Debug, Clone, Copy)]
struct Turn {
    trajectory: OrientationTrajectory,
    mask: OrientationMask,
    /// What the task asked for.
    target: Rotation3<f64>,
    /// Robot time the trajectory starts at (a stand keeps the running task's), s.
    start_time_s: f64,
}

#[derive(Debug, Clone, Copy)]
struct ActiveTask {
    id: u64,
    source: EeSource,
    turn: Option<Turn>,
    /// What the task asked for (a stand: where it holds; a stream: its newest target), m.
    target_m: Vector3<f64>,
    start_time_s: f64,
    mode: EeTaskMode,
    /// [`task_flags`] bits.
    flags: u32,
}

impl ActiveTask {
    /// The reference at robot time `time_s` without advancing a stream's (its last advance).
    fn reference(&self, time_s: f64) -> EeSample {
        match &self.source {
            EeSource::Trajectory(t) => t.sample(time_s - self.start_time_s),
            EeSource::Stream(s) => s.reference(),
        }
    }

    /// The reference of the cycle at robot time `time_s` (a stream's advanced once).
    fn advance(&mut self, time_s: f64) -> EeSample {
        match &mut self.source {
            EeSource::Trajectory(t) => t.sample(time_s - self.start_time_s),
            EeSource::Stream(s) => s.advance(time_s),
        }
    }

    fn goal_m(&self) -> Vector3<f64> {
        match &self.source {
            EeSource::Trajectory(t) => t.goal_m(),
            EeSource::Stream(s) => s.goal_m(),
        }
    }

    /// The orientation reference at robot time `time_s`.
    fn turn_reference(&self, time_s: f64) -> Option<(OrientationSample, OrientationMask)> {
        self.turn
            .map(|t| (t.trajectory.sample(time_s - t.start_time_s), t.mask))
    }
}

/// The orientation task's parameters (`planner.orientation`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrientationParams {
    pub gains: OrientationGains,
    pub mode: OrientationMode,
    pub weight: f64,
    pub relaxed_weight: f64,
    pub mean_speed_radps: f64,
}

/// The planner's own parameters, derived from the configuration and the model.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannerParams<const N: usize = NQ, const D: usize = N_DIR> {
    pub qp: QpParams<N, D>,
    pub orientation: OrientationParams,
    pub gains: EeReferenceGains,
    pub soft_ee_weight: f64,
    pub relaxed_ee_weight: f64,
    pub default_mode: EeTaskMode,
    /// The reach's duration when a task gives none ([`shared_types::config::TrajectoryConfig::reach_duration_s`]).
    pub trajectory: shared_types::config::TrajectoryConfig,
    /// How far inside the reachable EE heights an unreachable target is moved, m.
    pub reach_margin_m: f64,
    /// Lowest EE goal height, m.
    pub min_ee_height_m: f64,
    /// Plan an unreachable target's closest reachable point (else the target as given).
    pub closest_reachable: bool,
    pub hold_j456_rad: [f64; 3],
    /// `task.max_ee_jerk_mps3`.
    pub max_ee_jerk_mps3: f64,
    /// A streamed target's reference (`task.stream_*`).
    pub stream: StreamLimits,
}

/// How often, and by how much, the duration of a trajectory from a moving reference is
/// lengthened to bring its jerk within bounds (1.2^40: any start the limits allow).
const MAX_LENGTHENINGS: usize = 40;
const LENGTHENING: f64 = 1.2;

impl PlannerParams<NQ, N_DIR> {
    /// The paper's problem's, from the configuration; joint ranges from the model (URDF).
    pub fn new(cfg: &Config, model: &RobotModel) -> Self {
        Self::from_config(cfg, model)
    }
}

impl PlannerParams<NQ_ARM, N_DIR_ARM> {
    /// The whole arm's problem's, from the configuration; joint ranges from the model (URDF).
    pub fn whole_arm(cfg: &Config, model: &RobotModel) -> Self {
        Self::from_config(cfg, model)
    }
}

impl<const N: usize, const D: usize> PlannerParams<N, D> {
    /// The arm joints the problem plans (J1..J3 or J1..J6).
    const ARM_JOINTS: usize = N - 4;

    /// From the configuration (the first `N` of its per-coordinate arrays, the first `N − 4`
    /// of its per-joint ones); joint ranges from the model (URDF).
    fn from_config(cfg: &Config, model: &RobotModel) -> Self {
        let r = &cfg.robot;
        let p = &cfg.planner;
        let height = Interval::new(r.height_range_m[0], r.height_range_m[1]);
        let mut limits = DirectionLimits {
            position: [None; D],
            velocity: [0.0; D],
            accel: [0.0; D],
            braking_fraction: r.braking_fraction,
        };
        limits.position[dir::HEIGHT] = Some(height);
        let torso = [
            (
                dir::FORWARD,
                r.max_forward_speed_mps,
                r.max_forward_accel_mps2,
            ),
            (dir::HEIGHT, r.max_height_rate_mps, r.max_height_accel_mps2),
            (dir::YAW, r.max_yaw_rate_radps, r.max_yaw_accel_radps2),
        ];
        for (d, v, a) in torso {
            limits.velocity[d] = v;
            limits.accel[d] = a;
        }
        for k in 0..Self::ARM_JOINTS {
            let d = dir::J1 + k;
            let range = model.arm_ranges[k];
            limits.position[d] = Some(Interval::new(range.lower_rad, range.upper_rad));
            limits.velocity[d] = r.max_arm_speed_radps[k];
            limits.accel[d] = r.max_arm_accel_radps2[k];
        }
        let mut q_nominal = [0.0; N];
        q_nominal[coord::Z] = r.nominal_height_m;
        for k in 0..Self::ARM_JOINTS {
            q_nominal[coord::J1 + k] = if k < 3 {
                r.arm_home_rad[k]
            } else {
                r.arm_hold_j456_rad[k - 3]
            };
        }
        let first = |v: &[f64]| -> [f64; N] { std::array::from_fn(|i| v[i]) };
        let o = &p.orientation;
        Self {
            qp: QpParams {
                dt_s: cfg.timing.dt_s,
                rolling: p.rolling,
                limits,
                epsilon: p.epsilon,
                height_approach_s: p.height_approach_s,
                // The paper's problem holds J4..J6 and keeps its joint bounds as they were.
                joint_approach_s: if plans_orientation(N) {
                    o.joint_approach_s
                } else {
                    0.0
                },
                posture_weight: first(&p.posture_weight),
                posture_kp: first(&p.posture_kp),
                posture_kd: first(&p.posture_kd),
                q_nominal,
                redundancy_weight: first(&p.redundancy_weight),
            },
            orientation: OrientationParams {
                gains: OrientationGains {
                    kp: o.kp,
                    kd: o.kd,
                    error_max_rad: o.error_max_rad,
                    feedback_max_radps2: o.feedback_max_radps2,
                },
                mode: o.mode,
                weight: o.weight,
                relaxed_weight: o.relaxed_weight,
                mean_speed_radps: o.mean_speed_radps,
            },
            gains: EeReferenceGains {
                kp: p.ee_kp,
                kd: p.ee_kd,
                error_max_m: p.ee_error_max_m,
                feedback_max_mps2: p.ee_feedback_accel_max_mps2,
            },
            soft_ee_weight: p.soft_ee_weight,
            relaxed_ee_weight: p.relaxed_ee_weight,
            default_mode: p.mode,
            trajectory: p.trajectory.clone(),
            reach_margin_m: p.trajectory.reach_margin_m,
            min_ee_height_m: p.trajectory.min_ee_height_m,
            closest_reachable: p.trajectory.closest_reachable,
            hold_j456_rad: r.arm_hold_j456_rad,
            max_ee_jerk_mps3: cfg.task.max_ee_jerk_mps3,
            stream: StreamLimits {
                bandwidth_hz: cfg.task.stream_bandwidth_hz,
                max_speed_mps: cfg.task.stream_max_speed_mps,
                max_accel_mps2: cfg.task.stream_max_accel_mps2,
                max_jerk_mps3: cfg.task.max_ee_jerk_mps3,
                timeout_s: cfg.task.stream_timeout_s,
            },
        }
    }
}

/// The tool's state at one cycle, over the problem's `N` coordinates.
#[derive(Debug, Clone, Copy)]
struct ToolState<const N: usize> {
    position_m: Vector3<f64>,
    velocity_mps: Vector3<f64>,
    linear_jacobian: SMatrix<f64, 3, N>,
    linear_jdot_qd: Vector3<f64>,
    /// The angular part (the whole arm's problem only).
    angular: Option<ToolAngular<N>>,
}

/// The tool's orientation, angular velocity, angular Jacobian rows and angular J̇q̇.
#[derive(Debug, Clone, Copy)]
struct ToolAngular<const N: usize> {
    rotation: Rotation3<f64>,
    velocity_radps: Vector3<f64>,
    jacobian: SMatrix<f64, 3, N>,
    jdot_qd: Vector3<f64>,
}

/// The whole-body planner over `N` coordinates and `D` bounded directions (see the module doc).
#[derive(Debug)]
pub struct Planner<const N: usize = NQ, const D: usize = N_DIR> {
    /// The paper's kinematics (J4..J6 held): reachable heights, and the tool of `Planner<7, 6>`.
    kin: WholeBodyKinematics,
    /// The whole arm's kinematics: the tool of `Planner<10, 9>`.
    pose: PoseKinematics,
    params: PlannerParams<N, D>,
    formulation: Formulation<N, D>,
    hard_qp: DenseQp,
    hard: CycleSolver<N>,
    soft_qp: DenseQp,
    soft: CycleSolver<N>,
    /// Outcome of the hard and the soft solve of the last cycle (`None`: not solved).
    last_solves: [Option<SolverOutcome>; 2],
    task: Option<ActiveTask>,
    pending: Option<TaskRequest>,
    /// The running stream's newest target, for the next cycle.
    stream_update: Option<StreamTarget>,
    qdd_prev: [f64; N],
    counters: CycleCounters,
    ee_offset_m: Vector3<f64>,
    /// Rotation vector turning the orientation reference, rad (see
    /// [`Planner::set_orientation_offset`]).
    orientation_offset_rad: Vector3<f64>,
    reach: ReachableHeights,
}

impl Planner<NQ, N_DIR> {
    /// The paper's planner (7 coordinates, J4..J6 held) for the configuration and URDF text;
    /// builds both solvers once.
    pub fn new(cfg: &Config, urdf: &str) -> Result<Self, PlannerError> {
        let model = RobotModel::from_urdf_str(urdf)?;
        let params = PlannerParams::new(cfg, &model);
        Self::build(cfg, model, params)
    }
}

impl Planner<NQ_ARM, N_DIR_ARM> {
    /// The whole arm's planner (10 coordinates, the tool's position and orientation) for the
    /// configuration and URDF text; builds both solvers once.
    pub fn whole_arm(cfg: &Config, urdf: &str) -> Result<Self, PlannerError> {
        let model = RobotModel::from_urdf_str(urdf)?;
        let params = PlannerParams::whole_arm(cfg, &model);
        Self::build(cfg, model, params)
    }
}

impl<const N: usize, const D: usize> Planner<N, D> {
    /// Whether this planner plans the tool's orientation (the whole arm's problem).
    pub const PLANS_ORIENTATION: bool = plans_orientation(N);

    fn build(
        cfg: &Config,
        model: RobotModel,
        params: PlannerParams<N, D>,
    ) -> Result<Self, PlannerError> {
        model.check_postures(&cfg.robot)?;
        let pose = PoseKinematics::new(model.clone());
        let kin = WholeBodyKinematics::new(model, params.hold_j456_rad);
        let position = &params.qp.limits.position;
        let range = |i: usize| position[i].unwrap_or(Interval::new(0.0, 0.0));
        let reach = ReachableHeights::new(
            &kin,
            range(dir::HEIGHT),
            range(dir::J2),
            range(dir::J3),
            params.reach_margin_m,
            params.min_ee_height_m,
        );
        let formulation = Formulation::new(params.qp.clone());
        // The solvers are built from the problems of the robot standing at rest at home (a
        // representative problem sets Clarabel's equilibration; an all-zero one would not).
        let q0 = params.qp.q_nominal;
        let mut home = [0.0; N];
        home[..NQ].copy_from_slice(&tita_model::home_configuration(&cfg.robot));
        home[NQ..].copy_from_slice(&q0[NQ..]);
        let rest = CycleState {
            q: home,
            qd: [0.0; N],
            qdd_prev: [0.0; N],
        };
        let input = PlannerInput {
            time_s: 0.0,
            q: home,
            qd: [0.0; N],
            tilt: Tilt::default(),
        };
        let tool0 = Self::tool_state(&kin, &pose, &input);
        let bounds0 = formulation.direction_bounds(&rest);
        let mut task0 = ToolTask::position(
            &tool0.linear_jacobian,
            &tool0.linear_jdot_qd,
            &Vector3::zeros(),
        );
        if let Some(a) = &tool0.angular {
            task0 = task0.with_orientation(
                &a.jacobian,
                &a.jdot_qd,
                &a.rotation,
                OrientationMask::ALL,
                &Vector3::zeros(),
                params.orientation.mode == OrientationMode::Hard,
                params.orientation.relaxed_weight,
            );
        }
        let (mut hard_qp, hp, ha) = Formulation::<N, D>::hard_structure();
        formulation.fill_hard(&rest, &task0, &bounds0, &mut hard_qp);
        let hard = CycleSolver::new(&hard_qp, hp, ha, &cfg.planner.solver)?;
        let (mut soft_qp, sp, sa) = Formulation::<N, D>::soft_structure();
        formulation.fill_soft(
            &rest,
            &task0,
            &bounds0,
            params.relaxed_ee_weight,
            &mut soft_qp,
        );
        let soft = CycleSolver::new(&soft_qp, sp, sa, &cfg.planner.solver)?;
        Ok(Self {
            kin,
            pose,
            params,
            formulation,
            hard_qp,
            hard,
            soft_qp,
            soft,
            last_solves: [None; 2],
            task: None,
            pending: None,
            stream_update: None,
            qdd_prev: [0.0; N],
            counters: CycleCounters::default(),
            ee_offset_m: Vector3::zeros(),
            orientation_offset_rad: Vector3::zeros(),
            reach,
        })
    }

    /// The tool's state at `input`: the paper's position kinematics for 7 coordinates, the
    /// whole arm's pose kinematics (with the measured tilt) for 10.
    fn tool_state(
        kin: &WholeBodyKinematics,
        pose: &PoseKinematics,
        input: &PlannerInput<N>,
    ) -> ToolState<N> {
        let copy = |v: &[f64; N]| -> [f64; NQ_POSE] {
            std::array::from_fn(|i| v.get(i).copied().unwrap_or(0.0))
        };
        let columns = |m: &dyn Fn(usize, usize) -> f64| SMatrix::<f64, 3, N>::from_fn(m);
        if Self::PLANS_ORIENTATION {
            let e = pose.evaluate(&copy(&input.q), &copy(&input.qd), input.tilt);
            ToolState {
                position_m: e.position_m,
                velocity_mps: e.twist.fixed_rows::<3>(0).into_owned(),
                linear_jacobian: columns(&|r, c| e.jacobian[(r, c)]),
                linear_jdot_qd: e.jdot_qd.fixed_rows::<3>(0).into_owned(),
                angular: Some(ToolAngular {
                    rotation: e.rotation,
                    velocity_radps: e.twist.fixed_rows::<3>(3).into_owned(),
                    jacobian: columns(&|r, c| e.jacobian[(3 + r, c)]),
                    jdot_qd: e.jdot_qd.fixed_rows::<3>(3).into_owned(),
                }),
            }
        } else {
            let q: [f64; NQ] = std::array::from_fn(|i| input.q[i]);
            let qd: [f64; NQ] = std::array::from_fn(|i| input.qd[i]);
            let e = kin.evaluate(&q, &qd);
            ToolState {
                position_m: e.position_m,
                velocity_mps: e.velocity_mps,
                linear_jacobian: columns(&|r, c| e.jacobian[(r, c)]),
                linear_jdot_qd: e.jdot_qd,
                angular: None,
            }
        }
    }

    /// The paper's kinematics (J4..J6 held at `robot.arm_hold_j456_rad`, torso level): the
    /// tool of the paper's problem; for the whole arm's, what its reachable heights come from.
    pub fn kinematics(&self) -> &WholeBodyKinematics {
        &self.kin
    }

    /// The whole arm's kinematics (all six joints, the measured tilt): the tool of the whole
    /// arm's problem.
    pub fn pose_kinematics(&self) -> &PoseKinematics {
        &self.pose
    }

    /// The parameters in use.
    pub fn params(&self) -> &PlannerParams<N, D> {
        &self.params
    }

    /// Counters since start.
    pub fn counters(&self) -> CycleCounters {
        CycleCounters {
            solver_fallbacks: self.hard.fallbacks() + self.soft.fallbacks(),
            ..self.counters
        }
    }

    /// Id of the running task (0 before any).
    pub fn task_id(&self) -> u64 {
        self.task.map_or(0, |t| t.id)
    }

    /// [`task_flags`] bits of the running task.
    pub fn task_flags(&self) -> u32 {
        self.task.map_or(0, |t| t.flags)
    }

    /// The target the running task asked for and the goal its trajectory drives to (the
    /// target's closest reachable point), m.
    pub fn task_target_and_goal_m(&self) -> Option<([f64; 3], [f64; 3])> {
        self.task.map(|t| (t.target_m.into(), t.goal_m().into()))
    }

    /// The orientation the running task asked for and its mask (`None`: the orientation is
    /// free).
    pub fn task_orientation(&self) -> Option<(Rotation3<f64>, OrientationMask)> {
        self.task.and_then(|t| t.turn).map(|t| (t.target, t.mask))
    }

    /// Duration of the running task's trajectory (0 while it follows a stream), s.
    pub fn task_duration_s(&self) -> f64 {
        match self.task.map(|t| t.source) {
            Some(EeSource::Trajectory(t)) => t.duration_s(),
            _ => 0.0,
        }
    }

    /// The running task follows a stream that has gone silent (its reference is held).
    pub fn stream_silent(&self) -> bool {
        matches!(self.task.map(|t| t.source), Some(EeSource::Stream(s)) if s.silent())
    }

    /// The running stream's next target (a last one: the stream ends there and the EE comes
    /// to rest on it), taken at the next cycle. Returns whether it replaced one that had not
    /// been taken yet (a stream faster than the loop).
    pub fn stream_target(&mut self, target: StreamTarget) -> Result<bool, PlannerError> {
        if !target.target_m.iter().all(|v| v.is_finite()) {
            return Err(PlannerError::NonFiniteTarget(target.target_m));
        }
        if let Some(o) = &target.orientation {
            if !Self::PLANS_ORIENTATION {
                return Err(PlannerError::OrientationNeedsWholeArm);
            }
            if !o.rotation.matrix().iter().all(|v| v.is_finite()) {
                return Err(PlannerError::NonFiniteOrientation);
            }
        }
        Ok(self.stream_update.replace(target).is_some())
    }

    /// The EE heights the robot can reach.
    pub fn reachable_heights(&self) -> &ReachableHeights {
        &self.reach
    }

    /// The problems of the last cycle and the solutions found (for independent checks).
    pub fn last_problems(&self) -> [(&DenseQp, &[f64], &[f64]); 2] {
        [
            (&self.hard_qp, self.hard.x(), self.hard.z()),
            (&self.soft_qp, self.soft.x(), self.soft.z()),
        ]
    }

    /// The solvers of the hard and the soft problem.
    pub fn solvers(&self) -> [&CycleSolver<N>; 2] {
        [&self.hard, &self.soft]
    }

    /// Records of the QPs the last cycle solved (hard, then soft: a cycle relaxed to the soft
    /// problem has both; one whose orientation gave way holds its second hard problem only),
    /// labelled `cycle`. Allocates: the real-time path uses [`crate::qp::dump`] instead.
    pub fn last_qp_records(&self, cycle: u64) -> Vec<QpRecord> {
        let mut copy = CycleProblems::of::<N, D>();
        self.copy_last_problems(cycle, &mut copy);
        copy.records().collect()
    }

    /// Copies the problems of the last cycle and their solutions into `out` (no allocation),
    /// which must have this planner's shapes ([`CycleProblems::of`]); a problem of another shape
    /// is left out (its outcome `None`).
    pub fn copy_last_problems(&self, cycle: u64, out: &mut CycleProblems) {
        out.cycle = cycle;
        let solved = [
            (&self.hard_qp, &self.hard, &mut out.hard),
            (&self.soft_qp, &self.soft, &mut out.soft),
        ];
        for ((qp, solver, dst), outcome) in solved.into_iter().zip(self.last_solves) {
            if dst.qp.a.shape() != qp.a.shape() || dst.x.len() != N {
                dst.outcome = None;
                continue;
            }
            dst.qp.p.copy_from(&qp.p);
            dst.qp.c.copy_from(&qp.c);
            dst.qp.a.copy_from(&qp.a);
            dst.qp.b.copy_from(&qp.b);
            dst.qp.n_eq = qp.n_eq;
            dst.outcome = outcome;
            dst.solver = solver.used();
            dst.x.copy_from_slice(&solver.x()[..N]);
        }
    }

    /// Sets the accelerations the next cycle treats as q̈_pre (eq. 13), e.g. when a restarted
    /// planner picks up a moving robot.
    pub fn set_previous_accel(&mut self, qdd: [f64; N]) {
        self.qdd_prev = qdd;
    }

    /// Shifts the EE target of the cycles to come by `offset_m` (see
    /// [`crate::reference::EeCorrection`]); the reported desired position stays unshifted.
    pub fn set_ee_offset(&mut self, offset_m: Vector3<f64>) {
        if offset_m.iter().all(|v| v.is_finite()) {
            self.ee_offset_m = offset_m;
        }
    }

    /// Turns the orientation reference of the cycles to come by the rotation vector `offset`
    /// (world frame; the orientation's counterpart of [`Planner::set_ee_offset`], for a slow
    /// integral of the measured orientation error); the reported error stays against the
    /// unturned reference.
    pub fn set_orientation_offset(&mut self, offset_rad: Vector3<f64>) {
        if offset_rad.iter().all(|v| v.is_finite()) {
            self.orientation_offset_rad = offset_rad;
        }
    }

    /// Queues a task; it starts at the next cycle from the EE position of that cycle's state.
    pub fn set_task(&mut self, task: TaskRequest) -> Result<(), PlannerError> {
        self.check_task(&task)?;
        self.pending = Some(task);
        Ok(())
    }

    /// Whether [`Planner::set_task`] would accept `task`.
    pub fn check_task(&self, task: &TaskRequest) -> Result<(), PlannerError> {
        if !task.target_m.iter().all(|v| v.is_finite()) {
            return Err(PlannerError::NonFiniteTarget(task.target_m));
        }
        if !(task.duration_s.is_finite() && task.duration_s >= 0.0) {
            return Err(PlannerError::BadDuration(task.duration_s));
        }
        if let Some(o) = &task.orientation {
            if !Self::PLANS_ORIENTATION {
                return Err(PlannerError::OrientationNeedsWholeArm);
            }
            if !o.rotation.matrix().iter().all(|v| v.is_finite()) {
                return Err(PlannerError::NonFiniteOrientation);
            }
        }
        Ok(())
    }

    /// The orientation reference of a task starting at `time_s`: toward the task's orientation
    /// from the running task's orientation reference (continuous) or, without one, from the
    /// measured `rotation`; a stand or a grip keeps the running task's (a grip holds the tool as
    /// it is, and what it grasps with it). Lasts `duration_s` when the task
    /// gave its duration; otherwise at least that, and long enough to turn at
    /// `planner.orientation.mean_speed_radps` (the move is then lengthened to match).
    fn plan_turn(
        &self,
        req: &TaskRequest,
        rotation: Option<Rotation3<f64>>,
        time_s: f64,
        duration_s: f64,
    ) -> Option<Turn> {
        let running = self.task.and_then(|t| t.turn);
        let Some(asked) = req.orientation else {
            return if matches!(req.kind, TaskKind::Stand | TaskKind::Grip) {
                running
            } else {
                None
            };
        };
        let now = running.map(|t| t.trajectory.sample(time_s - t.start_time_s));
        let (start, w0, a0) = match (now, rotation) {
            (Some(s), _) => (s.rotation, s.angular_velocity_radps, s.angular_accel_radps2),
            (None, Some(r)) => (r, Vector3::zeros(), Vector3::zeros()),
            (None, None) => return None,
        };
        let goal = masked_goal(&start, &asked.rotation, asked.mask);
        let angle = rotation_log(&(goal * start.transpose())).norm();
        let duration = if req.duration_s > 0.0 {
            duration_s
        } else {
            duration_s.max(angle / self.params.orientation.mean_speed_radps)
        };
        Some(Turn {
            trajectory: OrientationTrajectory::from_moving(start, w0, a0, goal, duration),
            mask: asked.mask,
            target: asked.rotation,
            start_time_s: time_s,
        })
    }

    /// Starts `req` at `time_s`. From rest (the first task) its trajectory starts at the
    /// measured EE `ee_m`; a task that replaces a running one starts from that one's reference
    /// (position, velocity and acceleration), so the reference stays continuous, and its
    /// duration is lengthened until its jerk is within `task.max_ee_jerk_mps3`.
    fn start_task(
        &mut self,
        req: TaskRequest,
        ee_m: Vector3<f64>,
        rotation: Option<Rotation3<f64>>,
        time_s: f64,
    ) {
        let mut flags = 0;
        let from = match &self.task {
            Some(t) => t.reference(time_s),
            None => EeSample {
                position_m: ee_m,
                velocity_mps: Vector3::zeros(),
                accel_mps2: Vector3::zeros(),
                progress: 0.0,
            },
        };
        let moving = from.velocity_mps != Vector3::zeros() || from.accel_mps2 != Vector3::zeros();
        let traj = &self.params.trajectory;
        let (target, goal, duration) = match req.kind {
            // A stand from a moving reference comes to rest about where a uniform deceleration
            // over the shortest reach would stop it.
            // A grip holds the EE as a stand does (the node drives the gripper).
            TaskKind::Stand | TaskKind::Grip if moving => {
                let goal = from.position_m + from.velocity_mps * (traj.min_duration_s / 2.0);
                (from.position_m, goal, traj.min_duration_s)
            }
            TaskKind::Stand | TaskKind::Grip => (from.position_m, from.position_m, 0.0),
            TaskKind::Track => {
                let (goal, unreachable) = self.goal_of(req.target_m);
                if unreachable {
                    flags |= task_flags::TARGET_UNREACHABLE;
                }
                self.stream_update = None;
                let tracker =
                    TargetTracker::new(&from, goal, time_s, req.sent_s, self.params.stream);
                let turn = self.plan_turn(&req, rotation, time_s, traj.min_duration_s);
                self.task = Some(ActiveTask {
                    id: req.id,
                    source: EeSource::Stream(tracker),
                    turn,
                    target_m: Vector3::from(req.target_m),
                    start_time_s: time_s,
                    mode: req.mode.unwrap_or(self.params.default_mode),
                    flags,
                });
                return;
            }
            TaskKind::Reach => {
                let requested = Vector3::from(req.target_m);
                let (goal, unreachable) = self.goal_of(req.target_m);
                if unreachable {
                    flags |= task_flags::TARGET_UNREACHABLE;
                }
                let duration = if req.duration_s > 0.0 {
                    req.duration_s
                } else {
                    traj.reach_duration_s((goal - from.position_m).norm())
                };
                (requested, goal, duration)
            }
        };
        let mut trajectory = self.plan_from(&from, goal, duration);
        let turn = self.plan_turn(&req, rotation, time_s, trajectory.duration_s());
        if let Some(t) = &turn {
            // A turn that lasts longer than the move: the move takes as long. A stand or a grip
            // keeps the running turn, which may have ended long before it.
            let turn_left_s = t.start_time_s + t.trajectory.duration_s() - time_s;
            if turn_left_s > trajectory.duration_s() && req.duration_s <= 0.0 {
                trajectory = self.plan_from(&from, goal, turn_left_s);
            }
        }
        self.task = Some(ActiveTask {
            id: req.id,
            source: EeSource::Trajectory(trajectory),
            turn,
            target_m: target,
            start_time_s: time_s,
            mode: req.mode.unwrap_or(self.params.default_mode),
            flags,
        });
    }

    /// The goal a target is driven to: its closest reachable point (unless configured
    /// otherwise), and whether the target is out of reach.
    fn goal_of(&self, target_m: [f64; 3]) -> (Vector3<f64>, bool) {
        let requested = Vector3::from(target_m);
        let projected = self.reach.project(requested);
        let goal = if self.params.closest_reachable {
            projected.target_m
        } else {
            requested
        };
        (goal, projected.unreachable)
    }

    /// The minimum-jerk move from the reference `from` to `goal` in `duration_s`, lengthened
    /// until its jerk is within `task.max_ee_jerk_mps3` when `from` moves.
    fn plan_from(&self, from: &EeSample, goal: Vector3<f64>, duration_s: f64) -> MinimumJerk {
        let moving = from.velocity_mps != Vector3::zeros() || from.accel_mps2 != Vector3::zeros();
        let plan = |d: f64| {
            MinimumJerk::from_moving(from.position_m, from.velocity_mps, from.accel_mps2, goal, d)
        };
        let mut trajectory = plan(duration_s);
        for _ in 0..MAX_LENGTHENINGS {
            if !moving || trajectory.max_jerk_mps3() <= self.params.max_ee_jerk_mps3 {
                break;
            }
            trajectory = plan(trajectory.duration_s() * LENGTHENING);
        }
        trajectory
    }

    /// Hands the stream's pending target to the running stream at robot time `time_s` (a
    /// last one ends it; targets after that are ignored). A target with an orientation turns
    /// the tool toward it from the running turn's reference (or the measured `rotation`), over
    /// a shortest reach's time at least.
    fn take_stream_update(&mut self, time_s: f64, rotation: Option<Rotation3<f64>>) {
        let Some(update) = self.stream_update.take() else {
            return;
        };
        let (goal, unreachable) = self.goal_of(update.target_m);
        let turn = update.orientation.and_then(|o| {
            let req = TaskRequest {
                id: 0,
                kind: TaskKind::Track,
                target_m: update.target_m,
                duration_s: 0.0,
                mode: None,
                sent_s: None,
                orientation: Some(o),
            };
            self.plan_turn(
                &req,
                rotation,
                time_s,
                self.params.trajectory.min_duration_s,
            )
        });
        let Some(task) = self.task.as_mut() else {
            return;
        };
        let EeSource::Stream(tracker) = &mut task.source else {
            return;
        };
        if tracker.ended() {
            return;
        }
        task.target_m = Vector3::from(update.target_m);
        if turn.is_some() {
            task.turn = turn;
        }
        if unreachable {
            task.flags |= task_flags::TARGET_UNREACHABLE;
        } else {
            task.flags &= !task_flags::TARGET_UNREACHABLE;
        }
        if update.last {
            tracker.finish(goal, time_s);
        } else {
            tracker.retarget(goal, time_s, update.sent_s);
        }
    }

    /// Runs one cycle (solve time not measured).
    pub fn step(&mut self, input: &PlannerInput<N>) -> Result<CycleOutput<N, D>, PlannerError> {
        self.step_timed(input, &NoClock)
    }

    /// Runs one cycle, timing the solves with `clock`.
    pub fn step_timed(
        &mut self,
        input: &PlannerInput<N>,
        clock: &dyn MonotonicClock,
    ) -> Result<CycleOutput<N, D>, PlannerError> {
        if let Some(i) = input
            .q
            .iter()
            .chain(&input.qd)
            .chain(std::iter::once(&input.time_s))
            .position(|v| !v.is_finite())
        {
            return Err(PlannerError::NonFiniteState(i));
        }
        // The paper's problem takes the torso level and never reads the tilt.
        let tilt_finite = input.tilt.pitch_rad.is_finite() && input.tilt.roll_rad.is_finite();
        if Self::PLANS_ORIENTATION && !tilt_finite {
            return Err(PlannerError::NonFiniteTilt);
        }
        let ee = Self::tool_state(&self.kin, &self.pose, input);
        let rotation = ee.angular.map(|a| a.rotation);
        if let Some(req) = self.pending.take() {
            self.start_task(req, ee.position_m, rotation, input.time_s);
        }
        self.take_stream_update(input.time_s, rotation);
        let desired = self.task.as_mut().map(|t| t.advance(input.time_s));
        let (task, desired) = match (self.task, desired) {
            (Some(t), Some(d)) => (t, d),
            _ => {
                // No order yet: hold the EE where it is.
                self.start_task(
                    TaskRequest {
                        id: 0,
                        kind: TaskKind::Stand,
                        target_m: ee.position_m.into(),
                        duration_s: 0.0,
                        mode: None,
                        sent_s: None,
                        orientation: None,
                    },
                    ee.position_m,
                    rotation,
                    input.time_s,
                );
                let t = self.task.ok_or(PlannerError::NonFiniteState(0))?;
                (t, t.reference(input.time_s))
            }
        };
        let shifted = EeSample {
            position_m: desired.position_m + self.ee_offset_m,
            ..desired
        };
        let accel_ref = ee_reference(
            &shifted,
            &ee.position_m,
            &ee.velocity_mps,
            &self.params.gains,
        );

        let state = CycleState {
            q: input.q,
            qd: input.qd,
            qdd_prev: self.qdd_prev,
        };
        let bounds = self.formulation.direction_bounds(&state);
        let mut task_rows = ToolTask::position(&ee.linear_jacobian, &ee.linear_jdot_qd, &accel_ref);
        let mut orientation_error_rad = 0.0;
        let mut orientation_desired = None;
        // A task has arrived when its move and its turn have both ended.
        let mut progress = desired.progress;
        if let (Some((sample, mask)), Some(a)) = (task.turn_reference(input.time_s), &ee.angular) {
            progress = progress.min(sample.progress);
            let o = &self.params.orientation;
            let omega = &a.velocity_radps;
            // R' = Exp(o) R_d turns the reference's velocity and acceleration alike.
            let turn = Rotation3::new(self.orientation_offset_rad);
            let turned = OrientationSample {
                rotation: turn * sample.rotation,
                angular_velocity_radps: turn * sample.angular_velocity_radps,
                angular_accel_radps2: turn * sample.angular_accel_radps2,
                progress: sample.progress,
            };
            let accel = orientation_reference(&turned, &a.rotation, omega, mask, &o.gains);
            let hard = o.mode == OrientationMode::Hard;
            let weight = if hard { o.relaxed_weight } else { o.weight };
            task_rows = task_rows.with_orientation(
                &a.jacobian,
                &a.jdot_qd,
                &a.rotation,
                mask,
                &accel,
                hard,
                weight,
            );
            orientation_error_rad = orientation_error(&a.rotation, &sample.rotation, mask).norm();
            orientation_desired = Some(sample.rotation);
        }

        let mut iterations = 0;
        let mut solve_ns = 0;
        self.last_solves = [None; 2];
        let last_solves = &mut self.last_solves;
        let mut timed_solve = |solver: &mut CycleSolver<N>,
                               qp: &DenseQp,
                               kind: QpKind|
         -> Result<SolveReport, PlannerError> {
            let t0 = clock.now_ns();
            let r = solver.solve(qp)?;
            solve_ns += clock.now_ns().saturating_sub(t0);
            iterations += r.iterations;
            last_solves[kind as usize] = Some(r.outcome);
            Ok(r)
        };
        // The mode, the outcome, and the solution with the problem it came from.
        let (mode, outcome, solution) = match task.mode {
            EeTaskMode::Hard | EeTaskMode::Auto => {
                self.formulation
                    .fill_hard(&state, &task_rows, &bounds, &mut self.hard_qp);
                let mut r = timed_solve(&mut self.hard, &self.hard_qp, QpKind::Hard)?;
                let mut mode = CycleMode::Hard;
                if !r.outcome.is_success() && task_rows.has_hard_orientation() {
                    // The orientation gives way first: the position stays an equality, the
                    // orientation becomes a cost (the cycle counts as relaxed).
                    let weighted = task_rows.orientation_weighted(self.params.orientation.weight);
                    self.formulation
                        .fill_hard(&state, &weighted, &bounds, &mut self.hard_qp);
                    r = timed_solve(&mut self.hard, &self.hard_qp, QpKind::Hard)?;
                    mode = CycleMode::Relaxed;
                }
                if r.outcome.is_success() {
                    (
                        mode,
                        r.outcome,
                        Some((first_n(self.hard.x()), QpKind::Hard)),
                    )
                } else if task.mode == EeTaskMode::Auto {
                    self.formulation.fill_soft(
                        &state,
                        &task_rows,
                        &bounds,
                        self.params.relaxed_ee_weight,
                        &mut self.soft_qp,
                    );
                    let r = timed_solve(&mut self.soft, &self.soft_qp, QpKind::Soft)?;
                    let x = r
                        .outcome
                        .is_success()
                        .then(|| (first_n(self.soft.x()), QpKind::Soft));
                    (CycleMode::Relaxed, r.outcome, x)
                } else {
                    (CycleMode::Hard, r.outcome, None)
                }
            }
            EeTaskMode::Soft => {
                self.formulation.fill_soft(
                    &state,
                    &task_rows,
                    &bounds,
                    self.params.soft_ee_weight,
                    &mut self.soft_qp,
                );
                let r = timed_solve(&mut self.soft, &self.soft_qp, QpKind::Soft)?;
                let x = r
                    .outcome
                    .is_success()
                    .then(|| (first_n(self.soft.x()), QpKind::Soft));
                (CycleMode::Soft, r.outcome, x)
            }
        };

        let (qdd, mode, solved_by) = match solution {
            Some((x, kind)) => {
                match mode {
                    CycleMode::Relaxed => self.counters.relaxed += 1,
                    _ => self.counters.solved += 1,
                }
                (x, mode, Some(kind))
            }
            None => {
                self.counters.failed += 1;
                let brake = self.braking_accel(&state, &bounds);
                (brake, CycleMode::Fallback, None)
            }
        };

        let dt = self.params.qp.dt_s;
        let mut q_next = [0.0; N];
        let mut qd_next = [0.0; N];
        for i in 0..N {
            qd_next[i] = input.qd[i] + qdd[i] * dt;
            q_next[i] = input.q[i] + qd_next[i] * dt;
        }

        // Active bounds from the multipliers of the solution used (none for the fallback).
        let (mut active_lower, mut active_upper) = (0, 0);
        let used = solved_by.map(|kind| match kind {
            QpKind::Hard => (&self.hard, hard_first_bound(N)),
            QpKind::Soft => (&self.soft, SOFT_FIRST_BOUND),
        });
        if let Some((solver, first)) = used {
            for d in 0..D {
                if solver.row_active(first + 2 * d) {
                    active_upper |= 1 << d;
                }
                if solver.row_active(first + 2 * d + 1) {
                    active_lower |= 1 << d;
                }
            }
        }
        self.qdd_prev = qdd;
        Ok(CycleOutput {
            qdd,
            q_next,
            qd_next,
            mode,
            outcome,
            iterations,
            solve_ns,
            active_lower,
            active_upper,
            bound_conflicts: bounds.conflicts,
            bounds,
            ee_desired_m: desired.position_m.into(),
            ee_position_m: ee.position_m.into(),
            orientation_error_rad,
            orientation_desired,
            progress,
        })
    }

    /// The safe command of a failed cycle: every coordinate brakes toward rest with at most the
    /// braking deceleration; the torso's forward, height and yaw accelerations swing there at
    /// most ε per cycle (eq. 13 keeps holding), the lateral one keeps the wheels rolling.
    fn braking_accel(&self, s: &CycleState<N>, bounds: &DirectionBounds<N, D>) -> [f64; N] {
        let p = &self.params.qp;
        let dt = p.dt_s;
        let brake = |d: usize| p.limits.braking_fraction * p.limits.accel[d];
        let toward_rest = |v: f64, b: f64| (-v / dt).clamp(-b, b);
        let ramp = |target: f64, prev: f64, eps: f64| target.clamp(prev - eps, prev + eps);
        let (sin_a, cos_a) = bounds.heading_rad.sin_cos();
        let (xd, yd) = (s.qd[coord::X], s.qd[coord::Y]);
        let (xdd, ydd) = (s.qdd_prev[coord::X], s.qdd_prev[coord::Y]);
        let v_fwd = cos_a * xd + sin_a * yd;
        let v_lat = -sin_a * xd + cos_a * yd;
        let a_fwd_prev = cos_a * xdd + sin_a * ydd;
        let a_fwd = ramp(
            toward_rest(v_fwd, brake(dir::FORWARD)),
            a_fwd_prev,
            p.epsilon[0],
        );
        let a_lat = -v_lat / dt;
        let mut qdd = [0.0; N];
        qdd[coord::X] = cos_a * a_fwd - sin_a * a_lat;
        qdd[coord::Y] = sin_a * a_fwd + cos_a * a_lat;
        qdd[coord::Z] = ramp(
            toward_rest(s.qd[coord::Z], brake(dir::HEIGHT)),
            s.qdd_prev[coord::Z],
            p.epsilon[1],
        );
        qdd[coord::YAW] = ramp(
            toward_rest(s.qd[coord::YAW], brake(dir::YAW)),
            s.qdd_prev[coord::YAW],
            p.epsilon[2],
        );
        for j in 0..N - coord::J1 {
            qdd[coord::J1 + j] = toward_rest(s.qd[coord::J1 + j], brake(dir::J1 + j));
        }
        qdd
    }

    /// The command for the robot side (header left for the service to fill): the integrated
    /// references and what the TITA base and the PiPER arm accept.
    /// The paper's problem sends J4..J6 at their hold.
    pub fn command(&self, out: &CycleOutput<N, D>, answers_state_seq: u64) -> WholeBodyCommand {
        let heading = out.q_next[coord::YAW];
        let (sin_a, cos_a) = heading.sin_cos();
        let planned = N - coord::J1;
        let mut arm_q = [0.0; N_ARM];
        let mut arm_qd = [0.0; N_ARM];
        let mut arm_qdd = [0.0; N_ARM];
        arm_q[..planned].copy_from_slice(&out.q_next[coord::J1..]);
        arm_q[planned..].copy_from_slice(&self.params.hold_j456_rad[planned - 3..]);
        arm_qd[..planned].copy_from_slice(&out.qd_next[coord::J1..]);
        arm_qdd[..planned].copy_from_slice(&out.qdd[coord::J1..]);
        WholeBodyCommand {
            answers_state_seq,
            q: first_n(&out.q_next),
            qd: first_n(&out.qd_next),
            qdd: first_n(&out.qdd),
            forward_speed_mps: cos_a * out.qd_next[coord::X] + sin_a * out.qd_next[coord::Y],
            forward_accel_mps2: cos_a * out.qdd[coord::X] + sin_a * out.qdd[coord::Y],
            yaw_rate_radps: out.qd_next[coord::YAW],
            yaw_accel_radps2: out.qdd[coord::YAW],
            body_height_m: out.q_next[coord::Z] - self.kin.model().wheel_radius_m,
            body_height_rate_mps: out.qd_next[coord::Z],
            arm_q_rad: arm_q,
            arm_qd_radps: arm_qd,
            arm_qdd_radps2: arm_qdd,
            mode: out.mode as u32,
            ..WholeBodyCommand::default()
        }
    }
}

/// The first `M` entries of `x`.
fn first_n<const M: usize>(x: &[f64]) -> [f64; M] {
    std::array::from_fn(|i| x[i])
}
