//! The Rapier world: ground, gravity, and the robot built from the URDF with multibody
//! (reduced-coordinate) joints.
//!
//! Everything the onboard controllers need to know about the robot (which bodies are wheels,
//! legs or upper body, joint axes and ranges, leg link vectors, the tool point) is read here
//! from the URDF and the loaded Rapier bodies, the wheel radius from `tita_model` as everywhere;
//! nothing about the robot's geometry or masses is written in code.

use std::path::Path;

use rapier3d::glamx::{DMat3, DQuat, DVec3, EulerRot};
use rapier3d::prelude::*;
use rapier3d_urdf::urdf_rs::{self, JointType};
use rapier3d_urdf::{UrdfLoaderOptions, UrdfMultibodyOptions, UrdfRobot};
use shared_types::config::{Config, ObjectShape, SceneObject};
use shared_types::joints::{ARM_JOINTS, GRIPPER_JOINTS, LEG_JOINTS};
use tita_model::{TCP_LINK, TORSO_LINK};

use crate::contact::{BodyCollider, ContactWatch};
use crate::error::SimError;

/// The link the simulator adds as the multibody's root ([`with_floating_base`]).
pub const FLOATING_BASE_LINK: &str = "sim_floating_base";
/// Its mass, kg, and inertia, kg m²: negligible, but not zero (the loader drops empty links).
const FLOATING_BASE_MASS_KG: f64 = 1e-9;
const FLOATING_BASE_INERTIA_KGM2: f64 = 1e-12;

/// Half thickness of the ground box, m: thick, so the wheels can never tunnel through it.
const GROUND_HALF_THICKNESS_M: f32 = 0.5;
/// Half extent of the ground box in x and y, m.
const GROUND_HALF_EXTENT_M: f32 = 200.0;

/// What a body contributes to in the balance model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BodyGroup {
    /// A wheel: its centre is on the axle.
    Wheel,
    /// Thigh or shank: the "leg" of the pendulum between axle and hip.
    Leg,
    /// Everything the hips carry: torso, hip-abduction links, arm.
    Upper,
}

/// A rigid body of the robot and its constant mass properties.
#[derive(Debug, Clone)]
pub struct Body {
    pub handle: RigidBodyHandle,
    /// Its link in the robot's multibody.
    pub link_id: usize,
    pub name: String,
    pub mass_kg: f64,
    /// Inertia about the centre of mass, in the body frame, kg m².
    pub inertia_local: DMat3,
    pub group: BodyGroup,
}

/// An actuated revolute joint of the multibody.
#[derive(Debug, Clone)]
pub struct JointInfo {
    pub name: String,
    /// Index into [`SimRobot::bodies`] of the child and parent bodies.
    pub child: usize,
    pub parent: usize,
    /// Multibody link id of the child (to read the joint coordinate).
    pub link_id: usize,
    /// Joint axis in the child body frame (unit).
    pub axis_child: DVec3,
    /// Joint range, rad (infinite for continuous joints).
    pub lower_rad: f64,
    pub upper_rad: f64,
    /// URDF velocity limit, rad/s (infinite when the URDF gives none).
    pub velocity_limit_radps: f64,
}

/// A prismatic joint of the multibody: one of the gripper's fingers.
#[derive(Debug, Clone)]
pub struct Finger {
    pub name: String,
    /// Index into [`SimRobot::bodies`] of the finger and of the gripper it slides in.
    pub child: usize,
    pub parent: usize,
    /// Multibody link id of the finger (to read and drive the joint coordinate).
    pub link_id: usize,
    /// Direction of travel in the finger's body frame (unit): its opening direction.
    pub axis_child: DVec3,
    /// Travel, closed to open, m.
    pub lower_m: f64,
    pub upper_m: f64,
    /// URDF velocity limit, m/s.
    pub velocity_limit_mps: f64,
    /// URDF effort limit: the most force the drive pushes the finger with, N.
    pub force_limit_n: f64,
}

