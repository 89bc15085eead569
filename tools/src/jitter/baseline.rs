//! `tita jitter baseline`: the timer loop of `loop` with no work, like `cyclictest`. Its wake
//! latency is the machine's (timer, scheduler, virtualisation); compare it with `loop`'s to
//! tell the machine's jitter from ours.

use anyhow::Result;
use clap::Args;

use super::timer::run_paced;
use super::{apply_rt, Length, MeasureArgs, PacingArgs, RtArgs};

#[derive(Debug, Args)]
pub struct BaselineArgs {
    #[command(flatten)]
    measure: MeasureArgs,
    #[command(flatten)]
    pacing: PacingArgs,
    #[command(flatten)]
    rt: RtArgs,
}

pub fn run(args: &BaselineArgs) -> Result<()> {
    args.measure.budget()?;
    let period_ns = args.pacing.period_ns();
    let cycles = args
        .measure
        .length(Length::Cycles(10_000))?
        .cycles_at(period_ns);
    let rt = apply_rt(&args.rt.paced_request());
    let p = run_paced(period_ns, cycles, args.pacing.attribution(), || Ok(()))?;
    p.report("baseline", &args.pacing, &args.measure, rt)
}
