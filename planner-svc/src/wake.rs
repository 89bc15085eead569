//! When to look for the next robot state: a predictive wake-up.
//!
//! A robot side paced in real time publishes its states on a fixed period. Waking on the
//! listener's event costs a scheduler wake-up after the state is published (tens of µs on a
//! loaded 2-core machine); spinning on the inbox costs a core. [`ArrivalPredictor`] learns the
//! phase of the state stream from the states' header stamps (the publisher's
//! `CLOCK_MONOTONIC`), so the service can sleep on an absolute timer until shortly before the
//! next state is due, then poll for a short window, and only then fall back to the listener.
//!
//! The prediction is used only while the stream is regular: a run of states stamped within a
//! tolerance of their expected time (a publication delayed by less than half a period does not
//! break it). A lockstep simulator (states come as fast as it steps), a restart (sequence and
//! phase change) or a stall breaks the run and the service waits on events until the stream is
//! regular again; a wrong prediction can therefore only delay a state by the poll lead, never
//! lose it.
//!
//! The phase estimate tracks the earliest arrival: a publisher paced on absolute deadlines
//! stamps at its deadline plus a delay (its wake-up and work) that is never negative, so an
//! early stamp moves the estimate at once and late stamps only pull it slowly.

/// Pure timing logic, fed with stamps in nanoseconds; no clock of its own.
#[derive(Debug, Clone, PartialEq)]
pub struct ArrivalPredictor {
    params: WakeParams,
    /// States on time in a row (up to `params.regular_needed`; delayed ones do not break it).
    regular: u32,
    /// Expected stamp of the next state.
    next_ns: Option<u64>,
}

/// Parameters of the predictive wake-up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct WakeParams {
    /// The robot side's period, ns.
    pub period_ns: u64,
    /// A state within `tolerance_ns` of its expected stamp is on time.
    pub tolerance_ns: u64,
    /// States on time in a row before predictions are made.
    pub regular_needed: u32,
    /// Wake this long before the expected stamp (covers the timer's own wake-up latency), ns.
    pub lead_ns: u64,
    /// Poll until this long after the expected stamp before waiting on events, ns.
    pub window_ns: u64,
}

impl WakeParams {
    /// For a period, a lead and a poll window: tolerance 10 % of the period, 8 regular states;
    /// lead and window at most a quarter of the period each.
    pub fn for_period(period_ns: u64, lead_ns: u64, window_ns: u64) -> Self {
        Self {
            period_ns,
            tolerance_ns: period_ns / 10,
            regular_needed: 8,
            lead_ns: lead_ns.min(period_ns / 4),
            window_ns: window_ns.min(period_ns / 4),
        }
    }
}

/// Where to look for the next state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NextWake {
    /// The stream is not regular: wait on the listener.
    Event,
    /// Sleep until `sleep_until_ns`, poll until `poll_until_ns`, then wait on the listener.
    Predicted {
        sleep_until_ns: u64,
        poll_until_ns: u64,
    },
}

/// Share of a late stamp's lateness the phase estimate follows per state.
const LATE_FOLLOW_SHIFT: u32 = 3;

impl ArrivalPredictor {
    pub fn new(params: WakeParams) -> Self {
        Self {
            params,
            regular: 0,
            next_ns: None,
        }
    }

    /// A state stamped `stamp_ns` was received.
    ///
    /// Against the expected stamp: up to `tolerance_ns` off is on time (the run of regular
    /// states grows); later, up to half a period, is a delayed publication (the run stays, the
    /// phase barely moves); earlier, or later still, means the phase changed (lockstep, a
    /// restart, a stall): the run starts again from this stamp.
    pub fn observe(&mut self, stamp_ns: u64) {
        let p = &self.params;
        let (regular, base) = match self.next_ns {
            Some(expected) if stamp_ns + p.tolerance_ns >= expected => {
                let late_ns = stamp_ns.saturating_sub(expected);
                let follow = expected + (late_ns >> LATE_FOLLOW_SHIFT);
                if late_ns <= p.tolerance_ns {
                    // On time; an early stamp moves the phase at once.
                    (
                        (self.regular + 1).min(p.regular_needed),
                        stamp_ns.min(follow),
                    )
                } else if late_ns <= p.period_ns / 2 {
                    (self.regular, follow)
                } else {
                    (0, stamp_ns)
                }
            }
            _ => (0, stamp_ns),
        };
        self.regular = regular;
        self.next_ns = Some(base + p.period_ns);
    }

    /// The stream went silent (a timeout): predictions stop until it is regular again.
    pub fn reset(&mut self) {
        self.regular = 0;
        self.next_ns = None;
    }