/// One TITA leg.
#[derive(Debug, Clone)]
pub struct Leg {
    pub abduction: JointInfo,
    pub hip: JointInfo,
    pub knee: JointInfo,
    pub wheel: JointInfo,
    /// Hip-pitch-to-knee vector in the thigh frame's x-z plane, m.
    pub thigh_xz: [f64; 2],
    /// Knee-to-axle vector in the shank frame's x-z plane, m.
    pub shank_xz: [f64; 2],
}

/// The robot as loaded into the world.
#[derive(Debug, Clone)]
pub struct SimRobot {
    pub bodies: Vec<Body>,
    /// Index of the torso in [`Self::bodies`].
    pub torso: usize,
    /// Left, right.
    pub legs: [Leg; 2],
    pub arm: [JointInfo; 6],
    /// For each arm joint, the bodies it moves (indices into [`Self::bodies`]).
    pub arm_subtree: [Vec<usize>; 6],
    /// The gripper's fingers, in `GRIPPER_JOINTS` order.
    pub fingers: [Finger; 2],
    pub wheel_radius_m: f64,
    /// The body carrying the tool point, and the tool frame (position, orientation) in that
    /// body's frame.
    pub tcp_body: usize,
    pub tcp_offset: DVec3,
    pub tcp_rotation: DQuat,
    pub multibody: MultibodyIndex,
    /// The multibody's root: a massless frame at the torso's origin ([`with_floating_base`]).
    pub floating_base: RigidBodyHandle,
    pub ground_collider: ColliderHandle,
    pub torso_collider: ColliderHandle,
    /// Left, right.
    pub wheel_colliders: [ColliderHandle; 2],
    /// The arm's colliders against the ground and the rest of the robot ([`ContactWatch`]).
    pub arm_contacts: ContactWatch,
    pub total_mass_kg: f64,
}

/// The physics world with the robot in it.
pub struct World {
    pub physics: PhysicsWorld,
    pub model: SimRobot,
    /// The scene's objects (`sim.objects`), in the configuration's order.
    pub objects: Vec<SceneBody>,
}

/// A scene object as inserted into the world.
#[derive(Debug, Clone)]
pub struct SceneBody {
    pub name: String,
    pub body: RigidBodyHandle,
}

fn vec3(v: &urdf_rs::Vec3) -> DVec3 {
    DVec3::new(v[0], v[1], v[2])
}

/// URDF `rpy` (fixed axes X, Y, Z) as a rotation.
fn rpy_rotation(rpy: &urdf_rs::Vec3) -> DQuat {
    DQuat::from_rotation_z(rpy[2]) * DQuat::from_rotation_y(rpy[1]) * DQuat::from_rotation_x(rpy[0])
}

impl World {
    /// Builds the world from `urdf_text` with the robot's torso at the origin, all joints at 0.
    /// [`World::set_posture`] then places it.
    pub fn build(cfg: &Config, urdf_text: &str) -> Result<Self, SimError> {
        let friction = cfg.sim.ground_friction as f32;
        let options = UrdfLoaderOptions {
            collider_blueprint: ColliderBuilder::default().density(0.0).friction(friction),
            rigid_body_blueprint: RigidBodyBuilder::dynamic().can_sleep(false),
            ..UrdfLoaderOptions::default()
        };
        let text = with_floating_base(urdf_text)?;
        let (urdf_robot, robot) = UrdfRobot::from_str(&text, options, Path::new("."))
            .map_err(|e| SimError::Urdf(e.to_string()))?;

        let link_names: Vec<String> = urdf_robot
            .links
            .iter()
            .map(|l| robot.links[l.urdf_link_index].name.clone())
            .collect();
        // Mass properties as written in the URDF (the loader gives them to the bodies as is):
        // the inertia tensor rotated from the `<inertial>` frame into the link frame.
        let masses: Vec<(f64, DMat3)> = urdf_robot
            .links
            .iter()
            .map(|l| {
                let inertial = &robot.links[l.urdf_link_index].inertial;
                let i = &inertial.inertia;
                let tensor = DMat3::from_cols_array(&[
                    i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
                ]);
                let r = DMat3::from_quat(rpy_rotation(&inertial.origin.rpy));
                (inertial.mass.value, r * tensor * r.transpose())
            })
            .collect();

        let mut physics = PhysicsWorld::new();
        physics.gravity = Vector::new(0.0, 0.0, -9.81);
        let ip = &mut physics.integration_parameters;
        ip.dt = cfg.timing.dt_s as f32;
        ip.num_solver_iterations = cfg.sim.solver_substeps;
        ip.num_internal_pgs_iterations = cfg.sim.solver_pgs_iterations;
        ip.friction_model = FrictionModel::Coulomb;
        // Rapier keeps a contact pair's points while the pair's relative pose drifts less than
        // 50 mm (`contact_recycling`, a speed-up for quasi-static scenes): a finger closing on
        // an object came to rest on points frozen when the pair began, 2.2 mm short of the
        // surface. A gripper's millimetres need every pair updated every step.
        ip.contact_recycling = false;

        let handles = urdf_robot.insert_using_multibody_joints(
            &mut physics.bodies,
            &mut physics.colliders,
            &mut physics.multibody_joints,
            UrdfMultibodyOptions::DISABLE_SELF_CONTACTS,
        );

        let ground_collider = insert_ground(&mut physics, friction);
        let objects = insert_objects(&mut physics, &cfg.sim.objects, friction);

        let find_link = |name: &str| -> Result<usize, SimError> {
            link_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| SimError::MissingLink(name.to_owned()))
        };
        let torso = find_link(TORSO_LINK)?;
        let torso_handle = handles.links[torso].body;
        let base_handle = handles.links[find_link(FLOATING_BASE_LINK)?].body;
        let multibody = physics
            .multibody_joints
            .rigid_body_link(torso_handle)
            .map(|l| l.multibody)
            .ok_or_else(|| SimError::Model("torso is not part of a multibody".into()))?;

