//! `tita jitter`: does the planner meet its deadline, and where does the time go.
//!
//! `qp`: the planner's full cycle (kinematics, build, solve, integrate) in-process over the
//! states of paper reaches driven by the kinematic plant, timed per cycle into a preallocated
//! histogram (recording never allocates).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Args, Subcommand};
use hdrhistogram::Histogram;
use planner_svc::plant::KinematicPlant;
use planner_svc::{MonotonicClock, Planner, TaskRequest};
use serde::Serialize;
use shared_types::config::Config;
use shared_types::msg::{CycleMode, TaskKind};

#[derive(Debug, Args)]
pub struct JitterArgs {
    #[command(subcommand)]
    mode: JitterMode,
}

#[derive(Debug, Subcommand)]
enum JitterMode {
    /// The planner cycle in-process over reach states (no pacing, no IPC).
    Qp(QpArgs),
}

#[derive(Debug, Args)]
struct QpArgs {
    /// Number of cycles to time.
    #[arg(long, default_value_t = 100_000)]
    cycles: u64,
    /// Cycle deadline used to count misses, µs.
    #[arg(long, default_value_t = 1000)]
    period_us: u64,
    /// Non-zero exit when more cycles than this miss the deadline.
    #[arg(long)]
    budget_misses: Option<u64>,
    /// Write the summary as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

/// Percentiles of one measured quantity, µs.
#[derive(Debug, Serialize)]
struct Stats {
    min: f64,
    p50: f64,
    p90: f64,
    p99: f64,
    p999: f64,
    p9999: f64,
    max: f64,
}

impl Stats {
    fn of(h: &Histogram<u64>) -> Self {
        let us = |ns: u64| ns as f64 / 1000.0;
        Self {
            min: us(h.min()),
            p50: us(h.value_at_quantile(0.5)),
            p90: us(h.value_at_quantile(0.9)),
            p99: us(h.value_at_quantile(0.99)),
            p999: us(h.value_at_quantile(0.999)),
            p9999: us(h.value_at_quantile(0.9999)),
            max: us(h.max()),
        }
    }
}

#[derive(Debug, Serialize)]
struct Misses {
    total: u64,
    wake: u64,
    compute: u64,
}

#[derive(Debug, Serialize)]
struct QpSummary {
    mode: &'static str,
    cycles: u64,
    period_us: u64,
    compute_us: Stats,
    solve_us: Stats,
    iterations_mean: f64,
    cycle_modes: CycleModeCounts,
    misses: Misses,
    verdict: &'static str,
}

#[derive(Debug, Default, Serialize)]
struct CycleModeCounts {
    hard: u64,
    soft: u64,
    relaxed: u64,
    fallback: u64,
}

pub fn run(args: &JitterArgs, config: Option<&Path>) -> Result<()> {
    match &args.mode {
        JitterMode::Qp(a) => run_qp(a, config),
    }
}

/// `std::time::Instant` as the planner's clock.
struct InstantClock(Instant);

impl MonotonicClock for InstantClock {
    fn now_ns(&self) -> u64 {
        self.0.elapsed().as_nanos() as u64
    }
}

fn histogram() -> Result<Histogram<u64>> {
    // 1 ns .. 10 s at 3 significant digits, allocated once up front.
    Histogram::new_with_bounds(1, 10_000_000_000, 3).context("histogram bounds")
}

fn run_qp(args: &QpArgs, config: Option<&Path>) -> Result<()> {
    if args.cycles == 0 {
        bail!("--cycles must be at least 1");
    }
    let cfg = Config::load(config)?;
    let urdf = shared_types::model::urdf_text(cfg.model.urdf_path())?;
    let mut planner = Planner::new(&cfg, &urdf)?;
    let r = &cfg.robot;
    let q0 = [
        0.0,
        0.0,
        r.nominal_height_m,
        0.0,
        r.arm_home_rad[0],
        r.arm_home_rad[1],
        r.arm_home_rad[2],
    ];
    let y0 = planner.kinematics().ee_position(&q0).y;
    let reach = TaskRequest {
        id: 1,
        kind: TaskKind::Reach,
        target_m: [2.0, y0, 0.8],
        duration_s: 0.0,
        mode: None,
    };
    // One reach lasts this many cycles, then the plant and task restart.
    let reach_cycles = (10.0 / cfg.timing.dt_s).round() as u64;

    let mut compute = histogram()?;
    let mut solve = histogram()?;
    let mut counts = CycleModeCounts::default();
    let mut iterations = 0u64;
    let mut misses = 0u64;
    let deadline_ns = args.period_us * 1000;
    let mut plant = KinematicPlant::at_rest(q0, cfg.timing.dt_s);
    let clock = InstantClock(Instant::now());
    for k in 0..args.cycles {
        if k % reach_cycles == 0 {
            plant = KinematicPlant::at_rest(q0, cfg.timing.dt_s);
            planner.set_previous_accel([0.0; 7]);
            planner.set_task(reach)?;
        }
        let input = plant.input();
        let t0 = clock.now_ns();
        let out = planner.step_timed(&input, &clock)?;
        let ns = clock.now_ns() - t0;
        compute.saturating_record(ns.max(1));
        solve.saturating_record(out.solve_ns.max(1));
        iterations += u64::from(out.iterations);
        if ns > deadline_ns {
            misses += 1;
        }
        match out.mode {
            CycleMode::Hard => counts.hard += 1,
            CycleMode::Soft => counts.soft += 1,
            CycleMode::Relaxed => counts.relaxed += 1,
            CycleMode::Fallback => counts.fallback += 1,
            CycleMode::Idle => {}
        }
        plant.apply(&out);
    }
    let over_budget = args.budget_misses.is_some_and(|b| misses > b);
    let summary = QpSummary {
        mode: "qp",
        cycles: args.cycles,
        period_us: args.period_us,
        compute_us: Stats::of(&compute),
        solve_us: Stats::of(&solve),
        iterations_mean: iterations as f64 / args.cycles as f64,
        cycle_modes: counts,
        misses: Misses {
            total: misses,
            wake: 0,
            compute: misses,
        },
        verdict: if over_budget { "fail" } else { "pass" },
    };
    print_stats("compute", &summary.compute_us);
    print_stats("solve", &summary.solve_us);
    print_ascii_histogram(&compute);
    println!(
        "cycles {}  misses {} (> {} µs)  iterations/cycle {:.2}  modes {:?}  verdict {}",
        summary.cycles,
        misses,
        args.period_us,
        summary.iterations_mean,
        summary.cycle_modes,
        summary.verdict
    );
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&summary)?;
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    }
    if over_budget {
        bail!(
            "{misses} deadline misses exceed the budget of {}",
            args.budget_misses.unwrap_or(0)
        );
    }
    Ok(())
}

fn print_stats(name: &str, s: &Stats) {
    println!(
        "{name:>8} µs: min {:.1}  p50 {:.1}  p90 {:.1}  p99 {:.1}  p99.9 {:.1}  p99.99 {:.1}  max {:.1}",
        s.min, s.p50, s.p90, s.p99, s.p999, s.p9999, s.max
    );
}

/// A logarithmic ASCII histogram of a ns histogram, in µs buckets.
fn print_ascii_histogram(h: &Histogram<u64>) {
    let edges_us = [
        5u64, 10, 20, 30, 40, 50, 75, 100, 150, 250, 500, 1000, 2000, 5000,
    ];
    let total = h.len().max(1);
    let mut lo = 0u64;
    for &hi in edges_us.iter().chain(std::iter::once(&u64::MAX)) {
        let count = h.count_between(lo * 1000, hi.saturating_mul(1000).saturating_sub(1));
        if count > 0 {
            let bar = ((count as f64 / total as f64) * 60.0).ceil() as usize;
            let label = if hi == u64::MAX {
                format!("≥{lo}")
            } else {
                format!("{lo}-{hi}")
            };
            println!("{label:>10} µs {count:>9} {}", "#".repeat(bar));
        }
        lo = hi;
    }
}
