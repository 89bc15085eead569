//! `planner-svc`: the whole-body QP planner as a service.
//!
//! Every cycle: wait for a new `RobotState` → take new `Task`s → one planner cycle from the
//! measured state → publish the `WholeBodyCommand` answering that state and a `PlannerStatus`.
//!
//! # Design decisions
//!
//! * **Plans from its own references, seeded by the measurement** (`planner.reference.source =
//!   "reference"`, the default; see `planner_svc::reference`): the robot's controllers track
//!   the integrated references, the measured state seeds them at start, after a silence and
//!   when they diverge, and a slow integral on the measured EE error removes the steady-state
//!   offset once the trajectory has ended. With `source = "measured"` each cycle starts from the
//!   state the robot side just reported. Either way a restarted planner resumes from wherever
//!   the robot is, without a jump. Its q̈_pre (eq. 13) starts at zero; that is exact for a robot
//!   at rest and, for a moving one, only makes the first cycles' accelerations ramp from zero at
//!   the ε rate. The same reset is done when states resume after a silence longer than
//!   `--state-timeout-ms` (the robot side's watchdog has held the robot meanwhile).
//! * **A silent robot side is reported, not waited for forever.** The wait on the state inbox
//!   has a timeout; on expiry the service logs (once per silence), keeps its ports and resumes
//!   when states come back. The timeout also bounds the shutdown latency.
//! * **Yaw is unwrapped** (the robot side may report it in (−π, π]); the planner's yaw
//!   coordinate is continuous.
//! * **No logging on the per-cycle path** except rate-limited warnings.

use std::io::IsTerminal;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use clap::Parser;
use nalgebra::Vector3;
use planner_svc::reference::{BaseFeedback, EeCorrection, ReferenceTracker};
use planner_svc::{MonotonicClock, Planner, PlannerError, PlannerInput, TaskRequest};
use shared_types::config::{Config, EeTaskMode, PlanSource};
use shared_types::ipc::{monotonic_ns, Domain, Inbox, Outbox, WaitOutcome};
use shared_types::msg::{PlannerStatus, RobotState, Task, TaskKind, TaskMode, WholeBodyCommand};
use shared_types::service::{validate_domain, DEFAULT_DOMAIN};
use shared_types::NQ;
use tracing::{info, warn};

#[derive(Debug, Parser)]
#[command(
    name = "planner-svc",
    version,
    about = "Whole-body QP planner service of the TITA-PiPER stack"
)]
struct Cli {
    /// Configuration file overlaid on the built-in defaults (config/default.toml).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// IPC domain: isolates this run's services from other runs on the host.
    #[arg(long, value_name = "NAME", default_value = DEFAULT_DOMAIN)]
    domain: String,
    /// A robot side silent for this long is reported (and the planner keeps waiting).
    #[arg(long, value_name = "MS", default_value_t = 500,
          value_parser = clap::value_parser!(u64).range(1..=3_600_000))]
    state_timeout_ms: u64,
    /// Spin on the state inbox instead of sleeping: lower wake latency, burns a core.
    #[arg(long)]
    busy_poll: bool,
}

/// The planner's clock: `CLOCK_MONOTONIC`, as in the message headers.
struct SystemClock;

impl MonotonicClock for SystemClock {
    fn now_ns(&self) -> u64 {
        monotonic_ns()
    }
}

/// At most one message per interval; counts what it suppressed.
struct RateLimit {
    interval_ns: u64,
    last_ns: Option<u64>,
    suppressed: u64,
}

impl RateLimit {
    fn new(interval: Duration) -> Self {
        Self {
            interval_ns: interval.as_nanos() as u64,
            last_ns: None,
            suppressed: 0,
        }
    }

    /// `Some(suppressed since the last message)` when a message may be logged now.
    fn check(&mut self, now_ns: u64) -> Option<u64> {
        match self.last_ns {
            Some(t) if now_ns.saturating_sub(t) < self.interval_ns => {
                self.suppressed += 1;
                None
            }
            _ => {
                self.last_ns = Some(now_ns);
                Some(std::mem::take(&mut self.suppressed))
            }
        }
    }
}

/// Keeps the planner's yaw continuous across the robot side's ±π wrap.
#[derive(Default)]
struct YawUnwrap {
    last: Option<(f64, f64)>,
}

impl YawUnwrap {
    fn unwrap(&mut self, raw: f64) -> f64 {
        use std::f64::consts::{PI, TAU};
        let out = match self.last {
            Some((raw_prev, out_prev)) if raw.is_finite() && out_prev.is_finite() => {
                let d = (raw - raw_prev + PI).rem_euclid(TAU) - PI;
                out_prev + d
            }
            _ => raw,
        };
        self.last = Some((raw, out));
        out
    }

