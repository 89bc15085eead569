//! The PiPER joint servos of the simulated robot (standing, balancing) answering a small step of
//! one joint's position reference, against the closed form of the loop they implement
//! (`arm`: a critically damped second-order loop at `sim.arm_bandwidth_hz`, the joint's
//! inertia and gravity compensated): rise time (10-90 %) `3.358 / ω`, no overshoot.
//! Figures: docs/physics.md.

use robot_side::BaseTarget;
use shared_types::config::Config;
use sim_svc::arm::JointRef;
use sim_svc::Simulator;
use tita_model::BUILTIN_URDF;

/// 10 %-90 % rise time of `1 - (1 + ω t) e^(-ω t)`, in units of 1/ω.
fn critically_damped_rise() -> f64 {
    let y = |x: f64| 1.0 - (1.0 + x) * (-x).exp();
    let solve = |level: f64| {
        let (mut lo, mut hi) = (0.0, 20.0);
        for _ in 0..100 {
            let mid = 0.5 * (lo + hi);
            if y(mid) < level {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    };
    solve(0.9) - solve(0.1)
}

/// Rise time (s) and overshoot (fraction of the step) of joint `j` after a step of `step_rad`
/// (small enough that no torque saturates).
fn step_response(cfg: &Config, j: usize, step_rad: f64) -> (f64, f64) {
    let mut sim = Simulator::new(cfg, BUILTIN_URDF).expect("builds");
    let hold = sim.hold_command();
    for k in 0..1000 {
        let mut cmd = hold;
        cmd.header.seq = k + 1;
        let _ = sim.apply_command(&cmd);
        sim.step();
    }
    let target = BaseTarget {
        height_m: sim.base_reference().height_m,
        ..BaseTarget::default()
    };
    let start = sim.measurement().arm_q_rad[j];
    let mut refs = sim.measurement().arm_q_rad.map(|q| JointRef {
        q_rad: q,
        ..JointRef::default()
    });
    refs[j].q_rad = start + step_rad;
    let dt = cfg.timing.dt_s;
    let accel = sim.base_accel_max_mps2();
    let mut y = Vec::new();
    for _ in 0..400 {
        sim.step_with(&target, accel, &refs);
        y.push((sim.measurement().arm_q_rad[j] - start) / step_rad);
    }
    rise_and_overshoot(&y, dt)
}

/// 10-90 % rise time (s, linear interpolation inside the crossing steps) and overshoot of a
/// unit step response sampled every `dt` s.
fn rise_and_overshoot(y: &[f64], dt: f64) -> (f64, f64) {
    let crossing = |level: f64| {
        let k = y
            .iter()
            .position(|&v| v >= level)
            .expect("reaches the level");
        let (a, b) = (if k == 0 { 0.0 } else { y[k - 1] }, y[k]);
        (k as f64 + (level - a) / (b - a)) * dt
    };
    let rise_s = crossing(0.9) - crossing(0.1);
    let overshoot = y.iter().fold(f64::MIN, |m, &v| m.max(v)) - 1.0;
    (rise_s, overshoot.max(0.0))
}

#[test]
fn the_arm_servos_step_like_their_closed_form() {
    let cfg = Config::default();
    let expected_rise = critically_damped_rise();
    assert!((expected_rise - 3.3579).abs() < 1e-3, "{expected_rise}");
    assert_eq!(
        cfg.sim.arm_damping_ratio, 1.0,
        "the closed form below is the critically damped one"
    );
    for j in 0..6 {
        let omega = 2.0 * std::f64::consts::PI * cfg.sim.arm_bandwidth_hz[j];
        let (rise_s, overshoot) = step_response(&cfg, j, 0.005);
        let rise_err = rise_s * omega / expected_rise - 1.0;
        println!(
            "J{}: rise {:.2} ms (closed form {:.2} ms, {:+.2} %), overshoot {:.2} %",
            j + 1,
            rise_s * 1e3,
            expected_rise / omega * 1e3,
            rise_err * 100.0,
            overshoot * 100.0
        );
        // Measured +13.2, +17.6, +15.2, +4.0, +11.9, +2.2 % (overshoot at most 0.8 %): the
        // wrist (J4, J6) within 4 % of the single-joint closed form, the others slower as the
        // joints are coupled through the arm's inertia (the six servos at once on the fixed
        // arm's mass matrix predict +0, +6.7, +9.8, +3.9, +8.7, +3.9 %) and the floating,
        // balancing base reacts. Regression bounds: 25 % and 8 %; overshoot 3 %.
        let bound = if j == 3 || j == 5 { 0.08 } else { 0.25 };
        assert!(
            rise_err > -0.03 && rise_err < bound,
            "J{}: rise {rise_s} s",
            j + 1
        );
        assert!(overshoot < 0.03, "J{}: overshoot {overshoot}", j + 1);
    }
}

/// The servo law alone: the torso fixed, every other joint held by a stiff implicit spring at
/// its angle, one joint stepping under its servo (the simulator's own, with its model's inertia
/// and gravity).
fn locked_step_response(j: usize, step_rad: f64) -> (f64, f64) {
    use rapier3d::prelude::RigidBodyType;
    use sim_svc::onboard::arm_joint_load;
    use sim_svc::sensors::Measurement;
    use sim_svc::world::{apply_joint_torque, World};

    let cfg = Config::default();
    let servo = *Simulator::new(&cfg, BUILTIN_URDF)
        .expect("builds")
        .onboard()
        .servos()
        .get(j)
        .expect("six servos");
    let mut world = World::build(&cfg, BUILTIN_URDF).expect("builds");
    let model = world.model.clone();
    // The standing posture's leg and arm angles, the torso 1 m up and held there.
    let mut angles: Vec<(usize, f64)> = model
        .legs
        .iter()
        .flat_map(|l| [(l.hip.link_id, 0.6), (l.knee.link_id, -1.2)])
        .collect();
    let home = [0.0, 1.2, -1.2, 0.0, 0.0, 0.0];
    angles.extend(model.arm.iter().zip(home).map(|(a, q)| (a.link_id, q)));
    world.physics.remove_collider(model.ground_collider);
    if let Some(rb) = world.physics.bodies.get_mut(model.floating_base) {
        rb.set_body_type(RigidBodyType::Fixed, true);
    }
    world
        .set_posture(rapier3d::glamx::DVec3::new(0.0, 0.0, 1.0), &angles)
        .expect("placed");
    let others: Vec<usize> = model
        .legs
        .iter()
        .flat_map(|l| [&l.abduction, &l.hip, &l.knee, &l.wheel])
        .chain(
            model
                .arm
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != j)
                .map(|(_, a)| a),
        )
        .map(|joint| joint.link_id)
        .collect();
    if let Some(mb) = world
        .physics
        .multibody_joints
        .get_multibody_mut(model.multibody)
    {
        for &id in &others {
            if let Some(link) = mb.link_mut(id) {
                let rest = link.joint.coords()[3];
                link.joint.set_spring(3, 1e6, rest);
            }
        }
        // The fingers slide (their coordinate is the joint frame's linear x): locked too.
        for f in &model.fingers {
            if let Some(link) = mb.link_mut(f.link_id) {
                let rest = link.joint.coords()[0];
                link.joint.set_spring(0, 1e6, rest);
            }
        }
    }
    let mut meas = Measurement::new(&model);
    meas.read(&world);
    let start = meas.arm_q_rad[j];
    let reference = JointRef {
        q_rad: start + step_rad,
        ..JointRef::default()
    };
    let dt = cfg.timing.dt_s;
    let mut y = Vec::new();
    for _ in 0..400 {
        let (inertia, gravity) = arm_joint_load(&model, &meas, j);
        let tau = servo.torque(
            &reference,
            meas.arm_q_rad[j],
            meas.arm_qd_radps[j],
            inertia,
            gravity,
        );
        world.clear_forces();
        apply_joint_torque(&mut world.physics.bodies, &model, &model.arm[j], tau);
        world.physics.step();
        meas.read(&world);
        y.push((meas.arm_q_rad[j] - start) / step_rad);
    }
    rise_and_overshoot(&y, dt)
}

#[test]
fn the_servo_law_alone_steps_like_its_closed_form() {
    let cfg = Config::default();
    let expected_rise = critically_damped_rise();
    for j in 0..6 {
        let omega = 2.0 * std::f64::consts::PI * cfg.sim.arm_bandwidth_hz[j];
        let (rise_s, overshoot) = locked_step_response(j, 0.005);
        let rise_err = rise_s * omega / expected_rise - 1.0;
        println!(
            "J{} alone: rise {:.2} ms ({:+.2} %), overshoot {:.2} %",
            j + 1,
            rise_s * 1e3,
            rise_err * 100.0,
            overshoot * 100.0
        );
        assert!(rise_err.abs() < 0.03, "J{}: rise {rise_s} s", j + 1);
        assert!(overshoot < 0.03, "J{}: overshoot {overshoot}", j + 1);
    }
}
