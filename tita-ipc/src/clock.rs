//! The system clock: `CLOCK_MONOTONIC`, the time base of every message header, and absolute
//! deadline sleeps for loops that must not drift.

use shared_types::clock::{MonotonicClock, PacingClock};

/// `CLOCK_MONOTONIC` in nanoseconds: the time base of `Header::stamp_ns`, comparable between
/// the processes of one host (not across hosts, not across reboots).
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec; CLOCK_MONOTONIC exists on every Linux and
    // POSIX system this stack targets, so the call cannot fail.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    (ts.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(ts.tv_nsec as u64)
}

/// Sleeps until the monotonic clock reads `deadline_ns` (absolute deadline,
/// `clock_nanosleep(TIMER_ABSTIME)`): a loop paced this way does not drift the way one paced
/// with relative sleeps does. Returns at once for a deadline in the past; resumes after signals
/// (the deadline is absolute, so restarting is exact).
pub fn sleep_until_ns(deadline_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: `ts` is a valid timespec; the remainder pointer may be null with
        // TIMER_ABSTIME.
        let rc = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if rc != libc::EINTR {
            return;
        }
    }
}

/// The one system clock of the stack: [`monotonic_ns`] and [`sleep_until_ns`] behind the
/// clock traits the libraries take (`shared_types::clock`).
#[derive(Debug, Clone, Copy, Default)]
pub struct SystemClock;

impl MonotonicClock for SystemClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

impl PacingClock for SystemClock {
    fn sleep_until_ns(&self, deadline_ns: u64) {
        sleep_until_ns(deadline_ns);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_monotonic_clock_advances_across_an_absolute_sleep() {
        let a = SystemClock.now_ns();
        SystemClock.sleep_until_ns(a + 2_000_000);
        let b = monotonic_ns();
        assert!(b >= a + 2_000_000, "{a} {b}");
    }
}
