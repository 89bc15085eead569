//! Command supervision: which command is in force, and what the robot side reports about it.
//!
//! A [`WholeBodyCommand`] is accepted only if every field is finite and inside the
//! [`CommandLimits`] (within their tolerance), it is not a duplicate of the last accepted one,
//! and its obeyed targets are reachable from the last accepted command in the elapsed time
//! (continuity; at most the watchdog's timeout counts as elapsed). Otherwise it is rejected,
//! counted, and the last valid command stays in force.
//! A valid command feeds the [`Watchdog`].

use shared_types::contract::{CommandLimits, CommandRejection};
use shared_types::msg::{robot_flags, RobotState, WholeBodyCommand};

use crate::watchdog::{Supervision, Watchdog};

/// What the robot should do this period.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Directive<'a> {
    /// No valid command yet: stand still where it stands.
    Standby,
    /// Follow this command.
    Track(&'a WholeBodyCommand),
    /// The watchdog expired: stop at the hold deceleration, keep the height and the arm where
    /// the last command put them.
    Hold(&'a WholeBodyCommand),
}

/// Counters every `RobotState` reports.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SupervisorCounters {
    pub last_command_seq: u64,
    pub commands_accepted: u64,
    pub commands_rejected: u64,
    pub commands_discontinuous: u64,
    pub hold_periods: u64,
    pub states_unanswered: u64,
}

/// Validation, watchdog and counters of one robot side.
#[derive(Debug, Clone)]
pub struct Supervisor {
    limits: CommandLimits,
    watchdog: Watchdog,
    watchdog_timeout_s: f64,
    dt_s: f64,
    /// The command in force and when (robot clock, s) it was accepted; before the first
    /// command, the robot's standing pose at time 0.
    last: (WholeBodyCommand, f64),
    accepted_any: bool,
    counters: SupervisorCounters,
}

impl Supervisor {
    /// `standing` describes the robot's pose at start (height and arm targets where the robot
    /// is): the first command is checked for continuity against it.
    pub fn new(
        limits: CommandLimits,
        watchdog_timeout_s: f64,
        dt_s: f64,
        standing: WholeBodyCommand,
    ) -> Self {
        Self {
            limits,
            watchdog: Watchdog::new(watchdog_timeout_s),
            watchdog_timeout_s,
            dt_s,
            last: (standing, 0.0),
            accepted_any: false,
            counters: SupervisorCounters::default(),
        }
    }

    pub fn limits(&self) -> &CommandLimits {
        &self.limits
    }

    pub fn counters(&self) -> SupervisorCounters {
        self.counters
    }

    pub fn watchdog(&self) -> &Watchdog {
        &self.watchdog
    }

    /// The last accepted command (or the standing pose before any).
    pub fn last_command(&self) -> &WholeBodyCommand {
        &self.last.0
    }

    /// Offers `cmd` at robot time `now_s`.
    pub fn offer(&mut self, cmd: &WholeBodyCommand, now_s: f64) -> Result<(), CommandRejection> {
        let verdict = self.verdict(cmd, now_s);
        match &verdict {
            Ok(()) => {
                self.last = (*cmd, now_s);
                self.accepted_any = true;
                self.counters.commands_accepted += 1;
                self.counters.last_command_seq = cmd.header.seq;
                self.watchdog.feed(now_s);
            }
            Err(e) => {
                self.counters.commands_rejected += 1;
                if matches!(e, CommandRejection::Discontinuous { .. }) {
                    self.counters.commands_discontinuous += 1;
                }
            }
        }
        verdict
    }

    fn verdict(&self, cmd: &WholeBodyCommand, now_s: f64) -> Result<(), CommandRejection> {
        self.limits.check(cmd)?;
        if self.accepted_any && cmd.header.seq == self.counters.last_command_seq {
            return Err(CommandRejection::Duplicate(cmd.header.seq));
        }
        // A command answers a state and acts from the next period on: at least one period has
        // passed since the previous one. At most the watchdog's timeout counts: beyond it the
        // robot holds the last targets, so a jump is a jump however long ago they came.
        let elapsed_s = (now_s - self.last.1).clamp(self.dt_s, self.watchdog_timeout_s);
        // Standing by or held, the base is at rest or braking on its own: its shaping takes it
        // from wherever it is, so only the position targets (height, arm) must be continuous.
        let moving = self.watchdog.state() == Supervision::Tracking;
        let mut reference = self.last.0;
        if !moving {
            reference.forward_speed_mps = cmd.forward_speed_mps;
            reference.yaw_rate_radps = cmd.yaw_rate_radps;
        }
        self.limits.check_continuity(cmd, &reference, elapsed_s)
    }

