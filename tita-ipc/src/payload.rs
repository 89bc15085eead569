//! Which payload travels on which service, and each service's publish-subscribe settings.

use core::fmt::Debug;

use iceoryx2::prelude::ZeroCopySend;
use shared_types::msg::{Header, PlannerStatus, RobotState, Task, WholeBodyCommand};
use shared_types::service::Service;

/// A payload of one of the stack's services.
pub trait Payload: ZeroCopySend + Copy + Debug + 'static {
    /// The service that carries this payload.
    const SERVICE: Service;
    /// The payload's header.
    fn header(&self) -> &Header;
    /// The payload's header, to stamp it.
    fn header_mut(&mut self) -> &mut Header;
}

macro_rules! payload {
    ($t:ty, $s:expr) => {
        impl Payload for $t {
            const SERVICE: Service = $s;
            fn header(&self) -> &Header {
                &self.header
            }
            fn header_mut(&mut self) -> &mut Header {
                &mut self.header
            }
        }
    };
}

payload!(RobotState, Service::RobotState);
payload!(WholeBodyCommand, Service::Command);
payload!(Task, Service::Task);
payload!(PlannerStatus, Service::PlannerStatus);

/// The publish-subscribe settings of a service. Every process opens a service with the same
/// settings (they come from here), so opening never fails on a mismatch between our own peers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServiceQos {
    /// Samples a subscriber's buffer holds ([`crate::Domain::inbox`]).
    pub subscriber_buffer: usize,
    /// Samples a recorder's buffer holds ([`crate::Domain::recorder`]): the service's maximum.
    /// A recorder (`tita run`, monitors) must see every sample without sitting in the loop.
    pub recorder_buffer: usize,
    /// Samples a late-joining subscriber receives from a publisher's past.
    pub history: usize,
    /// `true`: a full subscriber buffer drops its oldest sample for the newest (latest-value
    /// semantics). `false`: the newest sample is not delivered to a full buffer
    /// (`DiscardData`); the receiver sees the gap in `Header::seq`
    /// ([`crate::InboxStats::seq_gaps`]).
    pub safe_overflow: bool,
}

impl ServiceQos {
    /// The settings of `service`, and why:
    ///
    /// * `RobotState`: latest-value. The planner plans from the newest measurement only; an
    ///   older state is worthless once a newer one exists. Buffer 1, safe overflow, history 1
    ///   so that a (re)started planner gets the current state at once instead of a period later.
    /// * `Command`: no silent overflow. The robot side should see every command it is sent:
    ///   a 16-sample buffer (16 ms at 1 kHz) absorbs a consumer's hiccup; beyond that the
    ///   publisher does *not* block (`DiscardData`: a stuck robot side must never stall the
    ///   planner) and the gap shows in the sequence numbers. History 0: a command answers one
    ///   state; a late-joining robot side must not act on an old one.
    /// * `Task`: orders in order, and the newest always wins: buffer 16 and safe overflow (a
    ///   flood drops the oldest orders, never the newest); history 1 so that an order sent right
    ///   after launching the planner is not lost to the subscription race (a publisher delivers
    ///   history on its next send or [`crate::Outbox::update_connections`]).
    /// * `PlannerStatus`: latest-value for dashboards, but with a 64-sample buffer so that a
    ///   monitor draining every cycle's figures (jitter statistics) keeps up across its own
    ///   scheduling hiccups; safe overflow (the planner never blocks on a monitor), history 1.
    pub const fn of(service: Service) -> Self {
        match service {
            Service::RobotState => Self {
                subscriber_buffer: 1,
                recorder_buffer: 2048,
                history: 1,
                safe_overflow: true,
            },
            Service::Command => Self {
                subscriber_buffer: 16,
                recorder_buffer: 2048,
                history: 0,
                safe_overflow: false,
            },
            Service::Task => Self {
                subscriber_buffer: 16,
                recorder_buffer: 16,
                history: 1,
                safe_overflow: true,
            },
            Service::PlannerStatus => Self {
                subscriber_buffer: 64,
                recorder_buffer: 2048,
                history: 1,
                safe_overflow: true,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn qos_is_consistent() {
        for s in Service::ALL {
            let q = ServiceQos::of(s);
            assert!(q.subscriber_buffer >= 1);
            assert!(q.recorder_buffer >= q.subscriber_buffer);
            assert!(q.safe_overflow || q.subscriber_buffer >= q.history);
        }
    }

    #[test]
    fn type_names_carry_the_protocol_version() {
        // SAFETY: `type_name` only returns the derive's static string.
        let names = unsafe {
            [
                <RobotState as ZeroCopySend>::type_name(),
                <WholeBodyCommand as ZeroCopySend>::type_name(),
                <Task as ZeroCopySend>::type_name(),
                <PlannerStatus as ZeroCopySend>::type_name(),
            ]
        };
        let suffix = format!(".v{}", shared_types::PROTOCOL_VERSION);
        for n in names {
            assert!(n.starts_with("tita::") && n.ends_with(&suffix), "{n}");
        }
    }
}