    fn reset(&mut self) {
        self.last = None;
    }
}

/// The planner's view of a robot state: q = [x, y, z, yaw, J1, J2, J3] of the torso origin and
/// the arm, q̇ their rates. The yaw rate is the world-frame z angular velocity (equal to ψ̇ for a
/// level torso, which the robot's balance controller keeps).
fn planner_input(s: &RobotState, yaw: &mut YawUnwrap) -> PlannerInput {
    let p = &s.torso_position_m;
    let v = &s.torso_velocity_mps;
    let q: [f64; NQ] = [
        p[0],
        p[1],
        p[2],
        yaw.unwrap(s.torso_rpy_rad[2]),
        s.arm_q_rad[0],
        s.arm_q_rad[1],
        s.arm_q_rad[2],
    ];
    let qd: [f64; NQ] = [
        v[0],
        v[1],
        v[2],
        s.torso_angular_velocity_radps[2],
        s.arm_qd_radps[0],
        s.arm_qd_radps[1],
        s.arm_qd_radps[2],
    ];
    PlannerInput {
        time_s: s.time_s,
        q,
        qd,
    }
}

/// Why a task was refused.
#[derive(Debug, thiserror::Error)]
enum TaskRejection {
    #[error("unknown kind {0}")]
    Kind(u32),
    #[error("unknown mode {0}")]
    Mode(u32),
    #[error(transparent)]
    Planner(#[from] PlannerError),
}

/// The wire task as the planner's request. The wire mode is explicit (`Auto` is a mode, not
/// "use the configured default").
fn task_request(t: &Task) -> Result<TaskRequest, TaskRejection> {
    let kind = TaskKind::from_u32(t.kind).ok_or(TaskRejection::Kind(t.kind))?;
    let mode = match TaskMode::from_u32(t.mode).ok_or(TaskRejection::Mode(t.mode))? {
        TaskMode::Auto => EeTaskMode::Auto,
        TaskMode::Hard => EeTaskMode::Hard,
        TaskMode::Soft => EeTaskMode::Soft,
    };
    Ok(TaskRequest {
        id: t.task_id,
        kind,
        target_m: t.target_m,
        duration_s: t.duration_s,
        mode: Some(mode),
    })
}

/// Counters of the service loop, logged at exit.
#[derive(Debug, Default)]
struct LoopCounters {
    cycles: u64,
    non_finite_states: u64,
    timeouts: u64,
    tasks_accepted: u64,
    tasks_rejected: u64,
}

struct Service {
    planner: Planner,
    states: Inbox<RobotState>,
    tasks: Inbox<Task>,
    commands: Outbox<WholeBodyCommand>,
    statuses: Outbox<PlannerStatus>,
    yaw: YawUnwrap,
    counters: LoopCounters,
    non_finite_log: RateLimit,
    source: PlanSource,
    reference: ReferenceTracker,
    correction: EeCorrection,
    base_feedback: BaseFeedback,
    dt_s: f64,
    /// Desired EE position and trajectory progress of the previous cycle, and its task.
    last_desired: Option<([f64; 3], f64, u64)>,
}

impl Service {
    /// Takes every new task; the planner starts the last accepted one at its next cycle.
    fn take_tasks(&mut self) -> Result<()> {
        let Self {
            planner,
            tasks,
            counters,
            ..
        } = self;
        tasks.drain(
            |t| match task_request(&t).and_then(|r| Ok(planner.set_task(r)?)) {
                Ok(()) => {
                    counters.tasks_accepted += 1;
                    info!(
                        task_id = t.task_id,
                        kind = t.kind,
                        mode = t.mode,
                        target_m = ?t.target_m,
                        duration_s = t.duration_s,
                        "task accepted"
                    );
                }
                Err(e) => {
                    counters.tasks_rejected += 1;
                    warn!(task_id = t.task_id, "task rejected: {e}");
                }
            },
        )?;
        Ok(())
    }

