//! The driver's ports over the stack's iceoryx2 services.

use std::time::Duration;

use shared_types::msg::{RobotState, WholeBodyCommand};
use tita_ipc::{Inbox, Outbox, WaitOutcome};

use crate::driver::{CommandPort, PortError, Received, StatePort};

impl StatePort for Outbox<RobotState> {
    fn publish(&mut self, state: &RobotState) -> Result<u64, PortError> {
        Ok(self.send(state)?.seq)
    }

    fn reconnect(&mut self) -> Result<(), PortError> {
        Ok(self.update_connections()?)
    }
}

impl CommandPort for Inbox<WholeBodyCommand> {
    fn wait(&mut self, timeout: Duration) -> Result<Received, PortError> {
        Ok(match Inbox::wait(self, timeout)? {
            WaitOutcome::Received(c) => Received::Command(c),
            WaitOutcome::TimedOut => Received::TimedOut,
            WaitOutcome::Interrupted => Received::Interrupted,
        })
    }

    fn try_latest(&mut self) -> Result<Option<WholeBodyCommand>, PortError> {
        Ok(Inbox::try_latest(self)?)
    }
}
