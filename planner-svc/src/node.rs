//! The planner node: messages in, messages out.
//!
//! [`PlannerNode`] turns the wire messages into planner cycles: [`PlannerNode::on_task`] for a
//! [`Task`], [`PlannerNode::on_state`] for a [`RobotState`] (one [`WholeBodyCommand`] and one
//! [`PlannerStatus`] answer it), [`PlannerNode::on_silence`] when the robot side went quiet.
//! It holds what lies between the messages and the planner: the yaw unwrap, the integrated
//! references and their corrections (see [`crate::reference`]), the task's start at a defined
//! state, the bounding of every command to the contract's limits, and the status assembly.
//!
//! It reads no clock of its own (the caller passes one, used for the timing fields only) and
//! does no I/O: given the same messages it produces the same commands, which is what a replay
//! relies on.

use nalgebra::{Quaternion, Rotation3, UnitQuaternion, Vector3};
use shared_types::config::{Config, EeTaskMode, PlanSource, PlannerProblem};
use shared_types::contract::{CommandLimits, GripperTarget};
use shared_types::msg::{
    gripper_flags, task_flags, task_options, Header, PlannerStatus, RobotState, Task, TaskKind,
    TaskMode, TaskReason, TaskState, WholeBodyCommand, UNIT_QUATERNION_TOLERANCE,
};
use shared_types::NQ;
use tita_model::kinematics::WholeBodyKinematics;
use tita_model::pose::{Tilt, NQ_POSE};

use crate::lifecycle::{
    MeasuredGripper, SettleRule, TaskEvents, TaskLife, TaskQueue, TaskSpec, QUEUE_CAPACITY,
};

use crate::reference::{
    ArmCorrection, BasePoseFeedback, EeCorrection, LateralBleed, ReferenceTracker,
};
use shared_types::clock::MonotonicClock;

use crate::orientation::{orientation_error, OrientationMask};
use crate::planner::{CycleCounters, ToolOrientation};
use crate::qp::dump::{dump_queue_of, CycleProblems, DumpReceiver, DumpSender};
use crate::qp::{NQ_ARM, N_DIR, N_DIR_ARM};
use crate::{CycleOutput, Planner, PlannerError, PlannerInput, StreamTarget, TaskRequest};

/// Keeps the planner's yaw continuous across the robot side's ±π wrap.
#[derive(Debug, Clone, Default)]
pub struct YawUnwrap {
    last: Option<(f64, f64)>,
}

impl YawUnwrap {
    pub fn unwrap(&mut self, raw: f64) -> f64 {
        use std::f64::consts::{PI, TAU};
        let out = match self.last {
            Some((raw_prev, out_prev)) if raw.is_finite() && out_prev.is_finite() => {
                let d = (raw - raw_prev + PI).rem_euclid(TAU) - PI;
                out_prev + d
            }
            _ => raw,
        };
        self.last = Some((raw, out));
        out
    }

    pub fn reset(&mut self) {
        self.last = None;
    }
}

/// The planner's view of a robot state: q = [x, y, z, yaw, J1, ..] of the torso origin and the
/// arm (J1..J3 for the paper's problem, J1..J6 for the whole arm's), q̇ their rates. The yaw
/// rate is the world-frame z angular velocity (equal to ψ̇ for a level torso, which the robot's
/// balance controller keeps).
pub fn planner_input<const N: usize>(s: &RobotState, yaw: &mut YawUnwrap) -> PlannerInput<N> {
    let p = &s.torso_position_m;
    let v = &s.torso_velocity_mps;
    let base_q = [p[0], p[1], p[2], yaw.unwrap(s.torso_rpy_rad[2])];
    let base_qd = [v[0], v[1], v[2], s.torso_angular_velocity_radps[2]];
    PlannerInput {
        time_s: s.time_s,
        q: std::array::from_fn(|i| base_q.get(i).copied().unwrap_or_else(|| s.arm_q_rad[i - 4])),
        qd: std::array::from_fn(|i| {
            base_qd
                .get(i)
                .copied()
                .unwrap_or_else(|| s.arm_qd_radps[i - 4])
        }),
        tilt: Tilt {
            pitch_rad: s.torso_rpy_rad[1],
            roll_rad: s.torso_rpy_rad[0],
        },
    }
}

