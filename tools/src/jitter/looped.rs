//! `tita jitter loop`: the planner cycle (the paper reach on the kinematic plant, as in `qp`)
//! paced on absolute deadlines, pinned, under SCHED_FIFO, memory locked: the service loop's
//! timing without the IPC. Per cycle: wake latency, compute, interval; misses by cause.

use std::path::Path;

use anyhow::Result;
use clap::Args;

use super::timer::run_paced;
use super::workload::{ProblemArgs, ReachWorkload};
use super::{apply_rt, Length, MeasureArgs, PacingArgs, RtArgs};

#[derive(Debug, Args)]
pub struct LoopArgs {
    #[command(flatten)]
    measure: MeasureArgs,
    #[command(flatten)]
    pacing: PacingArgs,
    #[command(flatten)]
    rt: RtArgs,
    #[command(flatten)]
    problem: ProblemArgs,
}

pub fn run(args: &LoopArgs, config: Option<&Path>) -> Result<()> {
    // Option errors before any work.
    args.measure.budget()?;
    let period_ns = args.pacing.period_ns();
    let cycles = args
        .measure
        .length(Length::Cycles(10_000))?
        .cycles_at(period_ns);
    let mut work = ReachWorkload::new(config, &args.problem)?;
    // Settings first (mlockall then covers the planner's memory), a warm-up cycle second, so
    // that the first measured cycle does not pay for first-touch page faults.
    let rt = apply_rt(&args.rt.paced_request());
    work.cycle()?;
    let p = run_paced(period_ns, cycles, args.pacing.attribution(), || {
        work.cycle().map(|_| ())
    })?;
    p.report("loop", &args.pacing, &args.measure, rt)
}
