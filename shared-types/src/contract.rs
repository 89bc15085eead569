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
use crate::msg::{CycleMode, WholeBodyCommand};
use crate::N_ARM;

/// What the URDF says of one arm joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmJointLimits {
    pub lower_rad: f64,
    pub upper_rad: f64,
    pub velocity_radps: f64,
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
    /// Relative tolerance of the validation.
    pub tolerance_rel: f64,
    /// Continuity margins beyond what the limits allow in the elapsed time.
    pub margins: ContractConfig,
}

/// One obeyed scalar: name, value, lower, upper.
type Field = (&'static str, f64, f64, f64);

impl CommandLimits {
    /// From the configuration, the URDF's arm joints and the wheel radius (each joint's speed
    /// the lower of the configured and the URDF's).
    pub fn new(cfg: &Config, arm: &[ArmJointLimits; N_ARM], wheel_radius_m: f64) -> Self {
        let r = &cfg.robot;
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
        if CycleMode::from_u32(cmd.mode).is_none() {
            return Err(CommandRejection::UnknownMode(cmd.mode));
        }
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
        CommandLimits::new(&Config::default(), &arm, 0.0925)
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