        // Groups: wheels are the children of the leg_4 joints, legs the children of leg_2/leg_3.
        let child_of = |joint: &str| -> Option<&str> {
            robot
                .joints
                .iter()
                .find(|j| j.name == joint)
                .map(|j| j.child.link.as_str())
        };
        let mut group_of = vec![BodyGroup::Upper; link_names.len()];
        for (i, jname) in LEG_JOINTS.iter().enumerate() {
            if let Some(child) = child_of(jname) {
                if let Ok(b) = find_link(child) {
                    match i % 4 {
                        1 | 2 => group_of[b] = BodyGroup::Leg,
                        3 => group_of[b] = BodyGroup::Wheel,
                        _ => {}
                    }
                }
            }
        }
        let bodies: Vec<Body> = link_names
            .iter()
            .enumerate()
            .map(|(i, name)| {
                let handle = handles.links[i].body;
                let link_id = physics
                    .multibody_joints
                    .rigid_body_link(handle)
                    .filter(|l| l.multibody == multibody)
                    .map(|l| l.id)
                    .ok_or_else(|| {
                        SimError::Model(format!("link `{name}` is not part of the robot"))
                    })?;
                Ok(Body {
                    handle,
                    link_id,
                    name: name.clone(),
                    mass_kg: masses[i].0,
                    inertia_local: masses[i].1,
                    group: group_of[i],
                })
            })
            .collect::<Result<_, SimError>>()?;
        let total_mass_kg: f64 = bodies.iter().map(|b| b.mass_kg).sum();
        if !(total_mass_kg.is_finite() && total_mass_kg > 0.0) {
            return Err(SimError::Model("the robot has no mass".into()));
        }

