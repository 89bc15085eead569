//! Closed-loop behaviour of the simulated robot with its onboard control: every test drives the
//! simulator through its public API, as the service loop will, and asserts on what it measures
//! in the reported `RobotState`.

use shared_types::config::Config;
use shared_types::msg::{robot_flags, RobotState, WholeBodyCommand};
use sim_svc::{CommandRejection, Simulator};
use tita_model::BUILTIN_URDF;

fn simulator() -> Simulator {
    Simulator::new(&Config::default(), BUILTIN_URDF).expect("the built-in robot builds")
}

/// Forward speed of the torso along its heading, m/s.
fn forward_speed(s: &RobotState) -> f64 {
    let yaw = s.torso_rpy_rad[2];
    s.torso_velocity_mps[0] * yaw.cos() + s.torso_velocity_mps[1] * yaw.sin()
}

fn horizontal_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

fn fallen(s: &RobotState) -> bool {
    s.flags & robot_flags::FALLEN != 0
}

fn both_wheels_down(s: &RobotState) -> bool {
    let both = robot_flags::LEFT_WHEEL_CONTACT | robot_flags::RIGHT_WHEEL_CONTACT;
    s.flags & both == both
}

/// Extremes of torso attitude seen over a run.
#[derive(Debug, Default, Clone, Copy)]
struct Attitude {
    pitch: f64,
    roll: f64,
}

impl Attitude {
    fn record(&mut self, s: &RobotState) {
        self.roll = self.roll.max(s.torso_rpy_rad[0].abs());
        self.pitch = self.pitch.max(s.torso_rpy_rad[1].abs());
    }
}

/// Steps `sim` for `duration_s`, sending `make(sim, t)` as a fresh command every step (the
/// planner's 1 kHz), and calls `each` with the state after every step.
fn drive(
    sim: &mut Simulator,
    duration_s: f64,
    mut make: impl FnMut(&Simulator, f64) -> WholeBodyCommand,
    mut each: impl FnMut(&RobotState, &Simulator),
) {
    let t_end = sim.time_s() + duration_s;
    while sim.time_s() < t_end - 1e-9 {
        let cmd = continuous(sim, make(sim, sim.time_s()));
        sim.apply_command(&cmd).expect("test commands are valid");
        sim.step();
        each(&sim.state(), sim);
    }
}

/// `cmd` with its targets moved from the last accepted command by at most what the limits
/// allow in one period, as the planner sends them (a step becomes a ramp at the limit rate).
fn continuous(sim: &Simulator, mut cmd: WholeBodyCommand) -> WholeBodyCommand {
    let prev = *sim.supervisor().last_command();
    sim.command_limits()
        .enforce(&mut cmd, Some(&prev), Config::default().timing.dt_s);
    cmd
}

fn speed_command(sim: &Simulator, speed_mps: f64) -> WholeBodyCommand {
    let mut c = sim.hold_command();
    c.forward_speed_mps = speed_mps;
    c
}

#[test]
fn stands_30_s_without_commands() {
    let mut sim = simulator();
    let start = sim.state().torso_position_m;
    let mut att = Attitude::default();
    let mut drift: f64 = 0.0;
    for _ in 0..30_000 {
        sim.step();
        let s = sim.state();
        att.record(&s);
        drift = drift.max(horizontal_distance(s.torso_position_m, start));
    }
    let s = sim.state();
    println!(
        "stand 30 s: max |pitch| {:.2e} rad, max |roll| {:.2e} rad, max drift {:.2e} m, \
         torso z {:.4} m",
        att.pitch, att.roll, drift, s.torso_position_m[2]
    );
    assert!((s.time_s - 30.0).abs() < 1e-9);
    assert!(att.pitch < 0.005 && att.roll < 0.005, "{att:?}");
    assert!(drift < 0.05, "drift {drift}");
    let cfg = Config::default();
    assert!(
        (s.torso_position_m[2] - cfg.robot.nominal_height_m).abs() < 0.005,
        "stands at the nominal height: {}",
        s.torso_position_m[2]
    );
    assert!(both_wheels_down(&s) && !fallen(&s), "flags {:#b}", s.flags);
    assert_eq!(
        s.flags & robot_flags::WATCHDOG_HOLD,
        0,
        "no hold before any command"
    );
}

