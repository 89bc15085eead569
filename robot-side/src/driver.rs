//! The driver loop: a [`RobotSide`] against its state and command ports.
//!
//! * [`Pace::Lockstep`]: publish state k, wait for the command answering k, advance.
//!   Deterministic and as fast as the machine allows. Before the first command the robot side
//!   does not advance at all (a run starts at a defined state, whenever its planner comes up).
//!   Once commands flowed, a planner that does not answer within the command timeout counts as
//!   silent: the robot side then advances on real-time deadlines with its watchdog holding the
//!   robot, and returns to lockstep as soon as commands come back.
//! * [`Pace::Realtime`]: advance on absolute deadlines of the period, offering the newest
//!   command that arrived during the period (the last one stays in force otherwise).
//!
//! The ports and the clock are traits, so the loop runs over iceoryx2 in the services and
//! in-process in tests.

use std::time::Duration;

use shared_types::clock::PacingClock;
use shared_types::contract::CommandRejection;
use shared_types::msg::{RobotState, WholeBodyCommand};

use crate::side::RobotSide;

/// An error of a port (IPC), boxed: the driver only passes it on.
pub type PortError = Box<dyn std::error::Error + Send + Sync>;

/// Pacing of the driver.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    Lockstep,
    Realtime,
}

/// Where the driver publishes states.
pub trait StatePort {
    /// Publishes `state` with a fresh header; returns its sequence number.
    fn publish(&mut self, state: &RobotState) -> Result<u64, PortError>;
    /// Hands the last published state to receivers that connected after it was published
    /// (lockstep publishes the state awaiting the first answer only once).
    fn reconnect(&mut self) -> Result<(), PortError> {
        Ok(())
    }
}

/// What a wait on the command port gave. The command is held by value on purpose: boxing it
/// would allocate every period.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Received {
    Command(WholeBodyCommand),
    TimedOut,
    /// A signal interrupted the wait.
    Interrupted,
}

/// Where the driver takes commands from.
pub trait CommandPort {
    /// Waits up to `timeout` for a command; the newest pending one if several are.
    fn wait(&mut self, timeout: Duration) -> Result<Received, PortError>;
    /// The newest pending command, never blocking.
    fn try_latest(&mut self) -> Result<Option<WholeBodyCommand>, PortError>;
}

