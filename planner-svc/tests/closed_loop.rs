//! Closed-loop proof of the planner on a kinematic plant that applies q̈ exactly at Δt = 1 ms.
//!
//! Every constraint is re-checked here, at every cycle, from the plant's own states, not from the
//! solver's report.

use nalgebra::Vector3;
use planner_svc::plant::KinematicPlant;
use planner_svc::qp::kkt::KktResiduals;
use planner_svc::{Planner, TaskRequest};
use shared_types::config::{Config, EeTaskMode, RollingForm};
use shared_types::msg::{CycleMode, TaskKind};
use shared_types::NQ;
use tita_model::kinematics::coord;

/// What a run measured.
#[derive(Debug, Default)]
struct Run {
    cycles: usize,
    final_error_m: f64,
    final_error_xyz_m: [f64; 3],
    tracking_error_max_m: f64,
    torso_travel_m: f64,
    lateral_speed_max_mps: f64,
    constraint_violations: Vec<String>,
    hard: usize,
    relaxed: usize,
    soft: usize,
    fallback: usize,
    non_finite: usize,
    final_q: [f64; NQ],
    forward_speed_max_mps: f64,
    /// Change of the EE's horizontal distance from the torso origin, start to end, m.
    arm_extension_m: f64,
}

fn start_q(cfg: &Config) -> [f64; NQ] {
    tita_model::home_configuration(&cfg.robot)
}

