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

/// What following a streamed circle measured.
#[derive(Debug)]
struct CircleFollowed {
    /// The measured EE (the planner's kinematics of the measured state) against the streamed
    /// circle at the same instant, once the first half turn is done, m.
    error_rms_m: f64,
    error_max_m: f64,
    /// The same over the first half turn: the EE starts at rest on a circle already moving.
    start_error_max_m: f64,
    /// How far the EE reference went from the last target after it was sent (it comes to rest
    /// from the circle's speed within the jerk bound), m.
    last_excursion_m: f64,
    /// The delay that best explains the error (the EE against the circle that long ago), s.
    lag_s: f64,
    /// Largest jerk of the EE reference the planner tracked, m/s³.
    reference_jerk_max_mps3: f64,
    rejected: u64,
    discontinuous: u64,
    failed_cycles: u64,
    relaxed_cycles: u64,
    final_state: u32,
    final_error_m: f64,
}

/// A circle of `radius_m` at `frequency_hz` in the plane of the unit vectors `u`, `v` through
/// the EE at rest, streamed as `Track` targets at `stream_hz` for `seconds`, its last point
/// then sent as the stream's last target.
fn follow_streamed_circle(
    radius_m: f64,
    frequency_hz: f64,
    stream_hz: f64,
    seconds: f64,
    u: [f64; 3],
    v: [f64; 3],
) -> CircleFollowed {
    let cfg = Config::from_toml_str("").expect("config");
    let dt = cfg.timing.dt_s;
    let start = Task {
        task_id: 1,
        kind: TaskKind::Stand as u32,
        start_state_seq: 1,
        ..Task::default()
    };
    let mut one = OneProcess::new(&cfg, BUILTIN_URDF, &start).expect("loop");
    one.run(0.5, |_| {}).expect("stand");
    let ee0 = one.status().ee_position_m;
    let w = std::f64::consts::TAU * frequency_hz;
    // Starts at the EE: the centre is one radius back along `u`.
    let circle = |t: f64| -> [f64; 3] {
        let (c, s) = ((w * t).cos() - 1.0, (w * t).sin());
        [0, 1, 2].map(|i| ee0[i] + radius_m * (c * u[i] + s * v[i]))
    };
    let every = (1.0 / (stream_hz * dt)).round() as u64;
    let periods = (seconds / dt).round() as u64;
    let track = |target_m: [f64; 3], flags: u32| Task {
        task_id: 2,
        kind: TaskKind::Track as u32,
        target_m,
        flags,
        ..Task::default()
    };
    // (time of the state, measured EE, the EE reference)
    let mut samples: Vec<(f64, [f64; 3], [f64; 3])> = Vec::new();
    for k in 0..periods {
        let t = k as f64 * dt;
        if k % every == 0 {
            one.send_task(&track(circle(t), 0)).expect("stream target");
        }
        if let Some(step) = one.period().expect("period") {
            samples.push((t, step.status.ee_position_m, step.status.ee_desired_m));
        }
    }
    let last = circle(seconds);
    one.send_task(&track(last, shared_types::msg::task_options::LAST))
        .expect("last target");
    let settling_from = samples.len();
    one.run(4.0, |s| {
        samples.push((f64::NAN, s.status.ee_position_m, s.status.ee_desired_m))
    })
    .expect("settle");
    let dist = |a: [f64; 3], b: [f64; 3]| (0..3).map(|i| (a[i] - b[i]).powi(2)).sum::<f64>().sqrt();
    let half_turn_s = 0.5 / frequency_hz;
    let judged: Vec<_> = samples.iter().filter(|s| s.0 >= half_turn_s).collect();
    let errors = |lag_s: f64| {
        judged
            .iter()
            .map(move |(t, p, _)| dist(*p, circle(t - lag_s)))
    };
    let rms = |lag_s: f64| (errors(lag_s).map(|e| e * e).sum::<f64>() / judged.len() as f64).sqrt();
    let lag_s = (0..=500)
        .map(|ms| ms as f64 * 1e-3)
        .min_by(|a, b| rms(*a).total_cmp(&rms(*b)))
        .unwrap_or(0.0);
    let reference_jerk_max_mps3 = samples
        .windows(4)
        .map(|w| {
            let d = [0, 1, 2].map(|i| w[3].2[i] - 3.0 * w[2].2[i] + 3.0 * w[1].2[i] - w[0].2[i]);
            dist(d, [0.0; 3]) / dt.powi(3)
        })
        .fold(0.0, f64::max);
    let s = one.robot_state();
    let status = *one.status();
    CircleFollowed {
        error_rms_m: rms(0.0),
        error_max_m: errors(0.0).fold(0.0, f64::max),
        start_error_max_m: samples
            .iter()
            .filter(|s| s.0 < half_turn_s)
            .map(|(t, p, _)| dist(*p, circle(*t)))
            .fold(0.0, f64::max),
        last_excursion_m: samples[settling_from..]
            .iter()
            .map(|(_, _, r)| dist(*r, last))
            .fold(0.0, f64::max),
        lag_s,
        reference_jerk_max_mps3,
        rejected: s.commands_rejected + status.tasks_rejected,
        discontinuous: s.commands_discontinuous,
        failed_cycles: status.failed_cycles,
        relaxed_cycles: status.relaxed_cycles,
        final_state: status.task_state,
        final_error_m: status.task_error_m,
    }
}

