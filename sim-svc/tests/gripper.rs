//! The gripper's fingers in the simulated robot: they open and close to a commanded width at
//! their velocity limit, a finger closing on nothing reaches its stop, and fingers closing on
//! an obstacle stall at the commanded effort. Everything is measured on the Rapier fingers.

use rapier3d::prelude::*;
use shared_types::config::Config;
use shared_types::msg::{gripper_flags, GripperMode, RobotState, WholeBodyCommand};
use sim_svc::{CommandRejection, Simulator};
use tita_model::BUILTIN_URDF;

struct Run {
    sim: Simulator,
    dt_s: f64,
}

impl Run {
    fn new() -> Self {
        let cfg = Config::default();
        Self {
            sim: Simulator::new(&cfg, BUILTIN_URDF).expect("builds"),
            dt_s: cfg.timing.dt_s,
        }
    }

    fn gripper_command(&self, width_m: f64, effort_nm: f64) -> WholeBodyCommand {
        WholeBodyCommand {
            gripper_width_m: width_m,
            gripper_effort_nm: effort_nm,
            gripper_mode: GripperMode::Drive as u32,
            ..self.sim.hold_command()
        }
    }

    /// Standing still with the gripper driven as `cmd` asks, for `duration_s`; the states.
    fn hold(&mut self, gripper: Option<(f64, f64)>, duration_s: f64) -> Vec<RobotState> {
        let mut states = Vec::new();
        for _ in 0..(duration_s / self.dt_s).round() as usize {
            let cmd = match gripper {
                Some((w, e)) => self.gripper_command(w, e),
                None => self.sim.hold_command(),
            };
            self.sim.apply_command(&cmd).expect("valid");
            self.sim.step();
            states.push(self.sim.state());
        }
        states
    }

    fn fingers_m(&self) -> [f64; 2] {
        self.sim.measurement().finger_q_m
    }
}

/// The first time the opening is within `tol_m` of `width_m`, s after the start.
fn arrival_s(states: &[RobotState], width_m: f64, tol_m: f64) -> Option<f64> {
    let t0 = states.first()?.time_s;
    states
        .iter()
        .find(|s| (s.gripper_width_m - width_m).abs() <= tol_m)
        .map(|s| s.time_s - t0)
}

#[test]
fn the_fingers_open_and_close_to_the_commanded_width() {
    let mut run = Run::new();
    let start = run.hold(None, 0.2);
    let s = start.last().expect("states");
    assert!(
        s.gripper_width_m.abs() < 1e-4,
        "starts closed: {}",
        s.gripper_width_m
    );
    assert_eq!(s.gripper_status, gripper_flags::ENABLED);

    // Open to 50 mm at a third of the effort: 25 mm per finger at 0.1 m/s, 0.25 s.
    let open = run.hold(Some((0.05, 1.5)), 1.0);
    let t = arrival_s(&open, 0.05, 1e-4).expect("opens");
    println!("opened to 50 mm (0.1 mm) in {t:.3} s");
    assert!((0.24..0.35).contains(&t), "{t}");
    let [l, r] = run.fingers_m();
    assert!(
        (l - 0.025).abs() < 5e-5 && (r - 0.025).abs() < 5e-5,
        "{l} {r}"
    );
    let end = open.last().expect("states");
    assert!(
        (end.gripper_width_m - 0.05).abs() < 1e-4,
        "{}",
        end.gripper_width_m
    );
    assert!(
        end.gripper_effort_nm.abs() < 0.05,
        "at rest: {}",
        end.gripper_effort_nm
    );
    assert!(open
        .iter()
        .all(|s| s.gripper_status & gripper_flags::STALLED == 0));

    // Closing on nothing reaches the stop (0), not a stall.
    let closed = run.hold(Some((0.0, 5.0)), 1.0);
    let t = arrival_s(&closed, 0.0, 1e-4).expect("closes");
    println!("closed on nothing in {t:.3} s");
    let end = closed.last().expect("states");
    assert!(end.gripper_width_m.abs() < 1e-4, "{}", end.gripper_width_m);
    assert!(
        run.fingers_m().iter().all(|q| *q >= -1e-4),
        "the stop holds"
    );
    assert!(closed
        .iter()
        .all(|s| s.gripper_status & gripper_flags::STALLED == 0));
    // The arm and the base were not disturbed by the fingers.
    assert!(closed.iter().all(|s| s.arm_contact == 0));
}

