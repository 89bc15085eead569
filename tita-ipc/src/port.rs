//! The ports of one service: [`Outbox`] (publisher + notifier) and [`Inbox`] (subscriber +
//! listener).
//!
//! * [`Outbox::send`] stamps the `Header` (sequence number, `CLOCK_MONOTONIC` time) and wakes
//!   the receivers.
//! * [`Inbox::wait`] sleeps on the listener (no busy polling, no WaitSet) until a sample arrives
//!   or a timeout passes and returns the *latest* sample; [`Inbox::drain`] hands over every
//!   sample in order (tasks, recorders).
//!
//! # Why a single listener and not a WaitSet
//!
//! iceoryx2 0.10's `WaitSet` allocates a vector of triggered descriptors on every wake. A
//! receiver here waits on one event source only, so it sleeps in `Listener::timed_wait`, which
//! does not allocate (measured, see below).
//!
//! # Real-time path
//!
//! [`Inbox::wait`] (both when a sample is pending and when it sleeps until the timeout),
//! [`Inbox::try_latest`], [`Inbox::drain`] and [`Inbox::poll_until_ns`] allocate nothing:
//! samples are copied out of shared memory into plain `Copy` values, errors are `Copy` enums.
//! [`Outbox::send`] makes exactly one small allocation, inside iceoryx2 0.10:
//! `Publisher::loan_uninit` puts each loaned sample's shared state in a 48-byte `Arc` (freed
//! when the sample is sent); no 0.10 API avoids it (`send_copy` loans the same way). Notifying
//! allocates nothing. The counting-allocator test `tests/alloc.rs` pins these numbers.

use core::marker::PhantomData;
use core::time::Duration;

use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use shared_types::msg::Header;
use shared_types::PROTOCOL_VERSION;

use crate::clock::monotonic_ns;
use crate::error::{ReceiveError, SendError};
use crate::payload::Payload;

/// Counters of an [`Outbox`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct OutboxStats {
    /// Samples sent.
    pub sent: u64,
    /// Samples that reached no subscriber at all (nobody listening, or every buffer full).
    pub undelivered: u64,
    /// Subscribers the last sample reached.
    pub last_recipients: usize,
}

/// The sending end of one service: publisher + notifier.
#[derive(Debug)]
pub struct Outbox<T: Payload> {
    publisher: Publisher<ipc::Service, T, ()>,
    notifier: Notifier<ipc::Service>,
    next_seq: u64,
    stats: OutboxStats,
}

impl<T: Payload> Outbox<T> {
    pub(crate) fn new(
        publisher: Publisher<ipc::Service, T, ()>,
        notifier: Notifier<ipc::Service>,
    ) -> Self {
        Self {
            publisher,
            notifier,
            next_seq: 1,
            stats: OutboxStats::default(),
        }
    }

    /// Sends `value` with a fresh header (next sequence number, starting at 1; now as
    /// [`monotonic_ns`]; this protocol version) and wakes the receivers. Returns the header
    /// that was sent.
    ///
    /// Never blocks on a slow receiver (see [`ServiceQos::of`]).
    pub fn send(&mut self, value: &T) -> Result<Header, SendError> {
        let header = Header::new(self.next_seq, monotonic_ns());
        let mut v = *value;
        *v.header_mut() = header;
        self.send_as_is(&v)?;
        self.next_seq += 1;
        Ok(header)
    }

    /// Sends `value` with the header it carries (to forward or replay samples) and wakes the
    /// receivers. The sequence of [`Outbox::send`] is not advanced.
    pub fn send_as_is(&mut self, value: &T) -> Result<(), SendError> {
        let service = T::SERVICE;
        let sample = self
            .publisher
            .loan_uninit()
            .map_err(|source| SendError::Loan { service, source })?;
        let recipients = sample
            .write_payload(*value)
            .send()
            .map_err(|source| SendError::Send { service, source })?;
        self.stats.sent += 1;
        self.stats.last_recipients = recipients;
        if recipients == 0 {
            self.stats.undelivered += 1;
        }
        self.notifier
            .notify()
            .map_err(|source| SendError::Notify { service, source })?;
        Ok(())
    }

    /// The sequence number the next [`Outbox::send`] uses.
    pub fn next_seq(&self) -> u64 {
        self.next_seq
    }

    /// Connects subscribers that appeared since the last send, hands them the history and
    /// wakes the receivers so that a late subscriber takes it now. A publisher that sends
    /// rarely (an operator's task, a lockstep robot waiting for its first answer) calls it
    /// while idle.
    pub fn update_connections(&self) -> Result<(), SendError> {
        let service = T::SERVICE;
        self.publisher
            .update_connections()
            .map_err(|source| SendError::Connections { service, source })?;
        self.notifier
            .notify()
            .map_err(|source| SendError::Notify { service, source })?;
        Ok(())
    }

    /// Counters since creation.
    pub fn stats(&self) -> OutboxStats {
        self.stats
    }
}

/// What [`Inbox::wait`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WaitOutcome<T> {
    /// The newest sample; older ones that were pending were dropped (counted in
    /// [`InboxStats::superseded`]).
    Received(T),
    /// Nothing arrived within the timeout.
    TimedOut,
    /// A signal interrupted the wait (the caller checks its shutdown flag).
    Interrupted,
}

/// Counters of an [`Inbox`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct InboxStats {
    /// Samples taken from shared memory.
    pub received: u64,
    /// Samples dropped by [`Inbox::wait`] / [`Inbox::try_latest`] because a newer one was
    /// pending too.
    pub superseded: u64,
    /// Sequence numbers skipped between consecutive samples: samples this subscriber never saw
    /// (buffer overflow, or sent before it joined).
    pub seq_gaps: u64,
    /// Samples whose sequence number went backwards: the publisher restarted.
    pub seq_restarts: u64,
    /// Samples of another protocol version (counted, still returned: the type name already
    /// pins the layout).
    pub protocol_mismatches: u64,
}

