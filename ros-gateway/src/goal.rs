//! Goals from ROS 2: a `PoseStamped` on `<ns>/ee/target_pose` checked and turned into the
//! planner's tasks.
//!
//! Poses are a stream: a pose after a quiet spell starts a `Track` task of a new id, every
//! pose that follows within [`GoalStream`]'s quiet time moves its target, and once no pose has
//! come for that long the newest goes once more as the stream's last (`task_options::LAST`):
//! the EE comes to rest on it and the task settles. A single goal (an RViz or Foxglove click)
//! is a stream of one; a teleoperation node's poses at 50 Hz are followed.

use shared_types::msg::{
    task_options, Task, TaskKind, TaskMode, TaskReason, UNIT_QUATERNION_TOLERANCE,
};

use crate::msg::PoseStamped;

/// Frames a goal may be given in: the world of the planner (the simulator's world, the
/// robot's odometry frame).
pub const GOAL_FRAMES: [&str; 2] = ["world", "odom"];

/// Why a pose is not a goal.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GoalError {
    #[error("frame {0:?} is neither world nor odom")]
    UnknownFrame(String),
    #[error("position {0:?} is not finite")]
    NotFinite([f64; 3]),
    #[error("orientation {0:?} is neither a unit quaternion nor all zero (position only)")]
    BadOrientation([f64; 4]),
}

impl GoalError {
    /// The reason the task status carries.
    pub fn reason(&self) -> TaskReason {
        match self {
            Self::UnknownFrame(_) => TaskReason::UnknownFrame,
            Self::NotFinite(_) | Self::BadOrientation(_) => TaskReason::InvalidValue,
        }
    }
}

/// A checked goal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Goal {
    /// EE target in the world, m.
    pub target_m: [f64; 3],
    /// The tool's orientation the pose gave, a unit quaternion [x, y, z, w] (`None`: the
    /// all-zero quaternion of "position only").
    pub orientation_xyzw: Option<[f64; 4]>,
}

/// The goal of `pose`: a finite position in one of [`GOAL_FRAMES`] (a leading `/` allowed).
pub fn goal_of(pose: &PoseStamped) -> Result<Goal, GoalError> {
    let frame = pose.header.frame_id.trim_start_matches('/');
    if !GOAL_FRAMES.contains(&frame) {
        return Err(GoalError::UnknownFrame(pose.header.frame_id.clone()));
    }
    let p = &pose.pose.position;
    let target_m = [p.x, p.y, p.z];
    if !target_m.iter().all(|v| v.is_finite()) {
        return Err(GoalError::NotFinite(target_m));
    }
    let q = pose.pose.orientation.to_xyzw();
    let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    let orientation_xyzw = match q {
        [0.0, 0.0, 0.0, 0.0] => None,
        _ if (norm - 1.0).abs() <= UNIT_QUATERNION_TOLERANCE => Some(q.map(|v| v / norm)),
        _ => return Err(GoalError::BadOrientation(q)),
    };
    Ok(Goal {
        target_m,
        orientation_xyzw,
    })
}

/// The stream of goals as tasks (see the module's text). Plain data in: the caller passes
/// its clock.
#[derive(Debug, Clone)]
pub struct GoalStream {
    next_id: u64,
    quiet_s: f64,
    mode: TaskMode,
    /// The planner plans the tool's orientation (`planner.problem = "whole-arm"`): a goal's
    /// orientation goes with its task (all three axes); otherwise it is ignored.
    plans_orientation: bool,
    /// The open stream: its id, newest goal, and when that came, s.
    open: Option<(u64, Goal, f64)>,
}

impl GoalStream {
    /// Task ids from `first_id` on; a stream ends after `quiet_s` without a pose; goals'
    /// orientations go to the planner when it `plans_orientation`.
    pub fn new(first_id: u64, quiet_s: f64, mode: TaskMode, plans_orientation: bool) -> Self {
        Self {
            next_id: first_id.max(1),
            quiet_s,
            mode,
            plans_orientation,
            open: None,
        }
    }

    /// The goal gave an orientation the planner does not plan.
    pub fn ignores_orientation(&self, goal: &Goal) -> bool {
        goal.orientation_xyzw.is_some() && !self.plans_orientation
    }

    /// The task for a goal at `now_s`: a new stream's first, or the open one's next target.
    /// Returns it and whether it starts a stream.
    pub fn goal(&mut self, goal: &Goal, now_s: f64) -> (Task, bool) {
        let (id, new) = match self.open {
            Some((id, _, _)) => (id, false),
            None => {
                let id = self.next_id;
                self.next_id += 1;
                (id, true)
            }
        };
        self.open = Some((id, *goal, now_s));
        (self.task(id, goal, 0), new)
    }

    /// At `now_s`: the open stream's last target once it has been quiet long enough.
    pub fn poll(&mut self, now_s: f64) -> Option<Task> {
        let (id, goal, at_s) = self.open?;
        if now_s - at_s < self.quiet_s {
            return None;
        }
        self.open = None;
        Some(self.task(id, &goal, task_options::LAST))
    }

