//! The real robot's imperfections (`[emulator]`), between the simulation's ground truth and what
//! the robot's interfaces report: odometry that drifts (a scale error, a heading drift, wheel
//! slip while accelerating), noisy sensors (IMU attitude and rates, leg joint positions), and an
//! arm bus that loses and delays frames. DDS sample loss is the base's DDS side's
//! (`tita_ros::RobotSettings::sample_loss`).
//!
//! Pure and seeded: the same `[emulator]` gives the same robot. Nothing here allocates after
//! construction (the delay line's capacity is fixed then).

use std::collections::VecDeque;

use nalgebra::{Rotation2, Vector2};
use piper_can::CanFrame;
use rand::rngs::SmallRng;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use shared_types::config::EmulatorConfig;
use shared_types::msg::RobotState;
use tita_ros::RobotFeedback;

use crate::arm::MAX_FEEDBACK_FRAMES;

/// Why the imperfections cannot be set up (a configuration `Config::validate` refuses).
#[derive(Debug, thiserror::Error)]
pub enum ImperfectionError {
    #[error("emulator noise: {0}")]
    Noise(rand_distr::NormalError),
}

/// Time constant of the acceleration the wheels' slip follows, s.
const SLIP_TIME_CONSTANT_S: f64 = 0.05;

/// What the imperfections did, for the emulator's report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ImperfectionReport {
    /// Arm feedback frames lost on the bus.
    pub can_frames_lost: u64,
    /// The bus's delay of the arm's feedback, control periods.
    pub can_delay_periods: usize,
    /// Odometry minus ground truth at the end: x-y distance, m, and heading, rad.
    pub odometry_error_m: f64,
    pub odometry_yaw_error_rad: f64,
}

/// The odometry the robot integrates from its wheels.
#[derive(Debug, Clone, Copy)]
struct Odometry {
    position_m: Vector2<f64>,
    yaw_error_rad: f64,
    forward_speed_mps: f64,
    lateral_speed_mps: f64,
    last_true_forward_mps: f64,
    forward_accel_mps2: f64,
    last_true_xy: Vector2<f64>,
}

/// The imperfect robot's view of the simulated one.
#[derive(Debug, Clone)]
pub struct Imperfections {
    cfg: EmulatorConfig,
    rng: SmallRng,
    attitude: Normal<f64>,
    gyro: Normal<f64>,
    joint: Normal<f64>,
    odometry: Option<Odometry>,
    /// Frames on their way, with the period they arrive in.
    delay_line: VecDeque<(u64, CanFrame)>,
    delay_periods: usize,
    period: u64,
    report: ImperfectionReport,
}

impl Imperfections {
    pub fn new(cfg: &EmulatorConfig, dt_s: f64) -> Result<Self, ImperfectionError> {
        let normal = |sd: f64| Normal::new(0.0, sd).map_err(ImperfectionError::Noise);
        let delay_periods = (cfg.can_frame_delay_s / dt_s).round() as usize;
        Ok(Self {
            cfg: *cfg,
            rng: SmallRng::seed_from_u64(cfg.seed),
            attitude: normal(cfg.imu_attitude_noise_rad)?,
            gyro: normal(cfg.imu_gyro_noise_radps)?,
            joint: normal(cfg.leg_joint_noise_rad)?,
            odometry: None,
            delay_line: VecDeque::with_capacity(MAX_FEEDBACK_FRAMES * (delay_periods + 1)),
            delay_periods,
            period: 0,
            report: ImperfectionReport {
                can_delay_periods: delay_periods,
                ..ImperfectionReport::default()
            },
        })
    }

    /// What the imperfections did so far.
    pub fn report(&self) -> ImperfectionReport {
        self.report
    }