/// Why a task was refused.
#[derive(Debug, thiserror::Error)]
pub enum TaskRejection {
    #[error("unknown kind {0}")]
    Kind(u32),
    #[error("unknown mode {0}")]
    Mode(u32),
    #[error("{field} = {value} is not a finite, non-negative number")]
    BadValue { field: &'static str, value: f64 },
    #[error(
        "target {target_m:?} is {distance_m:.3} m from the end effector, beyond \
         task.max_target_distance_m = {max_m} m"
    )]
    TooFar {
        target_m: [f64; 3],
        distance_m: f64,
        max_m: f64,
    },
    #[error("the queue holds {QUEUE_CAPACITY} tasks already")]
    QueueFull,
    #[error("orientation_mask = {0} has bits beyond 1 (x), 2 (y) and 4 (z)")]
    OrientationMask(u32),
    #[error(
        "orientation_xyzw = {0:?} is not a unit quaternion (norm {norm})",
        norm = quaternion_norm(.0)
    )]
    NotUnitQuaternion([f64; 4]),
    #[error("{field} = {value} is outside [{lower}, {upper}]")]
    GripOutOfRange {
        field: &'static str,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error("a grip holds the tool as it is: orientation_mask must be 0, got {0}")]
    GripWithOrientation(u32),
    #[error(transparent)]
    Planner(#[from] PlannerError),
}

impl TaskRejection {
    /// The reason code the status carries.
    pub fn reason(&self) -> TaskReason {
        match self {
            Self::Kind(_) => TaskReason::UnknownKind,
            Self::Mode(_) => TaskReason::UnknownMode,
            Self::TooFar { .. } => TaskReason::TooFar,
            Self::QueueFull => TaskReason::QueueFull,
            Self::BadValue { .. }
            | Self::Planner(_)
            | Self::OrientationMask(_)
            | Self::NotUnitQuaternion(_)
            | Self::GripOutOfRange { .. }
            | Self::GripWithOrientation(_) => TaskReason::InvalidValue,
        }
    }
}

/// The wire task as the planner's request. The wire mode is explicit (`Auto` is a mode, not
/// "use the configured default").
pub fn task_request(t: &Task) -> Result<TaskRequest, TaskRejection> {
    let kind = TaskKind::from_u32(t.kind).ok_or(TaskRejection::Kind(t.kind))?;
    let mode = match TaskMode::from_u32(t.mode).ok_or(TaskRejection::Mode(t.mode))? {
        TaskMode::Auto => EeTaskMode::Auto,
        TaskMode::Hard => EeTaskMode::Hard,
        TaskMode::Soft => EeTaskMode::Soft,
    };
    Ok(TaskRequest {
        id: t.task_id,
        kind,
        target_m: t.target_m,
        duration_s: t.duration_s,
        mode: Some(mode),
        sent_s: sent_s(&t.header),
        orientation: tool_orientation(t)?,
    })
}

fn quaternion_norm(xyzw: &[f64; 4]) -> f64 {
    xyzw.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// The task's tool orientation (`None`: its mask is 0, the orientation free).
fn tool_orientation(t: &Task) -> Result<Option<ToolOrientation>, TaskRejection> {
    if t.orientation_mask == 0 {
        return Ok(None);
    }
    let mask = u8::try_from(t.orientation_mask)
        .ok()
        .and_then(OrientationMask::from_bits)
        .ok_or(TaskRejection::OrientationMask(t.orientation_mask))?;
    let q = t.orientation_xyzw;
    if let Some(value) = q.iter().copied().find(|v| !v.is_finite()) {
        return Err(TaskRejection::BadValue {
            field: "orientation_xyzw",
            value,
        });
    }
    if (quaternion_norm(&q) - 1.0).abs() > UNIT_QUATERNION_TOLERANCE {
        return Err(TaskRejection::NotUnitQuaternion(q));
    }
    let [x, y, z, w] = q;
    let rotation = UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z)).to_rotation_matrix();
    Ok(Some(ToolOrientation { rotation, mask }))
}

/// `rotation` as the wire's quaternion [x, y, z, w].
fn quaternion_xyzw(rotation: &Rotation3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(rotation);
    [q.i, q.j, q.k, q.w]
}

/// The sender's stamp of a sample, s (`None`: not stamped).
fn sent_s(header: &Header) -> Option<f64> {
    (header.stamp_ns > 0).then_some(header.stamp_ns as f64 * 1e-9)
}

/// The tolerances of a task that gives none (`[task]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskDefaults {
    /// `task.tolerance_m`: of the EE from its goal, m.
    pub tolerance_m: f64,
    /// `task.gripper_tolerance_m`: of a grip's opening from its target, m.
    pub gripper_tolerance_m: f64,
}

/// The wire task with its completion: tolerance (0: the default of its kind), timeout, hold;
/// a grip's gripper target (finite, non-negative: the node checks its range).
pub fn task_spec(t: &Task, defaults: &TaskDefaults) -> Result<TaskSpec, TaskRejection> {
    let request = task_request(t)?;
    let grip = request.kind == TaskKind::Grip;
    if grip && t.orientation_mask != 0 {
        return Err(TaskRejection::GripWithOrientation(t.orientation_mask));
    }
    let gripper = [
        ("gripper_width_m", t.gripper_width_m),
        ("gripper_effort_nm", t.gripper_effort_nm),
    ];
    let always = [
        ("tolerance_m", t.tolerance_m),
        ("timeout_s", t.timeout_s),
        ("hold_s", t.hold_s),
    ];
    let checked = always.iter().chain(gripper.iter().filter(|_| grip));
    for &(field, value) in checked {
        if !(value.is_finite() && value >= 0.0) {
            return Err(TaskRejection::BadValue { field, value });
        }
    }
    let default_tolerance_m = if grip {
        defaults.gripper_tolerance_m
    } else {
        defaults.tolerance_m
    };
    Ok(TaskSpec {
        request,
        grip: grip.then_some(GripperTarget {
            width_m: t.gripper_width_m,
            effort_nm: t.gripper_effort_nm,
        }),
        start_state_seq: t.start_state_seq,
        tolerance_m: if t.tolerance_m > 0.0 {
            t.tolerance_m
        } else {
            default_tolerance_m
        },
        timeout_s: t.timeout_s,
        hold_s: t.hold_s,
    })
}

