//! End-to-end scenarios: the real `tita`, `planner-svc` and `sim-svc` binaries, two services
//! talking over iceoryx2 shared memory, the Rapier simulation in lockstep. Each test runs in its
//! own domain. Assertions are on what the runs measured.

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use shared_types::msg::{robot_flags, RobotState, Task, TaskKind, TaskMode, WholeBodyCommand};
use tita_ipc::{Domain, Outbox};

use tests::{num, run_columns, scratch, tita, tita_run, vec3, whole_arm_config, TOOL_DOWN_REACH};
use tools::run::launch::ServiceProcess;

/// The paper's experiment and its numbers: EE steady-state error within 1 mm in x and z,
/// torso forward-speed error within 0.05 m/s, attitude below 0.0025 rad, no fall, no joint
/// limit crossed, no failed QP.
#[test]
fn paper_reach_meets_the_papers_numbers() {
    let v = tita_run(
        "reach",
        &["reach", "--pace", "lockstep", "--duration", "12"],
    );
    assert_eq!(v["scenario"], "reach");
    assert_eq!(v["fell"], false);
    let steady = vec3(&v, &["ee", "steady_error_max_m"]);
    assert!(
        steady[0] <= 1e-3 && steady[2] <= 1e-3,
        "steady EE error {steady:?}"
    );
    let final_err = vec3(&v, &["ee", "final_error_m"]);
    assert!(
        final_err.iter().all(|e| e.abs() <= 1e-3),
        "final {final_err:?}"
    );
    assert!(num(&v, &["torso", "velocity_error_max_mps"]) <= 0.05);
    assert!(num(&v, &["torso", "pitch_max_rad"]) <= 0.0025);
    assert!(num(&v, &["torso", "roll_max_rad"]) <= 0.0025);
    assert!(num(&v, &["torso", "travel_m"]) > 1.0, "the base drove");
    assert_eq!(num(&v, &["limits", "joint_limit_violations"]), 0.0);
    assert_eq!(num(&v, &["planner", "status_counts", "failed"]), 0.0);
    assert!(num(&v, &["cycles"]) >= 11_000.0);
    let target = vec3(&v, &["target_m"]);
    assert_eq!((target[0], target[2]), (2.0, 0.8));
    // What was won stays won: regression bounds at 2-3x the figures measured on the simulated
    // robot (docs/testing.md lists them with the values they guard).
    let bound = |path: &[&str], max: f64, measured: f64| {
        let x = num(&v, path);
        assert!(
            x <= max,
            "{}: {x} beyond its regression bound {max} (measured {measured})",
            path.join(".")
        );
    };
    bound(&["ee", "tracking_error_max_m"], 1.5e-3, 0.585e-3);
    bound(&["ee", "tracking_error_rms_m"], 0.6e-3, 0.229e-3);
    bound(&["torso", "velocity_error_max_mps"], 0.025, 0.0093);
    bound(&["torso", "pitch_max_rad"], 5e-5, 1.6e-5);
    bound(&["torso", "roll_max_rad"], 5e-5, 1.6e-7);
    for (axis, e) in steady.iter().enumerate() {
        assert!(
            *e <= 1e-5,
            "steady EE error {axis}: {e} m beyond its regression bound 0.01 mm (measured \
             0.0028 mm at most)"
        );
    }
}

/// Beyond the paper: the whole arm's problem through the services (`planner.problem =
/// "whole-arm"`), a reach ahead and down with the tool pointing down, its roll free. Judged on
/// the simulator's own ground truth of the tool (`result.json`'s `ee.orientation`).
#[test]
fn a_tool_down_reach_of_the_whole_arm_runs_through_the_services() {
    let config = whole_arm_config();
    let mut args = vec!["reach", "--config", &config];
    args.extend(TOOL_DOWN_REACH);
    args.push("8");
    let v = tita_run("tool-down", &args);
    assert_eq!(v["verdict"], "pass", "{v}");
    let o = &v["ee"]["orientation"];
    let rad = |key: &str| o[key].as_f64().unwrap_or(f64::NAN);
    // The whole arm's targets: steady 0.1 mm and 1 mrad, tracking 5 mm and 10 mrad.
    let steady = vec3(&v, &["ee", "steady_error_max_m"]);
    assert!(steady.iter().all(|e| *e <= 1e-4), "steady {steady:?}");
    assert!(num(&v, &["ee", "tracking_error_max_m"]) <= 5e-3);
    assert!(rad("steady_error_max_rad") <= 1e-3, "{o}");
    assert!(rad("final_error_rad") <= 1e-3, "{o}");
    assert!(rad("tracking_error_max_rad") <= 1e-2, "{o}");
    assert_eq!(num(&v, &["faults", "arm_contact_cycles"]), 0.0);
    assert_eq!(num(&v, &["robot", "commands_rejected"]), 0.0);
    assert_eq!(num(&v, &["planner", "status_counts", "failed"]), 0.0);
    // Regression bounds at 2-3x the figures measured (docs/testing.md).
    assert!(
        steady.iter().all(|e| *e <= 5e-6),
        "steady {steady:?} (measured 1.5 um)"
    );
    let tracking = num(&v, &["ee", "tracking_error_max_m"]);
    assert!(tracking <= 2.5e-3, "tracking {tracking} (measured 0.98 mm)");
    assert!(
        rad("steady_error_max_rad") <= 6e-6,
        "{o} (measured 2.1 urad)"
    );
    assert!(
        rad("tracking_error_max_rad") <= 3e-3,
        "{o} (measured 1.24 mrad)"
    );
}