#[test]
fn a_streamed_circle_is_followed_on_the_simulated_robot() {
    // The tasks issue's figure: radius 0.15 m at 0.25 Hz streamed at 50 Hz, two turns, in the
    // vertical plane ahead of the robot (forward and up: the base drives, the arm lifts) and in
    // the horizontal plane (the base turns to move sideways).
    let cfg = Config::from_toml_str("").expect("config");
    for (plane, u, v) in [
        ("vertical x-z", [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ("horizontal x-y", [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
    ] {
        let c = follow_streamed_circle(0.15, 0.25, 50.0, 8.0, u, v);
        println!(
            "circle r 0.15 m at 0.25 Hz streamed at 50 Hz, {plane}: after the first half turn \
             tracking rms {:.2} mm, max {:.2} mm, lag {:.0} ms; first half turn max {:.1} mm; EE \
             reference jerk max {:.2} m/s^3; rejected {}, discontinuous {}, failed cycles {}, \
             relaxed {}; last target {} at {:.4} mm, the reference at most {:.1} mm from it",
            c.error_rms_m * 1e3,
            c.error_max_m * 1e3,
            c.lag_s * 1e3,
            c.start_error_max_m * 1e3,
            c.reference_jerk_max_mps3,
            c.rejected,
            c.discontinuous,
            c.failed_cycles,
            c.relaxed_cycles,
            shared_types::msg::TaskState::from_u32(c.final_state).map_or("?", |s| s.name()),
            c.final_error_m * 1e3,
            c.last_excursion_m * 1e3
        );
        assert_eq!(
            (c.rejected, c.discontinuous, c.failed_cycles),
            (0, 0, 0),
            "{c:?}"
        );
        assert_eq!(
            c.final_state,
            shared_types::msg::TaskState::Settled as u32,
            "{c:?}"
        );
        assert!(c.final_error_m <= cfg.task.tolerance_m, "{c:?}");
        assert!(
            c.reference_jerk_max_mps3 <= cfg.task.max_ee_jerk_mps3 * 1.01,
            "{c:?}"
        );
        // Regression bounds at about 2.5x the figures measured (docs/tasks.md).
        assert!(c.error_max_m <= 3.0e-3, "{c:?}");
        assert!(c.error_rms_m <= 3.0e-3, "{c:?}");
        assert!(c.lag_s <= 0.05, "{c:?}");
        // Braking from the circle's 0.24 m/s within 5 m/s^3 takes 51 mm at the least; measured
        // 51.9 mm.
        assert!(c.last_excursion_m <= 0.13, "{c:?}");
    }
}
