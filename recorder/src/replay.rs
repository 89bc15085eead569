//! Replaying a recording through the planner node, and comparing what it answers with what was
//! recorded.
//!
//! [`replay`] feeds the recorded tasks and robot states, in the order the planner service took
//! them, through a [`PlannerNode`] built from a configuration (the recorded one, possibly with
//! an overlay): no services, as fast as the CPU allows. The order is reconstructed from the
//! recording alone:
//!
//! * a state was planned if a command answering it was recorded (the others were overtaken by
//!   a newer state before the planner woke, as the latest-value state service allows);
//! * a task is handed to the node before the first planned state whose command was stamped
//!   after the task (the service drains its tasks between receiving a state and answering it);
//! * a robot side silent for longer than the service's state timeout between the planner's
//!   last answer and the next state is a silence ([`PlannerNode::on_silence`]).
//!
//! Each produced command is compared with the recorded one field by field, bit for bit (the
//! header, which the sender stamps, is left out). Same configuration, same messages: the node
//! is deterministic, so a replay of a complete recording is bit-identical.

use std::collections::HashMap;

use planner_svc::node::{Answer, PlannerNode};
use planner_svc::PlannerError;
use serde::Serialize;
use shared_types::clock::MonotonicClock;
use shared_types::config::Config;
use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};

use crate::reader::Recording;

/// The planner service's default state timeout (`planner-svc --state-timeout-ms`), ns.
pub const DEFAULT_STATE_TIMEOUT_NS: u64 = 500_000_000;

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

/// The replayed answers: one command and one status per planned state, with the state's stamp.
#[derive(Debug, Clone, Default)]
pub struct ReplayedAnswers {
    /// (stamp of the answered state, command), in order.
    pub commands: Vec<(u64, WholeBodyCommand)>,
    /// (stamp of the answered state, status), in order.
    pub statuses: Vec<(u64, PlannerStatus)>,
    /// The recorded command of each replayed one, in the same order.
    pub recorded: Vec<WholeBodyCommand>,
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
    #[error("the recording holds no command: nothing to compare (was the planner running?)")]
    NoCommands,
}

/// Options of a replay.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReplayOptions {
    /// A robot side silent longer than this is a silence, ns.
    pub state_timeout_ns: u64,
    /// Keep the replayed commands and statuses ([`ReplayedAnswers`]).
    pub keep_answers: bool,
}

impl Default for ReplayOptions {
    fn default() -> Self {
        Self {
            state_timeout_ns: DEFAULT_STATE_TIMEOUT_NS,
            keep_answers: false,
        }
    }
}

/// A command's fields (header excluded), in declaration order, as (name, value) pairs; the
/// integer fields as f64, which holds each exactly (sequence numbers stay below 2^53).
fn fields(c: &WholeBodyCommand) -> Vec<(String, f64)> {
    let mut out = Vec::with_capacity(64);
    let mut push = |name: &str, v: &[f64]| {
        if v.len() == 1 {
            out.push((name.to_owned(), v[0]));
        } else {
            for (i, x) in v.iter().enumerate() {
                out.push((format!("{name}[{i}]"), *x));
            }
        }
    };
    push("answers_state_seq", &[c.answers_state_seq as f64]);
    push("q", &c.q);
    push("qd", &c.qd);
    push("qdd", &c.qdd);
    push("forward_speed_mps", &[c.forward_speed_mps]);
    push("forward_accel_mps2", &[c.forward_accel_mps2]);
    push("yaw_rate_radps", &[c.yaw_rate_radps]);
    push("yaw_accel_radps2", &[c.yaw_accel_radps2]);
    push("body_height_m", &[c.body_height_m]);
    push("body_height_rate_mps", &[c.body_height_rate_mps]);
    push("arm_q_rad", &c.arm_q_rad);
    push("arm_qd_radps", &c.arm_qd_radps);
    push("arm_qdd_radps2", &c.arm_qdd_radps2);
    push("mode", &[f64::from(c.mode)]);
    push("reserved", &[f64::from(c.reserved)]);
    out
}

/// The fields of `replayed` that differ from `recorded` bit for bit (header excluded), with
/// both values.
pub fn differing_fields(
    recorded: &WholeBodyCommand,
    replayed: &WholeBodyCommand,
) -> Vec<(String, f64, f64)> {
    fields(recorded)
        .into_iter()
        .zip(fields(replayed))
        .filter(|((_, a), (_, b))| a.to_bits() != b.to_bits())
        .map(|((name, a), (_, b))| (name, a, b))
        .collect()
}

