//! What the URDF loader drops, kept by the simulator itself: the joints' effort limits are the
//! configured torque limits the onboard control saturates at (the default configuration agrees
//! with the URDF), and no joint carries a `<dynamics>` element the loader would ignore (the
//! joint damping is `sim.joint_damping_nms` / `sim.wheel_damping_nms`).

use rapier3d_urdf::urdf_rs;
use shared_types::config::Config;
use shared_types::joints::{ARM_JOINTS, LEG_JOINTS};
use tita_model::BUILTIN_URDF;

#[test]
fn the_configured_torque_limits_are_the_urdfs_efforts() {
    let cfg = Config::default();
    let robot = urdf_rs::read_from_string(BUILTIN_URDF).expect("parses");
    let effort = |name: &str| {
        robot
            .joints
            .iter()
            .find(|j| j.name == name)
            .map(|j| j.limit.effort)
            .unwrap_or_else(|| panic!("joint {name} missing"))
    };
    for (i, name) in LEG_JOINTS.iter().enumerate() {
        let configured = if i % 4 == 3 {
            cfg.sim.wheel_torque_max_nm
        } else {
            cfg.sim.leg_torque_max_nm
        };
        assert_eq!(effort(name), configured, "{name}");
    }
    for (i, name) in ARM_JOINTS.iter().enumerate() {
        assert_eq!(effort(name), cfg.sim.arm_torque_max_nm[i], "{name}");
    }
    assert!(
        !BUILTIN_URDF.contains("<dynamics"),
        "a <dynamics> element: rapier3d-urdf ignores it, the simulator would need to apply it"
    );
}