    /// One control period of the true robot `s` (after the simulator's step): the odometry
    /// integrates its wheels' view of the period's true displacement (exact when ideal).
    pub fn advance(&mut self, s: &RobotState, dt_s: f64) {
        self.period += 1;
        let yaw = s.torso_rpy_rad[2];
        let true_xy = Vector2::new(s.torso_position_m[0], s.torso_position_m[1]);
        let to_heading = Rotation2::new(-yaw);
        // The true planar velocity in the heading frame: forward and lateral.
        let v = to_heading * Vector2::new(s.torso_velocity_mps[0], s.torso_velocity_mps[1]);
        let c = &self.cfg;
        let o = self.odometry.get_or_insert(Odometry {
            position_m: true_xy,
            yaw_error_rad: 0.0,
            forward_speed_mps: v.x,
            lateral_speed_mps: v.y,
            last_true_forward_mps: v.x,
            forward_accel_mps2: 0.0,
            last_true_xy: true_xy,
        });
        // The forward acceleration the slip follows, low-passed over SLIP_TIME_CONSTANT_S (the
        // simulated contact's speed jitters from step to step: a raw difference at 1 kHz is
        // noise, not slip).
        let raw = (v.x - o.last_true_forward_mps) / dt_s;
        o.last_true_forward_mps = v.x;
        o.forward_accel_mps2 += (raw - o.forward_accel_mps2) * dt_s / (SLIP_TIME_CONSTANT_S + dt_s);
        let accel = o.forward_accel_mps2;
        let scale = 1.0 + c.odometry_scale_error;
        // The wheels' view of the step: scaled, and ahead by the slip while accelerating.
        let mut step = to_heading * (true_xy - o.last_true_xy) * scale;
        step.x += c.wheel_slip_s * accel * dt_s;
        o.last_true_xy = true_xy;
        o.forward_speed_mps = v.x * scale + c.wheel_slip_s * accel;
        o.lateral_speed_mps = v.y * scale;
        o.yaw_error_rad += c.odometry_yaw_drift_radps * dt_s;
        o.position_m += Rotation2::new(yaw + o.yaw_error_rad) * step;
        self.report.odometry_error_m = (o.position_m - true_xy).norm();
        self.report.odometry_yaw_error_rad = o.yaw_error_rad;
    }

    /// The arm's feedback frames of this period through the bus: each lost with
    /// `can_frame_loss`, the others arriving `can_frame_delay_s` later. Writes what arrives
    /// this period into `out` (at most `out.len()`); returns how many.
    pub fn bus(&mut self, sent: &[CanFrame], out: &mut [CanFrame]) -> usize {
        for f in sent {
            if self.cfg.can_frame_loss > 0.0 && self.rng.random::<f64>() < self.cfg.can_frame_loss {
                self.report.can_frames_lost += 1;
            } else if self.delay_line.len() < self.delay_line.capacity() {
                self.delay_line
                    .push_back((self.period + self.delay_periods as u64, *f));
            } else {
                // More than the line holds (cannot happen with batches of at most
                // MAX_FEEDBACK_FRAMES): lost, never an allocation.
                self.report.can_frames_lost += 1;
            }
        }
        let mut n = 0;
        while n < out.len() {
            match self.delay_line.front() {
                Some((due, f)) if *due <= self.period => {
                    out[n] = *f;
                    n += 1;
                    self.delay_line.pop_front();
                }
                _ => break,
            }
        }
        n
    }

