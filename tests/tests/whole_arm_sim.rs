//! The whole arm's planner node (its preset, `config/whole-arm.toml`) driving the Rapier robot
//! in lockstep, in one process (`lockstep::OneProcess`: the planner-svc's node, the robot side's
//! driver and the simulator, with in-process ports instead of iceoryx2): 6-D reaches over the
//! workspace, tool down and tool level. Every correction of the service acts as it does there:
//! the integrated references, the base's pose feedback, the arm correction of J1..J6 toward the
//! measured torso and the slow integrals of the position and orientation errors.
//!
//! Measured from the simulator's own ground truth (`RobotState::tcp_position_m` and
//! `tcp_orientation_xyzw`, the physics bodies): the tool's position and orientation error
//! over the last second of a 5 s hold, the largest error against the planner's references
//! during the reach, the arm's contacts with the robot and the ground, the commands the robot
//! side refused.
//!
//! `cargo test --release -p tests --test whole_arm_sim -- --nocapture` prints the table.

use lockstep::OneProcess;
use nalgebra::{Quaternion, Rotation3, UnitQuaternion, Vector3};
use planner_svc::orientation::{orientation_error, OrientationMask};
use shared_types::config::{Config, PlannerProblem};
use shared_types::msg::{robot_flags, CycleMode, RobotState, Task, TaskKind, TaskMode};
use tita_model::BUILTIN_URDF;

#[derive(Debug, Default)]
struct Measured {
    steady_max_m: f64,
    steady_max_rad: f64,
    tracking_max_m: f64,
    tracking_max_rad: f64,
    contact_cycles: u32,
    rejected: u64,
    relaxed: u32,
    failed: u32,
}

fn rotation_of([x, y, z, w]: [f64; 4]) -> Rotation3<f64> {
    UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)).to_rotation_matrix()
}

fn xyzw(r: &Rotation3<f64>) -> [f64; 4] {
    let q = UnitQuaternion::from_rotation_matrix(r);
    [q.i, q.j, q.k, q.w]
}

/// The whole arm's preset, `config/whole-arm.toml`.
fn whole_arm_config() -> Config {
    let cfg = Config::from_toml_str(include_str!("../../config/whole-arm.toml")).expect("preset");
    assert_eq!(cfg.planner.problem, PlannerProblem::WholeArm);
    cfg
}

/// The tool point at the start (the home posture, as the simulator starts), m.
fn start_tcp_m(cfg: &Config) -> Vector3<f64> {
    let sim = sim_svc::Simulator::new(cfg, BUILTIN_URDF).expect("simulator");
    let mut s = RobotState::default();
    robot_side::RobotSide::fill_state(&sim, &mut s);
    Vector3::from(s.tcp_position_m)
}

fn run(
    cfg: &Config,
    goal_m: Vector3<f64>,
    rotation: Rotation3<f64>,
    mask: OrientationMask,
) -> Measured {
    let (reach_s, hold_s) = (3.0, 5.0);
    let task = Task {
        task_id: 1,
        kind: TaskKind::Reach as u32,
        mode: TaskMode::Auto as u32,
        target_m: goal_m.into(),
        duration_s: reach_s,
        orientation_xyzw: xyzw(&rotation),
        orientation_mask: u32::from(mask.bits()),
        start_state_seq: 1,
        ..Task::default()
    };
    let mut one = OneProcess::new(cfg, BUILTIN_URDF, &task).expect("one process");
    let mut m = Measured::default();
    one.run(reach_s + hold_s, |step| {
        let (s, st) = (&step.state, &step.status);
        match CycleMode::from_u32(st.mode_used) {
            Some(CycleMode::Relaxed) => m.relaxed += 1,
            Some(CycleMode::Fallback) => m.failed += 1,
            _ => {}
        }
        if s.flags & robot_flags::ARM_CONTACT != 0 {
            m.contact_cycles += 1;
        }
        m.rejected = s.commands_rejected;
        let tool_m = Vector3::from(s.tcp_position_m);
        let tool = rotation_of(s.tcp_orientation_xyzw);
        let tracking_m = (Vector3::from(st.ee_desired_m) - tool_m).norm();
        m.tracking_max_m = m.tracking_max_m.max(tracking_m);
        if st.ee_desired_orientation_xyzw != [0.0; 4] {
            let desired = rotation_of(st.ee_desired_orientation_xyzw);
            let e = orientation_error(&tool, &desired, mask).norm();
            m.tracking_max_rad = m.tracking_max_rad.max(e);
        }
        if s.time_s > reach_s + hold_s - 1.0 {
            m.steady_max_m = m.steady_max_m.max((goal_m - tool_m).norm());
            let e = orientation_error(&tool, &rotation, mask).norm();
            let apart = angle_off(&tool, &rotation, mask);
            assert!((apart - e).abs() < 1e-7, "{apart} {e}");
            m.steady_max_rad = m.steady_max_rad.max(e);
            // What the planner reports of the same (its own kinematics of the measured joints).
            assert!(
                (st.task_orientation_error_rad - e).abs() < 1e-4,
                "reported {} measured {e}",
                st.task_orientation_error_rad
            );
        }
    })
    .expect("run");
    m
}

