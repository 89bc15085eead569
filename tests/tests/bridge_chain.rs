//! The real-robot chain on this machine: planner-svc → iceoryx2 → robot-bridge → DDS
//! (LocomotionCmd) + CAN frames over UDP → robot-emulator (the Rapier robot behind the robot's
//! own interfaces) → back. Every process is the real binary; DDS runs inside a network
//! namespace of the test's own with only `lo`, so no packet leaves the loopback interface
//! (root and iproute2 needed; CI runs as root).
//!
//! * the paper's reach through the bridge meets the paper's numbers;
//! * the emulated arm reports a joint over its limit: the bridge raises the fault, stops the
//!   base, the run's verdict names it;
//! * the emulated base stops publishing odometry: stale feedback, zero twist;
//! * the bridge is killed: the robot stops by its own silence rule and the planner reports a
//!   silent robot side; a restarted bridge carries on without a jump.
//!
//! The runs are real time (three processes and their DDS threads on a small machine): they run
//! one at a time.

use std::io::Read;
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use serde_json::Value;
use shared_types::msg::{robot_flags, RobotState, Task, TaskKind};
use tests::{num, run_columns, scratch, tita_run_in, workspace_binary, LiveRun, NetNs};
use tita_ipc::{Domain, Role};

/// One real-time chain at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn emulator_report(v: &Value) -> &Value {
    let e = &v["robot_side"]["emulator"];
    assert!(e.is_object(), "no emulator report: {}", v["robot_side"]);
    e
}

#[test]
fn the_papers_reach_through_the_bridge_meets_the_papers_numbers() {
    let _one = serial();
    let Some(ns) = NetNs::create("chain-reach") else {
        return;
    };
    let run = tita_run_in(Some(&ns), "chain-reach", &["reach", "--robot", "bridge"]);
    assert!(run.success, "{}\n{}", run.stdout, run.stderr);
    let v = &run.result;
    assert_eq!(v["robot_side"]["kind"], "bridge");
    assert_eq!(v["pace"], "realtime");
    assert_eq!(v["fell"], false);
    // The paper's numbers: steady EE error within ±1 mm in x and z, torso forward-speed error
    // within ±0.05 m/s, attitude below 0.0025 rad, nothing rejected.
    for k in [0, 2] {
        let e = v["ee"]["steady_error_max_m"][k].as_f64().expect("number");
        assert!(e <= 1e-3, "steady error [{k}] {e} m");
    }
    let speed = num(v, &["torso", "velocity_error_max_mps"]);
    assert!(speed <= 0.05, "speed error {speed} m/s");
    for key in ["pitch_max_rad", "roll_max_rad"] {
        let a = num(v, &["torso", key]);
        assert!(a < 0.0025, "{key} {a}");
    }
    assert_eq!(num(v, &["robot", "commands_rejected"]), 0.0);
    for key in [
        "arm_fault_cycles",
        "base_fault_cycles",
        "stale_feedback_cycles",
    ] {
        assert_eq!(num(v, &["faults", key]), 0.0, "{key}");
    }
    // The commands reached the robot through its own interfaces.
    let e = emulator_report(v);
    assert!(num(e, &["locomotion_cmds_received"]) > 500.0, "{e}");
    assert!(num(e, &["arm_targets_received"]) > 2000.0, "{e}");
    assert_eq!(num(e, &["arm_targets_over_limit"]), 0.0);
    assert_eq!(num(e, &["can_send_failures"]), 0.0);
    assert!(e["fell_at_s"].is_null());
    // The rehearsal was of an imperfect robot (`[emulator]`): frames and samples were lost,
    // the odometry drifted; the run's figures above hold through them. The EE's true end (the
    // emulator's ground truth) is off its goal by about the odometry's drift (0.5 % of the
    // 1.44 m drive: 7.2 mm measured), which the report states.
    let imp = &e["imperfections"];
    assert!(num(imp, &["can_frames_lost"]) > 0.0, "{imp}");
    assert!(num(e, &["dds_samples_lost"]) > 0.0, "{e}");
    let drift = num(imp, &["odometry_error_m"]);
    assert!((0.002..0.02).contains(&drift), "odometry drift {drift} m");
    assert!(
        run.stdout.contains("emulated robot: odometry off by"),
        "{}",
        run.stdout
    );
    // Nothing but the robot's traffic on its interfaces.
    let bad = &v["robot_side"]["bridge"]["bad_traffic"];
    assert!(bad.is_object(), "{}", v["robot_side"]["bridge"]);
    for (k, n) in bad.as_object().expect("counts") {
        assert_eq!(n.as_u64(), Some(0), "{k}: {bad}");
    }
    // The torso drove the paper's distance (the EE is at x = 2.0 from about 0.56).
    let travel = num(v, &["torso", "travel_m"]);
    assert!((1.3..1.6).contains(&travel), "travel {travel} m");
}