    /// Where to look for the next state.
    pub fn next_wake(&self) -> NextWake {
        match self.next_ns {
            Some(next) if self.regular >= self.params.regular_needed => NextWake::Predicted {
                sleep_until_ns: next.saturating_sub(self.params.lead_ns),
                poll_until_ns: next + self.params.window_ns,
            },
            _ => NextWake::Event,
        }
    }
}

/// What the predictive wake-ups found, for the service's report.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct WakeCounters {
    /// States taken while polling in a predicted window.
    pub polled: u64,
    /// States already waiting when the predicted sleep ended (the prediction was late).
    pub waiting: u64,
    /// Predicted windows that ended without a state (then the listener was used).
    pub missed: u64,
    /// States taken on a listener event (stream not regular, or after a missed window: such a
    /// state counts here and its window in `missed`).
    pub event: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn predictor() -> ArrivalPredictor {
        ArrivalPredictor::new(WakeParams::for_period(MS, 100_000, 150_000))
    }

    #[test]
    fn a_regular_stream_is_predicted_after_enough_intervals() {
        let mut p = predictor();
        let t0 = 5_000 * MS;
        for k in 0..=8 {
            assert_eq!(p.next_wake(), NextWake::Event, "after {k} states");
            p.observe(t0 + k * MS + 7_000);
        }
        assert_eq!(
            p.next_wake(),
            NextWake::Predicted {
                sleep_until_ns: t0 + 9 * MS + 7_000 - 100_000,
                poll_until_ns: t0 + 9 * MS + 7_000 + 150_000,
            }
        );
    }

    #[test]
    fn the_phase_follows_the_earliest_arrival() {
        let mut p = predictor();
        let t0 = 5_000 * MS;
        // Deadlines t0 + k ms; every state stamped 20 µs after its deadline, one 80 µs late.
        for k in 0..20 {
            let delay = if k == 12 { 80_000 } else { 20_000 };
            p.observe(t0 + k * MS + delay);
        }
        let NextWake::Predicted { sleep_until_ns, .. } = p.next_wake() else {
            panic!("not predicted");
        };
        // The late state pulled the estimate by an eighth of its lateness, then the on-time
        // ones brought it back at once.
        assert_eq!(sleep_until_ns, t0 + 20 * MS + 20_000 - 100_000);
        // A late stamp moves the estimate only by an eighth of its lateness.
        p.observe(t0 + 20 * MS + 100_000);
        let NextWake::Predicted { sleep_until_ns, .. } = p.next_wake() else {
            panic!("not predicted");
        };
        assert_eq!(sleep_until_ns, t0 + 21 * MS + 20_000 + 10_000 - 100_000);
    }

    #[test]
    fn a_delayed_publication_keeps_the_prediction() {
        let mut p = predictor();
        let t0 = 5_000 * MS;
        for k in 0..20 {
            p.observe(t0 + k * MS + 20_000);
        }
        // 300 µs late: still predicted, the phase moved by an eighth of the lateness.
        p.observe(t0 + 20 * MS + 320_000);
        assert_eq!(
            p.next_wake(),
            NextWake::Predicted {
                sleep_until_ns: t0 + 21 * MS + 20_000 + 37_500 - 100_000,
                poll_until_ns: t0 + 21 * MS + 20_000 + 37_500 + 150_000,
            }
        );
        // The next one on time restores the phase.
        p.observe(t0 + 21 * MS + 20_000);
        let NextWake::Predicted { sleep_until_ns, .. } = p.next_wake() else {
            panic!("not predicted");
        };
        assert_eq!(sleep_until_ns, t0 + 22 * MS + 20_000 - 100_000);
        // Later than half a period: the phase changed.
        p.observe(t0 + 22 * MS + 700_000);
        assert_eq!(p.next_wake(), NextWake::Event);
    }

    #[test]
    fn an_irregular_stream_is_waited_for_on_events() {
        let mut p = predictor();
        // Lockstep: a state every 150 µs.
        for k in 0..100 {
            p.observe(MS + k * 150_000);
        }
        assert_eq!(p.next_wake(), NextWake::Event);
        // Regular again, then one interval far off (a restart), then a silence.
        for k in 0..20 {
            p.observe(100 * MS + k * MS);
        }
        assert!(matches!(p.next_wake(), NextWake::Predicted { .. }));
        p.observe(100 * MS + 19 * MS + 400_000);
        assert_eq!(p.next_wake(), NextWake::Event);
        for k in 0..20 {
            p.observe(200 * MS + k * MS);
        }
        p.reset();
        assert_eq!(p.next_wake(), NextWake::Event);
        // A stamp going backwards is not regular.
        for k in 0..20 {
            p.observe(300 * MS + k * MS);
        }
        p.observe(300 * MS);
        assert_eq!(p.next_wake(), NextWake::Event);
    }
}
