//! `tita sweep` through the real `tita` binary and its worker processes: each target judged
//! as `tita run` judges it, the table the same to the byte whatever the workers and shards, a
//! study over a configuration key, an interrupted sweep resumed, a dead worker as a row, and
//! bad input refused before anything runs.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use tests::{num, scratch, tita, tita_run_to, LiveRun};
use tools::sweep::row::Row;
use tools::sweep::table::read_rows;

/// Environment variables of a `tita sweep`.
type Env<'a> = &'a [(&'a str, &'a str)];

fn sweep(args: &[&str], env: Env) -> Output {
    let mut cmd = Command::new(tita());
    cmd.arg("sweep").args(args);
    cmd.env_remove("JOB_COMPLETION_INDEX")
        .env_remove("SLURM_ARRAY_TASK_ID");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("tita sweep runs")
}

fn ok(out: &Output) -> String {
    let text = format!(
        "{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "tita sweep failed:\n{text}");
    text
}

fn path(p: &Path) -> &str {
    p.to_str().expect("UTF-8 path")
}

fn rows(dir: &Path) -> Vec<Row> {
    read_rows(&dir.join("sweep.csv")).expect("sweep.csv")
}

/// The files of a finished sweep that must match to the byte.
fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .expect("sweep folder")
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("sweep.") || n.starts_with("map-"))
        .collect();
    names.sort();
    names
        .into_iter()
        .map(|n| {
            let bytes = std::fs::read(dir.join(&n)).expect("read");
            (n, bytes)
        })
        .collect()
}

/// Rows of the journal an unfinished sweep keeps (its header excluded).
fn journal_rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("sweep.partial.csv"))
        .map_or(0, |t| t.lines().count().saturating_sub(1))
}