/// A scenario's grips through the real robot's interfaces: the planner's gripper target goes
/// to the arm as 0x159, the emulated arm drives the simulated fingers and answers 0x2A8, and
/// the bridge's state settles each grip on the opening it reports.
#[test]
fn grips_through_the_bridge_open_and_close_the_emulated_gripper() {
    let _one = serial();
    let Some(ns) = NetNs::create("chain-grip") else {
        return;
    };
    let file = tests::grip_scenario("chain-grip-file", 0.01);
    let run = tita_run_in(
        Some(&ns),
        "chain-grip",
        &["scenario", &file.display().to_string(), "--robot", "bridge"],
    );
    assert!(run.success, "{}\n{}", run.stdout, run.stderr);
    let v = &run.result;
    assert_eq!(v["verdict"], "pass");
    let steps = v["steps"].as_array().expect("steps");
    for s in steps {
        assert_eq!(s["verdict"], "pass", "{s}");
    }
    // 50 mm and 40 mm of opening at 0.2 m/s: 0.25 s and 0.2 s on the simulated fingers, plus
    // the chain's latency (the 200 Hz command and feedback frames, the MOVE J arm).
    for (k, nominal_s) in [(0, 0.25), (2, 0.2)] {
        let took = num(&steps[k], &["settled_s"]) - num(&steps[k], &["start_s"]);
        println!(
            "grip step {} through the bridge: settled {took:.3} s after it started",
            k + 1
        );
        assert!(
            took >= nominal_s - 0.02 && took <= nominal_s + 0.25,
            "{took}: {}",
            steps[k]
        );
    }
    // Two gripper commands on the bus (one per grip; a lossy bus may drop a frame and the
    // next change resends: at least the last one arrived).
    let e = emulator_report(v);
    let g = num(e, &["gripper_commands_received"]);
    assert!((1.0..=2.0).contains(&g), "{e}");
    let cols = run_columns(v);
    let last = cols["gripper_width_m"].last().copied().unwrap_or(f64::NAN);
    println!("the emulated gripper ended at {:.3} mm (0x2A8)", last * 1e3);
    assert!((last - 0.01).abs() <= 1e-3, "{last}");
}

/// The same grasp through the real robot's interfaces: the emulated arm's fingers close on the
/// simulated post, 0x2A8 reports them stopped at the effort, and the bridge tells the stall
/// (`bridge.arm.gripper_stall_*`: the PiPER reports none), so the grip settles as grasped.
#[test]
fn a_grasp_through_the_bridge_is_told_from_the_gripper_feedback() {
    let _one = serial();
    let Some(ns) = NetNs::create("chain-grasp") else {
        return;
    };
    // Held on the post, the tool is pulled off its orientation: after the grasp the planner's
    // base reference creeps forward (up to 0.09 m/s planned, 0 measured: the post holds the
    // gripper) and the emulated arm's stiff MOVE J passes the pull on to the wrist, 11-13 mrad
    // over the last 2 s (measured; 0.68 mrad on the simulator's servos, the same 11 mrad with
    // exact odometry). This run's verdict allows 30 mrad; the 1 mm of the position stands.
    let (config, file) = tests::grasp_scene(
        "chain-grasp-scene",
        "[verdict]\nsteady_orientation_error_max_rad = 0.03\n",
    );
    let run = tita_run_in(
        Some(&ns),
        "chain-grasp",
        &[
            "scenario",
            &file.display().to_string(),
            "--config",
            &config,
            "--robot",
            "bridge",
        ],
    );
    tests::assert_grasped(&run, "the emulated gripper (0x2A8)");
}

