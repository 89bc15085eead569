//! The gateway's DDS side: its topics, and [`Gateway::step`], which the binary calls about
//! every millisecond with the domain's newest state and status.
//!
//! The gateway is a process of its own beside the planner and the robot side: whatever DDS
//! does (a slow subscriber, discovery, a full send window) costs their 1 kHz loop nothing.
//! Every writer is reliable with a full window failing the sample (never blocking, counted),
//! keep-last 1; the goal reader is best effort (it matches any writer).

use std::collections::HashMap;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use ros2_client::{Publisher, Subscription};
use shared_types::msg::{PlannerStatus, RobotState, Task, TaskMode};
use tita_model::RobotModel;
use tita_ros::msg::{JointState, StringMsg, Time};
use tita_ros::participant::{next_deadline, publisher_qos, subscription_qos, Participant};
use tita_ros::LinkError;

use crate::feedback::{ee_pose, joint_state, transforms, TaskStatusReport};
use crate::goal::{goal_of, GoalStream};
use crate::msg::{type_names, PoseStamped, TfMessage};

/// Where and how often the gateway speaks.
#[derive(Debug, Clone, PartialEq)]
pub struct GatewaySettings {
    /// ROS 2 domain id.
    pub domain_id: u16,
    /// Namespace of the topics without slashes (empty: at the root). `/tf` is always at the
    /// root, as tf2 listens there.
    pub namespace: String,
    /// Discovery and traffic on 127.0.0.1 only.
    pub loopback_only: bool,
    /// Periods of `joint_states`, `/tf`, `ee/pose`, and of `ee/task_status` besides its
    /// changes.
    pub joint_states_period: Duration,
    pub tf_period: Duration,
    pub ee_pose_period: Duration,
    pub task_status_period: Duration,
    /// A pose stream quiet this long has ended (its newest pose goes as the last target), s.
    pub goal_quiet_s: f64,
    /// EE-task mode of the goals' tasks.
    pub mode: TaskMode,
    /// The first task id the gateway gives.
    pub first_task_id: u64,
    /// The planner plans the tool's orientation (`planner.problem = "whole-arm"`): goals'
    /// orientations go with their tasks.
    pub plans_orientation: bool,
}

/// The gateway's topics relative to its namespace.
pub mod topics {
    pub const TARGET_POSE: &str = "ee/target_pose";
    pub const JOINT_STATES: &str = "joint_states";
    pub const EE_POSE: &str = "ee/pose";
    pub const TASK_STATUS: &str = "ee/task_status";
    /// Absolute.
    pub const TF: &str = "/tf";
}

/// What the gateway did since it started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GatewayCounters {
    /// Poses received, and those refused (unknown frame, not finite, undecodable).
    pub goals: u64,
    pub goals_refused: u64,
    /// Tasks handed to the planner.
    pub tasks_sent: u64,
    /// Messages published on `joint_states`, `/tf`, `ee/pose`, `ee/task_status`.
    pub published: [u64; 4],
    /// Publications that failed (a full send window): dropped.
    pub publish_failures: u64,
}

struct Endpoints {
    goals: Subscription<PoseStamped>,
    joint_states: Publisher<JointState>,
    tf: Publisher<TfMessage>,
    ee_pose: Publisher<PoseStamped>,
    task_status: Publisher<StringMsg>,
    _participant: Participant,
}

/// The gateway: poses in, tasks out through the caller, the domain's state published.
pub struct Gateway {
    ep: Endpoints,
    settings: GatewaySettings,
    goals: GoalStream,
    frames: recorder::frames::FrameModel,
    model: RobotModel,
    /// Next publication of each periodic topic (joint states, tf, EE pose, task status).
    deadlines: [Instant; 4],
    /// (task id, state, reason) of the last task status published.
    last_reported: Option<(u64, u32, u32)>,
    /// The pose stamp and the ignored orientation of the tasks this gateway started.
    started: HashMap<u64, (Time, bool)>,
    counters: GatewayCounters,
}

