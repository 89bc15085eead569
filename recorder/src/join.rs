//! Robot states, commands and planner statuses joined into cycles.
//!
//! Every robot state is a cycle. The planner answers a state with a command and then a status
//! naming it (`answers_state_seq`), or not at all (a state overtaken by a newer one before the
//! planner woke). [`CycleJoin`] takes the three streams in whatever order they arrive (a live
//! run drains them in turns, a recording holds them in the order a recorder drained them) and
//! hands out the cycles in state order as soon as each is decided:
//!
//! * answered: its status and its command have arrived;
//! * unanswered: a status for a later state has arrived but none for it (statuses come in
//!   order), or more states wait than the join holds (the oldest has waited a whole
//!   [`CycleJoin::new`] capacity of periods).
//!
//! [`CycleJoin::flush`] decides the rest at the end. Memory is fixed: the three queues are
//! bounded rings. Plain data in, no clock: the join is the same in `tita run`, `tita plot` and
//! the tests.

use std::collections::VecDeque;

use shared_types::msg::{PlannerStatus, RobotState, WholeBodyCommand};

/// One robot state and, when the planner answered it, the answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cycle {
    pub state: RobotState,
    /// The planner's status for the state; `None`: unanswered.
    pub status: Option<PlannerStatus>,
    /// The command answering the state (an answered cycle whose command was not seen has
    /// none).
    pub command: Option<WholeBodyCommand>,
}

/// The join; see the module documentation.
#[derive(Debug, Clone)]
pub struct CycleJoin {
    states: VecDeque<RobotState>,
    commands: VecDeque<WholeBodyCommand>,
    statuses: VecDeque<PlannerStatus>,
    capacity: usize,
}

/// Pushes `v` onto `q`, dropping the oldest element when `q` holds `capacity`.
fn push_bounded<T>(q: &mut VecDeque<T>, v: T, capacity: usize) -> Option<T> {
    let dropped = (q.len() >= capacity).then(|| q.pop_front()).flatten();
    q.push_back(v);
    dropped
}

