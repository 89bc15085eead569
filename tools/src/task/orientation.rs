//! The tool orientation a task asks for, as the command line and scenario files give it: roll,
//! pitch and yaw in the world frame (the URDF's convention: R = Rz(yaw) Ry(pitch) Rx(roll)) and
//! a mask of the tool's axes whose rotations count.

use anyhow::{bail, Result};
use nalgebra::UnitQuaternion;
use shared_types::config::{Config, PlannerProblem};
use shared_types::msg::Task;

use crate::run::scenario::parse_three;

/// An orientation for [`Task::orientation_xyzw`] and [`Task::orientation_mask`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskOrientation {
    /// Unit quaternion [x, y, z, w].
    pub xyzw: [f64; 4],
    /// Bits 1 (tool x), 2 (tool y), 4 (tool z, the roll about the approach axis).
    pub mask: u32,
}

impl TaskOrientation {
    /// The orientation of roll, pitch and yaw `rpy_rad` (world frame), its mask.
    pub fn from_rpy(rpy_rad: [f64; 3], mask: u32) -> Self {
        let q = UnitQuaternion::from_euler_angles(rpy_rad[0], rpy_rad[1], rpy_rad[2]);
        Self {
            xyzw: [q.i, q.j, q.k, q.w],
            mask,
        }
    }

    /// Writes it into `task`.
    pub fn apply(&self, task: &mut Task) {
        task.orientation_xyzw = self.xyzw;
        task.orientation_mask = self.mask;
    }
}

/// `R,P,Y` as three finite angles, rad; `what` names the argument in the error.
pub fn parse_rpy(text: &str, what: &str) -> Result<[f64; 3]> {
    parse_three(text, what, "angles R,P,Y (rad)")
}

/// A mask by name: `all` (the whole orientation), `point` (the tool's approach axis, its roll
/// free), or the tool axes whose rotations count, e.g. `xy`, `z`.
pub fn parse_mask(text: &str, what: &str) -> Result<u32> {
    match text {
        "all" => return Ok(0b111),
        "point" => return Ok(0b011),
        _ => {}
    }
    let mut bits = 0;
    for c in text.chars() {
        let bit = match c {
            'x' => 1,
            'y' => 2,
            'z' => 4,
            _ => bail!(
                "{what} {text:?} is not `all`, `point` or a set of the tool axes x, y, z \
                 (e.g. `xy`)"
            ),
        };
        if bits & bit != 0 {
            bail!("{what} {text:?} names the axis {c} twice");
        }
        bits |= bit;
    }
    if bits == 0 {
        bail!("{what} is empty: name `all`, `point` or tool axes (leave the orientation out for none)");
    }
    Ok(bits)
}

/// `--orientation` and `--orientation-mask` as a task's orientation (`None` without
/// `--orientation`; a mask without it is refused).
pub fn from_args(rpy: Option<&str>, mask: Option<&str>) -> Result<Option<TaskOrientation>> {
    let Some(rpy) = rpy else {
        if mask.is_some() {
            bail!("--orientation-mask needs --orientation");
        }
        return Ok(None);
    };
    let rpy = parse_rpy(rpy, "--orientation")?;
    let mask = mask.map_or(Ok(0b111), |m| parse_mask(m, "--orientation-mask"))?;
    Ok(Some(TaskOrientation::from_rpy(rpy, mask)))
}

/// Refuses an orientation when the configured problem is the paper's (the planner would refuse
/// the task).
pub fn check_problem(cfg: &Config, what: &str) -> Result<()> {
    if cfg.planner.problem == PlannerProblem::Paper {
        bail!(
            "{what}: the paper's problem (planner.problem = \"paper\") plans the tool's position \
             only; set planner.problem = \"whole-arm\" in the configuration (the preset \
             config/whole-arm.toml does)"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn masks_are_parsed_by_name_and_by_axes() {
        assert_eq!(parse_mask("all", "m").unwrap(), 7);
        assert_eq!(parse_mask("point", "m").unwrap(), 3);
        assert_eq!(parse_mask("xy", "m").unwrap(), 3);
        assert_eq!(parse_mask("z", "m").unwrap(), 4);
        for bad in ["", "xx", "w", "XY", "x y"] {
            assert!(parse_mask(bad, "m").is_err(), "{bad:?}");
        }
    }

    #[test]
    fn angles_must_be_three_finite_numbers() {
        assert_eq!(parse_rpy("0, 1.5, -3", "o").unwrap(), [0.0, 1.5, -3.0]);
        for bad in ["0,1", "0,1,2,3", "0,nan,1", "0,x,1"] {
            assert!(parse_rpy(bad, "o").is_err(), "{bad:?}");
        }
    }

    /// The URDF's convention: roll about x, then pitch about y, then yaw about z, all of the
    /// world frame: pitch π/2 turns z onto x, yaw π/2 turns x onto y.
    #[test]
    fn roll_pitch_yaw_follow_the_urdf_convention() {
        let o = TaskOrientation::from_rpy([0.0, std::f64::consts::FRAC_PI_2, 0.0], 7);
        let [x, y, z, w] = o.xyzw;
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        let z_axis = q * nalgebra::Vector3::z();
        assert!((z_axis - nalgebra::Vector3::x()).norm() < 1e-12, "{z_axis}");
        let yaw = TaskOrientation::from_rpy([0.0, 0.0, std::f64::consts::FRAC_PI_2], 7);
        let [x, y, z, w] = yaw.xyzw;
        let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
        assert!((q * nalgebra::Vector3::x() - nalgebra::Vector3::y()).norm() < 1e-12);
    }
}
