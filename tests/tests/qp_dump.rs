//! `tita run --dump-qp`: the planner's QPs as users get them, re-solved by an independent QP
//! solver (quadprog, from PyPI, in a virtual environment), and the dump's options checked
//! before anything starts. The real `tita`, `planner-svc` and `sim-svc` in private domains.

use std::path::Path;
use std::process::Command;

use serde_json::Value;
use tests::{
    num, oracle_python, scratch, tita, tita_run_short, whole_arm_config, workspace_binary,
    TOOL_DOWN_REACH,
};

const EVERY: u64 = 7;

/// The oracle's Python (`None`: skipped, see `tests::SKIP_UNAVAILABLE`).
fn quadprog() -> Option<std::path::PathBuf> {
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("qp-oracle-venv");
    oracle_python(&venv, &["quadprog==0.1.13", "numpy"])
}

/// Re-solves every record of `dump` with quadprog; returns the oracle's line per record.
fn resolve(python: &Path, dump: &Path) -> Vec<Value> {
    let out = Command::new(python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/oracle/resolve_qp.py"
        ))
        .arg(dump)
        .output()
        .expect("the oracle runs");
    assert!(
        out.status.success(),
        "resolve_qp.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).expect("oracle JSON"))
        .filter(|v| v.get("cycle").is_some())
        .collect()
}

/// Checks the oracle's verdict on each record: solved records must match (active set to
/// rounding, Clarabel to its tolerances), infeasible ones be infeasible. Returns the kinds.
fn check_verdicts(oracle: &[Value]) -> Vec<String> {
    let mut kinds = Vec::new();
    for r in oracle {
        let status = r["status"].as_str().expect("status");
        let verdict = r["oracle"].as_str().expect("oracle verdict");
        match status {
            "solved" | "almost-solved" => {
                assert_eq!(verdict, "solved", "{r}");
                let tol = if r["solver"] == "active-set" {
                    1e-9
                } else {
                    1e-5
                };
                let dx = num(r, &["max_abs_dx"]) / num(r, &["x_scale"]);
                assert!(dx <= tol, "solution differs by {dx:e}: {r}");
                assert!(num(r, &["cost_gap"]) <= tol, "cost differs: {r}");
            }
            "primal-infeasible" => assert_eq!(verdict, "infeasible", "{r}"),
            other => panic!("a dumped cycle the planner did not solve cleanly: {other}: {r}"),
        }
        kinds.push(r["kind"].as_str().expect("kind").to_owned());
    }
    kinds
}

/// Runs `args` with a dump of every `EVERY`th cycle and checks it against the oracle. Returns
/// the kinds of the records ("hard" / "soft").
fn dump_and_resolve(python: &Path, test: &str, args: &[&str]) -> Vec<String> {
    let dump = scratch(test).join("qp.jsonl");
    let dump_arg = dump.display().to_string();
    let every = EVERY.to_string();
    let mut all = args.to_vec();
    all.extend(["--dump-qp", &dump_arg, "--dump-qp-every", &every]);
    let v = tita_run_short(test, &all);

    // Every EVERY-th cycle, none missing: lockstep answers every state (and the planner may
    // answer a few more before it is stopped than the run recorded).
    let cycles = num(&v, &["cycles"]) as u64;
    let d = &v["artifacts"]["qp_dump"];
    let dumped = num(d, &["cycles"]) as u64;
    assert!(
        dumped >= cycles / EVERY,
        "{dumped} cycles dumped of {cycles}: {d}"
    );
    let text = std::fs::read_to_string(&dump).expect("dump");
    let labels: Vec<u64> = text
        .lines()
        .map(|l| {
            let r: Value = serde_json::from_str(l).expect("record JSON");
            r["cycle"].as_u64().expect("cycle")
        })
        .collect();
    assert_eq!(labels.len() as u64, num(d, &["records"]) as u64);
    let mut distinct = labels.clone();
    distinct.dedup();
    let expected: Vec<u64> = (1..=dumped).map(|k| k * EVERY).collect();
    assert_eq!(distinct, expected, "cycle labels");

    let oracle = resolve(python, &dump);
    assert_eq!(oracle.len(), labels.len());
    check_verdicts(&oracle)
}

#[test]
fn dumped_qps_re_solve_to_the_same_solution_with_an_independent_solver() {
    let Some(python) = quadprog() else {
        return;
    };
    // The paper reach in the default (auto) mode: hard problems.
    let kinds = dump_and_resolve(&python, "dump-reach", &["reach", "--duration", "4"]);
    assert!(kinds.iter().all(|k| k == "hard"), "{kinds:?}");
    // The EE task as a cost: soft problems.
    let kinds = dump_and_resolve(
        &python,
        "dump-soft",
        &["reach", "--duration", "3", "--mode", "soft"],
    );
    assert!(kinds.iter().all(|k| k == "soft"), "{kinds:?}");
    // The whole arm's problem through the service (`planner.problem = "whole-arm"`): a
    // tool-down reach, 10 variables, the roll's zero row.
    let test = "dump-whole-arm-service";
    let config = whole_arm_config();
    let mut args = vec!["reach", "--config", &config];
    args.extend(TOOL_DOWN_REACH);
    args.push("3");
    let kinds = dump_and_resolve(&python, test, &args);
    assert!(kinds.iter().all(|k| k == "hard"), "{kinds:?}");
    let text = std::fs::read_to_string(scratch(test).join("qp.jsonl")).expect("dump");
    let first: Value = serde_json::from_str(text.lines().next().expect("a record")).expect("json");
    assert_eq!(first["q"].as_array().expect("q").len(), 10);
}

