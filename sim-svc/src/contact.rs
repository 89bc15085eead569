//! The arm touching the rest of the robot or the ground: a fault a run names.
//!
//! The robot is one Rapier multibody with its self-contacts off (a link's shape meets its
//! neighbours' at every joint), so the narrow phase never pairs the arm with the torso, the legs
//! or the wheels. Those pairs are tested here, shape against shape at the bodies' poses after a
//! step; the arm against the ground is an ordinary contact pair of the physics (and pushes back).
//! The arm is every link J1 moves that has a collision shape; the fixed arm mount has none.

use rapier3d::parry::query;
use rapier3d::prelude::*;
use shared_types::msg::ArmContact;

/// A body's collider.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyCollider {
    /// The body's link: its index among the URDF's links (file order).
    pub urdf_link: u16,
    pub body_handle: RigidBodyHandle,
    pub collider: ColliderHandle,
}

/// The collider pairs watched: each arm collider against the ground and every other robot
/// collider. Sized once; a check allocates nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct ContactWatch {
    arm: Vec<BodyCollider>,
    others: Vec<BodyCollider>,
    ground: ColliderHandle,
}

impl ContactWatch {
    pub fn new(arm: Vec<BodyCollider>, others: Vec<BodyCollider>, ground: ColliderHandle) -> Self {
        Self {
            arm,
            others,
            ground,
        }
    }

    /// A collider's pose in the world: its body's pose composed with its place on the body.
    fn pose<'w>(physics: &'w PhysicsWorld, c: &BodyCollider) -> Option<(Pose, &'w dyn Shape)> {
        let body = physics.bodies.get(c.body_handle)?;
        let collider = physics.colliders.get(c.collider)?;
        let local = collider.position_wrt_parent().copied().unwrap_or_default();
        Some((*body.position() * local, collider.shape()))
    }

    /// The first arm contact in the world as it stands, arm link by arm link from J1 out.
    pub fn first_contact(&self, physics: &PhysicsWorld) -> Option<ArmContact> {
        for arm in &self.arm {
            let on_ground = physics
                .narrow_phase
                .contact_pair(self.ground, arm.collider)
                .is_some_and(|p| p.has_any_active_contact());
            if on_ground {
                return Some(ArmContact {
                    arm_link: arm.urdf_link,
                    touched_link: None,
                });
            }
            let Some((arm_pose, arm_shape)) = Self::pose(physics, arm) else {
                continue;
            };
            for other in &self.others {
                let Some((pose, shape)) = Self::pose(physics, other) else {
                    continue;
                };
                let touching = query::intersection_test(&arm_pose, arm_shape, &pose, shape)
                    .is_ok_and(|i| i.intersecting);
                if touching {
                    return Some(ArmContact {
                        arm_link: arm.urdf_link,
                        touched_link: Some(other.urdf_link),
                    });
                }
            }
        }
        None
    }
}
