//! Every task's life as the planner's statuses tell it: when it was accepted, became active,
//! arrived, settled or ended otherwise, and why.
//!
//! [`TaskTimeline`] reads statuses in order (each with a time the caller chooses: the robot
//! clock of the state it answers in a run, the wall clock in `tita task send`) and keeps one
//! [`TaskRecord`] per task id, from the running task's own fields and the transitions every
//! status carries (`PlannerStatus::recent_events`), so a task rejected or preempted between two
//! statuses is seen too.

use serde::Serialize;
use shared_types::msg::{PlannerStatus, TaskReason, TaskState, TASK_EVENTS_KEPT};

/// One transition as seen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Transition {
    pub task_id: u64,
    pub state: TaskState,
    /// The reason in words (empty for none).
    pub reason: &'static str,
    /// When it was seen, s (the caller's clock).
    pub time_s: f64,
}

/// A task's life.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TaskRecord {
    pub task_id: u64,
    /// The state it is in (its final one once `final`).
    pub state: TaskState,
    /// Why (empty for none).
    pub reason: &'static str,
    pub accepted_s: Option<f64>,
    pub active_s: Option<f64>,
    pub arrived_s: Option<f64>,
    pub settled_s: Option<f64>,
    /// When it ended otherwise (preempted, timed out, rejected), s.
    pub ended_s: Option<f64>,
    /// The target it asked for and the goal planned (closest reachable), m.
    pub target_m: Option<[f64; 3]>,
    pub goal_m: Option<[f64; 3]>,
    /// Distance of the EE from the goal when it was last the running task, m.
    pub final_error_m: Option<f64>,
}

impl TaskRecord {
    /// The record with its times counted from `t0_s`.
    pub fn relative_to(&self, t0_s: f64) -> Self {
        let shift = |t: Option<f64>| t.map(|t| t - t0_s);
        Self {
            accepted_s: shift(self.accepted_s),
            active_s: shift(self.active_s),
            arrived_s: shift(self.arrived_s),
            settled_s: shift(self.settled_s),
            ended_s: shift(self.ended_s),
            ..self.clone()
        }
    }

    /// Its state and reason in words: `timed out: ...`, `settled`.
    pub fn outcome(&self) -> String {
        let state = self.state.name().replace('_', " ");
        if self.reason.is_empty() {
            state
        } else {
            format!("{state}: {}", self.reason)
        }
    }

    fn new(task_id: u64) -> Self {
        Self {
            task_id,
            state: TaskState::None,
            reason: "",
            accepted_s: None,
            active_s: None,
            arrived_s: None,
            settled_s: None,
            ended_s: None,
            target_m: None,
            goal_m: None,
            final_error_m: None,
        }
    }

    /// Enters `state` at `time_s` (a task never leaves a final state).
    fn enter(&mut self, state: TaskState, reason: TaskReason, time_s: f64) -> bool {
        if self.state == state || self.state.is_final() {
            return false;
        }
        self.state = state;
        if reason != TaskReason::None {
            self.reason = reason.text();
        }
        let slot = match state {
            TaskState::Accepted => &mut self.accepted_s,
            TaskState::Active => &mut self.active_s,
            TaskState::Arrived => &mut self.arrived_s,
            TaskState::Settled => &mut self.settled_s,
            TaskState::Preempted | TaskState::TimedOut | TaskState::Rejected => &mut self.ended_s,
            TaskState::None => return true,
        };
        slot.get_or_insert(time_s);
        true
    }
}

/// The tasks seen so far, in the order they first appeared.
#[derive(Debug, Clone, Default)]
pub struct TaskTimeline {
    tasks: Vec<TaskRecord>,
    events_seen: Option<u64>,
    /// Transitions the statuses could not carry (more than they keep in one cycle).
    lost: u64,
}

impl TaskTimeline {
    pub fn new() -> Self {
        Self::default()
    }

    fn record(&mut self, task_id: u64) -> &mut TaskRecord {
        match self.tasks.iter().position(|t| t.task_id == task_id) {
            Some(i) => &mut self.tasks[i],
            None => {
                self.tasks.push(TaskRecord::new(task_id));
                let last = self.tasks.len() - 1;
                &mut self.tasks[last]
            }
        }
    }

