//! End-to-end tests of the real `planner-svc` binary.
//!
//! The test process plays the robot side over iceoryx2 in lockstep: it publishes state k of a
//! kinematic plant, waits for the command that answers k, applies its accelerations, and so on.
//! Assertions are on measured behaviour: the end effector reaches the target, every command
//! answers the state it was sent for, statuses arrive, nothing is NaN; a silent or non-finite
//! robot side is survived; bad arguments and configurations fail with a message naming the
//! problem; SIGTERM ends the service cleanly.
//!
//! Each test uses its own domain (pid + test name), so the tests run in parallel and beside
//! other runs on the host.

use std::path::{Path, PathBuf};
use std::process::{Command, ExitStatus, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use planner_svc::plant::KinematicPlant;
use planner_svc::Planner;
use shared_types::config::Config;
use shared_types::msg::{
    CycleMode, PlannerStatus, RobotState, Task, TaskKind, TaskMode, WholeBodyCommand,
};
use shared_types::NQ;
use tita_ipc::{monotonic_ns, sleep_until_ns, Domain, Inbox, Outbox, WaitOutcome};
use tools::run::launch::ServiceProcess;

/// The `planner-svc` executable of the profile these tests were built with.
fn planner_binary() -> &'static Path {
    static BIN: OnceLock<PathBuf> = OnceLock::new();
    BIN.get_or_init(|| tests::workspace_binary("planner-svc", "planner-svc"))
}

fn unique_domain(test: &str) -> String {
    format!("e2e{}_{test}", std::process::id())
}

/// A running `planner-svc`, killed and reaped when dropped (a panicking test leaves no orphan
/// and no zombie whose iceoryx2 node would look alive).
struct PlannerProcess {
    inner: ServiceProcess,
    log: PathBuf,
}

impl PlannerProcess {
    fn start(domain: &str, extra: &[&str]) -> Self {
        let log = std::env::temp_dir().join(format!("{domain}.planner-svc.log"));
        let mut args = vec!["--domain".to_owned(), domain.to_owned()];
        args.extend(extra.iter().map(|a| (*a).to_owned()));
        let inner = ServiceProcess::start("planner-svc", planner_binary(), &args, &log)
            .expect("planner-svc starts");
        Self { inner, log }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Panics (with the service's log) if the service has exited.
    fn assert_running(&mut self) {
        if let Ok(Some(status)) = self.inner.exited() {
            panic!("planner-svc exited with {status}; log:\n{}", self.log());
        }
    }

    fn signal(&self, sig: libc::c_int) {
        let pid = self
            .inner
            .pid()
            .and_then(|p| libc::pid_t::try_from(p).ok())
            .expect("pid");
        // SAFETY: plain kill(2) on our own child's pid.
        let rc = unsafe { libc::kill(pid, sig) };
        assert_eq!(rc, 0, "kill failed");
    }

    fn wait_exit(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if let Ok(Some(s)) = self.inner.exited() {
                return Some(s);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        None
    }
}

impl Drop for PlannerProcess {
    fn drop(&mut self) {
        let _ = self.inner.kill();
        let _ = std::fs::remove_file(&self.log);
    }
}

/// The test's side of the IPC: the robot.
struct Robot {
    states: Outbox<RobotState>,
    commands: Inbox<WholeBodyCommand>,
    tasks: Outbox<Task>,
    statuses: Inbox<PlannerStatus>,
    /// Last: fields drop in order, the ports before their node (so that the domain's last node
    /// out sees no node left and removes iceoryx2's counter file).
    _domain: Domain,
}

impl Robot {
    fn open(domain: &str) -> Self {
        let d = Domain::open(domain, "robot").expect("open domain");
        Self {
            states: d.outbox().expect("state outbox"),
            commands: d.inbox().expect("command inbox"),
            tasks: d.outbox().expect("task outbox"),
            statuses: d.inbox().expect("status inbox"),
            _domain: d,
        }
    }

    /// Waits for the command answering `seq` (older ones left over are skipped).
    fn command_for(&mut self, seq: u64, timeout: Duration) -> Option<WholeBodyCommand> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            if left.is_zero() {
                return None;
            }
            match self.commands.wait(left).expect("wait for command") {
                WaitOutcome::Received(c) if c.answers_state_seq == seq => return Some(c),
                WaitOutcome::Received(c) => {
                    assert!(
                        c.answers_state_seq < seq,
                        "command answers a state not sent yet"
                    );
                }
                WaitOutcome::TimedOut => return None,
                WaitOutcome::Interrupted => {}
            }
        }
    }

    /// Sends `state` until the service answers one (it may still be starting), up to `timeout`.
    fn handshake(&mut self, svc: &mut PlannerProcess, state: &RobotState, timeout: Duration) {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            svc.assert_running();
            let h = self.states.send(state).expect("send state");
            if self.command_for(h.seq, Duration::from_millis(50)).is_some() {
                return;
            }
        }
        panic!("planner-svc never answered; log:\n{}", svc.log());
    }
}