    /// The true robot's feedback `fb` as the imperfect robot reports it: the odometry's
    /// position, heading and speeds, the sensors' noise.
    pub fn sensors(&mut self, fb: &mut RobotFeedback) {
        let (roll, pitch) = (
            fb.imu.roll_rad + self.attitude.sample(&mut self.rng),
            fb.imu.pitch_rad + self.attitude.sample(&mut self.rng),
        );
        let yaw_error = self.odometry.map_or(0.0, |o| o.yaw_error_rad);
        let yaw = fb.odometry.yaw_rad + yaw_error;
        fb.imu.roll_rad = roll;
        fb.imu.pitch_rad = pitch;
        fb.imu.orientation_xyzw =
            tita_ros::attitude::quaternion_from_roll_pitch_yaw(roll, pitch, yaw);
        for w in &mut fb.imu.angular_velocity_radps {
            *w += self.gyro.sample(&mut self.rng);
        }
        for q in &mut fb.joints.position_rad {
            *q += self.joint.sample(&mut self.rng);
        }
        if let Some(o) = &self.odometry {
            fb.odometry.position_m[0] = o.position_m.x;
            fb.odometry.position_m[1] = o.position_m.y;
            fb.odometry.yaw_rad = yaw;
            fb.odometry.orientation_xyzw =
                tita_ros::attitude::quaternion_from_roll_pitch_yaw(0.0, 0.0, yaw);
            fb.odometry.linear_velocity_mps[0] = o.forward_speed_mps;
            fb.odometry.linear_velocity_mps[1] = o.lateral_speed_mps;
        }
        fb.odometry.angular_velocity_radps = fb.imu.angular_velocity_radps;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ideal() -> EmulatorConfig {
        EmulatorConfig {
            seed: 1,
            odometry_scale_error: 0.0,
            odometry_yaw_drift_radps: 0.0,
            wheel_slip_s: 0.0,
            imu_attitude_noise_rad: 0.0,
            imu_gyro_noise_radps: 0.0,
            leg_joint_noise_rad: 0.0,
            can_frame_loss: 0.0,
            can_frame_delay_s: 0.0,
            dds_sample_loss: 0.0,
        }
    }

    fn driving(t_s: f64, speed_mps: f64) -> RobotState {
        RobotState {
            torso_position_m: [speed_mps * t_s, 0.0, 0.37],
            torso_velocity_mps: [speed_mps, 0.0, 0.0],
            ..RobotState::default()
        }
    }

    /// A 1 % scale error over 10 s at 0.5 m/s: the odometry reads 50 mm too far.
    #[test]
    fn the_odometry_drifts_by_its_scale_error() {
        let mut cfg = ideal();
        cfg.odometry_scale_error = 0.01;
        let mut imp = Imperfections::new(&cfg, 1e-3).expect("ok");
        for k in 0..=10_000 {
            imp.advance(&driving(k as f64 * 1e-3, 0.5), 1e-3);
        }
        let e = imp.report().odometry_error_m;
        assert!((e - 0.05).abs() < 1e-3, "{e}");
        let mut ideal_imp = Imperfections::new(&ideal(), 1e-3).expect("ok");
        for k in 0..=10_000 {
            ideal_imp.advance(&driving(k as f64 * 1e-3, 0.5), 1e-3);
        }
        assert!(ideal_imp.report().odometry_error_m < 1e-9);
    }

    /// A 2-period delay and 10 % loss: frames come out two periods later, about a tenth lost,
    /// in order.
    #[test]
    fn the_bus_delays_and_loses_frames() {
        let mut cfg = ideal();
        cfg.can_frame_delay_s = 0.002;
        cfg.can_frame_loss = 0.1;
        let mut imp = Imperfections::new(&cfg, 1e-3).expect("ok");
        let mut out = [CanFrame::new(0, false, &[]).expect("frame"); MAX_FEEDBACK_FRAMES];
        let mut got = Vec::new();
        for k in 0..1000u32 {
            imp.advance(&RobotState::default(), 1e-3);
            let sent = [
                CanFrame::new(0x2A5, false, &k.to_be_bytes()).expect("frame"),
                CanFrame::new(0x2A6, false, &k.to_be_bytes()).expect("frame"),
            ];
            let n = imp.bus(&sent, &mut out);
            for f in &out[..n] {
                let sent_in = u32::from_be_bytes(f.data()[..4].try_into().expect("4"));
                assert_eq!(sent_in + 2, k, "delay");
                got.push(sent_in);
            }
        }
        let lost = imp.report().can_frames_lost;
        assert!((150..250).contains(&lost), "{lost} of 2000 lost");
        assert!(got.windows(2).all(|w| w[0] <= w[1]));
    }

    /// Noise of the configured spread, the same for the same seed.
    #[test]
    fn sensor_noise_has_its_spread_and_its_seed() {
        let mut cfg = ideal();
        cfg.imu_attitude_noise_rad = 0.01;
        let mut a = Imperfections::new(&cfg, 1e-3).expect("ok");
        let mut b = Imperfections::new(&cfg, 1e-3).expect("ok");
        let mut sq = 0.0;
        for _ in 0..10_000 {
            let rest =
                RobotFeedback::at_rest(tita_ros::FsmMode::new("transform_up").expect("mode"));
            let (mut fa, mut fb) = (rest, rest);
            a.sensors(&mut fa);
            b.sensors(&mut fb);
            assert_eq!(fa.imu.pitch_rad, fb.imu.pitch_rad);
            sq += fa.imu.pitch_rad * fa.imu.pitch_rad;
        }
        let sd = (sq / 10_000.0_f64).sqrt();
        assert!((sd - 0.01).abs() < 5e-4, "{sd}");
    }
}
