//! Tasks the way users give them, through the real binaries: `tita task send` into a running
//! real-time domain (settled, preempted, refused, no planner), a task the planner rejects, and
//! `tita run scenario FILE.toml` with its steps judged one by one.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use serde_json::Value;
use shared_types::msg::{Task, TaskKind};
use tests::{num, result_json, scratch, tita, tita_run_in, LiveRun};

fn send(domain: &str, args: &[&str]) -> (Option<i32>, String) {
    let out = Command::new(tita())
        .args(["task", "send", "--domain", domain])
        .args(args)
        .output()
        .expect("tita task send");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!(
        "tita task send {args:?}: exit {:?}\n{text}",
        out.status.code()
    );
    (out.status.code(), text)
}

/// Sends until the domain's planner answers (the run is still starting: exit 3).
fn send_when_up(domain: &str, args: &[&str]) -> (Option<i32>, String) {
    let t0 = Instant::now();
    loop {
        let (code, text) = send(domain, args);
        if code != Some(3) || t0.elapsed() > Duration::from_secs(30) {
            return (code, text);
        }
        std::thread::sleep(Duration::from_millis(200));
    }
}

fn task(result: &Value, id: u64) -> &Value {
    result["tasks"]
        .as_array()
        .and_then(|t| t.iter().find(|t| t["task_id"].as_u64() == Some(id)))
        .unwrap_or_else(|| panic!("task {id} in {}", result["tasks"]))
}

#[test]
fn live_tasks_into_a_running_real_time_domain() {
    let dir = scratch("live-tasks");
    let domain = format!("e2e{}-live", std::process::id());
    let run = LiveRun::start(
        &dir,
        &domain,
        &["stand", "--pace", "realtime", "--duration", "14"],
    );
    let json = dir.join("send.json");
    let json_arg = json.display().to_string();
    // A reach that settles: exit 0, its record with the latency to `active`.
    let (code, text) = send_when_up(
        &domain,
        &[
            "--target",
            "1.0,-0.1,0.75",
            "--id",
            "101",
            "--json",
            &json_arg,
        ],
    );
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains("settled"), "{text}");
    let sent: Value =
        serde_json::from_str(&std::fs::read_to_string(&json).expect("json")).expect("JSON");
    assert_eq!(sent["task"]["state"], "settled");
    assert!(num(&sent, &["task", "final_error_m"]) <= 1e-3, "{sent}");
    let cycles = num(&sent, &["active_latency_cycles"]);
    println!("task 101 took effect {cycles:.2} control periods after it was sent");
    assert!(cycles.is_finite() && cycles >= 0.0);
    // One sent without waiting, then replaced: preempted; its successor settles.
    let (code, text) = send(
        &domain,
        &[
            "--target",
            "1.2,0.2,0.7",
            "--duration",
            "3",
            "--id",
            "102",
            "--no-wait",
        ],
    );
    assert_eq!(code, Some(0), "{text}");
    std::thread::sleep(Duration::from_millis(500));
    let (code, text) = send(&domain, &["--target", "0.9,0.0,0.8", "--id", "103"]);
    assert_eq!(code, Some(0), "{text}");
    // Refused before sending (a target beyond task.max_target_distance_m; bad numbers).
    for bad in [
        &["--target", "90,0,0.8"][..],
        &["--target", "1,nan,0.8"][..],
        &["--target", "1,0,0.8", "--timeout-s=-1"][..],
        &["--gripper-width-m", "0.09"][..],
        &["--gripper-width-m", "0.03", "--gripper-effort-nm", "7"][..],
    ] {
        let (code, text) = send(&domain, bad);
        assert_eq!(code, Some(1), "{bad:?}: {text}");
    }
    // No planner in the domain: exit 3, naming it.
    let (code, text) = send("e2e-nobody-here", &["--target", "1,0,0.8"]);
    assert_eq!(code, Some(3), "{text}");
    assert!(
        text.contains("no planner is running in domain e2e-nobody-here"),
        "{text}"
    );

    let (status, out, err) = run.finish();
    let result = result_json(&dir);
    assert!(status.success(), "{out}\n{err}\n{}", result["problems"]);
    assert_eq!(result["verdict"], "pass");
    assert_eq!(task(&result, 101)["state"], "settled");
    assert_eq!(task(&result, 102)["state"], "preempted");
    assert_eq!(task(&result, 103)["state"], "settled");
    // Judged against the last task: the EE at 0.9, 0.0, 0.8.
    assert_eq!(result["target_m"], serde_json::json!([0.9, 0.0, 0.8]));
    let steady = result["ee"]["steady_error_max_m"]
        .as_array()
        .expect("steady")
        .iter()
        .map(|v| v.as_f64().unwrap_or(f64::NAN))
        .fold(0.0, f64::max);
    assert!(steady <= 1e-3, "{steady}");
    let problems = result["problems"].to_string();
    assert!(problems.contains("task 102 preempted at "), "{problems}");
    // The live tasks are in the recording: the run's own copies and the three sent.
    let recorded = result["artifacts"]["recording"]["messages"]["task"]
        .as_u64()
        .unwrap_or(0);
    assert!(recorded >= 4, "{recorded}");
}

