//! What a scenario run measured: the summary JSON and the rules of its verdict.
//!
//! Pure functions of the recorded data, fed one cycle at a time ([`RunStats`]): the launcher
//! records, this module judges. Its memory does not depend on the run's duration.

use std::collections::VecDeque;

use anyhow::Result;
use hdrhistogram::Histogram;
use recorder::tasks::TaskRecord;
use serde::Serialize;
use shared_types::config::{Config, VerdictConfig};

use super::steps::StepReport;
use shared_types::msg::{
    robot_flags, task_flags, ArmContact, CycleMode, PlannerStatus, RobotState, TaskState,
};

use crate::cycles::CycleRecord;

/// Percentiles of the planner's compute time, µs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ComputeStats {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EeSummary {
    /// Target minus the measured EE at the end, m.
    pub final_error_m: [f64; 3],
    /// Largest |target − EE| per axis over the run's last steady-state window, m.
    pub steady_error_max_m: [f64; 3],
    /// When the planned EE arrived at the target (within [`ARRIVED_M`]) to stay, s from the
    /// run's start; `None` if it never did (a run that ended under way, an unreachable target).
    pub arrived_s: Option<f64>,
    /// Where the planned EE ended: the end of the planner's trajectory (the target, or the
    /// closest reachable point to an unreachable one); `None` if it never got there, m.
    pub goal_m: Option<[f64; 3]>,
    /// When the planned EE reached `goal_m` to stay, s from the run's start.
    pub goal_reached_s: Option<f64>,
    /// Largest |goal − EE| per axis over the last steady-state window, m (NaN without a goal).
    pub steady_error_to_goal_max_m: [f64; 3],
    pub tracking_error_rms_m: f64,
    pub tracking_error_max_m: f64,
    /// The tool's orientation, when a task asked for one (the whole arm's problem); `None`
    /// otherwise.
    pub orientation: Option<OrientationSummary>,
}

/// The tool orientation's errors about the axes the task's mask controls, rad.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct OrientationSummary {
    /// Against the task's orientation at the end (NaN: the last task asked for none).
    pub final_error_rad: f64,
    /// Largest against the task's orientation over the last steady-state window (NaN: no
    /// orientation asked for in it).
    pub steady_error_max_rad: f64,
    /// Largest against the planner's orientation reference over the run.
    pub tracking_error_max_rad: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TorsoSummary {
    pub travel_m: f64,
    pub velocity_error_max_mps: f64,
    pub pitch_max_rad: f64,
    pub roll_max_rad: f64,
    pub lateral_slip_max_mps: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct StatusCounts {
    pub solved: u64,
    pub relaxed: u64,
    pub failed: u64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PlannerSummary {
    pub compute_us: ComputeStats,
    pub status_counts: StatusCounts,
    pub deadline_misses: u64,
    #[serde(flatten)]
    pub counters: PlannerCounters,
}

/// What the planner reported about the run (from its last status).
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Default)]
pub struct PlannerCounters {
    /// Times the integrated references were re-seeded from the measurement.
    pub reference_reseeds: u64,
    /// Solves the active-set solver handed to Clarabel.
    pub solver_fallbacks: u64,
    /// The target was out of reach: the planner drove to the closest reachable point.
    pub target_unreachable: bool,
}

impl PlannerCounters {
    /// The counters of the planner's last status.
    pub fn from_status(s: &PlannerStatus) -> Self {
        Self {
            reference_reseeds: s.reference_reseeds,
            solver_fallbacks: s.solver_fallbacks,
            target_unreachable: s.task_flags & task_flags::TARGET_UNREACHABLE != 0,
        }
    }
}

/// Something a run did not do as asked, and whether it fails the run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    pub text: String,
    /// `false`: reported, not a failure (what `[verdict]` leaves to the user).
    pub fails: bool,
}

impl Problem {
    /// A problem that fails the run.
    pub fn failing(text: impl Into<String>) -> Self {
        Self {
            text: text.into(),
            fails: true,
        }
    }

    /// A problem `[verdict]` says fails the run (`fails`) or is only reported.
    pub fn reported(text: impl Into<String>, fails: bool) -> Self {
        Self {
            text: text.into(),
            fails,
        }
    }
}

/// How the run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Ending {
    /// It ran for the duration asked.
    #[default]
    Completed,
    /// The user interrupted it (SIGINT, SIGTERM).
    Interrupted,
    /// A service died, or the robot side fell silent: the run was cut short (the problems
    /// say which and how).
    Cut,
}

/// What is known only when the run has ended.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunEnd {
    pub wall_time_s: f64,
    /// The robot side's counters (from its last state).
    pub robot: RobotSummary,
    pub planner: PlannerCounters,
    /// What the launcher found besides the records: services that died or did not stop
    /// cleanly, injections that never fired, ...
    pub problems: Vec<Problem>,
    pub ending: Ending,
    /// The QP dump, when one was asked for.
    pub qp_dump: Option<QpDumpSummary>,
    /// What stood in for the robot, and its own report (the emulated robot's).
    pub robot_side: RobotSideSummary,
    /// The MCAP recording, unless `--no-record`.
    pub recording: Option<RecordingArtifact>,
    /// Every task the planner reported on, times from the run's first state.
    pub tasks: Vec<TaskRecord>,
    /// The run's steps and what became of them.
    pub steps: Vec<StepReport>,
}

/// What the run's MCAP recording holds.
#[derive(Debug, Clone, Serialize, PartialEq, Eq, Default)]
pub struct RecordingArtifact {
    pub file: String,
    pub bytes: u64,
    /// Messages recorded per service (`robot_state`, `command`, `planner_status`, `task`).
    pub messages: std::collections::BTreeMap<String, u64>,
    /// Sequence numbers missing in the recording (each gap is a `/recorder/gap` event).
    pub missing: u64,
}

/// What stood in for the robot in a run.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct RobotSideSummary {
    /// `sim` (sim-svc) or `bridge` (robot-bridge in front of the emulated robot).
    pub kind: String,
    /// The services that made it up.
    pub services: Vec<String>,
    /// The emulated robot's own report (`robot-emulator --report`), for a bridge run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub emulator: Option<serde_json::Value>,
    /// The bridge's compute time and latencies (`robot-bridge --stats-json`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bridge: Option<serde_json::Value>,
}