/// The whole arm's planner (10 variables, the tool's position and orientation) on the kinematic
/// plant: the records of its QPs, written as `--dump-qp` writes them, over
/// a tool-down reach (roll free: zero rows), a tool-level reach, and a tool-down reach out of
/// the wrist's range (the orientation relaxed: the record is the cycle's second hard problem,
/// the orientation a cost, the position still an equality), re-solved by quadprog.
#[test]
fn whole_arm_qps_re_solve_to_the_same_solution_with_an_independent_solver() {
    use nalgebra::Rotation3;
    use planner_svc::orientation::OrientationMask;
    use planner_svc::planner::ToolOrientation;
    use planner_svc::plant::KinematicPlant;
    use planner_svc::{Planner, TaskRequest};
    use shared_types::config::Config;
    use shared_types::msg::TaskKind;

    let Some(python) = quadprog() else {
        return;
    };
    let cfg = Config::default();
    let down = Rotation3::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let level = Rotation3::from_euler_angles(0.0, std::f64::consts::FRAC_PI_2, 0.0);
    let reaches = [
        ([0.86, 0.0, 0.48], down, OrientationMask::POINT),
        ([0.86, 0.0, 0.63], level, OrientationMask::ALL),
        ([0.86, 0.0, 0.73], down, OrientationMask::POINT),
    ];
    let dump = scratch("dump-whole-arm").join("qp.jsonl");
    let mut lines = String::new();
    for (target_m, rotation, mask) in reaches {
        let mut planner = Planner::whole_arm(&cfg, tita_model::BUILTIN_URDF).expect("planner");
        let mut q0 = [0.0; planner_svc::qp::NQ_ARM];
        q0[..shared_types::NQ].copy_from_slice(&tita_model::home_configuration(&cfg.robot));
        let mut plant = KinematicPlant::at_rest(q0, cfg.timing.dt_s);
        planner
            .set_task(TaskRequest {
                id: 1,
                kind: TaskKind::Reach,
                target_m,
                duration_s: 3.0,
                mode: None,
                sent_s: None,
                orientation: Some(ToolOrientation { rotation, mask }),
            })
            .expect("task");
        for cycle in 1..=4000u64 {
            let out = planner.step(&plant.input()).expect("cycle");
            plant.apply(&out);
            if cycle % (EVERY * 3) == 0 {
                for r in planner.last_qp_records(cycle) {
                    lines.push_str(&r.to_json_line().expect("record"));
                    lines.push('\n');
                }
            }
        }
    }
    std::fs::write(&dump, &lines).expect("dump");
    let oracle = resolve(&python, &dump);
    assert_eq!(oracle.len(), lines.lines().count());
    let kinds = check_verdicts(&oracle);
    let infeasible = oracle
        .iter()
        .filter(|r| r["status"] == "primal-infeasible")
        .count();
    println!(
        "{} records of the whole arm's QPs re-solved ({} infeasible, {} soft)",
        oracle.len(),
        infeasible,
        kinds.iter().filter(|k| *k == "soft").count()
    );
    assert!(oracle.len() > 500);
    // Every record has the 10 variables.
    let first: Value = serde_json::from_str(lines.lines().next().expect("a record")).expect("json");
    assert_eq!(first["q"].as_array().expect("q").len(), 10);
}

fn failing(cmd: &mut Command) -> String {
    let out = cmd.output().expect("runs");
    assert!(!out.status.success(), "expected a failure");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_dump_options_are_refused_before_anything_starts() {
    let dir = scratch("dump-bad");
    let run = |args: &[&str]| {
        let mut c = Command::new(tita());
        c.arg("run").args(args).arg("--out").arg(&dir);
        c
    };
    let err = failing(&mut run(&["reach", "--dump-qp-every", "3"]));
    assert!(err.contains("--dump-qp"), "{err}");
    let err = failing(&mut run(&[
        "reach",
        "--dump-qp",
        "x.jsonl",
        "--dump-qp-every",
        "0",
    ]));
    assert!(err.contains("--dump-qp-every"), "{err}");
    let err = failing(&mut run(&[
        "reach",
        "--dump-qp",
        "/nonexistent-dir/qp.jsonl",
    ]));
    assert!(err.contains("--dump-qp /nonexistent-dir/qp.jsonl"), "{err}");
    // Refused before the services start: no run was recorded.
    assert!(!dir.join("run.csv").exists());

    // The planner service itself names the file it cannot create, before it serves.
    let planner = workspace_binary("planner-svc", "planner-svc");
    let err = failing(
        Command::new(planner)
            .args(["--domain", &format!("e2e{}-dumpbad", std::process::id())])
            .args(["--dump-qp", "/nonexistent-dir/qp.jsonl"]),
    );
    assert!(
        err.contains("creating the QP dump /nonexistent-dir/qp.jsonl"),
        "{err}"
    );
}