/// A robot side's gripper target matches a grip's within this (the PiPER's 0x159 carries the
/// opening in 0.001 mm), m.
const GRIPPER_TARGET_MATCH_M: f64 = 1e-6;

/// What [`PlannerNode::on_task`] did with an accepted task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accepted {
    /// It waits for its start state (replacing any task waiting), or for the queue.
    New,
    /// A task of this id is running, waiting or queued already: ignored.
    Repeat,
    /// The next target of the running stream (a `Track` task of its id).
    StreamTarget,
}

/// What [`PlannerNode::on_state`] did with a state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    /// The command and the status were written.
    Answered,
    /// The state held a non-finite value in this planner coordinate: no command (the robot
    /// side's watchdog holds the robot if this persists).
    SkippedNonFinite(usize),
}

/// Counters of the node since start.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NodeCounters {
    pub cycles: u64,
    pub non_finite_states: u64,
    pub tasks_accepted: u64,
    pub tasks_rejected: u64,
    pub silences: u64,
    /// Targets of running streams taken (`Track` tasks after the first of their id).
    pub stream_targets: u64,
    /// Stream targets replaced by a newer one before a cycle took them (a stream faster than
    /// the loop).
    pub stream_targets_overtaken: u64,
    /// Stream targets refused (not finite, too far): the stream kept its previous target.
    pub stream_targets_rejected: u64,
}

/// The planner node of one problem: `ProblemNode<7, 6>` the paper's, `ProblemNode<10, 9>` the
/// whole arm's ([`PlannerNode`] holds the configured one).
pub struct ProblemNode<const N: usize, const D: usize> {
    planner: Planner<N, D>,
    limits: CommandLimits,
    source: PlanSource,
    reference: ReferenceTracker<N>,
    correction: EeCorrection,
    /// The orientation's slow integral (the whole arm with an orientation task).
    turn_correction: EeCorrection,
    /// `Some`: the correction acts through the arm (`planner.reference.arm_correction`).
    arm_correction: Option<ArmCorrection>,
    base_feedback: BasePoseFeedback,
    yaw: YawUnwrap,
    dt_s: f64,
    /// The newest accepted task that replaces the running one, waiting for its start state.
    pending: Option<TaskSpec>,
    /// Tasks queued behind the running one.
    queue: TaskQueue,
    /// The running task (`None` before the first).
    life: Option<TaskLife>,
    events: TaskEvents,
    /// `task.tolerance_m`, `task.gripper_tolerance_m`.
    defaults: TaskDefaults,
    /// The gripper target of the newest grip that started: every command carries it from then
    /// on (`None`: no grip yet, the commands keep the robot side's gripper as it is).
    gripper: Option<GripperTarget>,
    settle: SettleRule,
    /// What the previous cycle desired, for the corrections.
    last_desired: Option<Desired>,
    /// The last command sent (continuity bound of the next one).
    last_command: Option<WholeBodyCommand>,
    /// The measured EE of the newest state (a task's target is checked against it), m.
    last_ee_m: Option<[f64; 3]>,
    /// `task.max_target_distance_m`.
    max_target_distance_m: f64,
    counters: NodeCounters,
}

/// What a cycle desired: the EE position, the progress, the task, and the orientation reference
/// with the task's mask.
#[derive(Debug, Clone, Copy)]
struct Desired {
    position_m: [f64; 3],
    progress: f64,
    task_id: u64,
    orientation: Option<(Rotation3<f64>, OrientationMask)>,
}

impl<const N: usize, const D: usize> ProblemNode<N, D> {
    /// The node around `planner`, with the rest of its set-up from the configuration.
    pub fn with_planner(cfg: &Config, planner: Planner<N, D>) -> Self {
        let model = planner.kinematics().model();
        let limits = CommandLimits::new(cfg, &model.bounds());
        let r = &cfg.planner.reference;
        let max_divergence = std::array::from_fn(|i| r.max_divergence[i]);
        Self {
            planner,
            limits,
            source: r.source,
            reference: ReferenceTracker::new(max_divergence).with_lateral_bleed(LateralBleed {
                deadband_m: r.lateral_deadband_m,
                step_m: r.lateral_bleed_mps * cfg.timing.dt_s,
            }),
            correction: EeCorrection::new(r.ee_correction_gain, r.ee_correction_max_m),
            turn_correction: EeCorrection::new(
                r.ee_correction_gain,
                r.orientation_correction_max_rad,
            ),
            arm_correction: r.arm_correction.then_some(ArmCorrection {
                max_rad: r.arm_correction_max_rad,
                damping_m: r.arm_correction_damping_m,
            }),
            base_feedback: BasePoseFeedback {
                position_gain_per_s: r.base_position_gain,
                yaw_gain_per_s: r.base_yaw_gain,
                speed_correction_max_mps: r.base_speed_correction_max_mps,
                yaw_rate_correction_max_radps: r.base_yaw_rate_correction_max_radps,
            },
            yaw: YawUnwrap::default(),
            dt_s: cfg.timing.dt_s,
            pending: None,
            queue: TaskQueue::default(),
            life: None,
            events: TaskEvents::default(),
            defaults: TaskDefaults {
                tolerance_m: cfg.task.tolerance_m,
                gripper_tolerance_m: cfg.task.gripper_tolerance_m,
            },
            gripper: None,
            settle: SettleRule {
                speed_mps: cfg.task.settle_speed_mps,
                filter_s: cfg.task.settle_filter_s,
                orientation_tolerance_rad: cfg.task.orientation_tolerance_rad,
            },
            last_desired: None,
            last_command: None,
            last_ee_m: None,
            max_target_distance_m: cfg.task.max_target_distance_m,
            counters: NodeCounters::default(),
        }
    }

