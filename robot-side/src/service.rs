//! What the binary of every robot side does around the [`Driver`]: stop on SIGINT / SIGTERM,
//! run periods until stopped (or until a robot time), and log the driver's events (rate-limited,
//! so a flood of bad commands never turns into a flood of log lines).
//!
//! `sim-svc` and `robot-bridge` share it; each keeps only its own configuration and set-up.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use tracing::{info, warn};

use shared_types::clock::PacingClock;

use crate::driver::{CommandPort, Driver, DriverError, Pace, PeriodEvent, StatePort};
use crate::side::RobotSide;

/// A flag set by SIGINT and SIGTERM. Register it after opening the iceoryx2 domain, so that
/// these handlers, not iceoryx2's, are in place.
pub fn stop_on_signals() -> std::io::Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&stop))?;
    signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&stop))?;
    Ok(stop)
}

/// Logs a driver's period events: the first five rejections and every 1000th, silence and
/// return of the planner, the wait for the first command once.
#[derive(Debug, Clone)]
pub struct EventLog {
    pace: Pace,
    command_timeout_ms: u64,
    rejected: u64,
    waiting_logged: bool,
}

impl EventLog {
    pub fn new(pace: Pace, command_timeout_ms: u64) -> Self {
        Self {
            pace,
            command_timeout_ms,
            rejected: 0,
            waiting_logged: false,
        }
    }

    pub fn log(&mut self, events: &[PeriodEvent]) {
        for event in events {
            match event {
                PeriodEvent::Rejected { seq, why } => {
                    self.rejected += 1;
                    if self.rejected <= 5 || self.rejected.is_multiple_of(1000) {
                        warn!(rejected = self.rejected, "command {seq} rejected: {why}");
                    }
                }
                PeriodEvent::PlannerSilent { state_seq } => warn!(
                    state_seq,
                    "no command within {} ms: planner silent; holding on real-time pace",
                    self.command_timeout_ms
                ),
                PeriodEvent::PlannerBack => {
                    info!("commands are back: resuming {:?} pace", self.pace)
                }
                PeriodEvent::WaitingForFirstCommand if !self.waiting_logged => {
                    self.waiting_logged = true;
                    info!("waiting for the first command (lockstep: the robot does not advance)");
                }
                PeriodEvent::WaitingForFirstCommand | PeriodEvent::LateWake { .. } => {}
            }
        }
    }
}

/// The loop of a robot side's service.
pub struct ServiceLoop<'a> {
    /// Set by a signal (see [`stop_on_signals`]).
    pub stop: &'a AtomicBool,
    /// Stop once the robot's clock reached this, s.
    pub until_s: Option<f64>,
    pub log: EventLog,
}

impl ServiceLoop<'_> {
    /// Runs periods until stopped or `until_s`, logging the events; `after_period` runs after
    /// every period (statistics, operator requests).
    pub fn run<R: RobotSide>(
        &mut self,
        driver: &mut Driver<R>,
        states: &mut impl StatePort,
        commands: &mut impl CommandPort,
        clock: &impl PacingClock,
        mut after_period: impl FnMut(&mut Driver<R>),
    ) -> Result<(), DriverError<R::Error>> {
        while !self.stop.load(Ordering::Relaxed) {
            if self.until_s.is_some_and(|d| driver.robot().time_s() >= d) {
                break;
            }
            let events = driver.period(states, commands, clock)?;
            self.log.log(events);
            after_period(driver);
        }
        Ok(())
    }
}