#[test]
fn forward_speed_step_to_half_a_metre_per_second_and_back() {
    let mut sim = simulator();
    let start = sim.state().torso_position_m;
    let mut att = Attitude::default();
    let mut speeds = Vec::new();
    let mut rolling = Vec::new();
    let r = sim.model().wheel_radius_m;
    drive(
        &mut sim,
        4.0,
        |s, _| speed_command(s, 0.5),
        |s, _| {
            att.record(s);
            speeds.push(forward_speed(s));
            // Wheel spin in the world: torso pitch rate plus hip, knee and wheel joint rates
            // (all about parallel axes); rolling without slip means r * spin = forward speed.
            let spin = |side: usize| {
                s.imu_angular_velocity_radps[1]
                    + s.leg_qd_radps[side * 4 + 1]
                    + s.leg_qd_radps[side * 4 + 2]
                    + s.leg_qd_radps[side * 4 + 3]
            };
            rolling.push(0.5 * r * (spin(0) + spin(1)));
        },
    );
    let travelled = horizontal_distance(sim.state().torso_position_m, start);
    drive(
        &mut sim,
        4.0,
        |s, _| speed_command(s, 0.0),
        |s, _| {
            att.record(s);
            speeds.push(forward_speed(s));
        },
    );
    // Steady state: the last 1.5 s of each phase (1 ms steps).
    let err_fwd = speeds[2500..4000]
        .iter()
        .map(|v| (v - 0.5).abs())
        .fold(0.0, f64::max);
    let err_back = speeds[6500..8000]
        .iter()
        .map(|v| v.abs())
        .fold(0.0, f64::max);
    let peak = speeds.iter().copied().fold(f64::MIN, f64::max);
    let slip = (2500..4000)
        .map(|k| (rolling[k] - speeds[k]).abs() / 0.5)
        .fold(0.0, f64::max);
    println!(
        "speed step: steady error at 0.5 m/s {err_fwd:.2e}, at 0 {err_back:.2e} m/s, peak \
         {peak:.3} m/s, max |pitch| {:.2e}, max |roll| {:.2e} rad, {travelled:.2} m in 4 s, max \
         wheel slip {slip:.2e}",
        att.pitch, att.roll
    );
    assert!(err_fwd < 0.02 && err_back < 0.02, "{err_fwd} {err_back}");
    assert!(att.pitch < 0.01, "torso pitch {}", att.pitch);
    assert!(travelled > 1.5, "travelled {travelled}");
    assert!(slip < 0.02, "rolling without slip: {slip}");
    assert!(!fallen(&sim.state()));
}

/// A planner's profile (minimum jerk, 0.5 m in 2 s: up to 0.47 m/s and 0.72 m/s² with their
/// feed-forward) is followed by the torso, not only by the wheels: while the acceleration rises
/// the pendulum's lean grows and the torso runs ahead of the axle, so the onboard control must
/// give the axle the torso's speed minus that lean rate (see `sim_svc::balance`). Tracking the
/// axle instead left the torso 0.063 m/s off this profile.
#[test]
fn a_planned_speed_profile_is_followed_by_the_torso() {
    let mut sim = simulator();
    let (distance_m, duration_s) = (0.5, 2.0);
    // Minimum-jerk position s(τ) = 10τ³ - 15τ⁴ + 6τ⁵; its speed and acceleration at time t.
    let profile = |t: f64| {
        let tau = (t / duration_s).clamp(0.0, 1.0);
        let v = distance_m / duration_s
            * (30.0 * tau.powi(2) - 60.0 * tau.powi(3) + 30.0 * tau.powi(4));
        let a = distance_m / duration_s.powi(2)
            * (60.0 * tau - 180.0 * tau.powi(2) + 120.0 * tau.powi(3));
        (v, a)
    };
    let dt_s = Config::default().timing.dt_s;
    let start = sim.state().torso_position_m;
    let mut speed_error_max: f64 = 0.0;
    let mut att = Attitude::default();
    drive(
        &mut sim,
        duration_s + 1.0,
        |s, t| {
            // The command for the coming period, as the planner sends its integrated reference.
            let (v, a) = profile(t + dt_s);
            let mut c = speed_command(s, v);
            c.forward_accel_mps2 = a;
            c
        },
        |s, _| {
            speed_error_max = speed_error_max.max((forward_speed(s) - profile(s.time_s).0).abs());
            att.record(s);
        },
    );
    let travelled = horizontal_distance(sim.state().torso_position_m, start);
    println!(
        "minimum-jerk profile: torso speed error max {speed_error_max:.4} m/s, travelled \
         {travelled:.4} m, max |pitch| {:.2e} rad",
        att.pitch
    );
    assert!(
        speed_error_max < 0.02,
        "torso speed error {speed_error_max} m/s"
    );
    assert!(
        (travelled - distance_m).abs() < 0.01,
        "travelled {travelled} m"
    );
    assert!(!fallen(&sim.state()));
}

