//! Helpers of the end-to-end tests in `tests/tests/`: they start the real binaries.
//!
//! Cargo hands integration tests only their own package's binaries (`CARGO_BIN_EXE_*`), so the
//! workspace binaries are looked up next to the test executable (`target/<profile>/deps/..` →
//! `target/<profile>/`) and built (same profile) once per test run when missing or older than
//! the test executable (a no-op build when fresh).

pub mod alloc;

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

use serde_json::Value;

/// The executable `bin` of workspace package `package`, built if needed.
pub fn workspace_binary(package: &str, bin: &str) -> PathBuf {
    static BUILT: OnceLock<Mutex<HashMap<String, PathBuf>>> = OnceLock::new();
    let built = BUILT.get_or_init(|| Mutex::new(HashMap::new()));
    // One build at a time; a poisoned lock only means another test panicked.
    let mut built = built.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(p) = built.get(bin) {
        return p.clone();
    }
    let exe = std::env::current_exe().expect("test executable path");
    let deps = exe.parent().expect("deps directory");
    let profile_dir = deps.parent().expect("profile directory");
    let path = profile_dir.join(format!("{bin}{}", std::env::consts::EXE_SUFFIX));
    let modified = |p: &Path| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    let stale = match (modified(&path), modified(&exe)) {
        (Some(b), Some(e)) => b < e,
        _ => true,
    };
    if stale {
        let profile = profile_dir
            .file_name()
            .and_then(|n| n.to_str())
            .expect("profile directory name");
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
        let mut cmd = Command::new(cargo);
        // The whole workspace with its tests, exactly what `cargo test --workspace` builds:
        // the same feature resolution, so inside that run this is only a freshness check
        // (building `-p <package>` alone would resolve features differently and recompile).
        cmd.args(["build", "--workspace", "--bins", "--tests"])
            .current_dir(env!("CARGO_MANIFEST_DIR"));
        match profile {
            "debug" => {}
            "release" => {
                cmd.arg("--release");
            }
            other => {
                cmd.args(["--profile", other]);
            }
        }
        let status = cmd.status().expect("running cargo build");
        assert!(
            status.success(),
            "cargo build -p {package} --bin {bin} failed"
        );
    }
    assert!(path.exists(), "{} missing after the build", path.display());
    built.insert(bin.to_owned(), path.clone());
    path
}

pub fn tita() -> PathBuf {
    // `tita run` starts the services found next to it: build them too.
    workspace_binary("planner-svc", "planner-svc");
    workspace_binary("sim-svc", "sim-svc");
    workspace_binary("robot-bridge", "robot-bridge");
    workspace_binary("robot-emulator", "robot-emulator");
    workspace_binary("tools", "tita")
}