    pub fn planner(&self) -> &Planner<N, D> {
        &self.planner
    }

    pub fn counters(&self) -> NodeCounters {
        self.counters
    }

    /// The limits every command is bounded to.
    pub fn limits(&self) -> &CommandLimits {
        &self.limits
    }

    /// Times the references were re-seeded from the measurement.
    pub fn reference_reseeds(&self) -> u64 {
        self.reference.reseeds()
    }

    /// A task: checked now. Without `task_options::QUEUE` it starts at the first state whose
    /// sequence number reaches its `start_state_seq`, replacing the running task (a newer task
    /// replaces one still waiting, and the queue is cleared); with it, it is queued and starts
    /// when the tasks before it have ended. Each outcome is a lifecycle event of the status.
    pub fn on_task(&mut self, task: &Task) -> Result<Accepted, TaskRejection> {
        let id = task.task_id;
        if task.kind == TaskKind::Track as u32 {
            if let Some(taken) = self.on_stream_target(task) {
                return taken;
            }
        }
        if self.life.is_some_and(|l| l.id() == id)
            || self.pending.is_some_and(|p| p.request.id == id)
            || self.queue.contains(id)
        {
            return Ok(Accepted::Repeat);
        }
        let checked = task_spec(task, &self.defaults).and_then(|spec| {
            self.planner.check_task(&spec.request)?;
            if let Some(g) = &spec.grip {
                self.check_grip(g)?;
            }
            if let Some(ee) = self.last_ee_m {
                self.check_distance(&spec.request, ee)?;
            }
            if task.flags & task_options::QUEUE != 0 {
                self.queue
                    .push(spec)
                    .map_err(|_| TaskRejection::QueueFull)?;
            } else {
                let replaced = self.pending.replace(spec);
                for old in replaced
                    .into_iter()
                    .chain(std::iter::from_fn(|| self.queue.pop()))
                {
                    self.events
                        .push(old.request.id, TaskState::Preempted, TaskReason::Replaced);
                }
            }
            Ok(())
        });
        match checked {
            Ok(()) => {
                self.counters.tasks_accepted += 1;
                self.events.push(id, TaskState::Accepted, TaskReason::None);
                Ok(Accepted::New)
            }
            Err(e) => {
                self.counters.tasks_rejected += 1;
                self.events.push(id, TaskState::Rejected, e.reason());
                Err(e)
            }
        }
    }

    /// A `Track` task of the running or waiting stream's id: the stream's next target (`None`:
    /// not such a task). A refused target is counted and the stream keeps its previous one; a
    /// stream held silent resumes (its task is active again).
    fn on_stream_target(&mut self, task: &Task) -> Option<Result<Accepted, TaskRejection>> {
        let id = task.task_id;
        let last = task.flags & task_options::LAST != 0;
        let is_stream = |r: &TaskRequest| r.id == id && r.kind == TaskKind::Track;
        let waiting = self.pending.is_some_and(|p| is_stream(&p.request));
        let running = self
            .life
            .is_some_and(|l| is_stream(&l.spec.request) && !l.state.is_final());
        if !(waiting || running) {
            return None;
        }
        let checked = self.check_stream_target(task).and_then(|orientation| {
            if let Some(p) = self.pending.as_mut().filter(|_| waiting) {
                // Not started yet: it starts toward the newest target (a last one: as a reach).
                p.request.target_m = task.target_m;
                if orientation.is_some() {
                    p.request.orientation = orientation;
                }
                if last {
                    p.request.kind = TaskKind::Reach;
                }
                return Ok(());
            }
            if self.planner.stream_target(StreamTarget {
                target_m: task.target_m,
                sent_s: sent_s(&task.header),
                last,
                orientation,
            })? {
                self.counters.stream_targets_overtaken += 1;
            }
            if let Some(l) = self.life.as_mut() {
                if l.resume() {
                    self.events.push(l.id(), l.state, l.reason);
                }
            }
            Ok(())
        });
        Some(match checked {
            Ok(()) => {
                self.counters.stream_targets += 1;
                Ok(Accepted::StreamTarget)
            }
            Err(e) => {
                self.counters.tasks_rejected += 1;
                self.counters.stream_targets_rejected += 1;
                Err(e)
            }
        })
    }

