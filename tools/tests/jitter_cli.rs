//! `tita jitter` as a user runs it: every mode, short, through the real binary; the JSON
//! summaries' keys and their consistency. No timing thresholds: the machine decides the
//! numbers, these tests only check that they are measured, counted and reported coherently.
//! (The budget logic is unit-tested: whether a run misses a deadline is not deterministic.)

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Mutex;

use serde_json::Value;

/// The modes pin themselves to the same CPU under SCHED_FIFO: one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn json_path(name: &str) -> PathBuf {
    std::env::temp_dir().join(format!("tita-jitter-{}-{name}.json", std::process::id()))
}

/// Runs `tita jitter <args> --json F` and returns the parsed summary.
fn jitter(args: &[&str], name: &str) -> Value {
    let _one_at_a_time = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let path = json_path(name);
    let out = Command::new(env!("CARGO_BIN_EXE_tita"))
        .arg("jitter")
        .args(args)
        .arg("--json")
        .arg(&path)
        .output()
        .expect("tita runs");
    assert!(
        out.status.success(),
        "tita jitter {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let v = read_json(&path);
    std::fs::remove_file(&path).ok();
    v
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).expect("JSON written");
    serde_json::from_str(&text).expect("valid JSON")
}

/// The common keys, ordered percentiles, misses that add up.
fn check_common(v: &Value, mode: &str, measured: &[&str], not_measured: &[&str]) {
    assert_eq!(v["mode"], mode, "{v}");
    assert!(v["cycles"].as_u64().expect("cycles") > 0);
    assert!(v["period_us"].as_u64().expect("period_us") > 0);
    for flag in ["fifo", "pinned", "mlocked"] {
        assert!(v["rt"][flag].is_boolean(), "rt.{flag} in {v}");
    }
    for key in measured {
        let s = &v[*key];
        let p: Vec<f64> = ["min", "p50", "p90", "p99", "p999", "p9999", "max"]
            .iter()
            .map(|k| s[*k].as_f64().unwrap_or_else(|| panic!("{key}.{k} in {v}")))
            .collect();
        assert!(p.windows(2).all(|w| w[0] <= w[1]), "{key}: {p:?}");
        assert!(p[0] >= 0.0);
    }
    for key in not_measured {
        assert!(v[*key].is_null(), "{key} should be null in {v}");
    }
    let m = &v["misses"];
    let (total, wake, compute) = (
        m["total"].as_u64().expect("misses.total"),
        m["wake"].as_u64().expect("misses.wake"),
        m["compute"].as_u64().expect("misses.compute"),
    );
    assert_eq!(total, wake + compute, "{m}");
    assert!(total <= v["cycles"].as_u64().unwrap_or(0));
    // No budget given: every run passes.
    assert_eq!(v["verdict"], "pass");
}

#[test]
fn qp_times_every_cycle() {
    let v = jitter(&["qp", "--cycles", "2000"], "qp");
    check_common(
        &v,
        "qp",
        &["compute_us", "solve_us"],
        &["wake_us", "e2e_us"],
    );
    assert_eq!(v["cycles"], 2000);
    assert_eq!(v["misses"]["wake"], 0, "qp has no wake-up");
    let m = &v["cycle_modes"];
    let counted: u64 = ["hard", "soft", "relaxed", "fallback"]
        .iter()
        .map(|k| m[*k].as_u64().expect("mode count"))
        .sum();
    assert_eq!(counted, 2000);
    // The active-set default counts constraint additions and removals: zero in a cycle whose
    // optimum has no active bound, so only the sign is certain.
    assert!(v["iterations_mean"].as_f64().expect("iterations") >= 0.0);
    assert!(v["solver_fallbacks"].as_u64().is_some(), "{v}");
    // Real-time settings are opt-in for qp.
    assert_eq!(v["rt"]["pinned"], false);
    assert_eq!(v["problem"], "paper");
    // The synthetic workload of the cycle's median length, timed as often (its figures are
    // for the reader: no timing threshold here).
    assert!(
        v["synthetic_us"]["p50"].as_f64().expect("synthetic") > 0.0,
        "{v}"
    );
}