fn run(cfg: &Config, kind: TaskKind, target: [f64; 3], mode: EeTaskMode, seconds: f64) -> Run {
    let mut planner = Planner::new(cfg, tita_model::BUILTIN_URDF).expect("planner");
    let dt = cfg.timing.dt_s;
    let q0 = start_q(cfg);
    let mut plant = KinematicPlant::at_rest(q0, dt);
    planner
        .set_task(TaskRequest {
            id: 1,
            kind,
            target_m: target,
            duration_s: 0.0,
            mode: Some(mode),
            sent_s: None,
            orientation: None,
        })
        .expect("task");
    let model = planner.kinematics().model().clone();
    let r = &cfg.robot;
    let tol = 1e-7;
    let mut out = Run::default();
    let mut qdd_prev = [0.0; NQ];
    let steps = (seconds / dt).round() as usize;
    for k in 0..steps {
        let input = plant.input();
        let o = planner.step(&input).expect("cycle");
        out.cycles += 1;
        match o.mode {
            CycleMode::Hard => out.hard += 1,
            CycleMode::Relaxed => out.relaxed += 1,
            CycleMode::Soft => out.soft += 1,
            CycleMode::Fallback => out.fallback += 1,
            CycleMode::Idle => {}
        }
        if !o.qdd.iter().chain(&o.q_next).all(|v| v.is_finite()) {
            out.non_finite += 1;
            break;
        }
        let ee_err = (Vector3::from(o.ee_desired_m) - Vector3::from(o.ee_position_m)).norm();
        out.tracking_error_max_m = out.tracking_error_max_m.max(ee_err);

        // Independent checks of the applied accelerations against the raw limits.
        let heading = input.q[coord::YAW] + input.qd[coord::YAW] * dt;
        let (s, c) = heading.sin_cos();
        let fwd = |v: &[f64; NQ]| c * v[coord::X] + s * v[coord::Y];
        let mut violate = |what: String| {
            if out.constraint_violations.len() < 20 {
                out.constraint_violations.push(format!("cycle {k}: {what}"));
            }
        };
        let a = &o.qdd;
        if (fwd(a) - fwd(&qdd_prev)).abs() > cfg.planner.epsilon[0] + tol {
            violate(format!("eq. 13 forward {} -> {}", fwd(&qdd_prev), fwd(a)));
        }
        if (a[coord::Z] - qdd_prev[coord::Z]).abs() > cfg.planner.epsilon[1] + tol {
            violate("eq. 13 height".into());
        }
        if (a[coord::YAW] - qdd_prev[coord::YAW]).abs() > cfg.planner.epsilon[2] + tol {
            violate("eq. 13 yaw".into());
        }
        let acc_max = [
            (fwd(a), r.max_forward_accel_mps2, "forward accel"),
            (a[coord::Z], r.max_height_accel_mps2, "height accel"),
            (a[coord::YAW], r.max_yaw_accel_radps2, "yaw accel"),
            (a[coord::J1], r.max_arm_accel_radps2[0], "J1 accel"),
            (a[coord::J2], r.max_arm_accel_radps2[1], "J2 accel"),
            (a[coord::J3], r.max_arm_accel_radps2[2], "J3 accel"),
        ];
        for (v, m, name) in acc_max {
            if v.abs() > m + tol {
                violate(format!("{name} {v}"));
            }
        }
        qdd_prev = o.qdd;
        plant.apply(&o);

        // The state after the step: positions (eq. 11), velocities, rolling.
        let q = &plant.q;
        let qd = &plant.qd;
        if q[coord::Z] < r.height_range_m[0] - tol || q[coord::Z] > r.height_range_m[1] + tol {
            violate(format!("height {}", q[coord::Z]));
        }
        for j in 0..3 {
            let range = model.arm_ranges[j];
            if q[coord::J1 + j] < range.lower_rad - tol || q[coord::J1 + j] > range.upper_rad + tol
            {
                violate(format!("J{} position {}", j + 1, q[coord::J1 + j]));
            }
            if qd[coord::J1 + j].abs() > r.max_arm_speed_radps[j] + tol {
                violate(format!("J{} speed {}", j + 1, qd[coord::J1 + j]));
            }
        }
        let (s1, c1) = q[coord::YAW].sin_cos();
        let v_fwd = c1 * qd[coord::X] + s1 * qd[coord::Y];
        let v_lat = -s1 * qd[coord::X] + c1 * qd[coord::Y];
        out.forward_speed_max_mps = out.forward_speed_max_mps.max(v_fwd.abs());
        out.lateral_speed_max_mps = out.lateral_speed_max_mps.max(v_lat.abs());
        if v_fwd.abs() > r.max_forward_speed_mps + 1e-6 {
            violate(format!("forward speed {v_fwd}"));
        }
        if qd[coord::Z].abs() > r.max_height_rate_mps + tol {
            violate(format!("height rate {}", qd[coord::Z]));
        }
        if qd[coord::YAW].abs() > r.max_yaw_rate_radps + tol {
            violate(format!("yaw rate {}", qd[coord::YAW]));
        }
    }
    let ee = planner.kinematics().ee_position(&plant.q);
    let err = Vector3::from(target) - ee;
    out.final_error_m = err.norm();
    out.final_error_xyz_m = err.into();
    out.torso_travel_m = (plant.q[coord::X] - q0[coord::X]).hypot(plant.q[coord::Y] - q0[coord::Y]);
    out.final_q = plant.q;
    let reach = |q: &[f64; NQ]| {
        let p = planner.kinematics().ee_position(q);
        (p.x - q[coord::X]).hypot(p.y - q[coord::Y])
    };
    out.arm_extension_m = reach(&plant.q) - reach(&q0);
    out
}

fn start_ee(cfg: &Config) -> Vector3<f64> {
    let planner = Planner::new(cfg, tita_model::BUILTIN_URDF).expect("planner");
    planner.kinematics().ee_position(&start_q(cfg))
}

/// The paper's reach: EE from its start to world x = 2.0 m, z = 0.8 m (y unchanged).
#[test]
fn paper_reach_converges_in_hard_mode() {
    let cfg = Config::default();
    let y0 = start_ee(&cfg).y;
    let r = run(
        &cfg,
        TaskKind::Reach,
        [2.0, y0, 0.8],
        EeTaskMode::Auto,
        10.0,
    );
    println!("{r:#?}");
    assert!(
        r.constraint_violations.is_empty(),
        "{:?}",
        r.constraint_violations
    );
    assert_eq!(r.non_finite, 0);
    assert_eq!(r.fallback, 0, "no failed solve");
    assert_eq!(r.relaxed, 0, "stays hard");
    assert!(
        r.final_error_m < 1e-4,
        "final EE error {} m",
        r.final_error_m
    );
    assert!(
        r.lateral_speed_max_mps < 1e-4,
        "lateral {}",
        r.lateral_speed_max_mps
    );
    assert!(
        r.torso_travel_m > 1.0,
        "torso drives forward: {} m",
        r.torso_travel_m
    );
    assert!(
        r.tracking_error_max_m < 5e-3,
        "tracking {}",
        r.tracking_error_max_m
    );
}