        let mb = physics
            .multibody_joints
            .get_multibody(multibody)
            .ok_or_else(|| SimError::Model("multibody missing".into()))?;
        // A one-degree-of-freedom joint of the multibody: its URDF entry, child and parent
        // bodies, link id and unit axis.
        let joint_frame =
            |name: &str,
             kinds: &[JointType],
             expected: &'static str|
             -> Result<(&urdf_rs::Joint, usize, usize, usize, DVec3), SimError> {
                let bad = |reason| SimError::BadJoint {
                    name: name.to_owned(),
                    reason,
                };
                let j = robot
                    .joints
                    .iter()
                    .find(|j| j.name == name)
                    .ok_or_else(|| bad("missing"))?;
                if !kinds.contains(&j.joint_type) {
                    return Err(bad(expected));
                }
                let child = find_link(&j.child.link)?;
                let parent = find_link(&j.parent.link)
                    .map_err(|_| bad("parent link has no body (fixed to an empty link)"))?;
                let link_id = physics
                    .multibody_joints
                    .rigid_body_link(bodies[child].handle)
                    .filter(|l| l.multibody == multibody)
                    .map(|l| l.id)
                    .ok_or_else(|| bad("not part of the robot's multibody"))?;
                if mb.link(link_id).map(|l| l.joint().ndofs()) != Some(1) {
                    return Err(bad("expected one degree of freedom"));
                }
                let axis = vec3(&j.axis.xyz);
                if axis.length() <= 1e-9 || !axis.is_finite() {
                    return Err(bad("zero axis"));
                }
                Ok((j, child, parent, link_id, axis.normalize()))
            };
        let joint_info = |name: &str, revolute_only: bool| -> Result<JointInfo, SimError> {
            let bad = |reason| SimError::BadJoint {
                name: name.to_owned(),
                reason,
            };
            let kinds: &[JointType] = if revolute_only {
                &[JointType::Revolute]
            } else {
                &[JointType::Revolute, JointType::Continuous]
            };
            let (j, child, parent, link_id, axis) =
                joint_frame(name, kinds, "must be revolute (or continuous for a wheel)")?;
            let (lower_rad, upper_rad) = if j.joint_type == JointType::Revolute {
                (j.limit.lower, j.limit.upper)
            } else {
                (f64::NEG_INFINITY, f64::INFINITY)
            };
            if lower_rad.partial_cmp(&upper_rad) != Some(std::cmp::Ordering::Less) {
                return Err(bad("empty range"));
            }
            let velocity_limit_radps = if j.limit.velocity > 0.0 {
                j.limit.velocity
            } else {
                f64::INFINITY
            };
            Ok(JointInfo {
                name: name.to_owned(),
                child,
                parent,
                link_id,
                axis_child: axis,
                lower_rad,
                upper_rad,
                velocity_limit_radps,
            })
        };
        let origin_xz = |name: &str| -> Result<[f64; 2], SimError> {
            let j = robot
                .joints
                .iter()
                .find(|j| j.name == name)
                .ok_or_else(|| SimError::BadJoint {
                    name: name.to_owned(),
                    reason: "missing",
                })?;
            Ok([j.origin.xyz[0], j.origin.xyz[2]])
        };
        let leg = |side: usize| -> Result<Leg, SimError> {
            let n = &LEG_JOINTS[side * 4..side * 4 + 4];
            let leg = Leg {
                abduction: joint_info(n[0], true)?,
                hip: joint_info(n[1], true)?,
                knee: joint_info(n[2], true)?,
                wheel: joint_info(n[3], false)?,
                thigh_xz: origin_xz(n[2])?,
                shank_xz: origin_xz(n[3])?,
            };
            // The leg control is planar in the torso's x-z plane: pitch joints about y.
            for j in [&leg.hip, &leg.knee, &leg.wheel] {
                if (j.axis_child.y.abs() - 1.0).abs() > 1e-6 {
                    return Err(SimError::BadJoint {
                        name: j.name.clone(),
                        reason: "leg pitch and wheel axes must be along y",
                    });
                }
            }
            Ok(leg)
        };
        let legs = [leg(0)?, leg(1)?];
        let arm = [
            joint_info(ARM_JOINTS[0], true)?,
            joint_info(ARM_JOINTS[1], true)?,
            joint_info(ARM_JOINTS[2], true)?,
            joint_info(ARM_JOINTS[3], true)?,
            joint_info(ARM_JOINTS[4], true)?,
            joint_info(ARM_JOINTS[5], true)?,
        ];

        let finger = |name: &str| -> Result<Finger, SimError> {
            let (j, child, parent, link_id, axis) =
                joint_frame(name, &[JointType::Prismatic], "a finger must be prismatic")?;
            let l = &j.limit;
            let bad = |reason| SimError::BadJoint {
                name: name.to_owned(),
                reason,
            };
            if !(l.lower.is_finite() && l.upper.is_finite() && l.lower < l.upper) {
                return Err(bad("a finger needs a finite, non-empty travel"));
            }
            if !(l.velocity > 0.0 && l.effort > 0.0) {
                return Err(bad("a finger needs a positive velocity and effort limit"));
            }
            Ok(Finger {
                name: name.to_owned(),
                child,
                parent,
                link_id,
                axis_child: axis,
                lower_m: l.lower,
                upper_m: l.upper,
                velocity_limit_mps: l.velocity,
                force_limit_n: l.effort,
            })
        };
        let fingers = [finger(GRIPPER_JOINTS[0])?, finger(GRIPPER_JOINTS[1])?];

