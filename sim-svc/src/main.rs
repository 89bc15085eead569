//! `sim-svc`: the simulated robot as a service.
//!
//! Publishes a `RobotState` every step and applies the `WholeBodyCommand`s it receives, exactly
//! like the bridge to the real robot will: the planner cannot tell them apart.
//!
//! Pacing:
//! * `lockstep`: publish state k, wait for the command answering k, step. Deterministic and as
//!   fast as the machine allows. A planner that stops answering is detected after
//!   `--command-timeout-ms`; the simulator then steps on real-time deadlines with the onboard
//!   watchdog holding the robot, and returns to lockstep as soon as commands come back.
//! * `realtime`: step on absolute deadlines of `timing.dt_s`, applying the newest command that
//!   arrived during the period (the last one is held otherwise).

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, ValueEnum};
use shared_types::config::Config;
use shared_types::ipc::{monotonic_ns, sleep_until_ns, Domain, WaitOutcome};
use shared_types::msg::{RobotState, WholeBodyCommand};
use sim_svc::Simulator;
use tracing::{info, warn};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Pace {
    Lockstep,
    Realtime,
}

#[derive(Debug, Parser)]
#[command(
    name = "sim-svc",
    version,
    about = "Rapier simulation of TITA-PiPER as an iceoryx2 service"
)]
struct Cli {
    /// Configuration file overlaid on the built-in defaults.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// iceoryx2 domain (isolates parallel runs).
    #[arg(long, default_value = shared_types::service::DEFAULT_DOMAIN)]
    domain: String,
    /// Pacing of the simulation.
    #[arg(long, value_enum, default_value_t = Pace::Lockstep)]
    pace: Pace,
    /// Lockstep: how long to wait for the command answering a state before the planner counts
    /// as silent, ms.
    #[arg(long, default_value_t = 200)]
    command_timeout_ms: u64,
    /// Stop after this much simulated time, s (default: run until stopped).
    #[arg(long)]
    duration: Option<f64>,
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        .init();
    match run(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("sim-svc: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// Counters of the service loop.
#[derive(Debug, Default)]
struct LoopStats {
    steps: u64,
    rejected: u64,
    silent_periods: u64,
    late_wakes: u64,
}

fn run(cli: Cli) -> Result<()> {
    let cfg = Config::load(cli.config.as_deref())?;
    if let Some(d) = cli.duration {
        anyhow::ensure!(
            d.is_finite() && d > 0.0,
            "--duration must be positive, got {d}"
        );
    }
    anyhow::ensure!(
        cli.command_timeout_ms > 0,
        "--command-timeout-ms must be at least 1"
    );
    let urdf = shared_types::model::urdf_text(cfg.model.urdf_path())?;
    let mut sim = Simulator::new(&cfg, &urdf).context("building the simulation")?;

    let domain = Domain::open(&cli.domain, "sim-svc")
        .with_context(|| format!("opening domain {:?}", cli.domain))?;
    if domain.cleaned_at_open() > 0 {
        info!(
            cleaned = domain.cleaned_at_open(),
            "removed resources of dead processes"
        );
    }
    // Registered after the domain is open so that these handlers, not iceoryx2's, are in place.
    let stop = Arc::new(AtomicBool::new(false));
    signal_hook::flag::register(signal_hook::consts::SIGINT, Arc::clone(&stop))?;
    signal_hook::flag::register(signal_hook::consts::SIGTERM, Arc::clone(&stop))?;

    let mut states = domain.outbox::<RobotState>()?;
    let mut commands = domain.inbox::<WholeBodyCommand>()?;
    info!(domain = %cli.domain, pace = ?cli.pace, "sim-svc running");

    let dt_ns = (cfg.timing.dt_s * 1e9).round() as u64;
    let timeout = Duration::from_millis(cli.command_timeout_ms);
    let mut stats = LoopStats::default();
    let mut state = RobotState::default();
    let mut peer_silent = false;
    let mut next_deadline_ns = monotonic_ns() + dt_ns;

    while !stop.load(Ordering::Relaxed) {
        if cli.duration.is_some_and(|d| sim.time_s() >= d) {
            break;
        }
        sim.fill_state(&mut state);
        let header = states.send(&state)?;

        let lockstep = cli.pace == Pace::Lockstep && !peer_silent;
        if lockstep {
            // Wait for the answer to this state; older answers are dropped.
            let deadline = monotonic_ns() + timeout.as_nanos() as u64;
            loop {
                let left = deadline.saturating_sub(monotonic_ns());
                match commands.wait(Duration::from_nanos(left))? {
                    WaitOutcome::Received(cmd) => {
                        apply(&mut sim, &cmd, &mut stats);
                        if cmd.answers_state_seq >= header.seq {
                            break;
                        }
                    }
                    WaitOutcome::TimedOut => {
                        warn!(
                            state_seq = header.seq,
                            "no command within {} ms: planner silent; holding on real-time pace",
                            cli.command_timeout_ms
                        );
                        peer_silent = true;
                        stats.silent_periods += 1;
                        next_deadline_ns = monotonic_ns() + dt_ns;
                        break;
                    }
                    WaitOutcome::Interrupted => break,
                }
                if stop.load(Ordering::Relaxed) {
                    break;
                }
            }
        } else {
            sleep_until_ns(next_deadline_ns);
            let now = monotonic_ns();
            if now > next_deadline_ns + dt_ns {
                stats.late_wakes += 1;
                // Do not try to catch up a burst of missed periods: restart the grid.
                next_deadline_ns = now;
            }
            next_deadline_ns += dt_ns;
            if let Some(cmd) = commands.try_latest()? {
                apply(&mut sim, &cmd, &mut stats);
                if peer_silent {
                    info!("commands are back: resuming {:?} pace", cli.pace);
                    peer_silent = false;
                }
            }
        }
        sim.step();
        stats.steps += 1;
    }
    info!(
        steps = stats.steps,
        sim_time_s = sim.time_s(),
        rejected = stats.rejected,
        silent_periods = stats.silent_periods,
        late_wakes = stats.late_wakes,
        "sim-svc stopped"
    );
    Ok(())
}

fn apply(sim: &mut Simulator, cmd: &WholeBodyCommand, stats: &mut LoopStats) {
    if let Err(why) = sim.apply_command(cmd) {
        stats.rejected += 1;
        // Rate-limited: the first few, then every 1000th.
        if stats.rejected <= 5 || stats.rejected.is_multiple_of(1000) {
            warn!(
                rejected = stats.rejected,
                "command {} rejected: {why}", cmd.header.seq
            );
        }
    }
}
