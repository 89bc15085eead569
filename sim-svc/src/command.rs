//! Command validation, the watchdog, and the onboard shaping of the base references.
//!
//! A [`WholeBodyCommand`] is accepted only if every field is finite and inside the robot's
//! limits (the `[robot]` limits of the configuration and the URDF's arm ranges); otherwise it is
//! rejected and the last valid command stays in force. The watchdog measures simulation time, so
//! lockstep runs are deterministic: when no valid command arrived for `sim.watchdog_timeout_s`,
//! the robot holds (speed to zero at a bounded deceleration, height and arm held) until the next
//! valid command.

use shared_types::config::Config;
use shared_types::msg::{CycleMode, WholeBodyCommand};
use shared_types::N_ARM;

use crate::world::RobotModel;

/// Relative slack on every limit, so a planner commanding exactly at a limit is not rejected
/// for a rounding error.
const LIMIT_SLACK: f64 = 1e-9;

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
    #[error("unknown cycle mode {0}")]
    UnknownMode(u32),
    #[error("duplicate of the last accepted command (seq {0})")]
    Duplicate(u64),
}

/// The limits a command is checked against.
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
}

impl CommandLimits {
    /// From the configuration and the robot model. J4..J6 speeds are limited by the URDF, their
    /// accelerations by the largest of the J1..J3 limits (the configuration plans J1..J3 only).
    pub fn new(cfg: &Config, model: &RobotModel) -> Self {
        let r = &cfg.robot;
        let wheel = model.wheel_radius_m;
        let max_acc = r.max_arm_accel_radps2.iter().copied().fold(0.0, f64::max);
        Self {
            forward_speed_mps: r.max_forward_speed_mps,
            forward_accel_mps2: r.max_forward_accel_mps2,
            yaw_rate_radps: r.max_yaw_rate_radps,
            yaw_accel_radps2: r.max_yaw_accel_radps2,
            body_height_m: [r.height_range_m[0] - wheel, r.height_range_m[1] - wheel],
            body_height_rate_mps: r.max_height_rate_mps,
            arm_lower_rad: std::array::from_fn(|i| model.arm[i].lower_rad),
            arm_upper_rad: std::array::from_fn(|i| model.arm[i].upper_rad),
            arm_speed_radps: std::array::from_fn(|i| {
                let urdf = model.arm[i].velocity_limit_radps;
                if i < 3 {
                    urdf.min(r.max_arm_speed_radps[i])
                } else {
                    urdf
                }
            }),
            arm_accel_radps2: std::array::from_fn(|i| {
                if i < 3 {
                    r.max_arm_accel_radps2[i]
                } else {
                    max_acc
                }
            }),
        }
    }

    /// Checks `cmd`; the first offending field is reported.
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
        finite("forward_speed_mps", &[cmd.forward_speed_mps])?;
        finite("forward_accel_mps2", &[cmd.forward_accel_mps2])?;
        finite("yaw_rate_radps", &[cmd.yaw_rate_radps])?;
        finite("yaw_accel_radps2", &[cmd.yaw_accel_radps2])?;
        finite("body_height_m", &[cmd.body_height_m])?;
        finite("body_height_rate_mps", &[cmd.body_height_rate_mps])?;
        finite("arm_q_rad", &cmd.arm_q_rad)?;
        finite("arm_qd_radps", &cmd.arm_qd_radps)?;
        finite("arm_qdd_radps2", &cmd.arm_qdd_radps2)?;
        if CycleMode::from_u32(cmd.mode).is_none() {
            return Err(CommandRejection::UnknownMode(cmd.mode));
        }
        let range = |field: &'static str, value: f64, lower: f64, upper: f64| {
            let slack = LIMIT_SLACK * (1.0 + lower.abs().max(upper.abs()));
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
        let sym = |field, value, limit: f64| range(field, value, -limit, limit);
        sym(
            "forward_speed_mps",
            cmd.forward_speed_mps,
            self.forward_speed_mps,
        )?;
        sym(
            "forward_accel_mps2",
            cmd.forward_accel_mps2,
            self.forward_accel_mps2,
        )?;
        sym("yaw_rate_radps", cmd.yaw_rate_radps, self.yaw_rate_radps)?;
        sym(
            "yaw_accel_radps2",
            cmd.yaw_accel_radps2,
            self.yaw_accel_radps2,
        )?;
        range(
            "body_height_m",
            cmd.body_height_m,
            self.body_height_m[0],
            self.body_height_m[1],
        )?;
        sym(
            "body_height_rate_mps",
            cmd.body_height_rate_mps,
            self.body_height_rate_mps,
        )?;
        for i in 0..N_ARM {
            range(
                "arm_q_rad",
                cmd.arm_q_rad[i],
                self.arm_lower_rad[i],
                self.arm_upper_rad[i],
            )?;
            sym("arm_qd_radps", cmd.arm_qd_radps[i], self.arm_speed_radps[i])?;
            sym(
                "arm_qdd_radps2",
                cmd.arm_qdd_radps2[i],
                self.arm_accel_radps2[i],
            )?;
        }
        Ok(())
    }
}

/// Watchdog state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Supervision {
    /// No valid command yet: stand still.
    Standby,
    /// Tracking the last valid command.
    Tracking,
    /// The watchdog expired: safe hold.
    Hold,
}

/// The watchdog, on simulation time.
#[derive(Debug, Clone)]
pub struct Watchdog {
    timeout_s: f64,
    last_valid_s: Option<f64>,
    state: Supervision,
    trips: u64,
}