        // Subtrees of the arm joints, from the URDF tree (links without a body are skipped).
        let subtree = |root_link: &str| -> Vec<usize> {
            let mut out = Vec::new();
            let mut stack = vec![root_link.to_owned()];
            while let Some(l) = stack.pop() {
                if let Ok(b) = find_link(&l) {
                    out.push(b);
                }
                for j in robot.joints.iter().filter(|j| j.parent.link == l) {
                    stack.push(j.child.link.clone());
                }
            }
            out.sort_unstable();
            out
        };
        let arm_subtree: [Vec<usize>; 6] =
            std::array::from_fn(|i| subtree(&bodies[arm[i].child].name));

        // The wheel radius is the robot model's (one reading of the URDF for every process).
        let wheel_radius_m = tita_model::RobotModel::from_urdf_str(urdf_text)?.wheel_radius_m;

        // The tool point: follow fixed joints up from `tcp` to a link with a body.
        let (tcp_body, tcp_offset, tcp_rotation) = {
            let mut link = TCP_LINK.to_owned();
            let mut pose_rot = DQuat::IDENTITY;
            let mut pose_pos = DVec3::ZERO;
            loop {
                if let Ok(b) = find_link(&link) {
                    break (b, pose_pos, pose_rot);
                }
                let j = robot
                    .joints
                    .iter()
                    .find(|j| j.child.link == link && j.joint_type == JointType::Fixed)
                    .ok_or_else(|| SimError::MissingLink(TCP_LINK.to_owned()))?;
                // child-in-parent = origin * child; compose upwards.
                let r = rpy_rotation(&j.origin.rpy);
                pose_pos = vec3(&j.origin.xyz) + r * pose_pos;
                pose_rot = r * pose_rot;
                link = j.parent.link.clone();
            }
        };

        let torso_collider = handles.links[torso]
            .colliders
            .first()
            .map(|c| c.handle)
            .ok_or_else(|| SimError::Model("torso has no collision shape".into()))?;
        let wheel_collider = |side: usize| -> Result<ColliderHandle, SimError> {
            handles.links[legs[side].wheel.child]
                .colliders
                .first()
                .map(|c| c.handle)
                .ok_or_else(|| SimError::Model("wheel has no collision shape".into()))
        };
        let wheel_colliders = [wheel_collider(0)?, wheel_collider(1)?];

        // The arm is what J1 moves; everything else of the robot is what it must not touch.
        // Links are named by their place in the URDF as written (the floating base is not one).
        let urdf_links = tita_model::JointTree::from_urdf_str(urdf_text)?.links;
        let (mut arm_colliders, mut other_colliders) = (Vec::new(), Vec::new());
        for (i, body) in bodies.iter().enumerate() {
            let Some(urdf_link) = urdf_links.iter().position(|l| *l == body.name) else {
                continue;
            };
            let urdf_link = u16::try_from(urdf_link)
                .map_err(|_| SimError::Model("more than 65535 links".into()))?;
            for c in &handles.links[i].colliders {
                let entry = BodyCollider {
                    urdf_link,
                    body_handle: body.handle,
                    collider: c.handle,
                };
                if arm_subtree[0].contains(&i) {
                    arm_colliders.push(entry);
                } else {
                    other_colliders.push(entry);
                }
            }
        }
        let arm_contacts = ContactWatch::new(arm_colliders, other_colliders, ground_collider);