    fn task(&self, task_id: u64, goal: &Goal, flags: u32) -> Task {
        let orientation = goal.orientation_xyzw.filter(|_| self.plans_orientation);
        Task {
            task_id,
            target_m: goal.target_m,
            kind: TaskKind::Track as u32,
            mode: self.mode as u32,
            flags,
            orientation_xyzw: orientation.unwrap_or_default(),
            orientation_mask: if orientation.is_some() { 0b111 } else { 0 },
            ..Task::default()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tita_ros::msg::{Header, Point, Pose, Quaternion};

    fn pose(frame: &str, p: [f64; 3], q: [f64; 4]) -> PoseStamped {
        PoseStamped {
            header: Header {
                frame_id: frame.into(),
                ..Header::default()
            },
            pose: Pose {
                position: Point {
                    x: p[0],
                    y: p[1],
                    z: p[2],
                },
                orientation: Quaternion::from_xyzw(q),
            },
        }
    }

    #[test]
    fn goals_in_world_or_odom_only_and_finite() {
        let g = goal_of(&pose("world", [1.0, 0.0, 0.8], [0.0; 4])).expect("goal");
        assert_eq!(g.target_m, [1.0, 0.0, 0.8]);
        assert_eq!(g.orientation_xyzw, None);
        let turned = goal_of(&pose("/odom", [1.0, 0.0, 0.8], [0.0, 0.0, 0.0, 1.0002]));
        assert_eq!(
            turned.expect("goal").orientation_xyzw,
            Some([0.0, 0.0, 0.0, 1.0])
        );
        let e = goal_of(&pose("world", [1.0, 0.0, 0.8], [0.0, 0.0, 0.0, 0.5])).unwrap_err();
        assert_eq!(e.reason(), TaskReason::InvalidValue);
        let e = goal_of(&pose("map", [1.0, 0.0, 0.8], [0.0; 4])).unwrap_err();
        assert_eq!(e, GoalError::UnknownFrame("map".into()));
        assert_eq!(e.reason(), TaskReason::UnknownFrame);
        assert!(goal_of(&pose("", [1.0, 0.0, 0.8], [0.0; 4])).is_err());
        let e = goal_of(&pose("world", [f64::NAN, 0.0, 0.8], [0.0; 4])).unwrap_err();
        assert_eq!(e.reason(), TaskReason::InvalidValue);
        assert!(goal_of(&pose(
            "world",
            [1.0, 0.0, 0.8],
            [f64::INFINITY, 0.0, 0.0, 1.0]
        ))
        .is_err());
    }

    /// A goal's orientation goes with its tasks, the stream's last included, when the planner
    /// plans the whole arm; otherwise it is ignored (and said to be).
    #[test]
    fn a_goals_orientation_goes_to_a_whole_arm_planner_only() {
        let down = Goal {
            target_m: [0.9, 0.0, 0.5],
            orientation_xyzw: Some([0.0, 1.0, 0.0, 0.0]),
        };
        let mut whole = GoalStream::new(1, 0.05, TaskMode::Auto, true);
        assert!(!whole.ignores_orientation(&down));
        let (t, _) = whole.goal(&down, 0.0);
        assert_eq!(
            (t.orientation_xyzw, t.orientation_mask),
            ([0.0, 1.0, 0.0, 0.0], 7)
        );
        let last = whole.poll(0.1).expect("the last target");
        assert_eq!(
            (last.orientation_xyzw, last.orientation_mask),
            ([0.0, 1.0, 0.0, 0.0], 7)
        );
        let mut paper = GoalStream::new(1, 0.05, TaskMode::Auto, false);
        assert!(paper.ignores_orientation(&down));
        let (t, _) = paper.goal(&down, 0.0);
        assert_eq!((t.orientation_xyzw, t.orientation_mask), ([0.0; 4], 0));
    }

    #[test]
    fn poses_make_streams_that_end_when_quiet() {
        let mut s = GoalStream::new(100, 0.05, TaskMode::Auto, false);
        let g = |x: f64| Goal {
            target_m: [x, 0.0, 0.8],
            orientation_xyzw: None,
        };
        let (t, new) = s.goal(&g(1.0), 0.0);
        assert!(new);
        assert_eq!(
            (t.task_id, t.kind, t.flags),
            (100, TaskKind::Track as u32, 0)
        );
        assert_eq!(s.poll(0.02), None);
        let (t, new) = s.goal(&g(1.1), 0.02);
        assert!(!new);
        assert_eq!(t.task_id, 100);
        assert_eq!(s.poll(0.06), None);
        let last = s.poll(0.08).expect("quiet: the last target");
        assert_eq!(
            (last.task_id, last.target_m, last.flags),
            (100, [1.1, 0.0, 0.8], task_options::LAST)
        );
        assert_eq!(s.poll(0.2), None);
        // The next pose starts a new stream.
        assert_eq!(s.goal(&g(1.2), 1.0).0.task_id, 101);
    }
}
