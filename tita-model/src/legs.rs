//! The TITA's legs from the URDF: where the wheels are in the torso frame for measured leg
//! angles, and from that the torso's height above flat ground.
//!
//! The TITA reports no body height: like its own controller (height from the mean of the two
//! legs' lengths), the bridge computes it from the joint states. Each leg is the URDF chain
//! `base_link` → `<side>_leg_1` (hip abduction) → `_leg_2` (hip pitch) → `_leg_3` (knee) →
//! `_leg_4` (the wheel joint, whose origin is the wheel centre). With the torso attitude
//! `R = Ry(pitch) Rx(roll)` (yaw does not change heights), the torso centre lies
//! `-(R p_wheel).z` above each wheel centre and a wheel radius more above the ground; the
//! height is the mean over both wheels.

use nalgebra::{Isometry3, UnitQuaternion, UnitVector3, Vector3};
use shared_types::joints::LEG_JOINTS;
use shared_types::N_LEG;

use crate::error::ModelError;
use crate::links::TORSO_LINK;
use crate::robot::unit_axis;
use crate::urdf::{parse, urdf_pose};

/// One joint of a leg chain: its fixed origin, then a rotation about `axis` by the angle.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LegJoint {
    origin: Isometry3<f64>,
    axis: UnitVector3<f64>,
}

/// Both legs' chains from the torso to the wheel centres.
#[derive(Debug, Clone, PartialEq)]
pub struct Legs {
    /// Per side (left, right): hip abduction, hip pitch, knee, then the wheel joint (origin
    /// only: the wheel's own rotation does not move its centre).
    joints: [[LegJoint; 4]; 2],
}

impl Legs {
    /// Reads the eight leg joints (`shared_types::joints::LEG_JOINTS`) from URDF text.
    pub fn from_urdf_str(urdf: &str) -> Result<Self, ModelError> {
        let robot = parse(urdf)?;
        let mut joints = [[LegJoint {
            origin: Isometry3::identity(),
            axis: Vector3::x_axis(),
        }; 4]; 2];
        for (side, chain) in joints.iter_mut().enumerate() {
            let mut parent = TORSO_LINK.to_owned();
            for (k, slot) in chain.iter_mut().enumerate() {
                let name = LEG_JOINTS[side * 4 + k];
                let j = robot
                    .joints
                    .iter()
                    .find(|j| j.name == name)
                    .ok_or_else(|| ModelError::MissingJoint(name.to_owned()))?;
                if j.parent.link != parent {
                    return Err(ModelError::LegChain {
                        joint: name.to_owned(),
                        parent: j.parent.link.clone(),
                        expected: parent,
                    });
                }
                *slot = LegJoint {
                    origin: urdf_pose(&j.origin),
                    axis: unit_axis(j)?,
                };
                parent = j.child.link.clone();
            }
        }
        Ok(Self { joints })
    }

    /// The wheel centres (left, right) in the torso frame for the leg angles `leg_q_rad` (in
    /// `RobotState::leg_q_rad` order), m.
    pub fn wheel_centres_in_torso(&self, leg_q_rad: &[f64; N_LEG]) -> [Vector3<f64>; 2] {
        std::array::from_fn(|side| {
            let mut pose = Isometry3::identity();
            for (k, j) in self.joints[side].iter().enumerate() {
                pose *= j.origin;
                if k < 3 {
                    pose *= UnitQuaternion::from_axis_angle(&j.axis, leg_q_rad[side * 4 + k]);
                }
            }
            pose.translation.vector
        })
    }

    /// Body height: the torso centre above the mean wheel centre, for the leg angles and the
    /// torso's roll and pitch, m (the base's `pose.position.z`).
    pub fn body_height_m(&self, leg_q_rad: &[f64; N_LEG], roll_rad: f64, pitch_rad: f64) -> f64 {
        let r = UnitQuaternion::from_euler_angles(roll_rad, pitch_rad, 0.0);
        let [l, rr] = self.wheel_centres_in_torso(leg_q_rad);
        -0.5 * ((r * l).z + (r * rr).z)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::urdf::BUILTIN_URDF;

    fn standing(hip: f64) -> [f64; N_LEG] {
        [0.0, hip, -2.0 * hip, 0.0, 0.0, hip, -2.0 * hip, 0.0]
    }

    #[test]
    fn knee_at_minus_twice_hip_puts_the_wheel_under_the_hip() {
        let legs = Legs::from_urdf_str(BUILTIN_URDF).expect("legs");
        for hip in [0.5, 0.8, 1.3] {
            let [l, r] = legs.wheel_centres_in_torso(&standing(hip));
            // Thigh and shank 0.2 m each: the wheel is 0.4 cos(hip) below the hip axis.
            assert!((l.z + 0.4 * f64::cos(hip)).abs() < 1e-12, "{hip}: {l}");
            assert!(l.x.abs() < 1e-12 && r.x.abs() < 1e-12, "{l} {r}");
            assert!((l.y + r.y).abs() < 1e-12 && l.y > 0.28, "{l} {r}");
            let h = legs.body_height_m(&standing(hip), 0.0, 0.0);
            assert!((h - 0.4 * f64::cos(hip)).abs() < 1e-12);
        }
    }

    #[test]
    fn the_nominal_stance_gives_the_nominal_height() {
        // README, "Robot model": hip 0.8 rad → torso centre 0.371 m above the ground with the
        // wheel radius 0.0925 m.
        let legs = Legs::from_urdf_str(BUILTIN_URDF).expect("legs");
        let h = legs.body_height_m(&standing(0.8), 0.0, 0.0) + 0.0925;
        assert!((h - 0.371).abs() < 1e-3, "{h}");
        // A pitched torso over the same legs: the wheels swing fore and aft, the height drops
        // by the cosine.
        let pitched = legs.body_height_m(&standing(0.8), 0.0, 0.1);
        let level = legs.body_height_m(&standing(0.8), 0.0, 0.0);
        assert!((pitched - level * f64::cos(0.1)).abs() < 1e-12);
    }

    #[test]
    fn a_missing_leg_joint_is_named() {
        let urdf = BUILTIN_URDF.replace("\"right_leg_3\"", "\"right_knee\"");
        assert!(matches!(
            Legs::from_urdf_str(&urdf),
            Err(ModelError::MissingJoint(j)) if j == "right_leg_3"
        ));
    }
}
