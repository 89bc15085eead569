//! The planner never sends a command its own robot side rejects: random reachable and
//! unreachable targets, the planner node driving the kinematic robot (which validates every
//! command as the simulator and the bridge do), every command accepted.

use planner_svc::node::Answer;
use planner_svc::PlannerNode;
use proptest::prelude::*;
use robot_side::KinematicRobot;
use robot_side::RobotSide;
use shared_types::clock::NoClock;
use shared_types::config::Config;
use shared_types::msg::{PlannerStatus, RobotState, Task, TaskKind, TaskMode, WholeBodyCommand};
use tita_model::home_configuration;
use tita_model::BUILTIN_URDF;

/// Runs a reach to `target_m` for `periods` and returns (commands sent, rejected, first
/// rejection).
fn drive(cfg: &Config, target_m: [f64; 3], mode: TaskMode, periods: u64) -> (u64, u64, String) {
    let mut node = PlannerNode::new(cfg, BUILTIN_URDF).expect("planner");
    let wheel = node.kinematics().model().wheel_radius_m;
    let mut robot = KinematicRobot::new(
        node.limits().clone(),
        cfg.sim.watchdog_timeout_s,
        home_configuration(&cfg.robot),
        cfg.robot.arm_hold_j456_rad,
        wheel,
        cfg.timing.dt_s,
    );
    node.on_task(&Task {
        task_id: 1,
        target_m,
        kind: TaskKind::Reach as u32,
        mode: mode as u32,
        start_state_seq: 1,
        ..Task::default()
    })
    .expect("task");
    let (mut state, mut cmd, mut status) = (
        RobotState::default(),
        WholeBodyCommand::default(),
        PlannerStatus::default(),
    );
    let mut first = String::new();
    let mut sent = 0;
    for seq in 1..=periods {
        robot.fill_state(&mut state);
        state.header.seq = seq;
        let answer = node
            .on_state(&state, 0, &NoClock, &mut cmd, &mut status)
            .expect("cycle");
        assert_eq!(answer, Answer::Answered);
        cmd.header.seq = seq;
        sent += 1;
        if let Err(e) = robot.offer(&cmd) {
            if first.is_empty() {
                first = format!("seq {seq}: {e}");
            }
        }
        robot.advance().expect("advance");
    }
    (sent, robot.supervisor().counters().commands_rejected, first)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// Targets from well inside to far beyond the reach (x up to 5 m ahead and behind, y ±2 m,
    /// z from the floor to above the arm's reach), every EE-task mode.
    #[test]
    fn every_command_is_accepted(
        x in -2.0f64..5.0,
        y in -2.0f64..2.0,
        z in -0.2f64..1.8,
        mode in prop_oneof![Just(TaskMode::Auto), Just(TaskMode::Hard), Just(TaskMode::Soft)],
    ) {
        let cfg = Config::default();
        let (sent, rejected, first) = drive(&cfg, [x, y, z], mode, 4000);
        prop_assert_eq!(rejected, 0, "{} of {} rejected, first: {}", rejected, sent, first);
    }
}

/// The case of the issue: a far target at a higher planned speed.
#[test]
fn a_fast_far_reach_is_accepted() {
    let cfg = Config::from_toml_str("[planner.trajectory]\nmean_speed_mps = 0.6\n").expect("cfg");
    let (sent, rejected, first) = drive(&cfg, [4.0, 0.0, 0.8], TaskMode::Auto, 12_000);
    assert_eq!(rejected, 0, "{rejected} of {sent} rejected, first: {first}");
}
