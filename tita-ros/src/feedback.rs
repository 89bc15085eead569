//! The base's feedback as fixed-size plain data, and the per-message conversions between it and
//! the ROS messages (both directions: the client reads them, the emulated base writes them).
//!
//! Pure functions: no I/O, no clocks. A message with a missing joint, mismatched array lengths,
//! a non-finite value or an invalid quaternion is rejected with the reason, never half-used.

use crate::settings::JOINTS as N_LEG;

use crate::attitude;
use crate::msg::{
    Header, Imu, JointState, Odometry, Point, Pose, PoseWithCovariance, Quaternion, Time, Twist,
    TwistWithCovariance, Vector3,
};

/// The newest joint states, in the configured joint order (left leg_1..4, right leg_1..4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSample {
    pub position_rad: [f64; N_LEG],
    /// Zero where the message carried no velocities (`has_velocity` false).
    pub velocity_radps: [f64; N_LEG],
    /// Zero where the message carried no efforts (`has_effort` false).
    pub effort_nm: [f64; N_LEG],
    pub has_velocity: bool,
    pub has_effort: bool,
    /// The robot's stamp of the message.
    pub stamp: Time,
}

impl Default for JointSample {
    fn default() -> Self {
        Self {
            position_rad: [0.0; N_LEG],
            velocity_radps: [0.0; N_LEG],
            effort_nm: [0.0; N_LEG],
            has_velocity: true,
            has_effort: true,
            stamp: Time::default(),
        }
    }
}

/// The newest IMU sample with the torso attitude derived from its orientation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Body orientation in the world, unit quaternion `[x, y, z, w]`.
    pub orientation_xyzw: [f64; 4],
    pub angular_velocity_radps: [f64; 3],
    pub linear_acceleration_mps2: [f64; 3],
    /// Torso roll and pitch from `orientation_xyzw` ([`attitude`]), rad.
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub stamp: Time,
}

impl Default for ImuSample {
    fn default() -> Self {
        Self {
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            angular_velocity_radps: [0.0; 3],
            linear_acceleration_mps2: [0.0, 0.0, 9.81],
            roll_rad: 0.0,
            pitch_rad: 0.0,
            stamp: Time::default(),
        }
    }
}

/// The newest odometry: the body pose in the odometry frame and its twist in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometrySample {
    pub position_m: [f64; 3],
    pub orientation_xyzw: [f64; 4],
    /// Heading from `orientation_xyzw`, rad.
    pub yaw_rad: f64,
    pub linear_velocity_mps: [f64; 3],
    pub angular_velocity_radps: [f64; 3],
    pub stamp: Time,
}

impl Default for OdometrySample {
    fn default() -> Self {
        Self {
            position_m: [0.0; 3],
            orientation_xyzw: [0.0, 0.0, 0.0, 1.0],
            yaw_rad: 0.0,
            linear_velocity_mps: [0.0; 3],
            angular_velocity_radps: [0.0; 3],
            stamp: Time::default(),
        }
    }
}

/// Why a feedback message was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FeedbackError {
    #[error("joint state lacks configured joint {index} (bridge.base.joint_names)")]
    MissingJoint { index: usize },
    #[error("joint state arrays do not match its {names} names")]
    LengthMismatch { names: usize },
    #[error("{field} is not finite")]
    NonFinite { field: &'static str },
    #[error("{field} is not a valid orientation quaternion")]
    BadQuaternion { field: &'static str },
    #[error("the IMU reports no orientation (covariance[0] = -1)")]
    NoOrientation,
}

fn finite(field: &'static str, v: &[f64]) -> Result<(), FeedbackError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(FeedbackError::NonFinite { field })
    }
}

/// The joint states of `msg` in the order of `names`; joints are matched by name.
pub fn joint_sample<S: AsRef<str>>(
    msg: &JointState,
    names: &[S; N_LEG],
) -> Result<JointSample, FeedbackError> {
    let n = msg.name.len();
    if msg.position.len() != n
        || !(msg.velocity.is_empty() || msg.velocity.len() == n)
        || !(msg.effort.is_empty() || msg.effort.len() == n)
    {
        return Err(FeedbackError::LengthMismatch { names: n });
    }
    let mut out = JointSample {
        has_velocity: !msg.velocity.is_empty(),
        has_effort: !msg.effort.is_empty(),
        stamp: msg.header.stamp,
        ..JointSample::default()
    };
    for (index, want) in names.iter().enumerate() {
        let at = msg
            .name
            .iter()
            .position(|have| have == want.as_ref())
            .ok_or(FeedbackError::MissingJoint { index })?;
        out.position_rad[index] = msg.position[at];
        if out.has_velocity {
            out.velocity_radps[index] = msg.velocity[at];
        }
        if out.has_effort {
            out.effort_nm[index] = msg.effort[at];
        }
    }
    finite("joint_states.position", &out.position_rad)?;
    finite("joint_states.velocity", &out.velocity_radps)?;
    finite("joint_states.effort", &out.effort_nm)?;
    Ok(out)
}

