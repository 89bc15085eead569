//! The clocks the libraries take instead of reading one: a library of this stack reads no
//! clock itself; the binaries hand it the system clock (`tita_ipc::SystemClock`), tests a
//! manual one.

/// A monotonic clock.
pub trait MonotonicClock {
    /// Nanoseconds since an arbitrary fixed origin (the system clock: `CLOCK_MONOTONIC`, the
    /// time base of `Header::stamp_ns`).
    fn now_ns(&self) -> u64;
}

/// A monotonic clock that can also sleep until an absolute deadline (loops paced on
/// deadlines).
pub trait PacingClock: MonotonicClock {
    /// Returns once the clock reads at least `deadline_ns`.
    fn sleep_until_ns(&self, deadline_ns: u64);
}

/// A clock that always reads zero (durations measured on it are zero).
#[derive(Debug, Clone, Copy, Default)]
pub struct NoClock;

impl MonotonicClock for NoClock {
    fn now_ns(&self) -> u64 {
        0
    }
}
