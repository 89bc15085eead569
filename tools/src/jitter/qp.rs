//! `tita jitter qp`: the planner's full cycle (kinematics, build, solve, integrate) in-process,
//! back to back over the states of repeated paper reaches, each cycle timed into a preallocated
//! histogram. No pacing and no IPC: what the cycle itself costs. A cycle longer than the period
//! counts as a (compute) miss.
//!
//! Then, right after in the same run, a synthetic workload of the same median length (a chain
//! of floating point operations, no memory traffic, no branches that depend on data) is timed
//! the same way and as often. Its tail is the machine's (interrupts, time the host gives to
//! other work): where the planner's p99.9 lies close to it, the planner's tail is mostly the
//! machine's too; beyond it, the planner's own.

use std::path::Path;

use anyhow::Result;
use clap::Args;
use serde::Serialize;
use shared_types::msg::CycleMode;
use tita_ipc::monotonic_ns;

use super::report::{finish, Summary};
use super::stats::{histogram, record, Attribution, Misses, Stats};
use super::workload::{ProblemArgs, ReachWorkload};
use super::{apply_rt, Length, MeasureArgs, RtArgs};

#[derive(Debug, Args)]
pub struct QpArgs {
    #[command(flatten)]
    measure: MeasureArgs,
    /// Cycle deadline used to count misses, µs.
    #[arg(long, default_value_t = 1000,
          value_parser = clap::value_parser!(u64).range(1..=10_000_000))]
    period_us: u64,
    #[command(flatten)]
    rt: RtArgs,
    #[command(flatten)]
    problem: ProblemArgs,
}

/// The cycles by the mode the planner used.
#[derive(Debug, Default, Serialize)]
struct CycleModeCounts {
    hard: u64,
    soft: u64,
    relaxed: u64,
    fallback: u64,
}

/// What `qp` reports beyond the common keys.
#[derive(Debug, Serialize)]
struct QpDetails {
    /// `--problem`.
    problem: &'static str,
    solve_us: Option<Stats>,
    /// The synthetic workload of the cycle's median length, timed as often.
    synthetic_us: Option<Stats>,
    iterations_mean: f64,
    cycle_modes: CycleModeCounts,
    /// Solves the active-set backend handed to Clarabel.
    solver_fallbacks: u64,
}

pub fn run(args: &QpArgs, config: Option<&Path>) -> Result<()> {
    let budget = args.measure.budget()?;
    let length = args.measure.length(Length::Cycles(100_000))?;
    let mut work = ReachWorkload::new(config, &args.problem)?;
    let mut compute = histogram()?;
    let mut solve = histogram()?;
    let rt = apply_rt(&args.rt.opt_in_request());

    let period_ns = args.period_us * 1000;
    // No wake-up in this mode: every miss is the compute's.
    let attribution = Attribution::half_of(period_ns);
    let mut counts = CycleModeCounts::default();
    let mut misses = Misses::default();
    let mut iterations = 0u64;
    let mut cycles = 0u64;
    let start_ns = monotonic_ns();
    loop {
        let done = match length {
            Length::Cycles(n) => cycles >= n,
            Length::Duration(d) => monotonic_ns().saturating_sub(start_ns) >= d.as_nanos() as u64,
        };
        if done {
            break;
        }
        let (out, ns) = work.cycle()?;
        record(&mut compute, ns);
        record(&mut solve, out.solve_ns);
        iterations += u64::from(out.iterations);
        misses.count(attribution.classify(0, ns, period_ns));
        match out.mode {
            CycleMode::Hard => counts.hard += 1,
            CycleMode::Soft => counts.soft += 1,
            CycleMode::Relaxed => counts.relaxed += 1,
            CycleMode::Fallback => counts.fallback += 1,
            CycleMode::Idle => {}
        }
        cycles += 1;
    }
    let synthetic = time_synthetic(compute.value_at_quantile(0.5), cycles)?;
    let details = QpDetails {
        problem: args.problem.name(),
        solve_us: Stats::of(&solve),
        synthetic_us: Stats::of(&synthetic),
        iterations_mean: iterations as f64 / cycles.max(1) as f64,
        cycle_modes: counts,
        solver_fallbacks: work.solver_fallbacks(),
    };
    println!(
        "iterations/cycle {:.2}  modes {:?}  solves handed to Clarabel {}",
        details.iterations_mean, details.cycle_modes, details.solver_fallbacks
    );
    let summary = Summary {
        mode: "qp",
        cycles,
        period_us: args.period_us,
        rt,
        wake_us: None,
        compute_us: Stats::of(&compute),
        e2e_us: None,
        misses,
        verdict: budget.verdict(misses.total, cycles),
        details,
    };
    finish(
        &summary,
        &[
            ("compute", &compute),
            ("solve", &solve),
            ("synthetic", &synthetic),
        ],
        budget,
        args.measure.json.as_deref(),
    )
}

/// One synthetic cycle: `steps` dependent multiply-adds.
fn spin(steps: u64) -> f64 {
    let mut x = 1.0f64;
    for i in 0..steps {
        x = x.mul_add(0.999_999_999, i as f64 * 1e-12);
    }
    std::hint::black_box(x)
}

/// Times `cycles` synthetic cycles calibrated to `median_ns` each (from the fastest of a few
/// calibration runs: the machine at its quietest).
fn time_synthetic(median_ns: u64, cycles: u64) -> Result<hdrhistogram::Histogram<u64>> {
    const CALIBRATION_STEPS: u64 = 200_000;
    let per_step_ns = (0..20)
        .map(|_| {
            let t0 = monotonic_ns();
            spin(CALIBRATION_STEPS);
            monotonic_ns().saturating_sub(t0) as f64 / CALIBRATION_STEPS as f64
        })
        .fold(f64::INFINITY, f64::min)
        .max(1e-3);
    let steps = (median_ns as f64 / per_step_ns).round() as u64;
    let mut h = histogram()?;
    for _ in 0..cycles {
        let t0 = monotonic_ns();
        spin(steps);
        record(&mut h, monotonic_ns().saturating_sub(t0));
    }
    Ok(h)
}