impl Watchdog {
    pub fn new(timeout_s: f64) -> Self {
        Self {
            timeout_s,
            last_valid_s: None,
            state: Supervision::Standby,
            trips: 0,
        }
    }

    /// A valid command arrived at `now_s`.
    pub fn feed(&mut self, now_s: f64) {
        self.last_valid_s = Some(now_s);
        self.state = Supervision::Tracking;
    }

    /// Updates the state for `now_s`; returns it.
    pub fn update(&mut self, now_s: f64) -> Supervision {
        if let (Supervision::Tracking, Some(t)) = (self.state, self.last_valid_s) {
            if now_s - t > self.timeout_s {
                self.state = Supervision::Hold;
                self.trips += 1;
            }
        }
        self.state
    }

    pub fn state(&self) -> Supervision {
        self.state
    }

    pub fn trips(&self) -> u64 {
        self.trips
    }
}

/// Limits of the onboard reference shaping.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShapingLimits {
    pub accel_max_mps2: f64,
    pub jerk_max_mps3: f64,
    pub speed_gain_per_s: f64,
    pub yaw_accel_max_radps2: f64,
    pub height_rate_max_mps: f64,
    pub height_range_m: [f64; 2],
}

/// The base targets the shaper follows.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseTarget {
    pub speed_mps: f64,
    pub accel_mps2: f64,
    pub yaw_rate_radps: f64,
    pub yaw_accel_radps2: f64,
    pub height_m: f64,
    pub height_rate_mps: f64,
}

/// Shaped base references: what the balance, yaw and height loops track.
///
/// The forward speed follows its target with bounded acceleration and jerk, the commanded
/// acceleration passing as feed-forward (`a = clamp(a_cmd + k (v_cmd - v))`), so a planner's
/// smooth profile passes unchanged and a raw speed step becomes a ramp the pendulum can follow.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseReference {
    pub speed_mps: f64,
    pub accel_mps2: f64,
    pub yaw_rate_radps: f64,
    pub yaw_accel_radps2: f64,
    pub height_m: f64,
    pub height_rate_mps: f64,
}

impl BaseReference {
    /// Standing still at `height_m`.
    pub fn standing(height_m: f64) -> Self {
        Self {
            height_m,
            ..Self::default()
        }
    }

    /// One step towards `target`; `accel_max_mps2` overrides the forward limit (the hold's
    /// deceleration).
    pub fn step(
        &mut self,
        target: &BaseTarget,
        limits: &ShapingLimits,
        accel_max_mps2: f64,
        dt_s: f64,
    ) {
        let k = limits.speed_gain_per_s;
        let a_des = (target.accel_mps2 + k * (target.speed_mps - self.speed_mps))
            .clamp(-accel_max_mps2, accel_max_mps2);
        let dj = limits.jerk_max_mps3 * dt_s;
        self.accel_mps2 += (a_des - self.accel_mps2).clamp(-dj, dj);
        self.speed_mps += self.accel_mps2 * dt_s;

        let alpha = (target.yaw_accel_radps2 + k * (target.yaw_rate_radps - self.yaw_rate_radps))
            .clamp(-limits.yaw_accel_max_radps2, limits.yaw_accel_max_radps2);
        self.yaw_accel_radps2 = alpha;
        self.yaw_rate_radps += alpha * dt_s;

        let rate = (target.height_rate_mps + k * (target.height_m - self.height_m))
            .clamp(-limits.height_rate_max_mps, limits.height_rate_max_mps);
        self.height_rate_mps = rate;
        self.height_m =
            (self.height_m + rate * dt_s).clamp(limits.height_range_m[0], limits.height_range_m[1]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn watchdog_trips_once_and_resumes() {
        let mut w = Watchdog::new(0.05);
        assert_eq!(w.update(1.0), Supervision::Standby);
        w.feed(1.0);
        assert_eq!(w.update(1.04), Supervision::Tracking);
        assert_eq!(w.update(1.051), Supervision::Hold);
        assert_eq!(w.update(2.0), Supervision::Hold);
        assert_eq!(w.trips(), 1);
        w.feed(2.0);
        assert_eq!(w.update(2.001), Supervision::Tracking);
    }

    #[test]
    fn shaped_speed_respects_accel_and_jerk_and_reaches_the_target() {
        let limits = ShapingLimits {
            accel_max_mps2: 1.5,
            jerk_max_mps3: 10.0,
            speed_gain_per_s: 6.0,
            yaw_accel_max_radps2: 6.0,
            height_rate_max_mps: 0.3,
            height_range_m: [0.1, 0.4],
        };
        let mut r = BaseReference::standing(0.28);
        let target = BaseTarget {
            speed_mps: 0.5,
            height_m: 0.28,
            ..BaseTarget::default()
        };
        let dt = 0.001;
        let mut max_jerk: f64 = 0.0;
        let mut max_speed: f64 = 0.0;
        for _ in 0..3000 {
            let a0 = r.accel_mps2;
            r.step(&target, &limits, limits.accel_max_mps2, dt);
            max_jerk = max_jerk.max(((r.accel_mps2 - a0) / dt).abs());
            max_speed = max_speed.max(r.speed_mps);
            assert!(r.accel_mps2.abs() <= 1.5 + 1e-12);
        }
        assert!(max_jerk <= 10.0 + 1e-9, "{max_jerk}");
        assert!((r.speed_mps - 0.5).abs() < 1e-3, "{}", r.speed_mps);
        assert!(max_speed < 0.52, "overshoot {max_speed}");
    }
}