/// The whole arm through the real robot's interfaces: J4..J6 go to the arm with J1..J3 (0x156,
/// 0x157), and the tool turns to point down through the emulated arm's MOVE J.
#[test]
fn a_tool_down_reach_of_the_whole_arm_through_the_bridge() {
    let _one = serial();
    let Some(ns) = NetNs::create("chain-tool-down") else {
        return;
    };
    let config = tests::whole_arm_config();
    let mut args = vec!["reach", "--robot", "bridge", "--config", &config];
    args.extend(tests::TOOL_DOWN_REACH);
    args.push("8");
    let run = tita_run_in(Some(&ns), "chain-tool-down", &args);
    let v = &run.result;
    let o = &v["ee"]["orientation"];
    let rad = |key: &str| o[key].as_f64().unwrap_or(f64::NAN);
    let steady = tests::vec3(v, &["ee", "steady_error_max_m"]);
    println!(
        "tool down through the bridge: steady {:?} mm, {:.4} mrad; tracking {:.3} mm, {:.3} mrad",
        steady.map(|e| e * 1e3),
        rad("steady_error_max_rad") * 1e3,
        num(v, &["ee", "tracking_error_max_m"]) * 1e3,
        rad("tracking_error_max_rad") * 1e3
    );
    assert!(run.success, "{}\n{}", run.stdout, run.stderr);
    assert_eq!(v["verdict"], "pass");
    // The run's verdict holds the tool within verdict.steady_orientation_error_max_rad
    // (5 mrad). Measured through the emulated robot (its MOVE J smoother, lossy bus, drifting
    // odometry): steady 0.18 / 0.08 / 0.27 mm and 0.82 mrad, tracking 15.4 mm and 49.3 mrad
    // (the simulator directly: 0.98 mm, 1.24 mrad). Regression bounds at about 3x the steady
    // figures.
    assert!(rad("steady_error_max_rad") <= 2.5e-3, "{o}");
    assert!(steady.iter().all(|e| *e <= 1e-3), "steady {steady:?}");
    assert_eq!(num(v, &["robot", "commands_rejected"]), 0.0);
    let e = emulator_report(v);
    assert_eq!(num(e, &["arm_targets_over_limit"]), 0.0);
}

/// The run's time of its first faulted cycle, checked against the injection's time (on the
/// robot's clock, which starts before the run's first cycle).
fn first_fault_s(v: &Value, injected_at_s: f64) -> f64 {
    let t = num(v, &["faults", "first_fault_s"]);
    assert!(
        t > 0.5 && t <= injected_at_s + 0.5,
        "first fault at {t} s, injected at {injected_at_s} s on the robot's clock"
    );
    t
}

/// How far the measured EE moved in x-y from `from_s` after the run's first cycle to its end, m.
fn moved_after(v: &Value, from_s: f64) -> f64 {
    let c = run_columns(v);
    let t0 = c["time_s"][0];
    let (x, y) = (&c["ee_x"], &c["ee_y"]);
    let i = c["time_s"]
        .iter()
        .position(|t| t - t0 >= from_s)
        .expect("the run goes on after the fault");
    let last = x.len() - 1;
    (x[last] - x[i]).hypot(y[last] - y[i])
}

