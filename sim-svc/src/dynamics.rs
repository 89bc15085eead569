//! The simulator's rigid-body dynamics at one state, as Rapier computes them: the generalized
//! mass matrix, the bias forces and the accelerations of one step. The hook for checking the
//! simulated robot against an independent rigid-body engine, and a tool to debug a model.
//!
//! The probe is the simulator's own world (the same URDF loading, the same joint damping and
//! integration parameters) with the ground removed and no onboard control: gravity on, the
//! given joint torques applied, nothing else.
//!
//! # Coordinates
//!
//! The generalized velocity `ν` has `6 + n` entries, the floating base's first:
//!
//! * `ν[0..3]`: the linear velocity of the torso's origin, world frame (the multibody's root is
//!   a massless frame there, [`crate::world::with_floating_base`]),
//! * `ν[3..6]`: the torso's angular velocity, world frame,
//! * then one rate per actuated joint, in [`Probe::joint_names`] order (the URDF's): the
//!   legs', the arm's (rad/s) and the gripper's fingers' (m/s; a finger's "torque" is the force
//!   along its travel, N).
//!
//! # What one step does
//!
//! Rapier integrates the joint damping `D` implicitly and, with velocity, linearises the
//! gyroscopic and Coriolis terms over the step. The acceleration of one step of `dt` then obeys
//!
//! ```text
//! M(q) qdd + b + D (ν + dt qdd) = τ
//! ```
//!
//! where `M` is the mass matrix Rapier factorises (without the damping's `dt D` diagonal), and
//! `b` the bias this step implies: gravity and velocity products `C(q, ν) ν`, exact at zero
//! velocity and within O(dt) of the continuous ones otherwise.

use rapier3d::glamx::{DQuat, DVec3, EulerRot};
use rapier3d::prelude::*;
use shared_types::config::Config;

use crate::error::SimError;
use crate::gripper::FingerMotor;
use crate::world::{
    apply_finger_force, apply_joint_torque, drive_finger, free_coordinate, Finger, JointInfo,
    SimRobot, World,
};

/// The floating base's degrees of freedom.
pub const BASE_DOFS: usize = 6;

/// Stiffness of the drive that holds the fingers in a [`Probe::motion`], N/m.
pub const FINGER_LOCK_NPM: f64 = 1e5;

/// Why a state could not be evaluated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StateError {
    /// A vector has the wrong length.
    #[error("{field} has {got} values, the robot has {expected}")]
    Length {
        field: &'static str,
        got: usize,
        expected: usize,
    },
    /// A value is NaN or infinite.
    #[error("{field}[{index}] is not finite")]
    NotFinite { field: &'static str, index: usize },
    /// A joint coordinate is outside the joint's range: its limit would act on the step.
    #[error("q of joint `{joint}` ({q}) is outside its range [{lower}, {upper}]")]
    OutOfRange {
        joint: String,
        /// rad, or m for a finger.
        q: f64,
        lower: f64,
        upper: f64,
    },
}

/// An actuated joint of the probe: a revolute one (driven by a torque) or a finger (by a
/// force along its travel).
#[derive(Debug, Clone)]
enum ProbeJoint {
    Revolute(JointInfo),
    Finger(Finger),
}

impl ProbeJoint {
    fn name(&self) -> &str {
        match self {
            Self::Revolute(j) => &j.name,
            Self::Finger(f) => &f.name,
        }
    }

    fn link_id(&self) -> usize {
        match self {
            Self::Revolute(j) => j.link_id,
            Self::Finger(f) => f.link_id,
        }
    }

    /// rad, or m for a finger.
    fn range(&self) -> (f64, f64) {
        match self {
            Self::Revolute(j) => (j.lower_rad, j.upper_rad),
            Self::Finger(f) => (f.lower_m, f.upper_m),
        }
    }