    /// A stream's target: finite and within `task.max_target_distance_m` of the EE; its
    /// orientation, if it gives one.
    fn check_stream_target(&self, task: &Task) -> Result<Option<ToolOrientation>, TaskRejection> {
        let target_m = task.target_m;
        if let Some(value) = target_m.iter().copied().find(|v| !v.is_finite()) {
            return Err(TaskRejection::BadValue {
                field: "target_m",
                value,
            });
        }
        let orientation = tool_orientation(task)?;
        let request = TaskRequest {
            id: 0,
            kind: TaskKind::Reach,
            target_m,
            duration_s: 0.0,
            mode: None,
            sent_s: None,
            orientation,
        };
        self.planner.check_task(&request)?;
        if let Some(ee) = self.last_ee_m {
            self.check_distance(&request, ee)?;
        }
        Ok(orientation)
    }

    /// The task to start at state `seq`: the one waiting for its start state, else the next
    /// queued one once the running task has ended.
    fn next_task(&mut self, seq: u64) -> Option<TaskSpec> {
        match self.pending {
            Some(p) if seq >= p.start_state_seq => self.pending.take(),
            Some(_) => None,
            None if self.life.is_none_or(|l| l.state.is_final()) => self.queue.pop(),
            None => None,
        }
    }

    /// Starts `spec` at `state` (the measured EE `ee_m`): the running task is preempted.
    fn start(
        &mut self,
        spec: TaskSpec,
        state: &RobotState,
        ee_m: [f64; 3],
    ) -> Result<(), PlannerError> {
        let id = spec.request.id;
        if let Err(e) = self.check_distance(&spec.request, ee_m) {
            self.counters.tasks_rejected += 1;
            self.events.push(id, TaskState::Rejected, e.reason());
            return Ok(());
        }
        if let Some(l) = self.life.as_mut().filter(|l| !l.state.is_final()) {
            l.preempt();
            self.events.push(l.id(), l.state, l.reason);
        }
        self.planner.set_task(spec.request)?;
        if let Some(g) = spec.grip {
            self.gripper = Some(g);
        }
        self.life = Some(TaskLife::start(spec, state.time_s));
        self.events.push(id, TaskState::Active, TaskReason::None);
        Ok(())
    }

    /// A grip's opening within the gripper's stroke and its effort within the command's range
    /// (the limits every command is bounded to).
    fn check_grip(&self, g: &GripperTarget) -> Result<(), TaskRejection> {
        let [closed, open] = self.limits.gripper_width_m;
        let max_nm = self.limits.gripper_effort_nm;
        for (field, value, lower, upper) in [
            ("gripper_width_m", g.width_m, closed, open),
            ("gripper_effort_nm", g.effort_nm, 0.0, max_nm),
        ] {
            if !(lower..=upper).contains(&value) {
                return Err(TaskRejection::GripOutOfRange {
                    field,
                    value,
                    lower,
                    upper,
                });
            }
        }
        Ok(())
    }

