//! What every mode measures and judges: fixed-bound histograms, percentiles, deadline misses
//! and their attribution, the miss budget.

use anyhow::{Context, Result};
use hdrhistogram::Histogram;
use serde::Serialize;

/// Largest value a histogram holds, ns (10 s; larger values are clamped to it).
const HISTOGRAM_MAX_NS: u64 = 10_000_000_000;

/// A histogram of nanoseconds, 1 ns .. 10 s at 3 significant digits. Its buckets are allocated
/// here, once: recording into it never allocates, so measuring disturbs nothing.
pub fn histogram() -> Result<Histogram<u64>> {
    Histogram::new_with_bounds(1, HISTOGRAM_MAX_NS, 3).context("histogram bounds")
}

/// Records `ns` without allocating (values beyond the bounds are clamped).
pub fn record(h: &mut Histogram<u64>, ns: u64) {
    h.saturating_record(ns.max(1));
}

/// Percentiles of one measured quantity, µs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stats {
    pub min: f64,
    pub p50: f64,
    pub p90: f64,
    pub p99: f64,
    pub p999: f64,
    pub p9999: f64,
    pub max: f64,
}

impl Stats {
    /// The percentiles of a ns histogram, in µs; `None` when it holds nothing.
    pub fn of(h: &Histogram<u64>) -> Option<Self> {
        if h.is_empty() {
            return None;
        }
        let us = |ns: u64| ns as f64 / 1000.0;
        Some(Self {
            min: us(h.min()),
            p50: us(h.value_at_quantile(0.5)),
            p90: us(h.value_at_quantile(0.9)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            p9999: us(h.value_at_quantile(0.9999)),
            max: us(h.max()),
        })
    }
}

/// Why a cycle missed its deadline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissCause {
    /// The wake-up came so late that the cycle could not make it: the machine's (scheduler,
    /// timer, IPC wake-up) fault, not ours.
    Wake,
    /// The work took too long.
    Compute,
}

/// How misses are told apart.
///
/// A cycle has `budget_ns` from its deadline (or its input's stamp) to the next one and misses
/// when `wake + compute > budget`. The budget is split into a wake share (`wake_share_ns`) and
/// a compute share (the rest). A miss is blamed on the part that overran its share: `Wake` if
/// the wake latency alone exceeded the wake share, else `Compute` (the compute then necessarily
/// exceeded its share). With the wake share equal to the budget this is "the wake latency alone
/// consumed the budget".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attribution {
    pub wake_share_ns: u64,
}

impl Attribution {
    /// The default wake share: half the period. Our compute needs about 5 % of a 1 ms period,
    /// so a wake-up that ate half of it is the machine's fault; below that, a miss means the
    /// compute took more than half the period, which is ours.
    pub fn half_of(period_ns: u64) -> Self {
        Self {
            wake_share_ns: period_ns / 2,
        }
    }

    /// `None` when the cycle met its deadline, else why it missed.
    pub fn classify(&self, wake_ns: u64, compute_ns: u64, budget_ns: u64) -> Option<MissCause> {
        if wake_ns.saturating_add(compute_ns) <= budget_ns {
            None
        } else if wake_ns > self.wake_share_ns {
            Some(MissCause::Wake)
        } else {
            Some(MissCause::Compute)
        }
    }
}

/// Deadline misses by cause (`total = wake + compute` by construction).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize)]
pub struct Misses {
    pub total: u64,
    pub wake: u64,
    pub compute: u64,
}

impl Misses {
    /// Counts one cycle's outcome.
    pub fn count(&mut self, miss: Option<MissCause>) {
        match miss {
            None => return,
            Some(MissCause::Wake) => self.wake += 1,
            Some(MissCause::Compute) => self.compute += 1,
        }
        self.total += 1;
    }
}

/// How many misses a run may have and still pass.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Budget {
    /// No budget: every run passes.
    Unlimited,
    /// At most this many misses.
    Misses(u64),
    /// At most this fraction of the cycles missing.
    Ratio(f64),
}

impl Budget {
    /// `true` when `misses` out of `cycles` exceed the budget.
    pub fn exceeded(&self, misses: u64, cycles: u64) -> bool {
        match *self {
            Self::Unlimited => false,
            Self::Misses(max) => misses > max,
            Self::Ratio(r) => cycles > 0 && misses as f64 > r * cycles as f64,
        }
    }