    fn apply(&self, bodies: &mut RigidBodySet, model: &SimRobot, effort: f64) {
        match self {
            Self::Revolute(j) => apply_joint_torque(bodies, model, j, effort),
            Self::Finger(f) => apply_finger_force(bodies, model, f, effort),
        }
    }
}

/// A state of the robot: the torso's pose and velocity, the joints' angles, rates and torques.
#[derive(Debug, Clone, PartialEq)]
pub struct ProbeState {
    /// The torso link's origin, world, m.
    pub base_position_m: [f64; 3],
    /// The torso's orientation as URDF roll, pitch, yaw (fixed axes x, y, z), rad.
    pub base_rpy_rad: [f64; 3],
    /// The base's generalized velocity (see the module's coordinates), m/s and rad/s.
    pub base_velocity: [f64; BASE_DOFS],
    /// Joint angles in [`Probe::joint_names`] order, rad (a finger's travel, m).
    pub q_rad: Vec<f64>,
    /// Joint rates, rad/s (a finger's, m/s).
    pub qd_radps: Vec<f64>,
    /// Applied joint torques, N m (a finger's force, N).
    pub tau_nm: Vec<f64>,
}

/// The dynamics at one state (all vectors `6 + n`, the base's first).
#[derive(Debug, Clone, PartialEq)]
pub struct Dynamics {
    /// The step the accelerations were taken over, s.
    pub dt_s: f64,
    /// `M(q)`, row-major, `(6 + n)²` values.
    pub mass_matrix: Vec<f64>,
    /// The bias forces `b` (see the module's equation).
    pub bias: Vec<f64>,
    /// The generalized accelerations of one step, `(ν⁺ - ν) / dt`.
    pub qdd: Vec<f64>,
    /// The viscous damping per degree of freedom, N m s/rad (0 on the base).
    pub damping: Vec<f64>,
    /// The whole robot's mass, kg.
    pub mass_kg: f64,
    /// The whole robot's centre of mass, world, m.
    pub com_m: [f64; 3],
    /// The rate of change of its velocity over the step, m/s².
    pub com_acceleration_mps2: [f64; 3],
}

impl Dynamics {
    /// The number of generalized velocities, `6 + n`.
    pub fn ndofs(&self) -> usize {
        self.qdd.len()
    }

    /// `M[row][col]`.
    pub fn mass(&self, row: usize, col: usize) -> f64 {
        self.mass_matrix[row * self.ndofs() + col]
    }
}

/// One step of a passive motion.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionSample {
    /// Time since the start, s.
    pub t_s: f64,
    /// Joint angles, [`Probe::joint_names`] order, rad (a finger's travel, m).
    pub q_rad: Vec<f64>,
    /// Joint rates, rad/s (a finger's, m/s).
    pub qd_radps: Vec<f64>,
    /// Kinetic energy of every body (translation of its centre of mass and rotation), J.
    pub kinetic_j: f64,
    /// Potential energy in gravity, zero at z = 0, J.
    pub potential_j: f64,
    /// The whole robot's centre of mass, world, m.
    pub com_m: [f64; 3],
}

/// The simulator's world set up for evaluating states.
pub struct Probe {
    world: World,
    /// The actuated joints, URDF order.
    joints: Vec<ProbeJoint>,
    names: Vec<String>,
    /// Each joint's index into the multibody's generalized velocity.
    dof: Vec<usize>,
    dt_s: f64,
}

