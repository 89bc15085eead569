//! Replaying a recording through the planner node, and comparing what it answers with what was
//! recorded, as the recording streams by.
//!
//! [`Replay`] takes the recorded samples in file order ([`Replay::push`]) and feeds the tasks
//! and robot states, in the order the planner service took them, through a [`PlannerNode`]
//! built from a configuration (the recorded one, possibly with an overlay): no services, as
//! fast as the CPU allows, in the memory of a short window whatever the recording's length.
//! The order is reconstructed from the recording alone:
//!
//! * a state was planned if a command answering it was recorded (the others were overtaken by
//!   a newer state before the planner woke, as the latest-value state service allows);
//! * a task is handed to the node before the first planned state whose command was stamped
//!   after the task (the service drains its tasks between receiving a state and answering it);
//! * a robot side silent for longer than the service's state timeout between the planner's
//!   last answer and the next state is a silence ([`PlannerNode::on_silence`]).
//!
//! A state is decided once the recording has moved [`ReplayOptions::window_ns`] of log time
//! past it: samples of different services are logged in the order the recorder drained them,
//! which may differ from their stamps by up to a few drain periods, never by a second.
//!
//! Each produced command is compared with the recorded one as a whole value: their CDR
//! encodings, header left out, byte for byte (so every field, present and future, counts, and
//! NaN, −0.0 and subnormals compare by their bits). The fields that differ are named from the
//! command's CDR layout. Same configuration, same messages: the node is deterministic, so a
//! replay of a complete recording is bit-identical.

use std::collections::VecDeque;

use planner_svc::node::{Answer, PlannerNode};
use planner_svc::PlannerError;
use recorder::cdr::{self, MessageLayout};
use recorder::Sample;
use serde::Serialize;
use shared_types::clock::MonotonicClock;
use shared_types::config::Config;
use shared_types::msg::{Header, PlannerStatus, RobotState, Task, WholeBodyCommand};

/// The planner service's default state timeout (`planner-svc --state-timeout-ms`), ns.
pub const DEFAULT_STATE_TIMEOUT_NS: u64 = 500_000_000;
/// How far the recording must have moved past a state before it is decided, ns.
pub const DEFAULT_WINDOW_NS: u64 = 1_000_000_000;

/// The first difference between a replayed and a recorded command.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Divergence {
    /// Index of the compared cycle (0: the first planned state of the recording).
    pub cycle: u64,
    /// Sequence number of the robot state the two commands answer.
    pub state_seq: u64,
    /// Robot time of that state, s.
    pub time_s: f64,
    /// The first field that differs (`arm_q_rad[1]`, `forward_speed_mps`, ...), in the
    /// command's field order.
    pub field: String,
    /// The recorded value.
    pub recorded: f64,
    /// The replayed value.
    pub replayed: f64,
    /// Every field that differs in that cycle.
    pub fields: Vec<String>,
}

/// What a replay did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// Every replayed command equals the recorded one, bit for bit.
    pub identical: bool,
    /// Commands compared.
    pub compared: u64,
    /// Recorded states the planner did not answer (overtaken by a newer state), not replayed.
    pub states_not_planned: u64,
    /// Tasks handed to the node (accepted or not).
    pub tasks: u64,
    /// Silences of the robot side found in the stamps.
    pub silences: u64,
    /// The recording starts after the planner's first cycle (a recorder attached to running
    /// services): the planner's state before it is not in the file, so the first commands
    /// differ by construction.
    pub starts_mid_run: bool,
    /// Commands that differ.
    pub divergent_cycles: u64,
    /// The first difference.
    pub first_divergence: Option<Divergence>,
}