pub fn scratch(test: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tita-e2e-{}-{test}", std::process::id()));
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// The whole arm's preset, `config/whole-arm.toml` (the problem `"whole-arm"` and the base's
/// lateral bleed), as users pass it to `--config`; its path.
pub fn whole_arm_config() -> String {
    concat!(env!("CARGO_MANIFEST_DIR"), "/../config/whole-arm.toml").to_owned()
}

/// `tita run` arguments after `--config`: a reach ahead and down with the tool pointing down,
/// its roll free (the whole arm's problem).
pub const TOOL_DOWN_REACH: [&str; 7] = [
    "--target",
    "1.0,0,0.5",
    "--orientation",
    "0,3.14159265358979,0",
    "--orientation-mask",
    "point",
    "--duration",
];

/// A scenario file in the test's scratch folder: the gripper opened to 50 mm at 2 N m, held
/// 0.5 s, then closed to `close_to_m` at the default effort; each grip times out after 5 s.
pub fn grip_scenario(test: &str, close_to_m: f64) -> PathBuf {
    let file = scratch(test).join("grip.toml");
    std::fs::write(
        &file,
        format!(
            "[[step]]\ngrip = {{ width_m = 0.05, effort_nm = 2.0, timeout_s = 5 }}\n\
             [[step]]\nhold = {{ seconds = 0.5 }}\n\
             [[step]]\ngrip = {{ width_m = {close_to_m:?}, timeout_s = 5 }}\n"
        ),
    )
    .expect("scenario");
    file
}

/// The post of [`grasp_scene`]: 20 mm across, m.
pub const POST_DIAMETER_M: f64 = 0.02;

/// A post to grasp and the scenario that grasps it, in `test`'s scratch folder: the whole arm's
/// preset with a fixed upright cylinder ([`POST_DIAMETER_M`] across, on the ground, its top
/// 10 mm above the tool point's target (1.0, 0, 0.5)); the gripper opened to 50 mm, the tool
/// brought down over the post with the fingers opening across the robot's path, then closed at
/// 2.5 N m and held; `extra` is appended to the configuration. The configuration's and the
/// scenario's paths.
pub fn grasp_scene(test: &str, extra: &str) -> (String, PathBuf) {
    let dir = scratch(test);
    let config = dir.join("post.toml");
    let preset = std::fs::read_to_string(whole_arm_config()).expect("the preset");
    let [x, y, z] = [1.0, 0.0, 0.5];
    let top_m: f64 = z + 0.01;
    std::fs::write(
        &config,
        format!(
            "{preset}\n[[sim.objects]]\nname = \"post\"\nshape = \"cylinder\"\n\
             size_m = [{d:?}, {d:?}, {top_m:?}]\nposition_m = [{x:?}, {y:?}, {c:?}]\n{extra}",
            d = POST_DIAMETER_M,
            c = top_m / 2.0
        ),
    )
    .expect("config");
    let scenario = dir.join("grasp.toml");
    std::fs::write(
        &scenario,
        format!(
            "[[step]]\ngrip = {{ width_m = 0.05, effort_nm = 2.0, timeout_s = 5 }}\n\
             [[step]]\nreach = {{ target = [{x:?}, {y:?}, {z:?}], \
             orientation = [0.0, 3.14159265358979, 0.0], duration_s = 3, timeout_s = 10 }}\n\
             [[step]]\ngrip = {{ width_m = 0.0, effort_nm = 2.5, timeout_s = 5 }}\n\
             [[step]]\nhold = {{ seconds = 0.5 }}\n"
        ),
    )
    .expect("scenario");
    (config.display().to_string(), scenario)
}

/// The run of [`grasp_scene`] grasped the post: every step passed, the closing grip settled
/// on a stall ("holding something") after the fingers ran from 50 mm onto the post, and the
/// opening stayed at the post's width to the end; `what` names the gripper measured.
pub fn assert_grasped(run: &TitaRun, what: &str) {
    assert!(run.success, "{}\n{}", run.stdout, run.stderr);
    let r = &run.result;
    assert_eq!(r["verdict"], "pass", "{}", run.stdout);
    let steps = r["steps"].as_array().expect("steps");
    for s in steps {
        assert_eq!(s["verdict"], "pass", "{s}");
    }
    let grasp = &steps[2];
    let reason = grasp["reason"].as_str().unwrap_or_default();
    assert!(reason.contains("holding something"), "{grasp}");
    let settled = num(grasp, &["settled_s"]);
    let took = settled - num(grasp, &["start_s"]);
    let cols = run_columns(r);
    let (t, width) = (&cols["time_s"], &cols["gripper_width_m"]);
    let held: Vec<f64> = t
        .iter()
        .zip(width)
        .filter(|(&t, _)| t >= settled)
        .map(|(_, &w)| w)
        .collect();
    assert!(!held.is_empty(), "no opening measured after the grasp");
    let (lo, hi) = held
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &w| {
            (a.min(w), b.max(w))
        });
    println!(
        "{what}: grasped {took:.3} s after closing; held at {:.2}..{:.2} mm on the {:.0} mm post",
        lo * 1e3,
        hi * 1e3,
        POST_DIAMETER_M * 1e3
    );
    // 50 mm down to about 20 mm at 0.2 m/s of opening: 0.15 s, then the stall time.
    assert!((0.15..=0.6).contains(&took), "{took}: {grasp}");
    assert!(
        lo >= POST_DIAMETER_M - 4e-3 && hi <= POST_DIAMETER_M + 1e-3,
        "held at {lo}..{hi}"
    );
}

/// The `result.json` a run wrote into `dir`.
pub fn result_json(dir: &Path) -> Value {
    let text = std::fs::read_to_string(dir.join("result.json")).expect("result.json");
    serde_json::from_str(&text).expect("JSON")
}

