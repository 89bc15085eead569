//! The whole loop in one process: the planner node driving the Rapier simulator through the
//! robot-side driver, with in-process ports instead of iceoryx2. The fast regression test of the
//! planner node, the robot side's validation and the contract between them.

use std::error::Error;

use lockstep::{OneProcess, Step};
use shared_types::config::{self, Config};
use shared_types::msg::{robot_flags, Task, TaskKind, TaskMode};
use tita_model::BUILTIN_URDF;

/// What the reach measured.
#[derive(Debug)]
struct Reach {
    steady_error_max_m: [f64; 3],
    tracking_error_max_m: f64,
    speed_error_max_mps: f64,
    attitude_max_rad: f64,
    fell: bool,
    rejected: u64,
    hold_periods: u64,
    relaxed_cycles: u64,
    failed_cycles: u64,
    reseeds: u64,
}

/// The paper's target: x = 2.0 m, z = 0.8 m, y of the EE at the configured home posture.
fn paper_target(cfg: &Config) -> [f64; 3] {
    let model = tita_model::RobotModel::builtin().expect("model");
    let kin = tita_model::kinematics::WholeBodyKinematics::new(model, cfg.robot.arm_hold_j456_rad);
    let home = kin.ee_position(&tita_model::home_configuration(&cfg.robot));
    planner_svc::reach::paper_reach_target(home.into())
}

/// The reach to `target_m` for `duration_s` with `cfg`; `Err` if it could not be set up or
/// stopped early (a non-finite state).
fn reach(cfg: &Config, target_m: [f64; 3], duration_s: f64) -> Result<Reach, String> {
    let task = Task {
        task_id: 1,
        target_m,
        kind: TaskKind::Reach as u32,
        mode: TaskMode::from(cfg.planner.mode) as u32,
        start_state_seq: 1,
        ..Task::default()
    };
    let mut one = OneProcess::new(cfg, BUILTIN_URDF, &task).map_err(|e| e.to_string())?;
    let mut samples: Vec<Step> = Vec::new();
    let run = one.run(duration_s, |s| samples.push(*s));
    let last = one.robot_state();
    let status = one.status();

    let mut r = Reach {
        steady_error_max_m: [0.0; 3],
        tracking_error_max_m: 0.0,
        speed_error_max_mps: 0.0,
        attitude_max_rad: 0.0,
        fell: last.flags & robot_flags::FALLEN != 0,
        rejected: last.commands_rejected,
        hold_periods: last.hold_periods,
        relaxed_cycles: status.relaxed_cycles,
        failed_cycles: status.failed_cycles,
        reseeds: status.reference_reseeds,
    };
    run.map_err(|e| format!("{e}: {:?}", e.source().map(|s| s.to_string())))?;
    let t_end = last.time_s;
    for Step {
        state: s,
        status: st,
        command: cmd,
    } in &samples
    {
        let e: Vec<f64> = (0..3)
            .map(|k| s.tcp_position_m[k] - st.ee_desired_m[k])
            .collect();
        let norm = e.iter().map(|x| x * x).sum::<f64>().sqrt();
        r.tracking_error_max_m = r.tracking_error_max_m.max(norm);
        if s.time_s > t_end - 2.0 {
            for (max, (p, t)) in r
                .steady_error_max_m
                .iter_mut()
                .zip(s.tcp_position_m.iter().zip(&target_m))
            {
                *max = max.max((p - t).abs());
            }
        }
        let yaw = s.torso_rpy_rad[2];
        let v = s.torso_velocity_mps;
        let forward = yaw.cos() * v[0] + yaw.sin() * v[1];
        // Against the planner's own reference (what the paper plots), not the fed-back speed.
        let planned = yaw.cos() * cmd.qd[0] + yaw.sin() * cmd.qd[1];
        r.speed_error_max_mps = r.speed_error_max_mps.max((forward - planned).abs());
        if s.time_s > 0.5 {
            r.attitude_max_rad = r
                .attitude_max_rad
                .max(s.torso_rpy_rad[0].abs())
                .max(s.torso_rpy_rad[1].abs());
        }
    }
    println!(
        "reach to {target_m:?} at dt {} s: steady error max {:.3?} mm, tracking max {:.2} mm, \
         speed error max {:.4} m/s, attitude max {:.5} rad, fell {}, rejected {}, hold periods \
         {}, relaxed {}, failed {}, re-seeds {}",
        cfg.timing.dt_s,
        r.steady_error_max_m.map(|x| x * 1e3),
        r.tracking_error_max_m * 1e3,
        r.speed_error_max_mps,
        r.attitude_max_rad,
        r.fell,
        r.rejected,
        r.hold_periods,
        r.relaxed_cycles,
        r.failed_cycles,
        r.reseeds,
    );
    Ok(r)
}

