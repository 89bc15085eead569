//! The arm touching the robot or the ground is measured and reported by link name: the
//! simulated robot standing, its arm servoed from home into the torso and down to the floor.

use robot_side::BaseTarget;
use shared_types::msg::{robot_flags, ArmContact, RobotState};
use sim_svc::arm::JointRef;
use sim_svc::Simulator;
use tita_model::{JointTree, BUILTIN_URDF};

/// Time to reach the standing height before the arm moves, s.
const SETTLE_S: f64 = 3.0;

/// Stands the robot at `height_m` (axle to torso origin), then moves the arm from where it is to `posture` over
/// `move_s` (a smooth cosine ramp) and holds it; every state, with its time.
fn arm_motion(height_m: f64, posture: [f64; 6], move_s: f64, hold_s: f64) -> Vec<RobotState> {
    let cfg = shared_types::config::Config::default();
    let mut sim = Simulator::new(&cfg, BUILTIN_URDF).expect("builds");
    let target = BaseTarget {
        height_m,
        ..BaseTarget::default()
    };
    let accel = sim.base_accel_max_mps2();
    let dt = cfg.timing.dt_s;
    let start = sim.measurement().arm_q_rad;
    let hold = |q: [f64; 6]| {
        q.map(|q_rad| JointRef {
            q_rad,
            ..JointRef::default()
        })
    };
    let mut states = Vec::new();
    // Settle at the height with the arm held (the height follows its rate limit).
    for _ in 0..(SETTLE_S / dt) as usize {
        sim.step_with(&target, accel, &hold(start));
        states.push(sim.state());
    }
    let steps = ((move_s + hold_s) / dt) as usize;
    for k in 0..steps {
        let t = k as f64 * dt;
        let s = 0.5 - 0.5 * (std::f64::consts::PI * (t / move_s).min(1.0)).cos();
        let sd = if t < move_s {
            0.5 * std::f64::consts::PI / move_s * (std::f64::consts::PI * t / move_s).sin()
        } else {
            0.0
        };
        let refs: [JointRef; 6] = std::array::from_fn(|j| JointRef {
            q_rad: start[j] + s * (posture[j] - start[j]),
            qd_radps: sd * (posture[j] - start[j]),
            qdd_radps2: 0.0,
        });
        sim.step_with(&target, accel, &refs);
        states.push(sim.state());
    }
    states
}

/// The first contact: its time and the two link names.
fn first_contact(states: &[RobotState]) -> Option<(f64, String, String)> {
    let links = JointTree::from_urdf_str(BUILTIN_URDF).expect("tree").links;
    states.iter().find_map(|s| {
        let c = ArmContact::from_wire(s.arm_contact)?;
        assert!(s.flags & robot_flags::ARM_CONTACT != 0);
        let touched = c
            .touched_link
            .map_or("the ground".to_owned(), |l| links[usize::from(l)].clone());
        Some((s.time_s, links[usize::from(c.arm_link)].clone(), touched))
    })
}

#[test]
fn standing_at_home_touches_nothing() {
    let home = [0.0, 1.2, -1.2, 0.0, 0.0, 0.0];
    let states = arm_motion(0.2785, home, 0.5, 1.0);
    assert!(states
        .iter()
        .all(|s| s.flags & robot_flags::ARM_CONTACT == 0));
    assert!(states.iter().all(|s| s.arm_contact == 0));
}

#[test]
fn the_arm_folded_into_the_torso_is_named() {
    // J2 3.0, J3 -0.7: the gripper inside the torso box (tool point 0.18 m below the torso's
    // centre by the planner's kinematics).
    let states = arm_motion(0.2785, [0.0, 3.0, -0.7, 0.0, 0.0, 0.0], 2.0, 0.5);
    let (t, arm, touched) = first_contact(&states).expect("a contact");
    println!("first contact at {t:.3} s: {arm} touched {touched}");
    assert_eq!(touched, "base_link");
    assert!(t > SETTLE_S, "not before the arm moved: {t}");
    // Held there, the contact lasts.
    let last = states.last().expect("states");
    assert!(last.flags & robot_flags::ARM_CONTACT != 0);
}

#[test]
fn the_gripper_on_the_floor_is_named() {
    // The torso low (0.17 m above the axle, 0.26 m above the floor), J2 3.1, J3 -1.4: the tool point 27 mm below the floor, 0.44 m
    // ahead of the torso.
    let states = arm_motion(0.17, [0.0, 3.1, -1.4, 0.0, 0.0, 0.0], 2.0, 0.5);
    let last = states.last().expect("states");
    let (t, arm, touched) = first_contact(&states).unwrap_or_else(|| {
        panic!(
            "no contact; at the end the torso at {:?} m, the tool point at {:?} m",
            last.torso_position_m, last.tcp_position_m
        )
    });
    println!("first contact at {t:.3} s: {arm} touched {touched}");
    assert_eq!(touched, "the ground");
    // The gripper: its body or a finger (the fingers reach 60 mm beyond the body).
    assert!(
        ["gripper_base", "link7", "link8"].contains(&arm.as_str()),
        "{arm}"
    );
    let s = states
        .iter()
        .find(|s| s.arm_contact != 0)
        .expect("the contact's state");
    println!(
        "torso at {:.3} m, tool point at {:.3} m",
        s.torso_position_m[2], s.tcp_position_m[2]
    );
}