/// A 5 s reach through the bridge with the fault `inject` (at 2.5 s on the robot's clock):
/// the run must fail naming `problem`, with more than a second of cycles flagged `cycles_key`;
/// by the robot's own account (the emulator's ground truth) the base was sent zero twist and
/// stopped, and did not fall. Returns the result and the first fault's time in the run
/// (`None`: skipped, see `tests::SKIP_UNAVAILABLE`).
fn faulted_run(name: &str, inject: &str, problem: &str, cycles_key: &str) -> Option<(Value, f64)> {
    let _one = serial();
    let ns = NetNs::create(name)?;
    let run = tita_run_in(
        Some(&ns),
        name,
        &[
            "reach",
            "--robot",
            "bridge",
            "--duration",
            "5",
            "--inject",
            inject,
        ],
    );
    let v = run.result;
    assert!(!run.success, "a faulted run must fail:\n{}", run.stdout);
    assert_eq!(v["verdict"], "fail");
    let problems = v["problems"].to_string();
    assert!(problems.contains(problem), "{problems}");
    // A stream is stale once older than its limit (0.1 s), after the injection.
    let t = first_fault_s(&v, 2.5 + 0.1);
    assert!(num(&v, &["faults", cycles_key]) > 1000.0, "{}", v["faults"]);
    // The bridge's own account: it held the base and froze the arm from the fault on.
    assert!(
        num(&v, &["faults", "safety_stop_periods"]) > 1000.0,
        "{}",
        v["faults"]
    );
    let e = emulator_report(&v);
    let cmd = &e["last_locomotion_cmd"];
    assert_eq!(cmd[0].as_f64(), Some(0.0), "{e}");
    assert_eq!(cmd[1].as_f64(), Some(0.0), "{e}");
    let speed = num(e, &["final_forward_speed_mps"]);
    assert!(speed.abs() < 0.02, "the robot still rolls at {speed} m/s");
    assert!(e["fell_at_s"].is_null());
    Some((v, t))
}

#[test]
fn an_arm_over_its_limit_stops_the_base_and_fails_the_run() {
    let Some((v, t)) = faulted_run(
        "chain-arm",
        "arm-over-limit:J2@2.5",
        "arm fault",
        "arm_fault_cycles",
    ) else {
        return;
    };
    // Driving at about 0.5 m/s when the fault came; then the base got zero twist and the arm
    // froze: the EE stands still (a second on, it has not moved more than 2 cm).
    let moved = moved_after(&v, t + 1.0);
    assert!(moved < 0.02, "the EE moved {moved} m after the fault");
}

#[test]
fn stale_odometry_stops_the_base_with_zero_twist() {
    faulted_run(
        "chain-odom",
        "odometry-silence@2.5",
        "stale feedback",
        "stale_feedback_cycles",
    );
}

/// An injection set beyond the run's end never fires: the run fails naming it (it passed with
/// `injected: []` before).
#[test]
fn an_injection_that_never_fired_fails_the_run() {
    let _one = serial();
    let Some(ns) = NetNs::create("chain-unfired") else {
        return;
    };
    let run = tita_run_in(
        Some(&ns),
        "chain-unfired",
        &[
            "stand",
            "--robot",
            "bridge",
            "--duration",
            "2",
            "--inject",
            "arm-over-limit@1e9",
        ],
    );
    assert!(!run.success, "{}", run.stdout);
    assert_eq!(run.result["verdict"], "fail");
    let problems = run.result["problems"].to_string();
    assert!(
        problems.contains("injection arm-over-limit") && problems.contains("never fired"),
        "{problems}"
    );
}

/// A reach through the bridge with `service` killed (SIGKILL) 3 s in: `tita` exits 1 and its
/// report says `fail`. Returns the report (`None`: skipped, see `tests::SKIP_UNAVAILABLE`).
fn killed_mid_run(name: &str, service: &str) -> Option<Value> {
    let _one = serial();
    let ns = NetNs::create(name)?;
    let dir = scratch(name);
    let run = LiveRun::start_in(
        Some(&ns),
        &dir,
        &format!("e2e{}-{name}", std::process::id()),
        &["reach", "--robot", "bridge", "--duration", "8"],
    );
    std::thread::sleep(Duration::from_secs(3));
    LiveRun::signal(run.pid_of(service), libc::SIGKILL);
    let (status, _, _) = run.finish();
    assert_eq!(status.code(), Some(1));
    let v = tests::result_json(&dir);
    assert_eq!(v["verdict"], "fail");
    Some(v)
}

