//! The simulator's rigid-body dynamics and the planner's whole-arm kinematics against pinocchio
//! (PyPI `pin`, in the tests' oracle environment): the real `tita sim dynamics`, `tita sim
//! motion` and `tita kin` on the built-in URDF, the oracle reading the same file. The tolerances
//! and what they mean: docs/physics.md.

use std::path::Path;
use std::process::Command;

use serde_json::Value;
use tests::{num, oracle_python, scratch, tita};

fn pinocchio() -> Option<std::path::PathBuf> {
    let venv = Path::new(env!("CARGO_TARGET_TMPDIR")).join("physics-oracle-venv");
    oracle_python(&venv, &["pin==4.1.0", "numpy"])
}

/// `tita kin`'s ten-coordinate form (tool pose, 6 x 10 Jacobian, J̇q̇, the torso tilted) at 200
/// random configurations against pinocchio's frame placement, frame Jacobian and classical
/// acceleration (`tests/oracle/kinematics_pinocchio.py`).
#[test]
fn the_whole_arms_kinematics_match_pinocchio() {
    let Some(python) = pinocchio() else { return };
    let out = Command::new(python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/oracle/kinematics_pinocchio.py"
        ))
        .arg(tita())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../models/tita_piper.urdf"
        ))
        .arg("200")
        .output()
        .expect("the oracle runs");
    assert!(
        out.status.success(),
        "kinematics_pinocchio.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).expect("oracle JSON");
    println!("{r:#}");
    assert_eq!(num(&r, &["configurations"]), 200.0);
    // Both evaluate the same products of transforms in f64: measured 1e-15 (position, rotation,
    // Jacobian with entries up to 1) and 2e-14 (J̇q̇ up to 9.7 m/s²); the issue's bound is 1e-9.
    for key in ["position_m", "rotation", "jacobian", "jdot_qd"] {
        assert!(num(&r, &[key]) <= 1e-9, "{key}: {r}");
    }
    // The draws reach the whole range: the Jacobian's unit columns, J̇q̇ of metres per s².
    assert!(num(&r, &["jacobian_scale"]) >= 1.0 - 1e-12, "{r}");
    assert!(num(&r, &["jdot_qd_scale"]) > 1.0, "{r}");
}

#[test]
fn the_simulators_dynamics_match_pinocchio() {
    let Some(python) = pinocchio() else { return };
    let work = scratch("physics-pinocchio");
    let out = Command::new(python)
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/oracle/dynamics_pinocchio.py"
        ))
        .arg(tita())
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../models/tita_piper.urdf"
        ))
        .arg(&work)
        .output()
        .expect("the oracle runs");
    assert!(
        out.status.success(),
        "dynamics_pinocchio.py failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).expect("oracle JSON");
    println!("{r:#}");

    // 200 random states at rest (random pose, joints inside their ranges, random torques).
    let z = &r["zero_velocity"];
    assert_eq!(num(z, &["states"]), 200.0);
    // The simulator's root frame weighs 1e-9 kg (sim_svc::world::with_floating_base).
    let mass_error = (num(z, &["mass_kg"]) - num(z, &["pin_mass_kg"])).abs();
    assert!(mass_error < 1e-8, "{z}");
    // The mass matrix: Rapier forms each entry in f32 (sums of products over ~20 bodies) and
    // hands it over as an f32 LU factorisation; 8 ε of the largest entry (9.5e-7) covers both.
    // Measured 3.7e-8 (with the gripper's fingers, 22 degrees of freedom), regression bound
    // 1.5e-7. (A finger whose smallest moment was not about its link's x came out 4.5e-7 off,
    // its principal axes lost by the loader: see the URDF's finger block.)
    assert!(num(z, &["mass_rel", "max"]) <= 1.5e-7, "{z}");
    // The accelerations solve pinocchio's equation up to a backward-stable f32 solve of 22
    // unknowns (n ε = 2.6e-6). Measured 3.0e-9, regression bound 1e-8.
    assert!(num(z, &["backward", "max"]) <= 1e-8, "{z}");
    // They agree with its accelerations to what the mass matrix's condition number (2.2e5: the
    // 22-DOF tree with a 6th arm link of 1e-4 kg m² and 25 g fingers) leaves of that. Measured
    // 3.3e-6 relative to the largest, regression bound 1e-5.
    assert!(num(z, &["qdd_rel", "max"]) <= 1e-5, "{z}");

    // The whole robot falling free, no joint torque: its centre of mass accelerates at g
    // (at rest: measured 2.3e-6 m/s²; spinning at up to 1 rad/s per axis the step's change of
    // momentum is rounded in f32 velocities, ε |v| / dt: measured 3.8e-4 m/s²).
    let f = &r["free_fall"];
    assert!(num(f, &["at_rest", "max"]) <= 1e-5, "{f}");
    for s in f["spinning"].as_array().expect("spinning") {
        assert!(num(s, &["max"]) <= 1e-3, "{s}");
    }

    // With velocity, Rapier linearises the gyroscopic and Coriolis terms over the step: the
    // error falls with the step, first order (halving the step halves it).
    let v = r["velocity"].as_array().expect("velocity");
    assert_eq!(v.len(), 3);
    let e: Vec<f64> = v.iter().map(|s| num(s, &["max"])).collect();
    assert!(e[0] <= 1e-2, "at 1 ms: {:?}", v); // measured 6.2e-3 (2.9e-3 before the fingers)
    for w in e.windows(2) {
        let ratio = w[0] / w[1];
        assert!((1.6..=2.4).contains(&ratio), "not first order: {e:?}");
    }

    // The arm coasting on a fixed torso for 0.5 s against pinocchio's RK4 at 0.1 ms.
    let swings = r["swing"].as_array().expect("swing");
    let (s1, s2) = (&swings[0], &swings[1]);
    assert!(num(s1, &["limit_margin_rad"]) > 0.1, "a limit acts: {s1}");
    assert!(num(s1, &["swing_rad"]) > 0.3, "the arm barely moves: {s1}");
    // measured at 1 ms: rms 6.3e-5 rad, max 3.2e-4 rad, energy less work 4.5e-3 J (of a
    // kinetic energy up to 0.70 J); pinocchio's RK4 holds it to 3e-7 J.
    assert!(num(s1, &["rms_rad"]) <= 2e-4, "{s1}");
    assert!(num(s1, &["max_rad"]) <= 1e-3, "{s1}");
    assert!(num(s1, &["energy_drift_j"]) <= 1.5e-2, "{s1}");
    assert!(num(s1, &["pin_energy_drift_j"]) <= 1e-5, "{s1}");
    // The fingers held by the simulator's rigid drive (`--hold-fingers`), as pinocchio's
    // locked joints: measured 1.1 µm of travel over the swing.
    assert!(num(s1, &["finger_drift_m"]) <= 1e-5, "{s1}");
    // First order in the step.
    for key in ["rms_rad", "energy_drift_j"] {
        let ratio = num(s1, &[key]) / num(s2, &[key]);
        assert!((1.6..=2.4).contains(&ratio), "{key}: {s1} vs {s2}");
    }
}

