//! The ROS 2 gateway through the real binaries: `tita run stand --pace realtime --ros` inside a
//! private network namespace (only `lo`), and an independent ROS 2 peer on Cyclone DDS from
//! PyPI beside it. The peer measures the gateway's joint states, transforms and EE pose, sends
//! PoseStamped goals and times each to `active` on the task status, sends one in an unknown
//! frame, and follows its last goal to `settled`; the run's report holds the goals' tasks.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::{json, Value};
use tests::{num, result_json, scratch, LiveRun, NetNs};

const PEER: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/ros/peer.py");

fn oracle_python() -> Option<PathBuf> {
    // The venv the base's DDS interoperability tests use.
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("tita-ros-python");
    tests::oracle_python(&venv, &["cyclonedds==11.0.1", "rosbags==0.11.9"])
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn write(path: &Path, text: &str) {
    std::fs::write(path, text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
}

#[test]
fn ros_goals_and_feedback_through_the_gateway_against_a_cyclonedds_peer() {
    let Some(python) = oracle_python() else {
        return;
    };
    let Some(ns) = NetNs::create("tita-gw") else {
        return;
    };
    let dir = scratch("ros-gateway");
    let domain = format!("e2e{}-ros", std::process::id());
    let namespace = format!("gw{}", std::process::id());
    let overlay = dir.join("ros.toml");
    write(
        &overlay,
        "[gateway]\ndomain_id = 43\nloopback_only = true\n",
    );
    let overlay_arg = overlay.display().to_string();
    let goals = 40;
    let run = LiveRun::start_in(
        Some(&ns),
        &dir,
        &domain,
        &[
            "stand",
            "--pace",
            "realtime",
            "--duration",
            "40",
            "--ros",
            "--namespace",
            &namespace,
            "--config",
            &overlay_arg,
        ],
    );
    let spec = dir.join("peer.json");
    let report_path = dir.join("peer-report.json");
    write(
        &spec,
        &json!({
            "domain": 43,
            "namespace": namespace,
            "goals": goals,
            "goal_spacing_s": 0.4,
            "timeout_s": 38.0,
        })
        .to_string(),
    );
    let peer = Command::new("ip")
        .args(["netns", "exec", ns.name()])
        .arg(&python)
        .arg(PEER)
        .arg(&spec)
        .arg(&report_path)
        .output()
        .expect("the peer runs");
    println!(
        "peer: {}\n{}",
        String::from_utf8_lossy(&peer.stdout),
        String::from_utf8_lossy(&peer.stderr)
    );
    let report: Value = std::fs::read_to_string(&report_path)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let (status, out, err) = run.finish();
    println!("peer report: {report:#}");
    assert!(peer.status.success(), "peer failed: {report}");

    let rates = &report["rates_hz"];
    let (js, tf, ee) = (
        num(rates, &["joint_states"]),
        num(rates, &["tf"]),
        num(rates, &["ee_pose"]),
    );
    let mut latencies: Vec<f64> = report["active_latency_ms"]
        .as_array()
        .expect("latencies")
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    latencies.sort_by(f64::total_cmp);
    println!(
        "gateway: joint_states {js:.1} Hz, /tf {tf:.1} Hz, ee/pose {ee:.1} Hz; ROS goal to \
         active over {} goals: p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms",
        latencies.len(),
        percentile(&latencies, 0.5),
        percentile(&latencies, 0.99),
        latencies.last().copied().unwrap_or(f64::NAN)
    );
    // Rates as configured (200, 100, 100 Hz), within what a loaded 2-core machine delivers.
    assert!(js >= 0.9 * 200.0, "{rates}");
    assert!(tf >= 0.9 * 100.0 && ee >= 0.9 * 100.0, "{rates}");
    let names: Vec<&str> = report["joint_names"]
        .as_array()
        .expect("names")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert_eq!(names.len(), 14, "{names:?}");
    assert!(
        names.contains(&"left_leg_4") && names.contains(&"joint6"),
        "{names:?}"
    );
    let frames = report["tf_frames"].to_string();
    assert!(frames.contains("world>base_link"), "{frames}");
    assert!(frames.contains(">tcp"), "{frames}");
    // Every goal became a task that went active; the functional bound is loose (timing is
    // judged by the figures above and `tita jitter`, not here).
    assert_eq!(latencies.len(), goals, "{report}");
    assert!(latencies.iter().all(|l| *l < 100.0), "{latencies:?}");
    let refused = &report["unknown_frame"];
    assert!(
        refused["reason"]
            .as_str()
            .unwrap_or("")
            .contains("unknown frame"),
        "{refused}"
    );
    let settled = &report["settled"];
    assert!(num(settled, &["error_m"]) <= 1e-3, "{settled}");

    let result = result_json(&dir);
    assert!(status.success(), "{out}\n{err}\n{}", result["problems"]);
    // The goals' tasks are in the run's report: the last settled.
    let tasks = result["tasks"].as_array().expect("tasks");
    assert!(tasks.len() > goals, "{}", tasks.len());
    assert_eq!(
        tasks
            .iter()
            .max_by_key(|t| t["task_id"].as_u64())
            .map(|t| t["state"].clone()),
        Some(Value::from("settled"))
    );
}

/// The gateway killed (SIGKILL) 2 s into a run: named when it happens, with the robot time
/// and its exit; the planner and the simulator go on to the run's end; the run fails.
#[test]
fn a_gateway_killed_mid_run_is_named_and_the_run_goes_on() {
    let Some(ns) = NetNs::create("tita-gw-kill") else {
        return;
    };
    let dir = scratch("ros-gateway-killed");
    let domain = format!("e2e{}-ros-killed", std::process::id());
    let overlay = dir.join("ros.toml");
    write(
        &overlay,
        "[gateway]\ndomain_id = 44\nloopback_only = true\n",
    );
    let overlay_arg = overlay.display().to_string();
    let run = LiveRun::start_in(
        Some(&ns),
        &dir,
        &domain,
        &[
            "stand",
            "--pace",
            "realtime",
            "--duration",
            "5",
            "--ros",
            "--config",
            &overlay_arg,
        ],
    );
    std::thread::sleep(std::time::Duration::from_secs(2));
    LiveRun::signal(run.pid_of("ros-gateway"), libc::SIGKILL);
    let (status, _, _) = run.finish();
    let v = result_json(&dir);
    assert_eq!(status.code(), Some(1), "{}", v["problems"]);
    assert_eq!(v["verdict"], "fail");
    let died = v["problems"]
        .as_array()
        .and_then(|p| {
            p.iter()
                .filter_map(Value::as_str)
                .find(|p| p.starts_with("ros-gateway died at"))
        })
        .unwrap_or_else(|| panic!("not named: {}", v["problems"]))
        .to_owned();
    assert!(died.contains("signal: 9"), "{died}");
    // Named when it died (about 2 s in), not at the end.
    let at_s: f64 = died
        .trim_start_matches("ros-gateway died at ")
        .split(' ')
        .next()
        .and_then(|t| t.parse().ok())
        .unwrap_or(f64::NAN);
    assert!(at_s > 1.0 && at_s < 4.0, "{died}");
    assert!(
        num(&v, &["sim_time_s"]) >= 4.9,
        "the run went on: {}",
        v["sim_time_s"]
    );
    assert!(
        !v["problems"].to_string().contains("was gone at the end"),
        "{}",
        v["problems"]
    );
}