/// The whole arm's planner (10 variables) over its 6-D reach: every cycle solved, none by
/// the fallback, the problem named in the report.
#[test]
fn qp_times_the_whole_arm() {
    let v = jitter(
        &["qp", "--cycles", "3000", "--problem", "whole-arm"],
        "qp-whole-arm",
    );
    check_common(
        &v,
        "qp",
        &["compute_us", "solve_us"],
        &["wake_us", "e2e_us"],
    );
    assert_eq!(v["problem"], "whole-arm");
    assert_eq!(v["cycles"], 3000);
    let m = &v["cycle_modes"];
    assert_eq!(m["fallback"], 0, "{v}");
    assert_eq!(
        m["hard"].as_u64().expect("hard") + m["relaxed"].as_u64().expect("relaxed"),
        3000
    );
    assert_eq!(v["solver_fallbacks"], 0, "{v}");
}

#[test]
fn baseline_serves_every_deadline() {
    let v = jitter(&["baseline", "--cycles", "500"], "baseline");
    check_common(
        &v,
        "baseline",
        &["wake_us", "compute_us", "interval_us"],
        &["e2e_us"],
    );
    assert_eq!(v["cycles"], 500);
    assert_eq!(v["period_us"], 1000);
    assert!(v["skipped_deadlines"].is_u64());
}

#[test]
fn loop_paces_the_planner() {
    let v = jitter(&["loop", "--cycles", "500", "--period-us", "1000"], "loop");
    check_common(
        &v,
        "loop",
        &["wake_us", "compute_us", "interval_us"],
        &["e2e_us"],
    );
    assert_eq!(v["cycles"], 500);
    assert_eq!(v["wake_share_us"], 500.0);
}

#[test]
fn loop_duration_sets_the_cycle_count() {
    let v = jitter(
        &[
            "loop",
            "--duration",
            "0.1",
            "--period-us",
            "500",
            "--fifo-priority",
            "0",
        ],
        "loop-duration",
    );
    assert_eq!(v["cycles"], 200);
    assert_eq!(v["rt"]["fifo"], false, "priority 0 asks for no SCHED_FIFO");
}

#[test]
fn e2e_matches_commands_to_states() {
    // The services must sit next to tita, as they do after `cargo build`.
    let tita = PathBuf::from(env!("CARGO_BIN_EXE_tita"));
    let dir = tita.parent().expect("tita's folder");
    for (package, bin) in [("sim-svc", "sim-svc"), ("planner-svc", "planner-svc")] {
        let built = tests::workspace_binary(package, bin);
        assert_eq!(
            built.parent(),
            Some(dir),
            "{} not next to tita",
            built.display()
        );
    }
    let v = jitter(&["e2e", "--duration", "1"], "e2e");
    check_common(
        &v,
        "e2e",
        &[
            "e2e_us",
            "wake_us",
            "compute_us",
            "state_interval_us",
            "command_interval_us",
        ],
        &[],
    );
    let m = &v["misses"];
    assert!(
        v["unanswered_states"].as_u64().expect("unanswered")
            + v["late_answers"].as_u64().expect("late")
            == m["total"].as_u64().unwrap_or(u64::MAX),
        "{v}"
    );
    for svc in ["sim", "planner"] {
        assert!(v["services"][svc]["cpu"].is_u64(), "{v}");
    }
}

#[test]
fn bad_options_are_refused() {
    for args in [
        &["qp", "--cycles", "0"][..],
        &["loop", "--duration", "-1"],
        &["baseline", "--budget-ratio", "2"],
        &["loop", "--cycles", "5", "--duration", "1"],
        &["qp", "--problem", "seven"],
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_tita"))
            .arg("jitter")
            .args(args)
            .output()
            .expect("tita runs");
        assert!(!out.status.success(), "{args:?} accepted");
    }
}
