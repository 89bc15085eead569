//! `tita jitter qp`: the planner's full cycle (kinematics, build, solve, integrate) in-process,
//! back to back over the states of repeated paper reaches, each cycle timed into a preallocated
//! histogram. No pacing and no IPC: what the cycle itself costs. A cycle longer than the period
//! counts as a (compute) miss.

use std::path::Path;

use anyhow::Result;
use clap::Args;
use serde::Serialize;
use shared_types::msg::CycleMode;
use tita_ipc::monotonic_ns;

use super::report::{finish, Summary};
use super::stats::{histogram, record, Attribution, Misses, Stats};
use super::workload::ReachWorkload;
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
    solve_us: Option<Stats>,
    iterations_mean: f64,
    cycle_modes: CycleModeCounts,
    /// Solves the active-set backend handed to Clarabel.
    solver_fallbacks: u64,
}

pub fn run(args: &QpArgs, config: Option<&Path>) -> Result<()> {
    let budget = args.measure.budget()?;
    let length = args.measure.length(Length::Cycles(100_000))?;
    let mut work = ReachWorkload::new(config)?;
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
    let details = QpDetails {
        solve_us: Stats::of(&solve),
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
        &[("compute", &compute), ("solve", &solve)],
        budget,
        args.measure.json.as_deref(),
    )
}