#[test]
fn yaw_rate_command_turns_on_the_spot() {
    let mut sim = simulator();
    let start = sim.state();
    let mut att = Attitude::default();
    let mut rates = Vec::new();
    let mut drift: f64 = 0.0;
    let mut unwrapped = 0.0;
    let mut last_yaw = start.torso_rpy_rad[2];
    drive(
        &mut sim,
        4.0,
        |s, _| {
            let mut c = s.hold_command();
            c.yaw_rate_radps = 1.0;
            c
        },
        |s, _| {
            att.record(s);
            rates.push(s.imu_angular_velocity_radps[2]);
            drift = drift.max(horizontal_distance(
                s.torso_position_m,
                start.torso_position_m,
            ));
            let mut d = s.torso_rpy_rad[2] - last_yaw;
            if d > std::f64::consts::PI {
                d -= 2.0 * std::f64::consts::PI;
            } else if d < -std::f64::consts::PI {
                d += 2.0 * std::f64::consts::PI;
            }
            unwrapped += d;
            last_yaw = s.torso_rpy_rad[2];
        },
    );
    let err = rates[2000..4000]
        .iter()
        .map(|w| (w - 1.0).abs())
        .fold(0.0, f64::max);
    println!(
        "yaw: steady rate error {err:.2e} rad/s, turned {unwrapped:.2} rad, max drift {drift:.3} \
         m, max |pitch| {:.2e}, max |roll| {:.2e} rad",
        att.pitch, att.roll
    );
    assert!(err < 0.05, "yaw-rate error {err}");
    assert!(unwrapped > 3.0, "turned {unwrapped}");
    assert!(drift < 0.1, "on the spot: drift {drift}");
    assert!(att.pitch < 0.01 && att.roll < 0.01, "{att:?}");
    assert!(!fallen(&sim.state()));
}

#[test]
fn body_height_changes_across_the_range() {
    let cfg = Config::default();
    let mut sim = simulator();
    let r = sim.model().wheel_radius_m;
    let [lo, hi] = cfg.robot.height_range_m;
    let mut att = Attitude::default();
    let mut report = Vec::new();
    for torso_z in [lo, hi, cfg.robot.nominal_height_m] {
        let mut zs = Vec::new();
        drive(
            &mut sim,
            3.0,
            |s, _| {
                let mut c = s.hold_command();
                c.body_height_m = torso_z - r;
                c
            },
            |s, _| {
                att.record(s);
                zs.push(s.torso_position_m[2]);
            },
        );
        let err = zs[2000..]
            .iter()
            .map(|z| (z - torso_z).abs())
            .fold(0.0, f64::max);
        let k = sim.onboard().balance().gain();
        report.push((torso_z, err, k[0], k[1], k[2], k[3]));
        assert!(err < 0.005, "torso height {torso_z}: error {err}");
    }
    println!(
        "height: (target torso z, steady error, LQR gains) {report:.4?}, max |pitch| {:.2e}, max \
         |roll| {:.2e} rad",
        att.pitch, att.roll
    );
    assert!(att.pitch < 0.01 && att.roll < 0.01, "{att:?}");
    assert!(!fallen(&sim.state()));
    // The gains were re-solved for each height: the shorter pendulum falls faster (its unstable
    // pole grows like sqrt(g / h)) and gets the stiffer lean gain.
    assert!(report[0].4.abs() > report[1].4.abs() * 1.1, "{report:?}");
}