/// What the robot side reports for a plant state.
fn robot_state(plant: &KinematicPlant, hold_j456: [f64; 3], planner: &Planner) -> RobotState {
    let (q, qd) = (plant.q, plant.qd);
    let tcp = planner.kinematics().ee_position(&q);
    RobotState {
        time_s: plant.time_s,
        torso_position_m: [q[0], q[1], q[2]],
        torso_rpy_rad: [0.0, 0.0, q[3]],
        torso_velocity_mps: [qd[0], qd[1], qd[2]],
        torso_angular_velocity_radps: [0.0, 0.0, qd[3]],
        arm_q_rad: [q[4], q[5], q[6], hold_j456[0], hold_j456[1], hold_j456[2]],
        arm_qd_radps: [qd[4], qd[5], qd[6], 0.0, 0.0, 0.0],
        tcp_position_m: [tcp.x, tcp.y, tcp.z],
        ..RobotState::default()
    }
}

fn home(cfg: &Config) -> [f64; NQ] {
    tita_model::home_configuration(&cfg.robot)
}

/// Applies a command's accelerations exactly (eq. 7), as the kinematic plant does.
fn apply(plant: &mut KinematicPlant, cmd: &WholeBodyCommand, dt_s: f64) {
    for i in 0..NQ {
        plant.qd[i] += cmd.qdd[i] * dt_s;
        plant.q[i] += plant.qd[i] * dt_s;
    }
    plant.time_s += dt_s;
}

fn percentile(sorted: &[u64], p: f64) -> u64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

