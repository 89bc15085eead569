//! The whole loop in one process: the planner node driving the Rapier simulator through the
//! robot-side driver in lockstep, with in-process ports instead of iceoryx2. Shared by the
//! closed-loop tests that need no IPC (`in_process`, `config_overlays`).

// Each test crate that includes this module uses a part of it.
#![allow(dead_code)]

use std::cell::Cell;
use std::error::Error;
use std::rc::Rc;
use std::time::Duration;

use planner_svc::node::Answer;
use planner_svc::PlannerNode;
use robot_side::driver::PortError;
use robot_side::{CommandPort, Driver, Pace, Received, RobotSide, StatePort};
use shared_types::clock::NoClock;
use shared_types::clock::{MonotonicClock, PacingClock};
use shared_types::config::Config;
use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};
use sim_svc::Simulator;

/// One cycle as the planner saw it: the state it answered, its status and its command.
#[derive(Debug, Clone, Copy)]
pub struct Step {
    pub state: RobotState,
    pub status: PlannerStatus,
    pub command: WholeBodyCommand,
}

/// The planner node as the driver's state port: publishing a state runs the node on it, and
/// the command port's next wait returns its command.
struct PlannerPort {
    node: PlannerNode,
    seq: u64,
    answer: Rc<Cell<Option<WholeBodyCommand>>>,
    status: PlannerStatus,
    samples: Vec<Step>,
}

impl StatePort for PlannerPort {
    fn publish(&mut self, state: &RobotState) -> Result<u64, PortError> {
        self.seq += 1;
        let mut state = *state;
        state.header.seq = self.seq;
        let mut command = WholeBodyCommand::default();
        match self
            .node
            .on_state(&state, 0, &NoClock, &mut command, &mut self.status)?
        {
            Answer::Answered => {
                command.header.seq = self.seq;
                self.answer.set(Some(command));
                self.samples.push(Step {
                    state,
                    status: self.status,
                    command,
                });
            }
            Answer::SkippedNonFinite(i) => {
                return Err(format!("state {} holds a non-finite coordinate {i}", self.seq).into())
            }
        }
        Ok(self.seq)
    }
}

/// The command port half (the driver borrows the two halves separately).
struct AnswerPort(Rc<Cell<Option<WholeBodyCommand>>>);

impl CommandPort for AnswerPort {
    fn wait(&mut self, _timeout: Duration) -> Result<Received, PortError> {
        Ok(self.0.take().map_or(Received::TimedOut, Received::Command))
    }
    fn try_latest(&mut self) -> Result<Option<WholeBodyCommand>, PortError> {
        Ok(self.0.take())
    }
}

/// Lockstep needs no clock: the planner always answers within the period.
struct NoWait;

impl MonotonicClock for NoWait {
    fn now_ns(&self) -> u64 {
        0
    }
}

impl PacingClock for NoWait {
    fn sleep_until_ns(&self, _deadline_ns: u64) {}
}

/// The planner node, the driver and the simulator in one process.
pub struct OneProcess {
    driver: Driver<Simulator>,
    planner: PlannerPort,
    commands: AnswerPort,
    dt_s: f64,
}

impl OneProcess {
    /// Builds the simulator and the planner node from `cfg` and `urdf` and hands `task` to the
    /// planner. Errors are those the services would start with.
    pub fn new(cfg: &Config, urdf: &str, task: &Task) -> Result<Self, Box<dyn Error>> {
        let sim = Simulator::new(cfg, urdf)?;
        let mut node = PlannerNode::new(cfg, urdf)?;
        node.on_task(task)?;
        let answer = Rc::new(Cell::new(None));
        Ok(Self {
            driver: Driver::new(sim, Pace::Lockstep, cfg.timing.dt_s, Duration::from_secs(1)),
            planner: PlannerPort {
                node,
                seq: 0,
                answer: Rc::clone(&answer),
                status: PlannerStatus::default(),
                samples: Vec::new(),
            },
            commands: AnswerPort(answer),
            dt_s: cfg.timing.dt_s,
        })
    }

    /// Runs `duration_s` of simulated time (whole periods).
    pub fn run(&mut self, duration_s: f64) -> Result<(), Box<dyn Error>> {
        let periods = (duration_s / self.dt_s).round() as u64;
        for _ in 0..periods {
            self.driver
                .period(&mut self.planner, &mut self.commands, &NoWait)?;
        }
        Ok(())
    }

    /// Every cycle so far.
    pub fn samples(&self) -> &[Step] {
        &self.planner.samples
    }

    /// The planner's last status.
    pub fn status(&self) -> &PlannerStatus {
        &self.planner.status
    }

    /// The robot's state after the last period.
    pub fn robot_state(&self) -> RobotState {
        let mut s = RobotState::default();
        RobotSide::fill_state(self.driver.robot(), &mut s);
        s
    }
}