fn failing(args: &[&str]) -> String {
    let out = Command::new(tita()).args(args).output().expect("tita runs");
    assert!(!out.status.success(), "{args:?} succeeded");
    assert!(out.stdout.is_empty(), "{args:?} printed a result");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn bad_states_are_refused_with_the_problem_named() {
    let dir = scratch("physics-bad-states");
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).expect("write");
        p.display().to_string()
    };
    let legs = r#""left_leg_3": -1.2, "right_leg_3": -1.2"#;
    let cases = [
        (
            write("unknown.json", r#"{"q": {"elbow": 1.0}}"#),
            "`elbow` is not an actuated joint",
        ),
        (
            write("range.json", r#"{"q": {"joint2": -1.0}}"#),
            "left_leg_3",
        ),
        (
            write(
                "range2.json",
                &format!(r#"{{"q": {{{legs}, "joint2": -1.0}}}}"#),
            ),
            "joint `joint2` (-1) is outside its range",
        ),
        (
            write("field.json", r#"{"velocity": [0, 0, 0]}"#),
            "unknown field `velocity`",
        ),
        (
            write("short.json", r#"{"base_velocity": [0, 0]}"#),
            "expected an array of length 6",
        ),
        (write("text.json", "not json"), "not a state"),
    ];
    for (path, expected) in &cases {
        let err = failing(&["sim", "dynamics", "--state", path, "--json"]);
        assert!(err.contains(expected), "{path}: {err}");
    }
    let good = write("good.json", &format!(r#"{{"q": {{{legs}}}}}"#));
    let list = write("list.json", &format!(r#"[{{"q": {{{legs}}}}}]"#));
    let err = failing(&["sim", "dynamics", "--state", &good, "--dt-s", "0"]);
    assert!(err.contains("--dt-s 0"), "{err}");
    let err = failing(&["sim", "motion", "--state", &good, "--duration", "-1"]);
    assert!(err.contains("--duration -1"), "{err}");
    let err = failing(&["sim", "motion", "--state", &list, "--duration", "0.1"]);
    assert!(err.contains("holds a list"), "{err}");
    let err = failing(&["sim", "dynamics", "--state", "/nonexistent/state.json"]);
    assert!(err.contains("reading the state file"), "{err}");

    // The good state works (at rest, no torque: free fall at g).
    let out = Command::new(tita())
        .args(["sim", "dynamics", "--state", &good, "--json"])
        .output()
        .expect("tita runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: Value = serde_json::from_slice(&out.stdout).expect("JSON");
    // 8 leg, 6 arm and 2 finger joints; the mass matrix has 6 more rows, the floating base's.
    assert_eq!(v["joint_names"].as_array().map(Vec::len), Some(16));
    assert_eq!(v["mass_matrix"].as_array().map(Vec::len), Some(22));
    let a = tests::vec3(&v, &["com_acceleration_mps2"]);
    assert!(
        a[0].abs() < 1e-4 && a[1].abs() < 1e-4 && (a[2] + 9.81).abs() < 1e-4,
        "{a:?}"
    );
}