/// Runs `tita run ARGS --domain DOMAIN --out DIR` and returns what it gave.
pub fn tita_run_to(dir: &Path, domain: &str, args: &[&str]) -> std::process::Output {
    Command::new(tita())
        .arg("run")
        .args(args)
        .args(["--domain", domain, "--out"])
        .arg(dir)
        .output()
        .expect("tita runs")
}

/// Runs `tita run` with `args` and returns its result JSON.
pub fn tita_run(test: &str, args: &[&str]) -> Value {
    let run = tita_run_in(None, test, args);
    assert!(
        run.success,
        "tita run failed:\n{}\n{}",
        run.stdout, run.stderr
    );
    run.result
}

/// Runs `tita run` with `args`, a run shorter than its plan plus the steady window on purpose
/// (a test of something other than the verdict), and returns its result JSON: the verdict must
/// be `pass` or `incomplete` (exit code 3), nothing else.
pub fn tita_run_short(test: &str, args: &[&str]) -> Value {
    let run = tita_run_in(None, test, args);
    let verdict = run.result["verdict"].as_str().unwrap_or_default();
    assert!(
        (run.success && verdict == "pass") || (run.code == Some(3) && verdict == "incomplete"),
        "tita run failed (exit {:?}, verdict {verdict:?}):\n{}\n{}",
        run.code,
        run.stdout,
        run.stderr
    );
    run.result
}

/// What a `tita run` gave.
#[derive(Debug)]
pub struct TitaRun {
    pub success: bool,
    /// The exit code (`None`: killed by a signal).
    pub code: Option<i32>,
    pub stdout: String,
    pub stderr: String,
    /// The result JSON (written for a failed verdict too).
    pub result: Value,
}

/// Runs `tita run` with `args`, inside the network namespace `netns` if given, and returns
/// its exit, output and result JSON (which must exist, with its artifacts).
pub fn tita_run_in(netns: Option<&NetNs>, test: &str, args: &[&str]) -> TitaRun {
    let dir = scratch(test);
    let json = dir.join("result.json");
    let domain = format!("e2e{}-{test}", std::process::id());
    let mut cmd = match netns {
        Some(ns) => {
            let mut c = Command::new("ip");
            c.args(["netns", "exec", ns.name()]).arg(tita());
            c
        }
        None => Command::new(tita()),
    };
    let out = cmd
        .arg("run")
        .args(args)
        .args(["--domain", &domain, "--out"])
        .arg(&dir)
        .arg("--json")
        .arg(&json)
        .output()
        .expect("tita runs");
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    println!("{stdout}");
    let text = std::fs::read_to_string(&json)
        .unwrap_or_else(|e| panic!("no result JSON ({e}):\n{stdout}\n{stderr}"));
    let v: Value = serde_json::from_str(&text).expect("valid JSON");
    for key in ["plot", "csv"] {
        let p = v["artifacts"][key].as_str().expect("artifact path");
        assert!(
            std::fs::metadata(p).map(|m| m.len() > 0).unwrap_or(false),
            "{key}: {p}"
        );
    }
    TitaRun {
        success: out.status.success(),
        code: out.status.code(),
        stdout,
        stderr,
        result: v,
    }
}

pub fn num(v: &Value, path: &[&str]) -> f64 {
    let mut cur = v;
    for k in path {
        cur = &cur[*k];
    }
    cur.as_f64()
        .unwrap_or_else(|| panic!("{path:?} is not a number: {cur}"))
}

pub fn vec3(v: &Value, path: &[&str]) -> [f64; 3] {
    let mut cur = v;
    for k in path {
        cur = &cur[*k];
    }
    let a: Vec<f64> = serde_json::from_value(cur.clone()).expect("3 numbers");
    [a[0], a[1], a[2]]
}

/// The columns of a run's `run.csv` by name (the `artifacts.csv` of its result JSON).
pub fn run_columns(v: &Value) -> HashMap<String, Vec<f64>> {
    let path = v["artifacts"]["csv"].as_str().expect("csv path");
    let text = std::fs::read_to_string(path).expect("run.csv");
    let mut lines = text.lines();
    let names: Vec<String> = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_owned)
        .collect();
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); names.len()];
    for line in lines {
        for (c, field) in cols.iter_mut().zip(line.split(',')) {
            c.push(field.parse().unwrap_or(f64::NAN));
        }
    }
    names.into_iter().zip(cols).collect()
}

