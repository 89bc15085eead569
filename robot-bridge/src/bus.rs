//! The arm's bus as the binary chooses it: the robot's SocketCAN interface, a dry run (candump
//! log and an emulated arm), or cannelloni over UDP (an emulated arm in another process, a
//! CAN-to-UDP gateway). One type, so the bridge is built once whatever the choice.

use std::time::Duration;

use piper_can::transport::udp::UdpCan;
use piper_can::transport::{CanTransport, RecvError, SendError, TransportStats};
use piper_can::CanFrame;

use crate::dry_run::DryRunBus;

/// One of the arm's transports.
pub enum ArmBus {
    #[cfg(target_os = "linux")]
    SocketCan(piper_can::transport::socketcan::SocketCan),
    DryRun(Box<DryRunBus>),
    Udp(Box<UdpCan>),
}

impl ArmBus {
    fn inner(&mut self) -> &mut dyn CanTransport {
        match self {
            #[cfg(target_os = "linux")]
            ArmBus::SocketCan(s) => s,
            ArmBus::DryRun(d) => d.as_mut(),
            ArmBus::Udp(u) => u.as_mut(),
        }
    }
}

impl CanTransport for ArmBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), SendError> {
        self.inner().send(frame)
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, RecvError> {
        self.inner().try_recv()
    }

    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<CanFrame>, RecvError> {
        self.inner().recv_timeout(timeout)
    }

    fn stats(&self) -> TransportStats {
        match self {
            #[cfg(target_os = "linux")]
            ArmBus::SocketCan(s) => s.stats(),
            ArmBus::DryRun(d) => d.stats(),
            ArmBus::Udp(u) => u.stats(),
        }
    }
}