/// Whether a `problems` or `failures` entry of `v[key]` starts with `prefix` and contains
/// `also`.
fn names(v: &Value, key: &str, prefix: &str, also: &str) -> bool {
    v[key]
        .as_array()
        .expect("a list")
        .iter()
        .filter_map(Value::as_str)
        .any(|p| p.starts_with(prefix) && p.contains(also))
}

/// `robot-bridge` killed (SIGKILL) 3 s into a `tita run` through it: the report is written and
/// names the death; the emulated robot outlives its bridge and its base stops by its own
/// silence rule (before, `tita` stopped the emulator 4 ms after the bridge died, wrote no
/// report, and the base was still rolling at 0.31 m/s).
#[test]
fn a_bridge_killed_mid_run_leaves_a_report_and_the_base_stops_on_its_own() {
    let Some(v) = killed_mid_run("chain-bridge-killed", "robot-bridge") else {
        return;
    };
    assert!(
        names(&v, "problems", "robot-bridge died at", "signal: 9"),
        "{}",
        v["problems"]
    );
    assert!(
        names(
            &v,
            "problems",
            "after robot-bridge died the base stopped",
            ""
        ),
        "{}",
        v["problems"]
    );
    let e = emulator_report(&v);
    assert!(num(e, &["base_silence_stops"]) >= 1.0, "{e}");
    let speed = num(e, &["final_forward_speed_mps"]);
    assert!(speed.abs() < 0.05, "the base still rolls at {speed} m/s");
    assert!(e["fell_at_s"].is_null(), "{e}");
}

/// The emulated robot killed (SIGKILL) 3 s into a `tita run` through the bridge: the report is
/// written and names the robot's death, its signal and the time.
#[test]
fn a_robot_killed_mid_run_leaves_a_report_that_names_it() {
    let Some(v) = killed_mid_run("chain-robot-killed", "robot-emulator") else {
        return;
    };
    assert!(
        names(&v, "failures", "robot-emulator died at", "signal: 9"),
        "{}",
        v["failures"]
    );
}

/// A second of junk on the arm's link (5 000 datagrams: random bytes, cut headers, DLCs of
/// 9-255, foreign identifiers, commands to the arm) 2.5 s into a reach: the bridge counts each
/// kind apart from the arm's feedback, the run fails naming the bad traffic, and nothing else
/// goes wrong (before, the junk was invisible and the verdict passed).
#[test]
fn garbage_on_the_arms_bus_is_counted_and_fails_the_run() {
    let _one = serial();
    let Some(ns) = NetNs::create("chain-garbage") else {
        return;
    };
    let run = tita_run_in(
        Some(&ns),
        "chain-garbage",
        &[
            "reach",
            "--robot",
            "bridge",
            "--duration",
            "5",
            "--inject",
            "can-garbage@2.5",
        ],
    );
    let v = &run.result;
    assert!(!run.success, "{}", run.stdout);
    assert_eq!(v["verdict"], "fail");
    let failures: Vec<String> = serde_json::from_value(v["failures"].clone()).expect("failures");
    assert!(
        failures.len() == 1 && failures[0].starts_with("bad traffic on the robot's interfaces"),
        "{failures:?}"
    );
    let sent = num(emulator_report(v), &["can_garbage_sent"]);
    assert!(
        (4500.0..=5500.0).contains(&sent),
        "{sent} junk datagrams sent"
    );
    let bad = &v["robot_side"]["bridge"]["bad_traffic"];
    let n = |k: &str| num(bad, &[k]);
    // Three kinds of five are malformed, one an unknown identifier, one out of place; the
    // loopback may drop a few under the burst.
    assert!(n("can_malformed") >= 0.8 * 0.6 * sent, "{bad}");
    assert!(n("can_unknown_id") >= 0.8 * 0.2 * sent, "{bad}");
    assert!(n("can_out_of_place") >= 0.8 * 0.2 * sent, "{bad}");
    assert_eq!(n("dds_rejected"), 0.0, "{bad}");
    // The arm's feedback still counts as traffic, at its rate (2240 frames/s), and the arm
    // was not disturbed: no fault, tracking within the paper's run's bound.
    let feedback = num(&v["robot_side"]["bridge"], &["can_feedback_frames"]);
    let elapsed = num(&v["robot_side"]["bridge"], &["elapsed_s"]);
    assert!(
        feedback / elapsed > 1500.0,
        "{feedback} feedback frames in {elapsed} s"
    );
    assert_eq!(num(v, &["faults", "arm_fault_cycles"]), 0.0);
    let track = num(v, &["ee", "tracking_error_max_m"]);
    assert!(track < 0.015, "tracking {track} m");
}