/// The environment variable that turns a missing prerequisite of a test (root for a network
/// namespace, Python and PyPI for an oracle) from a failure into a skip with the same message.
pub const SKIP_UNAVAILABLE: &str = "TITA_TESTS_SKIP_UNAVAILABLE";

/// A prerequisite of the calling test is missing: panics with `why`, or, with
/// [`SKIP_UNAVAILABLE`] set, says so and returns `None` (the test then returns).
pub fn unavailable<T>(why: &str) -> Option<T> {
    if std::env::var_os(SKIP_UNAVAILABLE).is_some() {
        println!("skipped ({SKIP_UNAVAILABLE} is set): {why}");
        None
    } else {
        panic!("{why} (set {SKIP_UNAVAILABLE}=1 to skip such tests instead)");
    }
}

/// The Python of the virtual environment `venv` holding `requirements` from PyPI (test
/// oracles), created on first use by `scripts/oracle_venv.sh`; `None` (after saying why) when
/// they cannot be installed and [`SKIP_UNAVAILABLE`] is set.
pub fn oracle_python(venv: &Path, requirements: &[&str]) -> Option<PathBuf> {
    let out = Command::new("bash")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scripts/oracle_venv.sh"
        ))
        .arg(venv)
        .args(requirements)
        .output();
    match out {
        Ok(out) if out.status.success() => {
            Some(PathBuf::from(String::from_utf8_lossy(&out.stdout).trim()))
        }
        Ok(out) => unavailable(&format!(
            "the test needs the Python oracles {requirements:?} from PyPI, which could not be \
             installed: {}",
            String::from_utf8_lossy(&out.stderr).trim()
        )),
        Err(e) => unavailable(&format!(
            "the test needs bash to install the Python oracles {requirements:?}: {e}"
        )),
    }
}

/// The directory an outer test handed to the test that runs inside its network namespace
/// ([`NetNs::run_ignored_test`] sets the variable `env`); `None`, after saying so, when the
/// test was started on its own (`cargo test -- --ignored`): it skips, naming the outer test
/// that runs it.
pub fn inside_namespace(env: &str, outer: &str) -> Option<PathBuf> {
    match std::env::var_os(env) {
        Some(dir) => Some(PathBuf::from(dir)),
        None => {
            println!(
                "skipped: this test runs inside the private network namespace that `{outer}` \
                 creates (as root) and only there ({env} is not set)"
            );
            None
        }
    }
}

/// A network namespace of its own with only `lo` up, deleted on drop: the DDS tests run their
/// participants inside one, so no packet leaves the loopback interface. Needs root and iproute2;
/// panics naming what is missing.
#[derive(Debug)]
pub struct NetNs(String);

impl NetNs {
    /// A new namespace named after `prefix`, this process and the clock; `None` (after
    /// saying why) when it cannot be made and [`SKIP_UNAVAILABLE`] is set.
    pub fn create(prefix: &str) -> Option<Self> {
        let ip_ok = Command::new("ip")
            .arg("-V")
            .output()
            .is_ok_and(|o| o.status.success());
        if !ip_ok {
            return unavailable("the test needs iproute2 (`ip`) to create a network namespace");
        }
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let name = format!("{prefix}-{}-{}", std::process::id(), nanos % 1_000_000_000);
        let run = |args: &[&str]| -> Result<(), String> {
            let out = Command::new("ip")
                .args(args)
                .output()
                .map_err(|e| e.to_string())?;
            if out.status.success() {
                Ok(())
            } else {
                Err(format!(
                    "`ip {}` failed (the test needs root to create a network namespace): {}",
                    args.join(" "),
                    String::from_utf8_lossy(&out.stderr).trim()
                ))
            }
        };
        if let Err(why) = run(&["netns", "add", &name]) {
            return unavailable(&why);
        }
        let ns = NetNs(name);
        if let Err(why) = run(&["-n", ns.name(), "link", "set", "lo", "up"]) {
            return unavailable(&why);
        }
        Some(ns)
    }