#[test]
fn fingers_closing_on_an_obstacle_stall_at_the_commanded_effort() {
    let mut run = Run::new();
    run.hold(Some((0.06, 5.0)), 0.8);
    // A 20 mm wide block, fixed in the world, between the open fingers at the tool point.
    let tcp = run.sim.state().tcp_position_m;
    let rotation = run.sim.state().tcp_orientation_xyzw;
    let physics = run.sim.physics_mut();
    let pose = Pose::from_parts(
        Vector::new(tcp[0] as f32, tcp[1] as f32, tcp[2] as f32),
        Rotation::from_xyzw(
            rotation[0] as f32,
            rotation[1] as f32,
            rotation[2] as f32,
            rotation[3] as f32,
        ),
    );
    let block = physics.bodies.insert(RigidBodyBuilder::fixed().pose(pose));
    physics.colliders.insert_with_parent(
        ColliderBuilder::cuboid(0.004, 0.01, 0.01),
        block,
        &mut physics.bodies,
    );

    let effort_nm = 2.5;
    let states = run.hold(Some((0.0, effort_nm)), 1.5);
    let stall = states
        .iter()
        .position(|s| s.gripper_status & gripper_flags::STALLED != 0)
        .expect("the fingers stall on the block");
    let end = states.last().expect("states");
    println!(
        "stalled {:.3} s after closing; width {:.2} mm, effort {:.3} N m",
        states[stall].time_s - states[0].time_s,
        end.gripper_width_m * 1e3,
        end.gripper_effort_nm
    );
    assert!(states[stall..]
        .iter()
        .all(|s| s.gripper_status & gripper_flags::STALLED != 0));
    // Held at the block, short of the target: 20 mm less what Rapier's soft contacts let the
    // fingers in (measured 1.4 mm a side at 20 N).
    assert!(
        (0.015..0.0205).contains(&end.gripper_width_m),
        "{}",
        end.gripper_width_m
    );
    // Pushing with the commanded effort (40 N at full effort, 20 N here).
    assert!(
        (end.gripper_effort_nm - effort_nm).abs() < 0.1 * effort_nm,
        "{}",
        end.gripper_effort_nm
    );

    // Opening again clears the stall.
    let open = run.hold(Some((0.06, effort_nm)), 0.5);
    let last = open.last().expect("states");
    assert_eq!(last.gripper_status & gripper_flags::STALLED, 0);
    assert!(
        (last.gripper_width_m - 0.06).abs() < 1e-4,
        "{}",
        last.gripper_width_m
    );
}

#[test]
fn a_gripper_target_out_of_range_is_rejected_and_the_last_one_kept() {
    let mut run = Run::new();
    run.hold(Some((0.03, 2.0)), 0.5);
    let before = run.sim.state().commands_rejected;
    let wide = run.gripper_command(0.09, 2.0);
    assert!(matches!(
        run.sim.apply_command(&wide),
        Err(CommandRejection::OutOfRange {
            field: "gripper_width_m",
            ..
        })
    ));
    let mut unknown = run.gripper_command(0.03, 2.0);
    unknown.gripper_mode = 7;
    assert_eq!(
        run.sim.apply_command(&unknown),
        Err(CommandRejection::UnknownGripperMode(7))
    );
    run.sim.step();
    assert_eq!(run.sim.state().commands_rejected, before + 2);
    // A kept gripper target stays: the next commands say nothing of the gripper.
    let states = run.hold(None, 0.5);
    let end = states.last().expect("states");
    assert!(
        (end.gripper_width_m - 0.03).abs() < 1e-4,
        "{}",
        end.gripper_width_m
    );
}
