//! Tasks a viewer asks for (`tita run --live --live-tasks`): the live view's requests (see
//! [`recorder::requests`]) as the planner's tasks, and what the run says of those it refused.

use recorder::requests::{RequestError, RequestMode, TaskRequest, TaskRequests};
use shared_types::msg::{task_options, Task, TaskKind, TaskMode};

/// Task ids of the viewer's requests start here: clear of the run's own and of `tita task`'s
/// clock-derived ids.
pub const FIRST_LIVE_TASK_ID: u64 = 1 << 16;

/// The task of request `r` with id `task_id`; `default_mode` when it names none.
pub fn task_of(r: &TaskRequest, task_id: u64, default_mode: TaskMode) -> Task {
    Task {
        task_id,
        target_m: r.target,
        duration_s: r.duration_s,
        kind: TaskKind::Reach as u32,
        mode: match r.mode {
            Some(RequestMode::Auto) => TaskMode::Auto,
            Some(RequestMode::Hard) => TaskMode::Hard,
            Some(RequestMode::Soft) => TaskMode::Soft,
            None => default_mode,
        } as u32,
        tolerance_m: r.tolerance_m,
        timeout_s: r.timeout_s,
        flags: if r.queue { task_options::QUEUE } else { 0 },
        ..Task::default()
    }
}

/// The viewer's requests of a run: turned into tasks, refusals counted.
#[derive(Debug)]
pub struct LiveTasks {
    pub requests: TaskRequests,
    next_id: u64,
    default_mode: TaskMode,
    /// Requests refused, and the first refusal in words.
    pub refused: u64,
    pub first_refusal: Option<String>,
}

impl LiveTasks {
    pub fn new(default_mode: TaskMode) -> Self {
        Self {
            requests: TaskRequests::default(),
            next_id: FIRST_LIVE_TASK_ID,
            default_mode,
            refused: 0,
            first_refusal: None,
        }
    }

    /// The tasks of the requests received since the last call; `check` refuses a target (the
    /// workspace a task may ask for) with its reason.
    pub fn take(&mut self, check: impl Fn(&TaskRequest) -> Result<(), String>) -> Vec<Task> {
        let mut out = Vec::new();
        for r in self.requests.take() {
            match r.map_err(|e: RequestError| e.to_string()).and_then(|r| {
                check(&r)?;
                Ok(r)
            }) {
                Ok(r) => {
                    out.push(task_of(&r, self.next_id, self.default_mode));
                    self.next_id += 1;
                }
                Err(why) => {
                    eprintln!("tita run: a task request from the live view was refused: {why}");
                    self.refused += 1;
                    self.first_refusal.get_or_insert(why);
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use recorder::requests::parse_request;

    #[test]
    fn a_request_is_a_reach() {
        let r = parse_request(br#"{"target": [1.0, 0.2, 0.7], "mode": "hard", "queue": true}"#)
            .expect("request");
        let t = task_of(&r, 70_000, TaskMode::Auto);
        assert_eq!(t.task_id, 70_000);
        assert_eq!(t.kind, TaskKind::Reach as u32);
        assert_eq!(t.mode, TaskMode::Hard as u32);
        assert_eq!(t.flags, task_options::QUEUE);
        assert_eq!(t.target_m, [1.0, 0.2, 0.7]);
        let r = parse_request(br#"{"target": [1.0, 0.2, 0.7]}"#).expect("request");
        assert_eq!(task_of(&r, 1, TaskMode::Soft).mode, TaskMode::Soft as u32);
    }
}
