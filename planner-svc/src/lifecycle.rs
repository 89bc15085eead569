//! The life of a task: accepted, active, arrived, settled, or preempted, timed out, rejected.
//!
//! Beyond the paper, which runs one reach: a planner that takes tasks from users' tools has to
//! say what it did with each. [`TaskLife`] follows the running task from the planner's outputs
//! and the measured EE; [`TaskQueue`] holds the tasks queued behind it (fixed capacity, no
//! allocation); [`TaskEvents`] counts the transitions and keeps the newest, which the status
//! carries. Pure data in, no clock: times are the robot's.

use nalgebra::Vector3;
use shared_types::contract::GripperTarget;
use shared_types::msg::{TaskEvent, TaskReason, TaskState, TASK_EVENTS_KEPT};

use crate::TaskRequest;

/// Tasks a planner holds queued behind the running one.
pub const QUEUE_CAPACITY: usize = 32;

/// What the robot side measured of the gripper, for a grip's settling.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeasuredGripper {
    /// Opening between the fingers, m.
    pub width_m: f64,
    /// The fingers stalled on the way to this grip's target (not an earlier one's).
    pub stalled: bool,
}

/// What a task asks for besides its trajectory: when it starts and when it is done.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskSpec {
    pub request: TaskRequest,
    /// A grip's gripper target (`TaskKind::Grip`; `None` for the other kinds).
    pub grip: Option<GripperTarget>,
    /// First robot state the task may start at (`Task::start_state_seq`).
    pub start_state_seq: u64,
    /// Settled within this of the goal (a grip: of its opening), m.
    pub tolerance_m: f64,
    /// Timed out when not settled this long after becoming active (0: never), s.
    pub timeout_s: f64,
    /// A stand has settled after holding this long (0: like a reach, once at rest), s.
    pub hold_s: f64,
}

/// The settling check's parameters (`[task]`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SettleRule {
    /// Slower than this counts as at rest, m/s.
    pub speed_mps: f64,
    /// Time constant of the EE speed's low-pass, s.
    pub filter_s: f64,
    /// A task with the tool's orientation has settled only with its error within this, rad.
    pub orientation_tolerance_rad: f64,
}

/// Every transition since start: the count and the newest [`TASK_EVENTS_KEPT`], newest first
/// (as the status carries them).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TaskEvents {
    pub count: u64,
    pub recent: [TaskEvent; TASK_EVENTS_KEPT],
}

impl TaskEvents {
    pub fn push(&mut self, task_id: u64, state: TaskState, reason: TaskReason) {
        self.count += 1;
        self.recent.copy_within(0..TASK_EVENTS_KEPT - 1, 1);
        self.recent[0] = TaskEvent {
            task_id,
            state: state as u32,
            reason: reason as u32,
        };
    }
}

/// The running task's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskLife {
    pub spec: TaskSpec,
    pub state: TaskState,
    pub reason: TaskReason,
    /// When it became active, robot clock, s.
    pub start_time_s: f64,
    /// Distance of the measured EE from the goal at the last update, m.
    pub error_m: f64,
    /// Low-passed EE velocity (`None` until two samples), m/s. The vector is filtered, not its
    /// norm: the norm of a noisy velocity averages to the noise, not to zero.
    velocity_mps: Option<Vector3<f64>>,
    last_ee_m: Option<Vector3<f64>>,
    last_time_s: f64,
    /// A grip closes (its target is narrower than the opening it started from); set at its
    /// first update.
    closing: Option<bool>,
}

impl TaskLife {
    /// `spec` became active at `time_s`.
    pub fn start(spec: TaskSpec, time_s: f64) -> Self {
        Self {
            spec,
            state: TaskState::Active,
            reason: TaskReason::None,
            start_time_s: time_s,
            error_m: f64::NAN,
            velocity_mps: None,
            last_ee_m: None,
            last_time_s: time_s,
            closing: None,
        }
    }

    /// The task's id.
    pub fn id(&self) -> u64 {
        self.spec.request.id
    }

