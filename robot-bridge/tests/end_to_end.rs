//! The real `robot-bridge` binary end to end, without hardware: the arm's frames go to a
//! candump log (`--dry-run`, answered by the emulated arm inside the bridge), the base is the
//! project's emulated TITA base (`tita_ros::EmulatedBase`, real DDS) in this test, and this test
//! plays the planner over the stack's iceoryx2 services.
//!
//! Measured: the frames in the log decode to the commanded joint targets; the base receives the
//! commanded LocomotionCmd; RobotState comes at the control rate with the feedback's ages; a
//! base stream that falls silent is flagged as stale and the base gets zero twist.
//!
//! DDS traffic never leaves the loopback interface: the outer test creates a network namespace
//! with only `lo` up and runs the inner test inside it (root and iproute2 needed; CI runs as
//! root), and both DDS participants are restricted to 127.0.0.1.

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use piper_can::codec::{self, Message, MotorSelect};
use piper_can::transport::candump;
use shared_types::config::Config;
use shared_types::msg::{feedback_stream, robot_flags, RobotState, WholeBodyCommand};
use tests::NetNs;
use tita_ipc::{Domain, Role, WaitOutcome};
use tita_ros::feedback::JointSample;
use tita_ros::{EmulatedBase, FsmMode, RobotFeedback, Stream};

const INNER_ENV: &str = "ROBOT_BRIDGE_E2E_INNER";
/// Bounds a failure only: discovery and start-up take a variable time.
const LIMIT: Duration = Duration::from_secs(120);

fn unique_nanos() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0)
}

#[test]
fn bridge_binary_end_to_end_in_a_private_network_namespace() {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "robot-bridge-e2e-{}-{}",
        std::process::id(),
        unique_nanos()
    ));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    let Some(ns) = NetNs::create("robot-bridge") else {
        return;
    };
    let links = Command::new("ip")
        .args(["-n", ns.name(), "-o", "link", "show"])
        .output()
        .expect("ip link");
    let links = String::from_utf8_lossy(&links.stdout);
    assert_eq!(
        links.lines().count(),
        1,
        "only lo in the namespace: {links}"
    );
    ns.run_ignored_test("bridge_binary_inside_the_namespace", (INNER_ENV, &dir));
    let _ = std::fs::remove_dir_all(&dir);
}

/// Stops the bridge when the test ends, however it ends.
struct BridgeProcess(Child);

