//! Tasks into a running planner: the lifecycle each one goes through, the queue, and
//! retargeting mid-reach (the reference stays continuous: no command the robot side rejects,
//! the EE reference's jerk within its bound). The planner node drives the kinematic robot,
//! which validates every command as the simulator and the bridge do.

use planner_svc::node::{Accepted as Taken, Answer};
use planner_svc::PlannerNode;
use robot_side::{KinematicRobot, RobotSide};
use shared_types::clock::NoClock;
use shared_types::config::Config;
use shared_types::msg::{
    gripper_flags, task_options, GripperMode, PlannerStatus, RobotState, Task, TaskKind,
    TaskReason, TaskState, WholeBodyCommand, TASK_EVENTS_KEPT,
};
use tita_model::{home_configuration, BUILTIN_URDF};

/// The planner node closed over the kinematic robot; every status kept.
struct Loop {
    node: PlannerNode,
    robot: KinematicRobot,
    seq: u64,
    state: RobotState,
    statuses: Vec<PlannerStatus>,
    /// A stand-in for the robot side's gripper, when a test needs one; the gripper part of
    /// every command.
    gripper: Option<TestGripper>,
    commands: Vec<(u32, f64, f64)>,
}

/// A gripper that moves its opening toward the commanded one at 0.1 m/s and stops at
/// `block_m` on the way (something in the fingers' way, closing or opening), reporting a stall
/// 50 ms after it stopped short, as a robot side does.
struct TestGripper {
    width_m: f64,
    target_m: f64,
    block_m: Option<f64>,
    stopped_s: f64,
}

impl TestGripper {
    const SPEED_MPS: f64 = 0.1;

    fn report(&self, s: &mut RobotState) {
        s.gripper_width_m = self.width_m;
        s.gripper_target_width_m = self.target_m;
        s.gripper_status = gripper_flags::ENABLED;
        if self.stopped_s >= 0.05 {
            s.gripper_status |= gripper_flags::STALLED;
        }
    }

    fn step(&mut self, cmd: &WholeBodyCommand, dt_s: f64) {
        if cmd.gripper_mode == GripperMode::Drive as u32 && cmd.gripper_width_m != self.target_m {
            self.target_m = cmd.gripper_width_m;
            self.stopped_s = 0.0;
        }
        let step =
            (self.target_m - self.width_m).clamp(-Self::SPEED_MPS * dt_s, Self::SPEED_MPS * dt_s);
        let mut next = self.width_m + step;
        if let Some(b) = self.block_m {
            // Something at `b`: the opening does not pass it either way.
            if (self.width_m - b) * (next - b) <= 0.0 {
                next = b;
            }
        }
        if next == self.width_m && next != self.target_m {
            self.stopped_s += dt_s;
        }
        self.width_m = next;
    }
}

impl Loop {
    fn new(cfg: &Config) -> Self {
        let node = PlannerNode::new(cfg, BUILTIN_URDF).expect("planner");
        let wheel = node.kinematics().model().wheel_radius_m;
        let robot = KinematicRobot::new(
            node.limits().clone(),
            cfg.sim.watchdog_timeout_s,
            home_configuration(&cfg.robot),
            cfg.robot.arm_hold_j456_rad,
            wheel,
            cfg.timing.dt_s,
        );
        Self {
            node,
            robot,
            seq: 0,
            state: RobotState::default(),
            statuses: Vec::new(),
            gripper: None,
            commands: Vec::new(),
        }
    }

    fn cycle(&mut self) -> PlannerStatus {
        let (mut cmd, mut status) = (WholeBodyCommand::default(), PlannerStatus::default());
        self.seq += 1;
        self.robot.fill_state(&mut self.state);
        self.state.header.seq = self.seq;
        if let Some(g) = &self.gripper {
            g.report(&mut self.state);
        }
        let answer = self
            .node
            .on_state(&self.state, 0, &NoClock, &mut cmd, &mut status)
            .expect("cycle");
        assert_eq!(answer, Answer::Answered);
        cmd.header.seq = self.seq;
        self.commands
            .push((cmd.gripper_mode, cmd.gripper_width_m, cmd.gripper_effort_nm));
        if let Some(g) = &mut self.gripper {
            g.step(&cmd, 0.001);
        }
        // A rejection is counted by the robot side; the counts are checked below.
        let _ = self.robot.offer(&cmd);
        self.robot.advance().expect("advance");
        self.statuses.push(status);
        status
    }