    /// A reach's target within `task.max_target_distance_m` of the EE at `ee_m`.
    fn check_distance(&self, r: &TaskRequest, ee_m: [f64; 3]) -> Result<(), TaskRejection> {
        if matches!(r.kind, TaskKind::Stand | TaskKind::Grip) {
            return Ok(());
        }
        let d = (0..3)
            .map(|k| (r.target_m[k] - ee_m[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        if d > self.max_target_distance_m {
            return Err(TaskRejection::TooFar {
                target_m: r.target_m,
                distance_m: d,
                max_m: self.max_target_distance_m,
            });
        }
        Ok(())
    }

    /// The robot side was silent: its watchdog held the robot meanwhile, so the next state is
    /// planned afresh (references re-seeded, q̈_pre zero, yaw unwrap restarted).
    pub fn on_silence(&mut self) {
        self.counters.silences += 1;
        self.planner.set_previous_accel([0.0; N]);
        self.reference.reset();
        self.yaw.reset();
        self.correction.reset();
        self.turn_correction.reset();
        self.last_desired = None;
        self.last_command = None;
    }

    /// One cycle for `state`, received at `wake_ns` of `clock`: writes the answering command
    /// (header left to the sender) and status. Errors other than a non-finite state are
    /// defects of the formulation or the solver set-up, not of the data.
    pub fn on_state(
        &mut self,
        state: &RobotState,
        wake_ns: u64,
        clock: &dyn MonotonicClock,
        command: &mut WholeBodyCommand,
        status: &mut PlannerStatus,
    ) -> Result<Answer, PlannerError> {
        // The planner's own forward kinematics of what the robot side measured (the message
        // contract): what a task's settling and the distance checks are taken against.
        let tool_measured = self.planner.kinematics().model().tcp_pose_in_world(
            &state.torso_position_m,
            &state.torso_rpy_rad,
            &state.arm_q_rad,
        );
        let ee_measured: [f64; 3] = tool_measured.translation.vector.into();
        let rotation_measured = tool_measured.rotation.to_rotation_matrix();
        if let Some(spec) = self.next_task(state.header.seq) {
            self.start(spec, state, ee_measured)?;
        }
        let measured = planner_input::<N>(state, &mut self.yaw);
        let input = match self.source {
            PlanSource::Measured => measured,
            PlanSource::Reference => {
                let (input, seeded) = self.reference.input(&measured);
                if seeded {
                    self.planner.set_previous_accel([0.0; N]);
                }
                self.correct_ee(&Vector3::from(ee_measured), &rotation_measured);
                input
            }
        };
        let out = match self.planner.step_timed(&input, clock) {
            Ok(o) => o,
            Err(PlannerError::NonFiniteState(i)) => {
                self.counters.non_finite_states += 1;
                return Ok(Answer::SkippedNonFinite(i));
            }
            Err(e) => return Err(e),
        };
        if self.source == PlanSource::Reference {
            self.reference.advance(&out);
        }
        let task_orientation = self.planner.task_orientation();
        self.last_desired = Some(Desired {
            position_m: out.ee_desired_m,
            progress: out.progress,
            task_id: self.planner.task_id(),
            orientation: out
                .orientation_desired
                .zip(task_orientation.map(|(_, mask)| mask)),
        });
        let seq = state.header.seq;
        *command = self.planner.command(&out, seq);
        if let Some(g) = &self.gripper {
            g.drive(command);
        }
        if self.source == PlanSource::Reference {
            self.base_feedback
                .correct(command, &out.q_next, &measured.q);
            if let Some(arm) = &self.arm_correction {
                self.correct_arm(arm, &out, &measured, state, command);
            }
        }
        // After every correction: the robot side must never reject what the planner sends.
        self.limits
            .enforce(command, self.last_command.as_ref(), self.dt_s);
        self.last_command = Some(*command);
        self.counters.cycles += 1;
        self.last_ee_m = Some(out.ee_position_m);
        let (target_m, goal_m) = self
            .planner
            .task_target_and_goal_m()
            .unwrap_or((out.ee_desired_m, out.ee_desired_m));
        let orientation_error_rad = task_orientation.map_or(0.0, |(r, mask)| {
            orientation_error(&rotation_measured, &r, mask).norm()
        });
        let unreachable = self.planner.task_flags() & task_flags::TARGET_UNREACHABLE != 0;
        if let Some(l) = self.life.as_mut() {
            if unreachable && l.reason == TaskReason::None {
                l.reason = TaskReason::Unreachable;
            }
            let entered = match l.spec.grip {
                Some(g) => l.update_grip(
                    state.time_s,
                    &MeasuredGripper {
                        width_m: state.gripper_width_m,
                        stalled: state.gripper_status & gripper_flags::STALLED != 0
                            && (state.gripper_target_width_m - g.width_m).abs()
                                <= GRIPPER_TARGET_MATCH_M,
                    },
                ),
                None => l.update(
                    state.time_s,
                    out.progress,
                    Vector3::from(ee_measured),
                    Vector3::from(goal_m),
                    orientation_error_rad,
                    &self.settle,
                ),
            };
            if entered == Some(TaskState::Arrived) && self.planner.stream_silent() {
                l.reason = TaskReason::StreamSilent;
            }
            if let Some(s) = entered {
                self.events.push(l.id(), s, l.reason);
            }
        }

        let c = self.planner.counters();
        *status = PlannerStatus {
            answers_state_seq: seq,
            task_id: self.planner.task_id(),
            compute_ns: clock.now_ns().saturating_sub(wake_ns),
            solve_ns: out.solve_ns,
            iterations: out.iterations,
            solver_status: out.outcome as u32,
            mode_used: out.mode as u32,
            active_lower: out.active_lower,
            active_upper: out.active_upper,
            bound_conflicts: out.bound_conflicts,
            ee_desired_m: out.ee_desired_m,
            ee_position_m: out.ee_position_m,
            progress: out.progress,
            solved_cycles: c.solved,
            relaxed_cycles: c.relaxed,
            failed_cycles: c.failed,
            solver_fallbacks: c.solver_fallbacks,
            reference_reseeds: self.reference.reseeds(),
            non_finite_states: self.counters.non_finite_states,
            tasks_rejected: self.counters.tasks_rejected,
            task_flags: self.planner.task_flags(),
            task_state: self.life.map_or(TaskState::None, |l| l.state) as u32,
            task_reason: self.life.map_or(TaskReason::None, |l| l.reason) as u32,
            tasks_waiting: (self.queue.len() + usize::from(self.pending.is_some())) as u32,
            task_target_m: target_m,
            task_goal_m: goal_m,
            task_error_m: norm_between(goal_m, ee_measured),
            task_events: self.events.count,
            recent_events: self.events.recent,
            ee_desired_orientation_xyzw: out
                .orientation_desired
                .map_or([0.0; 4], |r| quaternion_xyzw(&r)),
            task_orientation_xyzw: task_orientation.map_or([0.0; 4], |(r, _)| quaternion_xyzw(&r)),
            task_orientation_error_rad: orientation_error_rad,
            task_orientation_mask: task_orientation.map_or(0, |(_, mask)| u32::from(mask.bits())),
            ..PlannerStatus::default()
        };
        Ok(Answer::Answered)
    }

    /// The arm's share of the correction (`planner.reference.arm_correction`): the paper's
    /// problem offsets J1..J3 for the tool's position (with the EE integral), the whole arm's
    /// J1..J6 for its pose from the measured torso (its integrals shift the planner's targets
    /// instead, [`ProblemNode::correct_ee`]: beside the robot the base's lateral error needs more
    /// than the clip, and the whole body, not the clipped arm, then takes up the rest).
    fn correct_arm(
        &self,
        arm: &ArmCorrection,
        out: &CycleOutput<N, D>,
        measured: &PlannerInput<N>,
        state: &RobotState,
        command: &mut WholeBodyCommand,
    ) {
        if Planner::<N, D>::PLANS_ORIENTATION {
            let pose_q = |q: &[f64; N]| -> [f64; NQ_POSE] { std::array::from_fn(|i| q[i]) };
            let dtheta = arm.pose_offsets(
                self.planner.pose_kinematics(),
                &pose_q(&out.q_next),
                &pose_q(&measured.q),
                measured.tilt,
            );
            for (target, d) in command.arm_q_rad.iter_mut().zip(dtheta) {
                *target += d;
            }
        } else {
            let paper_q = |q: &[f64; N]| -> [f64; NQ] { std::array::from_fn(|i| q[i]) };
            let dtheta = arm.joint_offsets(
                self.planner.kinematics(),
                &paper_q(&out.q_next),
                &paper_q(&measured.q),
                &state.torso_rpy_rad,
                &self.correction.offset_m(),
            );
            for (target, d) in command.arm_q_rad.iter_mut().zip(dtheta) {
                *target += d;
            }
        }
    }

    /// The slow correction of the measured EE once the trajectory has ended (see
    /// [`EeCorrection`]); `measured_m` is the planner's own forward kinematics of the reported
    /// torso pose and arm joints (the message contract).
    /// The orientation's integral likewise, on the measured tool `rotation` against the
    /// orientation reference, about the axes the task's mask controls. Both shift the planner's
    /// targets unless the paper's arm correction takes the EE's.
    fn correct_ee(&mut self, measured_m: &Vector3<f64>, rotation: &Rotation3<f64>) {
        match self.last_desired {
            Some(d) if d.task_id == self.planner.task_id() => {
                if d.progress >= 1.0 {
                    self.correction
                        .update(&Vector3::from(d.position_m), measured_m, self.dt_s);
                    if let Some((desired, mask)) = d.orientation {
                        self.turn_correction
                            .integrate(&orientation_error(rotation, &desired, mask), self.dt_s);
                    }
                }
            }
            _ => {
                self.correction.reset();
                self.turn_correction.reset();
            }
        }
        if self.arm_correction.is_none() || Planner::<N, D>::PLANS_ORIENTATION {
            self.planner.set_ee_offset(self.correction.offset_m());
            self.planner
                .set_orientation_offset(self.turn_correction.offset_m());
        }
    }
}

/// The planner node of the configured problem (`planner.problem`): the paper's or the whole
/// arm's [`ProblemNode`], behind one type for the services, the lockstep loop and the replay.
pub enum PlannerNode {
    Paper(Box<ProblemNode<NQ, N_DIR>>),
    WholeArm(Box<ProblemNode<NQ_ARM, N_DIR_ARM>>),
}

/// `$body` with `$node` bound to whichever problem's node `$self` holds.
macro_rules! with_node {
    ($self:expr, $node:ident => $body:expr) => {
        match $self {
            PlannerNode::Paper($node) => $body,
            PlannerNode::WholeArm($node) => $body,
        }
    };
}

impl PlannerNode {
    /// Builds the configured problem's planner from the configuration and the URDF.
    pub fn new(cfg: &Config, urdf: &str) -> Result<Self, PlannerError> {
        Ok(match cfg.planner.problem {
            PlannerProblem::Paper => Self::Paper(Box::new(ProblemNode::with_planner(
                cfg,
                Planner::new(cfg, urdf)?,
            ))),
            PlannerProblem::WholeArm => Self::WholeArm(Box::new(ProblemNode::with_planner(
                cfg,
                Planner::whole_arm(cfg, urdf)?,
            ))),
        })
    }

    /// The problem it plans.
    pub fn problem(&self) -> PlannerProblem {
        match self {
            Self::Paper(_) => PlannerProblem::Paper,
            Self::WholeArm(_) => PlannerProblem::WholeArm,
        }
    }

    /// See [`ProblemNode::on_task`].
    pub fn on_task(&mut self, task: &Task) -> Result<Accepted, TaskRejection> {
        with_node!(self, n => n.on_task(task))
    }

    /// See [`ProblemNode::on_state`].
    pub fn on_state(
        &mut self,
        state: &RobotState,
        wake_ns: u64,
        clock: &dyn MonotonicClock,
        command: &mut WholeBodyCommand,
        status: &mut PlannerStatus,
    ) -> Result<Answer, PlannerError> {
        with_node!(self, n => n.on_state(state, wake_ns, clock, command, status))
    }

    /// See [`ProblemNode::on_silence`].
    pub fn on_silence(&mut self) {
        with_node!(self, n => n.on_silence())
    }

    pub fn counters(&self) -> NodeCounters {
        with_node!(self, n => n.counters())
    }

    /// The planner's cycle counters.
    pub fn planner_counters(&self) -> CycleCounters {
        with_node!(self, n => n.planner().counters())
    }

    /// The paper's kinematics (the robot model, the reachable heights).
    pub fn kinematics(&self) -> &WholeBodyKinematics {
        with_node!(self, n => n.planner().kinematics())
    }

    /// The limits every command is bounded to.
    pub fn limits(&self) -> &CommandLimits {
        with_node!(self, n => n.limits())
    }

    /// Times the references were re-seeded from the measurement.
    pub fn reference_reseeds(&self) -> u64 {
        with_node!(self, n => n.reference_reseeds())
    }

    /// A queue of `capacity` copies of this problem's cycle problems (see [`crate::qp::dump`]).
    pub fn dump_queue(&self, capacity: usize) -> (DumpSender, DumpReceiver) {
        match self {
            Self::Paper(_) => dump_queue_of::<NQ, N_DIR>(capacity),
            Self::WholeArm(_) => dump_queue_of::<NQ_ARM, N_DIR_ARM>(capacity),
        }
    }

    /// See [`Planner::copy_last_problems`].
    pub fn copy_last_problems(&self, cycle: u64, out: &mut CycleProblems) {
        with_node!(self, n => n.planner().copy_last_problems(cycle, out))
    }
}

fn norm_between(a: [f64; 3], b: [f64; 3]) -> f64 {
    (Vector3::from(a) - Vector3::from(b)).norm()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_is_unwrapped_across_pi() {
        let mut u = YawUnwrap::default();
        let a = u.unwrap(3.1);
        let b = u.unwrap(-3.1);
        assert_eq!(a, 3.1);
        assert!(
            (b - (2.0 * std::f64::consts::PI - 3.1)).abs() < 1e-12,
            "{b}"
        );
        assert!((u.unwrap(-3.0) - (b + 0.1)).abs() < 1e-12);
    }

    /// A task's orientation: its mask's bits name the tool axes, a unit quaternion (within
    /// rounding) gives the rotation; anything else is refused by name. Mask 0: none.
    #[test]
    fn a_task_orientation_is_checked_and_decoded() {
        let (s, c) = (0.3f64).sin_cos();
        let task = |xyzw: [f64; 4], mask: u32| Task {
            kind: TaskKind::Reach as u32,
            orientation_xyzw: xyzw,
            orientation_mask: mask,
            ..Task::default()
        };
        // A rotation of 0.6 rad about z, the quaternion slightly off unit.
        let r = task_request(&task([0.0, 0.0, s * 1.0002, c * 1.0002], 3)).expect("accepted");
        let o = r.orientation.expect("an orientation");
        assert_eq!(o.mask, OrientationMask::POINT);
        assert!((o.rotation.angle() - 0.6).abs() < 1e-12);
        assert!((o.rotation.axis().expect("axis").z - 1.0).abs() < 1e-12);
        assert_eq!(
            task_request(&task([0.0; 4], 0)).expect("ok").orientation,
            None
        );
        assert!(matches!(
            task_request(&task([0.0, 0.0, 0.0, 1.0], 8)),
            Err(TaskRejection::OrientationMask(8))
        ));
        let not_unit = task_request(&task([0.0, 0.0, 0.0, 0.5], 7)).expect_err("refused");
        assert!(not_unit.to_string().contains("norm 0.5"), "{not_unit}");
        assert!(matches!(
            task_request(&task([f64::NAN, 0.0, 0.0, 1.0], 7)),
            Err(TaskRejection::BadValue {
                field: "orientation_xyzw",
                ..
            })
        ));
        assert_eq!(not_unit.reason(), TaskReason::InvalidValue);
    }

    /// The paper's problem refuses an orientation (as a rejected task, by reason); the whole
    /// arm's accepts it.
    #[test]
    fn only_the_whole_arms_node_takes_an_orientation() {
        let mut cfg = Config::default();
        let task = Task {
            task_id: 5,
            kind: TaskKind::Reach as u32,
            target_m: [1.0, 0.0, 0.7],
            orientation_xyzw: [0.0, 1.0, 0.0, 0.0],
            orientation_mask: 3,
            ..Task::default()
        };
        let mut paper = PlannerNode::new(&cfg, tita_model::BUILTIN_URDF).expect("paper");
        assert_eq!(paper.problem(), PlannerProblem::Paper);
        let e = paper.on_task(&task).expect_err("refused");
        assert!(matches!(
            e,
            TaskRejection::Planner(PlannerError::OrientationNeedsWholeArm)
        ));
        assert_eq!(paper.counters().tasks_rejected, 1);
        cfg.planner.problem = PlannerProblem::WholeArm;
        let mut whole = PlannerNode::new(&cfg, tita_model::BUILTIN_URDF).expect("whole arm");
        assert_eq!(whole.on_task(&task).expect("accepted"), Accepted::New);
    }

    #[test]
    fn tasks_with_unknown_enums_are_rejected() {
        let t = Task {
            kind: 9,
            ..Task::default()
        };
        assert!(matches!(task_request(&t), Err(TaskRejection::Kind(9))));
        let t = Task {
            mode: 7,
            ..Task::default()
        };
        assert!(matches!(task_request(&t), Err(TaskRejection::Mode(7))));
        let t = Task {
            kind: TaskKind::Reach as u32,
            mode: TaskMode::Hard as u32,
            task_id: 3,
            target_m: [1.0, 0.0, 0.9],
            ..Task::default()
        };
        let r = task_request(&t).unwrap();
        assert_eq!(
            (r.id, r.kind, r.mode),
            (3, TaskKind::Reach, Some(EeTaskMode::Hard))
        );
    }
}