/// Errors of [`Gateway::open`].
#[derive(Debug, thiserror::Error)]
pub enum GatewayError {
    #[error(transparent)]
    Link(#[from] LinkError),
    #[error("the robot model")]
    Model(#[from] tita_model::ModelError),
}

/// ROS time: the wall clock (Unix time).
pub fn ros_now() -> Time {
    Time::from_unix_duration(
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default(),
    )
}

impl Gateway {
    /// Joins the ROS 2 domain and opens the topics; the URDF gives the frames and the tool
    /// point.
    pub fn open(settings: GatewaySettings, urdf: &str) -> Result<Self, GatewayError> {
        let mut p = Participant::join(
            settings.domain_id,
            &settings.namespace,
            settings.loopback_only,
            "tita_gateway",
        )?;
        let ns = settings.namespace.clone();
        let pub_qos = publisher_qos();
        let sub_qos = subscription_qos();
        let dds = |what: &'static str| {
            move |e: ros2_client::CreateError| LinkError::Dds {
                what,
                reason: e.to_string(),
            }
        };
        let t = p.topic_in(&ns, topics::TARGET_POSE, type_names::POSE_STAMPED, &sub_qos)?;
        let goals = p
            .node
            .create_subscription(&t, Some(sub_qos))
            .map_err(dds("subscribe to the target pose"))?;
        let t = p.topic_in(&ns, topics::JOINT_STATES, type_names::JOINT_STATE, &pub_qos)?;
        let joint_states = p
            .node
            .create_publisher(&t, Some(pub_qos.clone()))
            .map_err(dds("create the joint state publisher"))?;
        let t = p.topic_in(
            "",
            topics::TF.trim_start_matches('/'),
            type_names::TF_MESSAGE,
            &pub_qos,
        )?;
        let tf = p
            .node
            .create_publisher(&t, Some(pub_qos.clone()))
            .map_err(dds("create the tf publisher"))?;
        let t = p.topic_in(&ns, topics::EE_POSE, type_names::POSE_STAMPED, &pub_qos)?;
        let ee_pose = p
            .node
            .create_publisher(&t, Some(pub_qos.clone()))
            .map_err(dds("create the EE pose publisher"))?;
        let t = p.topic_in(&ns, topics::TASK_STATUS, type_names::STRING, &pub_qos)?;
        let task_status = p
            .node
            .create_publisher(&t, Some(pub_qos))
            .map_err(dds("create the task status publisher"))?;
        let now = Instant::now();
        Ok(Self {
            ep: Endpoints {
                goals,
                joint_states,
                tf,
                ee_pose,
                task_status,
                _participant: p,
            },
            goals: GoalStream::new(
                settings.first_task_id,
                settings.goal_quiet_s,
                settings.mode,
                settings.plans_orientation,
            ),
            settings,
            frames: recorder::frames::FrameModel::from_urdf_str(urdf)?,
            model: RobotModel::from_urdf_str(urdf)?,
            deadlines: [now; 4],
            last_reported: None,
            started: HashMap::new(),
            counters: GatewayCounters::default(),
        })
    }

    pub fn counters(&self) -> GatewayCounters {
        self.counters
    }

    /// One pass at `now` (`now_s` on the same clock, s): poses taken and handed to `send` as
    /// tasks, a quiet stream ended, the newest `state` published when its topics are due, the
    /// task status of `statuses` (those since the last pass, in order) on every change and
    /// at its period.
    pub fn step<E>(
        &mut self,
        now: Instant,
        now_s: f64,
        state: Option<&RobotState>,
        statuses: &[PlannerStatus],
        mut send: impl FnMut(&Task) -> Result<(), E>,
    ) -> Result<(), E> {
        for _ in 0..256 {
            let pose = match self.ep.goals.take() {
                Ok(Some((pose, _))) => pose,
                Ok(None) => break,
                Err(_) => {
                    self.counters.goals += 1;
                    self.counters.goals_refused += 1;
                    continue;
                }
            };
            self.counters.goals += 1;
            match goal_of(&pose) {
                Ok(goal) => {
                    let ignored = self.goals.ignores_orientation(&goal);
                    let (task, new) = self.goals.goal(&goal, now_s);
                    if new {
                        self.started
                            .insert(task.task_id, (pose.header.stamp, ignored));
                    }
                    send(&task)?;
                    self.counters.tasks_sent += 1;
                }
                Err(e) => {
                    self.counters.goals_refused += 1;
                    let p = &pose.pose.position;
                    let report = TaskStatusReport::refused(
                        [p.x, p.y, p.z],
                        format!("{}: {e}", e.reason().text()),
                        pose.header.stamp,
                    );
                    self.publish_status(&report);
                }
            }
        }
        if let Some(last) = self.goals.poll(now_s) {
            send(&last)?;
            self.counters.tasks_sent += 1;
        }
        for (i, status) in statuses.iter().enumerate() {
            let key = (status.task_id, status.task_state, status.task_reason);
            let newest = i + 1 == statuses.len();
            if self.last_reported != Some(key) || (newest && now >= self.deadlines[3]) {
                self.deadlines[3] =
                    next_deadline(self.deadlines[3], self.settings.task_status_period, now);
                self.last_reported = Some(key);
                let (stamp, ignored) = self
                    .started
                    .get(&status.task_id)
                    .map_or((None, false), |(s, i)| (Some(*s), *i));
                self.publish_status(&TaskStatusReport::of(status, stamp, ignored));
            }
        }
        if let Some(state) = state {
            let stamp = ros_now();
            if now >= self.deadlines[0] {
                self.deadlines[0] =
                    next_deadline(self.deadlines[0], self.settings.joint_states_period, now);
                let ok = self
                    .ep
                    .joint_states
                    .publish(joint_state(state, stamp))
                    .is_ok();
                self.count(0, ok);
            }
            if now >= self.deadlines[1] {
                self.deadlines[1] = next_deadline(self.deadlines[1], self.settings.tf_period, now);
                let ok = self
                    .ep
                    .tf
                    .publish(transforms(&self.frames, state, stamp))
                    .is_ok();
                self.count(1, ok);
            }
            if now >= self.deadlines[2] {
                self.deadlines[2] =
                    next_deadline(self.deadlines[2], self.settings.ee_pose_period, now);
                let ok = self
                    .ep
                    .ee_pose
                    .publish(ee_pose(&self.model, state, stamp))
                    .is_ok();
                self.count(2, ok);
            }
        }
        Ok(())
    }

    fn publish_status(&mut self, report: &TaskStatusReport) {
        let data = serde_json::to_string(report).unwrap_or_default();
        let ok = self.ep.task_status.publish(StringMsg { data }).is_ok();
        self.count(3, ok);
    }

    fn count(&mut self, topic: usize, ok: bool) {
        if ok {
            self.counters.published[topic] += 1;
        } else {
            self.counters.publish_failures += 1;
        }
    }
}