    fn run(&mut self, cycles: usize) {
        for _ in 0..cycles {
            self.cycle();
        }
    }

    /// The transitions of `task_id` seen in the statuses, with the cycle they showed in.
    fn transitions(&self, task_id: u64) -> Vec<(TaskState, TaskReason)> {
        let mut out: Vec<(TaskState, TaskReason)> = Vec::new();
        let mut events = 0;
        for s in &self.statuses {
            let mut seen = Vec::new();
            let new = (s.task_events - events) as usize;
            assert!(new <= TASK_EVENTS_KEPT, "{new} events in one cycle");
            for e in s.recent_events[..new].iter().rev() {
                if e.task_id == task_id {
                    seen.push((e.state, e.reason));
                }
            }
            if s.task_id == task_id {
                seen.push((s.task_state, s.task_reason));
            }
            events = s.task_events;
            for (state, reason) in seen {
                let e = (
                    TaskState::from_u32(state).expect("state"),
                    TaskReason::from_u32(reason).expect("reason"),
                );
                if out.last() != Some(&e) {
                    out.push(e);
                }
            }
        }
        out
    }
}

fn reach(id: u64, target_m: [f64; 3]) -> Task {
    Task {
        task_id: id,
        target_m,
        kind: TaskKind::Reach as u32,
        ..Task::default()
    }
}

fn states(t: &[(TaskState, TaskReason)]) -> Vec<TaskState> {
    t.iter().map(|(s, _)| *s).collect()
}

#[test]
fn a_reach_goes_through_its_lifecycle_and_queued_tasks_follow() {
    let cfg = Config::default();
    let mut l = Loop::new(&cfg);
    l.run(5);
    let ee = l.statuses[4].ee_position_m;
    let first = [ee[0] + 0.3, ee[1], ee[2] + 0.05];
    assert_eq!(l.node.on_task(&reach(1, first)).ok(), Some(Taken::New));
    // A repeat of a task is ignored; a second task queued behind it; a hold after that.
    assert_eq!(l.node.on_task(&reach(1, first)).ok(), Some(Taken::Repeat));
    let second = [ee[0] + 0.3, ee[1] - 0.2, ee[2]];
    let queued = Task {
        flags: task_options::QUEUE,
        ..reach(2, second)
    };
    assert_eq!(l.node.on_task(&queued).ok(), Some(Taken::New));
    let hold = Task {
        task_id: 3,
        kind: TaskKind::Stand as u32,
        hold_s: 0.5,
        flags: task_options::QUEUE,
        ..Task::default()
    };
    assert_eq!(l.node.on_task(&hold).ok(), Some(Taken::New));
    l.run(12_000);

    use TaskState::*;
    assert_eq!(
        states(&l.transitions(1)),
        [Accepted, Active, Arrived, Settled]
    );
    assert_eq!(
        states(&l.transitions(2)),
        [Accepted, Active, Arrived, Settled]
    );
    assert_eq!(
        states(&l.transitions(3)),
        [Accepted, Active, Arrived, Settled]
    );
    let last = l.statuses.last().expect("statuses");
    assert_eq!(last.task_id, 3);
    assert_eq!(last.tasks_waiting, 0);
    // The hold held where the second reach ended.
    assert!(last.task_error_m < 1e-3, "{}", last.task_error_m);
    let second_settled = l
        .statuses
        .iter()
        .position(|s| s.task_id == 2 && s.task_state == Settled as u32)
        .expect("settled");
    let s = &l.statuses[second_settled];
    assert!(s.task_error_m <= 0.001, "{}", s.task_error_m);
    // The third starts at the cycle the second settled in: the next status runs it.
    assert_eq!(l.statuses[second_settled + 1].task_id, 3);
    assert_eq!(l.robot.supervisor().counters().commands_rejected, 0);
}