    /// The verdict of a run.
    pub fn verdict(&self, misses: u64, cycles: u64) -> Verdict {
        if self.exceeded(misses, cycles) {
            Verdict::Fail
        } else {
            Verdict::Pass
        }
    }
}

/// The verdict of a run against its miss budget.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    Pass,
    Fail,
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD_NS: u64 = 1_000_000;

    #[test]
    fn a_cycle_that_ends_by_the_next_deadline_is_no_miss() {
        let a = Attribution::half_of(PERIOD_NS);
        assert_eq!(a.classify(0, 0, PERIOD_NS), None);
        assert_eq!(a.classify(400_000, 600_000, PERIOD_NS), None);
        assert_eq!(a.classify(0, PERIOD_NS, PERIOD_NS), None);
    }

    #[test]
    fn misses_are_blamed_on_the_part_that_overran_its_share() {
        let a = Attribution::half_of(PERIOD_NS);
        // Late wake-up, ordinary compute.
        assert_eq!(
            a.classify(980_000, 45_000, PERIOD_NS),
            Some(MissCause::Wake)
        );
        // Wake latency alone consumed the whole budget.
        assert_eq!(a.classify(5_000_000, 1, PERIOD_NS), Some(MissCause::Wake));
        // Prompt wake-up, compute overran.
        assert_eq!(
            a.classify(50_000, 1_200_000, PERIOD_NS),
            Some(MissCause::Compute)
        );
        // Exactly at the share is still within it.
        assert_eq!(
            a.classify(500_000, 500_001, PERIOD_NS),
            Some(MissCause::Compute)
        );
        assert_eq!(
            a.classify(500_001, 500_000, PERIOD_NS),
            Some(MissCause::Wake)
        );
    }

    #[test]
    fn a_wake_share_equal_to_the_budget_means_wake_alone_consumed_it() {
        let a = Attribution {
            wake_share_ns: PERIOD_NS,
        };
        assert_eq!(
            a.classify(900_000, 200_000, PERIOD_NS),
            Some(MissCause::Compute)
        );
        assert_eq!(a.classify(1_000_001, 0, PERIOD_NS), Some(MissCause::Wake));
    }

    #[test]
    fn every_miss_has_exactly_one_cause() {
        let a = Attribution::half_of(PERIOD_NS);
        let mut m = Misses::default();
        for wake in (0..3_000_000).step_by(70_001) {
            for compute in (0..3_000_000).step_by(90_001) {
                m.count(a.classify(wake, compute, PERIOD_NS));
            }
        }
        assert!(m.total > 0 && m.wake > 0 && m.compute > 0);
        assert_eq!(m.total, m.wake + m.compute);
    }

    #[test]
    fn budget_by_count_and_ratio() {
        assert!(!Budget::Unlimited.exceeded(1_000, 1_000));
        assert!(!Budget::Misses(0).exceeded(0, 10));
        assert!(Budget::Misses(0).exceeded(1, 10));
        assert!(!Budget::Misses(3).exceeded(3, 10));
        assert!(Budget::Misses(3).exceeded(4, 10));
        assert!(!Budget::Ratio(0.01).exceeded(10, 1_000));
        assert!(Budget::Ratio(0.01).exceeded(11, 1_000));
        assert!(!Budget::Ratio(0.0).exceeded(0, 0));
        assert_eq!(Budget::Misses(0).verdict(1, 5), Verdict::Fail);
        assert_eq!(Budget::Misses(1).verdict(1, 5), Verdict::Pass);
    }

    #[test]
    fn stats_are_ordered_and_in_microseconds() {
        let mut h = histogram().expect("bounds");
        assert_eq!(Stats::of(&h), None);
        for ns in 1..=100_000u64 {
            record(&mut h, ns * 10);
        }
        let s = Stats::of(&h).expect("not empty");
        let v = [s.min, s.p50, s.p90, s.p99, s.p999, s.p9999, s.max];
        assert!(v.windows(2).all(|w| w[0] <= w[1]), "{v:?}");
        assert!((s.min - 0.01).abs() < 1e-9, "{}", s.min);
        assert!((s.p50 - 500.0).abs() < 1.0, "{}", s.p50);
        assert!((s.max - 1000.0).abs() < 1.0, "{}", s.max);
    }

    #[test]
    fn out_of_range_values_are_clamped_not_lost() {
        let mut h = histogram().expect("bounds");
        record(&mut h, 0);
        record(&mut h, u64::MAX);
        assert_eq!(h.len(), 2);
        assert!(h.max() >= HISTOGRAM_MAX_NS / 2);
    }
}