/// A target to the side needs the base to turn; the wheels must not slip sideways.
#[test]
fn side_target_turns_the_base() {
    let v = tita_run(
        "side",
        &["reach", "--target", "1.0,1.0,0.6", "--duration", "14"],
    );
    assert_eq!(v["fell"], false);
    let final_err = vec3(&v, &["ee", "final_error_m"]);
    assert!(
        final_err.iter().all(|e| e.abs() <= 5e-3),
        "final {final_err:?}"
    );
    assert!(num(&v, &["torso", "lateral_slip_max_mps"]) < 0.05);
    assert_eq!(num(&v, &["planner", "status_counts", "failed"]), 0.0);
    assert_eq!(num(&v, &["limits", "joint_limit_violations"]), 0.0);
}

/// Above the arm's height reach: the planner drives to the closest reachable point, says so,
/// and the robot ends still there (the best effort is an ordinary task, not a relaxed one that
/// keeps pushing against the limits).
#[test]
fn target_above_reach_ends_still_at_the_closest_point() {
    let v = tita_run(
        "high",
        &["reach", "--target", "1.0,0.0,1.6", "--duration", "12"],
    );
    assert_eq!(v["verdict"], "pass", "{}", v["problems"]);
    assert_eq!(v["planner"]["target_unreachable"], true);
    // The report names the unreachable target and the closest point, and judges the EE there.
    let problems = v["problems"].to_string();
    assert!(
        problems.contains("out of reach") && problems.contains("closest reachable point"),
        "{problems}"
    );
    for k in 0..3 {
        let e = v["ee"]["steady_error_to_goal_max_m"][k]
            .as_f64()
            .expect("judged at the goal");
        assert!(e < 1e-3, "steady error to the closest point [{k}] {e} m");
    }
    assert!(num(&v, &["planner", "reference_reseeds"]) <= 1.0);
    assert_eq!(num(&v, &["planner", "status_counts", "relaxed"]), 0.0);
    let final_err = vec3(&v, &["ee", "final_error_m"]);
    // Horizontally on target, as high as the arm goes (minus the configured margin).
    assert!(
        final_err[0].abs() < 0.005 && final_err[1].abs() < 0.005,
        "{final_err:?}"
    );
    assert!(
        (0.05..0.5).contains(&final_err[2]),
        "the target is out of reach: {final_err:?}"
    );
    // Still over the last 3 s: the EE within a millimetre of where it ends, the base at rest
    // (the figures before: EE swings of 0.2 m, the base at 0.3 m/s).
    let c = run_columns(&v);
    let n = c["time_s"].len();
    let last = n - 3000;
    let end = [c["ee_x"][n - 1], c["ee_y"][n - 1], c["ee_z"][n - 1]];
    let spread = (last..n)
        .map(|k| {
            let d = [
                c["ee_x"][k] - end[0],
                c["ee_y"][k] - end[1],
                c["ee_z"][k] - end[2],
            ];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        })
        .fold(0.0f64, f64::max);
    let base_speed = c["v_fwd_measured"][last..]
        .iter()
        .fold(0.0f64, |m, v| m.max(v.abs()));
    println!(
        "last 3 s: EE within {:.2} mm of its end, base speed max {base_speed:.4} m/s",
        spread * 1e3
    );
    assert!(spread < 0.005, "EE moves {spread} m in the last 3 s");
    assert!(
        base_speed < 0.03,
        "base at {base_speed} m/s in the last 3 s"
    );
}