    /// Advances the watchdog to `now_s` (once per period) and says what to do.
    pub fn update(&mut self, now_s: f64) -> Directive<'_> {
        match self.watchdog.update(now_s) {
            Supervision::Standby => Directive::Standby,
            Supervision::Tracking => Directive::Track(&self.last.0),
            Supervision::Hold => {
                self.counters.hold_periods += 1;
                Directive::Hold(&self.last.0)
            }
        }
    }

    /// After an operator reset of a fault that froze the arm and stopped the base: the arm is
    /// where the fault left it, not where the last accepted command put it. The next command's
    /// arm targets are checked for continuity against the measured angles from `now_s` on (the
    /// base's speeds need none: its reference shaping ramps them from where the base is).
    pub fn reseat(&mut self, measured_arm_q_rad: &[f64; shared_types::N_ARM], now_s: f64) {
        self.last.0.arm_q_rad = *measured_arm_q_rad;
        self.last.1 = now_s;
    }

    /// The state just published got no answering command in time.
    pub fn note_unanswered(&mut self) {
        self.counters.states_unanswered += 1;
    }

    /// Writes the counters and the hold flag into `out` (other flags untouched).
    pub fn fill(&self, out: &mut RobotState) {
        let c = &self.counters;
        out.last_command_seq = c.last_command_seq;
        out.commands_accepted = c.commands_accepted;
        out.commands_rejected = c.commands_rejected;
        out.commands_discontinuous = c.commands_discontinuous;
        out.watchdog_trips = self.watchdog.trips();
        out.hold_periods = c.hold_periods;
        out.states_unanswered = c.states_unanswered;
        if self.watchdog.state() == Supervision::Hold {
            out.flags |= robot_flags::WATCHDOG_HOLD;
        } else {
            out.flags &= !robot_flags::WATCHDOG_HOLD;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::config::Config;
    use shared_types::contract::{ArmJointLimits, RobotBounds};
    use shared_types::N_ARM;

    fn supervisor() -> Supervisor {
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
        let limits = CommandLimits::new(&Config::default(), &bounds);
        let standing = WholeBodyCommand {
            body_height_m: 0.28,
            ..WholeBodyCommand::default()
        };
        Supervisor::new(limits, 0.05, 0.001, standing)
    }

    fn cmd(seq: u64, arm0: f64) -> WholeBodyCommand {
        let mut c = WholeBodyCommand {
            body_height_m: 0.28,
            ..WholeBodyCommand::default()
        };
        c.header.seq = seq;
        c.arm_q_rad[0] = arm0;
        c
    }

    /// After a reset the measured arm, not the last command, is what the next command must
    /// continue: the planner's reference that ran on during the fault is a jump.
    #[test]
    fn a_reset_reseats_continuity_on_the_measured_arm() {
        let mut s = supervisor();
        let mut t = 0.0;
        for k in 1..=300u64 {
            t = k as f64 * 1e-3;
            s.offer(&cmd(k, t), t).expect("a smooth ramp");
        }
        // The arm froze at 0.1 rad (a fault); the last command said 0.3.
        let mut measured = [0.0; N_ARM];
        measured[0] = 0.1;
        s.reseat(&measured, t + 0.5);
        let e = s
            .offer(&cmd(301, 0.3), t + 0.501)
            .expect_err("a jump from 0.1");
        assert!(
            matches!(
                e,
                CommandRejection::Discontinuous {
                    field: "arm_q_rad",
                    ..
                }
            ),
            "{e:?}"
        );
        s.offer(&cmd(302, 0.1), t + 0.502)
            .expect("continues the measured arm");
    }

    #[test]
    fn toggling_targets_are_rejected_and_the_last_valid_one_stays() {
        let mut s = supervisor();
        assert_eq!(s.offer(&cmd(1, 0.001), 0.001), Ok(()));
        let toggled = s.offer(&cmd(2, 2.0), 0.002);
        assert!(matches!(
            toggled,
            Err(CommandRejection::Discontinuous { .. })
        ));
        assert_eq!(s.last_command().arm_q_rad[0], 0.001);
        assert_eq!(s.offer(&cmd(3, 0.003), 0.003), Ok(()));
        let c = s.counters();
        assert_eq!((c.commands_accepted, c.commands_rejected), (2, 1));
        assert_eq!(c.commands_discontinuous, 1);
        assert_eq!(
            s.offer(&cmd(3, 0.003), 0.004),
            Err(CommandRejection::Duplicate(3))
        );
    }

    #[test]
    fn the_watchdog_holds_and_counts_hold_periods() {
        let mut s = supervisor();
        assert_eq!(s.update(0.0), Directive::Standby);
        s.offer(&cmd(1, 0.0), 0.0).expect("valid");
        assert!(matches!(s.update(0.01), Directive::Track(_)));
        assert!(matches!(s.update(0.06), Directive::Hold(_)));
        assert!(matches!(s.update(0.061), Directive::Hold(_)));
        let mut state = RobotState::default();
        s.fill(&mut state);
        assert_eq!((state.hold_periods, state.watchdog_trips), (2, 1));
        assert_ne!(state.flags & robot_flags::WATCHDOG_HOLD, 0);
    }
}
