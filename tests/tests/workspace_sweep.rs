//! Accuracy everywhere in the workspace: reaches to targets ahead, beside, behind, low, high,
//! far and with a turn, each through the real `tita`, `planner-svc` and `sim-svc` in lockstep.
//! For each: no fall, nothing rejected, and within 3 s of the trajectory's end the EE stays
//! within 0.1 mm of the target (the last 2 s of a run that lasts the trajectory plus 5 s); and
//! what was won stays won: the steady error, the peak tracking error and the torso's speed
//! error stay within regression bounds at 2.5-3x the figures measured per target. The figures
//! are printed as a table (`-- --nocapture`).

use planner_svc::Planner;
use shared_types::config::Config;
use tests::{num, tita_run, vec3};
use tita_model::home_configuration;

/// A target and the figures measured there (lockstep, default configuration): steady error
/// max (mm), tracking error max (mm), torso speed error max (m/s).
struct Target {
    name: &'static str,
    target_m: [f64; 3],
    measured: [f64; 3],
}

const fn target(name: &'static str, target_m: [f64; 3], measured: [f64; 3]) -> Target {
    Target {
        name,
        target_m,
        measured,
    }
}

const TARGETS: [Target; 9] = [
    target("ahead far", [3.0, 0.0, 0.8], [0.006, 0.56, 0.013]),
    target("paper reach", [2.0, 0.0, 0.8], [0.003, 0.58, 0.014]),
    target("beside left", [0.5, 0.8, 0.9], [0.015, 0.60, 0.014]),
    target("beside right", [0.6, -0.8, 0.9], [0.010, 0.57, 0.013]),
    target("behind", [-1.0, 0.0, 0.8], [0.003, 0.53, 0.012]),
    target("low", [1.0, 0.0, 0.3], [0.003, 0.89, 0.029]),
    target("high", [1.0, 0.0, 1.2], [0.004, 0.74, 0.033]),
    target("turn to the left", [0.0, 1.5, 0.7], [0.007, 0.55, 0.013]),
    target("far, diagonal", [2.0, -1.5, 1.0], [0.027, 0.61, 0.013]),
];

/// The regression bounds of a target's figures: 3x its steady error (at least 0.01 mm, below
/// which the figure is numerical noise), 2.5x its tracking and speed errors.
fn bounds(m: [f64; 3]) -> [f64; 3] {
    [(3.0 * m[0]).max(0.01), 2.5 * m[1], 2.5 * m[2]]
}

/// The trajectory's duration as the planner chooses it (`planner.trajectory`).
fn trajectory_s(cfg: &Config, start: [f64; 3], target: [f64; 3]) -> f64 {
    let d = (0..3)
        .map(|i| (target[i] - start[i]).powi(2))
        .sum::<f64>()
        .sqrt();
    cfg.planner.trajectory.reach_duration_s(d)
}

#[test]
fn every_reachable_target_is_reached_to_a_tenth_of_a_millimetre() {
    let cfg = Config::default();
    let planner = Planner::new(&cfg, tita_model::BUILTIN_URDF).expect("planner");
    let home = planner
        .kinematics()
        .ee_position(&home_configuration(&cfg.robot));
    let mut table = Vec::new();
    let mut over = Vec::new();
    for (k, t) in TARGETS.iter().enumerate() {
        let (name, target) = (t.name, &t.target_m);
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
        let figures = [
            steady.iter().fold(0.0f64, |a, b| a.max(*b)) * 1e3,
            num(&v, &["ee", "tracking_error_max_m"]) * 1e3,
            num(&v, &["torso", "velocity_error_max_mps"]),
        ];
        table.push(format!(
            "| {name} | {target_arg} | {:.3} | {:.2} | {:.2} | {:.3} |",
            figures[0],
            figures[1],
            num(&v, &["ee", "tracking_error_rms_m"]) * 1e3,
            figures[2],
        ));
        for ((what, x), (max, measured)) in [
            "steady error (mm)",
            "tracking error (mm)",
            "speed error (m/s)",
        ]
        .iter()
        .zip(figures)
        .zip(bounds(t.measured).into_iter().zip(t.measured))
        {
            over.extend((x > max).then(|| {
                format!("{name}: {what} {x:.4} beyond its bound {max:.4} (measured {measured})")
            }));
        }
    }
    println!("| target | x,y,z (m) | steady max (mm) | tracking max (mm) | tracking rms (mm) | speed error max (m/s) |");
    println!("|---|---|---|---|---|---|");
    for row in table {
        println!("{row}");
    }
    assert!(over.is_empty(), "regressions: {over:#?}");
}