#[test]
fn arm_swinging_at_the_vendor_speed_limit_does_not_topple_the_robot() {
    let cfg = Config::default();
    let mut sim = simulator();
    let model = sim.model().clone();
    let start = sim.state().torso_position_m;
    let home = sim.arm_home_rad();
    // Each of J1..J3 swings through (most of) its range with a peak speed of 3 rad/s.
    let speed = cfg.robot.max_arm_speed_radps;
    let swing: [(f64, f64, f64); 3] = std::array::from_fn(|i| {
        let j = &model.arm[i];
        let centre = 0.5 * (j.lower_rad + j.upper_rad);
        let amplitude = 0.45 * (j.upper_rad - j.lower_rad);
        (centre, amplitude, speed[i] / amplitude)
    });
    let mut att = Attitude::default();
    let mut drift: f64 = 0.0;
    let mut track: f64 = 0.0;
    let mut peak_speed: f64 = 0.0;
    let last_ref = std::cell::Cell::new([0.0; 3]);
    // 1 s minimum-jerk move from home to the swing centres, then a sine whose frequency ramps up
    // over 1 s: the speed never exceeds the limit and the reference stays smooth.
    let move_s = 1.0;
    let ramp_s = 1.0;
    drive(
        &mut sim,
        9.0,
        |s, t| {
            let mut c = s.hold_command();
            let mut refs = [0.0; 3];
            for (i, &(centre, amp, w)) in swing.iter().enumerate() {
                let (q, qd, qdd) = if t < move_s {
                    let u = t / move_s;
                    let p = 10.0 * u.powi(3) - 15.0 * u.powi(4) + 6.0 * u.powi(5);
                    let pd = (30.0 * u * u - 60.0 * u.powi(3) + 30.0 * u.powi(4)) / move_s;
                    let pdd = (60.0 * u - 180.0 * u * u + 120.0 * u.powi(3)) / move_s.powi(2);
                    let d = centre - home[i];
                    (home[i] + d * p, d * pd, d * pdd)
                } else {
                    let tau = t - move_s;
                    // phase' = w * min(tau / ramp, 1)
                    let (phase, rate, rate_d) = if tau < ramp_s {
                        (0.5 * w * tau * tau / ramp_s, w * tau / ramp_s, w / ramp_s)
                    } else {
                        (w * (tau - 0.5 * ramp_s), w, 0.0)
                    };
                    (
                        centre + amp * phase.sin(),
                        amp * phase.cos() * rate,
                        amp * (phase.cos() * rate_d - phase.sin() * rate * rate),
                    )
                };
                c.arm_q_rad[i] = q;
                c.arm_qd_radps[i] = qd;
                c.arm_qdd_radps2[i] = qdd;
                refs[i] = q;
            }
            last_ref.set(refs);
            c
        },
        |s, _| {
            att.record(s);
            drift = drift.max(horizontal_distance(s.torso_position_m, start));
            if s.time_s > move_s + 0.2 {
                for i in 0..3 {
                    track = track.max((s.arm_q_rad[i] - last_ref.get()[i]).abs());
                    peak_speed = peak_speed.max(s.arm_qd_radps[i].abs());
                }
            }
        },
    );
    println!(
        "arm swing: max |pitch| {:.2e}, max |roll| {:.2e} rad, max drift {drift:.3} m, max \
         tracking error {track:.3} rad, peak joint speed {peak_speed:.2} rad/s",
        att.pitch, att.roll
    );
    assert!(
        peak_speed > 2.8,
        "the arm really moved at the limit: {peak_speed}"
    );
    assert!(!fallen(&sim.state()) && both_wheels_down(&sim.state()));
    assert!(att.pitch < 0.05 && att.roll < 0.05, "{att:?}");
    assert!(drift < 0.3, "drift {drift}");
    assert!(track < 0.1, "arm tracking error {track}");
}

#[test]
fn a_30_n_push_for_0_2_s_is_recovered() {
    let mut sim = simulator();
    for _ in 0..500 {
        sim.step();
    }
    let start = sim.state().torso_position_m;
    sim.apply_push([30.0, 0.0, 0.0], 0.2);
    let mut att = Attitude::default();
    let mut excursion: f64 = 0.0;
    let mut peak_speed: f64 = 0.0;
    for _ in 0..5000 {
        sim.step();
        let s = sim.state();
        att.record(&s);
        excursion = excursion.max(horizontal_distance(s.torso_position_m, start));
        peak_speed = peak_speed.max(forward_speed(&s).abs());
    }
    let s = sim.state();
    let back = horizontal_distance(s.torso_position_m, start);
    println!(
        "push 30 N x 0.2 s: peak speed {peak_speed:.3} m/s, max excursion {excursion:.3} m, \
         max |pitch| {:.2e} rad, after 5 s: {back:.3} m from start, speed {:.2e} m/s",
        att.pitch,
        forward_speed(&s)
    );
    assert!(peak_speed > 0.05, "the push moved the robot: {peak_speed}");
    assert!(!fallen(&s) && both_wheels_down(&s));
    assert!(forward_speed(&s).abs() < 0.02 && s.torso_rpy_rad[1].abs() < 0.005);
    assert!(att.pitch < 0.05, "{att:?}");
}

