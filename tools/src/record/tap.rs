//! The recorder inboxes of every service of a domain, drained together.

use anyhow::Result;
use recorder::Sample;
use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};
use tita_ipc::{Domain, Inbox};

/// One recorder inbox per service ([`Domain::recorder`]: the services' largest buffers, so that
/// a drain every few milliseconds loses nothing; the publishers never wait for them).
pub struct Tap {
    tasks: Inbox<Task>,
    states: Inbox<RobotState>,
    statuses: Inbox<PlannerStatus>,
    commands: Inbox<WholeBodyCommand>,
}

impl Tap {
    /// Subscribes to every service of `domain`.
    pub fn open(domain: &Domain) -> Result<Self> {
        Ok(Self {
            tasks: domain.recorder()?,
            states: domain.recorder()?,
            statuses: domain.recorder()?,
            commands: domain.recorder()?,
        })
    }

    /// Hands every pending sample to `f` (tasks, then states, statuses and commands, each
    /// oldest first); returns how many. Never blocks.
    pub fn drain(&mut self, mut f: impl FnMut(Sample)) -> Result<usize> {
        let mut n = self.tasks.drain(|t| f(Sample::Task(t)))?;
        n += self.states.drain(|s| f(Sample::State(s)))?;
        n += self.statuses.drain(|s| f(Sample::Status(s)))?;
        n += self.commands.drain(|c| f(Sample::Command(c)))?;
        Ok(n)
    }
}