/// A grip sent into a running domain opens the simulated gripper: the planner settles it on
/// the opening the simulator measures, and `run.csv` holds that opening.
#[test]
fn a_live_grip_opens_the_simulated_gripper() {
    let dir = scratch("live-grip");
    let domain = format!("e2e{}-grip", std::process::id());
    let run = LiveRun::start(
        &dir,
        &domain,
        &["stand", "--pace", "realtime", "--duration", "5"],
    );
    let (code, text) = send_when_up(
        &domain,
        &[
            "--gripper-width-m",
            "0.04",
            "--gripper-effort-nm",
            "1.5",
            "--id",
            "201",
        ],
    );
    assert_eq!(code, Some(0), "{text}");
    assert!(text.contains("grip to 40.0 mm at 1.5 N m"), "{text}");
    assert!(text.contains("settled"), "{text}");
    let (status, out, err) = run.finish();
    let result = result_json(&dir);
    assert!(status.success(), "{out}\n{err}\n{}", result["problems"]);
    assert_eq!(task(&result, 201)["state"], "settled");
    let cols = tests::run_columns(&result);
    let width = cols["gripper_width_m"].last().copied().unwrap_or(f64::NAN);
    println!("the gripper opened to {:.3} mm", width * 1e3);
    // Within task.gripper_tolerance_m (1 mm) of 40 mm; the simulator's fingers hold it to
    // 0.1 mm (sim-svc/tests/gripper.rs).
    assert!((width - 0.04).abs() <= 1e-3, "{width}");
}