    /// A status seen at `time_s`; returns the transitions it showed, oldest first. Task 0 (the
    /// planner holding the EE before any task) is not a task.
    pub fn observe(&mut self, s: &PlannerStatus, time_s: f64) -> Vec<Transition> {
        let mut out = Vec::new();
        let new = match self.events_seen {
            Some(seen) => s.task_events.saturating_sub(seen),
            None => s.task_events,
        };
        self.events_seen = Some(s.task_events);
        let kept = (new as usize).min(TASK_EVENTS_KEPT);
        self.lost += new - kept as u64;
        let running = (s.task_id != 0).then_some((s.task_id, s.task_state, s.task_reason));
        for (id, state, reason) in s.recent_events[..kept]
            .iter()
            .rev()
            .map(|e| (e.task_id, e.state, e.reason))
            .chain(running)
        {
            let (Some(state), Some(reason)) =
                (TaskState::from_u32(state), TaskReason::from_u32(reason))
            else {
                continue;
            };
            if id == 0 {
                continue;
            }
            let rec = self.record(id);
            // The running task was necessarily accepted, even when the statuses lost the event.
            if rec.state == TaskState::None && state != TaskState::Accepted {
                rec.enter(TaskState::Accepted, TaskReason::None, time_s);
            }
            if rec.enter(state, reason, time_s) {
                out.push(Transition {
                    task_id: id,
                    state,
                    reason: reason.text(),
                    time_s,
                });
            }
        }
        if let Some((id, ..)) = running {
            let rec = self.record(id);
            rec.target_m = Some(s.task_target_m);
            rec.goal_m = Some(s.task_goal_m);
            rec.final_error_m = Some(s.task_error_m);
        }
        out
    }

    /// Every task seen, in order of appearance.
    pub fn tasks(&self) -> &[TaskRecord] {
        &self.tasks
    }

    /// The task of this id, if seen.
    pub fn task(&self, task_id: u64) -> Option<&TaskRecord> {
        self.tasks.iter().find(|t| t.task_id == task_id)
    }

    /// Transitions lost because more happened in one cycle than a status keeps.
    pub fn lost(&self) -> u64 {
        self.lost
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::msg::TaskEvent;

    fn status(events: &[(u64, TaskState, TaskReason)], count: u64, running: u64) -> PlannerStatus {
        let mut s = PlannerStatus {
            task_events: count,
            task_id: running,
            ..PlannerStatus::default()
        };
        for (k, (id, state, reason)) in events.iter().rev().enumerate() {
            s.recent_events[k] = TaskEvent {
                task_id: *id,
                state: *state as u32,
                reason: *reason as u32,
            };
        }
        s
    }

    #[test]
    fn transitions_from_events_and_the_running_task() {
        use TaskReason as R;
        use TaskState::*;
        let mut t = TaskTimeline::new();
        // Task 1 accepted and active in one cycle, task 9 rejected in the same.
        let mut s = status(
            &[
                (1, Accepted, R::None),
                (9, Rejected, R::TooFar),
                (1, Active, R::None),
            ],
            3,
            1,
        );
        s.task_state = Active as u32;
        let seen = t.observe(&s, 0.5);
        assert_eq!(seen.len(), 3, "{seen:?}");
        s.task_state = Arrived as u32;
        assert_eq!(t.observe(&s, 1.0).len(), 1);
        assert_eq!(t.observe(&s, 1.1).len(), 0);
        // Task 2 replaces it.
        let mut s2 = status(
            &[
                (9, Rejected, R::TooFar),
                (1, Active, R::None),
                (2, Accepted, R::None),
                (1, Preempted, R::Replaced),
            ],
            5,
            1,
        );
        s2.task_state = Arrived as u32;
        t.observe(&s2, 2.0);
        let one = t.task(1).expect("task 1");
        assert_eq!(
            (
                one.state,
                one.accepted_s,
                one.active_s,
                one.arrived_s,
                one.ended_s
            ),
            (Preempted, Some(0.5), Some(0.5), Some(1.0), Some(2.0))
        );
        assert_eq!(one.reason, "replaced by a newer task");
        let nine = t.task(9).expect("task 9");
        assert_eq!((nine.state, nine.reason), (Rejected, R::TooFar.text()));
        assert_eq!(t.task(2).map(|r| r.state), Some(Accepted));
        assert_eq!(t.lost(), 0);
        // Seven transitions in one cycle: three lost.
        t.observe(&status(&[], 12, 0), 3.0);
        assert_eq!(t.lost(), 3);
    }
}