/// The paper's numbers: EE steady error within 1 mm in x and z, torso forward-speed error
/// within 0.05 m/s, attitude below 0.0025 rad, no fall, nothing rejected.
fn assert_papers_numbers(r: &Reach) {
    assert!(!r.fell, "the robot fell");
    assert_eq!(r.rejected, 0, "commands rejected");
    assert_eq!(r.hold_periods, 0, "watchdog held the robot");
    assert!(
        r.steady_error_max_m[0] < 1e-3,
        "x {:?}",
        r.steady_error_max_m
    );
    assert!(
        r.steady_error_max_m[2] < 1e-3,
        "z {:?}",
        r.steady_error_max_m
    );
    assert!(r.speed_error_max_mps < 0.05, "{}", r.speed_error_max_mps);
    assert!(r.attitude_max_rad < 0.0025, "{}", r.attitude_max_rad);
}

#[test]
fn paper_reach_in_one_process_meets_the_papers_numbers() {
    let cfg = Config::default();
    let r = reach(&cfg, paper_target(&cfg), 12.0).expect("reach");
    assert_papers_numbers(&r);
    // Regression bounds at 2-3x the figures measured here (docs/testing.md).
    assert!(
        r.tracking_error_max_m <= 1.5e-3,
        "{}",
        r.tracking_error_max_m
    );
    assert!(r.speed_error_max_mps <= 0.03, "{}", r.speed_error_max_mps);
    assert!(r.attitude_max_rad <= 5e-5, "{}", r.attitude_max_rad);
    assert!(
        r.steady_error_max_m.iter().all(|e| *e <= 1e-5),
        "{:?}",
        r.steady_error_max_m
    );
    assert_eq!((r.relaxed_cycles, r.failed_cycles), (0, 0));
}

/// At the longest control period the configuration accepts, the reach still meets the paper's
/// numbers.
#[test]
fn reach_at_the_longest_accepted_period_meets_the_papers_numbers() {
    let cfg = Config::from_toml_str(&format!("[timing]\ndt_s = {}\n", config::DT_MAX_S))
        .expect("the limit is accepted");
    let r = reach(&cfg, paper_target(&cfg), 12.0).expect("reach");
    assert_papers_numbers(&r);
}

/// The measurements behind the limits of `shared_types::config`: the paper's reach (12 s) with
/// one overlay at a time, on both sides of each limit. Values beyond a limit are refused once
/// the limit is in place (printed as such). Run with
/// `cargo test --workspace --test in_process -- --ignored --nocapture`.
#[test]
#[ignore = "a measurement (about 2 minutes), not a check"]
fn limits_sweep() {
    let mut overlays: Vec<String> = Vec::new();
    for dt in [
        0.0001, 0.00025, 0.0005, 0.001, 0.0015, 0.00175, 0.00185, 0.0019, 0.00195, 0.002, 0.00225,
        0.0025, 0.003, 0.005, 0.01, 0.1,
    ] {
        overlays.push(format!("[timing]\ndt_s = {dt}\n"));
    }
    // Which loop: the torso pitch loop at half its bandwidth.
    overlays.push("[timing]\ndt_s = 0.00225\n[sim]\npitch_bandwidth_hz = 4.0\n".into());
    for d in [0.1, 0.2, 0.5, 1.0, 2.0, 10.0, 1e39] {
        overlays.push(format!("[sim]\nwheel_damping_nms = {d:e}\n"));
    }
    for d in [1.0, 5.0, 10.0, 100.0, 1e39] {
        overlays.push(format!("[sim]\njoint_damping_nms = {d:e}\n"));
    }
    // Balance weights: q / r from the default q = [400, 1600, 40000, 200] and r.
    for r in [1e-9, 1e-10, 1e9, 1e300] {
        overlays.push(format!("[sim]\nbalance_r = {r:e}\n"));
    }
    for q in [1e-9, 1e-12] {
        overlays.push(format!("[sim]\nbalance_q = [0.0, 0.0, {q:e}, 0.0]\n"));
    }
    // The EE weight in soft mode over the smallest posture weight (1e-3).
    for w in [1e12, 1e16, 1e20] {
        overlays.push(format!(
            "[planner]\nmode = \"soft\"\nsoft_ee_weight = {w:e}\n"
        ));
    }
    for text in &overlays {
        println!("--- {}", text.trim().replace('\n', "; "));
        match Config::from_toml_str(text) {
            Err(e) => println!("refused: {e}"),
            Ok(cfg) => match std::panic::catch_unwind(|| reach(&cfg, paper_target(&cfg), 12.0)) {
                Ok(Ok(_)) => {}
                Ok(Err(e)) => println!("failed: {e}"),
                Err(_) => println!("panicked"),
            },
        }
    }
}

