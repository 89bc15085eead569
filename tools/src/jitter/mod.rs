//! `tita jitter`: does the planner meet its deadline, and where does the time go.
//!
//! * `qp`: the planner's full cycle in-process over reach states, back to back (no pacing, no
//!   IPC): what the cycle itself costs.
//! * `loop`: the same cycle paced on absolute deadlines, with the real-time settings: wake
//!   latency, compute time, period and deadline misses by cause.
//! * `baseline`: the same timer loop with no work (like `cyclictest`): the machine's own jitter,
//!   to tell it apart from ours.
//! * `e2e`: `sim-svc --pace realtime` and `planner-svc` on their own cores, recorded from shared
//!   memory: state → command latency from the header stamps, both services' periods, misses.
//!
//! Every mode prints min / p50 / p90 / p99 / p99.9 / p99.99 / max and an ASCII histogram of each
//! quantity it measures, writes the same JSON shape (`--json`), and exits non-zero when the
//! misses exceed `--budget-misses` / `--budget-ratio`. Histograms are allocated before measuring
//! with fixed bounds, so recording allocates nothing.

mod baseline;
mod e2e;
mod looped;
mod qp;
mod report;
mod rt;
mod stats;
mod timer;
mod workload;

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Result};
use clap::{Args, Subcommand};

use rt::RtRequest;
use stats::{Attribution, Budget};

#[derive(Debug, Args)]
pub struct JitterArgs {
    #[command(subcommand)]
    mode: JitterMode,
}

#[derive(Debug, Subcommand)]
enum JitterMode {
    /// The planner cycle in-process over reach states (no pacing, no IPC).
    Qp(qp::QpArgs),
    /// The planner cycle paced on absolute deadlines, pinned, SCHED_FIFO, memory locked.
    Loop(looped::LoopArgs),
    /// The timer loop of `loop` with no work: the machine's own wake-up jitter.
    Baseline(baseline::BaselineArgs),
    /// sim-svc (real-time pace) and planner-svc over shared memory: state → command latency.
    E2e(e2e::E2eArgs),
}

pub fn run(args: &JitterArgs, config: Option<&Path>) -> Result<()> {
    match &args.mode {
        JitterMode::Qp(a) => qp::run(a, config),
        JitterMode::Loop(a) => looped::run(a, config),
        JitterMode::Baseline(a) => baseline::run(a),
        JitterMode::E2e(a) => e2e::run(a, config),
    }
}

/// How long to measure, the miss budget and the JSON file: the options of every mode.
#[derive(Debug, Args)]
struct MeasureArgs {
    /// Number of cycles to measure (default: qp 100000, loop and baseline 10000).
    #[arg(long, conflicts_with = "duration")]
    cycles: Option<u64>,
    /// Measure for this long instead, s (e2e default: 10).
    #[arg(long, value_name = "S")]
    duration: Option<f64>,
    /// Non-zero exit when more cycles than this miss their deadline.
    #[arg(long, value_name = "N", conflicts_with = "budget_ratio")]
    budget_misses: Option<u64>,
    /// Non-zero exit when more than this fraction of the cycles miss (e.g. 0.001).
    #[arg(long, value_name = "R")]
    budget_ratio: Option<f64>,
    /// Write the summary as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

/// How long a run lasts.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Length {
    Cycles(u64),
    Duration(Duration),
}

impl Length {
    /// The number of deadlines of a loop paced at `period_ns`.
    fn cycles_at(self, period_ns: u64) -> u64 {
        match self {
            Self::Cycles(n) => n,
            Self::Duration(d) => {
                let ns = u64::try_from(d.as_nanos()).unwrap_or(u64::MAX);
                ns.div_ceil(period_ns.max(1)).max(1)
            }
        }
    }
}

impl MeasureArgs {
    fn budget(&self) -> Result<Budget> {
        Ok(match (self.budget_misses, self.budget_ratio) {
            (Some(n), _) => Budget::Misses(n),
            (None, Some(r)) if r.is_finite() && (0.0..=1.0).contains(&r) => Budget::Ratio(r),
            (None, Some(r)) => bail!("--budget-ratio must be between 0 and 1, got {r}"),
            (None, None) => Budget::Unlimited,
        })
    }

    /// The run length asked for, or `default`.
    fn length(&self, default: Length) -> Result<Length> {
        match (self.cycles, self.duration) {
            (Some(0), _) => bail!("--cycles must be at least 1"),
            (Some(n), _) => Ok(Length::Cycles(n)),
            (None, Some(s)) if s.is_finite() && s > 0.0 && s < 1e9 => {
                Ok(Length::Duration(Duration::from_secs_f64(s)))
            }
            (None, Some(s)) => bail!("--duration must be a positive number of seconds, got {s}"),
            (None, None) => Ok(default),
        }
    }
}

/// The period of the paced modes and how their misses are attributed.
#[derive(Debug, Args)]
struct PacingArgs {
    /// Period of the cycle (its deadline), µs.
    #[arg(long, default_value_t = 1000,
          value_parser = clap::value_parser!(u64).range(10..=10_000_000))]
    period_us: u64,
    /// A miss whose wake latency exceeded this is blamed on the wake-up, else on the compute,
    /// µs (default: half the period).
    #[arg(long, value_name = "US")]
    wake_share_us: Option<u64>,
}

impl PacingArgs {
    fn period_ns(&self) -> u64 {
        self.period_us * 1000
    }