/// A scenario's grip steps through the real services: the simulated gripper opens, holds and
/// closes on nothing to its stop; each step settles on the opening the simulator measures, in
/// the time the fingers' speed gives, the EE held.
#[test]
fn a_scenarios_grips_open_and_close_the_simulated_gripper() {
    let file = tests::grip_scenario("grip-scenario-file", 0.0);
    let run = tita_run_in(
        None,
        "scenario-grip",
        &["scenario", &file.display().to_string()],
    );
    assert!(run.success, "{}\n{}", run.stdout, run.stderr);
    let r = &run.result;
    assert_eq!(r["verdict"], "pass");
    let steps = r["steps"].as_array().expect("steps");
    let kinds: Vec<&str> = steps
        .iter()
        .map(|s| s["kind"].as_str().unwrap_or(""))
        .collect();
    assert_eq!(kinds, ["grip", "hold", "grip"]);
    for s in steps {
        assert_eq!(s["verdict"], "pass", "{s}");
        // The EE held where it stood.
        assert!(num(s, &["final_error_m"]) <= 1e-3, "{s}");
    }
    // 50 mm at the fingers' 0.1 m/s each (0.2 m/s of opening): 0.25 s; measured 0.245 s and
    // 0.244 s through the services (settled 1 mm short, task.gripper_tolerance_m).
    for k in [0, 2] {
        let took = num(&steps[k], &["settled_s"]) - num(&steps[k], &["start_s"]);
        println!("grip step {}: settled {took:.3} s after it started", k + 1);
        assert!((0.2..=0.4).contains(&took), "{took}: {}", steps[k]);
    }
    let cols = tests::run_columns(r);
    let (t, width) = (&cols["time_s"], &cols["gripper_width_m"]);
    let held = num(&steps[1], &["settled_s"]);
    let at_hold = t
        .iter()
        .position(|&x| x >= held - 0.05)
        .map(|i| width[i])
        .unwrap_or(f64::NAN);
    let last = width.last().copied().unwrap_or(f64::NAN);
    println!(
        "opening {:.3} mm in the hold, {:.3} mm at the end",
        at_hold * 1e3,
        last * 1e3
    );
    assert!((at_hold - 0.05).abs() <= 1e-3, "{at_hold}");
    assert!(last.abs() <= 1e-3, "closed on nothing, at its stop: {last}");
}

/// A grasp in the simulated scene: the tool brought down over a fixed post between the open
/// fingers, the gripper closed on it. The fingers stall on the post, the grip settles as
/// grasped, and the measured opening is the post's, less what Rapier's soft contacts let in.
#[test]
fn a_scenario_grasps_a_post_in_the_simulated_scene() {
    let (config, file) = tests::grasp_scene("grasp-scene", "");
    let run = tita_run_in(
        None,
        "grasp",
        &["scenario", &file.display().to_string(), "--config", &config],
    );
    tests::assert_grasped(&run, "the simulated gripper");
}

/// A task the planner itself refuses (an unknown kind, sent raw over the task service) fails the
/// run that received it, by name.
#[test]
fn a_rejected_live_task_fails_the_run() {
    let dir = scratch("rejected-task");
    let domain = format!("e2e{}-rejected", std::process::id());
    let run = LiveRun::start(
        &dir,
        &domain,
        &["stand", "--pace", "realtime", "--duration", "4"],
    );
    // Wait until the planner runs (a stand sent through the tool settles), then the raw task.
    let (code, text) = send_when_up(&domain, &["--id", "7", "--hold-s", "0.2"]);
    assert_eq!(code, Some(0), "{text}");
    let d = tita_ipc::Domain::open(&domain, "e2e-raw-sender").expect("domain");
    let mut tasks = d.outbox::<Task>().expect("outbox");
    tasks
        .send(&Task {
            task_id: 77,
            kind: 9,
            ..Task::default()
        })
        .expect("sent");
    tasks
        .send(&Task {
            task_id: 78,
            kind: TaskKind::Reach as u32,
            target_m: [1.0, 0.0, 0.8],
            tolerance_m: -1.0,
            ..Task::default()
        })
        .expect("sent");
    let (status, out, err) = run.finish();
    let result = result_json(&dir);
    assert_eq!(status.code(), Some(1), "{out}\n{err}");
    assert_eq!(result["verdict"], "fail");
    assert_eq!(task(&result, 77)["state"], "rejected");
    assert_eq!(task(&result, 77)["reason"], "unknown kind");
    assert_eq!(
        task(&result, 78)["reason"],
        "a value is not finite or out of range"
    );
    let failures = result["failures"].to_string();
    assert!(failures.contains("task 77 rejected"), "{failures}");
    assert!(failures.contains("task 78 rejected"), "{failures}");
}

fn scenario_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("scenarios")
        .join(name)
}