#[test]
fn bad_tasks_are_rejected_with_a_reason_and_a_new_task_preempts() {
    let cfg = Config::default();
    let mut l = Loop::new(&cfg);
    l.run(5);
    let ee = l.statuses[4].ee_position_m;
    let cases = [
        (
            Task {
                kind: 7,
                ..reach(10, ee)
            },
            TaskReason::UnknownKind,
        ),
        (
            Task {
                mode: 9,
                ..reach(11, ee)
            },
            TaskReason::UnknownMode,
        ),
        (reach(12, [f64::NAN, 0.0, 0.8]), TaskReason::InvalidValue),
        (
            reach(13, [f64::INFINITY, 0.0, 0.8]),
            TaskReason::InvalidValue,
        ),
        (
            Task {
                tolerance_m: -1.0,
                ..reach(14, ee)
            },
            TaskReason::InvalidValue,
        ),
        (
            Task {
                timeout_s: f64::NAN,
                ..reach(15, ee)
            },
            TaskReason::InvalidValue,
        ),
        (reach(16, [ee[0] + 500.0, 0.0, 0.8]), TaskReason::TooFar),
    ];
    for (task, reason) in cases {
        assert!(l.node.on_task(&task).is_err(), "{task:?}");
        let s = l.cycle();
        let e = s.recent_events[0];
        assert_eq!(
            (e.task_id, e.state, e.reason),
            (task.task_id, TaskState::Rejected as u32, reason as u32)
        );
    }
    assert_eq!(l.statuses.last().map(|s| s.tasks_rejected), Some(7));

    // A reach, replaced half way: preempted; the new one settles, and nothing was rejected.
    l.node
        .on_task(&reach(20, [ee[0] + 0.5, ee[1], ee[2]]))
        .expect("task");
    l.run(1500);
    l.node
        .on_task(&reach(21, [ee[0] + 0.2, ee[1] + 0.2, ee[2] - 0.1]))
        .expect("task");
    l.run(8000);
    use TaskState::*;
    assert_eq!(states(&l.transitions(20)), [Accepted, Active, Preempted]);
    assert_eq!(l.transitions(20)[2].1, TaskReason::Replaced);
    assert_eq!(
        states(&l.transitions(21)),
        [Accepted, Active, Arrived, Settled]
    );
    // A task that cannot settle in its time: timed out.
    let far = [ee[0] + 2.0, ee[1], ee[2]];
    l.node
        .on_task(&Task {
            timeout_s: 1.0,
            ..reach(22, far)
        })
        .expect("task");
    l.run(1500);
    assert_eq!(states(&l.transitions(22)), [Accepted, Active, TimedOut]);
    let c = l.robot.supervisor().counters();
    assert_eq!((c.commands_rejected, c.commands_discontinuous), (0, 0));
}