/// One replayed cycle, handed to the caller as it is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReplayedCycle<'a> {
    /// The recorded state the cycle planned from.
    pub state: &'a RobotState,
    /// The command the recording holds for it.
    pub recorded: &'a WholeBodyCommand,
    /// The command the replay produced (default when the node did not answer).
    pub command: &'a WholeBodyCommand,
    /// The status the replay produced.
    pub status: &'a PlannerStatus,
}

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    #[error("the planner could not be built")]
    Build(#[source] PlannerError),
    #[error("planner cycle for state {seq} failed")]
    Cycle {
        seq: u64,
        #[source]
        source: PlannerError,
    },
    #[error("the command's CDR layout")]
    Layout(#[from] recorder::cdr::LayoutError),
    #[error("encoding a command to compare it")]
    Encode(#[from] cdr_encoding::Error),
    #[error("the recording holds no command: nothing to compare (was the planner running?)")]
    NoCommands,
}

/// Options of a replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReplayOptions {
    /// A robot side silent longer than this is a silence, ns.
    pub state_timeout_ns: u64,
    /// How far past a state the recording must be before it is decided, ns.
    pub window_ns: u64,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            state_timeout_ns: DEFAULT_STATE_TIMEOUT_NS,
            window_ns: DEFAULT_WINDOW_NS,
        }
    }
}

/// A replay in progress.
pub struct Replay {
    node: PlannerNode,
    opts: ReplayOptions,
    /// States not decided yet, by sequence number.
    states: VecDeque<RobotState>,
    /// Recorded commands not matched yet, in the order of the states they answer.
    commands: VecDeque<WholeBodyCommand>,
    /// Tasks not handed over yet, by stamp.
    tasks: VecDeque<Task>,
    /// The newest log time read.
    horizon_ns: u64,
    last_answer_ns: Option<u64>,
    least_cycles: Option<u64>,
    report: ReplayReport,
    command: WholeBodyCommand,
    status: PlannerStatus,
    layout: MessageLayout,
    recorded_bytes: Vec<u8>,
    replayed_bytes: Vec<u8>,
    any_command: bool,
}

impl std::fmt::Debug for Replay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Replay")
            .field("report", &self.report)
            .finish_non_exhaustive()
    }
}

/// Inserts `v` keeping `q` ordered by `key` (values nearly always come in order: appended).
fn insert_ordered<T>(q: &mut VecDeque<T>, v: T, key: impl Fn(&T) -> u64) {
    let k = key(&v);
    let at = q.iter().rposition(|x| key(x) <= k).map_or(0, |i| i + 1);
    q.insert(at, v);
}

impl Replay {
    /// A replay through a planner node built from `cfg` and `urdf`.
    pub fn new(cfg: &Config, urdf: &str, opts: ReplayOptions) -> Result<Self, ReplayError> {
        Ok(Self {
            node: PlannerNode::new(cfg, urdf).map_err(ReplayError::Build)?,
            opts,
            states: VecDeque::with_capacity(4096),
            commands: VecDeque::with_capacity(4096),
            tasks: VecDeque::new(),
            horizon_ns: 0,
            last_answer_ns: None,
            least_cycles: None,
            report: ReplayReport {
                identical: true,
                compared: 0,
                states_not_planned: 0,
                tasks: 0,
                silences: 0,
                starts_mid_run: false,
                divergent_cycles: 0,
                first_divergence: None,
            },
            command: WholeBodyCommand::default(),
            status: PlannerStatus::default(),
            layout: MessageLayout::of::<WholeBodyCommand>()?,
            recorded_bytes: Vec::with_capacity(512),
            replayed_bytes: Vec::with_capacity(512),
            any_command: false,
        })
    }