/// The IMU sample of `msg` with roll and pitch from its orientation.
pub fn imu_sample(msg: &Imu) -> Result<ImuSample, FeedbackError> {
    if msg.orientation_covariance[0] == -1.0 {
        return Err(FeedbackError::NoOrientation);
    }
    let q = msg.orientation.to_xyzw();
    finite("imu.orientation", &q)?;
    let [roll_rad, pitch_rad, _] =
        attitude::roll_pitch_yaw_rad(q).ok_or(FeedbackError::BadQuaternion {
            field: "imu.orientation",
        })?;
    let angular_velocity_radps = msg.angular_velocity.to_array();
    let linear_acceleration_mps2 = msg.linear_acceleration.to_array();
    finite("imu.angular_velocity", &angular_velocity_radps)?;
    finite("imu.linear_acceleration", &linear_acceleration_mps2)?;
    Ok(ImuSample {
        orientation_xyzw: q,
        angular_velocity_radps,
        linear_acceleration_mps2,
        roll_rad,
        pitch_rad,
        stamp: msg.header.stamp,
    })
}

/// The odometry sample of `msg` with its heading.
pub fn odometry_sample(msg: &Odometry) -> Result<OdometrySample, FeedbackError> {
    let p = msg.pose.pose.position;
    let position_m = [p.x, p.y, p.z];
    let q = msg.pose.pose.orientation.to_xyzw();
    finite("odometry.pose.position", &position_m)?;
    finite("odometry.pose.orientation", &q)?;
    let [_, _, yaw_rad] = attitude::roll_pitch_yaw_rad(q).ok_or(FeedbackError::BadQuaternion {
        field: "odometry.pose.orientation",
    })?;
    let linear_velocity_mps = msg.twist.twist.linear.to_array();
    let angular_velocity_radps = msg.twist.twist.angular.to_array();
    finite("odometry.twist.linear", &linear_velocity_mps)?;
    finite("odometry.twist.angular", &angular_velocity_radps)?;
    Ok(OdometrySample {
        position_m,
        orientation_xyzw: q,
        yaw_rad,
        linear_velocity_mps,
        angular_velocity_radps,
        stamp: msg.header.stamp,
    })
}

/// Frames the robot names in its messages.
pub mod frames {
    pub const BASE: &str = "base_link";
    pub const IMU: &str = "imu";
    pub const ODOMETRY: &str = "odom";
}

/// `sensor_msgs/JointState` of `sample` under `names` (the robot side).
pub fn joint_state_msg<S: AsRef<str>>(
    sample: &JointSample,
    names: &[S; N_LEG],
    stamp: Time,
) -> JointState {
    JointState {
        header: Header {
            stamp,
            frame_id: String::new(),
        },
        name: names.iter().map(|n| n.as_ref().to_owned()).collect(),
        position: sample.position_rad.to_vec(),
        velocity: if sample.has_velocity {
            sample.velocity_radps.to_vec()
        } else {
            Vec::new()
        },
        effort: if sample.has_effort {
            sample.effort_nm.to_vec()
        } else {
            Vec::new()
        },
    }
}

/// `sensor_msgs/Imu` of `sample` (the robot side); roll and pitch are carried by the quaternion.
pub fn imu_msg(sample: &ImuSample, stamp: Time) -> Imu {
    Imu {
        header: Header {
            stamp,
            frame_id: frames::IMU.to_owned(),
        },
        orientation: Quaternion::from_xyzw(sample.orientation_xyzw),
        orientation_covariance: [0.0; 9],
        angular_velocity: Vector3::from_array(sample.angular_velocity_radps),
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: Vector3::from_array(sample.linear_acceleration_mps2),
        linear_acceleration_covariance: [0.0; 9],
    }
}

