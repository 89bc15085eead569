//! The scene's objects (`sim.objects`): a free box falls onto the ground and rests there, a
//! fixed upright cylinder stays where it was placed with its axis along the world's z, and the
//! robot beside them stands as before, touching nothing.

use rapier3d::glamx::EulerRot;
use rapier3d::prelude::*;
use shared_types::config::Config;
use sim_svc::Simulator;
use tita_model::BUILTIN_URDF;

const SCENE: &str = r#"
[[sim.objects]]
name = "crate"
shape = "box"
size_m = [0.1, 0.2, 0.1]
position_m = [0.0, 1.0, 0.3]
rpy_rad = [0.0, 0.0, 0.5]
mass_kg = 1.0

[[sim.objects]]
name = "post"
shape = "cylinder"
size_m = [0.02, 0.02, 0.5]
position_m = [1.0, 0.0, 0.25]
"#;

#[test]
fn a_free_box_rests_on_the_ground_and_a_fixed_cylinder_stands_where_placed() {
    let cfg = Config::from_toml_str(SCENE).expect("scene");
    let mut sim = Simulator::new(&cfg, BUILTIN_URDF).expect("builds");
    let start = sim.state();
    for _ in 0..1500 {
        let hold = sim.hold_command();
        sim.apply_command(&hold).expect("valid");
        sim.step();
    }
    let world = sim.world();
    let object = |name: &str| {
        let o = world.objects.iter().find(|o| o.name == name).expect(name);
        &world.physics.bodies[o.body]
    };

    // The crate fell 0.25 m and rests on its 0.1 m face, turned as placed. Measured: 0.08 mm
    // into the ground (Rapier's soft contact), 2.2 mm aside and 0.019 rad turned by the landing.
    let crate_body = object("crate");
    let p = crate_body.position();
    let (yaw, _, _) = p.rotation.to_euler(EulerRot::ZYX);
    println!(
        "crate at {:?}, yaw {yaw:.4} rad, speed {:.2e} m/s",
        p.translation,
        crate_body.linvel().length()
    );
    assert!((p.translation.z - 0.05).abs() < 1e-3, "{:?}", p.translation);
    assert!((p.translation.x.abs()).max((p.translation.y - 1.0).abs()) < 5e-3);
    assert!((yaw - 0.5).abs() < 0.05, "{yaw}");
    assert!(crate_body.linvel().length() < 1e-3);

    // The post: fixed, 0.5 m tall along z and 20 mm across, standing on the ground.
    let post = object("post");
    assert_eq!(post.position().translation, Vector::new(1.0, 0.0, 0.25));
    let aabb = world.physics.colliders[post.colliders()[0]].compute_aabb();
    let extent = aabb.maxs - aabb.mins;
    println!("post's bounding box {aabb:?}");
    assert!((extent.z - 0.5).abs() < 1e-5, "{extent:?}");
    assert!((extent.x - 0.02).abs() < 1e-5 && (extent.y - 0.02).abs() < 1e-5);
    assert!(aabb.mins.z.abs() < 1e-5);

    // The robot stood beside them as it stands alone.
    let end = sim.state();
    assert_eq!(end.arm_contact, 0);
    let moved_m = (0..3)
        .map(|i| (end.torso_position_m[i] - start.torso_position_m[i]).abs())
        .fold(0.0, f64::max);
    assert!(moved_m < 1e-3, "{moved_m}");
}