/// The orientation's error measured apart from `orientation_error`: by acos, the angle between
/// the tool's z axes (roll free) or of the rotation between the two (the whole orientation).
fn angle_off(r: &Rotation3<f64>, target: &Rotation3<f64>, mask: OrientationMask) -> f64 {
    if mask == OrientationMask::POINT {
        let (a, b) = (r * Vector3::z(), target * Vector3::z());
        a.dot(&b).clamp(-1.0, 1.0).acos()
    } else {
        let q = |m: &Rotation3<f64>| UnitQuaternion::from_rotation_matrix(m);
        q(r).angle_to(&q(target))
    }
}

#[test]
fn six_d_reaches_on_the_simulated_robot() {
    use std::f64::consts::{FRAC_PI_2, PI};
    let cfg = whole_arm_config();
    let home_m = start_tcp_m(&cfg);
    let down = Rotation3::from_euler_angles(PI, 0.0, 0.0);
    let level_ahead = Rotation3::from_euler_angles(0.0, FRAC_PI_2, 0.0);
    let level_left = Rotation3::from_euler_angles(-FRAC_PI_2, 0.0, 0.0);
    let targets = [
        (
            "ahead, tool down",
            Vector3::new(0.3, 0.0, -0.45),
            down,
            OrientationMask::POINT,
        ),
        (
            "ahead, tool level",
            Vector3::new(0.3, 0.0, -0.3),
            level_ahead,
            OrientationMask::ALL,
        ),
        (
            "beside, tool level",
            Vector3::new(0.0, 0.4, 0.0),
            level_left,
            OrientationMask::ALL,
        ),
        (
            "low, tool down",
            Vector3::new(0.2, -0.2, -0.55),
            down,
            OrientationMask::POINT,
        ),
        (
            "high, tool level",
            Vector3::new(0.2, 0.0, 0.15),
            level_ahead,
            OrientationMask::ALL,
        ),
    ];
    for (name, offset, rotation, mask) in targets {
        let m = run(&cfg, home_m + offset, rotation, mask);
        println!(
            "{name:<20} steady {:.4} mm {:.4} mrad, tracking max {:.3} mm {:.3} mrad, contact {} \
             cycles, rejected {}, relaxed {}, failed {}",
            m.steady_max_m * 1e3,
            m.steady_max_rad * 1e3,
            m.tracking_max_m * 1e3,
            m.tracking_max_rad * 1e3,
            m.contact_cycles,
            m.rejected,
            m.relaxed,
            m.failed
        );
        assert_eq!(
            m.contact_cycles, 0,
            "{name}: the arm touched the robot or the ground"
        );
        assert_eq!((m.rejected, m.failed), (0, 0), "{name}: {m:?}");
        // The whole arm's targets: steady 0.1 mm and 1 mrad, tracking 5 mm and 10 mrad. Measured
        // with the preset: steady 0.0008-0.079 mm (beside the robot, where the base's lateral
        // error is bled off: 0.47 mm without) and 0.0016-0.39 mrad, tracking 0.47-4.8 mm and
        // 0.57-2.7 mrad.
        assert!(m.steady_max_m < 1e-4, "{name}: {m:?}");
        assert!(m.steady_max_rad < 1e-3, "{name}: {m:?}");
        assert!(m.tracking_max_m < 5e-3, "{name}: {m:?}");
        assert!(m.tracking_max_rad < 1e-2, "{name}: {m:?}");
        assert!(m.relaxed <= 100, "{name}: {m:?}");
    }
}
