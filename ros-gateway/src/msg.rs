//! The ROS 2 messages of the gateway beyond the base's (`tita_ros::msg`), as serde types in
//! CDR field order.

use serde::{Deserialize, Serialize};
use tita_ros::msg::{Header, Pose, Quaternion, Vector3};

/// Package, type name pairs as ROS 2 names them.
pub mod type_names {
    pub const POSE_STAMPED: (&str, &str) = ("geometry_msgs", "PoseStamped");
    pub const TF_MESSAGE: (&str, &str) = ("tf2_msgs", "TFMessage");
    pub use tita_ros::msg::type_names::{JOINT_STATE, STRING};
}

/// `geometry_msgs/PoseStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

/// `geometry_msgs/TransformStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

/// `tf2_msgs/TFMessage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl ros2_client::Message for PoseStamped {}
impl ros2_client::Message for TfMessage {}

#[cfg(test)]
mod tests {
    use super::*;
    use tita_ros::msg::{from_cdr_le, to_cdr_le, Point, Time};

    #[test]
    fn pose_stamped_layout_is_ros_cdr() {
        let msg = PoseStamped {
            header: Header {
                stamp: Time { sec: 3, nanosec: 4 },
                frame_id: "world".into(),
            },
            pose: Pose {
                position: Point {
                    x: 1.0,
                    y: -0.5,
                    z: 0.75,
                },
                orientation: Quaternion::from_xyzw([0.0; 4]),
            },
        };
        let bytes = to_cdr_le(&msg).expect("serializes");
        let body = &bytes[4..];
        // stamp (8), frame_id: length 6 then "world\0" (ends at 18), doubles aligned to 8 (24).
        assert_eq!(&body[8..12], &6u32.to_le_bytes());
        assert_eq!(&body[12..18], b"world\0");
        let f64_at = |o: usize| f64::from_le_bytes(body[o..o + 8].try_into().expect("8 bytes"));
        assert_eq!((f64_at(24), f64_at(32), f64_at(40)), (1.0, -0.5, 0.75));
        assert_eq!(body.len(), 24 + 56);
        assert_eq!(from_cdr_le::<PoseStamped>(&bytes).expect("decodes"), msg);
    }
}
