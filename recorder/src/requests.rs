//! Task requests from a viewer: with the live view's task requests on (`tita run --live
//! --live-tasks`), a Foxglove Publish panel (or any client of the Foxglove WebSocket protocol)
//! sends JSON on the client channel [`TASK_REQUEST_TOPIC`]; each message is checked here and
//! queued for the caller, which turns it into a task. The server also advertises a channel of
//! that topic with the request's JSON schema, so a viewer shows what to send.

use std::collections::VecDeque;
use std::fmt;
use std::sync::{Arc, Mutex};

use foxglove::websocket::{Client, ClientChannel, ServerListener};
use schemars::JsonSchema;
use serde::Deserialize;

/// The topic of task requests.
pub const TASK_REQUEST_TOPIC: &str = "/task_request";
/// The schema name of [`TaskRequest`].
pub const TASK_REQUEST_SCHEMA: &str = "tita.TaskRequest";
/// Requests kept for the caller; more are dropped and counted.
const REQUESTS_KEPT: usize = 64;

/// A reach the viewer asks for, as JSON: `{"target": [1.0, -0.1, 0.75]}` and optionally the
/// other fields.
#[derive(Debug, Clone, PartialEq, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TaskRequest {
    /// EE target in the world, m.
    pub target: [f64; 3],
    /// Duration of the EE trajectory (0: the planner chooses from the distance), s.
    #[serde(default)]
    pub duration_s: f64,
    /// Settled within this of the goal (0: the planner's `task.tolerance_m`), m.
    #[serde(default)]
    pub tolerance_m: f64,
    /// Timed out when not settled this long after starting (0: no limit), s.
    #[serde(default)]
    pub timeout_s: f64,
    /// EE-task mode: `auto`, `hard` or `soft` (absent: the configuration's `planner.mode`).
    #[serde(default)]
    pub mode: Option<RequestMode>,
    /// Queue it behind the running task instead of replacing it.
    #[serde(default)]
    pub queue: bool,
}

/// EE-task mode of a [`TaskRequest`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RequestMode {
    Auto,
    Hard,
    Soft,
}

/// Why a message on the request channel is not a request.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    #[error("not a {TASK_REQUEST_SCHEMA} in JSON: {0}")]
    Json(String),
    #[error("the channel's encoding is {0:?}, not json")]
    Encoding(String),
    #[error("{field} = {value} is not a finite, non-negative number")]
    BadValue { field: &'static str, value: f64 },
    #[error("target {0:?} is not finite")]
    NotFinite([f64; 3]),
}

/// The request of a JSON message.
pub fn parse_request(payload: &[u8]) -> Result<TaskRequest, RequestError> {
    let r: TaskRequest =
        serde_json::from_slice(payload).map_err(|e| RequestError::Json(e.to_string()))?;
    if !r.target.iter().all(|v| v.is_finite()) {
        return Err(RequestError::NotFinite(r.target));
    }
    for (field, value) in [
        ("duration_s", r.duration_s),
        ("tolerance_m", r.tolerance_m),
        ("timeout_s", r.timeout_s),
    ] {
        if !(value.is_finite() && value >= 0.0) {
            return Err(RequestError::BadValue { field, value });
        }
    }
    Ok(r)
}

/// The JSON schema of [`TaskRequest`] (what the advertised channel carries).
pub fn request_schema() -> String {
    crate::cdr::json_schema::<TaskRequest>().to_string()
}

#[derive(Debug, Default)]
struct Inbox {
    queue: VecDeque<Result<TaskRequest, RequestError>>,
    dropped: u64,
}

/// The requests received, shared between the server (which adds) and the caller (which
/// takes). Not on any real-time path: the live view runs in the launcher's process.
#[derive(Clone, Default)]
pub struct TaskRequests(Arc<Mutex<Inbox>>);

impl fmt::Debug for TaskRequests {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TaskRequests").finish_non_exhaustive()
    }
}

impl PartialEq for TaskRequests {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}

impl TaskRequests {
    /// Every request received since the last call, in order.
    pub fn take(&self) -> Vec<Result<TaskRequest, RequestError>> {
        let mut inbox = self.0.lock().unwrap_or_else(|e| e.into_inner());
        inbox.queue.drain(..).collect()
    }

    /// Requests dropped because the caller had not taken the earlier ones.
    pub fn dropped(&self) -> u64 {
        self.0.lock().unwrap_or_else(|e| e.into_inner()).dropped
    }

    fn push(&self, r: Result<TaskRequest, RequestError>) {
        let mut inbox = self.0.lock().unwrap_or_else(|e| e.into_inner());
        if inbox.queue.len() >= REQUESTS_KEPT {
            inbox.dropped += 1;
        } else {
            inbox.queue.push_back(r);
        }
    }
}

impl ServerListener for TaskRequests {
    fn on_message_data(&self, _client: Client, channel: &ClientChannel, payload: &[u8]) {
        if channel.topic != TASK_REQUEST_TOPIC {
            return;
        }
        self.push(if channel.encoding == "json" {
            parse_request(payload)
        } else {
            Err(RequestError::Encoding(channel.encoding.clone()))
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_are_checked() {
        let r = parse_request(br#"{"target": [1.0, -0.1, 0.75]}"#).expect("request");
        assert_eq!(r.target, [1.0, -0.1, 0.75]);
        assert_eq!((r.duration_s, r.mode, r.queue), (0.0, None, false));
        let r = parse_request(br#"{"target": [1, 0, 0.8], "mode": "soft", "duration_s": 3}"#)
            .expect("request");
        assert_eq!((r.mode, r.duration_s), (Some(RequestMode::Soft), 3.0));
        assert!(matches!(
            parse_request(br#"{"target": [1, 0]}"#),
            Err(RequestError::Json(_))
        ));
        assert!(matches!(
            parse_request(br#"{"target": [1, 0, 0.8], "speed": 2}"#),
            Err(RequestError::Json(_))
        ));
        assert!(matches!(
            parse_request(br#"{"target": [1, 0, 0.8], "timeout_s": -1}"#),
            Err(RequestError::BadValue {
                field: "timeout_s",
                ..
            })
        ));
        assert!(matches!(
            parse_request(b"hello"),
            Err(RequestError::Json(_))
        ));
        let schema = request_schema();
        assert!(schema.contains("\"target\""), "{schema}");
    }

    #[test]
    fn the_inbox_is_bounded() {
        let q = TaskRequests::default();
        for _ in 0..(REQUESTS_KEPT + 3) {
            q.push(Err(RequestError::Encoding("cdr".into())));
        }
        assert_eq!(q.take().len(), REQUESTS_KEPT);
        assert_eq!(q.dropped(), 3);
        assert!(q.take().is_empty());
    }
}
