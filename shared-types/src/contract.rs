//! The message contract between the planner and a robot side.
//!
//! # What a robot side obeys in a [`WholeBodyCommand`]
//!
//! | field | obeyed by | notes |
//! |---|---|---|
//! | `forward_speed_mps`, `forward_accel_mps2` | the base | the TITA's `LocomotionCmd` twist.linear.x; the acceleration is feed-forward where the base takes it |
//! | `yaw_rate_radps`, `yaw_accel_radps2` | the base | twist.angular.z |
//! | `body_height_m`, `body_height_rate_mps` | the base | wheel axle to torso centre |
//! | `arm_q_rad` | the arm | joint targets J1..J6 |
//! | `arm_qd_radps`, `arm_qdd_radps2` | the arm | feed-forward; a position-mode arm (the PiPER's MOVE J) ignores them |
//! | `gripper_width_m`, `gripper_effort_nm` | the gripper | its opening and the most effort on the way, when `gripper_mode` is drive |
//! | `gripper_mode` | the gripper | a known [`GripperMode`]: keep the last gripper target, or drive to this one |
//! | `mode` | the robot side | checked (a known [`CycleMode`](crate::msg::CycleMode)), otherwise informational |
//! | `q`, `qd`, `qdd`, `answers_state_seq` | nobody | informational: the planner's whole-body references and the state it answered (latency, logs) |
//!
//! Every obeyed field is checked against one [`CommandLimits`], built from the configuration
//! and the URDF. The planner bounds its output with the same limits after every correction
//! ([`CommandLimits::enforce`]); the robot side accepts within a small relative tolerance
//! (`contract.tolerance_rel`) so that rounding never rejects a command the planner bounded.
//! A command is also rejected when an obeyed target jumps further than the joint or the base
//! can move since the last accepted command (at its velocity or acceleration limit, plus the
//! `contract.continuity_margin_*` margins; at most the watchdog's timeout counts as elapsed,
//! since beyond it the robot holds the last targets): a robot must never be thrown by a
//! discontinuity.
//!
//! # Who measures the end effector
//!
//! The planner. It computes the measured tool centre point from the reported torso pose
//! (`torso_position_m`, `torso_rpy_rad`) and arm joints (`arm_q_rad`) with its own model of the
//! URDF, so that a simulator and the real robot (which measures no such point) are treated
//! alike. [`RobotState::tcp_position_m`](crate::msg::RobotState::tcp_position_m) is the robot
//! side's own estimate, informational.

use crate::config::{Config, ContractConfig};
use crate::msg::{CycleMode, GripperMode, WholeBodyCommand, GRIPPER_EFFORT_MAX_NM};
use crate::N_ARM;

/// What the URDF says of one arm joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmJointLimits {
    pub lower_rad: f64,
    pub upper_rad: f64,
    pub velocity_radps: f64,
}

/// What the URDF says of the robot's commanded parts: the arm's joints, the wheels, the
/// gripper.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotBounds {
    pub arm: [ArmJointLimits; N_ARM],
    pub wheel_radius_m: f64,
    /// The gripper's widest opening (its fingers' travels added), m.
    pub gripper_stroke_m: f64,
}

/// What a command asks of the gripper when its `gripper_mode` drives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperTarget {
    /// Opening between the fingers, m.
    pub width_m: f64,
    /// The most effort on the way, in the unit of the PiPER's 0x159, N m.
    pub effort_nm: f64,
}

impl GripperTarget {
    /// The gripper target `cmd` drives to; `None` when it keeps the last one.
    pub fn of(cmd: &WholeBodyCommand) -> Option<Self> {
        (GripperMode::from_u32(cmd.gripper_mode) == Some(GripperMode::Drive)).then_some(Self {
            width_m: cmd.gripper_width_m,
            effort_nm: cmd.gripper_effort_nm,
        })
    }

