//! How the service waits for the next robot state (`--wake`).

use std::time::Duration;

use clap::ValueEnum;
use planner_svc::wake::{ArrivalPredictor, NextWake, WakeCounters, WakeParams};
use shared_types::msg::RobotState;
use tita_ipc::{monotonic_ns, sleep_until_ns, Inbox, ReceiveError, WaitOutcome};
use tracing::info;

/// Wake-up strategy.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum WakeMode {
    /// Sleep on an absolute timer until shortly before the next state of a regular stream is
    /// due, poll for it, else wait on the listener's event (see `planner_svc::wake`).
    Predict,
    /// Sleep on the listener until a state's event arrives (no CPU while waiting).
    Event,
    /// Spin on the inbox: lowest latency, burns a core.
    Poll,
}

/// Waits for states the configured way and counts how each was taken.
#[derive(Debug)]
pub struct StateWaiter {
    mode: WakeMode,
    predictor: ArrivalPredictor,
    counters: WakeCounters,
    /// Predicted windows in a row that ended without a state.
    missed_in_row: u32,
}

/// Missed windows in a row after which the prediction starts again from the next state (a
/// stream whose phase drifts later, e.g. a lockstep robot side slightly slower than real time).
const MISSED_WINDOWS_RESET: u32 = 3;

impl StateWaiter {
    pub fn new(mode: WakeMode, period_s: f64, lead_ns: u64, window_ns: u64) -> Self {
        let period_ns = (period_s * 1e9).round() as u64;
        Self {
            mode,
            predictor: ArrivalPredictor::new(WakeParams::for_period(period_ns, lead_ns, window_ns)),
            counters: WakeCounters::default(),
            missed_in_row: 0,
        }
    }

    /// Logs how the states were taken (predictive wake-ups only).
    pub fn log_summary(&self) {
        if self.mode == WakeMode::Predict {
            let w = self.counters;
            info!(
                polled = w.polled,
                already_waiting = w.waiting,
                windows_missed = w.missed,
                on_event = w.event,
                "predictive wake-ups: how the states were taken"
            );
        }
    }

    /// The newest state, waiting at most about `timeout` (a predicted window may add its poll
    /// window).
    pub fn wait(
        &mut self,
        states: &mut Inbox<RobotState>,
        timeout: Duration,
    ) -> Result<WaitOutcome<RobotState>, ReceiveError> {
        let outcome = match self.mode {
            WakeMode::Event => states.wait(timeout)?,
            WakeMode::Poll => states.poll_until_ns(deadline_after(timeout))?,
            WakeMode::Predict => self.predicted(states, timeout)?,
        };
        match &outcome {
            WaitOutcome::Received(s) => self.predictor.observe(s.header.stamp_ns),
            WaitOutcome::TimedOut => self.predictor.reset(),
            WaitOutcome::Interrupted => {}
        }
        Ok(outcome)
    }

    fn predicted(
        &mut self,
        states: &mut Inbox<RobotState>,
        timeout: Duration,
    ) -> Result<WaitOutcome<RobotState>, ReceiveError> {
        let start_ns = monotonic_ns();
        if let NextWake::Predicted {
            sleep_until_ns: wake_ns,
            poll_until_ns,
        } = self.predictor.next_wake()
        {
            if let Some(s) = states.try_latest()? {
                // Already there before the sleep: the previous cycle ran late.
                self.counters.waiting += 1;
                return Ok(WaitOutcome::Received(s));
            }
            sleep_until_ns(wake_ns);
            if let Some(s) = states.try_latest()? {
                self.counters.waiting += 1;
                return Ok(WaitOutcome::Received(s));
            }
            if let WaitOutcome::Received(s) = states.poll_until_ns(poll_until_ns)? {
                self.counters.polled += 1;
                self.missed_in_row = 0;
                return Ok(WaitOutcome::Received(s));
            }
            self.counters.missed += 1;
            self.missed_in_row += 1;
            if self.missed_in_row >= MISSED_WINDOWS_RESET {
                self.missed_in_row = 0;
                self.predictor.reset();
            }
        }
        let spent = Duration::from_nanos(monotonic_ns().saturating_sub(start_ns));
        let outcome = states.wait(timeout.saturating_sub(spent))?;
        if matches!(outcome, WaitOutcome::Received(_)) {
            self.counters.event += 1;
        }
        Ok(outcome)
    }
}

fn deadline_after(timeout: Duration) -> u64 {
    monotonic_ns().saturating_add(u64::try_from(timeout.as_nanos()).unwrap_or(u64::MAX))
}