impl Probe {
    /// The simulator's world for `urdf_text` and `cfg` without its ground, stepping `dt_s`
    /// (the configuration's `timing.dt_s` when `None`).
    pub fn new(cfg: &Config, urdf_text: &str, dt_s: Option<f64>) -> Result<Self, SimError> {
        let mut world = World::build(cfg, urdf_text)?;
        let dt_s = dt_s.unwrap_or(cfg.timing.dt_s);
        if !(dt_s.is_finite() && dt_s > 0.0) {
            return Err(SimError::Config {
                key: "dt_s",
                reason: format!("the step must be positive, got {dt_s}"),
            });
        }
        world.physics.integration_parameters.dt = dt_s as Real;
        world.physics.remove_collider(world.model.ground_collider);
        // The bodies' mass properties come from the URDF through their colliders; Rapier
        // gathers them at the first step, the mass matrix needs them before.
        let PhysicsWorld {
            bodies, colliders, ..
        } = &mut world.physics;
        for b in &world.model.bodies {
            if let Some(rb) = bodies.get_mut(b.handle) {
                rb.recompute_mass_properties_from_colliders(colliders);
            }
        }

        let model = &world.model;
        let joints: Vec<ProbeJoint> = model
            .legs
            .iter()
            .flat_map(|l| [&l.abduction, &l.hip, &l.knee, &l.wheel])
            .chain(&model.arm)
            .map(|j| ProbeJoint::Revolute(j.clone()))
            .chain(model.fingers.iter().map(|f| ProbeJoint::Finger(f.clone())))
            .collect();
        let mb = world
            .physics
            .multibody_joints
            .get_multibody(model.multibody)
            .ok_or_else(|| SimError::Model("multibody missing".into()))?;
        let dof = joints
            .iter()
            .map(|j| {
                mb.link(j.link_id())
                    .map(|l| l.assembly_id())
                    .ok_or_else(|| SimError::Model("joint link missing".into()))
            })
            .collect::<Result<Vec<_>, _>>()?;
        if mb.ndofs() != BASE_DOFS + joints.len() {
            return Err(SimError::Model(format!(
                "the multibody has {} degrees of freedom, expected a free base and {} joints",
                mb.ndofs(),
                joints.len()
            )));
        }
        let names = joints.iter().map(|j| j.name().to_owned()).collect();
        Ok(Self {
            world,
            joints,
            names,
            dof,
            dt_s,
        })
    }

    /// The actuated joints, URDF order: the order of every per-joint vector.
    pub fn joint_names(&self) -> &[String] {
        &self.names
    }

    /// The step of [`Self::evaluate`], s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }

    fn check(&self, state: &ProbeState) -> Result<(), StateError> {
        let n = self.joints.len();
        for (field, v) in [
            ("q", &state.q_rad),
            ("qd", &state.qd_radps),
            ("tau", &state.tau_nm),
        ] {
            if v.len() != n {
                return Err(StateError::Length {
                    field,
                    got: v.len(),
                    expected: n,
                });
            }
        }
        let finite = |field: &'static str, v: &[f64]| match v.iter().position(|x| !x.is_finite()) {
            Some(index) => Err(StateError::NotFinite { field, index }),
            None => Ok(()),
        };
        finite("base_position_m", &state.base_position_m)?;
        finite("base_rpy_rad", &state.base_rpy_rad)?;
        finite("base_velocity", &state.base_velocity)?;
        finite("q", &state.q_rad)?;
        finite("qd", &state.qd_radps)?;
        finite("tau", &state.tau_nm)?;
        for (j, &q) in self.joints.iter().zip(&state.q_rad) {
            let (lower, upper) = j.range();
            if !(lower..=upper).contains(&q) {
                return Err(StateError::OutOfRange {
                    joint: j.name().to_owned(),
                    q,
                    lower,
                    upper,
                });
            }
        }
        Ok(())
    }

    /// The mass matrix, bias and one step's accelerations at `state`.
    pub fn evaluate(&mut self, state: &ProbeState) -> Result<Dynamics, StateError> {
        self.check(state)?;
        self.set_state(state, true);
        let ndofs = BASE_DOFS + self.joints.len();
        let mut nu = vec![0.0; ndofs];
        nu[..BASE_DOFS].copy_from_slice(&state.base_velocity);
        for (&d, &qd) in self.dof.iter().zip(&state.qd_radps) {
            nu[d] = qd;
        }

        let World { physics, model, .. } = &mut self.world;
        let mut mass_matrix = vec![0.0; ndofs * ndofs];
        let mut damping = vec![0.0; ndofs];
        let com_velocity_before;
        if let Some(mb) = physics.multibody_joints.get_multibody_mut(model.multibody) {
            // `dof_inverse_inertia` assembles `M` (plus the armature, zero here) at `dt = 0`:
            // the matrix Rapier factorises, without the damping diagonal.
            mb.dof_inverse_inertia(&physics.bodies);
            let lu = mb.inv_augmented_mass();
            let mut m = lu.l() * lu.u();
            lu.p().inv_permute_rows(&mut m);
            for r in 0..ndofs {
                for c in 0..ndofs {
                    mass_matrix[r * ndofs + c] = f64::from(m[(r, c)]);
                }
            }
            for (d, &x) in damping.iter_mut().zip(mb.damping().iter()) {
                *d = f64::from(x);
            }
            com_velocity_before = com_velocity(mb, model, &physics.bodies);
        } else {
            com_velocity_before = DVec3::ZERO;
        }

        // The centre of mass of the state, before the step moves it.
        let com = self.com_m();
        self.step_with_torques(&state.tau_nm);

        let World { physics, model, .. } = &self.world;
        let mut qdd = vec![0.0; ndofs];
        let mut com_velocity_after = DVec3::ZERO;
        if let Some(mb) = physics.multibody_joints.get_multibody(model.multibody) {
            for ((a, &v1), &v0) in qdd
                .iter_mut()
                .zip(mb.generalized_velocity().iter())
                .zip(&nu)
            {
                *a = (f64::from(v1) - v0) / self.dt_s;
            }
            com_velocity_after = com_velocity(mb, model, &physics.bodies);
        }

        // b = τ - M qdd - D (ν + dt qdd)
        let mut tau = vec![0.0; ndofs];
        for (&d, &t) in self.dof.iter().zip(&state.tau_nm) {
            tau[d] = t;
        }
        let bias: Vec<f64> = (0..ndofs)
            .map(|r| {
                let m_qdd: f64 = (0..ndofs)
                    .map(|c| mass_matrix[r * ndofs + c] * qdd[c])
                    .sum();
                tau[r] - m_qdd - damping[r] * (nu[r] + self.dt_s * qdd[r])
            })
            .collect();

        // Per-joint vectors in the caller's (URDF) order; the base keeps its 6 first.
        let order: Vec<usize> = (0..BASE_DOFS).chain(self.dof.iter().copied()).collect();
        let permute = |v: &[f64]| -> Vec<f64> { order.iter().map(|&i| v[i]).collect() };
        let mut m_out = vec![0.0; ndofs * ndofs];
        for (r, &ir) in order.iter().enumerate() {
            for (c, &ic) in order.iter().enumerate() {
                m_out[r * ndofs + c] = mass_matrix[ir * ndofs + ic];
            }
        }
        Ok(Dynamics {
            dt_s: self.dt_s,
            mass_matrix: m_out,
            bias: permute(&bias),
            qdd: permute(&qdd),
            damping: permute(&damping),
            mass_kg: self.world.model.total_mass_kg,
            com_m: com.to_array(),
            com_acceleration_mps2: ((com_velocity_after - com_velocity_before) / self.dt_s)
                .to_array(),
        })
    }

    /// The robot's passive motion from `state` for `duration_s`: the simulator's steps with the
    /// given constant joint torques and no control, one sample per step (the first at the start).
    /// With `fixed_base` the torso is held where `state` puts it (`base_velocity` ignored).
    /// With `hold_fingers` the gripper's fingers are held at their start by a rigid drive (an
    /// implicit joint motor of [`FINGER_LOCK_NPM`], unbounded) instead of their torques: a
    /// finger is 25 g on a frictionless slide, and a swinging wrist otherwise throws it to its
    /// stops within a fraction of a second.
    pub fn motion(
        &mut self,
        state: &ProbeState,
        duration_s: f64,
        fixed_base: bool,
        hold_fingers: bool,
    ) -> Result<Vec<MotionSample>, StateError> {
        self.check(state)?;
        let root = self.world.model.floating_base;
        let body_type = if fixed_base {
            RigidBodyType::Fixed
        } else {
            RigidBodyType::Dynamic
        };
        self.set_base_type(root, body_type);
        let result = self.run_motion(state, duration_s, fixed_base, hold_fingers);
        self.set_base_type(root, RigidBodyType::Dynamic);
        Ok(result)
    }

    /// Makes the multibody's root (fixed to the torso) fixed or dynamic; Rapier then gives it
    /// a fixed or a free root joint.
    fn set_base_type(&mut self, root: RigidBodyHandle, body_type: RigidBodyType) {
        let PhysicsWorld {
            bodies,
            multibody_joints,
            ..
        } = &mut self.world.physics;
        if let Some(rb) = bodies.get_mut(root) {
            rb.set_body_type(body_type, true);
        }
        if let Some(mb) = multibody_joints.get_multibody_mut(self.world.model.multibody) {
            mb.forward_kinematics(bodies, true);
        }
    }

    fn run_motion(
        &mut self,
        state: &ProbeState,
        duration_s: f64,
        fixed_base: bool,
        hold_fingers: bool,
    ) -> Vec<MotionSample> {
        self.set_state(state, !fixed_base);
        let mut tau_nm = state.tau_nm.clone();
        for ((j, &q), tau) in self.joints.iter().zip(&state.q_rad).zip(&mut tau_nm) {
            let ProbeJoint::Finger(f) = j else {
                continue;
            };
            let World { physics, model, .. } = &mut self.world;
            let Some(mb) = physics.multibody_joints.get_multibody_mut(model.multibody) else {
                continue;
            };
            let mass_kg = model.bodies[f.child].mass_kg;
            let lock = if hold_fingers {
                *tau = 0.0;
                FingerMotor {
                    target_m: q,
                    velocity_mps: 0.0,
                    stiffness_npm: FINGER_LOCK_NPM,
                    damping_nspm: 2.0 * (FINGER_LOCK_NPM * mass_kg).sqrt(),
                    force_max_n: f64::from(Real::MAX),
                }
            } else {
                FingerMotor {
                    target_m: q,
                    velocity_mps: 0.0,
                    stiffness_npm: 0.0,
                    damping_nspm: 0.0,
                    force_max_n: 0.0,
                }
            };
            drive_finger(mb, f, &lock);
        }
        let steps = (duration_s / self.dt_s).round().max(0.0) as usize;
        let mut samples = Vec::with_capacity(steps + 1);
        samples.push(self.sample(0.0));
        for k in 1..=steps {
            self.step_with_torques(&tau_nm);
            samples.push(self.sample(k as f64 * self.dt_s));
        }
        samples
    }

    /// One simulator step with the joint torques `tau_nm` (in [`Self::joint_names`] order) and
    /// no other applied force: the world carries none over from a previous evaluation.
    fn step_with_torques(&mut self, tau_nm: &[f64]) {
        self.world.clear_forces();
        let World { physics, model, .. } = &mut self.world;
        for (j, &tau) in self.joints.iter().zip(tau_nm) {
            j.apply(&mut physics.bodies, model, tau);
        }
        physics.step();
    }

    /// Places the robot at `state` and sets its generalized velocity (the base's too when it
    /// is free).
    fn set_state(&mut self, state: &ProbeState, free_base: bool) {
        let [roll, pitch, yaw] = state.base_rpy_rad;
        let rotation = DQuat::from_euler(EulerRot::ZYX, yaw, pitch, roll);
        let angles: Vec<(usize, f64)> = self
            .joints
            .iter()
            .zip(&state.q_rad)
            .map(|(j, &q)| (j.link_id(), q))
            .collect();
        // `place` only fails on a missing multibody, which `new` has ruled out.
        let placed = self
            .world
            .place(DVec3::from_array(state.base_position_m), rotation, &angles);
        debug_assert!(placed.is_ok());
        let World { physics, model, .. } = &mut self.world;
        if let Some(mb) = physics.multibody_joints.get_multibody_mut(model.multibody) {
            let dofs: Vec<usize> = self
                .joints
                .iter()
                .filter_map(|j| mb.link(j.link_id()).map(|l| l.assembly_id()))
                .collect();
            let mut v = mb.generalized_velocity_mut();
            if free_base {
                for (x, &b) in v.iter_mut().zip(&state.base_velocity) {
                    *x = b as Real;
                }
            }
            for (&d, &qd) in dofs.iter().zip(&state.qd_radps) {
                v[d] = qd as Real;
            }
        }
    }

    fn sample(&self, t_s: f64) -> MotionSample {
        let physics = &self.world.physics;
        let model = &self.world.model;
        let mut q_rad = Vec::with_capacity(self.joints.len());
        let mut qd_radps = Vec::with_capacity(self.joints.len());
        if let Some(mb) = physics.multibody_joints.get_multibody(model.multibody) {
            for j in &self.joints {
                if let Some(link) = mb.link(j.link_id()) {
                    q_rad.push(free_coordinate(link.joint()));
                    qd_radps.push(f64::from(mb.generalized_velocity()[link.assembly_id()]));
                }
            }
        }
        let g = -f64::from(physics.gravity.z);
        let (mut kinetic_j, mut potential_j) = (0.0, 0.0);
        if let Some(mb) = physics.multibody_joints.get_multibody(model.multibody) {
            for_each_body_velocity(mb, model, &physics.bodies, |b, rb, v, w| {
                let r = rapier3d::glamx::DMat3::from_quat(rb.position().rotation.as_dquat());
                let inertia = r * b.inertia_local * r.transpose();
                kinetic_j += 0.5 * b.mass_kg * v.length_squared() + 0.5 * w.dot(inertia * w);
                potential_j += b.mass_kg * g * rb.center_of_mass().as_dvec3().z;
            });
        }
        MotionSample {
            t_s,
            q_rad,
            qd_radps,
            kinetic_j,
            potential_j,
            com_m: self.com_m().to_array(),
        }
    }

    /// The whole robot's centre of mass as placed now, world, m.
    fn com_m(&self) -> DVec3 {
        let model = &self.world.model;
        let sum: DVec3 = model
            .bodies
            .iter()
            .filter_map(|b| {
                let rb = self.world.physics.bodies.get(b.handle)?;
                Some(rb.center_of_mass().as_dvec3() * b.mass_kg)
            })
            .sum();
        sum / model.total_mass_kg
    }
}

/// Calls `f` with each body, its Rapier body, and its centre-of-mass velocity and angular
/// velocity (world) from the multibody's generalized velocity ([`crate::world::link_velocity`]):
/// the velocity of the state just set, before any step, or of the step just taken.
fn for_each_body_velocity(
    mb: &Multibody,
    model: &crate::world::SimRobot,
    bodies: &RigidBodySet,
    mut f: impl FnMut(&crate::world::Body, &RigidBody, DVec3, DVec3),
) {
    for b in &model.bodies {
        let Some(rb) = bodies.get(b.handle) else {
            continue;
        };
        let (v, w) = crate::world::link_velocity(mb, b.link_id);
        f(b, rb, v, w);
    }
}

/// The whole robot's centre-of-mass velocity, `Σ mᵢ vᵢ / m`.
fn com_velocity(mb: &Multibody, model: &crate::world::SimRobot, bodies: &RigidBodySet) -> DVec3 {
    let mut momentum = DVec3::ZERO;
    for_each_body_velocity(mb, model, bodies, |b, _, v, _| momentum += v * b.mass_kg);
    momentum / model.total_mass_kg
}