const INNER_ENV: &str = "TITA_CHAIN_RESTART_INNER";

#[test]
fn a_killed_bridge_stops_the_robot_and_a_restarted_one_carries_on() {
    let _one = serial();
    let dir = scratch("chain-restart");
    let Some(ns) = NetNs::create("chain-restart") else {
        return;
    };
    // Built outside the namespace (cargo may need the registry).
    for (p, b) in [
        ("planner-svc", "planner-svc"),
        ("robot-bridge", "robot-bridge"),
        ("robot-emulator", "robot-emulator"),
    ] {
        workspace_binary(p, b);
    }
    ns.run_ignored_test("restart_inside_the_namespace", (INNER_ENV, &dir));
}

/// A child process that is killed when the test ends, however it ends.
struct Proc {
    child: Child,
    log: PathBuf,
}

impl Proc {
    fn start(bin: &Path, args: &[String], log: &Path) -> Self {
        let out = std::fs::File::create(log).expect("log file");
        let child = Command::new(bin)
            .args(args)
            .stdout(out.try_clone().expect("log"))
            .stderr(out)
            .stdin(Stdio::null())
            .spawn()
            .expect("starts");
        Self {
            child,
            log: log.to_owned(),
        }
    }

    fn log(&self) -> String {
        let mut s = String::new();
        if let Ok(mut f) = std::fs::File::open(&self.log) {
            let _ = f.read_to_string(&mut s);
        }
        s
    }

