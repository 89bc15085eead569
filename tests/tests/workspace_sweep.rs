//! Accuracy everywhere in the workspace: reaches to targets ahead, beside, behind, low, high,
//! far and with a turn, each through the real `tita`, `planner-svc` and `sim-svc` in lockstep.
//! For each: no fall, nothing rejected, and within 3 s of the trajectory's end the EE stays
//! within 0.1 mm of the target (the last 2 s of a run that lasts the trajectory plus 5 s); the
//! peak tracking error is printed as a table (`-- --nocapture`).

use planner_svc::Planner;
use shared_types::config::Config;
use tests::{num, tita_run, vec3};
use tita_model::home_configuration;

/// (name, target in the world, m).
const TARGETS: [(&str, [f64; 3]); 9] = [
    ("ahead far", [3.0, 0.0, 0.8]),
    ("paper reach", [2.0, 0.0, 0.8]),
    ("beside left", [0.5, 0.8, 0.9]),
    ("beside right", [0.6, -0.8, 0.9]),
    ("behind", [-1.0, 0.0, 0.8]),
    ("low", [1.0, 0.0, 0.3]),
    ("high", [1.0, 0.0, 1.2]),
    ("turn to the left", [0.0, 1.5, 0.7]),
    ("far, diagonal", [2.0, -1.5, 1.0]),
];

/// The trajectory's duration as the planner chooses it (`planner.trajectory`).
fn trajectory_s(cfg: &Config, start: [f64; 3], target: [f64; 3]) -> f64 {
    let d = (0..3)
        .map(|i| (target[i] - start[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    let t = &cfg.planner.trajectory;
    (d / t.mean_speed_mps).max(t.min_duration_s)
}

#[test]
fn every_reachable_target_is_reached_to_a_tenth_of_a_millimetre() {
    let cfg = Config::default();
    let planner = Planner::new(&cfg, tita_model::BUILTIN_URDF).expect("planner");
    let home = planner
        .kinematics()
        .ee_position(&home_configuration(&cfg.robot));
    let mut table = Vec::new();
    for (k, (name, target)) in TARGETS.iter().enumerate() {
        let duration = trajectory_s(&cfg, home.into(), *target) + 5.0;
        let target_arg = format!("{},{},{}", target[0], target[1], target[2]);
        let v = tita_run(
            &format!("sweep{k}"),
            &[
                "reach",
                &format!("--target={target_arg}"),
                "--duration",
                &format!("{duration:.1}"),
            ],
        );
        assert_eq!(v["fell"], false, "{name}: fell");
        assert_eq!(
            num(&v, &["robot", "commands_rejected"]),
            0.0,
            "{name}: commands rejected"
        );
        assert_eq!(v["planner"]["target_unreachable"], false);
        let steady = vec3(&v, &["ee", "steady_error_max_m"]);
        assert!(
            steady.iter().all(|e| *e <= 1e-4),
            "{name}: steady EE error {steady:?} m over the last 2 s"
        );
        table.push(format!(
            "| {name} | {target_arg} | {:.3} | {:.2} | {:.2} | {:.3} |",
            steady.iter().fold(0.0f64, |a, b| a.max(*b)) * 1e3,
            num(&v, &["ee", "tracking_error_max_m"]) * 1e3,
            num(&v, &["ee", "tracking_error_rms_m"]) * 1e3,
            num(&v, &["torso", "velocity_error_max_mps"]),
        ));
    }
    println!("| target | x,y,z (m) | steady max (mm) | tracking max (mm) | tracking rms (mm) | speed error max (m/s) |");
    println!("|---|---|---|---|---|---|");
    for row in table {
        println!("{row}");
    }
}
