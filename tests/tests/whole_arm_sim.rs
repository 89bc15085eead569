//! The whole arm's planner (`Planner::whole_arm`, 10 coordinates) driving the Rapier robot,
//! in one process: 6-D reaches, tool down and tool level. The planner plans from its own
//! integrated references, as the service does by default; the simulator's servos track J1..J6
//! and its balance controller the torso. Of the service's corrections toward the measured
//! robot, the two that carry over unchanged act: the base's pose feedback and the slow EE
//! integral (through the planner's target; the service's arm correction is the paper
//! problem's, J1..J3). The same integral of the orientation error turns the orientation
//! reference (`Planner::set_orientation_offset`). Measured from the simulated robot's own
//! joints and torso: the tool's position and orientation error over the last second of a 5 s
//! hold, the arm's contacts with the robot and the ground, the commands the robot side
//! refused.
//!
//! `cargo test --workspace --test whole_arm_sim -- --nocapture` prints the table.

use nalgebra::{Rotation3, Vector3};
use planner_svc::orientation::{orientation_error, OrientationMask};
use planner_svc::planner::ToolOrientation;
use planner_svc::reference::{BasePoseFeedback, EeCorrection};
use planner_svc::{Planner, PlannerInput, TaskRequest};
use robot_side::RobotSide;
use shared_types::config::Config;
use shared_types::msg::{robot_flags, CycleMode, RobotState, TaskKind};
use shared_types::NQ;
use sim_svc::Simulator;
use tita_model::pose::{PoseKinematics, Tilt, NQ_POSE};
use tita_model::{RobotModel, BUILTIN_URDF};

/// The measured coordinates [x, y, z, yaw, J1..J6], their rates and the torso's tilt.
fn measured(s: &RobotState) -> ([f64; NQ_POSE], [f64; NQ_POSE], Tilt) {
    let (p, v) = (s.torso_position_m, s.torso_velocity_mps);
    let torso_q = [p[0], p[1], p[2], s.torso_rpy_rad[2]];
    let torso_qd = [v[0], v[1], v[2], s.torso_angular_velocity_radps[2]];
    let q = std::array::from_fn(|i| {
        if i < 4 {
            torso_q[i]
        } else {
            s.arm_q_rad[i - 4]
        }
    });
    let qd = std::array::from_fn(|i| {
        if i < 4 {
            torso_qd[i]
        } else {
            s.arm_qd_radps[i - 4]
        }
    });
    let tilt = Tilt {
        pitch_rad: s.torso_rpy_rad[1],
        roll_rad: s.torso_rpy_rad[0],
    };
    (q, qd, tilt)
}

/// Largest turn of the orientation reference by its integral, rad.
const ORIENTATION_CORRECTION_MAX_RAD: f64 = 0.05;

#[derive(Debug, Default)]
struct Measured {
    steady_max_m: f64,
    steady_max_rad: f64,
    contact_cycles: u32,
    rejected: u64,
    relaxed: u32,
    failed: u32,
}

