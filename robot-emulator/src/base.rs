//! The TITA base's firmware as the emulated robot plays it: what it does with the newest
//! `LocomotionCmd` (forward speed, yaw rate, body height; the emulated base's DDS side keeps it,
//! `tita_ros::EmulatedBase`) and which fsm mode it reports.
//!
//! * While commands arrive the newest one is the simulator's base target. `LocomotionCmd`
//!   carries no acceleration: the onboard shaping (`robot_side::shaping`, the simulator's)
//!   follows the speed with its gain, acceleration and jerk limits, as the robot's own
//!   controller ramps to a new twist.
//! * After `bridge.base.robot_command_silence_s` without a command (and before the first one)
//!   the base stops: zero twist at the last height, at the hold deceleration.
//! * It reports the configured ready mode (`bridge.base.ready_fsm_modes`' first) while it
//!   stands and [`FALLEN_FSM_MODE`] once the simulated robot fell: a bridge then sees the robot
//!   leave its ready mode.
//!
//! Pure: the command in, the target out.

use robot_side::BaseTarget;
use tita_ros::{FsmMode, ReceivedCommand};

/// The fsm mode the emulated base reports after a fall (the emulator's name: the robot's own
/// name for its fallen state is not documented).
pub const FALLEN_FSM_MODE: &str = "idle";

/// Counters of the base firmware.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BaseCounters {
    /// Periods driven by a received command.
    pub commanded_periods: u64,
    /// Times the commands stopped (silence) after having flowed.
    pub silence_stops: u64,
}

/// What the base does this period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseDrive {
    pub target: BaseTarget,
    /// The acceleration bound of the shaping, m/s² (driving or stopping).
    pub accel_max_mps2: f64,
}

/// The emulated base firmware.
#[derive(Debug, Clone)]
pub struct BaseFirmware {
    ready_mode: FsmMode,
    fallen_mode: FsmMode,
    height_m: f64,
    accel_max_mps2: f64,
    hold_decel_mps2: f64,
    driving: bool,
    fallen: bool,
    counters: BaseCounters,
}

impl BaseFirmware {
    /// A base standing at `body_height_m` (axle to body centre), reporting `ready_mode`.
    pub fn new(
        ready_mode: FsmMode,
        body_height_m: f64,
        accel_max_mps2: f64,
        hold_decel_mps2: f64,
    ) -> Result<Self, tita_ros::fsm_mode::FsmModeError> {
        Ok(Self {
            ready_mode,
            fallen_mode: FsmMode::new(FALLEN_FSM_MODE)?,
            height_m: body_height_m,
            accel_max_mps2,
            hold_decel_mps2,
            driving: false,
            fallen: false,
            counters: BaseCounters::default(),
        })
    }

    pub fn counters(&self) -> BaseCounters {
        self.counters
    }

    /// Whether a command drives the base (`false`: stopped by silence or never commanded).
    pub fn driving(&self) -> bool {
        self.driving
    }

    /// Latches the fall (the fsm mode changes).
    pub fn set_fallen(&mut self) {
        self.fallen = true;
    }

    /// The fsm mode the robot reports.
    pub fn fsm_mode(&self) -> FsmMode {
        if self.fallen {
            self.fallen_mode
        } else {
            self.ready_mode
        }
    }

    /// The drive of this period from the command in force (`None`: silence).
    pub fn update(&mut self, cmd: Option<&ReceivedCommand>) -> BaseDrive {
        match cmd {
            Some(c) => {
                self.driving = true;
                self.counters.commanded_periods += 1;
                self.height_m = c.body_height_m;
                BaseDrive {
                    target: BaseTarget {
                        speed_mps: c.forward_speed_mps,
                        yaw_rate_radps: c.yaw_rate_radps,
                        height_m: c.body_height_m,
                        ..BaseTarget::default()
                    },
                    accel_max_mps2: self.accel_max_mps2,
                }
            }
            None => {
                if self.driving {
                    self.driving = false;
                    self.counters.silence_stops += 1;
                }
                BaseDrive {
                    target: BaseTarget {
                        height_m: self.height_m,
                        ..BaseTarget::default()
                    },
                    accel_max_mps2: self.hold_decel_mps2,
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn command(v: f64, h: f64) -> ReceivedCommand {
        ReceivedCommand {
            forward_speed_mps: v,
            yaw_rate_radps: 0.1,
            body_height_m: h,
            fsm_mode: FsmMode::new("transform_up").expect("mode"),
            stamp: Default::default(),
        }
    }

    #[test]
    fn commands_drive_and_silence_stops_at_the_last_height() {
        let ready = FsmMode::new("transform_up").expect("mode");
        let mut b = BaseFirmware::new(ready, 0.25, 1.5, 3.0).expect("firmware");
        let d = b.update(None);
        assert_eq!((d.target.speed_mps, d.target.height_m), (0.0, 0.25));
        assert_eq!(
            b.counters().silence_stops,
            0,
            "never commanded: no stop counted"
        );
        let d = b.update(Some(&command(0.4, 0.22)));
        assert_eq!(d.target.speed_mps, 0.4);
        assert_eq!(d.target.yaw_rate_radps, 0.1);
        assert_eq!(d.accel_max_mps2, 1.5);
        let d = b.update(None);
        assert_eq!(d.target.speed_mps, 0.0);
        assert_eq!(d.target.yaw_rate_radps, 0.0);
        assert_eq!(d.target.height_m, 0.22);
        assert_eq!(d.accel_max_mps2, 3.0);
        assert_eq!(b.counters().silence_stops, 1);
        assert_eq!(b.fsm_mode(), ready);
        b.set_fallen();
        assert_eq!(b.fsm_mode().as_str(), FALLEN_FSM_MODE);
    }
}
