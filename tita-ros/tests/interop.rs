//! Interoperability with independent implementations:
//!
//! * `cdr_bytes_match_rosbags`: every message type, serialized here, is byte-for-byte what the
//!   `rosbags` CDR encoder writes for the same values, and decodes there to the same values.
//! * `cyclonedds_peer_in_a_private_network_namespace`: a Cyclone DDS participant (Python
//!   `cyclonedds`) plays the TITA base: it publishes JointState / Imu / Odometry / fsm mode and
//!   subscribes to the client's LocomotionCmd. Both sides are restricted to 127.0.0.1 and run
//!   inside a network namespace created for the test, with only `lo` up, so no DDS packet can
//!   leave the loopback interface. Needs root (CI runs as root) and iproute2.
//!
//! The oracles are installed from PyPI into a virtual environment by `scripts/oracle_venv.sh`;
//! a failed installation fails the test with the installer's message.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::json;
use shared_types::config::Config;
use tests::NetNs;
use tita_ros::attitude::quaternion_from_roll_pitch_yaw;
use tita_ros::msg::{
    to_cdr_le, Covariance6, Header, Imu, JointState, LocomotionCmd, Odometry, Point, Pose,
    PoseWithCovariance, Quaternion, StringMsg, Time, Twist, TwistWithCovariance, Vector3,
};
use tita_ros::{BaseClient, BaseCommand, BasePhase, Stream};

const INTEROP_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/interop");

/// The oracles' Python, installing them on first use (`None`: skipped, see
/// `tests::SKIP_UNAVAILABLE`).
fn oracle_python() -> Option<PathBuf> {
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("tita-ros-python");
    tests::oracle_python(&venv, &["cyclonedds==11.0.1", "rosbags==0.11.9"])
}

fn scratch_dir(tag: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "tita-ros-{tag}-{}-{}",
        std::process::id(),
        unique_nanos()
    ));
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

fn unix_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

fn unique_nanos() -> u128 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0)
}

fn header(sec: i32, frame: &str) -> Header {
    Header {
        stamp: Time {
            sec,
            nanosec: 123_456_789,
        },
        frame_id: frame.into(),
    }
}

fn sample_messages() -> Vec<(&'static str, Vec<u8>, serde_json::Value)> {
    let cmd = LocomotionCmd {
        header: header(1_700_000_000, ""),
        fsm_mode: "transform_up".into(),
        pose: Pose {
            position: Point {
                x: 0.0,
                y: 0.0,
                z: 0.22,
            },
            orientation: Quaternion::default(),
        },
        twist: Twist {
            linear: Vector3::from_array([0.4, 0.0, 0.0]),
            angular: Vector3::from_array([0.0, 0.0, -0.25]),
        },
    };
    let joints = JointState {
        header: header(1_700_000_001, "base"),
        name: Config::default().bridge.base.joint_names,
        position: vec![0.0, 0.8, -1.6, 12.5, 0.0, 0.8, -1.6, -3.25],
        velocity: vec![0.0, 0.1, -0.2, 4.0, 0.0, 0.1, -0.2, 4.0],
        effort: vec![],
    };
    let imu = Imu {
        header: header(-3, "imu"),
        orientation: Quaternion::from_xyzw(quaternion_from_roll_pitch_yaw(0.002, -0.001, 0.4)),
        orientation_covariance: [0.5; 9],
        angular_velocity: Vector3::from_array([0.01, -0.02, 0.3]),
        angular_velocity_covariance: [0.0; 9],
        linear_acceleration: Vector3::from_array([0.1, 0.0, 9.8]),
        linear_acceleration_covariance: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0],
    };
    let mut cov = [0.0; 36];
    for (i, c) in cov.iter_mut().enumerate() {
        *c = i as f64 * 0.25;
    }
    let odom = Odometry {
        header: header(7, "odom"),
        child_frame_id: "base_link".into(),
        pose: PoseWithCovariance {
            pose: Pose {
                position: Point {
                    x: 1.25,
                    y: -0.5,
                    z: 0.0,
                },
                orientation: Quaternion::from_xyzw(quaternion_from_roll_pitch_yaw(0.0, 0.0, 0.4)),
            },
            covariance: Covariance6(cov),
        },
        twist: TwistWithCovariance {
            twist: Twist {
                linear: Vector3::from_array([0.3, 0.0, 0.0]),
                angular: Vector3::from_array([0.0, 0.0, 0.3]),
            },
            covariance: Covariance6([0.0; 36]),
        },
    };
    let fsm = StringMsg {
        data: "transform_up".into(),
    };
    fn case<M: serde::Serialize>(
        ty: &'static str,
        m: &M,
    ) -> (&'static str, Vec<u8>, serde_json::Value) {
        (
            ty,
            to_cdr_le(m).expect("serializes"),
            serde_json::to_value(m).expect("to json"),
        )
    }
    vec![
        case("tita_locomotion_interfaces/msg/LocomotionCmd", &cmd),
        case("sensor_msgs/msg/JointState", &joints),
        case("sensor_msgs/msg/Imu", &imu),
        case("nav_msgs/msg/Odometry", &odom),
        case("std_msgs/msg/String", &fsm),
    ]
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

