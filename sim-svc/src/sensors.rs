//! What the robot measures: body states read from Rapier (in `f64`), joint encoders, IMU and
//! contacts, and their assembly into [`RobotState`].
//!
//! The onboard controllers use the same measurements a real robot's estimator would provide
//! (torso attitude and rates from the IMU, joint angles from the encoders, link poses from the
//! kinematics); here they are exact, read from the simulated bodies.

use rapier3d::glamx::{DMat3, DQuat, DVec3, EulerRot};
use rapier3d::prelude::*;
use shared_types::msg::{robot_flags, ArmContact, RobotState};
use shared_types::{N_ARM, N_FINGER, N_LEG};

use crate::world::{free_coordinate, link_velocity, SimRobot, World};

/// Gravity of the world, m/s² (Z up).
pub const GRAVITY: DVec3 = DVec3::new(0.0, 0.0, -9.81);

/// One body's state in the world frame.
#[derive(Debug, Clone, Copy, Default)]
pub struct BodyState {
    /// Body frame origin, m.
    pub origin: DVec3,
    pub rotation: DQuat,
    /// Centre of mass, m.
    pub com: DVec3,
    /// Centre-of-mass velocity, m/s.
    pub velocity: DVec3,
    pub angular_velocity: DVec3,
    /// Inertia about the centre of mass, world frame, kg m².
    pub inertia: DMat3,
}

/// Everything measured in one step.
#[derive(Debug, Clone)]
pub struct Measurement {
    /// Per body of [`SimRobot::bodies`], same order. Sized once.
    pub bodies: Vec<BodyState>,
    pub leg_q_rad: [f64; N_LEG],
    pub leg_qd_radps: [f64; N_LEG],
    pub arm_q_rad: [f64; N_ARM],
    pub arm_qd_radps: [f64; N_ARM],
    /// The gripper's fingers' travel (`GRIPPER_JOINTS` order), m, and rate, m/s.
    pub finger_q_m: [f64; N_FINGER],
    pub finger_qd_mps: [f64; N_FINGER],
    /// Torso roll, pitch, yaw (Z-Y-X), rad.
    pub torso_rpy_rad: [f64; 3],
    /// Torso angular velocity in the torso frame (gyro), rad/s.
    pub gyro_radps: DVec3,
    /// Torso origin velocity, world, m/s.
    pub torso_velocity: DVec3,
    /// Whole-body centre of mass and its velocity, world.
    pub com: DVec3,
    pub com_velocity: DVec3,
    /// Left, right wheel contact with the ground.
    pub wheel_contact: [bool; 2],
    /// The torso box touches the ground.
    pub torso_contact: bool,
    /// The first arm link found touching the robot or the ground.
    pub arm_contact: Option<ArmContact>,
}

impl Measurement {
    /// A measurement buffer for `model` (the only allocation; later reads reuse it).
    pub fn new(model: &SimRobot) -> Self {
        Self {
            bodies: vec![BodyState::default(); model.bodies.len()],
            leg_q_rad: [0.0; N_LEG],
            leg_qd_radps: [0.0; N_LEG],
            arm_q_rad: [0.0; N_ARM],
            arm_qd_radps: [0.0; N_ARM],
            finger_q_m: [0.0; N_FINGER],
            finger_qd_mps: [0.0; N_FINGER],
            torso_rpy_rad: [0.0; 3],
            gyro_radps: DVec3::ZERO,
            torso_velocity: DVec3::ZERO,
            com: DVec3::ZERO,
            com_velocity: DVec3::ZERO,
            wheel_contact: [false; 2],
            torso_contact: false,
            arm_contact: None,
        }
    }