/// `nav_msgs/Odometry` of `sample` (the robot side).
pub fn odometry_msg(sample: &OdometrySample, stamp: Time) -> Odometry {
    let [x, y, z] = sample.position_m;
    Odometry {
        header: Header {
            stamp,
            frame_id: frames::ODOMETRY.to_owned(),
        },
        child_frame_id: frames::BASE.to_owned(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point { x, y, z },
                orientation: Quaternion::from_xyzw(sample.orientation_xyzw),
            },
            ..PoseWithCovariance::default()
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: Vector3::from_array(sample.linear_velocity_mps),
                angular: Vector3::from_array(sample.angular_velocity_radps),
            },
            ..TwistWithCovariance::default()
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const NAMES: [&str; N_LEG] = ["a1", "a2", "a3", "a4", "b1", "b2", "b3", "b4"];

    fn sample() -> JointSample {
        JointSample {
            position_rad: [0.1, 0.2, 0.3, 0.4, -0.1, -0.2, -0.3, -0.4],
            velocity_radps: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0],
            effort_nm: [0.5; N_LEG],
            ..JointSample::default()
        }
    }

    #[test]
    fn joints_are_matched_by_name_in_any_order() {
        let mut msg = joint_state_msg(&sample(), &NAMES, Time { sec: 3, nanosec: 4 });
        // The robot may order its joints differently.
        msg.name.reverse();
        msg.position.reverse();
        msg.velocity.reverse();
        msg.effort.reverse();
        let back = joint_sample(&msg, &NAMES).expect("valid");
        assert_eq!(
            back,
            JointSample {
                stamp: Time { sec: 3, nanosec: 4 },
                ..sample()
            }
        );
    }

    #[test]
    fn bad_joint_states_are_rejected_with_the_reason() {
        let good = joint_state_msg(&sample(), &NAMES, Time::default());
        let mut m = good.clone();
        m.name[2] = "other".into();
        assert_eq!(
            joint_sample(&m, &NAMES),
            Err(FeedbackError::MissingJoint { index: 2 })
        );
        let mut m = good.clone();
        m.position.pop();
        assert_eq!(
            joint_sample(&m, &NAMES),
            Err(FeedbackError::LengthMismatch { names: 8 })
        );
        let mut m = good.clone();
        m.velocity[0] = f64::NAN;
        assert!(matches!(
            joint_sample(&m, &NAMES),
            Err(FeedbackError::NonFinite { .. })
        ));
        let mut m = good;
        m.velocity.clear();
        m.effort.clear();
        let s = joint_sample(&m, &NAMES).expect("positions only are fine");
        assert!(!s.has_velocity && !s.has_effort);
        assert_eq!(s.velocity_radps, [0.0; N_LEG]);
    }

    #[test]
    fn imu_attitude_comes_from_the_quaternion() {
        let q = attitude::quaternion_from_roll_pitch_yaw(0.01, -0.02, 1.0);
        let s = ImuSample {
            orientation_xyzw: q,
            angular_velocity_radps: [0.1, 0.2, 0.3],
            ..ImuSample::default()
        };
        let back = imu_sample(&imu_msg(&s, Time::default())).expect("valid");
        assert!((back.roll_rad - 0.01).abs() < 1e-12);
        assert!((back.pitch_rad + 0.02).abs() < 1e-12);
        let mut m = imu_msg(&s, Time::default());
        m.orientation = Quaternion::from_xyzw([0.0; 4]);
        assert!(matches!(
            imu_sample(&m),
            Err(FeedbackError::BadQuaternion { .. })
        ));
        m.orientation_covariance[0] = -1.0;
        assert_eq!(imu_sample(&m), Err(FeedbackError::NoOrientation));
        let mut m = imu_msg(&s, Time::default());
        m.linear_acceleration.z = f64::INFINITY;
        assert!(matches!(
            imu_sample(&m),
            Err(FeedbackError::NonFinite { .. })
        ));
    }

    #[test]
    fn odometry_round_trips_with_heading() {
        let s = OdometrySample {
            position_m: [1.0, -2.0, 0.0],
            orientation_xyzw: attitude::quaternion_from_roll_pitch_yaw(0.0, 0.0, 0.7),
            linear_velocity_mps: [0.4, 0.0, 0.0],
            angular_velocity_radps: [0.0, 0.0, 0.2],
            ..OdometrySample::default()
        };
        let back = odometry_sample(&odometry_msg(&s, Time::default())).expect("valid");
        assert!((back.yaw_rad - 0.7).abs() < 1e-12);
        assert_eq!(back.position_m, s.position_m);
        assert_eq!(back.linear_velocity_mps, s.linear_velocity_mps);
    }
}