#[test]
fn cdr_bytes_match_rosbags() {
    let Some(python) = oracle_python() else {
        return;
    };
    let dir = scratch_dir("cdr");
    let cases: Vec<_> = sample_messages()
        .into_iter()
        .map(|(ty, bytes, value)| json!({"type": ty, "hex": hex(&bytes), "value": value}))
        .collect();
    let cases_path = dir.join("cases.json");
    let result_path = dir.join("result.json");
    std::fs::write(&cases_path, serde_json::to_vec(&cases).expect("json")).expect("write cases");
    let out = Command::new(&python)
        .arg(Path::new(INTEROP_DIR).join("cdr_oracle.py"))
        .arg(&cases_path)
        .arg(&result_path)
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "cdr_oracle.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let results: Vec<serde_json::Value> =
        serde_json::from_slice(&std::fs::read(&result_path).expect("result")).expect("json");
    assert_eq!(results.len(), cases.len());
    for (r, c) in results.iter().zip(&cases) {
        assert_eq!(
            r["bytes_equal"], true,
            "{}: ours {} rosbags {}",
            r["type"], c["hex"], r["rosbags_hex"]
        );
        assert_eq!(
            r["values_equal"], true,
            "{}: ours {} rosbags decoded {}",
            r["type"], c["value"], r["rosbags_value"]
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

const INNER_ENV: &str = "TITA_ROS_INTEROP_INNER";

#[test]
fn cyclonedds_peer_in_a_private_network_namespace() {
    let Some(python) = oracle_python() else {
        return;
    };
    let dir = scratch_dir("dds");
    let Some(ns) = NetNs::create("tita-ros") else {
        return;
    };
    // Only `lo` exists in the namespace: nothing can leave it.
    let links = Command::new("ip")
        .args(["-n", ns.name(), "-o", "link", "show"])
        .output()
        .expect("ip link");
    let links = String::from_utf8_lossy(&links.stdout);
    assert_eq!(links.lines().count(), 1, "{links}");
    assert!(links.contains(": lo:"), "{links}");

    let exe = std::env::current_exe().expect("test binary path");
    let out = Command::new("ip")
        .args(["netns", "exec", ns.name()])
        .arg(exe)
        .args([
            "cyclonedds_peer_inside_the_namespace",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(INNER_ENV, &dir)
        .env("TITA_ROS_INTEROP_PYTHON", &python)
        .output()
        .expect("ip netns exec runs the test binary");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}");
    eprintln!("{stderr}");
    assert!(
        out.status.success(),
        "the interoperability run inside the namespace failed"
    );
    assert!(
        stdout.contains("1 passed"),
        "the inner test did not run: {stdout}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

const CMD: BaseCommand = BaseCommand {
    forward_speed_mps: 0.4,
    yaw_rate_radps: -0.25,
    body_height_m: 0.22,
};

/// Run by `cyclonedds_peer_in_a_private_network_namespace` inside its namespace.
#[test]
#[ignore = "runs inside the network namespace of cyclonedds_peer_in_a_private_network_namespace"]
fn cyclonedds_peer_inside_the_namespace() {
    let Some(dir) =
        tests::inside_namespace(INNER_ENV, "cyclonedds_peer_in_a_private_network_namespace")
    else {
        return;
    };
    let python = std::env::var("TITA_ROS_INTEROP_PYTHON").expect("python of the oracles");
    let mut cfg = Config::default().bridge.base;
    cfg.loopback_only = true;
    cfg.namespace = format!("interop_{}", std::process::id());
    cfg.domain_id = 42;
    cfg.startup_timeout_s = 600.0;
    let q_imu = quaternion_from_roll_pitch_yaw(0.002, -0.001, 0.4);
    let q_odom = quaternion_from_roll_pitch_yaw(0.0, 0.0, 0.4);
    let joint_position = [0.0, 0.8, -1.6, 12.5, 0.0, 0.8, -1.6, -3.25];
    let motion_count = 300;
    let spec = json!({
        "domain": cfg.domain_id,
        "namespace": cfg.namespace,
        "joint_names": cfg.joint_names,
        "joint_position": joint_position,
        "joint_velocity": [0.0, 0.1, -0.2, 4.0, 0.0, 0.1, -0.2, 4.0],
        "joint_effort": [1.0, 2.0, 3.0, 4.0, -1.0, -2.0, -3.0, -4.0],
        "imu_orientation_xyzw": q_imu,
        "imu_angular_velocity": [0.01, -0.02, 0.3],
        "imu_linear_acceleration": [0.1, 0.0, 9.8],
        "odom_position": [1.25, -0.5, 0.0],
        "odom_orientation_xyzw": q_odom,
        "odom_linear": [0.3, 0.0, 0.0],
        "odom_angular": [0.0, 0.0, 0.3],
        "fsm_mode": "transform_up",
        "topics": {
            "command": cfg.command_topic,
            "joint_states": cfg.joint_states_topic,
            "imu": cfg.imu_topic,
            "odometry": cfg.odometry_topic,
            "fsm_mode": cfg.fsm_mode_topic,
        },
        "rate_hz": 100.0,
        "expect_motion": {
            "forward": CMD.forward_speed_mps,
            "yaw": CMD.yaw_rate_radps,
            "height": CMD.body_height_m,
            "count": motion_count,
        },
        "timeout_s": 120.0,
    });
    let spec_path = dir.join("spec.json");
    let report_path = dir.join("report.json");
    std::fs::write(&spec_path, serde_json::to_vec(&spec).expect("json")).expect("write spec");
    let mut peer = Command::new(&python)
        .arg(Path::new(INTEROP_DIR).join("peer.py"))
        .arg(&spec_path)
        .arg(&report_path)
        .spawn()
        .expect("python peer starts");
    // The peer is killed if anything below panics.
    struct Reap<'a>(&'a mut std::process::Child);
    impl Drop for Reap<'_> {
        fn drop(&mut self) {
            if self.0.try_wait().ok().flatten().is_none() {
                let _ = self.0.kill();
                let _ = self.0.wait();
            }
        }
    }
    let peer = Reap(&mut peer);

    let client_start_unix = unix_s();
    let mut client =
        BaseClient::start(&tita_ros::ClientSettings::from_config(&cfg).expect("client settings"))
            .expect("client starts");
    client
        .wait_until_ready(Duration::from_secs(90))
        .expect("the Cyclone DDS peer is seen with a ready fsm mode");
    let ready_unix = unix_s();

    // The feedback the peer published, decoded here.
    let fb = *client.feedback();
    assert_eq!(fb.phase, BasePhase::Ready);
    assert_eq!(
        fb.joints.expect("joint states").value.position_rad,
        joint_position
    );
    let imu = fb.imu.expect("imu").value;
    assert!((imu.roll_rad - 0.002).abs() < 1e-12 && (imu.pitch_rad + 0.001).abs() < 1e-12);
    let odom = fb.odometry.expect("odometry").value;
    assert_eq!(odom.position_m, [1.25, -0.5, 0.0]);
    assert!((odom.yaw_rad - 0.4).abs() < 1e-12);
    assert_eq!(
        fb.fsm_mode.expect("fsm mode").value.as_str(),
        "transform_up"
    );
    assert_eq!(
        fb.stats.rejected, [0; 4],
        "feedback rejected: {:?}",
        fb.stats
    );

    // Drive (as the 1 kHz loop would) until the peer has its commands and exits.
    let t_drive = Instant::now();
    let published_before = client.feedback().stats.commands_published;
    let status = loop {
        client.command(CMD, Instant::now()).expect("valid command");
        if let Some(status) = peer.0.try_wait().expect("peer status") {
            break status;
        }
        assert!(
            t_drive.elapsed() < Duration::from_secs(150),
            "the peer never finished"
        );
        std::thread::sleep(Duration::from_millis(1));
    };
    let drive_s = t_drive.elapsed().as_secs_f64();
    let fb = *client.feedback();
    let published = fb.stats.commands_published - published_before;
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report_path).expect("peer report")).expect("json");
    println!("peer report: {report}");
    assert!(status.success(), "peer failed: {report}");
    assert!(report["motion_commands"].as_u64().expect("count") >= motion_count);
    let first = &report["first_motion"];
    assert_eq!(first["fsm_mode"], "transform_up");
    assert_eq!(first["forward"], CMD.forward_speed_mps);
    assert_eq!(first["yaw"], CMD.yaw_rate_radps);
    assert_eq!(first["height"], CMD.body_height_m);
    assert_eq!(first["linear_y"], 0.0);
    assert_eq!(first["orientation_w"], 1.0);

    // Cyclone's encoding of the command it decoded equals ours of the same message.
    let stamp = Time {
        sec: first["stamp"]["sec"].as_i64().expect("sec") as i32,
        nanosec: first["stamp"]["nanosec"].as_u64().expect("nanosec") as u32,
    };
    let sent = tita_ros::command::locomotion_cmd(
        &tita_ros::Setpoint {
            forward_speed_mps: CMD.forward_speed_mps,
            yaw_rate_radps: CMD.yaw_rate_radps,
            body_height_m: CMD.body_height_m,
            motion: true,
        },
        &tita_ros::FsmMode::new("transform_up").expect("valid"),
        stamp,
    );
    assert_eq!(
        first["cyclone_cdr_hex"].as_str().expect("hex"),
        hex(&to_cdr_le(&sent).expect("serializes"))
    );
    let now = Instant::now();
    let ages: Vec<String> = Stream::PERIODIC
        .iter()
        .map(|&s| {
            format!(
                "{s} {:.1} ms",
                fb.age(s, now).expect("seen").as_secs_f64() * 1e3
            )
        })
        .collect();
    // Discovery: from the later of the two sides' start (the peer's Python takes seconds to
    // import) to the client's Ready (all streams and the fsm mode received).
    let peer_entities_unix = report["entities_unix_s"].as_f64().expect("peer start");
    let discovery_s = ready_unix - client_start_unix.max(peer_entities_unix);
    println!(
        "MEASURED discovery (both sides up to client Ready) {:.3} s; client published {} commands in {:.2} s ({:.1} Hz); \
         peer received {} with motion at {:.1} Hz, first after {:.3} s; feedback received {:?}, ages at end: {}",
        discovery_s,
        published,
        drive_s,
        published as f64 / drive_s,
        report["motion_commands"],
        report["motion_rate_hz"].as_f64().unwrap_or(f64::NAN),
        report["first_command_after_start_s"].as_f64().unwrap_or(f64::NAN),
        fb.stats.received,
        ages.join(", ")
    );
}
