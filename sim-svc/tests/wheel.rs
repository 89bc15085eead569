//! A TITA wheel alone on the simulator's ground, with the simulator's contact parameters and the
//! wheel's mass, inertia and collision shape from the URDF, against the closed form of a rolling
//! disc: resting on the ground its normal force is m g; under a constant axle torque τ it
//! accelerates at τ r / (I + m r²) without slipping. Figures: docs/physics.md.

use rapier3d::prelude::*;
use shared_types::config::Config;
use sim_svc::world::{insert_ground, World};
use tita_model::BUILTIN_URDF;

struct Wheel {
    physics: PhysicsWorld,
    body: RigidBodyHandle,
    collider: ColliderHandle,
    ground: ColliderHandle,
    mass_kg: f64,
    spin_inertia_kgm2: f64,
    radius_m: f64,
}

fn wheel() -> Wheel {
    let cfg = Config::default();
    let robot = World::build(&cfg, BUILTIN_URDF).expect("the robot builds");
    let model = &robot.model;
    let leg = &model.legs[0].wheel;
    let b = &model.bodies[leg.child];
    let shape = robot.physics.colliders[model.wheel_colliders[0]]
        .shared_shape()
        .clone();

    let mut physics = PhysicsWorld::new();
    physics.gravity = robot.physics.gravity;
    physics.integration_parameters = robot.physics.integration_parameters;
    let ground = insert_ground(&mut physics, cfg.sim.ground_friction as f32);
    let i = b.inertia_local;
    let radius_m = model.wheel_radius_m;
    let body = physics.bodies.insert(
        RigidBodyBuilder::dynamic()
            .translation(Vector::new(0.0, 0.0, radius_m as f32))
            // The axle stays horizontal along y, as the legs hold it.
            .enabled_rotations(false, true, false)
            .can_sleep(false)
            .additional_mass_properties(MassProperties::new(
                Vector::ZERO,
                b.mass_kg as f32,
                Vector::new(i.x_axis.x as f32, i.y_axis.y as f32, i.z_axis.z as f32),
            )),
    );
    let collider = physics.colliders.insert_with_parent(
        ColliderBuilder::new(shape)
            .density(0.0)
            .friction(cfg.sim.ground_friction as f32),
        body,
        &mut physics.bodies,
    );
    Wheel {
        physics,
        body,
        collider,
        ground,
        mass_kg: b.mass_kg,
        spin_inertia_kgm2: i.y_axis.y,
        radius_m,
    }
}

#[test]
fn a_wheel_rests_with_its_weight_and_rolls_as_the_closed_form() {
    let mut w = wheel();
    let dt = f64::from(w.physics.integration_parameters.dt);
    let g = -f64::from(w.physics.gravity.z);
    for _ in 0..500 {
        w.physics.step();
    }
    let normal_n = w
        .physics
        .narrow_phase
        .contact_pair(w.collider, w.ground)
        .map(|p| f64::from(p.total_impulse().z.abs()) / dt)
        .unwrap_or(0.0);
    let weight_n = w.mass_kg * g;
    let normal_err = (normal_n / weight_n - 1.0).abs();
    println!("normal force {normal_n:.5} N, weight {weight_n:.5} N, off by {normal_err:.2e}");
    // The closed form within 1 %; measured 0 (to f32), regression bound 1e-5.
    assert!(normal_err < 1e-5, "{normal_n} vs {weight_n}");

    // A torque the friction can carry (μ m g r = 1.37 N m).
    let torque_nm = 0.5;
    let expected = torque_nm * w.radius_m / (w.spin_inertia_kgm2 + w.mass_kg * w.radius_m.powi(2));
    w.physics.bodies[w.body].add_torque(Vector::new(0.0, torque_nm as f32, 0.0), true);
    let (mut t, mut v) = (Vec::new(), Vec::new());
    let mut slip_max: f64 = 0.0;
    for k in 1..=1000 {
        w.physics.step();
        let rb = &w.physics.bodies[w.body];
        let speed = f64::from(rb.linvel().x);
        let rolling = f64::from(rb.angvel().y) * w.radius_m;
        if k >= 100 {
            t.push(k as f64 * dt);
            v.push(speed);
            slip_max = slip_max.max((speed - rolling).abs() / speed.abs());
        }
    }
    // The acceleration: the slope of the speed's least-squares line.
    let n = t.len() as f64;
    let (tm, vm) = (t.iter().sum::<f64>() / n, v.iter().sum::<f64>() / n);
    let num: f64 = t.iter().zip(&v).map(|(a, b)| (a - tm) * (b - vm)).sum();
    let den: f64 = t.iter().map(|a| (a - tm).powi(2)).sum();
    let accel = num / den;
    println!(
        "acceleration {accel:.5} m/s² (closed form {expected:.5}), slip at most {slip_max:.2e}"
    );
    let accel_err = (accel / expected - 1.0).abs();
    println!("acceleration off by {accel_err:.2e}");
    // The closed form within 3 % and slip below 1 %; measured 1.3e-4 and 3.7e-4, regression
    // bounds 4e-4 and 1e-3.
    assert!(accel_err < 4e-4, "{accel} vs {expected}");
    assert!(slip_max < 1e-3, "slip {slip_max}");
}

#[test]
fn the_standing_robot_rests_on_its_wheels_with_its_weight() {
    let cfg = Config::default();
    let mut sim = sim_svc::Simulator::new(&cfg, BUILTIN_URDF).expect("builds");
    let hold = sim.hold_command();
    let mut normal_n = Vec::new();
    for k in 0..2000 {
        let mut cmd = hold;
        cmd.header.seq = k + 1;
        let _ = sim.apply_command(&cmd);
        sim.step();
        if k >= 1000 {
            let world = sim.world();
            let dt = f64::from(world.physics.integration_parameters.dt);
            let total: f64 = world
                .model
                .wheel_colliders
                .iter()
                .filter_map(|&c| {
                    world
                        .physics
                        .narrow_phase
                        .contact_pair(c, world.model.ground_collider)
                })
                .map(|p| f64::from(p.total_impulse().z.abs()) / dt)
                .sum();
            normal_n.push(total);
        }
    }
    let world = sim.world();
    let weight_n = world.model.total_mass_kg * -f64::from(world.physics.gravity.z);
    let mean = normal_n.iter().sum::<f64>() / normal_n.len() as f64;
    let err = (mean / weight_n - 1.0).abs();
    println!("standing: wheels carry {mean:.4} N on average over 1 s, weight {weight_n:.4} N, off by {err:.2e}");
    // Within 1 % (the closed form); measured 1.1e-5, regression bound 5e-5.
    assert!(err < 5e-5, "{mean} vs {weight_n}");
}