    /// The namespace's name (for `ip -n NAME`, `ip netns exec NAME`).
    pub fn name(&self) -> &str {
        &self.0
    }

    /// Runs `test`, an `#[ignore]`d test of the calling test binary, inside the namespace
    /// with the environment variable `env` set; panics unless it ran and passed. Its output
    /// is printed.
    pub fn run_ignored_test(&self, test: &str, env: (&str, &Path)) {
        let out = Command::new("ip")
            .args(["netns", "exec", self.name()])
            .arg(std::env::current_exe().expect("test binary"))
            .args([
                test,
                "--exact",
                "--ignored",
                "--nocapture",
                "--test-threads=1",
            ])
            .env(env.0, env.1)
            .output()
            .expect("ip netns exec runs the test binary");
        let stdout = String::from_utf8_lossy(&out.stdout);
        println!("{stdout}");
        eprintln!("{}", String::from_utf8_lossy(&out.stderr));
        assert!(out.status.success(), "{test} failed inside the namespace");
        assert!(stdout.contains("1 passed"), "{test} did not run");
    }
}

impl Drop for NetNs {
    fn drop(&mut self) {
        let _ = Command::new("ip")
            .args(["netns", "delete", &self.0])
            .status();
    }
}

/// A `tita run` started in the background, for tests that act on it while it runs (signals to
/// it or to its services).
pub struct LiveRun {
    child: std::process::Child,
    stdout: std::process::ChildStdout,
    /// The first line `tita run` printed: the domain and its services' pids.
    pub first_line: String,
}

impl LiveRun {
    /// Starts `tita run ARGS --domain DOMAIN --out DIR` and waits for its first line.
    pub fn start(dir: &Path, domain: &str, args: &[&str]) -> Self {
        Self::start_in(None, dir, domain, args)
    }

    /// [`Self::start`] inside the network namespace `netns` if given (`ip netns exec` execs
    /// `tita`: the pid stays `tita`'s).
    pub fn start_in(netns: Option<&NetNs>, dir: &Path, domain: &str, args: &[&str]) -> Self {
        let mut cmd = match netns {
            Some(ns) => {
                let mut c = Command::new("ip");
                c.args(["netns", "exec", ns.name()]).arg(tita());
                c
            }
            None => Command::new(tita()),
        };
        let mut child = cmd
            .arg("run")
            .args(args)
            .args(["--domain", domain, "--out"])
            .arg(dir)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("tita run");
        let mut stdout = child.stdout.take().expect("stdout");
        let mut line = Vec::new();
        let mut byte = [0u8; 1];
        while std::io::Read::read(&mut stdout, &mut byte).expect("read") == 1 && byte[0] != b'\n' {
            line.push(byte[0]);
        }
        Self {
            child,
            stdout,
            first_line: String::from_utf8_lossy(&line).into_owned(),
        }
    }

    /// The pid of `service` (`planner-svc`, `sim-svc`, …) as the first line names it.
    pub fn pid_of(&self, service: &str) -> i32 {
        self.first_line
            .split(&format!("{service} (pid "))
            .nth(1)
            .and_then(|r| r.split(')').next())
            .and_then(|p| p.parse().ok())
            .unwrap_or_else(|| panic!("no {service} pid in {:?}", self.first_line))
    }

    /// The pid of `tita` itself.
    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    /// Sends `signal` to `pid`.
    pub fn signal(pid: i32, signal: i32) {
        // SAFETY: a plain kill(2) to a process this test's run started.
        let rc = unsafe { libc::kill(pid, signal) };
        assert_eq!(rc, 0, "kill({pid}, {signal})");
    }

    /// Waits for `tita` to end: its exit, then everything it printed (stdout after the first
    /// line, and stderr).
    pub fn finish(mut self) -> (std::process::ExitStatus, String, String) {
        let mut rest = String::new();
        std::io::Read::read_to_string(&mut self.stdout, &mut rest).expect("stdout");
        let mut err = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            std::io::Read::read_to_string(&mut e, &mut err).expect("stderr");
        }
        let status = self.child.wait().expect("tita ends");
        println!("{}\n{rest}\n{err}", self.first_line);
        (status, rest, err)
    }
}
