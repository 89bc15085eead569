//! The robot description: the repository's URDF, compiled in, or a file a configuration names.
//!
//! `models/tita_piper.urdf` is the single source of truth for the robot's geometry, masses and
//! joint ranges. It is compiled into every binary so that they work from any working directory.

use std::path::Path;

use nalgebra::{Isometry3, Translation3, UnitQuaternion};

use crate::error::ModelError;

/// The repository's URDF, `models/tita_piper.urdf`, as compiled into this build.
pub const BUILTIN_URDF: &str = include_str!("../../models/tita_piper.urdf");

/// A URDF file that could not be read.
#[derive(Debug, thiserror::Error)]
#[error("model.urdf_path: cannot read URDF file {path}")]
pub struct UrdfReadError {
    pub path: String,
    #[source]
    pub source: std::io::Error,
}

/// The URDF text: the built-in one when `path` is `None`, else the file's contents.
pub fn urdf_text(path: Option<&Path>) -> Result<String, UrdfReadError> {
    match path {
        None => Ok(BUILTIN_URDF.to_owned()),
        Some(p) => std::fs::read_to_string(p).map_err(|source| UrdfReadError {
            path: p.display().to_string(),
            source,
        }),
    }
}

/// Parses URDF text.
pub(crate) fn parse(urdf: &str) -> Result<urdf_rs::Robot, ModelError> {
    urdf_rs::read_from_string(urdf).map_err(|e| ModelError::Parse(e.to_string()))
}

/// Rigid transform of a URDF `<origin>`: translation, then fixed-axis roll-pitch-yaw.
pub fn urdf_pose(pose: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = *pose.xyz;
    let [roll, pitch, yaw] = *pose.rpy;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(roll, pitch, yaw),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unreadable_urdf_names_the_key_and_the_file() {
        let err = urdf_text(Some(Path::new("/nonexistent/robot.urdf"))).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains("model.urdf_path"), "{msg}");
        assert!(msg.contains("/nonexistent/robot.urdf"), "{msg}");
        // The source is a separate error, not repeated in the message.
        assert!(!msg.contains("No such file"), "{msg}");
    }

    #[test]
    fn the_builtin_urdf_parses() {
        let robot = parse(BUILTIN_URDF).expect("built-in URDF");
        assert!(robot
            .links
            .iter()
            .any(|l| l.name == crate::links::TORSO_LINK));
        assert!(robot.links.iter().any(|l| l.name == crate::links::TCP_LINK));
    }
}