#[test]
fn a_scenario_runs_its_steps_and_reports_each() {
    let file = scenario_file("tour.toml");
    let run = tita_run_in(
        None,
        "scenario-tour",
        &["scenario", &file.display().to_string()],
    );
    assert!(run.success, "{}\n{}", run.stdout, run.stderr);
    let r = &run.result;
    assert_eq!(r["verdict"], "pass");
    let steps = r["steps"].as_array().expect("steps");
    let kinds: Vec<&str> = steps
        .iter()
        .map(|s| s["kind"].as_str().unwrap_or(""))
        .collect();
    assert_eq!(
        kinds,
        [
            "reach",
            "hold",
            "reach",
            "hold",
            "waypoints",
            "hold",
            "home"
        ]
    );
    let mut worst = 0.0f64;
    for s in steps {
        assert_eq!(s["verdict"], "pass", "{s}");
        worst = worst.max(num(s, &["final_error_m"]));
        assert!(num(s, &["settled_s"]) >= num(s, &["arrived_s"]), "{s}");
    }
    // The steps follow each other: each starts within a cycle of the last one's settling.
    for w in steps.windows(2) {
        let gap = num(&w[1], &["start_s"]) - num(&w[0], &["settled_s"]);
        assert!((0.0..=0.0015).contains(&gap), "{gap}: {} {}", w[0], w[1]);
    }
    println!(
        "tour: worst final error {:.4} mm, tracking max {:.3} mm, speed error max {:.4} m/s",
        worst * 1e3,
        num(r, &["ee", "tracking_error_max_m"]) * 1e3,
        num(r, &["torso", "velocity_error_max_mps"])
    );
    // Every step within its tolerance (1 mm; the worst measured 0.64 mm), and regression
    // bounds at about 2.5x the figures measured (docs/tasks.md): tracking max 1.20 mm, speed
    // error 0.035 m/s.
    assert!(worst <= 1e-3, "{worst}");
    assert!(num(r, &["ee", "tracking_error_max_m"]) <= 3e-3);
    assert!(num(r, &["torso", "velocity_error_max_mps"]) <= 0.08);
    // The run ends 2 s after the last step settled, not at --duration's 600 s. In lockstep
    // the services run on for the moment `tita` takes to stop them: 23 ms of simulated time
    // once, with the whole test suite loading both cores.
    let last_settled = num(&steps[6], &["settled_s"]);
    let after_s = num(r, &["sim_time_s"]) - last_settled;
    assert!(
        (after_s - 2.0).abs() < 0.1,
        "ended {after_s} s after the last step settled"
    );
}

#[test]
fn a_bad_scenario_is_refused_before_anything_starts() {
    let dir = scratch("bad-scenario");
    let file = dir.join("bad.toml");
    std::fs::write(
        &file,
        "[[step]]\nhold = { seconds = 1 }\n[[step]]\nreach = { target = [1.0, 0.0, 0.8], tolerence_m = 0.001 }\n",
    )
    .expect("file");
    let out_dir = dir.join("run");
    let out = Command::new(tita())
        .args(["run", "scenario"])
        .arg(&file)
        .arg("--out")
        .arg(&out_dir)
        .output()
        .expect("tita run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("step 2") && err.contains("tolerence_m"),
        "{err}"
    );
    assert!(!out_dir.exists(), "a run folder was made");
    let out = Command::new(tita())
        .args(["run", "scenario"])
        .output()
        .expect("tita run");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("needs the scenario file"),
        "{err}"
    );
}

/// `tita task stream` with `rows` on its stdin; its exit code, output and `--json` report.
fn stream(domain: &str, dir: &Path, name: &str, rows: &str) -> (Option<i32>, String, Value) {
    use std::io::Write;
    let json = dir.join(format!("{name}.json"));
    let mut child = Command::new(tita())
        .args(["task", "stream", "--domain", domain, "--json"])
        .arg(&json)
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("tita task stream");
    let mut stdin = child.stdin.take().expect("stdin");
    stdin.write_all(rows.as_bytes()).expect("rows");
    drop(stdin);
    let out = child.wait_with_output().expect("tita task stream");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    println!(
        "tita task stream ({name}): exit {:?}\n{text}",
        out.status.code()
    );
    let report = std::fs::read_to_string(&json)
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    (out.status.code(), text, report)
}