    /// Takes one recorded sample, logged at `log_time_ns`, and replays every state it lets
    /// the replay decide; each replayed cycle goes to `on_cycle`. `clock` times the cycles
    /// (only the statuses' timing fields depend on it).
    pub fn push(
        &mut self,
        log_time_ns: u64,
        sample: &Sample,
        clock: &dyn MonotonicClock,
        on_cycle: &mut dyn FnMut(ReplayedCycle<'_>),
    ) -> Result<(), ReplayError> {
        self.horizon_ns = self.horizon_ns.max(log_time_ns);
        match *sample {
            Sample::State(s) => insert_ordered(&mut self.states, s, |s| s.header.seq),
            Sample::Command(c) => {
                self.any_command = true;
                insert_ordered(&mut self.commands, c, |c| c.answers_state_seq);
            }
            Sample::Task(t) => insert_ordered(&mut self.tasks, t, |t| t.header.stamp_ns),
            Sample::Status(s) => {
                let cycles = s.solved_cycles + s.relaxed_cycles + s.failed_cycles;
                self.least_cycles = Some(self.least_cycles.map_or(cycles, |l| l.min(cycles)));
            }
        }
        self.decide(false, clock, on_cycle)
    }

    /// Decides what is left at the end of the recording and returns the report.
    pub fn finish(
        mut self,
        clock: &dyn MonotonicClock,
        on_cycle: &mut dyn FnMut(ReplayedCycle<'_>),
    ) -> Result<ReplayReport, ReplayError> {
        self.decide(true, clock, on_cycle)?;
        if !self.any_command {
            return Err(ReplayError::NoCommands);
        }
        self.report.starts_mid_run = self.least_cycles.is_some_and(|c| c > 1);
        Ok(self.report)
    }

    /// Replays the front states while the recording has moved far enough past them (or, at
    /// the end, all of them).
    fn decide(
        &mut self,
        at_end: bool,
        clock: &dyn MonotonicClock,
        on_cycle: &mut dyn FnMut(ReplayedCycle<'_>),
    ) -> Result<(), ReplayError> {
        while let Some(&state) = self.states.front() {
            let seq = state.header.seq;
            // Commands answering states the recording never held are of no use.
            while self
                .commands
                .front()
                .is_some_and(|c| c.answers_state_seq < seq)
            {
                self.commands.pop_front();
            }
            let answer = self
                .commands
                .front()
                .filter(|c| c.answers_state_seq == seq)
                .copied();
            let settled =
                |stamp_ns: u64| at_end || self.horizon_ns >= stamp_ns + self.opts.window_ns;
            match answer {
                Some(recorded) if settled(recorded.header.stamp_ns) => {
                    self.states.pop_front();
                    self.commands.pop_front();
                    self.replay(&state, &recorded, clock, on_cycle)?;
                }
                None if settled(state.header.stamp_ns)
                    || self
                        .commands
                        .front()
                        .is_some_and(|c| c.answers_state_seq > seq) =>
                {
                    self.states.pop_front();
                    self.report.states_not_planned += 1;
                }
                _ => return Ok(()),
            }
        }
        Ok(())
    }

    fn replay(
        &mut self,
        state: &RobotState,
        recorded: &WholeBodyCommand,
        clock: &dyn MonotonicClock,
        on_cycle: &mut dyn FnMut(ReplayedCycle<'_>),
    ) -> Result<(), ReplayError> {
        if let Some(last) = self.last_answer_ns {
            if state.header.stamp_ns.saturating_sub(last) > self.opts.state_timeout_ns {
                self.node.on_silence();
                self.report.silences += 1;
            }
        }
        while self
            .tasks
            .front()
            .is_some_and(|t| t.header.stamp_ns < recorded.header.stamp_ns)
        {
            if let Some(t) = self.tasks.pop_front() {
                // A refused task is refused again: the node counts it, as the service did.
                let _ = self.node.on_task(&t);
                self.report.tasks += 1;
            }
        }
        let wake_ns = clock.now_ns();
        let answer = self
            .node
            .on_state(state, wake_ns, clock, &mut self.command, &mut self.status)
            .map_err(|source| ReplayError::Cycle {
                seq: state.header.seq,
                source,
            })?;
        self.last_answer_ns = Some(recorded.header.stamp_ns);
        if answer != Answer::Answered {
            // The service sent nothing for this state either way; a recorded answer to it
            // means the replay took another path.
            self.command = WholeBodyCommand::default();
        }
        self.compare(state, recorded)?;
        self.report.compared += 1;
        on_cycle(ReplayedCycle {
            state,
            recorded,
            command: &self.command,
            status: &self.status,
        });
        Ok(())
    }

    /// Compares the replayed command with the recorded one, header left out.
    fn compare(
        &mut self,
        state: &RobotState,
        recorded: &WholeBodyCommand,
    ) -> Result<(), ReplayError> {
        let unstamped = |c: &WholeBodyCommand| WholeBodyCommand {
            header: Header::default(),
            ..*c
        };
        cdr::encode(&unstamped(recorded), &mut self.recorded_bytes)?;
        cdr::encode(&unstamped(&self.command), &mut self.replayed_bytes)?;
        if self.recorded_bytes == self.replayed_bytes {
            return Ok(());
        }
        self.report.identical = false;
        self.report.divergent_cycles += 1;
        if self.report.first_divergence.is_none() {
            let diff = differing_fields(&self.layout, &self.recorded_bytes, &self.replayed_bytes);
            if let Some((field, a, b)) = diff.first().cloned() {
                self.report.first_divergence = Some(Divergence {
                    cycle: self.report.compared,
                    state_seq: state.header.seq,
                    time_s: state.time_s,
                    field,
                    recorded: a,
                    replayed: b,
                    fields: diff.into_iter().map(|d| d.0).collect(),
                });
            }
        }
        Ok(())
    }
}

/// The fields whose bytes differ between two CDR encodings of one layout, in field order,
/// with both values.
pub fn differing_fields(
    layout: &MessageLayout,
    recorded: &[u8],
    replayed: &[u8],
) -> Vec<(String, f64, f64)> {
    let (a, b) = (&recorded[4..], &replayed[4..]);
    layout
        .leaves
        .iter()
        .filter(|l| a[l.offset..l.offset + l.size] != b[l.offset..l.offset + l.size])
        .map(|l| (l.path.clone(), l.value(a), l.value(b)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diff(a: &WholeBodyCommand, b: &WholeBodyCommand) -> Vec<(String, f64, f64)> {
        let layout = MessageLayout::of::<WholeBodyCommand>().expect("layout");
        let (mut x, mut y) = (Vec::new(), Vec::new());
        cdr::encode(a, &mut x).expect("encodes");
        cdr::encode(b, &mut y).expect("encodes");
        differing_fields(&layout, &x, &y)
    }

    #[test]
    fn a_changed_field_is_named_with_both_values() {
        let a = WholeBodyCommand::default();
        let mut b = a;
        b.arm_q_rad[1] = 0.5;
        b.mode = 3;
        let d = diff(&a, &b);
        let names: Vec<&str> = d.iter().map(|x| x.0.as_str()).collect();
        assert_eq!(names, ["arm_q_rad[1]", "mode"]);
        assert_eq!((d[0].1, d[0].2), (0.0, 0.5));
        // Bit for bit: -0.0 differs from 0.0, and a NaN from another NaN.
        b = a;
        b.q[0] = -0.0;
        b.qd[2] = f64::NAN;
        let mut c = b;
        c.qd[2] = f64::from_bits(f64::NAN.to_bits() ^ 1);
        assert_eq!(diff(&a, &b).len(), 2);
        assert_eq!(diff(&b, &c).len(), 1);
    }

    #[test]
    fn every_field_of_the_command_is_compared() {
        // The layout covers the whole struct: a change in any of its bytes is named.
        let layout = MessageLayout::of::<WholeBodyCommand>().expect("layout");
        let covered: usize = layout.leaves.iter().map(|l| l.size).sum();
        assert_eq!(covered, std::mem::size_of::<WholeBodyCommand>());
    }
}