    /// Reads the world into `self` without allocating.
    pub fn read(&mut self, world: &World) {
        let model = &world.model;
        let phys = &world.physics;
        let mut mass_com = DVec3::ZERO;
        let mut momentum = DVec3::ZERO;
        let mb = phys.multibody_joints.get_multibody(model.multibody);
        for (state, body) in self.bodies.iter_mut().zip(&model.bodies) {
            let Some(rb) = phys.bodies.get(body.handle) else {
                continue;
            };
            let pose = rb.position();
            let rotation = pose.rotation.as_dquat();
            let r = DMat3::from_quat(rotation);
            // The velocities of the step just taken (the rigid bodies' own lag one step).
            let (velocity, angular_velocity) = match mb {
                Some(mb) => link_velocity(mb, body.link_id),
                None => (rb.linvel().as_dvec3(), rb.angvel().as_dvec3()),
            };
            *state = BodyState {
                origin: pose.translation.as_dvec3(),
                rotation,
                com: rb.center_of_mass().as_dvec3(),
                velocity,
                angular_velocity,
                inertia: r * body.inertia_local * r.transpose(),
            };
            mass_com += state.com * body.mass_kg;
            momentum += state.velocity * body.mass_kg;
        }
        self.com = mass_com / model.total_mass_kg;
        self.com_velocity = momentum / model.total_mass_kg;

        let torso = self.bodies[model.torso];
        let (yaw, pitch, roll) = torso.rotation.to_euler(EulerRot::ZYX);
        self.torso_rpy_rad = [roll, pitch, yaw];
        self.gyro_radps = torso.rotation.inverse() * torso.angular_velocity;
        self.torso_velocity =
            torso.velocity + torso.angular_velocity.cross(torso.origin - torso.com);

        if let Some(mb) = phys.multibody_joints.get_multibody(model.multibody) {
            let v = mb.generalized_velocity();
            let read = |link_id: usize| -> (f64, f64) {
                mb.link(link_id)
                    .map(|l| {
                        let dof = l.assembly_id();
                        let qd = if dof < v.len() { v[dof] } else { 0.0 };
                        (free_coordinate(l.joint()), f64::from(qd))
                    })
                    .unwrap_or((0.0, 0.0))
            };
            for (side, leg) in model.legs.iter().enumerate() {
                for (k, j) in [&leg.abduction, &leg.hip, &leg.knee, &leg.wheel]
                    .into_iter()
                    .enumerate()
                {
                    let (q, qd) = read(j.link_id);
                    self.leg_q_rad[side * 4 + k] = q;
                    self.leg_qd_radps[side * 4 + k] = qd;
                }
            }
            for (i, j) in model.arm.iter().enumerate() {
                let (q, qd) = read(j.link_id);
                self.arm_q_rad[i] = q;
                self.arm_qd_radps[i] = qd;
            }
            for (i, f) in model.fingers.iter().enumerate() {
                let (q, qd) = read(f.link_id);
                self.finger_q_m[i] = q;
                self.finger_qd_mps[i] = qd;
            }
        }

        let touching = |a: ColliderHandle, b: ColliderHandle| {
            phys.narrow_phase
                .contact_pair(a, b)
                .is_some_and(|p| p.has_any_active_contact())
        };
        for side in 0..2 {
            self.wheel_contact[side] = touching(model.ground_collider, model.wheel_colliders[side]);
        }
        self.torso_contact = touching(model.ground_collider, model.torso_collider);
        self.arm_contact = model.arm_contacts.first_contact(phys);
    }

    /// Tool centre point in the world, m.
    pub fn tcp_position(&self, model: &SimRobot) -> DVec3 {
        let b = &self.bodies[model.tcp_body];
        b.origin + b.rotation * model.tcp_offset
    }

    /// The tool frame's orientation in the world.
    pub fn tcp_rotation(&self, model: &SimRobot) -> DQuat {
        self.bodies[model.tcp_body].rotation * model.tcp_rotation
    }
}

/// Fills the measurements and the physics flags of `out` (not the header, not the command
/// counters: [`robot_side::Supervisor::fill`] writes those).
pub fn fill_state(
    out: &mut RobotState,
    m: &Measurement,
    model: &SimRobot,
    time_s: f64,
    specific_force: DVec3,
    fallen: bool,
) {
    let torso = &m.bodies[model.torso];
    out.time_s = time_s;
    out.leg_q_rad = m.leg_q_rad;
    out.leg_qd_radps = m.leg_qd_radps;
    out.arm_q_rad = m.arm_q_rad;
    out.arm_qd_radps = m.arm_qd_radps;
    out.torso_position_m = torso.origin.to_array();
    out.torso_rpy_rad = m.torso_rpy_rad;
    out.torso_velocity_mps = m.torso_velocity.to_array();
    out.torso_angular_velocity_radps = torso.angular_velocity.to_array();
    out.imu_angular_velocity_radps = m.gyro_radps.to_array();
    out.imu_linear_acceleration_mps2 = specific_force.to_array();
    out.tcp_position_m = m.tcp_position(model).to_array();
    out.tcp_orientation_xyzw = m.tcp_rotation(model).to_array();
    let mut flags = 0;
    if fallen {
        flags |= robot_flags::FALLEN;
    }
    if m.wheel_contact[0] {
        flags |= robot_flags::LEFT_WHEEL_CONTACT;
    }
    if m.wheel_contact[1] {
        flags |= robot_flags::RIGHT_WHEEL_CONTACT;
    }
    out.arm_contact = 0;
    if let Some(wire) = m.arm_contact.and_then(ArmContact::to_wire) {
        flags |= robot_flags::ARM_CONTACT;
        out.arm_contact = wire;
    }
    out.flags = flags;
}
