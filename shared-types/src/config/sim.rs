//! `[sim]`: the robot side (simulator and its onboard low-level control).

use serde::Deserialize;

use super::{positive, positive_all, ConfigError};

/// `[sim]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// No fresh valid command for this long engages the safe hold, s.
    pub watchdog_timeout_s: f64,
    /// Leg joint torque limit, N m.
    pub leg_torque_max_nm: f64,
    /// Wheel torque limit, N m.
    pub wheel_torque_max_nm: f64,
    /// Arm joint torque limits J1..J6, N m.
    pub arm_torque_max_nm: [f64; 6],
}

impl SimConfig {
    /// Checks the values' ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("sim.watchdog_timeout_s", self.watchdog_timeout_s)?;
        positive("sim.leg_torque_max_nm", self.leg_torque_max_nm)?;
        positive("sim.wheel_torque_max_nm", self.wheel_torque_max_nm)?;
        positive_all("sim.arm_torque_max_nm", &self.arm_torque_max_nm)?;
        Ok(())
    }
}