    /// One cycle for `state`, which woke the loop at `wake_ns`.
    fn cycle(&mut self, state: &RobotState, wake_ns: u64) -> Result<()> {
        self.take_tasks()?;
        let measured = planner_input(state, &mut self.yaw);
        let input = match self.source {
            PlanSource::Measured => measured,
            PlanSource::Reference => {
                let (input, seeded) = self.reference.input(&measured);
                if seeded {
                    self.planner.set_previous_accel([0.0; NQ]);
                }
                // Steady-state correction of the measured EE, once the trajectory has ended.
                match self.last_desired {
                    Some((desired, progress, task)) if task == self.planner.task_id() => {
                        if progress >= 1.0 {
                            self.correction.update(
                                &Vector3::from(desired),
                                &Vector3::from(state.tcp_position_m),
                                self.dt_s,
                            );
                        }
                    }
                    _ => self.correction.reset(),
                }
                self.planner.set_ee_offset(self.correction.offset_m());
                input
            }
        };
        let out = match self.planner.step_timed(&input, &SystemClock) {
            Ok(o) => o,
            Err(PlannerError::NonFiniteState(i)) => {
                self.counters.non_finite_states += 1;
                if let Some(suppressed) = self.non_finite_log.check(monotonic_ns()) {
                    warn!(
                        state_seq = state.header.seq,
                        coordinate = i,
                        suppressed,
                        total = self.counters.non_finite_states,
                        "robot state holds a non-finite value: cycle skipped, no command sent"
                    );
                }
                return Ok(());
            }
            // Anything else is a defect of the formulation or the solver set-up, not of the
            // data: stop, and let the robot side's watchdog hold the robot.
            Err(e) => return Err(e).context("planner cycle failed"),
        };
        if self.source == PlanSource::Reference {
            self.reference.advance(&out);
        }
        self.last_desired = Some((out.ee_desired_m, out.progress, self.planner.task_id()));
        let seq = state.header.seq;
        let mut command = self.planner.command(&out, seq);
        if self.source == PlanSource::Reference {
            self.base_feedback
                .correct(&mut command, &out.q_next, &measured.q);
        }
        let compute_ns = monotonic_ns().saturating_sub(wake_ns);
        self.commands
            .send(&command)
            .context("publishing the command")?;
        let c = self.planner.counters();
        let status = PlannerStatus {
            answers_state_seq: seq,
            task_id: self.planner.task_id(),
            compute_ns,
            solve_ns: out.solve_ns,
            iterations: out.iterations,
            solver_status: out.outcome as u32,
            mode_used: out.mode as u32,
            active_lower: out.active_lower,
            active_upper: out.active_upper,
            bound_conflicts: out.bound_conflicts,
            ee_desired_m: out.ee_desired_m,
            ee_position_m: out.ee_position_m,
            progress: out.progress,
            solved_cycles: c.solved,
            relaxed_cycles: c.relaxed,
            failed_cycles: c.failed,
            ..PlannerStatus::default()
        };
        self.statuses
            .send(&status)
            .context("publishing the status")?;
        self.counters.cycles += 1;
        Ok(())
    }
}

fn run(cli: &Cli) -> Result<()> {
    validate_domain(&cli.domain).with_context(|| format!("--domain {:?}", cli.domain))?;
    let cfg = Config::load(cli.config.as_deref())?;
    let urdf = shared_types::model::urdf_text(cfg.model.urdf_path())?;
    let planner = Planner::new(&cfg, &urdf).context("building the planner")?;

    let domain = Domain::open(&cli.domain, "planner-svc")?;
    if domain.cleaned_at_open() > 0 {
        info!(
            nodes = domain.cleaned_at_open(),
            "removed resources of dead processes"
        );
    }
    let mut svc = Service {
        planner,
        states: domain.inbox()?,
        tasks: domain.inbox()?,
        commands: domain.outbox()?,
        statuses: domain.outbox()?,
        yaw: YawUnwrap::default(),
        counters: LoopCounters::default(),
        non_finite_log: RateLimit::new(Duration::from_secs(1)),
        source: cfg.planner.reference.source,
        reference: ReferenceTracker::new(cfg.planner.reference.max_divergence),
        correction: EeCorrection::new(
            cfg.planner.reference.ee_correction_gain,
            cfg.planner.reference.ee_correction_max_m,
        ),
        base_feedback: BaseFeedback {
            position_gain_per_s: cfg.planner.reference.base_position_gain,
            yaw_gain_per_s: cfg.planner.reference.base_yaw_gain,
            speed_correction_max_mps: cfg.planner.reference.base_speed_correction_max_mps,
            yaw_rate_correction_max_radps: cfg.planner.reference.base_yaw_rate_correction_max_radps,
        },
        dt_s: cfg.timing.dt_s,
        last_desired: None,
    };

    // After the domain is open, so that iceoryx2's own handlers are installed first and ours
    // replace them (see shared_types::ipc). A second signal ends the process at once.
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGINT] {
        signal_hook::flag::register_conditional_shutdown(sig, 1, Arc::clone(&stop))
            .context("installing the signal handlers")?;
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing the signal handlers")?;
    }

    let timeout = Duration::from_millis(cli.state_timeout_ms);
    info!(
        domain = %cli.domain,
        dt_s = cfg.timing.dt_s,
        state_timeout_ms = cli.state_timeout_ms,
        busy_poll = cli.busy_poll,
        "planner-svc ready, waiting for robot states"
    );

