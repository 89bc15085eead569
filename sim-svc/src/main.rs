//! `sim-svc`: the simulated robot as a service.
//!
//! Wiring only: the configuration, the domain's services, the signals, and the
//! [`robot_side::Driver`] running the [`sim_svc::Simulator`] (see `robot_side::driver` for the
//! lockstep and real-time pacing and the silent-planner rule).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Parser, ValueEnum};
use robot_side::service::{EventLog, ServiceLoop};
use robot_side::{Driver, Pace};
use shared_types::config::Config;
use shared_types::msg::{RobotState, WholeBodyCommand};
use sim_svc::Simulator;
use tita_ipc::SystemClock;
use tita_ipc::{Domain, Role};
use tracing::info;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum PaceArg {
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
    #[arg(long, value_enum, default_value_t = PaceArg::Lockstep)]
    pace: PaceArg,
    /// Lockstep: how long to wait for the command answering a state before the planner counts
    /// as silent, ms.
    #[arg(long, default_value_t = 200,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    command_timeout_ms: u64,
    /// Stop after this much simulated time, s (default: run until stopped).
    #[arg(long, value_parser = robot_side::cli::positive_seconds)]
    duration: Option<f64>,
}

fn main() -> std::process::ExitCode {
    robot_side::cli::main("sim-svc", "info", || run(Cli::parse()))
}

fn run(cli: Cli) -> Result<()> {
    let cfg = Config::load(cli.config.as_deref())?;
    let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
    let sim = Simulator::new(&cfg, &urdf).context("building the simulation")?;

    let domain = Domain::open_as(&cli.domain, Role::Robot)?;
    if domain.cleaned_at_open() > 0 {
        info!(
            cleaned = domain.cleaned_at_open(),
            "removed resources of dead processes"
        );
    }
    // Registered after the domain is open so that these handlers, not iceoryx2's, are in place.
    let stop = robot_side::service::stop_on_signals()?;

    let mut states = domain.outbox::<RobotState>()?;
    let mut commands = domain.inbox::<WholeBodyCommand>()?;
    let pace = match cli.pace {
        PaceArg::Lockstep => Pace::Lockstep,
        PaceArg::Realtime => Pace::Realtime,
    };
    info!(domain = %cli.domain, ?pace, "sim-svc running");

    let timeout = Duration::from_millis(cli.command_timeout_ms);
    let mut driver = Driver::new(sim, pace, cfg.timing.dt_s, timeout);
    ServiceLoop {
        stop: &stop,
        until_s: cli.duration,
        log: EventLog::new(pace, cli.command_timeout_ms),
    }
    .run(
        &mut driver,
        &mut states,
        &mut commands,
        &SystemClock,
        |_| {},
    )?;
    let stats = driver.stats();
    let sim = driver.robot();
    let c = sim.supervisor().counters();
    info!(
        periods = stats.periods,
        sim_time_s = sim.time_s(),
        accepted = c.commands_accepted,
        rejected = c.commands_rejected,
        discontinuous = c.commands_discontinuous,
        watchdog_trips = sim.supervisor().watchdog().trips(),
        hold_periods = c.hold_periods,
        states_unanswered = c.states_unanswered,
        silent_periods = stats.silent_periods,
        late_wakes = stats.late_wakes,
        "sim-svc stopped"
    );
    Ok(())
}