#[test]
fn invalid_commands_are_rejected_and_the_robot_stays_up() {
    let mut sim = simulator();
    let good = |s: &Simulator| speed_command(s, 0.3);
    let mut rejected = 0u64;
    let mut accepted = 0u64;
    let mut speeds = Vec::new();
    for k in 0..4000 {
        // Every step a fresh valid command, every third step also an invalid one after it.
        let c = continuous(&sim, good(&sim));
        sim.apply_command(&c).expect("valid");
        accepted += 1;
        if k % 3 == 0 {
            let mut bad = good(&sim);
            match (k / 3) % 6 {
                0 => bad.forward_speed_mps = f64::NAN,
                1 => bad.body_height_m = 10.0,
                2 => bad.arm_q_rad[1] = -1.0, // J2 below its lower limit of 0
                3 => bad.yaw_rate_radps = f64::INFINITY,
                4 => bad.forward_speed_mps = 50.0,
                _ => bad.arm_qdd_radps2[5] = f64::NAN,
            }
            let err = sim
                .apply_command(&bad)
                .expect_err("invalid command accepted");
            assert!(matches!(
                err,
                CommandRejection::NonFinite { .. } | CommandRejection::OutOfRange { .. }
            ));
            rejected += 1;
        }
        sim.step();
        speeds.push(forward_speed(&sim.state()));
    }
    // A duplicate of the last accepted command is stale.
    let mut dup = good(&sim);
    dup.header.seq -= 1;
    assert_eq!(
        sim.apply_command(&dup),
        Err(CommandRejection::Duplicate(dup.header.seq))
    );
    rejected += 1;
    let s = sim.state();
    let err = speeds[2500..]
        .iter()
        .map(|v| (v - 0.3).abs())
        .fold(0.0, f64::max);
    println!(
        "invalid commands: {} rejected, {} accepted, speed error under the last valid command \
         {err:.2e} m/s",
        s.commands_rejected, s.commands_accepted
    );
    assert_eq!(s.commands_rejected, rejected);
    assert_eq!(s.commands_accepted, accepted);
    assert!(err < 0.02, "kept tracking the last valid command: {err}");
    assert!(!fallen(&s) && s.flags & robot_flags::WATCHDOG_HOLD == 0);
}

#[test]
fn watchdog_holds_and_releases() {
    let cfg = Config::default();
    let mut sim = simulator();
    let mut arm = sim.arm_home_rad();
    arm[0] = 0.5;
    let moving = |s: &Simulator| {
        let mut c = speed_command(s, 0.5);
        c.arm_q_rad = arm;
        c
    };
    drive(&mut sim, 3.0, |s, _| moving(s), |_, _| {});
    let last_command_time = sim.time_s();
    let height_before = sim.state().torso_position_m[2];
    assert!((forward_speed(&sim.state()) - 0.5).abs() < 0.02);
    // Silence: the hold engages just after the timeout.
    let mut engaged_at = None;
    let mut speeds = Vec::new();
    for _ in 0..3000 {
        sim.step();
        let s = sim.state();
        if engaged_at.is_none() && s.flags & robot_flags::WATCHDOG_HOLD != 0 {
            engaged_at = Some(s.time_s);
        }
        speeds.push(forward_speed(&s));
    }
    let engaged_at = engaged_at.expect("hold engaged");
    let delay = engaged_at - last_command_time;
    let s = sim.state();
    // Deceleration over 50 ms windows, once the hold has taken over.
    let decel = speeds
        .windows(51)
        .map(|w| (w[0] - w[50]) / 0.05)
        .fold(f64::MIN, f64::max);
    println!(
        "watchdog: hold after {:.1} ms of silence, max deceleration {decel:.2} m/s^2, speed \
         after 3 s {:.2e} m/s, height change {:.2e} m, J1 {:.3} rad",
        delay * 1e3,
        forward_speed(&s),
        s.torso_position_m[2] - height_before,
        s.arm_q_rad[0]
    );
    assert!(delay > cfg.sim.watchdog_timeout_s && delay < cfg.sim.watchdog_timeout_s + 0.003);
    assert_eq!(s.watchdog_trips, 1);
    assert!(forward_speed(&s).abs() < 0.02, "stopped");
    assert!(
        decel < 1.5 * cfg.sim.hold_decel_mps2,
        "bounded deceleration {decel}"
    );
    assert!(
        (s.torso_position_m[2] - height_before).abs() < 0.005,
        "height held"
    );
    assert!((s.arm_q_rad[0] - 0.5).abs() < 0.02, "arm held");
    assert!(!fallen(&s));
    // The next valid command resumes tracking.
    drive(&mut sim, 2.0, |s, _| moving(s), |_, _| {});
    let s = sim.state();
    assert_eq!(s.flags & robot_flags::WATCHDOG_HOLD, 0);
    assert_eq!(s.watchdog_trips, 1);
    assert!((forward_speed(&s) - 0.5).abs() < 0.02, "resumed");
}

