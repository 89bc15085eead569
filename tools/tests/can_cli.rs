//! `tita can` as a user runs it: the real binary, its candump lines, its JSON, its errors.

use std::path::PathBuf;
use std::process::Command;

use piper_can::codec::{self, ArmErrorBits, ArmStatus, ArmStatusCode, CtrlMode, Message, MoveMode};
use piper_can::transport::candump::{self, Timestamp};
use piper_can::CanFrame;

fn tita(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tita"))
        .args(args)
        .output()
        .expect("tita runs")
}

fn temp_file(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("tita-can-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write");
    p
}

fn json_lines(out: &std::process::Output) -> Vec<serde_json::Value> {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("one JSON object per line"))
        .collect()
}

#[test]
fn encoded_joints_decode_back() {
    let q = [0.5, -0.3, 1.234567, -2.0, 0.0001, 3.0];
    let arg = q.map(|x| x.to_string()).join(",");
    let out = tita(&["can", "encode", "joints", "--rad", &arg, "--time", "12.25"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("utf-8");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 3);
    // The documented worked example: J1 = 0.5 rad, J2 = -0.3 rad.
    assert_eq!(lines[0], "(12.250000) can0 155#00006FE8FFFFBCDB");
    for (line, id) in lines.iter().zip([0x155, 0x156, 0x157]) {
        let e = candump::parse_line(line).expect("candump line");
        assert_eq!(e.frame.id(), id);
    }

    let log = temp_file("encoded.log", &text);
    let v = json_lines(&tita(&["can", "decode", log.to_str().unwrap(), "--json"]));
    assert_eq!(v.len(), 4, "3 frames and the summary");
    assert_eq!(v[0]["message"]["kind"], "joint_target");
    assert_eq!(v[0]["id"], "0x155");
    let s = &v[3]["summary"];
    assert_eq!(s["frames"], 3);
    assert_eq!(s["arm_q_source"], "target");
    let arm_q: Vec<f64> = serde_json::from_value(s["arm_q_rad"].clone()).expect("6 numbers");
    assert_eq!(arm_q.len(), 6);
    // 0.001 degree quantisation: within half a unit.
    let half_unit = 0.5 / codec::MILLIDEG_PER_RAD + 1e-12;
    for (got, want) in arm_q.iter().zip(q) {
        assert!((got - want).abs() <= half_unit, "{got} vs {want}");
    }
    assert!(s["arm_status"].is_null());
}

#[test]
fn decodes_feedback_status_and_bad_frames() {
    let mut text = String::new();
    let mut line = |t_us: u64, f: CanFrame| {
        let mut buf = Vec::new();
        let ts = Timestamp {
            secs: 100 + t_us / 1_000_000,
            micros: (t_us % 1_000_000) as u32,
        };
        candump::write_line(&mut buf, ts, "can0", &f).expect("format");
        text.push_str(std::str::from_utf8(&buf).expect("utf-8"));
    };
    let fb = [12_345, 90_000, -45_000, 1_000, -2_000, 3_000];
    for (k, m) in codec::joint_targets(fb).iter().enumerate() {
        // The same angles as feedback frames (0x2A5..0x2A7).
        let Message::JointTarget(j) = m else {
            unreachable!()
        };
        line(1000 * k as u64, codec::encode(&Message::JointFeedback(*j)));
    }
    line(
        5000,
        codec::encode(&Message::ArmStatus(ArmStatus {
            ctrl_mode: CtrlMode::CAN,
            status: ArmStatusCode::TARGET_OVER_LIMIT,
            mode_feed: MoveMode::MOVE_J,
            teach_status: 0,
            motion_status: 1,
            trajectory_number: 0,
            errors: ArmErrorBits(1 << 9),
        })),
    );
    line(6000, CanFrame::standard(0x2A9, [0; 8]).unwrap());
    line(7000, CanFrame::new(0x2A5, false, &[1, 2, 3]).unwrap());
    line(10_000, codec::encode(&codec::joint_targets([0; 6])[0]));
    let log = temp_file("feedback.log", &text);

    let v = json_lines(&tita(&["can", "decode", log.to_str().unwrap(), "--json"]));
    assert_eq!(v.len(), 8);
    assert_eq!(v[3]["message"]["status"], 4);
    assert!(v[4]["error"].as_str().unwrap().contains("0x2A9"));
    assert!(v[5]["error"].as_str().unwrap().contains("3 data bytes"));
    let s = &v[7]["summary"];
    assert_eq!(s["frames"], 7);
    assert_eq!(s["decoded"], 5);
    assert_eq!(s["unknown"], 1);
    assert_eq!(s["invalid"], 1);
    assert_eq!(s["by_id"]["0x2A5"], 2);
    assert_eq!(s["arm_q_source"], "feedback");
    let arm_q: Vec<f64> = serde_json::from_value(s["arm_q_rad"].clone()).expect("6 numbers");
    for (got, md) in arm_q.iter().zip(fb) {
        assert!((got - codec::millideg_to_rad(md)).abs() < 1e-12);
    }
    assert_eq!(s["arm_status"]["status"], 4);
    assert_eq!(s["arm_status"]["status_name"], "target over limit");
    assert_eq!(
        s["arm_status"]["angle_limit_joints"],
        serde_json::json!([2])
    );
    assert!((s["duration_s"].as_f64().unwrap() - 0.010).abs() < 1e-9);

    // The text form names the same things.
    let out = tita(&["can", "decode", log.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("joint feedback J1 12.345° J2 90.000°"),
        "{text}"
    );
    assert!(
        text.contains("7 frames (5 decoded, 1 unknown id, 1 invalid)"),
        "{text}"
    );
    assert!(
        text.contains("arm status: target over limit (0x04)"),
        "{text}"
    );
}

#[test]
fn can_reports_bad_input() {
    let bad_log = temp_file(
        "bad.log",
        "(1.000000) can0 155#00006FE8FFFFBCDB\nnot a frame\n",
    );
    let bad_log = bad_log.to_str().unwrap().to_owned();
    for (args, needle) in [
        (
            vec!["can", "encode", "joints", "--rad", "0,0,0,0,0"],
            "6 comma-separated",
        ),
        (
            vec!["can", "encode", "joints", "--rad", "0,0,x,0,0,0"],
            "J3 (\"x\") is not a number",
        ),
        (
            vec!["can", "encode", "joints", "--rad", "0,0,0,nan,0,0"],
            "J4 (nan) is not finite",
        ),
        (
            vec!["can", "encode", "joints", "--rad", "0,0,0,0,0,1e9"],
            "does not fit",
        ),
        (
            vec![
                "can",
                "encode",
                "joints",
                "--rad",
                "0,0,0,0,0,0",
                "--time",
                "-1",
            ],
            "--time",
        ),
        (
            vec!["can", "decode", "/nonexistent/x.log"],
            "cannot open CAN log",
        ),
        (
            vec!["can", "decode", bad_log.as_str()],
            "bad.log:2: not a candump log line",
        ),
    ] {
        let out = tita(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} must fail");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

/// A log with bad lines among good ones: every good frame is decoded, the bad lines are
/// counted (the first ones quoted, cut to a readable length, a 1 MB line included) and the exit
/// code is 1; `--strict` stops at the first.
#[test]
fn bad_lines_are_counted_and_decoding_goes_on() {
    let good = "(1.000000) can0 155#00006FE8FFFFBCDB\n";
    let mut text = String::new();
    for k in 0..30 {
        text.push_str(good);
        text.push_str(&format!("garbage line {k}\n"));
    }
    text.push_str(&"X".repeat(1 << 20));
    text.push('\n');
    text.push_str(good);
    let log = temp_file("mixed.log", &text);
    let log = log.to_str().expect("path");
    let out = tita(&["can", "decode", log, "--json"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let last = String::from_utf8_lossy(&out.stdout)
        .lines()
        .last()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).expect("JSON"))
        .expect("a summary");
    assert_eq!(last["summary"]["frames"], 31);
    assert_eq!(last["summary"]["bad_lines"], 31);
    assert!(err.contains("mixed.log:2: not a candump log line"), "{err}");
    assert!(err.contains("and 21 more bad lines"), "{err}");
    assert!(err.contains("31 of 62 lines"), "{err}");
    // Every quoted line is short, the 1 MB one included.
    assert!(err.lines().all(|l| l.len() < 400), "a long line on stderr");
    assert!(err.len() < 8000, "{} bytes on stderr", err.len());

    let out = tita(&["can", "decode", log, "--strict"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("mixed.log:2:"), "{err}");
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 1);
}

#[test]
fn the_gripper_command_is_encoded_and_its_feedback_decoded() {
    // 35 mm at 1.5 N·m, enabled: stroke 35000 = 0x000088B8, effort 1500 = 0x05DC, code 0x01.
    let out = tita(&[
        "can",
        "encode",
        "gripper",
        "--width-m",
        "0.035",
        "--effort-nm",
        "1.5",
        "--time",
        "1",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let command = String::from_utf8(out.stdout).expect("utf-8");
    assert_eq!(command.trim(), "(1.000000) can0 159#000088B805DC0100");
    // The arm's answer, written by hand from the vendor's layout: 70 mm, -1.5 N·m, enabled
    // and zeroed (bits 6 and 7), and a driver over-current (bit 2).
    let log = temp_file(
        "gripper.log",
        &format!("{command}(1.005000) can0 2A8#00011170FA24C400\n"),
    );
    let v = json_lines(&tita(&["can", "decode", log.to_str().unwrap(), "--json"]));
    assert_eq!(v.len(), 3, "2 frames and the summary");
    assert_eq!(v[0]["message"]["kind"], "gripper");
    assert_eq!(v[0]["message"]["stroke_um"], 35000);
    assert_eq!(v[0]["message"]["effort_mnm"], 1500);
    assert_eq!(v[1]["message"]["kind"], "gripper_feedback");
    assert_eq!(v[1]["gripper_width_m"], 0.07);
    assert_eq!(v[1]["gripper_effort_nm"], -1.5);
    assert_eq!(
        v[1]["gripper_status"],
        serde_json::json!(["driver_over_current", "enabled", "zeroed"])
    );
    assert_eq!(v[2]["summary"]["gripper"]["gripper_width_m"], 0.07);
    // Bad values are refused by name, nothing printed.
    for (args, says) in [
        (vec!["--width-m", "-0.01"], "--width-m -0.01 must be"),
        (vec!["--width-m", "nan"], "--width-m NaN must be"),
        (
            vec!["--width-m", "0.01", "--effort-nm", "9"],
            "--effort-nm 9 must be within",
        ),
    ] {
        let out = tita(&[&["can", "encode", "gripper"][..], &args].concat());
        assert_eq!(out.status.code(), Some(1), "{args:?}");
        assert!(out.stdout.is_empty());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