    /// Makes `cmd` drive the gripper to this target.
    pub fn drive(&self, cmd: &mut WholeBodyCommand) {
        cmd.gripper_mode = GripperMode::Drive as u32;
        cmd.gripper_width_m = self.width_m;
        cmd.gripper_effort_nm = self.effort_nm;
    }
}

/// Why a command was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CommandRejection {
    #[error("field `{field}` is not finite")]
    NonFinite { field: &'static str },
    #[error("field `{field}` = {value} outside [{lower}, {upper}]")]
    OutOfRange {
        field: &'static str,
        value: f64,
        lower: f64,
        upper: f64,
    },
    #[error("field `{field}` jumped by {jump} (at most {allowed} in {elapsed_s} s)")]
    Discontinuous {
        field: &'static str,
        jump: f64,
        allowed: f64,
        elapsed_s: f64,
    },
    #[error("unknown cycle mode {0}")]
    UnknownMode(u32),
    #[error("unknown gripper mode {0}")]
    UnknownGripperMode(u32),
    #[error("duplicate of the last accepted command (seq {0})")]
    Duplicate(u64),
}

/// The limits of every obeyed command field: one set for the planner's output and the robot
/// side's validation.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandLimits {
    pub forward_speed_mps: f64,
    pub forward_accel_mps2: f64,
    pub yaw_rate_radps: f64,
    pub yaw_accel_radps2: f64,
    /// Wheel axle to torso centre, m.
    pub body_height_m: [f64; 2],
    pub body_height_rate_mps: f64,
    pub arm_lower_rad: [f64; N_ARM],
    pub arm_upper_rad: [f64; N_ARM],
    pub arm_speed_radps: [f64; N_ARM],
    pub arm_accel_radps2: [f64; N_ARM],
    /// The gripper's opening, closed to fully open, m.
    pub gripper_width_m: [f64; 2],
    /// The most effort a gripper target may ask for, N m.
    pub gripper_effort_nm: f64,
    /// Relative tolerance of the validation.
    pub tolerance_rel: f64,
    /// Continuity margins beyond what the limits allow in the elapsed time.
    pub margins: ContractConfig,
}