#[test]
fn two_runs_with_the_same_inputs_are_bit_identical() {
    let run = || {
        let mut sim = simulator();
        let mut trace = Vec::new();
        drive(
            &mut sim,
            1.5,
            |s, t| {
                let mut c = speed_command(s, 0.4 * (t * 2.0).sin());
                c.yaw_rate_radps = 0.3;
                c.arm_q_rad[0] = 0.3 * t;
                c
            },
            |s, _| trace.push(*s),
        );
        sim.apply_push([0.0, 20.0, 0.0], 0.1);
        for _ in 0..500 {
            sim.step();
            trace.push(sim.state());
        }
        trace
    };
    let (a, b) = (run(), run());
    assert_eq!(a.len(), b.len());
    let bits = |s: &RobotState| {
        let mut v: Vec<u64> = Vec::new();
        v.extend(
            s.leg_q_rad
                .iter()
                .chain(&s.arm_q_rad)
                .chain(&s.torso_position_m)
                .map(|x| x.to_bits()),
        );
        v.extend(
            s.torso_rpy_rad
                .iter()
                .chain(&s.torso_velocity_mps)
                .chain(&s.imu_linear_acceleration_mps2)
                .map(|x| x.to_bits()),
        );
        v.extend(
            s.tcp_position_m
                .iter()
                .chain(&s.leg_qd_radps)
                .chain(&s.arm_qd_radps)
                .map(|x| x.to_bits()),
        );
        v.push(u64::from(s.flags));
        v
    };
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert_eq!(bits(x), bits(y), "diverged at step {i}");
        assert_eq!(x, y);
    }
    // And the run did something.
    let moved = horizontal_distance(a[0].torso_position_m, a[a.len() - 1].torso_position_m);
    assert!(moved > 0.05, "{moved}");
}

/// Arm targets toggled between their limits every 200 ms (with every step a fresh command) are
/// rejected as discontinuous: the arm keeps its last valid targets and the robot stays up.
#[test]
fn toggling_arm_targets_are_rejected_and_the_robot_stays_up() {
    let mut sim = simulator();
    let limits = sim.command_limits().clone();
    let mut att = Attitude::default();
    let mut rejected = 0u64;
    for k in 0..3000u64 {
        let mut c = sim.hold_command();
        let high = (k / 200) % 2 == 1;
        for j in 0..6 {
            c.arm_q_rad[j] = if high {
                limits.arm_upper_rad[j]
            } else {
                limits.arm_lower_rad[j]
            };
        }
        if let Err(e) = sim.apply_command(&c) {
            assert!(matches!(e, CommandRejection::Discontinuous { .. }), "{e}");
            rejected += 1;
        }
        sim.step();
        let s = sim.state();
        att.record(&s);
        assert!(!fallen(&s), "fell at step {k}");
    }
    let s = sim.state();
    println!(
        "toggling: {rejected} of 3000 rejected, {att:?}, arm {:?}",
        s.arm_q_rad
    );
    assert_eq!(rejected, 3000);
    assert_eq!(s.commands_rejected, 3000);
    assert_eq!(s.commands_discontinuous, 3000);
    assert!(att.pitch < 0.01 && att.roll < 0.01, "{att:?}");
    for (q, home) in s.arm_q_rad.iter().zip(sim.arm_home_rad()) {
        assert!((q - home).abs() < 0.02, "arm moved: {:?}", s.arm_q_rad);
    }
}
