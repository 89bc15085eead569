//! `tita`: the command-line tool of the TITA-PiPER stack.
//!
//! * `tita kin`: query the planner's kinematics (EE position, Jacobian, J̇q̇).
//! * `tita run`: launch both services, run a scenario, report it.
//! * `tita jitter`: timing of the planner cycle against its deadline.
//! * `tita can`: encode and decode the PiPER arm's CAN frames (candump logs).
//! * `tita record` / `tita view`: record a running domain as MCAP / serve it live to Foxglove.
//! * `tita replay`: feed a recording through the planner node and compare its commands.
//! * `tita plot`: the run figure from a recording.
//! * `tita sweep`: the reachability and accuracy map over a grid of targets, in parallel and
//!   sharded across a cluster.
//! * `tita task send`: a task into a running domain, followed until it settles or fails.
//! * `tita sim dynamics`: the simulator's mass matrix, bias forces and accelerations at a state.

use tools::{can, jitter, kin, record, run, sim, sweep, task};

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "tita", version, about = "TITA-PiPER whole-body planning stack")]
struct Cli {
    /// Configuration file overlaid on the built-in defaults (config/default.toml).
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Launch planner and simulator, run a scenario (the paper's reach by default), report it.
    Run(run::RunArgs),
    /// Evaluate the planner's kinematics at a configuration.
    Kin(kin::KinArgs),
    /// Measure the planner's timing against its deadline.
    Jitter(jitter::JitterArgs),
    /// Encode and decode the PiPER arm's CAN frames (candump log format).
    Can(can::CanArgs),
    /// Record the services of a running domain as MCAP (Ctrl-C closes the file).
    Record(record::RecordArgs),
    /// Serve the services of a running domain live to Foxglove (WebSocket).
    View(record::ViewArgs),
    /// Replay a recording through the planner node and compare the commands it produces.
    Replay(record::ReplayArgs),
    /// Draw the run figure (as run.png) from a recording.
    Plot(record::PlotArgs),
    /// Run a grid (or list) of reach targets, each in one process, and map the results.
    Sweep(sweep::SweepArgs),
    /// The simulator's model on its own: its dynamics at a state.
    Sim(sim::SimArgs),
    /// Tasks into a running domain: send one and follow its lifecycle.
    Task(task::TaskArgs),
    /// Make a complete recording of one whose recorder was killed (what it holds, up to the
    /// first damaged piece).
    Recover(record::RecoverArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Run(args) => run::run(args, cli.config.as_deref()),
        Command::Kin(args) => kin::run(args, cli.config.as_deref()),
        Command::Jitter(args) => jitter::run(args, cli.config.as_deref()),
        Command::Can(args) => can::run(args),
        Command::Record(args) => record::record(args, cli.config.as_deref()),
        Command::View(args) => record::view(args, cli.config.as_deref()),
        Command::Replay(args) => record::replay(args, cli.config.as_deref()),
        Command::Plot(args) => record::plot(args),
        Command::Recover(args) => record::recover(args),
        Command::Sweep(args) => sweep::run(args, cli.config.as_deref()),
        Command::Sim(args) => sim::run(args, cli.config.as_deref()),
        Command::Task(args) => task::run(args, cli.config.as_deref()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        // A run that did not pass has said why in its summary and its result.
        Err(e) => match e.downcast_ref::<run::scenario::VerdictError>() {
            Some(v) => {
                eprintln!("tita: {v}");
                ExitCode::from(v.exit_code())
            }
            None if e.downcast_ref::<task::TaskEnd>().is_some() => {
                eprintln!("tita: {e}");
                ExitCode::from(e.downcast_ref::<task::TaskEnd>().map_or(1, |t| t.code))
            }
            None => {
                eprintln!("tita: error: {e:#}");
                ExitCode::FAILURE
            }
        },
    }
}