impl CycleJoin {
    /// A join holding up to `capacity` (at least 1) states, commands and statuses.
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        Self {
            states: VecDeque::with_capacity(capacity),
            commands: VecDeque::with_capacity(capacity),
            statuses: VecDeque::with_capacity(capacity),
            capacity,
        }
    }

    /// Takes a robot state; a state pushed out of a full join is handed to `out` as
    /// unanswered.
    pub fn state(&mut self, s: RobotState, out: &mut impl FnMut(Cycle)) {
        if let Some(old) = push_bounded(&mut self.states, s, self.capacity) {
            out(Cycle {
                state: old,
                status: None,
                command: None,
            });
        }
    }

    /// Takes a command.
    pub fn command(&mut self, c: WholeBodyCommand) {
        push_bounded(&mut self.commands, c, self.capacity);
    }

    /// Takes a planner status.
    pub fn status(&mut self, s: PlannerStatus) {
        push_bounded(&mut self.statuses, s, self.capacity);
    }

    /// Hands every decided cycle to `out`, in state order, at most `limit` of them.
    pub fn drain(&mut self, limit: u64, out: &mut impl FnMut(Cycle)) -> u64 {
        self.hand_out(limit, false, out)
    }

    /// Hands every remaining cycle to `out` (at most `limit`): answered where a status came,
    /// unanswered otherwise.
    pub fn flush(&mut self, limit: u64, out: &mut impl FnMut(Cycle)) -> u64 {
        self.hand_out(limit, true, out)
    }

    /// States waiting for their answer.
    pub fn pending(&self) -> usize {
        self.states.len()
    }

    fn hand_out(&mut self, limit: u64, at_end: bool, out: &mut impl FnMut(Cycle)) -> u64 {
        let mut n = 0;
        while n < limit {
            let Some(state) = self.states.front().copied() else {
                break;
            };
            let seq = state.header.seq;
            // Answers to states that were never seen, or already handed out, are of no use.
            while self
                .statuses
                .front()
                .is_some_and(|s| s.answers_state_seq < seq)
            {
                self.statuses.pop_front();
            }
            while self
                .commands
                .front()
                .is_some_and(|c| c.answers_state_seq < seq)
            {
                self.commands.pop_front();
            }
            let status = self.statuses.front().copied();
            let command = self
                .commands
                .front()
                .filter(|c| c.answers_state_seq == seq)
                .copied();
            let later_command = self.commands.iter().any(|c| c.answers_state_seq > seq);
            let cycle = match status {
                Some(st) if st.answers_state_seq == seq => {
                    if command.is_none() && !later_command && !at_end {
                        // The command is published before the status: in the input it may
                        // still come.
                        break;
                    }
                    self.statuses.pop_front();
                    Cycle {
                        state,
                        status: Some(st),
                        command,
                    }
                }
                Some(_) => Cycle {
                    state,
                    status: None,
                    command: None,
                },
                None if at_end => Cycle {
                    state,
                    status: None,
                    command: None,
                },
                None => break,
            };
            self.states.pop_front();
            if cycle.command.is_some() {
                self.commands.pop_front();
            }
            out(cycle);
            n += 1;
        }
        n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shared_types::msg::Header;

    fn state(seq: u64) -> RobotState {
        RobotState {
            header: Header::new(seq, seq * 1000),
            time_s: seq as f64,
            ..RobotState::default()
        }
    }

    fn command(seq: u64) -> WholeBodyCommand {
        WholeBodyCommand {
            answers_state_seq: seq,
            forward_speed_mps: seq as f64 / 10.0,
            ..WholeBodyCommand::default()
        }
    }

    fn status(seq: u64) -> PlannerStatus {
        PlannerStatus {
            answers_state_seq: seq,
            ..PlannerStatus::default()
        }
    }

    /// (state seq, answered, command seen).
    fn run(join: &mut CycleJoin, at_end: bool) -> Vec<(u64, bool, bool)> {
        let mut v = Vec::new();
        let mut out =
            |c: Cycle| v.push((c.state.header.seq, c.status.is_some(), c.command.is_some()));
        if at_end {
            join.flush(u64::MAX, &mut out);
        } else {
            join.drain(u64::MAX, &mut out);
        }
        v
    }

    #[test]
    fn states_come_out_in_order_with_their_answers() {
        let mut j = CycleJoin::new(16);
        let mut none = |_: Cycle| panic!("nothing overflows");
        for k in 1..=3 {
            j.state(state(k), &mut none);
        }
        // State 2 was overtaken: the planner answered 1 and 3.
        for k in [1, 3] {
            j.command(command(k));
            j.status(status(k));
        }
        assert_eq!(
            run(&mut j, false),
            [(1, true, true), (2, false, false), (3, true, true)]
        );
        assert_eq!(j.pending(), 0);
    }

    #[test]
    fn a_status_ahead_of_its_state_and_command_waits_for_them() {
        // A recording may hold the status first: the recorder drained the statuses first.
        let mut j = CycleJoin::new(16);
        let mut none = |_: Cycle| panic!("nothing overflows");
        j.status(status(1));
        assert!(run(&mut j, false).is_empty());
        j.state(state(1), &mut none);
        assert!(run(&mut j, false).is_empty(), "the command may still come");
        j.command(command(1));
        assert_eq!(run(&mut j, false), [(1, true, true)]);
    }

    #[test]
    fn an_unanswered_state_waits_until_a_later_status_says_so() {
        let mut j = CycleJoin::new(16);
        let mut none = |_: Cycle| panic!("nothing overflows");
        j.state(state(5), &mut none);
        j.state(state(6), &mut none);
        assert!(run(&mut j, false).is_empty(), "5 may still be answered");
        j.command(command(6));
        j.status(status(6));
        assert_eq!(run(&mut j, false), [(5, false, false), (6, true, true)]);
    }

    #[test]
    fn a_full_join_hands_out_its_oldest_state_as_unanswered() {
        let mut j = CycleJoin::new(2);
        let mut out = Vec::new();
        for k in 1..=3 {
            j.state(state(k), &mut |c| out.push(c.state.header.seq));
        }
        assert_eq!(out, [1]);
        assert_eq!(j.pending(), 2);
    }

    #[test]
    fn flush_decides_the_rest_and_limits_are_kept() {
        let mut j = CycleJoin::new(16);
        let mut none = |_: Cycle| panic!("nothing overflows");
        for k in 1..=4 {
            j.state(state(k), &mut none);
        }
        j.status(status(2));
        let mut n = 0;
        assert_eq!(j.drain(1, &mut |_| n += 1), 1);
        assert_eq!(n, 1);
        // 2 has a status but no command: at the end it is answered without one.
        assert_eq!(
            run(&mut j, true),
            [(2, true, false), (3, false, false), (4, false, false)]
        );
    }
}
