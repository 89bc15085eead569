//! The command line of `planner-svc`.

use std::path::PathBuf;

use clap::Parser;
use shared_types::service::DEFAULT_DOMAIN;

use crate::waiting::WakeMode;

#[derive(Debug, Parser)]
#[command(
    name = "planner-svc",
    version,
    about = "Whole-body QP planner service of the TITA-PiPER stack"
)]
pub struct Cli {
    /// Configuration file overlaid on the built-in defaults (config/default.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// IPC domain: isolates this run's services from other runs on the host.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_DOMAIN)]
    pub domain: String,
    /// A robot side silent for this long is reported (and the planner keeps waiting).
    #[arg(long, value_name = "MS", default_value_t = 500,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    pub state_timeout_ms: u64,
    /// How to wait for the next robot state: `predict` sleeps until shortly before a regular
    /// stream's next state and polls for it (event wake-ups otherwise), `event` sleeps on the
    /// state's event, `poll` spins (burns a core).
    #[arg(long, value_enum, value_name = "MODE", default_value_t = WakeMode::Predict)]
    pub wake: WakeMode,
    /// With `--wake predict`: wake this long before the next state is due (covers the timer's
    /// own wake-up latency on this machine: `tita jitter baseline` measures it), µs. At most a
    /// quarter of the period is used.
    #[arg(long, value_name = "US", default_value_t = 150,
          value_parser = clap::value_parser!(u64).range(0..=100_000))]
    pub wake_lead_us: u64,
    /// With `--wake predict`: poll this long after the state is due before waiting on its
    /// event (covers the robot side's own publication delay), µs. At most a quarter of the
    /// period is used.
    #[arg(long, value_name = "US", default_value_t = 250,
          value_parser = clap::value_parser!(u64).range(0..=100_000))]
    pub wake_window_us: u64,
    /// Write the QPs of every Nth cycle to FILE as JSON lines (see `qp::record` for the keys),
    /// from a writer thread: the loop never waits for it and counts the cycles it drops.
    #[arg(long, value_name = "FILE")]
    pub dump_qp: Option<PathBuf>,
    /// Dump every Nth cycle (with `--dump-qp`).
    #[arg(long, value_name = "N", default_value_t = 1, requires = "dump_qp",
          value_parser = clap::value_parser!(u64).range(1..))]
    pub dump_qp_every: u64,
}
