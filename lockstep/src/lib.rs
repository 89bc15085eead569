//! The whole control loop in one process: the planner node drives the Rapier simulator through
//! the robot-side driver in lockstep, with in-process ports instead of iceoryx2.
//!
//! The same planner node, driver and simulator as `planner-svc` and `sim-svc` run, in the same
//! order (state k, the command answering k, step), so a run here is the lockstep run of the two
//! services without their shared memory: deterministic and as fast as one core allows. `tita
//! sweep` runs each of its targets this way; the closed-loop tests that need no IPC too.

#![forbid(unsafe_code)]

use std::cell::Cell;
use std::rc::Rc;
use std::time::Duration;

use planner_svc::node::{Accepted, Answer, TaskRejection};
use planner_svc::{PlannerError, PlannerNode};
use robot_side::driver::PortError;
use robot_side::{CommandPort, Driver, DriverError, Pace, Received, RobotSide, StatePort};
use shared_types::clock::{MonotonicClock, NoClock, PacingClock};
use shared_types::config::Config;
use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};
use sim_svc::{SimError, Simulator};

/// Why a one-process loop could not be built.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error("simulator")]
    Simulator(#[from] SimError),
    #[error("planner")]
    Planner(#[from] PlannerError),
    #[error("the planner refused the task")]
    Task(#[from] TaskRejection),
}

/// Why a period of the loop failed.
#[derive(Debug, thiserror::Error)]
pub enum PeriodError {
    #[error("period {period}")]
    Driver {
        period: u64,
        #[source]
        source: DriverError<std::convert::Infallible>,
    },
}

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
    /// The cycle of the last state the planner answered, until it is taken.
    step: Option<Step>,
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
                self.step = Some(Step {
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
    periods: u64,
}

impl OneProcess {
    /// Builds the simulator and the planner node from `cfg` and `urdf` and hands `task` to the
    /// planner. The errors are those the services would start with.
    pub fn new(cfg: &Config, urdf: &str, task: &Task) -> Result<Self, BuildError> {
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
                step: None,
            },
            commands: AnswerPort(answer),
            dt_s: cfg.timing.dt_s,
            periods: 0,
        })
    }

    /// One control period: the state published, answered by the planner, the command applied,
    /// the simulator stepped. Returns the cycle the planner answered in it.
    pub fn period(&mut self) -> Result<Option<Step>, PeriodError> {
        self.driver
            .period(&mut self.planner, &mut self.commands, &NoWait)
            .map_err(|source| PeriodError::Driver {
                period: self.periods,
                source,
            })?;
        self.periods += 1;
        Ok(self.planner.step.take())
    }

    /// Runs `duration_s` of simulated time (whole periods), handing each answered cycle to
    /// `each`.
    pub fn run(&mut self, duration_s: f64, mut each: impl FnMut(&Step)) -> Result<(), PeriodError> {
        let periods = (duration_s / self.dt_s).round() as u64;
        for _ in 0..periods {
            if let Some(step) = self.period()? {
                each(&step);
            }
        }
        Ok(())
    }

    /// A task into the running loop, as one arriving over the task service between two
    /// periods: it takes effect at the next.
    pub fn send_task(&mut self, task: &Task) -> Result<Accepted, TaskRejection> {
        self.planner.node.on_task(task)
    }

    /// The planner's last status.
    pub fn status(&self) -> &PlannerStatus {
        &self.planner.status
    }

    /// The robot's state now (after the last period).
    pub fn robot_state(&self) -> RobotState {
        let mut s = RobotState::default();
        RobotSide::fill_state(self.driver.robot(), &mut s);
        s
    }

    /// Control period, s.
    pub fn dt_s(&self) -> f64 {
        self.dt_s
    }
}
