//! `[emulator]`: the real robot's imperfections, rehearsed by `robot-emulator` (nothing else
//! reads them). All zero: the ideal robot (ground-truth odometry, noiseless sensors, a bus that
//! never drops or delays a frame).

use serde::Deserialize;

use super::{non_negative, ConfigError};

/// `[emulator]`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EmulatorConfig {
    /// Seed of every random draw (the same seed, the same noise, losses and drift).
    pub seed: u64,
    /// Odometry distance scale error: the wheels' effective radius off by this fraction.
    pub odometry_scale_error: f64,
    /// Odometry heading drift, rad/s.
    pub odometry_yaw_drift_radps: f64,
    /// Wheel slip: the odometry's forward speed runs ahead of the ground's by this many seconds
    /// times the forward acceleration (a wheel spinning up slips), s.
    pub wheel_slip_s: f64,
    /// Standard deviation of the IMU's roll and pitch noise, rad.
    pub imu_attitude_noise_rad: f64,
    /// Standard deviation of the IMU's angular velocity noise, rad/s.
    pub imu_gyro_noise_radps: f64,
    /// Standard deviation of the leg joints' position noise, rad.
    pub leg_joint_noise_rad: f64,
    /// Fraction of the arm's feedback frames lost on the bus.
    pub can_frame_loss: f64,
    /// Delay of the arm's feedback frames on the bus (the adapter and its driver), s.
    pub can_frame_delay_s: f64,
    /// Fraction of the base's feedback samples lost on DDS.
    pub dds_sample_loss: f64,
}

impl EmulatorConfig {
    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        for (key, v) in [
            (
                "emulator.odometry_yaw_drift_radps",
                self.odometry_yaw_drift_radps.abs(),
            ),
            (
                "emulator.odometry_scale_error",
                self.odometry_scale_error.abs(),
            ),
            ("emulator.wheel_slip_s", self.wheel_slip_s),
            (
                "emulator.imu_attitude_noise_rad",
                self.imu_attitude_noise_rad,
            ),
            ("emulator.imu_gyro_noise_radps", self.imu_gyro_noise_radps),
            ("emulator.leg_joint_noise_rad", self.leg_joint_noise_rad),
            ("emulator.can_frame_delay_s", self.can_frame_delay_s),
        ] {
            non_negative(key, v)?;
        }
        for (key, v) in [
            ("emulator.can_frame_loss", self.can_frame_loss),
            ("emulator.dds_sample_loss", self.dds_sample_loss),
        ] {
            if !(0.0..1.0).contains(&v) {
                return super::invalid(key, v, "must be a fraction in [0, 1)");
            }
        }
        if self.odometry_scale_error.abs() >= 0.5 {
            return super::invalid(
                "emulator.odometry_scale_error",
                self.odometry_scale_error,
                "must lie within (-0.5, 0.5)",
            );
        }
        if self.can_frame_delay_s > 0.1 {
            return super::invalid(
                "emulator.can_frame_delay_s",
                self.can_frame_delay_s,
                "must not exceed 0.1 s (the bridge's feedback would be stale)",
            );
        }
        Ok(())
    }
}
