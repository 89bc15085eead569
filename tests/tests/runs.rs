//! Runs users can trust: reproducible in lockstep, one run per domain, faults in the verdict.
//! The real `tita`, `planner-svc` and `sim-svc` binaries in private domains.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;
use tests::{scratch, tita, tita_run_to, LiveRun};

/// The keys of `result.json` that hold wall-clock measurements or paths.
fn without_timing(mut v: Value) -> Value {
    for key in ["wall_time_s", "realtime_factor", "artifacts"] {
        v.as_object_mut().expect("object").remove(key);
    }
    let planner = v["planner"].as_object_mut().expect("planner");
    planner.remove("compute_us");
    planner.remove("deadline_misses");
    // Deadline misses are reported (not failing) problems: timing, not the run.
    if let Some(p) = v["problems"].as_array_mut() {
        p.retain(|p| !p.as_str().is_some_and(|t| t.contains("deadline misses")));
    }
    v
}

/// Two lockstep reaches of the same configuration give byte-identical `run.csv` and the same
/// `result.json` apart from its timing keys. The plan arrives at 4.8 s; 7 s leave the 2 s steady
/// window after it.
#[test]
fn lockstep_runs_are_reproducible() {
    let pid = std::process::id();
    let mut csvs = Vec::new();
    let mut results = Vec::new();
    for k in 0..2 {
        let dir = scratch(&format!("repro{k}"));
        let out = tita_run_to(
            &dir,
            &format!("e2e{pid}-repro{k}"),
            &["reach", "--duration", "7"],
        );
        assert!(
            out.status.success(),
            "run {k}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        csvs.push(std::fs::read(dir.join("run.csv")).expect("run.csv"));
        results.push(without_timing(tests::result_json(&dir)));
    }
    // One row per cycle: the task's first and one per period of the 7 s, and the header.
    let rows = csvs[0].iter().filter(|b| **b == b'\n').count();
    assert_eq!(rows, 7002, "{rows} rows");
    assert_eq!(results[0]["cycles"], 7001);
    assert_eq!(results[0]["cycles_unanswered"], 0);
    assert!(
        csvs[0] == csvs[1],
        "run.csv differs between two lockstep runs"
    );
    assert_eq!(results[0], results[1]);
    assert_eq!(results[0]["verdict"], "pass", "{}", results[0]["problems"]);
    // The paper's reach: the arm touches nothing.
    assert_eq!(results[0]["faults"]["arm_contact_cycles"], 0);
}

/// A second run in a domain in use is refused at once, naming the domain and the process
/// holding it; after the first run ends, no file of the domain is left in /dev/shm.
#[test]
fn a_domain_is_used_by_one_run_at_a_time() {
    let domain = format!("e2e{}-busy", std::process::id());
    let dir = scratch("busy1");
    let first = Command::new(tita())
        .args(["run", "stand", "--pace", "realtime", "--duration", "6"])
        .args(["--domain", &domain, "--out"])
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("first run");
    // Wait until the first run's services are up (its result folder gets their logs).
    let t0 = Instant::now();
    while !dir.join("sim-svc.log").exists() {
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "first run not starting"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(500));
    let second = tita_run_to(&scratch("busy2"), &domain, &["stand", "--duration", "1"]);
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "second run accepted");
    assert!(
        err.contains(&domain) && err.contains("in use") && err.contains("pid"),
        "{err}"
    );
    let planner = Command::new(tests::workspace_binary("planner-svc", "planner-svc"))
        .args(["--domain", &domain])
        .output()
        .expect("planner-svc");
    let err = String::from_utf8_lossy(&planner.stderr);
    assert!(!planner.status.success() && err.contains("in use"), "{err}");

    let out = first.wait_with_output().expect("first run ends");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let left: Vec<String> = std::fs::read_dir("/dev/shm")
        .expect("/dev/shm")
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(&domain))
        .collect();
    assert!(left.is_empty(), "left in /dev/shm: {left:?}");
}

/// The planner stopped (SIGSTOP) for 300 ms in a real-time run: the robot side's watchdog
/// holds the robot, the verdict fails and names the silence, `tita run` exits non-zero.
#[test]
fn a_planner_stall_fails_the_run_and_is_named() {
    let domain = format!("e2e{}-stall", std::process::id());
    let dir = scratch("stall");
    let run = LiveRun::start(
        &dir,
        &domain,
        &["reach", "--pace", "realtime", "--duration", "5"],
    );
    let pid = run.pid_of("planner-svc");
    std::thread::sleep(Duration::from_secs(2));
    LiveRun::signal(pid, libc::SIGSTOP);
    std::thread::sleep(Duration::from_millis(300));
    LiveRun::signal(pid, libc::SIGCONT);
    let (status, _, _) = run.finish();
    assert!(!status.success(), "a stalled run exited 0");
    let v = tests::result_json(&dir);
    assert_eq!(v["verdict"], "fail");
    let problems: Vec<String> = serde_json::from_value(v["problems"].clone()).expect("problems");
    assert!(
        problems.iter().any(|p| p.starts_with("planner silent for")),
        "{problems:?}"
    );
    assert!(v["robot"]["watchdog_trips"].as_u64().expect("trips") >= 1);
    let silence = v["planner_silence_max_ms"].as_f64().expect("silence");
    assert!((250.0..1000.0).contains(&silence), "silence {silence} ms");
    // Every cycle is a row, the stalled ones marked unanswered, none missing.
    let csv = std::fs::read_to_string(dir.join("run.csv")).expect("run.csv");
    let rows: Vec<&str> = csv.lines().skip(1).collect();
    assert_eq!(rows.len() as u64, v["cycles"].as_u64().expect("cycles"));
    assert_eq!(rows.len(), 5001);
    let unanswered = rows
        .iter()
        .filter(|r| r.split(',').nth(1) == Some("0"))
        .count() as u64;
    assert_eq!(
        unanswered,
        v["cycles_unanswered"].as_u64().expect("unanswered")
    );
    assert!(
        unanswered >= 200,
        "{unanswered} unanswered cycles in a 300 ms stall"
    );
    let times: Vec<f64> = rows
        .iter()
        .map(|r| {
            r.split(',')
                .next()
                .and_then(|t| t.parse().ok())
                .expect("time")
        })
        .collect();
    assert!(
        times.windows(2).all(|w| (w[1] - w[0] - 0.001).abs() < 1e-6),
        "a cycle is missing from run.csv"
    );
}

/// What cannot be honoured is refused before anything starts: a duration longer than a run
/// keeps, an unwritable `--json`.
#[test]
fn impossible_outputs_are_refused_up_front() {
    let dir = scratch("refuse");
    let domain = format!("e2e{}-refuse", std::process::id());
    let t0 = Instant::now();
    let out = tita_run_to(&dir, &domain, &["reach", "--duration", "1e6"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--duration"), "{err}");
    let out = tita_run_to(
        &dir,
        &domain,
        &["reach", "--json", "/nonexistent-dir/result.json"],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--json"), "{err}");
    // Refused before the services started: no logs of theirs, and at once.
    assert!(!dir.join("planner-svc.log").exists());
    assert!(t0.elapsed() < Duration::from_secs(10));
}