/// Cycles in which the robot side flagged a fault (the bridge: the arm's or the base's error,
/// stale feedback; it then stops the base and freezes the arm).
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct FaultSummary {
    pub arm_fault_cycles: u64,
    pub base_fault_cycles: u64,
    pub stale_feedback_cycles: u64,
    /// Cycles in which an arm link touched the torso, a leg, a wheel or the ground.
    pub arm_contact_cycles: u64,
    /// The first of those contacts.
    pub first_arm_contact: Option<ArmContactReport>,
    /// Robot time of the first faulted cycle since the run's start, s.
    pub first_fault_s: Option<f64>,
    /// Periods in which the bridge held the base at zero twist and froze the arm for a fault
    /// (its own count, `robot-bridge --stats-json`; `None` without a bridge).
    pub safety_stop_periods: Option<u64>,
}

/// An arm contact, by the links' URDF names.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct ArmContactReport {
    /// Robot time since the run's start, s.
    pub time_s: f64,
    /// The arm link in contact.
    pub arm_link: String,
    /// What it touched: a link of the robot, or `ground`.
    pub touched: String,
}

/// What the QP dump (`tita run --dump-qp`) holds.
#[derive(Debug, Clone, Serialize, PartialEq, Eq, Default)]
pub struct QpDumpSummary {
    pub file: String,
    /// Every this many cycles was dumped.
    pub every: u64,
    /// Cycles in the file, and the problems they hold (a relaxed cycle has two).
    pub cycles: u64,
    pub records: u64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LimitsSummary {
    pub joint_limit_violations: u64,
}

/// What the robot side counted over the run (from its last state).
#[derive(Debug, Clone, Copy, Serialize, PartialEq, Default)]
pub struct RobotSummary {
    pub commands_rejected: u64,
    pub commands_discontinuous: u64,
    pub watchdog_trips: u64,
    pub hold_cycles: u64,
    pub states_unanswered: u64,
}

impl RobotSummary {
    /// The counters of the robot side's last state.
    pub fn from_state(s: &RobotState) -> Self {
        Self {
            commands_rejected: s.commands_rejected,
            commands_discontinuous: s.commands_discontinuous,
            watchdog_trips: s.watchdog_trips,
            hold_cycles: s.hold_periods,
            states_unanswered: s.states_unanswered,
        }
    }
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Artifacts {
    pub plot: String,
    pub csv: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub qp_dump: Option<QpDumpSummary>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub recording: Option<RecordingArtifact>,
}

/// The result JSON of `tita run`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct RunSummary {
    pub scenario: String,
    pub pace: String,
    pub mode: String,
    pub target_m: [f64; 3],
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    /// Simulated time over wall time.
    pub realtime_factor: f64,
    /// Robot states recorded (one row of `run.csv` each).
    pub cycles: u64,
    /// Of those, states the planner did not answer (a stall; a late answer overtaken).
    pub cycles_unanswered: u64,
    pub fell: bool,
    pub ee: EeSummary,
    pub torso: TorsoSummary,
    pub planner: PlannerSummary,
    pub limits: LimitsSummary,
    pub robot: RobotSummary,
    pub robot_side: RobotSideSummary,
    pub faults: FaultSummary,
    /// Longest stretch of robot time without an answered cycle, ms.
    pub planner_silence_max_ms: f64,
    /// `pass`; `fail` (a failing problem: `failures`); `interrupted` (by the user);
    /// `incomplete` (ended before its plan could be judged). Anything but `pass` makes `tita
    /// run` exit non-zero.
    pub verdict: String,
    /// Everything the run did not do as asked, failing or only reported.
    pub problems: Vec<String>,
    /// The problems that fail the run.
    pub failures: Vec<String>,
    /// Every task's lifecycle: the run's own and those sent into its domain (`tita task
    /// send`), times in s from the first state.
    pub tasks: Vec<TaskRecord>,
    /// The run's steps (one for a reach or a stand): each one's start, arrival, settling,
    /// final error, verdict and reason.
    pub steps: Vec<StepReport>,
    pub artifacts: Artifacts,
}

/// What became of the tasks: a rejected or timed-out task fails the run; a preempted one (the
/// sender replaced it) and one still under way at the end (the steady-state rule judges the
/// last) are reported.
fn task_problems(tasks: &[TaskRecord]) -> Vec<Problem> {
    let mut p = Vec::new();
    let at = |t: Option<f64>| t.map_or(String::new(), |t| format!(" at {t:.3} s"));
    let why = |r: &TaskRecord| {
        if r.reason.is_empty() {
            String::new()
        } else {
            format!(": {}", r.reason)
        }
    };
    for (i, r) in tasks.iter().enumerate() {
        let last = i + 1 == tasks.len();
        match r.state {
            TaskState::Rejected | TaskState::TimedOut => p.push(Problem::failing(format!(
                "task {} {}{}{}",
                r.task_id,
                r.state.name().replace('_', " "),
                at(r.ended_s),
                why(r)
            ))),
            TaskState::Preempted => p.push(Problem::reported(
                format!("task {} preempted{}", r.task_id, at(r.ended_s)),
                false,
            )),
            TaskState::Settled => {}
            _ if last => {}
            other => p.push(Problem::reported(
                format!("task {} ended the run {}", r.task_id, other.name()),
                false,
            )),
        }
    }
    p
}

/// The planned EE within this of the target has arrived, m (a minimum-jerk trajectory covers
/// its last 0.1 mm in its last 2 % of time).
pub const ARRIVED_M: f64 = 1e-4;

/// What the summary needs besides the records.
#[derive(Debug, Clone)]
pub struct RunContext {
    pub scenario: String,
    pub pace: String,
    pub mode: String,
    /// The EE target the errors are taken against; `None` (a stand): where the EE was at
    /// the first cycle.
    pub target_m: Option<[f64; 3]>,
    /// Control period, s.
    pub dt_s: f64,
    pub deadline_us: f64,
    /// Attitude maxima ignore the first this many seconds (settling after start).
    pub attitude_skip_s: f64,
    /// Window at the end over which the steady-state error is taken, s.
    pub steady_window_s: f64,
    pub plot_path: String,
    pub csv_path: String,
    /// A silence of the planner longer than this fails the run, ms (the robot side's watchdog
    /// timeout: beyond it the robot was held).
    pub silence_limit_ms: f64,
    /// Which degraded outcomes fail the run too.
    pub verdict: VerdictConfig,
    /// The URDF's links in file order: the names of the links an arm contact gives by index.
    pub link_names: Vec<String>,
}

/// Attitude maxima ignore the first this many seconds of a run (settling after the start), s.
pub const ATTITUDE_SKIP_S: f64 = 0.5;
/// The window at the end of a run over which its steady-state error is taken, s.
pub const STEADY_WINDOW_S: f64 = 2.0;

impl RunContext {
    /// How a run of `cfg` is judged: against `target_m` (`None`: a stand), with a planner
    /// silence beyond `silence_limit_s` (the watchdog of the robot side that runs) failing it.
    /// No files (`plot_path`, `csv_path` empty) until the caller names them.
    pub fn new(
        cfg: &Config,
        scenario: &str,
        pace: &str,
        mode: &str,
        target_m: Option<[f64; 3]>,
        silence_limit_s: f64,
    ) -> Self {
        Self {
            scenario: scenario.to_owned(),
            pace: pace.to_owned(),
            mode: mode.to_owned(),
            target_m,
            dt_s: cfg.timing.dt_s,
            deadline_us: cfg.timing.dt_s * 1e6,
            attitude_skip_s: ATTITUDE_SKIP_S,
            steady_window_s: STEADY_WINDOW_S,
            plot_path: String::new(),
            csv_path: String::new(),
            silence_limit_ms: silence_limit_s * 1e3,
            verdict: cfg.verdict,
            // The services have read the same URDF before any state arrives; should it be
            // unreadable here, a contact names its links by index instead.
            link_names: tita_model::urdf_text(cfg.model.urdf_path())
                .ok()
                .and_then(|text| tita_model::JointTree::from_urdf_str(&text).ok())
                .map(|tree| tree.links)
                .unwrap_or_default(),
        }
    }
}

/// What fails a run: a fall, any rejected command, a watchdog trip, a planner silence beyond
/// the watchdog timeout, no solved cycle, a cycle that fell back to braking, a joint outside
/// its range, an EE off its goal after the plan arrived there; and, where `[verdict]` says
/// so, relaxed cycles, deadline misses, unanswered cycles and an unreachable target (always
/// reported). A run whose plan did not arrive early enough to judge its steady state is
/// incomplete (named, not a failure by itself).
fn problems(s: &RunSummary, ctx: &RunContext) -> (Vec<Problem>, bool) {
    let (silence_limit_ms, also) = (ctx.silence_limit_ms, &ctx.verdict);
    let mut p = Vec::new();
    if s.fell {
        p.push(Problem::failing("robot fell"));
    }
    let window = ctx.steady_window_s;
    let settled_by = |t: Option<f64>| t.is_some_and(|t| t <= s.sim_time_s - window);
    let max3 = |v: &[f64; 3]| v.iter().fold(0.0f64, |a, b| a.max(*b));
    let (arrival, steady_max, against) = if s.planner.counters.target_unreachable {
        // Toward an unreachable target the plan ends at the closest reachable point: the EE
        // must settle there.
        (
            s.ee.goal_reached_s,
            max3(&s.ee.steady_error_to_goal_max_m),
            "its closest reachable point",
        )
    } else {
        (s.ee.arrived_s, max3(&s.ee.steady_error_max_m), "its target")
    };
    let judged = settled_by(arrival);
    let mut incomplete = false;
    if judged && (steady_max > also.steady_error_max_m || steady_max.is_nan()) {
        p.push(Problem::failing(format!(
            "EE off {against}: steady error {:.3} mm over the last {} s (verdict.steady_error_max_m: {} mm)",
            steady_max * 1e3,
            window,
            also.steady_error_max_m * 1e3
        )));
    } else if !judged {
        incomplete = true;
        p.push(Problem::reported(
            match arrival {
                Some(t) => format!(
                    "incomplete: the plan arrived at {t:.3} s and the run ended at {:.3} s, \
                     short of the {window} s steady-state window the EE is judged over \
                     (--duration at least {:.1} s)",
                    s.sim_time_s,
                    (t + window).ceil()
                ),
                None => format!(
                    "incomplete: the run ended at {:.3} s, before its plan arrived; the EE was \
                     not judged",
                    s.sim_time_s
                ),
            },
            false,
        ));
    }
    if let Some(o) = s.ee.orientation.as_ref().filter(|_| judged) {
        let tol = also.steady_orientation_error_max_rad;
        if o.steady_error_max_rad > tol {
            p.push(Problem::failing(format!(
                "tool orientation off its target: steady error {:.3} mrad over the last {} s \
                 (verdict.steady_orientation_error_max_rad: {} mrad)",
                o.steady_error_max_rad * 1e3,
                window,
                tol * 1e3
            )));
        }
    }
    if s.planner.counters.target_unreachable {
        let goal = s.ee.goal_m.map_or(String::new(), |g| {
            format!(
                ": the planner drove to the closest reachable point ({:.3}, {:.3}, {:.3}) m, \
                 {:.1} mm from it",
                g[0],
                g[1],
                g[2],
                norm3(sub3(s.target_m, g)) * 1e3
            )
        });
        p.push(Problem::reported(
            format!(
                "target ({:.3}, {:.3}, {:.3}) m out of reach{goal}",
                s.target_m[0], s.target_m[1], s.target_m[2]
            ),
            also.unreachable_target_fails,
        ));
    }
    p.extend(task_problems(&s.tasks));
    let f = &s.faults;
    let from = f
        .first_fault_s
        .map_or(String::new(), |t| format!(", from {t:.3} s"));
    for (n, what) in [
        (f.arm_fault_cycles, "arm fault"),
        (f.base_fault_cycles, "base fault"),
        (f.stale_feedback_cycles, "stale feedback"),
    ] {
        if n > 0 {
            p.push(Problem::failing(format!(
                "{what} reported by the robot side ({n} cycles{from})"
            )));
        }
    }
    if let Some(c) = &f.first_arm_contact {
        let touched = if c.touched == "ground" {
            "the ground".to_owned()
        } else {
            c.touched.clone()
        };
        p.push(Problem::failing(format!(
            "arm touched {touched} at {:.2} s ({}; {} cycles in contact)",
            c.time_s, c.arm_link, f.arm_contact_cycles
        )));
    }
    let r = &s.robot;
    if r.commands_rejected > 0 {
        p.push(Problem::failing(format!(
            "{} commands rejected",
            r.commands_rejected
        )));
    }
    if r.watchdog_trips > 0 {
        p.push(Problem::failing(format!(
            "watchdog held the robot {} times ({} cycles)",
            r.watchdog_trips, r.hold_cycles
        )));
    }
    if s.planner_silence_max_ms > silence_limit_ms {
        p.push(Problem::failing(format!(
            "planner silent for {:.0} ms",
            s.planner_silence_max_ms
        )));
    }
    let c = &s.planner.status_counts;
    if c.solved + c.relaxed == 0 {
        p.push(Problem::failing("no cycle solved"));
    }
    if c.failed > 0 {
        p.push(Problem::failing(format!(
            "{} cycles fell back to braking",
            c.failed
        )));
    }
    if s.limits.joint_limit_violations > 0 {
        p.push(Problem::failing(format!(
            "{} cycles with a joint outside its range",
            s.limits.joint_limit_violations
        )));
    }
    if c.relaxed > 0 {
        p.push(Problem::reported(
            format!("{} relaxed cycles", c.relaxed),
            also.relaxed_cycles_fail,
        ));
    }
    if s.planner.deadline_misses > 0 {
        p.push(Problem::reported(
            format!("{} deadline misses", s.planner.deadline_misses),
            also.deadline_misses_fail,
        ));
    }
    if s.cycles_unanswered > 0 {
        p.push(Problem::reported(
            format!("{} cycles unanswered", s.cycles_unanswered),
            also.unanswered_cycles_fail,
        ));
    }
    (p, incomplete)
}

fn norm3(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn sub3(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// Judges a run from its records, all at once.
pub fn summarize(records: &[CycleRecord], ctx: &RunContext, end: &RunEnd) -> Result<RunSummary> {
    let mut stats = RunStats::new(ctx)?;
    for r in records {
        stats.add(r);
    }
    stats.finish(end)
}

/// The summary's accumulator: [`RunStats::add`] each cycle as it is recorded, then
/// [`RunStats::finish`]. Fixed memory: a histogram and the steady-state window.
#[derive(Debug)]
pub struct RunStats {
    ctx: RunContext,
    hist: Histogram<u64>,
    counts: StatusCounts,
    cycles: u64,
    unanswered: u64,
    answered: u64,
    sq_sum: f64,
    track_max: f64,
    vel_err_max: f64,
    pitch_max: f64,
    roll_max: f64,
    slip_max: f64,
    misses: u64,
    violations: u64,
    fell: bool,
    faults: FaultSummary,
    first: Option<CycleRecord>,
    last: Option<CycleRecord>,
    /// The target the errors are taken against (see [`RunContext::target_m`]).
    target_m: [f64; 3],
    /// Time, per-axis |target − EE| and |planned − EE|, and the orientation's error (NaN:
    /// none asked for) of the cycles in the last `steady_window_s`.
    steady: VecDeque<(f64, [f64; 3], [f64; 3], f64)>,
    /// Largest orientation tracking error; `None` while no cycle had an orientation task.
    orientation_track_max: Option<f64>,
    /// Since when the planned EE has been at the target (see [`ARRIVED_M`]), s of robot time.
    arrived_at_s: Option<f64>,
    /// Since when the planned EE has been at the end of its trajectory, and where, s and m.
    goal: Option<(f64, [f64; 3])>,
    silence_s: f64,
    last_answered_s: Option<f64>,
}

impl RunStats {
    pub fn new(ctx: &RunContext) -> Result<Self> {
        let window = (ctx.steady_window_s / ctx.dt_s).ceil();
        anyhow::ensure!(
            (0.0..1e8).contains(&window),
            "steady-state window of {} s at {} s per cycle",
            ctx.steady_window_s,
            ctx.dt_s
        );
        Ok(Self {
            ctx: ctx.clone(),
            target_m: ctx.target_m.unwrap_or([f64::NAN; 3]),
            hist: Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?,
            counts: StatusCounts::default(),
            cycles: 0,
            unanswered: 0,
            answered: 0,
            sq_sum: 0.0,
            track_max: 0.0,
            vel_err_max: 0.0,
            pitch_max: 0.0,
            roll_max: 0.0,
            slip_max: 0.0,
            misses: 0,
            violations: 0,
            fell: false,
            faults: FaultSummary::default(),
            first: None,
            last: None,
            steady: VecDeque::with_capacity(window as usize + 2),
            orientation_track_max: None,
            arrived_at_s: None,
            goal: None,
            silence_s: 0.0,
            last_answered_s: None,
        })
    }

    /// One recorded cycle.
    pub fn add(&mut self, r: &CycleRecord) {
        let ctx = &self.ctx;
        if self.first.is_none() && ctx.target_m.is_none() {
            self.target_m = r.ee_actual_m;
        }
        let t_start = self.first.get_or_insert(*r).time_s;
        self.last = Some(*r);
        self.cycles += 1;
        // What the robot did counts in every cycle.
        self.slip_max = self.slip_max.max(r.lateral_speed_mps.abs());
        if r.time_s - t_start >= ctx.attitude_skip_s {
            self.pitch_max = self.pitch_max.max(r.pitch_rad.abs());
            self.roll_max = self.roll_max.max(r.roll_rad.abs());
        }
        // The EE is judged against the task the planner ran (a live task, a scenario's step);
        // before any answer, against the context's target.
        if r.answered && r.task_target_m.iter().all(|v| v.is_finite()) {
            self.target_m = r.task_target_m;
        }
        let d = sub3(self.target_m, r.ee_actual_m);
        while self
            .steady
            .front()
            .is_some_and(|(t, _, _, _)| r.time_s - t > ctx.steady_window_s)
            || self.steady.len() == self.steady.capacity()
        {
            self.steady.pop_front();
        }
        let g = sub3(r.ee_desired_m, r.ee_actual_m);
        self.steady.push_back((
            r.time_s,
            [d[0].abs(), d[1].abs(), d[2].abs()],
            [g[0].abs(), g[1].abs(), g[2].abs()],
            r.orientation_error_rad,
        ));
        self.violations += u64::from(r.joint_limit_violation);
        self.fell |= r.fallen;
        if r.faults != 0 {
            let f = &mut self.faults;
            f.first_fault_s.get_or_insert(r.time_s - t_start);
            f.arm_fault_cycles += u64::from(r.faults & robot_flags::ARM_FAULT != 0);
            f.base_fault_cycles += u64::from(r.faults & robot_flags::BASE_FAULT != 0);
            f.stale_feedback_cycles += u64::from(r.faults & robot_flags::FEEDBACK_STALE != 0);
        }
        if let Some(c) = ArmContact::from_wire(r.arm_contact) {
            let f = &mut self.faults;
            f.arm_contact_cycles += 1;
            if f.first_arm_contact.is_none() {
                let name = |link: u16| {
                    ctx.link_names
                        .get(usize::from(link))
                        .cloned()
                        .unwrap_or_else(|| format!("URDF link {link}"))
                };
                f.first_arm_contact = Some(ArmContactReport {
                    time_s: r.time_s - t_start,
                    arm_link: name(c.arm_link),
                    touched: c.touched_link.map_or_else(|| "ground".to_owned(), name),
                });
            }
        }
        if !r.answered {
            self.unanswered += 1;
            return;
        }
        // What the planner did, in the cycles it answered.
        if let Some(t) = self.last_answered_s {
            self.silence_s = self.silence_s.max(r.time_s - t);
        }
        self.last_answered_s = Some(r.time_s);
        self.answered += 1;
        self.hist
            .saturating_record(((r.compute_us * 1000.0) as u64).max(1));
        match r.mode {
            CycleMode::Hard | CycleMode::Soft => self.counts.solved += 1,
            CycleMode::Relaxed => self.counts.relaxed += 1,
            CycleMode::Fallback => self.counts.failed += 1,
            CycleMode::Idle => {}
        }
        if r.compute_us > ctx.deadline_us {
            self.misses += 1;
        }
        if norm3(sub3(r.ee_desired_m, self.target_m)) <= ARRIVED_M {
            self.arrived_at_s.get_or_insert(r.time_s);
        } else {
            self.arrived_at_s = None;
        }
        if r.progress >= 1.0 {
            self.goal.get_or_insert((r.time_s, r.ee_desired_m));
        } else {
            self.goal = None;
        }
        if r.orientation_tracking_error_rad.is_finite() {
            let max = self.orientation_track_max.get_or_insert(0.0);
            *max = max.max(r.orientation_tracking_error_rad);
        }
        let e = norm3(sub3(r.ee_actual_m, r.ee_desired_m));
        self.sq_sum += e * e;
        self.track_max = self.track_max.max(e);
        self.vel_err_max = self
            .vel_err_max
            .max((r.forward_speed_planned_mps - r.forward_speed_measured_mps).abs());
    }

    /// Cycles added so far.
    pub fn cycles(&self) -> u64 {
        self.cycles
    }

    /// The summary, with what is known at the end of the run.
    pub fn finish(self, end: &RunEnd) -> Result<RunSummary> {
        let ctx = &self.ctx;
        let wall_time_s = end.wall_time_s;
        // A run cut short before its first cycle is still reported.
        let nothing = CycleRecord::none();
        let (first, last) = (self.first.unwrap_or(nothing), self.last.unwrap_or(nothing));
        let mut steady = [0.0f64; 3];
        let mut to_goal = [0.0f64; 3];
        let mut steady_orientation = f64::NAN;
        for (_, d, g, o) in &self.steady {
            for k in 0..3 {
                steady[k] = steady[k].max(d[k]);
                to_goal[k] = to_goal[k].max(g[k]);
            }
            // NaN-ignoring: `f64::max` returns the other operand.
            steady_orientation = steady_orientation.max(*o);
        }
        if self.goal.is_none() {
            to_goal = [f64::NAN; 3];
        }
        let hist = &self.hist;
        let us = |q: f64| hist.value_at_quantile(q) as f64 / 1000.0;
        let travel = sub3(last.torso_position_m, first.torso_position_m);
        let sim_time_s = last.time_s - first.time_s;
        // Silence also runs from the last answered cycle to the end of the run.
        let silence_s = match self.last_answered_s {
            Some(t) => self.silence_s.max(last.time_s - t),
            None => sim_time_s + ctx.dt_s,
        };
        let mut summary = RunSummary {
            scenario: ctx.scenario.clone(),
            pace: ctx.pace.clone(),
            mode: ctx.mode.clone(),
            target_m: self.target_m,
            sim_time_s,
            wall_time_s,
            realtime_factor: if wall_time_s > 0.0 {
                sim_time_s / wall_time_s
            } else {
                0.0
            },
            cycles: self.cycles,
            cycles_unanswered: self.unanswered,
            fell: self.fell,
            faults: FaultSummary {
                safety_stop_periods: end
                    .robot_side
                    .bridge
                    .as_ref()
                    .and_then(|b| b["fault_periods"].as_u64()),
                ..self.faults.clone()
            },
            robot_side: end.robot_side.clone(),
            ee: EeSummary {
                final_error_m: sub3(self.target_m, last.ee_actual_m),
                steady_error_max_m: steady,
                arrived_s: self.arrived_at_s.map(|t| t - first.time_s),
                goal_m: self.goal.map(|g| g.1),
                goal_reached_s: self.goal.map(|g| g.0 - first.time_s),
                steady_error_to_goal_max_m: to_goal,
                tracking_error_rms_m: (self.sq_sum / self.answered.max(1) as f64).sqrt(),
                tracking_error_max_m: self.track_max,
                orientation: self
                    .orientation_track_max
                    .map(|tracking| OrientationSummary {
                        final_error_rad: last.orientation_error_rad,
                        steady_error_max_rad: steady_orientation,
                        tracking_error_max_rad: tracking,
                    }),
            },
            torso: TorsoSummary {
                travel_m: travel[0].hypot(travel[1]),
                velocity_error_max_mps: self.vel_err_max,
                pitch_max_rad: self.pitch_max,
                roll_max_rad: self.roll_max,
                lateral_slip_max_mps: self.slip_max,
            },
            planner: PlannerSummary {
                compute_us: ComputeStats {
                    p50: us(0.5),
                    p99: us(0.99),
                    p999: us(0.999),
                    max: hist.max() as f64 / 1000.0,
                },
                status_counts: self.counts.clone(),
                deadline_misses: self.misses,
                counters: end.planner,
            },
            limits: LimitsSummary {
                joint_limit_violations: self.violations,
            },
            robot: end.robot,
            // One period between answered cycles is no silence.
            planner_silence_max_ms: ((silence_s - ctx.dt_s).max(0.0) * 1e6).round() / 1e3,
            verdict: String::new(),
            problems: Vec::new(),
            failures: Vec::new(),
            tasks: end.tasks.clone(),
            steps: end.steps.clone(),
            artifacts: Artifacts {
                plot: ctx.plot_path.clone(),
                csv: ctx.csv_path.clone(),
                qp_dump: end.qp_dump.clone(),
                recording: end.recording.clone(),
            },
        };
        let (mut found, mut incomplete) = problems(&summary, ctx);
        // A step the run ended before (a failed one has failed the run by its task already).
        if let Some(step) = summary.steps.iter().find(|s| s.verdict == "incomplete") {
            if !incomplete {
                found.push(Problem::reported(
                    format!(
                        "incomplete: the run ended at {:.3} s before step {} ({}) settled",
                        summary.sim_time_s, step.index, step.kind
                    ),
                    false,
                ));
            }
            incomplete = true;
        }
        if self.cycles == 0 {
            found.insert(0, Problem::failing("the run recorded no cycle"));
        }
        found.extend(end.problems.iter().cloned());
        summary.failures = found
            .iter()
            .filter(|p| p.fails)
            .map(|p| p.text.clone())
            .collect();
        summary.problems = found.into_iter().map(|p| p.text).collect();
        summary.verdict = if !summary.failures.is_empty() {
            "fail"
        } else if end.ending == Ending::Interrupted {
            "interrupted"
        } else if incomplete || end.ending == Ending::Cut {
            "incomplete"
        } else {
            "pass"
        }
        .to_owned();
        Ok(summary)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cycles::tests::record;
    use shared_types::config::Config;

    /// A run's context at 1 kHz; what the tests vary is given.
    fn context(
        scenario: &str,
        pace: &str,
        target_m: Option<[f64; 3]>,
        deadline_us: f64,
        steady_window_s: f64,
    ) -> RunContext {
        RunContext {
            scenario: scenario.into(),
            pace: pace.into(),
            mode: "auto".into(),
            target_m,
            dt_s: 1e-3,
            deadline_us,
            attitude_skip_s: 0.5,
            steady_window_s,
            plot_path: String::new(),
            csv_path: String::new(),
            silence_limit_ms: 50.0,
            verdict: Config::default().verdict,
            link_names: tita_model::JointTree::from_urdf_str(tita_model::BUILTIN_URDF)
                .expect("the built-in URDF")
                .links,
        }
    }

    fn end(wall_time_s: f64, robot: RobotSummary) -> RunEnd {
        RunEnd {
            wall_time_s,
            robot,
            ..RunEnd::default()
        }
    }

    #[test]
    fn summary_measures_what_was_recorded() {
        let target = [2.0, 0.0, 0.8];
        let records: Vec<CycleRecord> = (0..3000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                record(t, [2.0 - 0.001, 0.0, 0.8 + 0.0005], [2.0, 0.0, 0.8])
            })
            .collect();
        let mut ctx = context("reach", "lockstep", Some(target), 41.0, 2.0);
        // The EE sits 1 mm off the arrived plan: within this run's tolerance.
        ctx.verdict.steady_error_max_m = 0.0015;
        let s = summarize(&records, &ctx, &end(1.5, RobotSummary::default())).expect("summary");
        assert_eq!(s.cycles, 3000);
        assert_eq!(s.ee.arrived_s, Some(0.0));
        assert!((s.ee.final_error_m[0] - 0.001).abs() < 1e-12);
        assert!((s.ee.steady_error_max_m[2] - 0.0005).abs() < 1e-12);
        assert!((s.ee.tracking_error_max_m - (0.001f64.hypot(0.0005))).abs() < 1e-12);
        // The 0.5 rad pitch of the first 0.2 s is ignored.
        assert!((s.torso.pitch_max_rad - 0.001).abs() < 1e-12);
        assert!((s.torso.roll_max_rad - 0.002).abs() < 1e-12);
        assert!((s.torso.velocity_error_max_mps - 0.01 * 2.999).abs() < 1e-9);
        assert_eq!(s.planner.status_counts.solved, 1000);
        assert_eq!(s.planner.status_counts.relaxed, 2000);
        assert_eq!(s.planner.deadline_misses, 1999);
        assert!((s.sim_time_s / s.wall_time_s - s.realtime_factor).abs() < 1e-12);
        assert!(!s.fell);
        // Deadline misses and relaxed cycles are reported, not failures.
        assert_eq!(s.verdict, "pass", "{:?}", s.problems);
        assert_eq!(s.problems, ["2000 relaxed cycles", "1999 deadline misses"]);
        assert!(s.failures.is_empty());
        assert_eq!(s.planner_silence_max_ms, 0.0);
    }

    #[test]
    fn faults_fail_the_run_and_are_named() {
        let mut records: Vec<CycleRecord> = (0..1000)
            .map(|k| record(k as f64 * 1e-3, [2.0, 0.0, 0.8], [2.0, 0.0, 0.8]))
            .collect();
        // 300 ms without an answered cycle, then a fall.
        for r in &mut records[500..] {
            r.time_s += 0.3;
        }
        records[900].fallen = true;
        let ctx = context("reach", "realtime", Some([2.0, 0.0, 0.8]), 1000.0, 0.2);
        let robot = RobotSummary {
            commands_rejected: 12,
            watchdog_trips: 1,
            hold_cycles: 250,
            ..RobotSummary::default()
        };
        let s = summarize(&records, &ctx, &end(1.3, robot)).expect("summary");
        assert_eq!(s.verdict, "fail");
        assert!(
            (s.planner_silence_max_ms - 300.0).abs() < 1e-6,
            "{}",
            s.planner_silence_max_ms
        );
        for named in [
            "robot fell",
            "12 commands rejected",
            "watchdog held the robot 1 times (250 cycles)",
            "planner silent for 300 ms",
        ] {
            assert!(
                s.problems.iter().any(|p| p == named),
                "{named}: {:?}",
                s.problems
            );
        }
    }

    /// A tool orientation off its target once the plan has arrived fails the run by name; the
    /// summary holds the orientation's errors only when a task asked for one.
    #[test]
    fn a_tool_orientation_off_its_target_fails_the_run() {
        let target = [2.0, 0.0, 0.8];
        let mut records: Vec<CycleRecord> = (0..4000)
            .map(|k| record(k as f64 * 1e-3, target, target))
            .collect();
        let ctx = context("reach", "lockstep", Some(target), 1000.0, 0.2);
        let none = summarize(&records, &ctx, &end(4.0, RobotSummary::default())).expect("summary");
        assert_eq!(none.ee.orientation, None);
        for (k, r) in records.iter_mut().enumerate() {
            r.orientation_tracking_error_rad = if k == 700 { 0.004 } else { 1e-4 };
            r.orientation_error_rad = if k < 3000 { 1e-4 } else { 0.0075 };
        }
        let s = summarize(&records, &ctx, &end(4.0, RobotSummary::default())).expect("summary");
        let o = s.ee.orientation.clone().expect("orientation summary");
        assert_eq!(
            (
                o.final_error_rad,
                o.steady_error_max_rad,
                o.tracking_error_max_rad
            ),
            (0.0075, 0.0075, 0.004)
        );
        assert_eq!(s.verdict, "fail");
        assert!(
            s.failures
                .iter()
                .any(|f| f.contains("tool orientation off its target")
                    && f.contains("7.500 mrad")
                    && f.contains("verdict.steady_orientation_error_max_rad")),
            "{:?}",
            s.failures
        );
        // Within the tolerance it passes; the NaN of cycles without an orientation is ignored.
        for r in &mut records[3000..] {
            r.orientation_error_rad = 0.002;
        }
        records[3999].orientation_error_rad = f64::NAN;
        let s = summarize(&records, &ctx, &end(4.0, RobotSummary::default())).expect("summary");
        assert_eq!(s.verdict, "pass", "{:?}", s.problems);
        let o = s.ee.orientation.expect("orientation summary");
        assert_eq!(o.steady_error_max_rad, 0.002);
        assert!(o.final_error_rad.is_nan());
    }

    /// An arm contact fails a run that did everything else right, named by the links' URDF
    /// names, from its first cycle.
    #[test]
    fn an_arm_contact_fails_the_run_by_name() {
        let target = [2.0, 0.0, 0.8];
        let mut records: Vec<CycleRecord> = (0..4000)
            .map(|k| record(k as f64 * 1e-3, target, target))
            .collect();
        let ctx = context("reach", "lockstep", Some(target), 1000.0, 0.2);
        let clean = summarize(&records, &ctx, &end(4.0, RobotSummary::default())).expect("summary");
        assert!(!clean.problems.iter().any(|p| p.contains("arm touched")));
        assert_eq!(clean.faults.arm_contact_cycles, 0);
        let link = |name: &str| {
            ctx.link_names
                .iter()
                .position(|l| l == name)
                .and_then(|i| u16::try_from(i).ok())
                .expect("a link of the built-in URDF")
        };
        let on_torso = ArmContact {
            arm_link: link("link3"),
            touched_link: Some(link("base_link")),
        };
        let on_floor = ArmContact {
            arm_link: link("gripper_base"),
            touched_link: None,
        };
        for r in &mut records[3210..3330] {
            r.arm_contact = on_torso.to_wire().expect("fits");
        }
        records[3500].arm_contact = on_floor.to_wire().expect("fits");
        let s = summarize(&records, &ctx, &end(4.0, RobotSummary::default())).expect("summary");
        assert_eq!(s.verdict, "fail");
        let named = "arm touched base_link at 3.21 s (link3; 121 cycles in contact)";
        assert!(s.failures.iter().any(|p| p == named), "{:?}", s.failures);
        assert_eq!(s.faults.arm_contact_cycles, 121);
    }

    /// The plan arrives at 1 s and the EE stays 2 mm below: judged (and failed, by name) when
    /// the arrival came before the steady-state window, not when the run ended under way.
    #[test]
    fn an_ee_off_an_arrived_target_fails_the_run() {
        let target = [2.0, 0.0, 0.8];
        let records: Vec<CycleRecord> = (0..4000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let desired = [2.0 - (1.0 - t).max(0.0), 0.0, 0.8];
                record(t, [desired[0], 0.0, 0.798], desired)
            })
            .collect();
        let ctx = context("reach", "realtime", Some(target), 1000.0, 2.0);
        let s = summarize(&records, &ctx, &end(4.0, RobotSummary::default())).expect("summary");
        assert_eq!(s.ee.arrived_s, Some(1.0));
        assert_eq!(
            s.failures,
            ["EE off its target: steady error 2.000 mm over the last 2 s (verdict.steady_error_max_m: 1 mm)"]
        );
        // Ended 1.5 s after the arrival: the EE may still be settling; the run is incomplete,
        // not passed.
        let s =
            summarize(&records[..2500], &ctx, &end(2.5, RobotSummary::default())).expect("summary");
        assert_eq!(s.ee.arrived_s, Some(1.0));
        assert_eq!(s.verdict, "incomplete", "{:?}", s.problems);
        assert!(s.problems[0].starts_with("incomplete: the plan arrived at 1.000 s"));
        // A plan that never arrives at the target is not judged either: incomplete.
        let far = context("reach", "realtime", Some([3.0, 0.0, 0.8]), 1000.0, 2.0);
        let s = summarize(&records, &far, &end(4.0, RobotSummary::default())).expect("summary");
        assert_eq!((s.ee.arrived_s, s.verdict.as_str()), (None, "incomplete"));
    }

    #[test]
    fn an_empty_run_fails_by_name() {
        let ctx = context("stand", "lockstep", None, 1000.0, 2.0);
        let s = summarize(&[], &ctx, &RunEnd::default()).expect("a summary");
        assert_eq!(s.verdict, "fail");
        assert_eq!(s.failures[0], "the run recorded no cycle");
    }

    #[test]
    fn degraded_outcomes_fail_only_where_configured() {
        // Toward (3, 0, 0.8), out of reach: the plan ends at (2, 0, 0.8), where the EE settles.
        let records: Vec<CycleRecord> = (0..3000)
            .map(|k| record(k as f64 * 1e-3, [2.0, 0.0, 0.8], [2.0, 0.0, 0.8]))
            .collect();
        let mut ctx = context("reach", "lockstep", Some([3.0, 0.0, 0.8]), 41.0, 2.0);
        let mut end = end(1.0, RobotSummary::default());
        end.planner.target_unreachable = true;
        // 2000 relaxed cycles, 1999 deadline misses and the target out of reach: reported, not
        // failures; the EE settled at the closest point, so the run passes.
        let s = summarize(&records, &ctx, &end).expect("summary");
        assert_eq!(s.verdict, "pass", "{:?}", s.problems);
        assert_eq!(s.ee.goal_m, Some([2.0, 0.0, 0.8]));
        let unreachable = "target (3.000, 0.000, 0.800) m out of reach: the planner drove to \
                           the closest reachable point (2.000, 0.000, 0.800) m, 1000.0 mm from it";
        assert_eq!(
            s.problems,
            [unreachable, "2000 relaxed cycles", "1999 deadline misses"].map(String::from)
        );
        ctx.verdict = VerdictConfig {
            relaxed_cycles_fail: true,
            deadline_misses_fail: true,
            unanswered_cycles_fail: true,
            unreachable_target_fails: true,
            ..ctx.verdict
        };
        let s = summarize(&records, &ctx, &end).expect("summary");
        assert_eq!(s.verdict, "fail");
        assert_eq!(s.failures, s.problems);
    }

    /// Toward an unreachable target, a run passes only where the EE settled at the closest
    /// reachable point; one still off it fails, by name.
    #[test]
    fn an_unreachable_target_is_judged_at_its_closest_point() {
        let records: Vec<CycleRecord> = (0..3000)
            .map(|k| record(k as f64 * 1e-3, [2.0, 0.0, 0.79], [2.0, 0.0, 0.8]))
            .collect();
        let ctx = context("reach", "lockstep", Some([3.0, 0.0, 0.8]), 41.0, 2.0);
        let mut end = end(1.0, RobotSummary::default());
        end.planner.target_unreachable = true;
        let s = summarize(&records, &ctx, &end).expect("summary");
        assert_eq!(s.verdict, "fail");
        assert!(
            s.failures[0].starts_with("EE off its closest reachable point: steady error 10.000 mm"),
            "{:?}",
            s.failures
        );
        assert!(s.problems.iter().any(|p| p.contains("out of reach")));
    }

    /// A run stopped by the user, or cut short by a dead service, says so in its verdict.
    #[test]
    fn interrupted_and_cut_runs_are_not_passes() {
        let records: Vec<CycleRecord> = (0..3000)
            .map(|k| record(k as f64 * 1e-3, [2.0, 0.0, 0.8], [2.0, 0.0, 0.8]))
            .collect();
        let ctx = context("reach", "lockstep", Some([2.0, 0.0, 0.8]), 41.0, 2.0);
        let mut e = end(1.0, RobotSummary::default());
        e.ending = Ending::Interrupted;
        assert_eq!(
            summarize(&records, &ctx, &e).expect("summary").verdict,
            "interrupted"
        );
        e.ending = Ending::Cut;
        e.problems.push(Problem::failing("robot-bridge died"));
        let s = summarize(&records, &ctx, &e).expect("summary");
        assert_eq!((s.verdict.as_str(), s.failures.len()), ("fail", 1));
    }

    #[test]
    fn a_service_that_did_not_stop_cleanly_fails_the_run() {
        let records: Vec<CycleRecord> = (0..3000)
            .map(|k| record(k as f64 * 1e-3, [2.0, 0.0, 0.8], [2.0, 0.0, 0.8]))
            .collect();
        let ctx = context("reach", "lockstep", Some([2.0, 0.0, 0.8]), 41.0, 2.0);
        let mut end = end(1.0, RobotSummary::default());
        let failure = "planner-svc did not stop cleanly (exit status: 1): QP dump incomplete";
        end.problems.push(Problem::failing(failure));
        let s = summarize(&records, &ctx, &end).expect("summary");
        assert_eq!(s.verdict, "fail");
        assert_eq!(s.failures, [failure]);
    }

    #[test]
    fn unanswered_cycles_are_counted_and_a_stall_is_silence() {
        // 1 s of cycles; the planner answers none of those from 0.4 s to 0.7 s.
        let records: Vec<CycleRecord> = (0..1000)
            .map(|k| {
                let t = k as f64 * 1e-3;
                let mut r = record(t, [2.0, 0.0, 0.8], [2.0, 0.0, 0.8]);
                if (400..700).contains(&k) {
                    r.answered = false;
                    r.ee_desired_m = [f64::NAN; 3];
                    r.forward_speed_planned_mps = f64::NAN;
                    r.compute_us = f64::NAN;
                    r.mode = CycleMode::Idle;
                }
                r
            })
            .collect();
        let ctx = context("stand", "realtime", Some([2.0, 0.0, 0.8]), 1000.0, 0.5);
        let s = summarize(&records, &ctx, &end(1.0, RobotSummary::default())).expect("summary");
        assert_eq!((s.cycles, s.cycles_unanswered), (1000, 300));
        assert!(s.ee.tracking_error_max_m.is_finite());
        assert!(s.torso.velocity_error_max_mps.is_finite());
        assert!((s.planner_silence_max_ms - 300.0).abs() < 1e-6);
        assert!(s.problems.iter().any(|p| p == "planner silent for 300 ms"));
        // A run whose last cycles went unanswered is silent to its end.
        let s =
            summarize(&records[..600], &ctx, &end(1.0, RobotSummary::default())).expect("summary");
        assert!(
            (s.planner_silence_max_ms - 199.0).abs() < 1e-6,
            "{}",
            s.planner_silence_max_ms
        );
    }
}