#[test]
fn lockstep_reach_converges_through_the_real_service() {
    let domain = unique_domain("reach");
    let cfg = Config::default();
    let dt = cfg.timing.dt_s;
    // The test's own planner instance only evaluates the kinematics of the plant.
    let model = Planner::new(&cfg, tita_model::BUILTIN_URDF).expect("planner");
    let hold = cfg.robot.arm_hold_j456_rad;
    let mut plant = KinematicPlant::at_rest(home(&cfg), dt);
    let ee0 = model.kinematics().ee_position(&plant.q);
    let target = [ee0.x + 0.3, ee0.y + 0.05, ee0.z - 0.1];

    let mut robot = Robot::open(&domain);
    let mut svc = PlannerProcess::start(&domain, &["--state-timeout-ms", "200"]);
    robot.handshake(
        &mut svc,
        &robot_state(&plant, hold, &model),
        Duration::from_secs(20),
    );
    while robot.statuses.try_latest().expect("statuses").is_some() {}

    let task_id = 42;
    robot
        .tasks
        .send(&Task {
            task_id,
            target_m: target,
            duration_s: 1.5,
            kind: TaskKind::Reach as u32,
            mode: TaskMode::Auto as u32,
            ..Task::default()
        })
        .expect("send task");

    let cycles = 2500; // 2.5 s of robot time: the 1.5 s move and 1 s of settling.
    let mut round_trip_ns = Vec::with_capacity(cycles);
    let mut statuses = 0;
    let mut last_status = PlannerStatus::default();
    let mut peak_tracking_m: f64 = 0.0;
    let t_wall = Instant::now();
    for k in 0..cycles {
        let state = robot_state(&plant, hold, &model);
        let h = robot.states.send(&state).expect("send state");
        let cmd = match robot.command_for(h.seq, Duration::from_secs(2)) {
            Some(c) => c,
            None => {
                svc.assert_running();
                panic!("cycle {k}: no command for state {}", h.seq);
            }
        };
        round_trip_ns.push(cmd.header.stamp_ns.saturating_sub(h.stamp_ns));
        assert_eq!(cmd.answers_state_seq, h.seq);
        assert!(
            cmd.q
                .iter()
                .chain(&cmd.qd)
                .chain(&cmd.qdd)
                .all(|v| v.is_finite())
                && cmd.forward_speed_mps.is_finite()
                && cmd.body_height_m.is_finite(),
            "cycle {k}: non-finite command {cmd:?}"
        );
        assert_ne!(
            CycleMode::from_u32(cmd.mode),
            Some(CycleMode::Fallback),
            "cycle {k}: failed solve"
        );
        apply(&mut plant, &cmd, dt);
        // The command's integrated references are the plant's next state.
        for i in 0..NQ {
            assert!((cmd.q[i] - plant.q[i]).abs() < 1e-9, "cycle {k} q[{i}]");
        }
        robot
            .statuses
            .drain(|s| {
                assert!(s.answers_state_seq <= h.seq);
                assert!(s.ee_position_m.iter().all(|v| v.is_finite()));
                if s.task_id == task_id {
                    let e = (0..3)
                        .map(|i| (s.ee_desired_m[i] - s.ee_position_m[i]).powi(2))
                        .sum::<f64>()
                        .sqrt();
                    peak_tracking_m = peak_tracking_m.max(e);
                }
                statuses += 1;
                last_status = s;
            })
            .expect("statuses");
    }
    let wall = t_wall.elapsed();

    let ee = model.kinematics().ee_position(&plant.q);
    let err =
        ((ee.x - target[0]).powi(2) + (ee.y - target[1]).powi(2) + (ee.z - target[2]).powi(2))
            .sqrt();
    round_trip_ns.sort_unstable();
    println!(
        "lockstep: {cycles} cycles in {:.2} s wall; state→command p50 {:.1} µs, p99 {:.1} µs, max {:.1} µs; \
         final EE error {:.2e} m, peak tracking error {:.2e} m; {statuses} statuses; last compute {} ns, solve {} ns",
        wall.as_secs_f64(),
        percentile(&round_trip_ns, 0.5) as f64 * 1e-3,
        percentile(&round_trip_ns, 0.99) as f64 * 1e-3,
        *round_trip_ns.last().unwrap_or(&0) as f64 * 1e-3,
        err,
        peak_tracking_m,
        last_status.compute_ns,
        last_status.solve_ns,
    );
    assert!(err < 1e-3, "EE ended {err} m from the target");
    // Statuses: one per cycle (the buffer holds 64 and we drain every cycle).
    assert!(statuses >= cycles - 1, "only {statuses} statuses");
    assert_eq!(last_status.task_id, task_id);
    assert!(last_status.progress >= 1.0);
    assert_eq!(last_status.failed_cycles, 0);
    assert!(last_status.compute_ns > 0 && last_status.compute_ns >= last_status.solve_ns);
    // The active-set solver reports its active-set changes (0 when no bound is active).
    assert!(
        shared_types::msg::SolverOutcome::from_u32(last_status.solver_status)
            .is_some_and(|o| o.is_success())
    );
    let status_err = (0..3)
        .map(|i| (last_status.ee_position_m[i] - target[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(status_err < 1e-3, "status EE {status_err} m from target");
    assert!(
        peak_tracking_m < 5e-3,
        "peak tracking error {peak_tracking_m} m"
    );
    assert_eq!(robot.commands.stats().seq_gaps, 0, "a command was lost");
    svc.assert_running();
}

#[test]
fn non_finite_state_is_skipped_and_silence_is_survived() {
    let domain = unique_domain("faults");
    let cfg = Config::default();
    let model = Planner::new(&cfg, tita_model::BUILTIN_URDF).expect("planner");
    let plant = KinematicPlant::at_rest(home(&cfg), cfg.timing.dt_s);
    let good = robot_state(&plant, cfg.robot.arm_hold_j456_rad, &model);
    let mut robot = Robot::open(&domain);
    let mut svc = PlannerProcess::start(&domain, &["--state-timeout-ms", "100"]);
    robot.handshake(&mut svc, &good, Duration::from_secs(20));

    // A non-finite state gets no command.
    let mut bad = good;
    bad.torso_position_m[0] = f64::NAN;
    let h = robot.states.send(&bad).expect("send");
    assert!(
        robot
            .command_for(h.seq, Duration::from_millis(200))
            .is_none(),
        "a command answered a NaN state"
    );
    // Silence longer than the timeout, then states again: the service answers at once.
    std::thread::sleep(Duration::from_millis(300));
    svc.assert_running();
    for _ in 0..10 {
        let h = robot.states.send(&good).expect("send");
        let cmd = robot
            .command_for(h.seq, Duration::from_secs(2))
            .expect("service recovered");
        assert!(cmd.qdd.iter().all(|v| v.is_finite()));
    }
    let log = svc.log();
    assert!(log.contains("non-finite"), "log:\n{log}");
    assert!(log.contains("silent"), "log:\n{log}");
    assert!(log.contains("resumed"), "log:\n{log}");
}

#[test]
fn invalid_task_is_rejected_and_logged() {
    let domain = unique_domain("badtask");
    let cfg = Config::default();
    let model = Planner::new(&cfg, tita_model::BUILTIN_URDF).expect("planner");
    let plant = KinematicPlant::at_rest(home(&cfg), cfg.timing.dt_s);
    let state = robot_state(&plant, cfg.robot.arm_hold_j456_rad, &model);
    let mut robot = Robot::open(&domain);
    let mut svc = PlannerProcess::start(&domain, &[]);
    robot.handshake(&mut svc, &state, Duration::from_secs(20));
    for task in [
        Task {
            task_id: 5,
            kind: 77,
            ..Task::default()
        },
        Task {
            task_id: 6,
            kind: TaskKind::Reach as u32,
            target_m: [f64::INFINITY, 0.0, 0.0],
            ..Task::default()
        },
    ] {
        robot.tasks.send(&task).expect("send task");
    }
    let h = robot.states.send(&state).expect("send");
    robot
        .command_for(h.seq, Duration::from_secs(2))
        .expect("still answering");
    let status = loop {
        match robot.statuses.wait(Duration::from_secs(2)).expect("status") {
            WaitOutcome::Received(s) if s.answers_state_seq == h.seq => break s,
            WaitOutcome::Received(_) | WaitOutcome::Interrupted => {}
            WaitOutcome::TimedOut => panic!("no status"),
        }
    };
    assert_eq!(status.task_id, 0, "a rejected task was started");
    let log = svc.log();
    assert!(
        log.contains("task rejected") && log.contains("unknown kind 77"),
        "log:\n{log}"
    );
    assert!(log.contains("not finite"), "log:\n{log}");
}

#[test]
fn sigterm_and_sigint_exit_cleanly() {
    for (name, sig) in [("term", libc::SIGTERM), ("int", libc::SIGINT)] {
        let domain = unique_domain(&format!("sig{name}"));
        let cfg = Config::default();
        let model = Planner::new(&cfg, tita_model::BUILTIN_URDF).expect("planner");
        let plant = KinematicPlant::at_rest(home(&cfg), cfg.timing.dt_s);
        let mut robot = Robot::open(&domain);
        let mut svc = PlannerProcess::start(&domain, &["--state-timeout-ms", "100"]);
        robot.handshake(
            &mut svc,
            &robot_state(&plant, cfg.robot.arm_hold_j456_rad, &model),
            Duration::from_secs(20),
        );
        let t0 = Instant::now();
        svc.signal(sig);
        let status = svc
            .wait_exit(Duration::from_secs(5))
            .unwrap_or_else(|| panic!("no exit after {name}; log:\n{}", svc.log()));
        assert_eq!(status.code(), Some(0), "{name}: log:\n{}", svc.log());
        assert!(t0.elapsed() < Duration::from_secs(2), "slow shutdown");
        assert!(svc.log().contains("planner-svc stopped"));
    }
}

/// The integer after `key=` in the last log line holding `line_tag`.
fn log_count(log: &str, line_tag: &str, key: &str) -> u64 {
    let line = log
        .lines()
        .rev()
        .find(|l| l.contains(line_tag))
        .unwrap_or_else(|| panic!("no {line_tag:?} line; log:\n{log}"));
    let at = line
        .find(&format!(" {key}="))
        .unwrap_or_else(|| panic!("no {key} in {line:?}"));
    line[at + key.len() + 2..]
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("{key} in {line:?} is not a count"))
}

/// Every wake-up mode answers every state of a stream paced like a real-time robot side (on
/// absolute 1 ms deadlines). With `predict` the service learns the stream's phase: states are
/// taken in predicted windows, and every state is accounted for in exactly one way.
#[test]
fn every_wake_mode_answers_a_paced_stream() {
    for mode in ["predict", "event", "poll"] {
        let domain = unique_domain(&format!("wake{mode}"));
        let cfg = Config::default();
        let dt = cfg.timing.dt_s;
        let model = Planner::new(&cfg, tita_model::BUILTIN_URDF).expect("planner");
        let hold = cfg.robot.arm_hold_j456_rad;
        let mut plant = KinematicPlant::at_rest(home(&cfg), dt);
        let mut robot = Robot::open(&domain);
        let mut svc =
            PlannerProcess::start(&domain, &["--wake", mode, "--state-timeout-ms", "100"]);
        robot.handshake(
            &mut svc,
            &robot_state(&plant, hold, &model),
            Duration::from_secs(20),
        );
        let period_ns = (dt * 1e9) as u64;
        let t0 = monotonic_ns() + period_ns;
        for k in 0..500 {
            sleep_until_ns(t0 + k * period_ns);
            let h = robot
                .states
                .send(&robot_state(&plant, hold, &model))
                .expect("send state");
            let cmd = robot
                .command_for(h.seq, Duration::from_secs(2))
                .unwrap_or_else(|| panic!("{mode}: state {k}: no command; log:\n{}", svc.log()));
            apply(&mut plant, &cmd, dt);
        }
        svc.signal(libc::SIGTERM);
        let status = svc.wait_exit(Duration::from_secs(5)).expect("exit");
        let log = svc.log();
        assert_eq!(status.code(), Some(0), "{mode}: log:\n{log}");
        if mode == "predict" {
            let tag = "predictive wake-ups";
            let [polled, waiting, missed, event] =
                ["polled", "already_waiting", "windows_missed", "on_event"]
                    .map(|k| log_count(&log, tag, k));
            let cycles = log_count(&log, "planner-svc stopped", "cycles");
            // Each state is taken once: polled, found waiting, or on an event (also after a
            // window that ended without it).
            assert_eq!(polled + waiting + event, cycles, "log:\n{log}");
            assert!(cycles >= 500);
            // 500 states on a fixed period: the stream is regular most of the time.
            assert!(
                polled + waiting + missed > 0,
                "never predicted; log:\n{log}"
            );
        }
    }
}

/// Runs the binary to completion with `args`, returning its exit status and stderr.
fn run_to_exit(args: &[&str]) -> (ExitStatus, String) {
    let out = Command::new(planner_binary())
        .args(args)
        .stdin(Stdio::null())
        .output()
        .expect("run planner-svc");
    (
        out.status,
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn bad_arguments_and_configs_fail_with_a_named_reason() {
    let dir = std::env::temp_dir().join(unique_domain("cli"));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let unknown_key = dir.join("unknown.toml");
    std::fs::write(&unknown_key, "[planner]\nee_kpp = 1.0\n").expect("write");
    let bad_value = dir.join("bad_value.toml");
    std::fs::write(&bad_value, "[timing]\ndt_s = -1.0\n").expect("write");
    // The cases: the physics diverged at 0.1 s; a negative correction limit aborted
    // the planner in its first cycle. And a home posture outside the URDF's joint range.
    let long_period = dir.join("long_period.toml");
    std::fs::write(&long_period, "[timing]\ndt_s = 0.1\n").expect("write");
    let negative_limit = dir.join("negative_limit.toml");
    std::fs::write(
        &negative_limit,
        "[planner.reference]\nee_correction_max_m = -0.01\n",
    )
    .expect("write");
    let home = dir.join("home.toml");
    std::fs::write(&home, "[robot]\narm_home_rad = [0.0, -0.5, -1.2]\n").expect("write");
    let missing = dir.join("missing.toml");
    let cases: [(Vec<&str>, &str); 9] = [
        (vec!["--domain", "a/b"], "domain"),
        (vec!["--domain", ""], "domain"),
        (vec!["--state-timeout-ms", "0"], "state-timeout-ms"),
        (vec!["--frobnicate"], "frobnicate"),
        (
            vec!["--config", unknown_key.to_str().expect("utf-8 path")],
            "ee_kpp",
        ),
        (
            vec!["--config", bad_value.to_str().expect("utf-8 path")],
            "timing.dt_s",
        ),
        (
            vec!["--config", long_period.to_str().expect("utf-8 path")],
            "timing.dt_s",
        ),
        (
            vec!["--config", negative_limit.to_str().expect("utf-8 path")],
            "planner.reference.ee_correction_max_m",
        ),
        (
            vec!["--config", home.to_str().expect("utf-8 path")],
            "robot.arm_home_rad",
        ),
    ];
    for (args, needle) in cases.iter() {
        let (status, stderr) = run_to_exit(args);
        assert!(!status.success(), "{args:?} succeeded");
        assert!(
            stderr.contains(needle),
            "{args:?}: stderr lacks {needle:?}:\n{stderr}"
        );
    }
    let (status, stderr) = run_to_exit(&["--config", missing.to_str().expect("utf-8 path")]);
    assert_eq!(status.code(), Some(1));
    assert!(stderr.contains("missing.toml"), "{stderr}");
    let _ = std::fs::remove_dir_all(&dir);
}