    /// One cycle: the trajectory's `progress` (1 at its end), the measured EE and the goal at
    /// robot time `time_s`, and the measured tool orientation's error against the task's (0
    /// without one), rad. Returns the state entered, if it changed.
    pub fn update(
        &mut self,
        time_s: f64,
        progress: f64,
        ee_m: Vector3<f64>,
        goal_m: Vector3<f64>,
        orientation_error_rad: f64,
        rule: &SettleRule,
    ) -> Option<TaskState> {
        self.error_m = (goal_m - ee_m).norm();
        if let Some(prev) = self.last_ee_m {
            let dt = time_s - self.last_time_s;
            if dt > 0.0 {
                let v = (ee_m - prev) / dt;
                // The first difference seeds the filter; then a first-order low-pass.
                let a = (dt / rule.filter_s).min(1.0);
                self.velocity_mps = Some(match self.velocity_mps {
                    Some(f) => f + (v - f) * a,
                    None => v,
                });
            }
        }
        let speed_mps = self.velocity_mps.map_or(f64::INFINITY, |v| v.norm());
        self.last_ee_m = Some(ee_m);
        self.last_time_s = time_s;
        if self.state.is_final() {
            return None;
        }
        let elapsed = time_s - self.start_time_s;
        let hold =
            self.spec.request.kind == shared_types::msg::TaskKind::Stand && self.spec.hold_s > 0.0;
        // A stream held silent has not arrived anywhere it was sent: it waits to resume.
        let held = self.reason == TaskReason::StreamSilent;
        let next = if self.state == TaskState::Active && progress >= 1.0 {
            Some(TaskState::Arrived)
        } else if self.state == TaskState::Arrived
            && !held
            && if hold {
                elapsed >= self.spec.hold_s
            } else {
                self.error_m <= self.spec.tolerance_m
                    && speed_mps <= rule.speed_mps
                    && orientation_error_rad <= rule.orientation_tolerance_rad
            }
        {
            Some(TaskState::Settled)
        } else if self.timed_out(time_s) {
            Some(TaskState::TimedOut)
        } else {
            None
        };
        self.enter(next)
    }

    /// Not settled within `spec.timeout_s` (0: never) of becoming active, at `time_s`.
    fn timed_out(&self, time_s: f64) -> bool {
        self.spec.timeout_s > 0.0 && time_s - self.start_time_s >= self.spec.timeout_s
    }

    /// Enters `next`, if any; returns it.
    fn enter(&mut self, next: Option<TaskState>) -> Option<TaskState> {
        if let Some(s) = next {
            self.state = s;
        }
        next
    }

    /// One cycle of a grip (`spec.grip`) at robot time `time_s` with the gripper as measured:
    /// settled once the opening is within the tolerance of the target, or once the fingers
    /// stall on the way (reason `Grasped` when it closes, `Blocked` when it opens); timed out
    /// after `spec.timeout_s`. `error_m` is the opening's distance from the target. Returns the
    /// state entered, if it changed. A task that is no grip does not change.
    pub fn update_grip(&mut self, time_s: f64, gripper: &MeasuredGripper) -> Option<TaskState> {
        let grip = self.spec.grip?;
        self.error_m = (gripper.width_m - grip.width_m).abs();
        self.last_time_s = time_s;
        if self.state.is_final() {
            return None;
        }
        let closing = *self.closing.get_or_insert(grip.width_m < gripper.width_m);
        let next = if self.error_m <= self.spec.tolerance_m {
            Some(TaskState::Settled)
        } else if gripper.stalled {
            self.reason = if closing {
                TaskReason::Grasped
            } else {
                TaskReason::Blocked
            };
            Some(TaskState::Settled)
        } else if self.timed_out(time_s) {
            Some(TaskState::TimedOut)
        } else {
            None
        };
        self.enter(next)
    }

    /// A stream held silent has a new target: active again. Returns whether it was held.
    pub fn resume(&mut self) -> bool {
        if self.state == TaskState::Arrived && self.reason == TaskReason::StreamSilent {
            self.state = TaskState::Active;
            self.reason = TaskReason::None;
            true
        } else {
            false
        }
    }

    /// Ends the task as replaced.
    pub fn preempt(&mut self) {
        self.state = TaskState::Preempted;
        self.reason = TaskReason::Replaced;
    }
}

/// Tasks queued behind the running one, in order; fixed capacity.
#[derive(Debug, Clone)]
pub struct TaskQueue {
    items: [Option<TaskSpec>; QUEUE_CAPACITY],
    head: usize,
    len: usize,
}

impl Default for TaskQueue {
    fn default() -> Self {
        Self {
            items: [None; QUEUE_CAPACITY],
            head: 0,
            len: 0,
        }
    }
}

