//! `tita run --dump-qp`: the planner's QPs as users get them, re-solved by an independent QP
//! solver (quadprog, from PyPI, in a virtual environment), and the dump's options checked
//! before anything starts. The real `tita`, `planner-svc` and `sim-svc` in private domains.

use std::path::Path;
use std::process::Command;

use serde_json::Value;
use tests::{num, oracle_python, scratch, tita, tita_run_short, workspace_binary};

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
    let mut kinds = Vec::new();
    for r in &oracle {
        let status = r["status"].as_str().expect("status");
        let verdict = r["oracle"].as_str().expect("oracle verdict");
        match status {
            "solved" | "almost-solved" => {
                assert_eq!(verdict, "solved", "{r}");
                // The active-set solver is exact to rounding; Clarabel (a fallback) to its
                // tolerances.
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