fn run(offset_m: Vector3<f64>, rotation: Rotation3<f64>, mask: OrientationMask) -> Measured {
    let cfg = Config::default();
    let kin = PoseKinematics::new(RobotModel::from_urdf_str(BUILTIN_URDF).expect("urdf"));
    let mut sim = Simulator::new(&cfg, BUILTIN_URDF).expect("simulator");
    let mut planner = Planner::whole_arm(&cfg, BUILTIN_URDF).expect("planner");
    let mut state = RobotState::default();
    sim.fill_state(&mut state);
    let (mut q_ref, mut qd_ref, _) = measured(&state);
    let start = kin.evaluate(&q_ref, &qd_ref, Tilt::default());
    let goal_m = start.position_m + offset_m;
    let (reach_s, hold_s) = (3.0, 5.0);
    planner
        .set_task(TaskRequest {
            id: 1,
            kind: TaskKind::Reach,
            target_m: goal_m.into(),
            duration_s: reach_s,
            mode: None,
            sent_s: None,
            orientation: Some(ToolOrientation { rotation, mask }),
        })
        .expect("task");
    let mut m = Measured::default();
    let dt = cfg.timing.dt_s;
    let r = &cfg.planner.reference;
    let base = BasePoseFeedback {
        position_gain_per_s: r.base_position_gain,
        yaw_gain_per_s: r.base_yaw_gain,
        speed_correction_max_mps: r.base_speed_correction_max_mps,
        yaw_rate_correction_max_radps: r.base_yaw_rate_correction_max_radps,
    };
    let mut correction = EeCorrection::new(r.ee_correction_gain, r.ee_correction_max_m);
    let mut turn_correction =
        EeCorrection::new(r.ee_correction_gain, ORIENTATION_CORRECTION_MAX_RAD);
    for seq in 1..=((reach_s + hold_s) / dt) as u64 {
        let (_, _, tilt) = measured(&state);
        let input = PlannerInput {
            time_s: state.time_s,
            q: q_ref,
            qd: qd_ref,
            tilt,
        };
        let out = planner.step(&input).expect("cycle");
        match out.mode {
            CycleMode::Relaxed => m.relaxed += 1,
            CycleMode::Fallback => m.failed += 1,
            _ => {}
        }
        (q_ref, qd_ref) = (out.q_next, out.qd_next);
        let mut cmd = planner.command(&out, seq);
        cmd.header.seq = seq;
        let (q_meas, _, _) = measured(&state);
        let first7 = |q: &[f64; NQ_POSE]| -> [f64; NQ] { std::array::from_fn(|i| q[i]) };
        base.correct(&mut cmd, &first7(&out.q_next), &first7(&q_meas));
        if let Err(e) = sim.offer(&cmd) {
            eprintln!("{:.3} s: command refused: {e}", state.time_s);
            m.rejected += 1;
        }
        sim.advance().expect("step");
        sim.fill_state(&mut state);
        if out.progress >= 1.0 {
            let (q, qd, tilt) = measured(&state);
            let pose = kin.evaluate(&q, &qd, tilt);
            correction.update(&Vector3::from(out.ee_desired_m), &pose.position_m, dt);
            planner.set_ee_offset(correction.offset_m());
            turn_correction.integrate(&orientation_error(&pose.rotation, &rotation, mask), dt);
            planner.set_orientation_offset(turn_correction.offset_m());
        }
        if state.flags & robot_flags::ARM_CONTACT != 0 {
            m.contact_cycles += 1;
        }
        if state.time_s > reach_s + hold_s - 1.0 {
            let (q, qd, tilt) = measured(&state);
            let pose = kin.evaluate(&q, &qd, tilt);
            m.steady_max_m = m.steady_max_m.max((goal_m - pose.position_m).norm());
            let e = orientation_error(&pose.rotation, &rotation, mask).norm();
            let apart = angle_off(&pose.rotation, &rotation, mask);
            assert!((apart - e).abs() < 1e-7, "{apart} {e}");
            m.steady_max_rad = m.steady_max_rad.max(e);
        }
    }
    m
}

/// The orientation's error measured apart from `orientation_error`: by acos, the angle between
/// the tool's z axes (roll free) or of the rotation between the two (the whole orientation).
fn angle_off(r: &Rotation3<f64>, target: &Rotation3<f64>, mask: OrientationMask) -> f64 {
    if mask == OrientationMask::POINT {
        let (a, b) = (r * Vector3::z(), target * Vector3::z());
        a.dot(&b).clamp(-1.0, 1.0).acos()
    } else {
        let q = |m: &Rotation3<f64>| nalgebra::UnitQuaternion::from_rotation_matrix(m);
        q(r).angle_to(&q(target))
    }
}

#[test]
fn six_d_reaches_on_the_simulated_robot() {
    use std::f64::consts::{FRAC_PI_2, PI};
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
        let m = run(offset, rotation, mask);
        println!(
            "{name:<20} steady {:.4} mm {:.4} mrad, contact {} cycles, rejected {}, relaxed {}, failed {}",
            m.steady_max_m * 1e3,
            m.steady_max_rad * 1e3,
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
        // Regression bounds at about 3x the measured figures (steady 0.022-0.33 mm and
        // 0.0009-0.43 mrad); the orientation's is also the whole arm's target of 1 mrad, whose
        // 0.1 mm only some targets meet so far.
        assert!(m.steady_max_m < 1e-3, "{name}: {m:?}");
        assert!(m.steady_max_rad < 1e-3, "{name}: {m:?}");
        assert!(m.relaxed <= 100, "{name}: {m:?}");
    }
}