impl TaskQueue {
    /// Appends `spec`; `Err` (and nothing queued) when full.
    // The refused spec comes back by value: boxing it would allocate on the real-time path.
    #[allow(clippy::result_large_err)]
    pub fn push(&mut self, spec: TaskSpec) -> Result<(), TaskSpec> {
        if self.len == QUEUE_CAPACITY {
            return Err(spec);
        }
        self.items[(self.head + self.len) % QUEUE_CAPACITY] = Some(spec);
        self.len += 1;
        Ok(())
    }

    /// The oldest task, removed.
    pub fn pop(&mut self) -> Option<TaskSpec> {
        if self.len == 0 {
            return None;
        }
        let spec = self.items[self.head].take();
        self.head = (self.head + 1) % QUEUE_CAPACITY;
        self.len -= 1;
        spec
    }

    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Whether a task of this id is queued.
    pub fn contains(&self, task_id: u64) -> bool {
        (0..self.len).any(|i| {
            self.items[(self.head + i) % QUEUE_CAPACITY].is_some_and(|s| s.request.id == task_id)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::msg::TaskKind;

    fn spec(id: u64, kind: TaskKind, timeout_s: f64, hold_s: f64) -> TaskSpec {
        TaskSpec {
            request: TaskRequest {
                id,
                kind,
                target_m: [1.0, 0.0, 0.8],
                duration_s: 0.0,
                mode: None,
                sent_s: None,
                orientation: None,
            },
            grip: (kind == TaskKind::Grip).then_some(GripperTarget {
                width_m: 0.0,
                effort_nm: 2.0,
            }),
            start_state_seq: 0,
            tolerance_m: 0.001,
            timeout_s,
            hold_s,
        }
    }

    fn reading(width_m: f64, stalled: bool) -> MeasuredGripper {
        MeasuredGripper { width_m, stalled }
    }

    /// A grip settles on its opening, or on a stall, named by the way it went.
    #[test]
    fn a_grip_settles_at_its_opening_or_when_the_fingers_stall() {
        // Closing to 0 from 40 mm: moving, then there.
        let mut life = TaskLife::start(spec(1, TaskKind::Grip, 2.0, 0.0), 0.0);
        assert_eq!(life.update_grip(0.1, &reading(0.04, false)), None);
        assert_eq!(life.update_grip(0.2, &reading(0.02, false)), None);
        assert_eq!(
            life.update_grip(0.5, &reading(0.0008, false)),
            Some(TaskState::Settled)
        );
        assert_eq!(life.reason, TaskReason::None);
        assert!((life.error_m - 0.0008).abs() < 1e-15);
        // Closing on something: stalled short of the target.
        let mut life = TaskLife::start(spec(2, TaskKind::Grip, 2.0, 0.0), 0.0);
        life.update_grip(0.1, &reading(0.04, false));
        assert_eq!(
            life.update_grip(0.3, &reading(0.02, true)),
            Some(TaskState::Settled)
        );
        assert_eq!(life.reason, TaskReason::Grasped);
        assert_eq!(life.update_grip(0.4, &reading(0.02, true)), None, "final");
        // Opening against something.
        let mut grip = spec(3, TaskKind::Grip, 2.0, 0.0);
        grip.grip = Some(GripperTarget {
            width_m: 0.07,
            effort_nm: 2.0,
        });
        let mut life = TaskLife::start(grip, 0.0);
        life.update_grip(0.1, &reading(0.01, false));
        life.update_grip(0.3, &reading(0.03, true));
        assert_eq!(
            (life.state, life.reason),
            (TaskState::Settled, TaskReason::Blocked)
        );
        // Neither: timed out.
        let mut life = TaskLife::start(spec(4, TaskKind::Grip, 2.0, 0.0), 0.0);
        life.update_grip(0.1, &reading(0.04, false));
        assert_eq!(
            life.update_grip(2.0, &reading(0.03, false)),
            Some(TaskState::TimedOut)
        );
        // A reach is no grip.
        let mut life = TaskLife::start(spec(5, TaskKind::Reach, 2.0, 0.0), 0.0);
        assert_eq!(life.update_grip(0.1, &reading(0.0, true)), None);
        assert_eq!(life.state, TaskState::Active);
    }

    const RULE: SettleRule = SettleRule {
        speed_mps: 0.005,
        filter_s: 0.05,
        orientation_tolerance_rad: 0.005,
    };

    /// A task with the tool's orientation settles only once that is within its tolerance too.
    #[test]
    fn a_reach_with_an_orientation_settles_once_the_tool_is_turned() {
        let goal = Vector3::new(1.0, 0.0, 0.8);
        let mut life = TaskLife::start(spec(4, TaskKind::Reach, 0.0, 0.0), 0.0);
        assert_eq!(
            life.update(0.0, 1.0, goal, goal, 0.02, &RULE),
            Some(TaskState::Arrived)
        );
        let mut settled_at = None;
        for k in 1..400 {
            let t = k as f64 * 1e-3;
            let off_rad = 0.02 * (1.0 - t / 0.2).max(0.0);
            if life.update(t, 1.0, goal, goal, off_rad, &RULE) == Some(TaskState::Settled) {
                settled_at = Some(t);
            }
        }
        // 0.02 rad falling to 0 over 0.2 s is within 5 mrad from 0.15 s on.
        let t = settled_at.expect("settled");
        assert!((0.15..0.16).contains(&t), "{t}");
    }

    /// Active until the trajectory ends, arrived while the EE is still off or moving, settled
    /// once within the tolerance and at rest.
    #[test]
    fn a_reach_arrives_then_settles() {
        let goal = Vector3::new(1.0, 0.0, 0.8);
        let mut life = TaskLife::start(spec(3, TaskKind::Reach, 0.0, 0.0), 0.0);
        let mut seen = Vec::new();
        let dt = 0.001;
        for k in 1..=2000 {
            let t = k as f64 * dt;
            let progress = (t / 1.0).min(1.0);
            // The EE approaches the goal: 5 mm off at the trajectory's end, then closing in.
            let off = 0.005 * (-(t - 1.0).max(0.0) / 0.05).exp();
            let ee = goal - Vector3::new(off, 0.0, 0.0);
            if let Some(s) = life.update(t, progress, ee, goal, 0.0, &RULE) {
                seen.push((s, t));
            }
        }
        assert_eq!(seen.len(), 2, "{seen:?}");
        assert_eq!(seen[0], (TaskState::Arrived, 1.0));
        assert_eq!(seen[1].0, TaskState::Settled);
        // Within 1 mm once e^(-x/0.05) < 0.2 (80 ms) and the filtered speed below 5 mm/s.
        assert!(seen[1].1 > 1.08 && seen[1].1 < 1.3, "{seen:?}");
        assert!(life.error_m < 0.001);
    }

    #[test]
    fn a_task_that_never_settles_times_out_and_a_hold_holds_its_time() {
        let goal = Vector3::new(1.0, 0.0, 0.8);
        let mut life = TaskLife::start(spec(1, TaskKind::Reach, 2.0, 0.0), 10.0);
        let off = goal + Vector3::new(0.0, 0.0, 0.01);
        let mut last = None;
        for k in 0..3000 {
            let t = 10.0 + k as f64 * 0.001;
            if let Some(s) = life.update(t, 1.0, off, goal, 0.0, &RULE) {
                last = Some((s, t));
            }
        }
        let (state, t) = last.expect("a transition");
        assert_eq!(state, TaskState::TimedOut);
        assert!((t - 12.0).abs() < 1.5e-3, "{t}");

        let mut hold = TaskLife::start(spec(2, TaskKind::Stand, 0.0, 0.5), 0.0);
        let mut settled = None;
        for k in 0..1000 {
            let t = k as f64 * 0.001;
            // A hold settles on time even with the EE moving.
            let ee = goal + Vector3::new(0.01 * t, 0.0, 0.0);
            if hold.update(t, 1.0, ee, goal, 0.0, &RULE) == Some(TaskState::Settled) {
                settled = Some(t);
            }
        }
        assert!((settled.expect("held") - 0.5).abs() < 1.5e-3);
        hold.preempt();
        assert_eq!(hold.state, TaskState::Preempted);
    }

    #[test]
    fn the_queue_keeps_order_and_capacity() {
        let mut q = TaskQueue::default();
        for id in 1..=QUEUE_CAPACITY as u64 {
            q.push(spec(id, TaskKind::Reach, 0.0, 0.0)).expect("room");
        }
        assert!(q.push(spec(99, TaskKind::Reach, 0.0, 0.0)).is_err());
        assert!(q.contains(5) && !q.contains(99));
        assert_eq!(q.pop().map(|s| s.request.id), Some(1));
        q.push(spec(100, TaskKind::Reach, 0.0, 0.0))
            .expect("room again");
        let order: Vec<u64> = std::iter::from_fn(|| q.pop().map(|s| s.request.id)).collect();
        assert_eq!(order.len(), QUEUE_CAPACITY);
        assert_eq!((order[0], order[QUEUE_CAPACITY - 1]), (2, 100));
        assert!(q.is_empty());
    }
}