        let model = SimRobot {
            torso,
            legs,
            arm,
            arm_subtree,
            fingers,
            wheel_radius_m,
            tcp_body,
            tcp_offset,
            tcp_rotation,
            multibody,
            floating_base: base_handle,
            ground_collider,
            torso_collider,
            wheel_colliders,
            arm_contacts,
            total_mass_kg,
            bodies,
        };
        let mut world = World {
            physics,
            model,
            objects,
        };
        world.set_damping(cfg.sim.joint_damping_nms, cfg.sim.wheel_damping_nms)?;
        Ok(world)
    }

    /// Clears the forces and torques applied to the robot's bodies (Rapier keeps user forces
    /// from step to step).
    pub fn clear_forces(&mut self) {
        for b in &self.model.bodies {
            if let Some(rb) = self.physics.bodies.get_mut(b.handle) {
                rb.reset_forces(false);
                rb.reset_torques(false);
            }
        }
    }

    fn multibody_mut(&mut self) -> Result<&mut Multibody, SimError> {
        self.physics
            .multibody_joints
            .get_multibody_mut(self.model.multibody)
            .ok_or_else(|| SimError::Model("multibody missing".into()))
    }

    /// Joint damping: none on the floating base (Rapier's default would damp the free root's
    /// rotation like an air drag), the configured losses on legs, wheels and arm.
    fn set_damping(&mut self, joint_nms: f64, wheel_nms: f64) -> Result<(), SimError> {
        let model = self.model.clone();
        let mb = self.multibody_mut()?;
        let mut ids = Vec::new();
        for leg in &model.legs {
            for (j, d) in [
                (&leg.abduction, joint_nms),
                (&leg.hip, joint_nms),
                (&leg.knee, joint_nms),
                (&leg.wheel, wheel_nms),
            ] {
                ids.push((j.link_id, d));
            }
        }
        ids.extend(model.arm.iter().map(|j| (j.link_id, joint_nms)));
        mb.damping_mut().fill(0.0);
        for (link_id, d) in ids {
            let dof = mb
                .link(link_id)
                .map(|l| l.assembly_id())
                .ok_or_else(|| SimError::Model("joint link missing".into()))?;
            mb.damping_mut()[dof] = d as Real;
        }
        Ok(())
    }

    /// Places the torso at `torso_position` (world, level) with the given joint angles, at rest.
    ///
    /// `angles` lists `(joint link id, angle)` (a finger's: its travel, m); joints not listed
    /// are left at their angle.
    pub fn set_posture(
        &mut self,
        torso_position: DVec3,
        angles: &[(usize, f64)],
    ) -> Result<(), SimError> {
        self.place(torso_position, DQuat::IDENTITY, angles)
    }

    /// Places the torso at `torso_position` with `torso_rotation` (world) and the given joint
    /// angles (`(joint link id, angle)`; joints not listed keep theirs), at rest.
    pub fn place(
        &mut self,
        torso_position: DVec3,
        torso_rotation: DQuat,
        angles: &[(usize, f64)],
    ) -> Result<(), SimError> {
        // The root is fixed to the torso's origin: placing it places the torso.
        let pose = Pose::from_parts(torso_position.as_vec3(), torso_rotation.as_quat());
        for handle in [
            self.model.floating_base,
            self.model.bodies[self.model.torso].handle,
        ] {
            if let Some(rb) = self.physics.bodies.get_mut(handle) {
                rb.set_position(pose, false);
            }
        }
        let PhysicsWorld {
            bodies,
            multibody_joints,
            ..
        } = &mut self.physics;
        let mb = multibody_joints
            .get_multibody_mut(self.model.multibody)
            .ok_or_else(|| SimError::Model("multibody missing".into()))?;
        let mut disp = vec![0.0; mb.ndofs()];
        for &(link_id, angle) in angles {
            let link = mb
                .link(link_id)
                .ok_or_else(|| SimError::Model("joint link missing".into()))?;
            let current = free_coordinate(link.joint());
            disp[link.assembly_id()] = (angle - current) as Real;
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(bodies, true);
        mb.update_rigid_bodies(bodies, true);
        for b in &self.model.bodies {
            if let Some(rb) = bodies.get_mut(b.handle) {
                rb.set_linvel(Vector::ZERO, false);
                rb.set_angvel(AngVector::ZERO, false);
            }
        }
        Ok(())
    }
}