/// One obeyed scalar: name, value, lower, upper.
type Field = (&'static str, f64, f64, f64);

impl CommandLimits {
    /// From the configuration and the URDF's bounds (each arm joint's speed the lower of the
    /// configured and the URDF's).
    pub fn new(cfg: &Config, bounds: &RobotBounds) -> Self {
        let r = &cfg.robot;
        let (arm, wheel_radius_m) = (&bounds.arm, bounds.wheel_radius_m);
        Self {
            forward_speed_mps: r.max_forward_speed_mps,
            forward_accel_mps2: r.max_forward_accel_mps2,
            yaw_rate_radps: r.max_yaw_rate_radps,
            yaw_accel_radps2: r.max_yaw_accel_radps2,
            body_height_m: [
                r.height_range_m[0] - wheel_radius_m,
                r.height_range_m[1] - wheel_radius_m,
            ],
            body_height_rate_mps: r.max_height_rate_mps,
            arm_lower_rad: arm.map(|j| j.lower_rad),
            arm_upper_rad: arm.map(|j| j.upper_rad),
            arm_speed_radps: std::array::from_fn(|i| {
                arm[i].velocity_radps.min(r.max_arm_speed_radps[i])
            }),
            arm_accel_radps2: r.max_arm_accel_radps2,
            gripper_width_m: [0.0, bounds.gripper_stroke_m],
            gripper_effort_nm: GRIPPER_EFFORT_MAX_NM,
            tolerance_rel: cfg.contract.tolerance_rel,
            margins: cfg.contract.clone(),
        }
    }

    /// The scalar base fields with their ranges.
    fn base_fields(&self, cmd: &WholeBodyCommand) -> [Field; 6] {
        let sym = |name, v, l: f64| (name, v, -l, l);
        [
            sym(
                "forward_speed_mps",
                cmd.forward_speed_mps,
                self.forward_speed_mps,
            ),
            sym(
                "forward_accel_mps2",
                cmd.forward_accel_mps2,
                self.forward_accel_mps2,
            ),
            sym("yaw_rate_radps", cmd.yaw_rate_radps, self.yaw_rate_radps),
            sym(
                "yaw_accel_radps2",
                cmd.yaw_accel_radps2,
                self.yaw_accel_radps2,
            ),
            (
                "body_height_m",
                cmd.body_height_m,
                self.body_height_m[0],
                self.body_height_m[1],
            ),
            sym(
                "body_height_rate_mps",
                cmd.body_height_rate_mps,
                self.body_height_rate_mps,
            ),
        ]
    }

    /// Checks the ranges of `cmd`; the first offending field is reported.
    pub fn check(&self, cmd: &WholeBodyCommand) -> Result<(), CommandRejection> {
        let finite = |field: &'static str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(CommandRejection::NonFinite { field })
            }
        };
        finite("q", &cmd.q)?;
        finite("qd", &cmd.qd)?;
        finite("qdd", &cmd.qdd)?;
        for (field, v, _, _) in self.base_fields(cmd) {
            finite(field, &[v])?;
        }
        finite("arm_q_rad", &cmd.arm_q_rad)?;
        finite("arm_qd_radps", &cmd.arm_qd_radps)?;
        finite("arm_qdd_radps2", &cmd.arm_qdd_radps2)?;
        finite("gripper_width_m", &[cmd.gripper_width_m])?;
        finite("gripper_effort_nm", &[cmd.gripper_effort_nm])?;
        if CycleMode::from_u32(cmd.mode).is_none() {
            return Err(CommandRejection::UnknownMode(cmd.mode));
        }
        let gripper = GripperMode::from_u32(cmd.gripper_mode)
            .ok_or(CommandRejection::UnknownGripperMode(cmd.gripper_mode))?;
        let range = |(field, value, lower, upper): Field| {
            let slack = self.tolerance_rel * (1.0 + f64::abs(lower).max(upper.abs()));
            if value >= lower - slack && value <= upper + slack {
                Ok(())
            } else {
                Err(CommandRejection::OutOfRange {
                    field,
                    value,
                    lower,
                    upper,
                })
            }
        };
        for f in self.base_fields(cmd) {
            range(f)?;
        }
        for i in 0..N_ARM {
            range((
                "arm_q_rad",
                cmd.arm_q_rad[i],
                self.arm_lower_rad[i],
                self.arm_upper_rad[i],
            ))?;
            let v = self.arm_speed_radps[i];
            range(("arm_qd_radps", cmd.arm_qd_radps[i], -v, v))?;
            let a = self.arm_accel_radps2[i];
            range(("arm_qdd_radps2", cmd.arm_qdd_radps2[i], -a, a))?;
        }
        if gripper == GripperMode::Drive {
            let [closed, open] = self.gripper_width_m;
            range(("gripper_width_m", cmd.gripper_width_m, closed, open))?;
            let effort = ("gripper_effort_nm", cmd.gripper_effort_nm);
            range((effort.0, effort.1, 0.0, self.gripper_effort_nm))?;
        }
        Ok(())
    }

    /// Checks that the obeyed targets of `cmd` are reachable from `prev` (the last accepted
    /// command) in `elapsed_s` at the limits, plus the margins.
    pub fn check_continuity(
        &self,
        cmd: &WholeBodyCommand,
        prev: &WholeBodyCommand,
        elapsed_s: f64,
    ) -> Result<(), CommandRejection> {
        let m = &self.margins;
        let step = |field, now: f64, before: f64, rate: f64, margin: f64| {
            let jump = (now - before).abs();
            let allowed = rate * elapsed_s + margin;
            if jump <= allowed {
                Ok(())
            } else {
                Err(CommandRejection::Discontinuous {
                    field,
                    jump,
                    allowed,
                    elapsed_s,
                })
            }
        };
        step(
            "forward_speed_mps",
            cmd.forward_speed_mps,
            prev.forward_speed_mps,
            self.forward_accel_mps2,
            m.continuity_margin_mps,
        )?;
        step(
            "yaw_rate_radps",
            cmd.yaw_rate_radps,
            prev.yaw_rate_radps,
            self.yaw_accel_radps2,
            m.continuity_margin_radps,
        )?;
        step(
            "body_height_m",
            cmd.body_height_m,
            prev.body_height_m,
            self.body_height_rate_mps,
            m.continuity_margin_m,
        )?;
        for i in 0..N_ARM {
            step(
                "arm_q_rad",
                cmd.arm_q_rad[i],
                prev.arm_q_rad[i],
                self.arm_speed_radps[i],
                m.continuity_margin_rad,
            )?;
        }
        Ok(())
    }

    /// Bounds the obeyed fields of `cmd` to the limits, and its targets to what is reachable
    /// from `prev` in `elapsed_s` at the limits (no margin): what the planner does after every
    /// correction, so that its robot side never rejects a command it sent.
    pub fn enforce(&self, cmd: &mut WholeBodyCommand, prev: Option<&WholeBodyCommand>, dt_s: f64) {
        let sym = |v: f64, l: f64| v.clamp(-l, l);
        let near = |v: f64, before: Option<f64>, rate: f64| match before {
            Some(b) => v.clamp(b - rate * dt_s, b + rate * dt_s),
            None => v,
        };
        cmd.forward_speed_mps = sym(
            near(
                cmd.forward_speed_mps,
                prev.map(|p| p.forward_speed_mps),
                self.forward_accel_mps2,
            ),
            self.forward_speed_mps,
        );
        cmd.forward_accel_mps2 = sym(cmd.forward_accel_mps2, self.forward_accel_mps2);
        cmd.yaw_rate_radps = sym(
            near(
                cmd.yaw_rate_radps,
                prev.map(|p| p.yaw_rate_radps),
                self.yaw_accel_radps2,
            ),
            self.yaw_rate_radps,
        );
        cmd.yaw_accel_radps2 = sym(cmd.yaw_accel_radps2, self.yaw_accel_radps2);
        cmd.body_height_m = near(
            cmd.body_height_m,
            prev.map(|p| p.body_height_m),
            self.body_height_rate_mps,
        )
        .clamp(self.body_height_m[0], self.body_height_m[1]);
        cmd.body_height_rate_mps = sym(cmd.body_height_rate_mps, self.body_height_rate_mps);
        for i in 0..N_ARM {
            cmd.arm_q_rad[i] = near(
                cmd.arm_q_rad[i],
                prev.map(|p| p.arm_q_rad[i]),
                self.arm_speed_radps[i],
            )
            .clamp(self.arm_lower_rad[i], self.arm_upper_rad[i]);
            cmd.arm_qd_radps[i] = sym(cmd.arm_qd_radps[i], self.arm_speed_radps[i]);
            cmd.arm_qdd_radps2[i] = sym(cmd.arm_qdd_radps2[i], self.arm_accel_radps2[i]);
        }
        let [closed, open] = self.gripper_width_m;
        cmd.gripper_width_m = cmd.gripper_width_m.clamp(closed, open);
        cmd.gripper_effort_nm = cmd.gripper_effort_nm.clamp(0.0, self.gripper_effort_nm);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn limits() -> CommandLimits {
        let arm = [ArmJointLimits {
            lower_rad: -2.0,
            upper_rad: 2.0,
            velocity_radps: 3.0,
        }; N_ARM];
        let bounds = RobotBounds {
            arm,
            wheel_radius_m: 0.0925,
            gripper_stroke_m: 0.07,
        };
        CommandLimits::new(&Config::default(), &bounds)
    }

    fn standing(l: &CommandLimits) -> WholeBodyCommand {
        WholeBodyCommand {
            body_height_m: 0.5 * (l.body_height_m[0] + l.body_height_m[1]),
            ..WholeBodyCommand::default()
        }
    }

    #[test]
    fn ranges_and_non_finite_values_are_rejected() {
        let l = limits();
        let ok = standing(&l);
        assert_eq!(l.check(&ok), Ok(()));
        let mut c = ok;
        c.arm_q_rad[2] = f64::NAN;
        assert_eq!(
            l.check(&c),
            Err(CommandRejection::NonFinite { field: "arm_q_rad" })
        );
        let mut c = ok;
        c.forward_speed_mps = 2.0 * l.forward_speed_mps;
        assert!(matches!(
            l.check(&c),
            Err(CommandRejection::OutOfRange {
                field: "forward_speed_mps",
                ..
            })
        ));
        let mut c = ok;
        c.mode = 77;
        assert_eq!(l.check(&c), Err(CommandRejection::UnknownMode(77)));
    }

    /// A gripper target is checked when the command drives the gripper; a kept one's fields
    /// need only be finite.
    #[test]
    fn a_gripper_target_is_checked_when_it_is_driven() {
        let l = limits();
        let mut c = standing(&l);
        c.gripper_width_m = 0.5;
        assert_eq!(l.check(&c), Ok(()), "kept: the opening is ignored");
        c.gripper_mode = GripperMode::Drive as u32;
        assert!(matches!(
            l.check(&c),
            Err(CommandRejection::OutOfRange {
                field: "gripper_width_m",
                ..
            })
        ));
        c.gripper_width_m = 0.03;
        c.gripper_effort_nm = 2.0;
        assert_eq!(l.check(&c), Ok(()));
        c.gripper_effort_nm = -1.0;
        assert!(matches!(
            l.check(&c),
            Err(CommandRejection::OutOfRange {
                field: "gripper_effort_nm",
                ..
            })
        ));
        c.gripper_effort_nm = f64::INFINITY;
        assert_eq!(
            l.check(&c),
            Err(CommandRejection::NonFinite {
                field: "gripper_effort_nm"
            })
        );
        c.gripper_effort_nm = 2.0;
        c.gripper_mode = 9;
        assert_eq!(l.check(&c), Err(CommandRejection::UnknownGripperMode(9)));
        let mut wide = standing(&l);
        wide.gripper_width_m = 1.0;
        wide.gripper_effort_nm = 9.0;
        l.enforce(&mut wide, None, 0.001);
        assert_eq!((wide.gripper_width_m, wide.gripper_effort_nm), (0.07, 5.0));
    }

    #[test]
    fn a_jump_beyond_the_velocity_limit_is_discontinuous() {
        let l = limits();
        let prev = standing(&l);
        let dt = 0.001;
        let mut c = prev;
        c.arm_q_rad[1] += 3.0 * dt + 0.5 * l.margins.continuity_margin_rad;
        assert_eq!(l.check_continuity(&c, &prev, dt), Ok(()));
        c.arm_q_rad[1] = prev.arm_q_rad[1] + 1.0;
        assert!(matches!(
            l.check_continuity(&c, &prev, dt),
            Err(CommandRejection::Discontinuous {
                field: "arm_q_rad",
                ..
            })
        ));
        // The same jump is fine after long enough.
        assert_eq!(l.check_continuity(&c, &prev, 1.0), Ok(()));
    }

    #[test]
    fn enforced_commands_pass_the_checks() {
        let l = limits();
        let prev = standing(&l);
        let mut c = prev;
        c.forward_speed_mps = 5.0;
        c.forward_accel_mps2 = -9.0;
        c.yaw_rate_radps = -3.0;
        c.body_height_m = 9.0;
        c.arm_q_rad = [4.0, -4.0, 1.0, 0.0, 0.0, 0.0];
        c.arm_qd_radps = [9.0; N_ARM];
        l.enforce(&mut c, Some(&prev), 0.001);
        assert_eq!(l.check(&c), Ok(()));
        assert_eq!(l.check_continuity(&c, &prev, 0.001), Ok(()));
        assert!(c.forward_speed_mps > 0.0 && c.forward_speed_mps <= 0.001 + 1e-15);
    }
}
