//! `tita kin` as a user runs it: the real binary, its JSON, its errors.

use std::process::Command;

use shared_types::config::Config;
use tita_model::kinematics::WholeBodyKinematics;
use tita_model::RobotModel;

fn tita(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tita"))
        .args(args)
        .output()
        .expect("tita runs")
}

#[test]
fn kin_json_matches_the_library_and_finite_differences() {
    let q = [0.3, -0.2, 0.37, 0.4, 0.5, 1.1, -1.3];
    let qd = [0.1, 0.0, 0.05, 0.2, -0.3, 0.4, 0.1];
    let join = |v: &[f64]| {
        v.iter()
            .map(|x| x.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    let out = tita(&["kin", "--q", &join(&q), "--qd", &join(&qd), "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("one JSON object");
    let ee: Vec<f64> = serde_json::from_value(v["ee_m"].clone()).expect("ee_m");
    let jac: Vec<Vec<f64>> = serde_json::from_value(v["jacobian"].clone()).expect("jacobian");
    let jd: Vec<f64> = serde_json::from_value(v["jdot_qd"].clone()).expect("jdot_qd");
    let arm: Vec<f64> = serde_json::from_value(v["arm_q_rad"].clone()).expect("arm_q_rad");
    assert_eq!((ee.len(), jac.len(), jd.len(), arm.len()), (3, 3, 3, 6));
    assert!(jac.iter().all(|r| r.len() == 7));

    let cfg = Config::default();
    let kin = WholeBodyKinematics::new(
        RobotModel::builtin().expect("model"),
        cfg.robot.arm_hold_j456_rad,
    );
    let p = kin.ee_position(&q);
    for k in 0..3 {
        assert!((ee[k] - p[k]).abs() < 1e-12);
    }
    // Column 4 (J1) against a finite difference of the position.
    let h = 1e-6;
    let (mut qp, mut qm) = (q, q);
    qp[4] += h;
    qm[4] -= h;
    let fd = (kin.ee_position(&qp) - kin.ee_position(&qm)) / (2.0 * h);
    for k in 0..3 {
        assert!((jac[k][4] - fd[k]).abs() < 1e-7);
    }
    assert_eq!(&arm[..3], &q[4..]);
    assert_eq!(&arm[3..], &cfg.robot.arm_hold_j456_rad);
}

#[test]
fn kin_without_qd_has_no_jdot() {
    let out = tita(&["kin", "--q", "0,0,0.371,0,0,1.2,-1.2", "--json"]);
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert!(v.get("jdot_qd").is_none());
}

#[test]
fn kin_reports_bad_input() {
    for (args, needle) in [
        (
            vec!["kin", "--q", "0,0,0.37,0,0,1.2"],
            "needs 7 comma-separated values (x,y,z,yaw,j1,j2,j3) or 10",
        ),
        (vec!["kin", "--q", "0,0,0.37,0,0,x,-1"], "not a number"),
        (vec!["kin", "--q", "0,0,0.37,0,0,1.2,nan"], "not finite"),
        (vec!["kin", "--q", "0,0,0.37,0,0,3.5,-1.2"], "joint limits"),
        (vec!["kin", "--q", "0,0,0.9,0,0,1.2,-1.2"], "height range"),
        (
            vec!["kin", "--q", "0,0,0.37,0,0,1.2,-1.2", "--qd", "1,2"],
            "--qd needs 7 comma-separated values, as many as --q",
        ),
        (
            vec![
                "kin",
                "--q",
                "0,0,0.37,0,0,1.2,-1.2",
                "--config",
                "/nonexistent.toml",
            ],
            "cannot read config",
        ),
    ] {
        let out = tita(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} must fail");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}

#[test]
fn kin_reports_a_malformed_config() {
    let dir = std::env::temp_dir().join(format!("tita-kin-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let file = dir.join("bad.toml");
    std::fs::write(&file, "[robot]\narm_hold_j456_rad = [0.0, \"up\", 0.0]\n").expect("write");
    let out = tita(&[
        "kin",
        "--q",
        "0,0,0.37,0,0,1.2,-1.2",
        "--config",
        file.to_str().expect("utf-8 path"),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("arm_hold_j456_rad"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

fn json(args: &[&str]) -> serde_json::Value {
    let out = tita(args);
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("one JSON object")
}

fn matrix(v: &serde_json::Value) -> Vec<Vec<f64>> {
    serde_json::from_value(v.clone()).expect("rows of numbers")
}

/// The ten-value form: the tool's orientation and the 6 x 10 Jacobian; with J4..J6 at the
/// configured hold and a level torso its position part is the seven-value form's.
#[test]
fn kin_whole_arm_form_extends_the_papers() {
    let hold = Config::default().robot.arm_hold_j456_rad;
    let q7 = "0.3,-0.2,0.37,0.4,0.5,1.1,-1.3";
    let qd7 = "0.1,0,0.05,0.2,-0.3,0.4,0.1";
    let q10 = format!("{q7},{},{},{}", hold[0], hold[1], hold[2]);
    let qd10 = format!("{qd7},0,0,0");
    let paper = json(&["kin", "--q", q7, "--qd", qd7, "--json"]);
    let whole = json(&["kin", "--q", &q10, "--qd", &qd10, "--json"]);

    let (jp, jw) = (matrix(&paper["jacobian"]), matrix(&whole["jacobian"]));
    assert_eq!((jw.len(), jw[0].len()), (6, 10));
    for r in 0..3 {
        for c in 0..7 {
            assert!((jp[r][c] - jw[r][c]).abs() < 1e-12, "({r}, {c})");
        }
    }
    let ee_p: Vec<f64> = serde_json::from_value(paper["ee_m"].clone()).expect("ee_m");
    let ee_w: Vec<f64> = serde_json::from_value(whole["ee_m"].clone()).expect("ee_m");
    let jd_p: Vec<f64> = serde_json::from_value(paper["jdot_qd"].clone()).expect("jdot_qd");
    let jd_w: Vec<f64> = serde_json::from_value(whole["jdot_qd"].clone()).expect("jdot_qd");
    assert_eq!(jd_w.len(), 6);
    for k in 0..3 {
        assert!((ee_p[k] - ee_w[k]).abs() < 1e-12);
        assert!((jd_p[k] - jd_w[k]).abs() < 1e-12);
    }

    // The rotation is orthonormal and right-handed; its columns are the tool axes in the world,
    // so J6 (turning about the tool's own last axis) leaves its angular column on one of them.
    let r = matrix(&whole["ee_rotation"]);
    let m = nalgebra::Matrix3::from_fn(|i, j| r[i][j]);
    assert!((m.transpose() * m - nalgebra::Matrix3::identity()).amax() < 1e-12);
    assert!((m.determinant() - 1.0).abs() < 1e-12);
    let w6 = nalgebra::Vector3::new(jw[3][9], jw[4][9], jw[5][9]);
    let aligned = (0..3)
        .map(|c| m.column(c).dot(&w6).abs())
        .fold(0.0, f64::max);
    assert!(
        (aligned - 1.0).abs() < 1e-9,
        "J6's axis is a tool axis: {aligned}"
    );
}

#[test]
fn kin_whole_arm_form_reports_bad_input() {
    let q10 = "0,0,0.37,0,0,1.2,-1.2,0,0.5,0";
    for (args, needle) in [
        (vec!["kin", "--q", "0,0,0.37,0,0,1.2,-1.2,0"], "got 8"),
        (
            vec!["kin", "--q", q10, "--qd", "0,0,0,0,0,0,0"],
            "--qd needs 10 comma-separated values, as many as --q, got 7",
        ),
        (
            vec!["kin", "--q", "0,0,0.37,0,0,1.2,-1.2,0,3.0,0"],
            "j5 = 3",
        ),
        (vec!["kin", "--q", q10, "--tilt", "0.1"], "--tilt needs 2"),
        (vec!["kin", "--q", q10, "--tilt", "0.1,inf"], "not finite"),
        (
            vec!["kin", "--q", "0,0,0.37,0,0,1.2,-1.2", "--tilt", "0,0"],
            "--tilt needs the whole arm's 10-value --q",
        ),
    ] {
        let out = tita(&args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} must fail");
        assert!(out.stdout.is_empty(), "{args:?} printed a result");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
}