/// Roots the robot at a negligible-mass link fixed at the torso's origin.
///
/// Rapier's free root joint moves its body's *origin* with its linear velocity while the
/// multibody's dynamics take that velocity as the body's *centre of mass*'s: for a root whose
/// centre of mass is off its origin (the torso's is 2.8 cm off) a rotating robot then drifts
/// by `ω × (R c)`, measured as a 1.3 mm departure from the free-fall parabola over 0.5 s at
/// 3.5 rad/s whatever the step (docs/physics.md). A root whose centre of mass is its origin
/// makes both the same point; the torso hangs from it by a fixed joint, whose offsets Rapier
/// handles exactly.
pub fn with_floating_base(urdf_text: &str) -> Result<String, SimError> {
    if urdf_text.contains(&format!("\"{FLOATING_BASE_LINK}\"")) {
        return Err(SimError::Urdf(format!(
            "the link name {FLOATING_BASE_LINK} is the simulator's own root"
        )));
    }
    let end = urdf_text
        .rfind("</robot>")
        .ok_or_else(|| SimError::Urdf("no closing </robot>".into()))?;
    let (m, i) = (FLOATING_BASE_MASS_KG, FLOATING_BASE_INERTIA_KGM2);
    let root = format!(
        "  <link name=\"{FLOATING_BASE_LINK}\">\n    <inertial>\n      <mass value=\"{m:e}\"/>\n      \
         <inertia ixx=\"{i:e}\" ixy=\"0\" ixz=\"0\" iyy=\"{i:e}\" iyz=\"0\" izz=\"{i:e}\"/>\n    \
         </inertial>\n  </link>\n  <joint name=\"{FLOATING_BASE_LINK}_joint\" type=\"fixed\">\n    \
         <parent link=\"{FLOATING_BASE_LINK}\"/>\n    <child link=\"{TORSO_LINK}\"/>\n  </joint>\n"
    );
    Ok(format!("{}{root}{}", &urdf_text[..end], &urdf_text[end..]))
}

/// Inserts the ground: a fixed box whose top face is the plane z = 0, with Coulomb `friction`.
pub fn insert_ground(physics: &mut PhysicsWorld, friction: f32) -> ColliderHandle {
    let ground_body = physics
        .bodies
        .insert(RigidBodyBuilder::fixed().translation(Vector::new(
            0.0,
            0.0,
            -GROUND_HALF_THICKNESS_M,
        )));
    physics.colliders.insert_with_parent(
        ColliderBuilder::cuboid(
            GROUND_HALF_EXTENT_M,
            GROUND_HALF_EXTENT_M,
            GROUND_HALF_THICKNESS_M,
        )
        .friction(friction),
        ground_body,
        &mut physics.bodies,
    )
}

/// Inserts the scene's objects, each a body with one collider of Coulomb `friction`: fixed, or
/// free with its mass spread uniformly.
pub fn insert_objects(
    physics: &mut PhysicsWorld,
    objects: &[SceneObject],
    friction: f32,
) -> Vec<SceneBody> {
    objects
        .iter()
        .map(|o| {
            let [x, y, z] = o.position_m.map(|v| v as f32);
            let [roll, pitch, yaw] = o.rpy_rad.map(|v| v as f32);
            let pose = Pose::from_parts(
                Vector::new(x, y, z),
                Rotation::from_euler(EulerRot::ZYX, yaw, pitch, roll),
            );
            let free = o.mass_kg > 0.0;
            let builder = if free {
                RigidBodyBuilder::dynamic()
            } else {
                RigidBodyBuilder::fixed()
            };
            let body = physics.bodies.insert(builder.pose(pose));
            let [sx, sy, sz] = o.size_m.map(|v| v as f32 / 2.0);
            let collider =
                match o.shape {
                    ObjectShape::Box => ColliderBuilder::cuboid(sx, sy, sz),
                    // Rapier's cylinder stands along its y: turned a quarter about x onto the z.
                    ObjectShape::Cylinder => ColliderBuilder::cylinder(sz, sx)
                        .rotation(Vector::new(std::f32::consts::FRAC_PI_2, 0.0, 0.0)),
                };
            let collider = collider.friction(friction);
            let collider = if free {
                collider.mass(o.mass_kg as f32)
            } else {
                collider
            };
            physics
                .colliders
                .insert_with_parent(collider, body, &mut physics.bodies);
            SceneBody {
                name: o.name.clone(),
                body,
            }
        })
        .collect()
}