/// The receiving end of one service: subscriber + listener.
#[derive(Debug)]
pub struct Inbox<T: Payload> {
    subscriber: Subscriber<ipc::Service, T, ()>,
    listener: Listener<ipc::Service>,
    last_seq: Option<u64>,
    stats: InboxStats,
    _payload: PhantomData<T>,
}

impl<T: Payload> Inbox<T> {
    pub(crate) fn new(
        subscriber: Subscriber<ipc::Service, T, ()>,
        listener: Listener<ipc::Service>,
    ) -> Self {
        Self {
            subscriber,
            listener,
            last_seq: None,
            stats: InboxStats::default(),
            _payload: PhantomData,
        }
    }

    /// Takes one sample out of shared memory, or `None`.
    fn receive_one(&mut self) -> Result<Option<T>, ReceiveError> {
        let service = T::SERVICE;
        let sample = self
            .subscriber
            .receive()
            .map_err(|source| ReceiveError::Receive { service, source })?;
        let Some(sample) = sample else {
            return Ok(None);
        };
        let value: T = *sample;
        drop(sample);
        self.account(value.header());
        Ok(Some(value))
    }

    fn account(&mut self, h: &Header) {
        self.stats.received += 1;
        if h.protocol != PROTOCOL_VERSION {
            self.stats.protocol_mismatches += 1;
        }
        match self.last_seq {
            Some(last) if h.seq > last => self.stats.seq_gaps += h.seq - last - 1,
            Some(last) if h.seq <= last => self.stats.seq_restarts += 1,
            _ => {}
        }
        self.last_seq = Some(h.seq);
    }

    /// Consumes pending wake-ups without blocking.
    fn clear_events(&self) -> Result<(), ReceiveError> {
        match self.listener.try_wait(|_| {}) {
            Ok(_) | Err(ListenerWaitError::InterruptSignal) => Ok(()),
            Err(source) => Err(ReceiveError::Wait {
                service: T::SERVICE,
                source,
            }),
        }
    }

    /// The newest pending sample, dropping older pending ones; `None` if nothing is pending.
    /// Never blocks.
    pub fn try_latest(&mut self) -> Result<Option<T>, ReceiveError> {
        // Events first, samples second: a sample that arrives after the samples were drained
        // has its wake-up still pending, so the next wait returns at once (no lost wake-up).
        self.clear_events()?;
        self.take_latest()
    }

    /// Drains the subscriber, keeping the newest sample.
    fn take_latest(&mut self) -> Result<Option<T>, ReceiveError> {
        let mut latest = None;
        while let Some(v) = self.receive_one()? {
            if latest.is_some() {
                self.stats.superseded += 1;
            }
            latest = Some(v);
        }
        Ok(latest)
    }

    /// Waits up to `timeout` for a sample and returns the newest one. Sleeps in the listener
    /// (no CPU while idle); returns at once if a sample is already pending.
    pub fn wait(&mut self, timeout: Duration) -> Result<WaitOutcome<T>, ReceiveError> {
        if let Some(v) = self.try_latest()? {
            return Ok(WaitOutcome::Received(v));
        }
        let deadline_ns = monotonic_ns().saturating_add(duration_ns(timeout));
        loop {
            let now = monotonic_ns();
            if now >= deadline_ns {
                return Ok(WaitOutcome::TimedOut);
            }
            let left = Duration::from_nanos(deadline_ns - now);
            match self.listener.timed_wait(|_| {}, left) {
                Ok(_) => {}
                Err(ListenerWaitError::InterruptSignal) => return Ok(WaitOutcome::Interrupted),
                Err(source) => {
                    return Err(ReceiveError::Wait {
                        service: T::SERVICE,
                        source,
                    })
                }
            }
            // `timed_wait` consumed every pending wake-up already. A wake-up may belong to a
            // sample taken earlier; then sleep again until the deadline.
            if let Some(v) = self.take_latest()? {
                return Ok(WaitOutcome::Received(v));
            }
        }
    }

    /// Busy-polls until a sample arrives or the monotonic clock passes `deadline_ns`, then
    /// returns like [`Inbox::wait`]. Burns a core: for latency measurements only.
    pub fn poll_until_ns(&mut self, deadline_ns: u64) -> Result<WaitOutcome<T>, ReceiveError> {
        loop {
            if let Some(v) = self.take_latest()? {
                // Keep the listener's queue from filling up while nobody sleeps on it.
                self.clear_events()?;
                return Ok(WaitOutcome::Received(v));
            }
            if monotonic_ns() >= deadline_ns {
                return Ok(WaitOutcome::TimedOut);
            }
            core::hint::spin_loop();
        }
    }

    /// Hands every pending sample to `f`, oldest first (tasks, recorders). Returns how many.
    /// Never blocks.
    pub fn drain(&mut self, mut f: impl FnMut(T)) -> Result<usize, ReceiveError> {
        self.clear_events()?;
        let mut n = 0;
        while let Some(v) = self.receive_one()? {
            f(v);
            n += 1;
        }
        Ok(n)
    }

    /// Sequence number of the last sample received.
    pub fn last_seq(&self) -> Option<u64> {
        self.last_seq
    }

    /// Counters since creation.
    pub fn stats(&self) -> InboxStats {
        self.stats
    }
}

fn duration_ns(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}