/// The paper's reach, a target beside it and one above the arm's reach: each row is what
/// `tita run` reports for the same target and duration (the services over shared memory,
/// lockstep), to the bit; the paper's limits hold; the unreachable target names its closest
/// point; the maps are drawn.
#[test]
fn each_target_is_judged_as_tita_run_judges_it() {
    let dir = scratch("sweep-judged");
    let list = dir.join("targets.csv");
    std::fs::write(
        &list,
        "name,x,y,z\npaper,2.0,0.0,0.8\nbeside,1.0,0.5,0.9\nhigh,1.0,0.0,2.5\n",
    )
    .expect("targets");
    let out_dir = dir.join("out");
    ok(&sweep(
        &[
            "--targets",
            path(&list),
            "--jobs",
            "2",
            "--out",
            path(&out_dir),
        ],
        &[],
    ));
    let r = rows(&out_dir);
    assert_eq!(r.len(), 3);
    let (paper, high) = (&r[0], &r[2]);
    assert_eq!([paper.x_m, paper.y_m, paper.z_m], [2.0, 0.0, 0.8]);
    for row in &r {
        assert_eq!(row.verdict, "pass", "{row:?}");
        assert!(!row.fell && row.failed_cycles == 0, "{row:?}");
    }
    // The paper's numbers (steady error 0.1 mm) and the regression bounds of the reach
    // (docs/testing.md: tracking 0.58 mm -> 1.5 mm, speed error 0.014 -> 0.035 m/s).
    assert!(paper.steady_error_max_m < 1e-4, "{paper:?}");
    assert!(paper.tracking_error_max_m < 1.5e-3, "{paper:?}");
    assert!(paper.speed_error_max_mps < 0.035, "{paper:?}");
    assert!(
        r[1].reachable == Some(true) && r[1].steady_error_max_m < 1e-4,
        "{:?}",
        r[1]
    );
    assert_eq!(high.reachable, Some(false), "{high:?}");
    let goal_z = high.goal_z_m.expect("the closest point");
    assert!(goal_z < 2.0, "{high:?}");
    assert!(high.steady_error_to_goal_max_m < 1e-4, "{high:?}");
    assert!(high.problems.contains("out of reach"), "{high:?}");

    // `tita run` on the paper's target for the same time.
    let run_dir = dir.join("run");
    let run = tita_run_to(
        &run_dir,
        &format!("e2e{}-sweep-judged", std::process::id()),
        &[
            "reach",
            "--target=2,0,0.8",
            "--duration",
            &paper.duration_s.to_string(),
            "--no-record",
        ],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let v = tests::result_json(&run_dir);
    let steady = tests::vec3(&v, &["ee", "steady_error_max_m"]);
    assert_eq!(
        paper.steady_error_max_m,
        steady.iter().fold(0.0f64, |a, b| a.max(*b))
    );
    assert_eq!(
        paper.tracking_error_max_m,
        num(&v, &["ee", "tracking_error_max_m"])
    );
    assert_eq!(
        paper.tracking_error_rms_m,
        num(&v, &["ee", "tracking_error_rms_m"])
    );
    assert_eq!(
        paper.speed_error_max_mps,
        num(&v, &["torso", "velocity_error_max_mps"])
    );
    assert_eq!(paper.pitch_max_rad, num(&v, &["torso", "pitch_max_rad"]));
    for map in ["map-xy.png", "map-xz.png"] {
        let png = std::fs::read(out_dir.join(map)).expect(map);
        assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000, "{map}");
    }
    assert!(!out_dir.join("sweep.partial.csv").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// Four shards (by `--shard`, by a Kubernetes Indexed Job's index, by a Slurm array's, one
/// worker each) merged give the files of the sweep run whole on two workers, to the byte.
#[test]
fn shards_merge_into_the_whole_sweep_byte_for_byte() {
    let dir = scratch("sweep-shards");
    let grid = "x=0.5:2:0.5,y=-0.4:0.4:0.8,z=0.8";
    let common = ["--grid", grid, "--duration", "4"];
    let whole = dir.join("whole");
    ok(&sweep(
        &[&common[..], &["--jobs", "2", "--out", path(&whole)]].concat(),
        &[],
    ));
    let shard = |k: usize| dir.join(format!("shard-{k}"));
    // The shard's arguments and environment: the index given, or an array task's.
    let layouts: [(&[&str], Env); 4] = [
        (&["--shard", "0/4"], &[]),
        (&["--shard-count", "4"], &[("JOB_COMPLETION_INDEX", "1")]),
        (&["--shard-count", "4"], &[("SLURM_ARRAY_TASK_ID", "2")]),
        (&["--shard", "3/4"], &[]),
    ];
    for (k, (args, env)) in layouts.iter().enumerate() {
        let out = shard(k);
        ok(&sweep(
            &[&common[..], args, &["--jobs", "1", "--out", path(&out)]].concat(),
            env,
        ));
    }
    let indexes: Vec<u64> = rows(&shard(1)).iter().map(|r| r.index).collect();
    assert_eq!(indexes, [1, 5]);
    // Not all shards: refused by name.
    let merged = dir.join("merged");
    let partial = Command::new(tita())
        .args([
            "sweep",
            "merge",
            path(&shard(0)),
            path(&shard(1)),
            "--out",
            path(&merged),
        ])
        .output()
        .expect("merge");
    let err = String::from_utf8_lossy(&partial.stderr);
    assert!(
        !partial.status.success() && err.contains("shards [2, 3] of 4 are missing"),
        "{err}"
    );
    let out = Command::new(tita())
        .args(["sweep", "merge"])
        .args((0..4).map(|k| shard(k).display().to_string()))
        .args(["--out", path(&merged)])
        .output()
        .expect("merge");
    ok(&out);
    let (w, m) = (files(&whole), files(&merged));
    assert_eq!(
        w.iter().map(|f| &f.0).collect::<Vec<_>>(),
        ["map-xy.png", "map-xz.png", "sweep.csv", "sweep.json"]
    );
    for ((name, a), (_, b)) in w.iter().zip(&m) {
        assert!(
            a == b,
            "{name} differs between the whole sweep and the merged shards"
        );
    }
    assert_eq!(rows(&whole).len(), 8);
    std::fs::remove_dir_all(&dir).ok();
}

/// A study of the trajectory's mean speed: every target once per value, each with its own
/// duration; one map per value; `tita sweep plot` redraws the maps from the table as they were.
#[test]
fn a_parameter_study_runs_every_target_per_value() {
    let dir = scratch("sweep-study");
    let out_dir = dir.join("out");
    ok(&sweep(
        &[
            "--grid",
            "x=1.5:2:0.5,y=0,z=0.8",
            "--set",
            "planner.trajectory.mean_speed_mps=0.25,0.5",
            "--out",
            path(&out_dir),
        ],
        &[],
    ));
    let r = rows(&out_dir);
    let values: Vec<&str> = r.iter().map(|r| r.value.as_str()).collect();
    assert_eq!(values, ["0.25", "0.5", "0.25", "0.5"]);
    // Half the speed, longer reaches (and longer runs).
    assert!(r[0].duration_s > r[1].duration_s + 1.0, "{r:?}");
    for row in &r {
        assert_eq!(row.verdict, "pass", "{row:?}");
    }
    let redrawn = dir.join("redrawn");
    let out = Command::new(tita())
        .args([
            "sweep",
            "plot",
            path(&out_dir.join("sweep.csv")),
            "--out",
            path(&redrawn),
        ])
        .output()
        .expect("plot");
    ok(&out);
    for map in ["map-xy-v0.png", "map-xz-v1.png"] {
        let (a, b) = (
            std::fs::read(out_dir.join(map)).expect(map),
            std::fs::read(redrawn.join(map)).expect(map),
        );
        assert!(a == b, "{map} redrawn differs");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A robot whose wheels cannot hold it up (0.5 N·m of the 48 the default allows) falls: its
/// row is a failed one that says so, beside the passing row of the default.
#[test]
fn a_robot_that_falls_is_a_failed_row() {
    let dir = scratch("sweep-fall");
    let out_dir = dir.join("out");
    ok(&sweep(
        &[
            "--grid",
            "x=2,y=0,z=0.8",
            "--set",
            "sim.wheel_torque_max_nm=48,0.5",
            "--out",
            path(&out_dir),
        ],
        &[],
    ));
    let r = rows(&out_dir);
    assert_eq!(r.len(), 2);
    assert!(r[0].verdict == "pass" && !r[0].fell, "{:?}", r[0]);
    assert!(r[1].verdict == "fail" && r[1].fell, "{:?}", r[1]);
    assert!(r[1].problems.starts_with("robot fell"), "{:?}", r[1]);
    std::fs::remove_dir_all(&dir).ok();
}

/// The children of `pid` (its worker processes), whichever of its threads started them.
fn children(pid: i32) -> Vec<i32> {
    let tasks = std::fs::read_dir(format!("/proc/{pid}/task")).expect("/proc");
    tasks
        .flatten()
        .flat_map(|t| {
            std::fs::read_to_string(t.path().join("children"))
                .unwrap_or_default()
                .split_whitespace()
                .filter_map(|p| p.parse().ok())
                .collect::<Vec<i32>>()
        })
        .collect()
}

fn start_sweep(args: &[&str]) -> std::process::Child {
    Command::new(tita())
        .arg("sweep")
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("tita sweep")
}

fn wait_for(what: &str, timeout: Duration, mut done: impl FnMut() -> bool) {
    let t0 = Instant::now();
    while !done() {
        assert!(t0.elapsed() < timeout, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Ctrl-C keeps the finished rows (exit 130); the folder then refuses a new sweep; `--resume`
/// runs the rest, and the table is the uninterrupted sweep's.
#[test]
fn an_interrupted_sweep_keeps_its_rows_and_resumes() {
    let dir = scratch("sweep-resume");
    let out_dir = dir.join("out");
    let args = [
        "--grid",
        "x=0.5:3:0.5,y=0,z=0.8",
        "--duration",
        "4",
        "--jobs",
        "1",
    ];
    let child = start_sweep(&[&args[..], &["--out", path(&out_dir)]].concat());
    wait_for("two rows", Duration::from_secs(120), || {
        journal_rows(&out_dir) >= 2
    });
    LiveRun::signal(child.id() as i32, libc::SIGINT);
    let out = child.wait_with_output().expect("tita sweep ends");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{err}");
    assert!(err.contains("--resume"), "{err}");
    let kept = journal_rows(&out_dir);
    assert!((2..6).contains(&kept), "{kept} rows kept");
    assert!(!out_dir.join("sweep.csv").exists());
    let again = sweep(&[&args[..], &["--out", path(&out_dir)]].concat(), &[]);
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        !again.status.success() && err.contains("unfinished sweep"),
        "{err}"
    );
    // Other arguments do not continue it.
    let other = sweep(
        &[
            "--grid",
            "x=0.5:3:0.5,y=0,z=0.9",
            "--duration",
            "4",
            "--resume",
            "--out",
            path(&out_dir),
        ],
        &[],
    );
    let err = String::from_utf8_lossy(&other.stderr);
    assert!(
        !other.status.success() && err.contains("other arguments"),
        "{err}"
    );
    let text = ok(&sweep(
        &[&args[..], &["--resume", "--out", path(&out_dir)]].concat(),
        &[],
    ));
    assert!(text.contains(&format!("({kept} done before)")), "{text}");
    let straight = dir.join("straight");
    ok(&sweep(
        &[&args[..], &["--out", path(&straight)]].concat(),
        &[],
    ));
    assert_eq!(files(&out_dir), files(&straight));
    std::fs::remove_dir_all(&dir).ok();
}

/// A worker killed under way (as the OOM killer would): its target is a failed row saying how
/// the worker died, the next target gets a new worker, no row is lost.
#[test]
fn a_worker_that_dies_is_a_row_never_a_lost_one() {
    let dir = scratch("sweep-kill");
    let out_dir = dir.join("out");
    let child = start_sweep(&[
        "--grid",
        "x=0.5:2:0.5,y=0,z=0.8",
        "--jobs",
        "1",
        "--out",
        path(&out_dir),
    ]);
    let pid = child.id() as i32;
    wait_for("the first row", Duration::from_secs(120), || {
        journal_rows(&out_dir) >= 1
    });
    let workers = children(pid);
    assert_eq!(workers.len(), 1, "{workers:?}");
    LiveRun::signal(workers[0], libc::SIGKILL);
    let out = child.wait_with_output().expect("tita sweep ends");
    let text = ok(&out);
    let r = rows(&out_dir);
    assert_eq!(
        r.iter().map(|r| r.index).collect::<Vec<_>>(),
        [0, 1, 2, 3],
        "{text}"
    );
    let dead: Vec<&Row> = r.iter().filter(|r| r.verdict == "fail").collect();
    assert_eq!(dead.len(), 1, "{r:?}");
    assert!(
        dead[0]
            .problems
            .contains("the worker died on this target (signal 9)"),
        "{:?}",
        dead[0]
    );
    assert_eq!(dead[0].reachable, None, "{:?}", dead[0]);
    assert!(
        r.iter().filter(|r| r.verdict == "pass").count() == 3,
        "{r:?}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Arguments, environment, what the error must say.
type Case<'a> = (Vec<&'a str>, Vec<(&'a str, &'a str)>, &'a str);

/// Each bad input gets an error naming it, a non-zero exit, and nothing is created.
#[test]
fn bad_input_is_refused_before_anything_runs() {
    let dir = scratch("sweep-bad");
    let file = dir.join("a-file");
    std::fs::write(&file, "").expect("file");
    let out_dir = dir.join("out");
    let under_file: PathBuf = file.join("out");
    let cases: Vec<Case> = vec![
        (
            vec!["--grid", "x=1:0:0.1,y=0,z=0.8"],
            vec![],
            "the grid is empty",
        ),
        (
            vec!["--grid", "x=0:99:1,y=0:99:1,z=0:10:1"],
            vec![],
            "pass --yes",
        ),
        (vec!["--grid", "x=1,y=0"], vec![], "no value for z"),
        (
            vec!["--grid", "x=60,y=0,z=0.8"],
            vec![],
            "task.max_target_distance_m",
        ),
        (
            vec![
                "--grid",
                "x=1,y=0,z=0.8",
                "--set",
                "planner.no_such_key=1,2",
            ],
            vec![],
            "unknown configuration key \"planner.no_such_key\"",
        ),
        (
            vec![
                "--grid",
                "x=1,y=0,z=0.8",
                "--set",
                "planner.trajectory.mean_speed_mps=0.3,-1",
            ],
            vec![],
            "--set planner.trajectory.mean_speed_mps=-1",
        ),
        (
            vec!["--grid", "x=1,y=0,z=0.8", "--shard", "4/4"],
            vec![],
            "must lie in 0..4",
        ),
        (
            vec!["--grid", "x=1,y=0,z=0.8", "--shard-count", "2"],
            vec![],
            "JOB_COMPLETION_INDEX",
        ),
        (
            vec!["--grid", "x=1,y=0,z=0.8", "--shard-count", "2"],
            vec![("SLURM_ARRAY_TASK_ID", "x")],
            "SLURM_ARRAY_TASK_ID \"x\" is not a whole number",
        ),
        (
            vec!["--grid", "x=1,y=0,z=0.8", "--duration", "-1"],
            vec![],
            "--duration",
        ),
        (
            vec!["--grid", "x=1,y=0,z=0.8", "--resume"],
            vec![],
            "no unfinished sweep",
        ),
        (
            vec!["--targets", "no-such.csv"],
            vec![],
            "--targets no-such.csv",
        ),
    ];
    for (args, env, expected) in cases {
        let out = sweep(&[&args[..], &["--out", path(&out_dir)]].concat(), &env);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains(expected),
            "{args:?}: expected {expected:?} in {err}"
        );
        assert!(!out_dir.exists(), "{args:?} created its folder");
    }
    let out = sweep(
        &["--grid", "x=1,y=0,z=0.8", "--out", path(&under_file)],
        &[],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("--out"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
