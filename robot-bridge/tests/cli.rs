//! The binary's command line: every option documented, bad input refused before anything
//! starts, with a message naming the problem.

use std::process::{Command, Output};

fn bridge(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_robot-bridge"))
        .args(args)
        .env("RUST_LOG", "warn")
        .output()
        .expect("robot-bridge runs")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn help_documents_every_option() {
    let o = bridge(&["--help"]);
    assert!(o.status.success());
    let help = String::from_utf8_lossy(&o.stdout);
    for opt in [
        "--config",
        "--domain",
        "--pace",
        "--can-interface",
        "--dry-run",
        "--can-udp",
        "--ros-domain-id",
        "--namespace",
        "--loopback-only",
        "--disable-on-exit",
        "--duration",
        "--stats",
    ] {
        assert!(help.contains(opt), "{opt} missing from --help");
    }
    // What it does at start, on a fault and on exit.
    for what in [
        "At start",
        "fault",
        "On exit",
        "SIGUSR1",
        "ip link set can0 up",
    ] {
        assert!(help.contains(what), "{what:?} missing from --help");
    }
}

#[test]
fn lockstep_is_refused() {
    let o = bridge(&["--pace", "lockstep", "--dry-run", "/dev/null"]);
    assert_eq!(o.status.code(), Some(1));
    assert!(stderr(&o).contains("--pace lockstep"), "{}", stderr(&o));
}

#[test]
fn a_missing_can_interface_is_named() {
    // No such interface anywhere (and this machine has no CAN support at all).
    let o = bridge(&[
        "--can-interface",
        "tita_nocan9",
        "--domain",
        "bridge-cli-nocan",
    ]);
    assert_eq!(o.status.code(), Some(1));
    let e = stderr(&o);
    assert!(e.contains("\"tita_nocan9\""), "{e}");
    assert!(e.contains("ip link set tita_nocan9 up"), "{e}");
}

#[test]
fn bad_configuration_and_options_are_named() {
    let dir = std::env::temp_dir().join(format!("robot-bridge-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch");
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[bridge.arm]\nspeed_percent = 0\n").expect("write");
    let unknown = dir.join("unknown.toml");
    std::fs::write(&unknown, "[bridge.arm]\nspeed = 5\n").expect("write");
    let bad = bad.to_string_lossy().into_owned();
    let unknown = unknown.to_string_lossy().into_owned();
    // Torso heights up to 0.45 m: body heights up to 0.3575 m, the TITA takes at most 0.3 m.
    let high = dir.join("high.toml");
    std::fs::write(&high, "[robot]\nheight_range_m = [0.25, 0.45]\n").expect("write");
    let high = high.to_string_lossy().into_owned();
    for (args, want) in [
        (vec!["--config", &bad], "bridge.arm.speed_percent"),
        (vec!["--config", &unknown], "speed"),
        (
            vec!["--config", &high, "--can-interface", "tita_nocan9"],
            "bridge.base.body_height_range_m",
        ),
        (
            vec!["--config", "/nonexistent/bridge.toml"],
            "/nonexistent/bridge.toml",
        ),
        (vec!["--namespace", "/tita"], "bridge.base.namespace"),
        (vec!["--ros-domain-id", "300"], "bridge.base.domain_id"),
        (vec!["--can-interface", "can 0"], "bridge.arm.interface"),
        (vec!["--can-udp", "127.0.0.1:1"], "LOCAL,PEER"),
        (vec!["--duration", "0"], "positive number of seconds"),
        (
            vec!["--dry-run", "/nonexistent/dir/arm.log"],
            "/nonexistent/dir/arm.log",
        ),
    ] {
        let o = bridge(&args);
        assert!(!o.status.success(), "{args:?} accepted");
        let e = stderr(&o);
        assert!(e.contains(want), "{args:?}: {e}");
        assert!(!e.contains("panicked"), "{args:?}: {e}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