/// Replays `rec` through a planner node built from `cfg` and `urdf`; `clock` times the cycles
/// (only the statuses' timing fields depend on it).
pub fn replay(
    rec: &Recording,
    cfg: &Config,
    urdf: &str,
    clock: &dyn MonotonicClock,
    opts: ReplayOptions,
) -> Result<(ReplayReport, ReplayedAnswers), ReplayError> {
    if rec.commands.is_empty() {
        return Err(ReplayError::NoCommands);
    }
    let mut node = PlannerNode::new(cfg, urdf).map_err(ReplayError::Build)?;
    let answer_of: HashMap<u64, &WholeBodyCommand> = rec
        .commands
        .iter()
        .map(|c| (c.answers_state_seq, c))
        .collect();
    let mut tasks: Vec<&Task> = rec.tasks.iter().collect();
    tasks.sort_by_key(|t| t.header.stamp_ns);
    let mut next_task = 0;
    let mut states: Vec<&RobotState> = rec.states.iter().collect();
    states.sort_by_key(|s| s.header.seq);

    let mut report = ReplayReport {
        identical: true,
        compared: 0,
        states_not_planned: 0,
        tasks: 0,
        silences: 0,
        starts_mid_run: rec
            .statuses
            .iter()
            .map(|s| s.solved_cycles + s.relaxed_cycles + s.failed_cycles)
            .min()
            .is_some_and(|cycles| cycles > 1),
        divergent_cycles: 0,
        first_divergence: None,
    };
    let mut answers = ReplayedAnswers::default();
    let mut command = WholeBodyCommand::default();
    let mut status = PlannerStatus::default();
    let mut last_answer_ns: Option<u64> = None;
    for state in states {
        let Some(recorded) = answer_of.get(&state.header.seq) else {
            report.states_not_planned += 1;
            continue;
        };
        if let Some(last) = last_answer_ns {
            if state.header.stamp_ns.saturating_sub(last) > opts.state_timeout_ns {
                node.on_silence();
                report.silences += 1;
            }
        }
        while next_task < tasks.len() && tasks[next_task].header.stamp_ns < recorded.header.stamp_ns
        {
            // A refused task is refused again: the node counts it, as the service did.
            let _ = node.on_task(tasks[next_task]);
            report.tasks += 1;
            next_task += 1;
        }
        let wake_ns = clock.now_ns();
        let answer = node
            .on_state(state, wake_ns, clock, &mut command, &mut status)
            .map_err(|source| ReplayError::Cycle {
                seq: state.header.seq,
                source,
            })?;
        last_answer_ns = Some(recorded.header.stamp_ns);
        if answer != Answer::Answered {
            // The service sent nothing for this state either way; a recorded answer to it
            // means the replay took another path.
            command = WholeBodyCommand::default();
        }
        let diff = differing_fields(recorded, &command);
        if !diff.is_empty() {
            report.identical = false;
            report.divergent_cycles += 1;
            if report.first_divergence.is_none() {
                let (field, a, b) = diff[0].clone();
                report.first_divergence = Some(Divergence {
                    cycle: report.compared,
                    state_seq: state.header.seq,
                    time_s: state.time_s,
                    field,
                    recorded: a,
                    replayed: b,
                    fields: diff.into_iter().map(|d| d.0).collect(),
                });
            }
        }
        report.compared += 1;
        if opts.keep_answers {
            answers.commands.push((state.header.stamp_ns, command));
            answers.statuses.push((state.header.stamp_ns, status));
            answers.recorded.push(**recorded);
        }
    }
    Ok((report, answers))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_changed_field_is_named_with_both_values() {
        let a = WholeBodyCommand::default();
        let mut b = a;
        b.arm_q_rad[1] = 0.5;
        b.mode = 3;
        let d = differing_fields(&a, &b);
        let names: Vec<&str> = d.iter().map(|x| x.0.as_str()).collect();
        assert_eq!(names, ["arm_q_rad[1]", "mode"]);
        assert_eq!((d[0].1, d[0].2), (0.0, 0.5));
        // The header is the sender's: not compared.
        b = a;
        b.header.seq = 99;
        assert!(differing_fields(&a, &b).is_empty());
        // Bit for bit: -0.0 differs from 0.0.
        b.q[0] = -0.0;
        assert_eq!(differing_fields(&a, &b).len(), 1);
    }
}