    fn attribution(&self) -> Attribution {
        match self.wake_share_us {
            Some(us) => Attribution {
                wake_share_ns: us.saturating_mul(1000),
            },
            None => Attribution::half_of(self.period_ns()),
        }
    }
}

/// Default SCHED_FIFO priority of the measured loop: above ordinary real-time helpers
/// (threaded IRQs run at 50), below the kernel's own watchdogs (99).
const DEFAULT_FIFO_PRIORITY: i32 = 80;

/// Real-time settings of the measuring thread. Refused settings are reported, never fatal.
#[derive(Debug, Args)]
struct RtArgs {
    /// Pin to this CPU (loop, baseline: default the last online CPU, where `e2e` puts the
    /// planner; qp: not pinned unless given).
    #[arg(long, value_name = "N")]
    cpu: Option<usize>,
    /// SCHED_FIFO priority, 0 = stay under the normal scheduler (loop, baseline: default 80;
    /// qp: off unless given).
    #[arg(long, value_name = "P", value_parser = clap::value_parser!(i32).range(0..=99))]
    fifo_priority: Option<i32>,
    /// Do not lock memory (by default mlockall(MCL_CURRENT | MCL_FUTURE) whenever any real-time
    /// setting is in effect).
    #[arg(long)]
    no_mlock: bool,
}

impl RtArgs {
    /// The settings for a paced mode: pinned to the last CPU and SCHED_FIFO unless told
    /// otherwise, memory locked.
    fn paced_request(&self) -> RtRequest {
        RtRequest {
            cpu: Some(self.cpu.unwrap_or(rt::online_cpus() - 1)),
            fifo_priority: fifo(self.fifo_priority.unwrap_or(DEFAULT_FIFO_PRIORITY)),
            lock_memory: !self.no_mlock,
        }
    }

    /// The settings for an unpaced mode: only what was asked for; memory locked if anything
    /// was.
    fn opt_in_request(&self) -> RtRequest {
        let fifo_priority = self.fifo_priority.and_then(fifo);
        RtRequest {
            cpu: self.cpu,
            fifo_priority,
            lock_memory: !self.no_mlock && (self.cpu.is_some() || fifo_priority.is_some()),
        }
    }
}

/// `Some(priority)` unless 0 ("normal scheduler").
fn fifo(priority: i32) -> Option<i32> {
    (priority > 0).then_some(priority)
}

/// Applies `req` to the calling thread and says on stderr what was refused.
fn apply_rt(req: &RtRequest) -> rt::RtFlags {
    let out = rt::apply(req);
    for why in &out.refused {
        eprintln!("tita jitter: real-time setting refused (measuring anyway): {why}");
    }
    out.flags
}

#[cfg(test)]
mod tests {
    use super::*;

    fn measure(cycles: Option<u64>, duration: Option<f64>) -> MeasureArgs {
        MeasureArgs {
            cycles,
            duration,
            budget_misses: None,
            budget_ratio: None,
            json: None,
        }
    }

    #[test]
    fn length_from_cycles_or_duration() {
        let d = Length::Cycles(5);
        assert_eq!(measure(None, None).length(d).unwrap(), d);
        assert_eq!(measure(Some(7), None).length(d).unwrap(), Length::Cycles(7));
        assert!(measure(Some(0), None).length(d).is_err());
        assert!(measure(None, Some(-1.0)).length(d).is_err());
        assert!(measure(None, Some(f64::NAN)).length(d).is_err());
        let l = measure(None, Some(0.5)).length(d).unwrap();
        assert_eq!(l.cycles_at(1_000_000), 500);
        assert_eq!(l.cycles_at(300_000_000), 2);
        assert_eq!(Length::Cycles(9).cycles_at(1), 9);
    }

    #[test]
    fn budget_options() {
        let mut m = measure(None, None);
        assert_eq!(m.budget().unwrap(), Budget::Unlimited);
        m.budget_ratio = Some(0.01);
        assert_eq!(m.budget().unwrap(), Budget::Ratio(0.01));
        m.budget_ratio = Some(2.0);
        assert!(m.budget().is_err());
        m.budget_misses = Some(3);
        assert_eq!(m.budget().unwrap(), Budget::Misses(3));
    }

    #[test]
    fn rt_defaults_per_kind_of_mode() {
        let none = RtArgs {
            cpu: None,
            fifo_priority: None,
            no_mlock: false,
        };
        let p = none.paced_request();
        assert_eq!(p.cpu, Some(rt::online_cpus() - 1));
        assert_eq!(p.fifo_priority, Some(DEFAULT_FIFO_PRIORITY));
        assert!(p.lock_memory);
        let q = none.opt_in_request();
        assert_eq!((q.cpu, q.fifo_priority, q.lock_memory), (None, None, false));
        let asked = RtArgs {
            cpu: Some(0),
            fifo_priority: Some(0),
            no_mlock: false,
        };
        let q = asked.opt_in_request();
        assert_eq!(
            (q.cpu, q.fifo_priority, q.lock_memory),
            (Some(0), None, true)
        );
        assert_eq!(asked.paced_request().fifo_priority, None);
    }

    #[test]
    fn wake_share_defaults_to_half_the_period() {
        let p = PacingArgs {
            period_us: 250,
            wake_share_us: None,
        };
        assert_eq!(p.attribution().wake_share_ns, 125_000);
        let p = PacingArgs {
            period_us: 250,
            wake_share_us: Some(200),
        };
        assert_eq!(p.attribution().wake_share_ns, 200_000);
    }
}
