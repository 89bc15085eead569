//! `planner-svc`: the whole-body QP planner as a service.
//!
//! Wiring only: the configuration, the domain's services, the signals, and the wait for robot
//! states. Every state goes through [`planner_svc::PlannerNode`] (tasks, references,
//! corrections, limits, status); the command and the status answering it are published at once.
//! A robot side silent for `--state-timeout-ms` is reported (once per silence) and the node
//! plans afresh when states resume. No logging on the per-cycle path except rate-limited
//! warnings.

use std::io::IsTerminal;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;
use cli::Cli;
use planner_svc::node::{Accepted, Answer};
use planner_svc::PlannerNode;
use shared_types::config::Config;
use shared_types::msg::{task_options, PlannerStatus, RobotState, Task, WholeBodyCommand};
use tita_ipc::{monotonic_ns, Domain, Role, SystemClock, WaitOutcome};
use tracing::{info, warn};

use dump_file::QpDump;
use waiting::StateWaiter;

mod cli;
mod dump_file;
mod waiting;

fn run(cli: &Cli) -> Result<()> {
    let cfg = Config::load(cli.config.as_deref())?;
    let urdf = tita_model::urdf_text(cfg.model.urdf_path())?;
    let mut node = PlannerNode::new(&cfg, &urdf).context("building the planner")?;
    let mut dump = match &cli.dump_qp {
        Some(path) => Some(QpDump::start(&node, path, cli.dump_qp_every)?),
        None => None,
    };

    let domain = Domain::open_as(&cli.domain, Role::Planner)?;
    if domain.cleaned_at_open() > 0 {
        info!(
            nodes = domain.cleaned_at_open(),
            "removed resources of dead processes"
        );
    }
    let mut states = domain.inbox::<RobotState>()?;
    let mut tasks = domain.inbox::<Task>()?;
    let mut commands = domain.outbox::<WholeBodyCommand>()?;
    let mut statuses = domain.outbox::<PlannerStatus>()?;

    // After the domain is open, so that iceoryx2's own handlers are installed first and ours
    // replace them (see `tita_ipc::domain`). A second signal ends the process at once.
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(&stop))
            .context("installing the signal handlers")?;
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing the signal handlers")?;
    }

    let timeout = Duration::from_millis(cli.state_timeout_ms);
    info!(domain = %cli.domain, problem = node.problem().name(), dt_s = cfg.timing.dt_s,
          state_timeout_ms = cli.state_timeout_ms, wake = ?cli.wake,
          "planner-svc ready, waiting for robot states");

    let mut waiter = StateWaiter::new(
        cli.wake,
        cfg.timing.dt_s,
        cli.wake_lead_us * 1000,
        cli.wake_window_us * 1000,
    );
    let mut command = WholeBodyCommand::default();
    let mut status = PlannerStatus::default();
    let mut silent = true;
    let mut skipped_logged_ns = 0u64;
    while !stop.load(Ordering::Relaxed) {
        let outcome = waiter
            .wait(&mut states, timeout)
            .context("waiting for robot states")?;
        match outcome {
            WaitOutcome::Received(state) => {
                let wake_ns = monotonic_ns();
                if silent {
                    silent = false;
                    if node.counters().silences == 0 {
                        info!(state_seq = state.header.seq, "first robot state");
                    } else {
                        info!(state_seq = state.header.seq, "robot states resumed");
                    }
                }
                tasks.drain(|t| match node.on_task(&t) {
                    Ok(Accepted::New) => info!(task_id = t.task_id, kind = t.kind, mode = t.mode,
                                    target_m = ?t.target_m, start_state_seq = t.start_state_seq,
                                    queued = t.flags & task_options::QUEUE != 0,
                                    "task accepted"),
                    Ok(Accepted::Repeat | Accepted::StreamTarget) => {}
                    Err(e) => warn!(task_id = t.task_id, "task rejected: {e}"),
                })?;
                match node
                    .on_state(&state, wake_ns, &SystemClock, &mut command, &mut status)
                    .context("planner cycle failed")?
                {
                    Answer::Answered => {
                        commands.send(&command).context("publishing the command")?;
                        statuses.send(&status).context("publishing the status")?;
                        if let Some(dump) = dump.as_mut() {
                            dump.capture(&node, node.counters().cycles);
                        }
                    }
                    Answer::SkippedNonFinite(coordinate) => {
                        if wake_ns.saturating_sub(skipped_logged_ns) > 1_000_000_000 {
                            skipped_logged_ns = wake_ns;
                            warn!(
                                state_seq = state.header.seq,
                                coordinate,
                                total = node.counters().non_finite_states,
                                "robot state holds a non-finite value: no command sent"
                            );
                        }
                    }
                }
            }
            WaitOutcome::TimedOut => {
                if !silent {
                    silent = true;
                    node.on_silence();
                    warn!(
                        timeout_ms = cli.state_timeout_ms,
                        "no robot state within the timeout: robot side silent; still waiting"
                    );
                }
                // Keep late-joining subscribers' history current while idle.
                statuses.update_connections()?;
            }
            WaitOutcome::Interrupted => {}
        }
    }

    let c = node.counters();
    let p = node.planner_counters();
    let s = states.stats();
    info!(
        cycles = c.cycles,
        solved = p.solved,
        relaxed = p.relaxed,
        failed = p.failed,
        non_finite_states = c.non_finite_states,
        silences = c.silences,
        states_superseded = s.superseded,
        state_seq_gaps = s.seq_gaps,
        tasks_accepted = c.tasks_accepted,
        tasks_rejected = c.tasks_rejected,
        commands_undelivered = commands.stats().undelivered,
        reference_reseeds = node.reference_reseeds(),
        "planner-svc stopped"
    );
    waiter.log_summary();
    if let Some(dump) = dump {
        dump.finish()?;
    }
    if c.cycles == 0 && c.non_finite_states > 0 {
        bail!("every robot state received was non-finite");
    }
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .init();
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("planner-svc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