/// The paper's rolling form (eq. 12, cross-multiplied) also drives the straight reach.
#[test]
fn paper_rolling_form_reaches_too() {
    let mut cfg = Config::default();
    cfg.planner.rolling = RollingForm::Paper;
    let y0 = start_ee(&cfg).y;
    let r = run(
        &cfg,
        TaskKind::Reach,
        [2.0, y0, 0.8],
        EeTaskMode::Auto,
        10.0,
    );
    assert!(
        r.constraint_violations.is_empty(),
        "{:?}",
        r.constraint_violations
    );
    assert_eq!(r.fallback, 0);
    assert!(
        r.final_error_m < 1e-4,
        "final EE error {} m",
        r.final_error_m
    );
    // Eq. (12): the torso stays on the line through the origin along its heading.
    let (s, c) = r.final_q[coord::YAW].sin_cos();
    let off_line = r.final_q[coord::X] * s - r.final_q[coord::Y] * c;
    assert!(off_line.abs() < 1e-6, "off its line by {off_line}");
}

/// A target to the side needs the base to turn; the wheels never slip sideways.
#[test]
fn side_target_turns_the_base() {
    let cfg = Config::default();
    let r = run(
        &cfg,
        TaskKind::Reach,
        [1.0, 1.0, 0.6],
        EeTaskMode::Auto,
        12.0,
    );
    println!("{r:#?}");
    assert!(
        r.constraint_violations.is_empty(),
        "{:?}",
        r.constraint_violations
    );
    assert_eq!(r.fallback, 0);
    assert!(
        r.final_error_m < 1e-4,
        "final EE error {} m",
        r.final_error_m
    );
    assert!(
        r.lateral_speed_max_mps < 1e-3,
        "lateral {}",
        r.lateral_speed_max_mps
    );
    assert!(
        r.final_q[coord::YAW].abs() > 0.2,
        "base turned: yaw {}",
        r.final_q[coord::YAW]
    );
}

/// The target as given, without the closest-reachable goal.
fn as_given() -> Config {
    let mut cfg = Config::default();
    cfg.planner.trajectory.closest_reachable = false;
    cfg
}

/// Above the arm's height reach, planned as given: `auto` gives a bounded best effort through
/// relaxed cycles.
#[test]
fn unreachable_target_gives_bounded_best_effort() {
    let cfg = as_given();
    let y0 = start_ee(&cfg).y;
    let target = [1.0, y0, 2.0];
    let r = run(&cfg, TaskKind::Reach, target, EeTaskMode::Auto, 20.0);
    println!("{r:#?}");
    assert_eq!(r.non_finite, 0);
    assert!(
        r.constraint_violations.is_empty(),
        "{:?}",
        r.constraint_violations
    );
    assert!(r.relaxed > 0, "auto reports relaxed cycles");
    assert_eq!(r.fallback, 0);
    // Best effort: the EE ends as high as the robot goes, under the target.
    assert!(r.final_error_xyz_m[2] > 0.3, "target is out of reach");
    // Horizontally the best effort ends within a few centimetres. Where depends on the solver's
    // last digits: with the height out of reach the EE task's horizontal pull is a small part of
    // the clipped reference, and the base's yaw, held by damping alone, wanders (by 1 to 2.5 rad
    // over these 20 s, with either solver); the EE's x and y ended 2 to 5.4 cm off. This is why
    // the default plans to the closest reachable point instead (the test above).
    let horizontal = r.final_error_xyz_m[0].hypot(r.final_error_xyz_m[1]);
    assert!(
        horizontal < 2.0 * cfg.planner.ee_error_max_m,
        "x, y reached: {:?}",
        r.final_error_xyz_m
    );
}

