//! Every way a run can end gives a verdict, a `result.json` and an exit code that says which:
//! the real `tita`, `planner-svc` and `sim-svc` binaries in private domains.
//!
//! | input                                   | verdict       | exit |
//! |-----------------------------------------|---------------|------|
//! | a target beyond the configured workspace | refused       | 1    |
//! | a run shorter than its plan             | `incomplete`  | 3    |
//! | `--out` holding a run (no `--force`)    | refused       | 1    |
//! | the simulator killed mid-run            | `fail`        | 1    |
//! | Ctrl-C (SIGINT) on `tita`               | `interrupted` | 130  |

use std::process::Command;
use std::time::Duration;

use serde_json::Value;
use tests::{scratch, tita, tita_run_to, LiveRun};

fn problems(v: &Value) -> Vec<String> {
    serde_json::from_value(v["problems"].clone()).expect("problems")
}

/// A target a billion metres away is refused by name before anything starts (it passed with
/// a 10^12 mm error before).
#[test]
fn a_target_beyond_the_workspace_is_refused_before_anything_starts() {
    let dir = scratch("far").join("run");
    let out = tita_run_to(
        &dir,
        &format!("e2e{}-far", std::process::id()),
        &["reach", "--target", "1e9,0,0"],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("task.max_target_distance_m"), "{err}");
    assert!(!dir.exists(), "the run's folder was created");
}

/// One cycle of a reach (it passed 1470 mm off its target before): `incomplete`, exit 3, the
/// problem says why and how long a run must be.
#[test]
fn a_run_shorter_than_its_plan_is_incomplete() {
    let dir = scratch("short");
    let out = tita_run_to(
        &dir,
        &format!("e2e{}-short", std::process::id()),
        &["reach", "--duration", "0.0001"],
    );
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v = tests::result_json(&dir);
    assert_eq!(v["verdict"], "incomplete");
    assert_eq!(v["cycles"], 1);
    let p = problems(&v);
    assert!(
        p.iter().any(|p| p.starts_with("incomplete: the run ended")),
        "{p:?}"
    );
}

/// `--out` holding a run is refused (it was overwritten silently before); `--force` writes it.
#[test]
fn an_existing_run_is_kept_unless_forced() {
    let dir = scratch("keep");
    std::fs::write(dir.join("result.json"), "{\"verdict\": \"pass\"}").expect("write");
    let domain = format!("e2e{}-keep", std::process::id());
    let out = tita_run_to(&dir, &domain, &["stand", "--duration", "0.5"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("holds a run already") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("result.json")).expect("kept"),
        "{\"verdict\": \"pass\"}"
    );
    let out = tita_run_to(&dir, &domain, &["stand", "--duration", "0.5", "--force"]);
    assert!(
        out.status.code().is_some_and(|c| c == 0 || c == 3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(tests::result_json(&dir)["cycles"], 501);
}

/// The simulator killed (SIGKILL) 2 s into a real-time reach: `result.json` is still written,
/// the verdict fails naming the process, its signal and the time; the recording is closed and
/// readable; `tita` exits 1 (it wrote no report at all before).
#[test]
fn a_killed_simulator_leaves_a_report_that_names_it() {
    let dir = scratch("killed-sim");
    let run = LiveRun::start(
        &dir,
        &format!("e2e{}-killed-sim", std::process::id()),
        &["reach", "--pace", "realtime", "--duration", "6"],
    );
    std::thread::sleep(Duration::from_secs(2));
    LiveRun::signal(run.pid_of("sim-svc"), libc::SIGKILL);
    let (status, _, _) = run.finish();
    assert_eq!(status.code(), Some(1));
    let v = tests::result_json(&dir);
    assert_eq!(v["verdict"], "fail");
    let p = problems(&v);
    let died = p
        .iter()
        .find(|p| p.starts_with("sim-svc died at"))
        .unwrap_or_else(|| panic!("{p:?}"));
    assert!(died.contains("signal: 9"), "{died}");
    let at_s: f64 = died
        .trim_start_matches("sim-svc died at ")
        .split(' ')
        .next()
        .and_then(|t| t.parse().ok())
        .expect("a time");
    assert!((0.5..4.0).contains(&at_s), "{died}");
    // The cycles up to the death are the run.
    let cycles = v["cycles"].as_u64().expect("cycles");
    assert!((500..4500).contains(&cycles), "{cycles} cycles");
    // The recording was finished: a strict reader opens it.
    let plot = Command::new(tita())
        .arg("plot")
        .arg(dir.join("run.mcap"))
        .output()
        .expect("tita plot");
    let err = String::from_utf8_lossy(&plot.stderr);
    assert!(plot.status.success(), "{err}");
    assert!(!err.contains("ends before its footer"), "{err}");
}

/// Ctrl-C on `tita` 1 s into a real-time stand: the services are stopped, `result.json` says
/// `interrupted`, the exit code is 130.
#[test]
fn an_interrupted_run_is_reported_as_interrupted() {
    let dir = scratch("interrupted");
    let run = LiveRun::start(
        &dir,
        &format!("e2e{}-interrupted", std::process::id()),
        &["stand", "--pace", "realtime", "--duration", "30"],
    );
    std::thread::sleep(Duration::from_secs(1));
    LiveRun::signal(run.pid(), libc::SIGINT);
    let (status, _, _) = run.finish();
    assert_eq!(status.code(), Some(130));
    let v = tests::result_json(&dir);
    assert_eq!(v["verdict"], "interrupted");
    let p = problems(&v);
    assert!(p.iter().any(|p| p.starts_with("interrupted")), "{p:?}");
    let cycles = v["cycles"].as_u64().expect("cycles");
    assert!((100..10_000).contains(&cycles), "{cycles} cycles");
}

/// A reach to a target below the planner's floor drives the gripper into the front of the
/// torso (J4..J6 held): the simulator measures the contact and the run fails naming it.
#[test]
fn an_arm_touching_the_torso_fails_the_run_by_name() {
    let dir = scratch("arm-contact");
    let out = tita_run_to(
        &dir,
        &format!("e2e{}-contact", std::process::id()),
        &["reach", "--target", "0.7,0,0.05"],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let v = tests::result_json(&dir);
    assert_eq!(v["verdict"], "fail");
    let contact = &v["faults"]["first_arm_contact"];
    assert_eq!(contact["touched"], "base_link", "{contact}");
    assert_eq!(contact["arm_link"], "gripper_base", "{contact}");
    // Measured: the first contact at 2.41 s, 212 cycles in contact.
    let cycles = v["faults"]["arm_contact_cycles"].as_u64().expect("cycles");
    assert!(cycles > 0, "{v}");
    let failures: Vec<String> = serde_json::from_value(v["failures"].clone()).expect("failures");
    assert!(
        failures
            .iter()
            .any(|f| f.starts_with("arm touched base_link at ") && f.contains("gripper_base")),
        "{failures:?}"
    );
}
