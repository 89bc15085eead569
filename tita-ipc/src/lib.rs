//! The stack's iceoryx2 runtime: every process opens its services here.
//!
//! * [`Domain`] ([`domain`]): one iceoryx2 node whose resources carry a per-domain prefix;
//!   [`Domain::open_as`] takes the domain's one [`Role`] ([`role`]: planner, robot side,
//!   launcher).
//! * [`Outbox`] and [`Inbox`] ([`port`]): the typed ends of one service, whose payload and
//!   settings come from [`payload`].
//! * [`SystemClock`] ([`clock`]): `CLOCK_MONOTONIC`, the time base of the headers, and
//!   absolute-deadline sleeps.
//! * [`error`]: one error enum per operation (open, lock, port, send, receive).
//!
//! The payloads and the service names are `shared_types`'; this crate is the one place that
//! speaks iceoryx2.

pub mod clock;
pub mod domain;
pub mod error;
pub mod payload;
pub mod port;
pub mod role;

pub use clock::{monotonic_ns, sleep_until_ns, SystemClock};
pub use domain::{CleanupReport, Domain};
pub use error::{LockError, OpenError, PortOpenError, ReceiveError, SendError};
pub use payload::{Payload, ServiceQos};
pub use port::{Inbox, InboxStats, Outbox, OutboxStats, WaitOutcome};
pub use role::Role;