    /// SIGTERM, then the exit status.
    fn terminate(&mut self) -> std::process::ExitStatus {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM);
        }
        let t0 = Instant::now();
        while t0.elapsed() < Duration::from_secs(10) {
            if let Some(s) = self.child.try_wait().expect("wait") {
                return s;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let _ = self.child.kill();
        self.child.wait().expect("wait")
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The states that come within `d`.
fn collect(states: &mut tita_ipc::Inbox<RobotState>, d: Duration, out: &mut Vec<RobotState>) {
    let t0 = Instant::now();
    while t0.elapsed() < d {
        states.drain(|s| out.push(s)).expect("states");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn wait_for<F: FnMut() -> bool>(what: &str, limit: Duration, mut f: F) {
    let t0 = Instant::now();
    while !f() {
        assert!(t0.elapsed() < limit, "{what} within {limit:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Run by `a_killed_bridge_stops_the_robot_and_a_restarted_one_carries_on` in its namespace.
#[test]
#[ignore = "runs inside the network namespace of a_killed_bridge_stops_the_robot_and_a_restarted_one_carries_on"]
fn restart_inside_the_namespace() {
    let Some(dir) = tests::inside_namespace(
        INNER_ENV,
        "a_killed_bridge_stops_the_robot_and_a_restarted_one_carries_on",
    ) else {
        return;
    };
    let pid = std::process::id();
    let domain = format!("chain-restart-{pid}");
    let namespace = format!("restart_{pid}");
    let port = || {
        UdpSocket::bind("127.0.0.1:0")
            .and_then(|s| s.local_addr())
            .expect("a free port")
            .port()
    };
    let (b, e) = (
        format!("127.0.0.1:{}", port()),
        format!("127.0.0.1:{}", port()),
    );
    let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
    let report = dir.join("emulator.json");
    let planner_bin = workspace_binary("planner-svc", "planner-svc");
    let bridge_bin = workspace_binary("robot-bridge", "robot-bridge");
    let emulator_bin = workspace_binary("robot-emulator", "robot-emulator");

    let mut planner = Proc::start(
        &planner_bin,
        &s(&["--domain", &domain, "--state-timeout-ms", "100"]),
        &dir.join("planner.log"),
    );
    let mut emulator = Proc::start(
        &emulator_bin,
        &s(&[
            "--can-udp",
            &format!("{e},{b}"),
            "--namespace",
            &namespace,
            "--loopback-only",
            "--report",
            &report.display().to_string(),
        ]),
        &dir.join("emulator.log"),
    );
    let bridge_args = s(&[
        "--domain",
        &domain,
        "--can-udp",
        &format!("{b},{e}"),
        "--namespace",
        &namespace,
        "--loopback-only",
    ]);
    let mut bridge = Proc::start(&bridge_bin, &bridge_args, &dir.join("bridge-1.log"));

    let me = Domain::open_as(&domain, Role::Launcher).expect("domain");
    let mut tasks = me.outbox::<Task>().expect("tasks");
    let mut states = me.recorder::<RobotState>().expect("states");
    let mut before = Vec::new();
    wait_for("the first state", Duration::from_secs(60), || {
        states.drain(|s| before.push(s)).expect("states");
        !before.is_empty()
    });
    // A reach 0.5 m ahead and 0.1 m down.
    let start = before[0].tcp_position_m;
    let target_m = [start[0] + 0.5, start[1], start[2] - 0.1];
    let task = Task {
        task_id: 7,
        target_m,
        kind: TaskKind::Reach as u32,
        ..Task::default()
    };
    wait_for(
        "the planner to take the task",
        Duration::from_secs(30),
        || {
            tasks.send(&task).expect("send");
            tasks.stats().last_recipients > 0
        },
    );
    collect(&mut states, Duration::from_millis(1500), &mut before);

    // The bridge dies as a crash would.
    bridge.child.kill().expect("kill");
    bridge.child.wait().expect("reaped");
    let killed = *before.last().expect("states");
    wait_for("the robot's silence rule", Duration::from_secs(10), || {
        emulator.log().contains("base: no command: stopped")
    });
    wait_for(
        "the planner's silence report",
        Duration::from_secs(10),
        || planner.log().contains("robot side silent"),
    );
    std::thread::sleep(Duration::from_millis(500));

    // A new bridge on the same robot; the run goes on.
    let mut bridge = Proc::start(&bridge_bin, &bridge_args, &dir.join("bridge-2.log"));
    let mut after = Vec::new();
    wait_for(
        "states from the new bridge",
        Duration::from_secs(60),
        || {
            states.drain(|s| after.push(s)).expect("states");
            !after.is_empty()
        },
    );
    collect(&mut states, Duration::from_secs(6), &mut after);
    wait_for(
        "the planner's resume report",
        Duration::from_secs(5),
        || planner.log().contains("robot states resumed"),
    );

    // Nothing jumped: the robot stopped where the silence left it, the first state of the
    // new bridge is there, and every command after the restart passed the continuity checks.
    let first = after[0];
    let gap = (0..2)
        .map(|k| (first.torso_position_m[k] - killed.torso_position_m[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(gap < 0.2, "torso {gap} m from where the bridge died");
    let last = *after.last().expect("states");
    assert_eq!(last.commands_rejected, 0, "{last:?}");
    assert_eq!(last.commands_discontinuous, 0, "{last:?}");
    assert!(last.commands_accepted > 3000, "{}", last.commands_accepted);
    for st in &after[after.len() / 2..] {
        assert_eq!(st.flags & robot_flags::FAULTS, 0, "{:#x}", st.flags);
    }
    // The reach carried on to its target.
    let err = (0..3)
        .map(|k| (last.tcp_position_m[k] - target_m[k]).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!(err < 2e-3, "EE {err} m from the target after the restart");

    assert!(bridge.terminate().success(), "{}", bridge.log());
    assert!(emulator.terminate().success(), "{}", emulator.log());
    assert!(planner.terminate().success(), "{}", planner.log());
    let r: Value =
        serde_json::from_str(&std::fs::read_to_string(&report).expect("report")).expect("json");
    assert!(num(&r, &["base_silence_stops"]) >= 1.0, "{r}");
    assert!(r["fell_at_s"].is_null(), "{r}");
}

#[test]
fn jitter_e2e_through_the_bridge_measures_the_chains_latencies() {
    let _one = serial();
    let Some(ns) = NetNs::create("chain-jitter") else {
        return;
    };
    let dir = scratch("chain-jitter");
    let json = dir.join("jitter.json");
    let out = Command::new("ip")
        .args(["netns", "exec", ns.name()])
        .arg(tests::tita())
        .args(["jitter", "e2e", "--robot", "bridge", "--duration", "3"])
        .arg("--log-dir")
        .arg(&dir)
        .arg("--json")
        .arg(&json)
        .output()
        .expect("tita runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    // Timing is judged by the tool's budget, not here: a failed verdict on a loaded machine
    // still writes the report.
    let v: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap_or_else(|e| {
        panic!(
            "no report ({e}):\n{stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    }))
    .expect("json");
    assert_eq!(v["robot"], "bridge");
    assert!(num(&v, &["cycles"]) > 2000.0, "{}", v["cycles"]);
    assert!(num(&v, &["e2e_us", "p50"]) > 0.0);
    // The bridge measured both hops: targets at 200 Hz, LocomotionCmd at 100 Hz, for about
    // 3 s of commands (and the start-up's few before the measurement).
    let b = &v["bridge"];
    assert!(num(b, &["command_to_frame_us", "count"]) > 400.0, "{b}");
    assert!(
        num(b, &["command_to_dds_publish_us", "count"]) > 200.0,
        "{b}"
    );
    for key in ["command_to_frame_us", "command_to_dds_publish_us"] {
        let p50 = num(b, &[key, "p50"]);
        let max = num(b, &[key, "max"]);
        assert!(p50 > 0.0 && p50 <= max, "{key}: {b}");
    }
    // Every stream's age in the states, the odometry (100 Hz) the oldest at the median.
    let ages = &v["feedback_age_us"];
    for key in ["arm_joints", "base_joints", "imu", "odometry"] {
        assert!(num(ages, &[key, "p50"]) >= 0.0, "{key}: {ages}");
    }
    assert!(
        num(ages, &["odometry", "p50"]) > num(ages, &["imu", "p50"]),
        "{ages}"
    );
}

#[test]
fn bad_options_of_the_chain_are_refused_before_anything_starts() {
    let tita = tests::tita();
    let emulator = workspace_binary("robot-emulator", "robot-emulator");
    // Torso heights up to 0.45 m: body heights up to 0.3575 m, the TITA takes at most 0.3 m.
    let wide = std::env::temp_dir().join(format!("bridge-chain-wide-{}.toml", std::process::id()));
    std::fs::write(&wide, "[robot]\nheight_range_m = [0.25, 0.45]\n").expect("write");
    let wide = wide.to_string_lossy().into_owned();
    for (bin, args, want) in [
        (
            &tita,
            vec!["run", "--robot", "bridge", "--pace", "lockstep"],
            "--pace lockstep is not possible with --robot bridge",
        ),
        (
            &tita,
            vec!["run", "--inject", "imu-silence@1"],
            "--inject needs --robot bridge",
        ),
        (
            &tita,
            vec!["run", "--robot", "bridge", "--inject", "wheel-off@1"],
            "unknown fault",
        ),
        (
            &tita,
            vec!["--config", &wide, "run", "--robot", "bridge"],
            "bridge.base.body_height_range_m",
        ),
        (&emulator, vec!["--can-udp", "127.0.0.1:1"], "LOCAL,PEER"),
        (
            &emulator,
            vec![
                "--can-udp",
                "127.0.0.1:0,127.0.0.1:9",
                "--inject",
                "arm-over-limit:J9@1",
            ],
            "unknown fault",
        ),
    ] {
        let out = Command::new(bin).args(&args).output().expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} was accepted");
        assert!(err.contains(want), "{args:?}: {err}");
        let said = format!("{err}{}", String::from_utf8_lossy(&out.stdout));
        assert!(!said.contains("(pid "), "{args:?} started services: {said}");
    }
    let _ = std::fs::remove_file(&wide);
}