/// The centre-of-mass velocity and the angular velocity (world) of the multibody's link
/// `link_id` after the last step: its body Jacobian times the generalized velocity, without
/// allocating. Rapier leaves a multibody's rigid bodies with the velocities its last step
/// started from (it refreshes them only between substeps), one step behind their positions;
/// these are the step's result.
pub fn link_velocity(mb: &Multibody, link_id: usize) -> (DVec3, DVec3) {
    let j = mb.body_jacobian(link_id);
    let nu = mb.generalized_velocity();
    let mut out = [0.0_f64; 6];
    for (r, o) in out.iter_mut().enumerate() {
        for c in 0..nu.len().min(j.ncols()) {
            *o += f64::from(j[(r, c)]) * f64::from(nu[c]);
        }
    }
    (
        DVec3::new(out[0], out[1], out[2]),
        DVec3::new(out[3], out[4], out[5]),
    )
}

/// The coordinate of a one-degree-of-freedom multibody joint: the angle of a revolute joint
/// (its free axis is the joint frame's angular x), the travel of a prismatic one (linear x).
pub fn free_coordinate(joint: &MultibodyJoint) -> f64 {
    let index = if joint.data.locked_axes.contains(JointAxesMask::LIN_X) {
        3
    } else {
        0
    };
    f64::from(joint.coords()[index])
}

/// Sets the drive of `finger`: an implicit spring and damper toward `target_m` at
/// `velocity_mps` (Rapier's force-based joint motor, N/m and N s/m), its force bounded by
/// `force_max_n`. Implicit, so a stiff drive on a 25 g finger stays stable at the step.
pub fn drive_finger(mb: &mut Multibody, finger: &Finger, motor: &crate::gripper::FingerMotor) {
    if let Some(link) = mb.link_mut(finger.link_id) {
        let data = &mut link.joint.data;
        data.set_motor_model(JointAxis::LinX, MotorModel::ForceBased);
        data.set_motor(
            JointAxis::LinX,
            motor.target_m as Real,
            motor.velocity_mps as Real,
            motor.stiffness_npm as Real,
            motor.damping_nspm as Real,
        );
        data.set_motor_max_force(JointAxis::LinX, motor.force_max_n as Real);
    }
}

/// Applies `force_n` along `finger`'s axis of travel: on the finger at its centre of mass, and
/// its opposite on the gripper at the same point, so no other joint feels it.
pub fn apply_finger_force(
    bodies: &mut RigidBodySet,
    model: &SimRobot,
    finger: &Finger,
    force_n: f64,
) {
    let child = model.bodies[finger.child].handle;
    let Some((rotation, point)) = bodies
        .get(child)
        .map(|rb| (rb.position().rotation.as_dquat(), rb.center_of_mass()))
    else {
        return;
    };
    let f = (rotation * finger.axis_child * force_n).as_vec3();
    if let Some(rb) = bodies.get_mut(child) {
        rb.add_force(f, false);
    }
    if let Some(rb) = bodies.get_mut(model.bodies[finger.parent].handle) {
        rb.add_force_at_point(-f, point, false);
    }
}

/// Applies `torque_nm` about `joint`'s axis: equal and opposite body torques on its child and
/// parent, added to the forces the bodies already carry (Rapier maps them onto the joint's
/// generalized force through the body Jacobians).
pub fn apply_joint_torque(
    bodies: &mut RigidBodySet,
    model: &SimRobot,
    joint: &JointInfo,
    torque_nm: f64,
) {
    let child = model.bodies[joint.child].handle;
    let Some(rotation) = bodies
        .get(child)
        .map(|rb| rb.position().rotation.as_dquat())
    else {
        return;
    };
    let t = (rotation * joint.axis_child * torque_nm).as_vec3();
    if let Some(rb) = bodies.get_mut(child) {
        rb.add_torque(t, false);
    }
    if let Some(rb) = bodies.get_mut(model.bodies[joint.parent].handle) {
        rb.add_torque(-t, false);
    }
}
