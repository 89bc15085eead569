//! Bad inputs to `Simulator::new` are typed errors, not panics.

use shared_types::config::Config;
use sim_svc::{SimError, Simulator};
use tita_model::BUILTIN_URDF;

#[test]
fn malformed_urdf_is_an_error() {
    let err = Simulator::new(&Config::default(), "<robot name=\"x\"><link").err();
    assert!(matches!(err, Some(SimError::Urdf(_))), "{err:?}");
}

#[test]
fn a_missing_leg_joint_is_named() {
    let urdf = BUILTIN_URDF.replace("name=\"left_leg_3\"", "name=\"left_knee\"");
    match Simulator::new(&Config::default(), &urdf) {
        Err(SimError::BadJoint { name, .. }) => assert_eq!(name, "left_leg_3"),
        other => panic!("expected a bad joint error, got {:?}", other.err()),
    }
}

#[test]
fn a_wheel_without_collision_shape_is_an_error() {
    // Cut the left wheel's <collision> block.
    let link = BUILTIN_URDF
        .find("<link name=\"left_wheel\">")
        .expect("left wheel");
    let start = link + BUILTIN_URDF[link..].find("<collision>").expect("collision");
    let end =
        start + BUILTIN_URDF[start..].find("</collision>").expect("end") + "</collision>".len();
    let urdf = format!("{}{}", &BUILTIN_URDF[..start], &BUILTIN_URDF[end..]);
    let err = Simulator::new(&Config::default(), &urdf).err();
    assert!(
        matches!(
            err,
            Some(SimError::Description(
                tita_model::ModelError::NoWheelRadius(_)
            ))
        ),
        "{err:?}"
    );
}

#[test]
fn an_unreachable_height_range_is_a_config_error() {
    let cfg = Config::from_toml_str("[robot]\nheight_range_m = [0.25, 0.60]\n").expect("parses");
    match Simulator::new(&cfg, BUILTIN_URDF) {
        Err(SimError::Config { key, .. }) => assert_eq!(key, "robot.height_range_m"),
        other => panic!("expected a config error, got {:?}", other.err()),
    }
}

#[test]
fn an_arm_home_outside_the_joint_range_is_a_config_error() {
    let cfg = Config::from_toml_str("[robot]\narm_home_rad = [0.0, -0.5, -1.2]\n").expect("parses");
    match Simulator::new(&cfg, BUILTIN_URDF) {
        Err(SimError::Config { key, .. }) => assert_eq!(key, "robot.arm_home_rad"),
        other => panic!("expected a config error, got {:?}", other.err()),
    }
}

#[test]
fn sim_config_values_are_validated() {
    for (text, key) in [
        ("[sim]\nsolver_substeps = 0\n", "sim.solver_substeps"),
        ("[sim]\nbalance_r = 0.0\n", "sim.balance_r"),
        ("[sim]\nbalance_q = [1.0, 1.0, 0.0, 1.0]\n", "sim.balance_q"),
        ("[sim]\nfallen_tilt_rad = 2.0\n", "sim.fallen_tilt_rad"),
        (
            "[sim]\narm_bandwidth_hz = [8.0, 8.0, -1.0, 8.0, 8.0, 8.0]\n",
            "sim.arm_bandwidth_hz",
        ),
    ] {
        let err = Config::from_toml_str(text).expect_err(text);
        assert!(err.to_string().contains(key), "{text}: {err}");
    }
}