impl BridgeProcess {
    fn terminate(&mut self) -> std::process::ExitStatus {
        // SAFETY: kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.0.id() as libc::pid_t, libc::SIGTERM);
        }
        let start = Instant::now();
        loop {
            if let Some(s) = self.0.try_wait().expect("wait") {
                return s;
            }
            assert!(
                start.elapsed() < LIMIT,
                "the bridge did not stop on SIGTERM"
            );
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for BridgeProcess {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

fn mdeg(rad: f64) -> i32 {
    codec::rad_to_millideg(rad).expect("representable")
}

/// Waits for the next state.
fn next_state(states: &mut tita_ipc::Inbox<RobotState>) -> RobotState {
    let start = Instant::now();
    loop {
        if let WaitOutcome::Received(s) = states.wait(Duration::from_millis(100)).expect("wait") {
            return s;
        }
        assert!(start.elapsed() < LIMIT, "no RobotState");
    }
}

/// Run by `bridge_binary_end_to_end_in_a_private_network_namespace` inside its namespace.
#[test]
#[ignore = "runs inside the network namespace of bridge_binary_end_to_end_in_a_private_network_namespace"]
fn bridge_binary_inside_the_namespace() {
    let Some(dir) = tests::inside_namespace(
        INNER_ENV,
        "bridge_binary_end_to_end_in_a_private_network_namespace",
    ) else {
        return;
    };
    let pid = std::process::id();
    let namespace = format!("e2e_{pid}");
    let ros_domain = 17u16;
    let domain = format!("bridge-e2e-{pid}");
    // Limits wide enough that a loaded machine never trips them by accident.
    let overlay = dir.join("overlay.toml");
    std::fs::write(
        &overlay,
        "[bridge.base]\nstartup_timeout_s = 120.0\nfeedback_stale_s = 0.5\n\
         [bridge.arm]\nfeedback_timeout_s = 0.5\n",
    )
    .expect("overlay");
    let cfg = Config::load(Some(&overlay)).expect("overlay is valid");
    let mut base_cfg = cfg.bridge.base.clone();
    base_cfg.namespace = namespace.clone();
    base_cfg.domain_id = ros_domain;
    base_cfg.loopback_only = true;

    // The emulated base, standing on the nominal legs (hip 0.8, knee -1.6).
    let mut feedback = RobotFeedback {
        joints: JointSample {
            position_rad: [0.0, 0.8, -1.6, 0.0, 0.0, 0.8, -1.6, 0.0],
            ..JointSample::default()
        },
        ..RobotFeedback::at_rest(FsmMode::new("transform_up").expect("mode"))
    };
    let mut base = EmulatedBase::start(
        &tita_ros::RobotSettings::from_config(&base_cfg).expect("robot settings"),
        feedback,
    )
    .expect("emulated base");

    let log = dir.join("arm.log");
    let stderr = std::fs::File::create(dir.join("bridge.stderr")).expect("stderr file");
    let mut bridge = BridgeProcess(
        Command::new(env!("CARGO_BIN_EXE_robot-bridge"))
            .args(["--domain", &domain, "--config"])
            .arg(&overlay)
            .arg("--dry-run")
            .arg(&log)
            .args(["--ros-domain-id", &ros_domain.to_string()])
            .args(["--namespace", &namespace, "--loopback-only", "--stats"])
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .expect("robot-bridge starts"),
    );

    let me = Domain::open_as(&domain, Role::Planner).expect("domain");
    let mut states = me.inbox::<RobotState>().expect("states");
    let mut commands = me.outbox::<WholeBodyCommand>().expect("commands");

    // The first state comes once the arm is enabled and the base is ready.
    let first = next_state(&mut states);
    assert_eq!(first.flags & robot_flags::FAULTS, 0, "{:#x}", first.flags);
    assert!(
        (first.torso_position_m[2] - 0.371).abs() < 1e-3,
        "torso height from the legs: {:?}",
        first.torso_position_m
    );
    let wheel_radius_m = tita_model::RobotModel::builtin()
        .expect("model")
        .wheel_radius_m;
    let height = first.torso_position_m[2] - wheel_radius_m;
    let [_, j2, j3, ..] = first.arm_q_rad;

    // Play the planner: answer every state for 1.5 s; J1 ramps 0 → 0.3 rad in 1 s, the forward
    // speed 0 → 0.2 m/s.
    let dt = cfg.timing.dt_s;
    let cmd = |k: u64, answers: u64| {
        let r = (k as f64 * dt).min(1.0);
        WholeBodyCommand {
            answers_state_seq: answers,
            forward_speed_mps: 0.2 * r,
            forward_accel_mps2: if r < 1.0 { 0.2 } else { 0.0 },
            body_height_m: height,
            arm_q_rad: [0.3 * r, j2, j3, 0.0, 0.0, 0.0],
            ..WholeBodyCommand::default()
        }
    };
    let mut seen = Vec::with_capacity(4000);
    let mut state = first;
    let mut k = 0u64;
    let began = Instant::now();
    while began.elapsed() < Duration::from_millis(1500) {
        k += 1;
        commands.send(&cmd(k, state.header.seq)).expect("send");
        state = next_state(&mut states);
        seen.push(state);
    }
    let fresh = seen.clone();

    // The base got LocomotionCmd with the commanded speed and height.
    let got = base.inbox().newest.expect("LocomotionCmd received").value;
    assert!((got.forward_speed_mps - 0.2).abs() < 1e-9, "{got:?}");
    assert!((got.body_height_m - height).abs() < 1e-9, "{got:?}");
    assert_eq!(got.fsm_mode.as_str(), "transform_up");

    // Odometry falls silent: flagged once older than 0.5 s, the base held.
    feedback.publishing[Stream::Odometry.index()] = false;
    base.set_feedback(feedback);
    let silent_at = Instant::now();
    let stale = loop {
        k += 1;
        commands.send(&cmd(k, state.header.seq)).expect("send");
        state = next_state(&mut states);
        if state.flags & robot_flags::FEEDBACK_STALE != 0 {
            break state;
        }
        assert!(silent_at.elapsed() < LIMIT, "stale odometry never flagged");
    };
    let held = loop {
        let c = base.inbox().newest.expect("commands").value;
        if c.forward_speed_mps == 0.0 {
            break c;
        }
        k += 1;
        commands.send(&cmd(k, state.header.seq)).expect("send");
        state = next_state(&mut states);
        assert!(silent_at.elapsed() < LIMIT, "the base was never stopped");
    };
    assert_eq!(held.yaw_rate_radps, 0.0);
    assert!((held.body_height_m - height).abs() < 1e-9);

    let status = bridge.terminate();
    let mut stdout = String::new();
    bridge
        .0
        .stdout
        .take()
        .expect("stdout")
        .read_to_string(&mut stdout)
        .expect("stdout");
    println!("{stdout}");
    assert!(status.success(), "bridge exit: {status}");

    // States: at the control rate (the median interval of their stamps), fresh feedback with
    // its ages, no fault while everything flowed, the commands accepted.
    let mut gaps: Vec<u64> = fresh
        .windows(2)
        .map(|w| w[1].header.stamp_ns - w[0].header.stamp_ns)
        .collect();
    gaps.sort_unstable();
    let median_ms = gaps[gaps.len() / 2] as f64 * 1e-6;
    assert!(
        (0.5..=2.0).contains(&median_ms),
        "median state interval {median_ms} ms, control period {} ms",
        dt * 1e3
    );
    for s in &fresh {
        assert_eq!(s.flags & robot_flags::FAULTS, 0, "{:#x}", s.flags);
        for (i, age) in s.feedback_age_s.iter().enumerate() {
            assert!(
                (0.0..=0.5).contains(age),
                "{} age {age}",
                feedback_stream::NAMES[i]
            );
        }
    }
    let last = fresh.last().expect("states");
    assert!(last.commands_accepted > 100, "{}", last.commands_accepted);
    assert_eq!(last.commands_rejected, 0);
    let odom_age = stale.feedback_age_s[feedback_stream::ODOMETRY];
    assert!(odom_age > 0.5, "{odom_age}");
    assert!(stale.feedback_age_s[feedback_stream::IMU] < 0.5);
    assert!(stdout.contains("compute per period"), "{stdout}");
    assert!(stdout.contains("frames/s"), "{stdout}");

    // The candump log: enable, motion mode, then targets that follow the commands.
    let text = std::fs::read_to_string(&log).expect("candump log");
    let mut enabled_at = None;
    let mut mode_at = None;
    let mut j1 = Vec::new();
    let mut cur = [i32::MIN; 6];
    let mut sets = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let e = candump::parse_line(line).expect("a candump line");
        assert_eq!(e.interface, "can0");
        match codec::decode(&e.frame).expect("a PiPER frame") {
            Message::MotorEnable(m) if m.enable && m.motors == MotorSelect::All => {
                enabled_at.get_or_insert(n);
            }
            Message::MotionMode(_) => {
                mode_at.get_or_insert(n);
            }
            Message::JointTarget(j) => {
                let i = j.pair.first_index();
                cur[i] = j.millideg[0];
                cur[i + 1] = j.millideg[1];
                if i == 0 {
                    j1.push(j.millideg[0]);
                }
                if i == 4 {
                    sets.push(cur);
                }
            }
            m => panic!("unexpected frame to the arm: {m:?}"),
        }
    }
    let (enabled_at, mode_at) = (enabled_at.expect("enable"), mode_at.expect("mode"));
    assert!(enabled_at < mode_at);
    assert!(sets.len() > 200, "{} target sets", sets.len());
    // J1 rose monotonically from the start to the last commanded 0.3 rad; J2, J3 where they
    // were commanded; J4..J6 at the configured hold (0).
    assert!(
        j1.windows(2).all(|w| w[0] <= w[1]),
        "J1 targets not monotone"
    );
    assert_eq!(*j1.last().expect("targets"), mdeg(0.3));
    for s in &sets {
        assert_eq!(&s[1..], &[mdeg(j2), mdeg(j3), 0, 0, 0]);
    }
}