#[test]
fn a_streamed_circle_into_a_running_real_time_domain() {
    let dir = scratch("live-stream");
    let domain = format!("e2e{}-stream", std::process::id());
    let run = LiveRun::start(
        &dir,
        &domain,
        &["stand", "--pace", "realtime", "--duration", "20"],
    );
    // Until the planner answers: a stand sent the usual way.
    let (code, text) = send_when_up(&domain, &["--hold-s", "0.2", "--id", "200"]);
    assert_eq!(code, Some(0), "{text}");
    // One turn of a circle of 0.15 m at 0.25 Hz in the vertical plane ahead of the EE's start
    // (the home EE), as a CSV at 50 Hz with a time column and a header.
    let ee0 = [0.5304, 0.0, 0.9301];
    let circle = |t: f64| {
        let a = std::f64::consts::TAU * 0.25 * t;
        [
            ee0[0] + 0.15 * (a.cos() - 1.0),
            ee0[1],
            ee0[2] + 0.15 * a.sin(),
        ]
    };
    let mut rows = String::from("t,x,y,z\n");
    for k in 0..=200 {
        let t = k as f64 * 0.02;
        let p = circle(t);
        rows += &format!("{t:.3},{:.6},{:.6},{:.6}\n", p[0], p[1], p[2]);
    }
    let (code, text, report) = stream(&domain, &dir, "circle", &rows);
    assert_eq!(code, Some(0), "{text}");
    assert_eq!(report["task"]["state"], "settled", "{report}");
    assert_eq!(report["sent"], 202, "{report}");
    for counter in ["bad_rows", "too_fast", "refused"] {
        assert_eq!(report[counter], 0, "{counter}: {report}");
    }
    let rms = num(&report, &["ee_error_rms_m"]);
    let max = num(&report, &["ee_error_max_m"]);
    println!(
        "streamed circle: EE from the newest target rms {:.2} mm, max {:.2} mm",
        rms * 1e3,
        max * 1e3
    );
    // The EE against the newest target includes the stream's own spacing (4.7 mm between
    // targets at 0.24 m/s and 50 Hz) and the start from rest on a circle already moving (the
    // largest part: 53 mm); bounds at about 2.5x measured (21 mm rms, 53 mm max).
    assert!(rms <= 0.05 && max <= 0.13, "{report}");
    // Bad rows: named, counted, not sent; the stream goes on and settles, the exit code says so.
    let (code, text, report) = stream(
        &domain,
        &dir,
        "bad",
        "0.50,0.0,0.93\n0.5,nan,0.9\n0.5,0.0\n90,0,0.9\n0.52,0.0,0.95\n",
    );
    assert_eq!(code, Some(1), "{text}");
    assert!(text.contains("line 2: field 2"), "{text}");
    assert!(
        text.contains("line 3: 2 fields where the first row had 3"),
        "{text}"
    );
    assert!(text.contains("line 4: target"), "{text}");
    assert_eq!(report["bad_rows"], 3, "{report}");
    assert_eq!(report["task"]["state"], "settled", "{report}");
    // Faster than the loop: refused before anything is sent.
    let out = Command::new(tita())
        .args([
            "task",
            "stream",
            "--domain",
            &domain,
            "--max-rate-hz",
            "5000",
        ])
        .output()
        .expect("tita task stream");
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("faster than the planner's loop"));

    let (status, out, err) = run.finish();
    let result = result_json(&dir);
    assert!(status.success(), "{out}\n{err}\n{}", result["problems"]);
    assert_eq!(result["verdict"], "pass");
}