/// 20 new targets, one a second, each while the last is under way: the reference stays
/// continuous (its jerk, from the statuses' desired EE, within `task.max_ee_jerk_mps3`), the
/// robot side rejects nothing, and the EE settles on the last target.
#[test]
fn retargeting_mid_reach_keeps_the_reference_continuous() {
    let cfg = Config::default();
    let mut l = Loop::new(&cfg);
    l.run(5);
    let ee = l.statuses[4].ee_position_m;
    // Targets spread around the start (deterministic): ahead, beside, up and down.
    for k in 0..20u64 {
        let a = k as f64 * 2.3;
        let target = [
            ee[0] + 0.4 * a.cos() + 0.2,
            ee[1] + 0.4 * a.sin(),
            ee[2] + 0.1 * (1.7 * a).sin(),
        ];
        l.node.on_task(&reach(100 + k, target)).expect("task");
        l.run(1000);
    }
    l.run(8000);
    let c = l.robot.supervisor().counters();
    assert_eq!((c.commands_rejected, c.commands_discontinuous), (0, 0));
    let dt = cfg.timing.dt_s;
    let desired: Vec<[f64; 3]> = l.statuses.iter().map(|s| s.ee_desired_m).collect();
    let mut jerk_max = 0.0f64;
    for w in desired.windows(4) {
        let j: f64 = (0..3)
            .map(|i| ((w[3][i] - 3.0 * w[2][i] + 3.0 * w[1][i] - w[0][i]) / dt.powi(3)).powi(2))
            .sum::<f64>()
            .sqrt();
        jerk_max = jerk_max.max(j);
    }
    println!("retargeting: EE reference jerk max {jerk_max:.3} m/s^3");
    assert!(
        jerk_max <= cfg.task.max_ee_jerk_mps3 * 1.01,
        "jerk {jerk_max} m/s^3"
    );
    let last = l.statuses.last().expect("statuses");
    assert_eq!(
        (last.task_id, last.task_state),
        (119, TaskState::Settled as u32)
    );
    println!("retargeting: final error {:.4} mm", last.task_error_m * 1e3);
    assert!(last.task_error_m <= 1e-4, "{} m", last.task_error_m);
    for k in 0..19 {
        assert_eq!(
            states(&l.transitions(100 + k)),
            [TaskState::Accepted, TaskState::Active, TaskState::Preempted]
        );
    }
}

fn track(id: u64, target_m: [f64; 3], flags: u32) -> Task {
    Task {
        task_id: id,
        target_m,
        kind: TaskKind::Track as u32,
        flags,
        ..Task::default()
    }
}

