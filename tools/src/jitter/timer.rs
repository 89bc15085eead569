//! The absolute-deadline timer loop of `loop` (with the planner cycle as its work) and
//! `baseline` (with no work).
//!
//! Deadline k is `start + k · period`, slept to with `clock_nanosleep(TIMER_ABSTIME)`, so the
//! loop never drifts. Per cycle: wake latency (wake − deadline), compute (end − wake) and the
//! interval between successive wake-ups. A cycle whose end passes the next deadline is a miss,
//! attributed by [`Attribution`]. Deadlines that passed while a cycle overran are skipped (as
//! `cyclictest` does), not caught up in a burst: a stall then costs one miss and shows in
//! `skipped_deadlines`, and the next cycle's wake latency is its own, not the stall's.

use anyhow::Result;
use hdrhistogram::Histogram;
use serde::Serialize;
use tita_ipc::{monotonic_ns, sleep_until_ns};

use super::report::{finish, Summary};
use super::rt::RtFlags;
use super::stats::{histogram, record, Attribution, Misses, Stats};
use super::{MeasureArgs, PacingArgs};

/// What a paced run measured.
pub struct Paced {
    /// Cycles run (deadlines served).
    pub cycles: u64,
    /// Wake-up − deadline, ns.
    pub wake: Histogram<u64>,
    /// Wake-up → end of the work, ns.
    pub compute: Histogram<u64>,
    /// Between successive wake-ups, ns.
    pub interval: Histogram<u64>,
    pub misses: Misses,
    /// Deadlines that passed during an overrunning cycle and were not served.
    pub skipped_deadlines: u64,
}

/// What the paced modes report beyond the common keys.
#[derive(Debug, Serialize)]
struct PacedDetails {
    /// Between successive wake-ups, µs.
    interval_us: Option<Stats>,
    /// Deadlines skipped because a cycle overran past them.
    skipped_deadlines: u64,
    /// Wake latency above which a miss is blamed on the wake-up, µs.
    wake_share_us: f64,
}

impl Paced {
    /// Prints, writes and judges the run of paced mode `mode` (see [`finish`]).
    pub fn report(
        &self,
        mode: &'static str,
        pacing: &PacingArgs,
        measure: &MeasureArgs,
        rt: RtFlags,
    ) -> Result<()> {
        let budget = measure.budget()?;
        let summary = Summary {
            mode,
            cycles: self.cycles,
            period_us: pacing.period_us,
            rt,
            wake_us: Stats::of(&self.wake),
            compute_us: Stats::of(&self.compute),
            e2e_us: None,
            misses: self.misses,
            verdict: budget.verdict(self.misses.total, self.cycles),
            details: PacedDetails {
                interval_us: Stats::of(&self.interval),
                skipped_deadlines: self.skipped_deadlines,
                wake_share_us: pacing.attribution().wake_share_ns as f64 / 1000.0,
            },
        };
        finish(
            &summary,
            &[
                ("wake", &self.wake),
                ("compute", &self.compute),
                ("interval", &self.interval),
            ],
            budget,
            measure.json.as_deref(),
        )
    }
}

/// Runs `work` on `cycles` deadlines `period_ns` apart. The histograms are allocated before
/// the first deadline; the loop itself allocates nothing (the work may).
pub fn run_paced(
    period_ns: u64,
    cycles: u64,
    attribution: Attribution,
    mut work: impl FnMut() -> Result<()>,
) -> Result<Paced> {
    let mut p = Paced {
        cycles: 0,
        wake: histogram()?,
        compute: histogram()?,
        interval: histogram()?,
        misses: Misses::default(),
        skipped_deadlines: 0,
    };
    let mut deadline_ns = monotonic_ns().saturating_add(period_ns);
    let mut last_wake_ns: Option<u64> = None;
    for _ in 0..cycles {
        sleep_until_ns(deadline_ns);
        let wake_at_ns = monotonic_ns();
        work()?;
        let end_ns = monotonic_ns();
        let wake_ns = wake_at_ns.saturating_sub(deadline_ns);
        let compute_ns = end_ns.saturating_sub(wake_at_ns);
        record(&mut p.wake, wake_ns);
        record(&mut p.compute, compute_ns);
        if let Some(last) = last_wake_ns {
            record(&mut p.interval, wake_at_ns.saturating_sub(last));
        }
        last_wake_ns = Some(wake_at_ns);
        p.misses
            .count(attribution.classify(wake_ns, compute_ns, period_ns));
        p.cycles += 1;
        deadline_ns = deadline_ns.saturating_add(period_ns);
        while deadline_ns < end_ns {
            deadline_ns = deadline_ns.saturating_add(period_ns);
            p.skipped_deadlines += 1;
        }
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_cycle_is_measured_and_every_miss_attributed() {
        let period_ns = 200_000;
        let mut k = 0u32;
        // Every 5th cycle works for three periods: a miss each time. With a wake share that no
        // wake-up can exceed, every miss is a compute miss, whatever the machine does.
        let never = Attribution {
            wake_share_ns: u64::MAX,
        };
        let p = run_paced(period_ns, 50, never, || {
            k += 1;
            if k.is_multiple_of(5) {
                let until = monotonic_ns() + 3 * period_ns;
                while monotonic_ns() < until {
                    std::hint::spin_loop();
                }
            }
            Ok(())
        })
        .expect("runs");
        assert_eq!(p.cycles, 50);
        assert_eq!(p.wake.len(), 50);
        assert_eq!(p.compute.len(), 50);
        assert_eq!(p.interval.len(), 49);
        assert_eq!(p.misses.total, p.misses.wake + p.misses.compute);
        assert!(p.misses.compute >= 10, "{:?}", p.misses);
        assert_eq!(p.misses.wake, 0);
        assert!(p.skipped_deadlines >= 10, "{}", p.skipped_deadlines);
    }

    #[test]
    fn work_errors_stop_the_loop() {
        let r = run_paced(100_000, 10, Attribution::half_of(100_000), || {
            anyhow::bail!("boom")
        });
        assert!(r.is_err());
    }
}
