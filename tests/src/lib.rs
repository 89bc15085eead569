//! Helpers of the end-to-end tests in `tests/tests/`: they start the real binaries.
//!
//! Cargo hands integration tests only their own package's binaries (`CARGO_BIN_EXE_*`), so the
//! workspace binaries are looked up next to the test executable (`target/<profile>/deps/..` →
//! `target/<profile>/`) and built (same profile) once per test run when missing or older than
//! the test executable (a no-op build when fresh).

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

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