/// A streamed target: followed, held when the stream falls silent (the status says so),
/// resumed, bad targets refused and counted while the stream keeps its previous one, and the
/// last target settled like a reach.
#[test]
fn a_stream_is_followed_held_when_silent_resumed_and_settled_on_its_last_target() {
    let cfg = Config::default();
    let mut l = Loop::new(&cfg);
    l.run(5);
    let ee = l.statuses[4].ee_position_m;
    let line = |t: f64| [ee[0] + 0.1 * t, ee[1], ee[2] + 0.05 * t];
    // 1 s streamed at 50 Hz (one target every 20 cycles).
    for k in 0..50 {
        let taken = l.node.on_task(&track(7, line(k as f64 * 0.02), 0));
        let expected = if k == 0 {
            Taken::New
        } else {
            Taken::StreamTarget
        };
        assert_eq!(taken.ok(), Some(expected));
        l.run(20);
    }
    let following = *l.statuses.last().unwrap();
    assert_eq!(following.task_state, TaskState::Active as u32);
    let lag_m = (0..3)
        .map(|i| (following.ee_desired_m[i] - line(0.98 + 0.02)[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        lag_m < 2e-3,
        "reference {:.2} mm off the stream",
        lag_m * 1e3
    );
    // Bad targets: refused and counted, no event for the task, the stream keeps going.
    let rejected = following.tasks_rejected;
    assert!(l.node.on_task(&track(7, [f64::NAN, 0.0, 0.9], 0)).is_err());
    assert!(l
        .node
        .on_task(&track(7, [ee[0] + 100.0, 0.0, 0.9], 0))
        .is_err());
    assert_eq!(l.node.counters().stream_targets_rejected, 2);
    // Silent for 0.5 s: held (arrived, "stream silent"), the reference comes to rest.
    l.run(500);
    let held = *l.statuses.last().unwrap();
    assert_eq!(held.tasks_rejected, rejected + 2);
    assert_eq!(
        (held.task_state, held.task_reason),
        (TaskState::Arrived as u32, TaskReason::StreamSilent as u32)
    );
    let moved_m = (0..3)
        .map(|i| (held.ee_desired_m[i] - l.statuses[l.statuses.len() - 2].ee_desired_m[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(
        moved_m < 1e-8,
        "held reference moved {moved_m} m in a cycle"
    );
    // Resumed, then ended on its last target.
    let resume_at = l.statuses.len();
    for k in 0..10 {
        assert_eq!(
            l.node
                .on_task(&track(7, line(1.0 + k as f64 * 0.02), 0))
                .ok(),
            Some(Taken::StreamTarget)
        );
        l.run(20);
    }
    assert_eq!(l.statuses[resume_at].task_state, TaskState::Active as u32);
    let goal = line(1.3);
    l.node
        .on_task(&track(7, goal, task_options::LAST))
        .expect("last target");
    l.run(3000);
    let end = *l.statuses.last().unwrap();
    assert_eq!(end.task_state, TaskState::Settled as u32);
    assert!(
        end.task_error_m <= cfg.task.tolerance_m,
        "{}",
        end.task_error_m
    );
    assert_eq!(
        states(&l.transitions(7)),
        [
            TaskState::Accepted,
            TaskState::Active,
            TaskState::Arrived,
            TaskState::Active,
            TaskState::Arrived,
            TaskState::Settled
        ]
    );
    // A target after the stream has settled is a repeat of a finished task: ignored.
    assert_eq!(l.node.on_task(&track(7, goal, 0)).ok(), Some(Taken::Repeat));
    let c = l.robot.supervisor().counters();
    assert_eq!((c.commands_rejected, c.commands_discontinuous), (0, 0));
}

/// Beyond the paper: a stream of the whole arm's targets turns the tool toward each target's
/// orientation from the running turn, continuously; the stream's last settles there.
#[test]
fn a_stream_of_the_whole_arm_turns_the_tool_toward_each_targets_orientation() {
    use nalgebra::{Quaternion, UnitQuaternion};
    let mut cfg = Config::default();
    cfg.planner.problem = shared_types::config::PlannerProblem::WholeArm;
    let mut l = Loop::new(&cfg);
    let start = l.cycle().ee_position_m;
    let target = [start[0] + 0.2, start[1], start[2] - 0.35];
    let q = |roll: f64, pitch: f64, yaw: f64| {
        let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        [q.i, q.j, q.k, q.w]
    };
    let with = |mut t: Task, xyzw: [f64; 4]| {
        t.orientation_xyzw = xyzw;
        t.orientation_mask = 7;
        t
    };
    let down = q(std::f64::consts::PI, 0.0, 0.0);
    let turned = q(std::f64::consts::PI, 0.0, 0.4);
    assert_eq!(
        l.node
            .on_task(&with(track(8, target, 0), down))
            .expect("first"),
        Taken::New
    );
    l.run(1000);
    assert_eq!(
        l.node
            .on_task(&with(track(8, target, task_options::LAST), turned))
            .expect("next"),
        Taken::StreamTarget
    );
    l.run(5000);
    let s = *l.statuses.last().expect("status");
    let [x, y, z, w] = s.task_orientation_xyzw;
    let got = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
    let [x, y, z, w] = turned;
    let want = UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z));
    assert!(
        got.angle_to(&want) < 1e-9,
        "the stream's orientation is the newest"
    );
    assert!(
        s.task_orientation_error_rad < 1e-4,
        "{}",
        s.task_orientation_error_rad
    );
    assert_eq!(TaskState::from_u32(s.task_state), Some(TaskState::Settled));
    let c = l.robot.supervisor().counters();
    assert_eq!((c.commands_rejected, c.commands_discontinuous), (0, 0));
    assert_eq!(l.node.counters().stream_targets_rejected, 0);
}

fn grip(id: u64, width_m: f64, effort_nm: f64) -> Task {
    Task {
        task_id: id,
        kind: TaskKind::Grip as u32,
        gripper_width_m: width_m,
        gripper_effort_nm: effort_nm,
        timeout_s: 5.0,
        flags: task_options::QUEUE,
        ..Task::default()
    }
}

/// A grip drives the gripper and holds the EE: the commands keep the robot side's gripper
/// until the first grip and carry its target from then on; a grip settles on its opening,
/// as grasped when the fingers stall closing, as blocked when they stall opening; a bad one is
/// refused by name.
#[test]
fn a_grip_drives_the_gripper_and_settles_on_its_opening_or_a_stall() {
    let cfg = Config::default();
    let mut l = Loop::new(&cfg);
    l.gripper = Some(TestGripper {
        width_m: 0.0,
        target_m: 0.0,
        block_m: None,
        stopped_s: 0.0,
    });
    l.run(5);
    let ee = l.statuses[4].ee_position_m;
    assert!(l.commands.iter().all(|c| c.0 == GripperMode::Keep as u32));
    for (id, width_m, effort_nm) in [(1, 0.06, 2.0), (2, 0.0, 3.0)] {
        assert_eq!(
            l.node.on_task(&grip(id, width_m, effort_nm)).ok(),
            Some(Taken::New)
        );
    }
    l.run(2000);
    use TaskState::{Accepted, Active, Settled};
    assert_eq!(
        l.transitions(1),
        [
            (Accepted, TaskReason::None),
            (Active, TaskReason::None),
            (Settled, TaskReason::None)
        ]
    );
    assert_eq!(l.transitions(2).last(), Some(&(Settled, TaskReason::None)));
    // Settled within task.gripper_tolerance_m of 60 mm, about 0.6 s after it started (at
    // 0.1 m/s), the EE held where it was.
    let settled = |statuses: &[PlannerStatus], id: u64| {
        statuses
            .iter()
            .position(|s| s.task_id == id && s.task_state == Settled as u32)
            .expect("settled")
    };
    let first = settled(&l.statuses, 1);
    assert!((585..=600).contains(&first), "{first}");
    let at = l.statuses[first].ee_position_m;
    let held = ((at[0] - ee[0]).powi(2) + (at[1] - ee[1]).powi(2) + (at[2] - ee[2]).powi(2)).sqrt();
    assert!(held < 1e-4, "the EE moved {held} m");
    // From the first grip on, every command drives the gripper to the running grip's target.
    let start = l
        .commands
        .iter()
        .position(|c| c.0 == GripperMode::Drive as u32)
        .expect("driven");
    assert_eq!(l.commands[start], (GripperMode::Drive as u32, 0.06, 2.0));
    assert_eq!(
        *l.commands.last().expect("commands"),
        (GripperMode::Drive as u32, 0.0, 3.0)
    );

    // Open, then something 20 mm wide between the fingers: the closing stalls on it.
    l.node.on_task(&grip(3, 0.05, 2.0)).expect("accepted");
    l.run(1000);
    assert_eq!(l.transitions(3).last(), Some(&(Settled, TaskReason::None)));
    if let Some(g) = &mut l.gripper {
        g.block_m = Some(0.02);
    }
    l.node.on_task(&grip(4, 0.0, 2.0)).expect("accepted");
    l.run(1000);
    assert_eq!(
        l.transitions(4).last(),
        Some(&(Settled, TaskReason::Grasped))
    );
    let s = &l.statuses[settled(&l.statuses, 4)];
    assert!(s.task_error_m < 1e-4, "the EE held: {}", s.task_error_m);
    // Opening from there against something at 30 mm: blocked.
    if let Some(g) = &mut l.gripper {
        g.block_m = Some(0.03);
    }
    l.node.on_task(&grip(5, 0.06, 2.0)).expect("accepted");
    l.run(1000);
    assert_eq!(
        l.transitions(5).last(),
        Some(&(Settled, TaskReason::Blocked))
    );

    // Refused by name: an opening beyond the stroke, an effort beyond 5 N m, a grip with an
    // orientation.
    for (task, what) in [
        (
            grip(6, 0.09, 2.0),
            "gripper_width_m = 0.09 is outside [0, 0.07]",
        ),
        (
            grip(7, 0.03, 6.0),
            "gripper_effort_nm = 6 is outside [0, 5]",
        ),
        (grip(8, f64::NAN, 2.0), "gripper_width_m = NaN"),
        (
            Task {
                orientation_mask: 7,
                orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
                ..grip(9, 0.03, 2.0)
            },
            "orientation_mask must be 0",
        ),
    ] {
        let e = l.node.on_task(&task).expect_err("refused");
        assert!(e.to_string().contains(what), "{e}");
        assert_eq!(e.reason(), TaskReason::InvalidValue);
    }
    assert_eq!(l.robot.supervisor().counters().commands_rejected, 0);
}