/// The same target with the default closest-reachable goal: every cycle hard, no limit
/// crossed, the EE ends on the target horizontally and as high as the goal band allows.
#[test]
fn unreachable_target_ends_at_the_closest_reachable_point() {
    let cfg = Config::default();
    let y0 = start_ee(&cfg).y;
    let target = [1.0, y0, 2.0];
    let band = Planner::new(&cfg, tita_model::BUILTIN_URDF)
        .expect("planner")
        .reachable_heights()
        .goal_m;
    let r = run(&cfg, TaskKind::Reach, target, EeTaskMode::Auto, 12.0);
    println!("{r:#?}");
    assert_eq!(r.non_finite, 0);
    assert!(
        r.constraint_violations.is_empty(),
        "{:?}",
        r.constraint_violations
    );
    assert_eq!((r.relaxed, r.fallback), (0, 0));
    let e = r.final_error_xyz_m;
    assert!(e[0].hypot(e[1]) < 1e-4, "x, y reached: {e:?}");
    // The error is measured against the requested target: what is left is its height above
    // the band.
    assert!(
        (e[2].abs() - (2.0 - band.hi)).abs() < 1e-4,
        "{e:?} vs {band:?}"
    );
}

/// The same target in `hard` mode: infeasible cycles are detected, reported, and replaced by
/// the braking fallback; nothing non-finite leaves the planner and no limit is crossed.
#[test]
fn infeasible_hard_case_is_detected() {
    let cfg = as_given();
    let y0 = start_ee(&cfg).y;
    let r = run(&cfg, TaskKind::Reach, [1.0, y0, 2.0], EeTaskMode::Hard, 8.0);
    println!("{r:#?}");
    assert_eq!(r.non_finite, 0);
    assert!(r.fallback > 0, "infeasible cycles detected");
    assert!(
        r.constraint_violations.is_empty(),
        "{:?}",
        r.constraint_violations
    );
}

/// Soft mode (section 4.1) tracks the reach with a small steady-state error.
#[test]
fn soft_mode_reaches() {
    let cfg = Config::default();
    let y0 = start_ee(&cfg).y;
    let r = run(
        &cfg,
        TaskKind::Reach,
        [2.0, y0, 0.8],
        EeTaskMode::Soft,
        10.0,
    );
    assert!(
        r.constraint_violations.is_empty(),
        "{:?}",
        r.constraint_violations
    );
    assert_eq!(r.fallback, 0);
    assert!(r.soft > 0);
    assert!(
        r.final_error_m < 1e-3,
        "final EE error {} m",
        r.final_error_m
    );
}

/// The solutions satisfy the KKT conditions, evaluated from the planner's own problem data.
#[test]
fn solutions_satisfy_kkt_conditions() {
    let cfg = Config::default();
    for (target, mode) in [
        ([2.0, 0.0, 0.8], EeTaskMode::Hard),
        ([1.0, 1.0, 0.6], EeTaskMode::Soft),
        ([1.0, 0.0, 2.0], EeTaskMode::Auto),
    ] {
        let mut planner = Planner::new(&cfg, tita_model::BUILTIN_URDF).expect("planner");
        let mut plant = KinematicPlant::at_rest(start_q(&cfg), cfg.timing.dt_s);
        planner
            .set_task(TaskRequest {
                id: 1,
                kind: TaskKind::Reach,
                target_m: target,
                duration_s: 0.0,
                mode: Some(mode),
                sent_s: None,
                orientation: None,
            })
            .expect("task");
        let mut checked = 0;
        for k in 0..6000 {
            let o = planner.step(&plant.input()).expect("cycle");
            if k % 250 == 0 && o.mode != CycleMode::Fallback {
                let which = if o.mode == CycleMode::Hard { 0 } else { 1 };
                let (qp, x, z) = planner.last_problems()[which];
                let res = KktResiduals::evaluate(qp, x, z);
                assert!(
                    res.holds(qp, x, 1e-6),
                    "{target:?} {mode:?} cycle {k}: {res:?}"
                );
                checked += 1;
            }
            plant.apply(&o);
        }
        assert!(checked >= 20);
    }
}
