//! The output shared by every mode: one summary shape (printed and as JSON), percentile lines
//! and ASCII histograms of every measured quantity, the verdict and the exit status.

use std::path::Path;

use anyhow::{bail, Context, Result};
use hdrhistogram::Histogram;
use serde::Serialize;

use super::rt::RtFlags;
use super::stats::{Budget, Misses, Stats, Verdict};

/// The summary of a run. The common keys come first; `details` holds the mode's own.
///
/// `wake_us` and `e2e_us` are `null` in the modes that do not measure them, so that every
/// summary has the same keys.
#[derive(Debug, Serialize)]
pub struct Summary<D: Serialize> {
    pub mode: &'static str,
    pub cycles: u64,
    pub period_us: u64,
    pub rt: RtFlags,
    pub wake_us: Option<Stats>,
    pub compute_us: Option<Stats>,
    pub e2e_us: Option<Stats>,
    pub misses: Misses,
    pub verdict: Verdict,
    #[serde(flatten)]
    pub details: D,
}

/// A measured quantity to print: its name and its histogram of nanoseconds.
pub type Shown<'a> = (&'a str, &'a Histogram<u64>);

/// Prints the quantities' percentiles and histograms and the verdict, writes the JSON, and
/// fails when the run exceeded its miss budget (after writing, so a failed run is on record).
pub fn finish<D: Serialize>(
    summary: &Summary<D>,
    shown: &[Shown<'_>],
    budget: Budget,
    json: Option<&Path>,
) -> Result<()> {
    for (name, h) in shown {
        print_stats(name, h);
    }
    for (name, h) in shown {
        println!("{name} (µs):");
        print_ascii_histogram(h);
    }
    let m = &summary.misses;
    println!(
        "{}: {} cycles, period {} µs, rt fifo {} pinned {} mlocked {}; misses {} (wake {}, compute {}); verdict {}",
        summary.mode,
        summary.cycles,
        summary.period_us,
        summary.rt.fifo,
        summary.rt.pinned,
        summary.rt.mlocked,
        m.total,
        m.wake,
        m.compute,
        match summary.verdict {
            Verdict::Pass => "pass",
            Verdict::Fail => "FAIL",
        }
    );
    if let Some(path) = json {
        let text = serde_json::to_string_pretty(summary)?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    if summary.verdict == Verdict::Fail {
        let allowed = match budget {
            Budget::Unlimited => String::from("no limit"),
            Budget::Misses(n) => format!("at most {n}"),
            Budget::Ratio(r) => format!("at most {r} of the cycles"),
        };
        bail!(
            "{} deadline misses in {} cycles exceed the budget ({allowed})",
            m.total,
            summary.cycles
        );
    }
    Ok(())
}

fn print_stats(name: &str, h: &Histogram<u64>) {
    match Stats::of(h) {
        Some(s) => println!(
            "{name:>16} µs: min {:.1}  p50 {:.1}  p90 {:.1}  p99 {:.1}  p99.9 {:.1}  p99.99 {:.1}  max {:.1}",
            s.min, s.p50, s.p90, s.p99, s.p999, s.p9999, s.max
        ),
        None => println!("{name:>16} µs: no samples"),
    }
}

/// Rows of an ASCII histogram.
const HISTOGRAM_ROWS: usize = 16;
/// Width of the longest bar, characters.
const BAR_WIDTH: f64 = 50.0;

/// Bucket edges (ns) of an ASCII histogram of values from `min_ns` to `max_ns`: geometric, so
/// that a tight body and a long tail both show; at most [`HISTOGRAM_ROWS`] buckets, the last
/// one closed at `max_ns`.
fn bucket_edges_ns(min_ns: u64, max_ns: u64) -> Vec<u64> {
    let lo = min_ns.max(1);
    let hi = max_ns.max(lo);
    let ratio = (hi as f64 / lo as f64).powf(1.0 / HISTOGRAM_ROWS as f64);
    let mut edges = vec![lo];
    for k in 1..HISTOGRAM_ROWS {
        let e = (lo as f64 * ratio.powi(k as i32)).round() as u64;
        if e > *edges.last().unwrap_or(&0) && e < hi {
            edges.push(e);
        }
    }
    edges.push(hi.saturating_add(1));
    edges
}

/// One line per bucket from the smallest to the largest value; bars are linear in the count,
/// and every non-empty bucket shows at least one `#`, so that single outliers are visible.
fn print_ascii_histogram(h: &Histogram<u64>) {
    if h.is_empty() {
        println!("    (empty)");
        return;
    }
    let edges = bucket_edges_ns(h.min(), h.max());
    let total = h.len() as f64;
    for w in edges.windows(2) {
        let count = h.count_between(w[0], w[1].saturating_sub(1));
        let bar = ((count as f64 / total) * BAR_WIDTH).ceil() as usize;
        let label = format!(
            "{:.1}-{:.1}",
            w[0] as f64 / 1000.0,
            w[1].saturating_sub(1) as f64 / 1000.0
        );
        println!("{label:>22} {count:>10} {}", "#".repeat(bar));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bucket_edges_cover_the_range_in_increasing_order() {
        for (lo, hi) in [(1, 1), (900_000, 1_100_000), (30, 8_000_000), (0, 0)] {
            let e = bucket_edges_ns(lo, hi);
            assert!(e.len() >= 2 && e.len() <= HISTOGRAM_ROWS + 1, "{e:?}");
            assert!(e.windows(2).all(|w| w[0] < w[1]), "{e:?}");
            assert_eq!(e[0], lo.max(1));
            assert_eq!(*e.last().unwrap(), hi.max(1) + 1);
        }
    }

    #[test]
    fn summary_has_the_common_keys_even_when_not_measured() {
        #[derive(Serialize)]
        struct Extra {
            extra: u32,
        }
        let s = Summary {
            mode: "x",
            cycles: 3,
            period_us: 1000,
            rt: RtFlags::default(),
            wake_us: None,
            compute_us: None,
            e2e_us: None,
            misses: Misses::default(),
            verdict: Verdict::Pass,
            details: Extra { extra: 7 },
        };
        let v = serde_json::to_value(&s).expect("serializes");
        for k in [
            "mode",
            "cycles",
            "period_us",
            "rt",
            "wake_us",
            "compute_us",
            "e2e_us",
            "misses",
            "verdict",
            "extra",
        ] {
            assert!(v.get(k).is_some(), "{k} missing in {v}");
        }
        assert_eq!(v["verdict"], "pass");
        assert_eq!(v["rt"]["mlocked"], false);
    }
}