/// Why the driver stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum DriverError<E: std::error::Error + 'static> {
    #[error("publishing the robot state")]
    Publish(#[source] PortError),
    #[error("receiving commands")]
    Receive(#[source] PortError),
    #[error("robot side")]
    Robot(#[source] E),
}

/// Something the caller may want to log, returned by [`Driver::period`].
#[derive(Debug, Clone, PartialEq)]
pub enum PeriodEvent {
    /// A command was rejected (the last valid one stays in force).
    Rejected { seq: u64, why: CommandRejection },
    /// Lockstep: no command answered `state_seq` within the timeout; holding on real time.
    PlannerSilent { state_seq: u64 },
    /// Commands are back after a silence.
    PlannerBack,
    /// Lockstep: still waiting for the first command (the robot does not advance).
    WaitingForFirstCommand,
    /// Real time: a wake-up was later than a whole period; the deadline grid restarted.
    LateWake { late_ns: u64 },
}

/// Counters of the driver.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct DriverStats {
    pub periods: u64,
    pub silent_periods: u64,
    pub late_wakes: u64,
}

/// Runs one robot side.
pub struct Driver<R: RobotSide> {
    robot: R,
    pace: Pace,
    dt_ns: u64,
    command_timeout: Duration,
    state: RobotState,
    peer_silent: bool,
    commands_seen: bool,
    /// Lockstep: the published state still waiting for its answer (not published again, so
    /// the sequence numbers do not depend on how long the planner took to come up).
    awaiting_seq: Option<u64>,
    next_deadline_ns: Option<u64>,
    stats: DriverStats,
    events: Vec<PeriodEvent>,
}

impl<R: RobotSide> Driver<R> {
    pub fn new(robot: R, pace: Pace, dt_s: f64, command_timeout: Duration) -> Self {
        Self {
            robot,
            pace,
            dt_ns: (dt_s * 1e9).round() as u64,
            command_timeout,
            state: RobotState::default(),
            peer_silent: false,
            commands_seen: false,
            awaiting_seq: None,
            next_deadline_ns: None,
            stats: DriverStats::default(),
            // Bounded by the events one period can produce.
            events: Vec::with_capacity(8),
        }
    }

    pub fn robot(&self) -> &R {
        &self.robot
    }

    pub fn robot_mut(&mut self) -> &mut R {
        &mut self.robot
    }

    pub fn stats(&self) -> DriverStats {
        self.stats
    }

    /// Consumes the driver, returning the robot side.
    pub fn into_robot(self) -> R {
        self.robot
    }

    fn offer(&mut self, cmd: &WholeBodyCommand) {
        self.commands_seen = true;
        if let Err(why) = self.robot.offer(cmd) {
            if self.events.len() < self.events.capacity() {
                self.events.push(PeriodEvent::Rejected {
                    seq: cmd.header.seq,
                    why,
                });
            }
        }
    }

    /// One period: publish the state, take the command(s), advance. The events of the period
    /// are returned for logging (valid until the next call).
    pub fn period(
        &mut self,
        states: &mut impl StatePort,
        commands: &mut impl CommandPort,
        clock: &impl PacingClock,
    ) -> Result<&[PeriodEvent], DriverError<R::Error>> {
        self.events.clear();
        let seq = match self.awaiting_seq.take() {
            Some(seq) => {
                states.reconnect().map_err(DriverError::Publish)?;
                seq
            }
            None => {
                self.robot.fill_state(&mut self.state);
                states.publish(&self.state).map_err(DriverError::Publish)?
            }
        };

        if self.pace == Pace::Lockstep && !self.peer_silent {
            if !self.await_answer(seq, commands, clock)? {
                self.awaiting_seq = Some(seq);
                return Ok(&self.events);
            }
        } else {
            self.paced_period(commands, clock)?;
        }
        self.robot.advance().map_err(DriverError::Robot)?;
        self.stats.periods += 1;
        Ok(&self.events)
    }

    /// Lockstep: waits for the command answering `seq`. `false` if the robot must not advance
    /// (no command ever arrived, or a signal interrupted the wait).
    fn await_answer(
        &mut self,
        seq: u64,
        commands: &mut impl CommandPort,
        clock: &impl PacingClock,
    ) -> Result<bool, DriverError<R::Error>> {
        let deadline = clock
            .now_ns()
            .saturating_add(self.command_timeout.as_nanos() as u64);
        loop {
            let left = deadline.saturating_sub(clock.now_ns());
            match commands
                .wait(Duration::from_nanos(left))
                .map_err(DriverError::Receive)?
            {
                Received::Command(cmd) => {
                    self.offer(&cmd);
                    if cmd.answers_state_seq >= seq {
                        return Ok(true);
                    }
                }
                Received::TimedOut if !self.commands_seen => {
                    self.events.push(PeriodEvent::WaitingForFirstCommand);
                    return Ok(false);
                }
                Received::TimedOut => {
                    self.robot.note_unanswered();
                    self.peer_silent = true;
                    self.stats.silent_periods += 1;
                    self.next_deadline_ns = Some(clock.now_ns().saturating_add(self.dt_ns));
                    self.events
                        .push(PeriodEvent::PlannerSilent { state_seq: seq });
                    return Ok(true);
                }
                Received::Interrupted => return Ok(false),
            }
        }
    }

    /// Real time (or a silent planner in lockstep): sleep to the deadline, take the newest
    /// command.
    fn paced_period(
        &mut self,
        commands: &mut impl CommandPort,
        clock: &impl PacingClock,
    ) -> Result<(), DriverError<R::Error>> {
        let deadline = *self
            .next_deadline_ns
            .get_or_insert_with(|| clock.now_ns().saturating_add(self.dt_ns));
        clock.sleep_until_ns(deadline);
        let now = clock.now_ns();
        let mut next = deadline + self.dt_ns;
        if now > next {
            // Do not try to catch up a burst of missed periods: restart the grid.
            self.stats.late_wakes += 1;
            self.events.push(PeriodEvent::LateWake {
                late_ns: now - deadline,
            });
            next = now + self.dt_ns;
        }
        self.next_deadline_ns = Some(next);
        match commands.try_latest().map_err(DriverError::Receive)? {
            Some(cmd) => {
                self.offer(&cmd);
                if self.peer_silent {
                    self.peer_silent = false;
                    self.events.push(PeriodEvent::PlannerBack);
                    if self.pace == Pace::Lockstep {
                        self.next_deadline_ns = None;
                    }
                }
            }
            None => {
                self.robot.note_unanswered();
                if self.peer_silent {
                    self.stats.silent_periods += 1;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::clock::MonotonicClock;
    use std::cell::Cell;
    use std::collections::VecDeque;

    /// A robot that counts what happens to it.
    #[derive(Default)]
    struct Counting {
        time_s: f64,
        accepted: u64,
        unanswered: u64,
    }

    impl RobotSide for Counting {
        type Error = std::convert::Infallible;
        fn time_s(&self) -> f64 {
            self.time_s
        }
        fn offer(&mut self, _cmd: &WholeBodyCommand) -> Result<(), CommandRejection> {
            self.accepted += 1;
            Ok(())
        }
        fn advance(&mut self) -> Result<(), Self::Error> {
            self.time_s += 0.001;
            Ok(())
        }
        fn fill_state(&self, out: &mut RobotState) {
            out.time_s = self.time_s;
        }
        fn note_unanswered(&mut self) {
            self.unanswered += 1;
        }
    }

    #[derive(Default)]
    struct Published(Vec<RobotState>, u32);
    impl StatePort for Published {
        fn publish(&mut self, state: &RobotState) -> Result<u64, PortError> {
            self.0.push(*state);
            Ok(self.0.len() as u64)
        }
        fn reconnect(&mut self) -> Result<(), PortError> {
            self.1 += 1;
            Ok(())
        }
    }

    /// Commands scripted per wait: `Some(answering seq)` or a timeout.
    struct Script(VecDeque<Option<u64>>);
    impl CommandPort for Script {
        fn wait(&mut self, _timeout: Duration) -> Result<Received, PortError> {
            Ok(match self.0.pop_front().flatten() {
                Some(seq) => Received::Command(WholeBodyCommand {
                    answers_state_seq: seq,
                    ..WholeBodyCommand::default()
                }),
                None => Received::TimedOut,
            })
        }
        fn try_latest(&mut self) -> Result<Option<WholeBodyCommand>, PortError> {
            Ok(self.0.pop_front().flatten().map(|seq| WholeBodyCommand {
                answers_state_seq: seq,
                ..WholeBodyCommand::default()
            }))
        }
    }

    /// A clock that jumps to whatever deadline it is asked to sleep to.
    #[derive(Default)]
    struct Manual(Cell<u64>);
    impl MonotonicClock for Manual {
        fn now_ns(&self) -> u64 {
            self.0.get()
        }
    }
    impl PacingClock for Manual {
        fn sleep_until_ns(&self, deadline_ns: u64) {
            self.0.set(self.0.get().max(deadline_ns));
        }
    }

    #[test]
    fn lockstep_waits_for_the_first_command_then_falls_back_to_real_time_when_silent() {
        let mut d = Driver::new(
            Counting::default(),
            Pace::Lockstep,
            0.001,
            Duration::from_millis(10),
        );
        let mut states = Published::default();
        // No planner yet, then answers to states 1 and 2, then silence, then back.
        let mut commands = Script(VecDeque::from([
            None,
            Some(1),
            Some(2),
            None,
            None,
            Some(4),
        ]));
        let clock = Manual::default();
        let ev = d
            .period(&mut states, &mut commands, &clock)
            .unwrap()
            .to_vec();
        assert_eq!(ev, [PeriodEvent::WaitingForFirstCommand]);
        assert_eq!(d.robot().time_s, 0.0, "no advance before the first command");
        d.period(&mut states, &mut commands, &clock).unwrap();
        d.period(&mut states, &mut commands, &clock).unwrap();
        let ev = d
            .period(&mut states, &mut commands, &clock)
            .unwrap()
            .to_vec();
        assert_eq!(ev, [PeriodEvent::PlannerSilent { state_seq: 3 }]);
        // Silent: a real-time period with no command, then the planner is back.
        d.period(&mut states, &mut commands, &clock).unwrap();
        let ev = d
            .period(&mut states, &mut commands, &clock)
            .unwrap()
            .to_vec();
        assert_eq!(ev, [PeriodEvent::PlannerBack]);
        let r = d.robot();
        assert_eq!((r.accepted, r.unanswered), (3, 2));
        assert_eq!(d.stats().periods, 5);
        // The state waiting for the first command was published once and handed again to
        // late receivers.
        assert_eq!(states.0.len(), 5);
        assert_eq!(states.1, 1);
        assert_eq!((states.0[0].time_s, states.0[1].time_s), (0.0, 0.001));
    }
}