    // Start of the current silence of the robot side (set when a wait times out).
    let mut silent_since_ns: Option<u64> = None;
    let mut first_state = true;
    while !stop.load(Ordering::Relaxed) {
        let outcome = if cli.busy_poll {
            svc.states
                .poll_until_ns(monotonic_ns().saturating_add(timeout.as_nanos() as u64))
        } else {
            svc.states.wait(timeout)
        }
        .context("waiting for robot states")?;
        match outcome {
            WaitOutcome::Received(state) => {
                let wake_ns = monotonic_ns();
                if first_state {
                    first_state = false;
                    silent_since_ns = None;
                    info!(state_seq = state.header.seq, "first robot state");
                } else if let Some(since) = silent_since_ns.take() {
                    info!(
                        silent_s = (wake_ns.saturating_sub(since)) as f64 * 1e-9,
                        state_seq = state.header.seq,
                        "robot states resumed"
                    );
                    // The robot side held the robot while silent: plan afresh from it.
                    svc.planner.set_previous_accel([0.0; NQ]);
                    svc.reference.reset();
                    svc.yaw.reset();
                }
                svc.cycle(&state, wake_ns)?;
            }
            WaitOutcome::TimedOut => {
                svc.counters.timeouts += 1;
                if silent_since_ns.is_none() {
                    silent_since_ns =
                        Some(monotonic_ns().saturating_sub(timeout.as_nanos() as u64));
                    if first_state {
                        warn!(
                            timeout_ms = cli.state_timeout_ms,
                            "no robot state yet: is the robot side running in this domain? still waiting"
                        );
                    } else {
                        warn!(
                            timeout_ms = cli.state_timeout_ms,
                            "no robot state within the timeout: robot side silent; still waiting"
                        );
                    }
                }
                // Keep late-joining subscribers' history current while idle.
                svc.statuses.update_connections()?;
            }
            WaitOutcome::Interrupted => {}
        }
    }

    let s = svc.states.stats();
    let c = svc.planner.counters();
    info!(
        cycles = svc.counters.cycles,
        solved = c.solved,
        relaxed = c.relaxed,
        failed = c.failed,
        non_finite_states = svc.counters.non_finite_states,
        state_timeouts = svc.counters.timeouts,
        states_superseded = s.superseded,
        state_seq_gaps = s.seq_gaps,
        tasks_accepted = svc.counters.tasks_accepted,
        tasks_rejected = svc.counters.tasks_rejected,
        commands_undelivered = svc.commands.stats().undelivered,
        reference_reseeds = svc.reference.reseeds(),
        "planner-svc stopped"
    );
    if svc.counters.cycles == 0 && svc.counters.non_finite_states > 0 {
        bail!("every robot state received was non-finite");
    }
    Ok(())
}

/// The error and its causes on one line, skipping a cause whose text its parent already
/// quotes (some library errors print their source themselves).
fn error_chain(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let c = cause.to_string();
        if text.contains(&c) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&c);
    }
    text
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
            eprintln!("planner-svc: error: {}", error_chain(&e));
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_is_unwrapped_across_pi() {
        let mut u = YawUnwrap::default();
        let a = u.unwrap(3.1);
        let b = u.unwrap(-3.1);
        assert_eq!(a, 3.1);
        assert!(
            (b - (2.0 * std::f64::consts::PI - 3.1)).abs() < 1e-12,
            "{b}"
        );
        assert!((u.unwrap(-3.0) - (b + 0.1)).abs() < 1e-12);
    }

    #[test]
    fn tasks_with_unknown_enums_are_rejected() {
        let t = Task {
            kind: 9,
            ..Task::default()
        };
        assert!(matches!(task_request(&t), Err(TaskRejection::Kind(9))));
        let t = Task {
            mode: 7,
            ..Task::default()
        };
        assert!(matches!(task_request(&t), Err(TaskRejection::Mode(7))));
        let t = Task {
            kind: TaskKind::Reach as u32,
            mode: TaskMode::Hard as u32,
            task_id: 3,
            target_m: [1.0, 0.0, 0.9],
            ..Task::default()
        };
        let r = task_request(&t).unwrap();
        assert_eq!(
            (r.id, r.kind, r.mode),
            (3, TaskKind::Reach, Some(EeTaskMode::Hard))
        );
    }

    #[test]
    fn rate_limit_counts_suppressed() {
        let mut r = RateLimit::new(Duration::from_secs(1));
        assert_eq!(r.check(0), Some(0));
        assert_eq!(r.check(10), None);
        assert_eq!(r.check(20), None);
        assert_eq!(r.check(1_000_000_001), Some(2));
    }
}