/// Retargeting mid-reach on the simulated robot, as `tita task send` does into a running
/// domain: 20 targets, one a second, each replacing the last while it is under way. The
/// reference is re-planned from where it is (continuous position, velocity, acceleration): no
/// command is rejected or discontinuous, nothing falls back, the EE settles on the last target.
#[test]
fn retargeting_every_second_on_the_simulated_robot() {
    // With the base's lateral error bled off at rest (off by default, docs/tasks.md); without
    // it the EE ends 3.7 mm off the last target, the arm correction at its clip.
    let cfg =
        Config::from_toml_str("[planner.reference]\nlateral_bleed_mps = 0.02\n").expect("overlay");
    let start = Task {
        task_id: 1,
        kind: TaskKind::Stand as u32,
        start_state_seq: 1,
        ..Task::default()
    };
    let mut one = OneProcess::new(&cfg, BUILTIN_URDF, &start).expect("loop");
    one.run(0.5, |_| {}).expect("stand");
    let ee0 = one.status().ee_position_m;
    let mut desired: Vec<[f64; 3]> = Vec::new();
    let mut last_target = ee0;
    for k in 0..20u64 {
        // Ahead, to both sides, up and down: every retarget turns the base.
        let a = k as f64 * 2.3;
        last_target = [
            ee0[0] + 0.25 + 0.3 * a.cos(),
            ee0[1] + 0.3 * a.sin(),
            ee0[2] + 0.08 * (1.7 * a).sin(),
        ];
        one.send_task(&Task {
            task_id: 10 + k,
            target_m: last_target,
            kind: TaskKind::Reach as u32,
            mode: TaskMode::from(cfg.planner.mode) as u32,
            ..Task::default()
        })
        .expect("accepted");
        one.run(1.0, |s| desired.push(s.status.ee_desired_m))
            .expect("retarget");
    }
    // The last 2 s of 14 (the lateral error the turns left is bled off at
    // `planner.reference.lateral_bleed_mps` once the base is at rest): the planner's own measure (its kinematics of the measured state) and
    // the simulator's ground truth of the tool point.
    let (mut steady_fk, mut steady_truth) = (0.0f64, 0.0f64);
    let mut t = 0.0;
    let dist = |a: [f64; 3], b: [f64; 3]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
    one.run(14.0, |s| {
        desired.push(s.status.ee_desired_m);
        t += cfg.timing.dt_s;
        if t > 12.0 {
            steady_fk = steady_fk.max(s.status.task_error_m);
            steady_truth = steady_truth.max(dist(s.state.tcp_position_m, last_target));
        }
    })
    .expect("settle");
    let dt = cfg.timing.dt_s;
    let jerk_max = desired
        .windows(4)
        .map(|w| {
            (0..3)
                .map(|i| ((w[3][i] - 3.0 * w[2][i] + 3.0 * w[1][i] - w[0][i]) / dt.powi(3)).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(0.0, f64::max);
    let s = one.robot_state();
    let status = *one.status();
    println!(
        "retargeting 20x: rejected {}, discontinuous {}, failed cycles {}, relaxed {}, EE \
         reference jerk max {jerk_max:.2} m/s^3; steady error at the last target {:.4} mm (the \
         planner's kinematics of the measured state), {:.4} mm (the simulator's tool point)",
        s.commands_rejected,
        s.commands_discontinuous,
        status.failed_cycles,
        status.relaxed_cycles,
        steady_fk * 1e3,
        steady_truth * 1e3
    );
    assert_eq!((s.commands_rejected, s.commands_discontinuous), (0, 0));
    assert_eq!(s.flags & robot_flags::FALLEN, 0);
    assert_eq!(status.failed_cycles, 0);
    assert_eq!(
        (status.task_id, status.task_state),
        (29, shared_types::msg::TaskState::Settled as u32)
    );
    assert!(jerk_max <= cfg.task.max_ee_jerk_mps3 * 1.01, "{jerk_max}");
    // The bound the tasks issue sets on the last target's steady error, and a regression bound
    // at about 2.5x the ground truth's 0.18 mm measured (docs/tasks.md).
    assert!(steady_fk <= 1e-4, "{} mm", steady_fk * 1e3);
    assert!(steady_truth <= 5e-4, "{} mm", steady_truth * 1e3);
}