/// Bad arguments are named and nothing is started.
#[test]
fn tita_run_rejects_bad_arguments() {
    for (args, needle) in [
        (vec!["run", "reach", "--target", "1,2"], "3 comma-separated"),
        (
            vec!["run", "reach", "--target", "1,x,2"],
            "not a finite number",
        ),
        (
            vec!["run", "reach", "--duration", "0"],
            "--duration must be a positive",
        ),
        (
            vec!["run", "reach", "--duration", "-1"],
            "--duration must be a positive",
        ),
        (
            vec!["run", "stand", "--target", "1,1,1"],
            "reach scenario only",
        ),
        (vec!["run", "reach", "--domain", "bad/name"], "domain"),
        (vec!["run", "orbit"], "invalid value"),
        (
            vec!["run", "reach", "--orientation", "0,3.1416,0"],
            "planner.problem = \"whole-arm\"",
        ),
        (
            vec!["run", "reach", "--orientation", "0,3.1416"],
            "3 comma-separated angles",
        ),
        (
            vec![
                "run",
                "reach",
                "--orientation",
                "0,3.1416,0",
                "--orientation-mask",
                "xw",
            ],
            "--orientation-mask \"xw\"",
        ),
        (
            vec!["run", "reach", "--orientation-mask", "point"],
            "--orientation-mask needs --orientation",
        ),
    ] {
        let out = Command::new(tita())
            .args(&args)
            .output()
            .expect("tita runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} must fail");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// A bad configuration is refused by name before anything starts: `tita run` launches no
/// service, and `sim-svc` started on its own exits at once (`planner-svc`: its own test in
/// `planner_service.rs`). The checks against the URDF count too.
#[test]
fn a_bad_config_is_refused_by_name_before_anything_starts() {
    let dir = scratch("badcfg");
    let sim_bin = tests::workspace_binary("sim-svc", "sim-svc");
    for (i, (text, key)) in [
        // The cases: the physics diverged; the planner aborted in its first cycle.
        ("[timing]\ndt_s = 0.1\n", "timing.dt_s"),
        (
            "[planner.reference]\nee_correction_max_m = -0.01\n",
            "planner.reference.ee_correction_max_m",
        ),
        (
            "[sim]\npitch_bandwidth_hz = 200.0\n",
            "sim.pitch_bandwidth_hz",
        ),
        // Outside joint2's range in the URDF.
        (
            "[robot]\narm_home_rad = [0.0, -0.5, -1.2]\n",
            "robot.arm_home_rad",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let file = dir.join(format!("bad{i}.toml"));
        std::fs::write(&file, text).expect("write config");
        let out_dir = dir.join(format!("run{i}"));
        let domain = format!("e2e{}-badcfg{i}", std::process::id());
        let out = Command::new(tita())
            .args(["run", "reach", "--duration", "1", "--domain", &domain])
            .arg("--config")
            .arg(&file)
            .arg("--out")
            .arg(&out_dir)
            .output()
            .expect("tita runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "tita accepted {text:?}");
        assert!(err.contains(key), "tita, {text:?}: {err}");
        assert!(
            !out_dir.join("planner-svc.log").exists() && !out_dir.join("sim-svc.log").exists(),
            "tita started a service with {text:?}"
        );
        let out = Command::new(&sim_bin)
            .args(["--domain", &domain])
            .arg("--config")
            .arg(&file)
            .stdin(std::process::Stdio::null())
            .output()
            .expect("sim-svc runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "sim-svc accepted {text:?}");
        assert!(err.contains(key), "sim-svc, {text:?}: {err}");
    }
}

/// A service started through the launch session of `tita` (its guard stops and reaps it).
fn launch(name: &str, bin: &Path, args: &[&str], log: &Path) -> ServiceProcess {
    let args: Vec<String> = args.iter().map(|a| (*a).to_owned()).collect();
    ServiceProcess::start(name, bin, &args, log).expect("service starts")
}

/// The planner is SIGKILLed in the middle of a reach: the simulator's watchdog holds the robot
/// upright and stops it. A new planner then resumes from the current state: its first commands
/// continue from where the robot is, without a jump, and the watchdog releases.
#[test]
fn planner_killed_then_restarted() {
    let domain = format!("e2e{}-kill", std::process::id());
    let dir = scratch("kill");
    let planner_bin = tests::workspace_binary("planner-svc", "planner-svc");
    let sim_bin = tests::workspace_binary("sim-svc", "sim-svc");
    let me = Domain::open(&domain, "e2e-observer").expect("domain");
    let mut states = me.recorder::<RobotState>().expect("states");
    let mut commands = me.recorder::<WholeBodyCommand>().expect("commands");
    let mut tasks: Outbox<Task> = me.outbox().expect("tasks");

    let _sim = launch(
        "sim-svc",
        &sim_bin,
        &[
            "--domain",
            &domain,
            "--pace",
            "lockstep",
            "--command-timeout-ms",
            "50",
        ],
        &dir.join("sim.log"),
    );
    // The simulator publishes the state awaiting its first command once; the planner comes up
    // after it and must still be handed that state.
    let mut last_state = None;
    let t0 = Instant::now();
    while last_state.is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "simulator publishes no state"
        );
        states.drain(|s| last_state = Some(s)).expect("drain");
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut planner = launch(
        "planner-svc",
        &planner_bin,
        &["--domain", &domain],
        &dir.join("planner1.log"),
    );

    // Wait until the planner answers, then send a reach.
    let mut answered = false;
    while !answered {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "planner not answering"
        );
        states.drain(|s| last_state = Some(s)).expect("drain");
        commands.drain(|_| answered = true).expect("drain");
        std::thread::sleep(Duration::from_millis(5));
    }
    let start = last_state.expect("a state");
    tasks
        .send(&Task {
            task_id: 7,
            target_m: planner_svc::reach::paper_reach_target(start.tcp_position_m),
            kind: TaskKind::Reach as u32,
            mode: TaskMode::Auto as u32,
            ..Task::default()
        })
        .expect("task");

    // Let the reach run for 2 s of simulated time, until the base is moving.
    let mut latest = start;
    while latest.time_s < start.time_s + 2.0 {
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "reach not progressing"
        );
        states.drain(|s| latest = s).expect("drain");
        commands.drain(|_| {}).expect("drain");
        std::thread::sleep(Duration::from_millis(2));
    }
    let speed = |s: &RobotState| {
        let (sin, cos) = s.torso_rpy_rad[2].sin_cos();
        cos * s.torso_velocity_mps[0] + sin * s.torso_velocity_mps[1]
    };
    assert!(
        speed(&latest) > 0.1,
        "moving before the kill: {}",
        speed(&latest)
    );

    planner.kill().expect("planner killed");
    let killed_at = latest.time_s;
    // Watch the robot alone for 3 s of simulated time.
    let mut held = false;
    let mut max_tilt: f64 = 0.0;
    let mut fell = false;
    while latest.time_s < killed_at + 3.0 {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "simulation stalled after the kill"
        );
        states
            .drain(|s| {
                held |= s.flags & robot_flags::WATCHDOG_HOLD != 0;
                fell |= s.flags & robot_flags::FALLEN != 0;
                max_tilt = max_tilt
                    .max(s.torso_rpy_rad[0].abs())
                    .max(s.torso_rpy_rad[1].abs());
                latest = s;
            })
            .expect("drain");
        // Commands the first planner sent before it died.
        commands.drain(|_| {}).expect("drain");
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(held, "watchdog hold engaged");
    assert!(!fell, "robot stayed up");
    assert!(max_tilt < 0.05, "tilt {max_tilt}");
    assert!(speed(&latest).abs() < 0.05, "stopped: {}", speed(&latest));
    assert!(latest.watchdog_trips >= 1);

    // Restart: the new planner cleans the dead one's resources and continues from the robot.
    let _planner2 = launch(
        "planner-svc",
        &planner_bin,
        &["--domain", &domain],
        &dir.join("planner2.log"),
    );
    let restart_seq = latest.header.seq;
    let mut first: Option<WholeBodyCommand> = None;
    let mut state_at_first: Option<RobotState> = None;
    let t1 = Instant::now();
    while first.is_none() {
        assert!(
            t1.elapsed() < Duration::from_secs(20),
            "restarted planner not answering"
        );
        states.drain(|s| latest = s).expect("drain");
        commands
            .drain(|c| {
                if first.is_none() && c.answers_state_seq >= restart_seq {
                    first = Some(c);
                    state_at_first = Some(latest);
                }
            })
            .expect("drain");
        std::thread::sleep(Duration::from_millis(2));
    }
    let (cmd, st) = (first.expect("command"), state_at_first.expect("state"));
    assert!(
        (cmd.forward_speed_mps - speed(&st)).abs() < 0.05,
        "speed jump: commanded {} measured {} (state {} answered {})",
        cmd.forward_speed_mps,
        speed(&st),
        st.header.seq,
        cmd.answers_state_seq
    );
    for j in 0..3 {
        assert!(
            (cmd.arm_q_rad[j] - st.arm_q_rad[j]).abs() < 0.02,
            "J{} jump: {} vs {}",
            j + 1,
            cmd.arm_q_rad[j],
            st.arm_q_rad[j]
        );
    }
    // The hold releases once commands flow again.
    let mut released = false;
    let t2 = Instant::now();
    while !released && t2.elapsed() < Duration::from_secs(20) {
        states
            .drain(|s| released |= s.flags & robot_flags::WATCHDOG_HOLD == 0)
            .expect("drain");
        commands.drain(|_| {}).expect("drain");
        std::thread::sleep(Duration::from_millis(2));
    }
    assert!(released, "watchdog released after the restart");
}
