//! `[sim]`: the robot side (simulator and its onboard low-level control).
//!
//! The onboard controllers take their gains from the loaded robot model: a loop is configured by
//! its bandwidth and damping ratio, and the simulator turns those into gains with the inertia it
//! computes from the URDF's masses (so a heavier arm or another URDF keeps the same closed-loop
//! behaviour). The balance loop is an LQR whose weights are given here and whose gains are solved
//! from the linearised model at run time.

use serde::Deserialize;

use super::{
    invalid, non_negative, non_negative_all, per_period_gain, positive, positive_all, ConfigError,
    SAMPLED_LOOP_MAX,
};

/// `[sim]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    /// No fresh valid command for this long engages the safe hold, s (simulation time).
    pub watchdog_timeout_s: f64,
    /// Leg joint torque limit, N m.
    pub leg_torque_max_nm: f64,
    /// Wheel torque limit, N m.
    pub wheel_torque_max_nm: f64,
    /// Arm joint torque limits J1..J6, N m.
    pub arm_torque_max_nm: [f64; 6],

    /// Coulomb friction coefficient of the wheel-ground contact.
    pub ground_friction: f64,
    /// Rapier substeps per step (`IntegrationParameters::num_solver_iterations`): each rebuilds
    /// the multibody's mass matrix, the dominant cost of a step.
    pub solver_substeps: usize,
    /// Projected-Gauss-Seidel iterations per substep (contacts, friction, joint limits): cheap.
    pub solver_pgs_iterations: usize,
    /// Viscous damping of each wheel joint (rolling resistance), N m s/rad.
    pub wheel_damping_nms: f64,
    /// Viscous damping of each leg and arm joint (gearbox losses), N m s/rad.
    pub joint_damping_nms: f64,
    /// Torso tilt (roll or pitch) beyond which the robot counts as fallen, rad.
    pub fallen_tilt_rad: f64,

    /// Balance LQR state weights for [integral of the speed error (m), speed error (m/s),
    /// whole-body COM lean over the axle (m), its rate (m/s)].
    pub balance_q: [f64; 4],
    /// Balance LQR weight of the total wheel torque, 1/(N m)^2.
    pub balance_r: f64,
    /// How often the LQR gains are re-solved from the current mass distribution, Hz.
    pub balance_gain_rate_hz: f64,
    /// Bound of the integrated speed error (the distance the base may be behind or ahead of its
    /// speed reference), m. Limits wind-up after a push or a saturated acceleration.
    pub balance_position_error_max_m: f64,

    /// Onboard shaping of the forward-speed reference: acceleration limit, m/s^2.
    pub base_accel_max_mps2: f64,
    /// Jerk limit of the shaped forward-speed reference, m/s^3.
    pub base_jerk_max_mps3: f64,
    /// Gain pulling the shaped speed reference towards the commanded speed, 1/s.
    pub base_speed_gain_per_s: f64,
    /// Deceleration of the watchdog's safe hold (and of the shaped reference in it), m/s^2.
    pub hold_decel_mps2: f64,

    /// Yaw-rate loop (wheel-speed difference): bandwidth, Hz.
    pub yaw_bandwidth_hz: f64,
    /// Onboard shaping of the yaw-rate reference: acceleration limit, rad/s^2.
    pub yaw_accel_max_radps2: f64,
    /// Torso pitch loop (hip torques keep the torso level): bandwidth, Hz, and damping ratio.
    pub pitch_bandwidth_hz: f64,
    pub pitch_damping_ratio: f64,
    /// Body-height loop (leg extension force): bandwidth, Hz, and damping ratio.
    pub height_bandwidth_hz: f64,
    pub height_damping_ratio: f64,
    /// Torso roll loop (leg-force difference): bandwidth, Hz, and damping ratio.
    pub roll_bandwidth_hz: f64,
    pub roll_damping_ratio: f64,
    /// Hip abduction joints, held at zero: bandwidth, Hz, and damping ratio.
    pub abduction_bandwidth_hz: f64,
    pub abduction_damping_ratio: f64,
    /// Leg synchronisation (hip-torque difference keeping both legs at the same angle, so the
    /// wheels do not scissor): bandwidth, Hz, and damping ratio.
    pub leg_sync_bandwidth_hz: f64,
    pub leg_sync_damping_ratio: f64,
    /// Onboard shaping of the body-height reference: rate limit, m/s.
    pub height_rate_max_mps: f64,

    /// Arm servos J1..J6: position-loop bandwidth, Hz, and damping ratio.
    pub arm_bandwidth_hz: [f64; 6],
    pub arm_damping_ratio: f64,

    /// Gripper fingers' position loop (a joint motor Rapier applies implicitly): bandwidth, Hz,
    /// and damping ratio.
    pub gripper_bandwidth_hz: f64,
    pub gripper_damping_ratio: f64,
    /// A finger slower than this counts as stopped, m/s.
    pub gripper_stall_speed_mps: f64,
    /// Stopped this long while pushing at the effort, the gripper stalls, s.
    pub gripper_stall_time_s: f64,

    /// The scene's objects besides the ground and the robot: something to grasp or to avoid.
    pub objects: Vec<SceneObject>,
}

/// `[[sim.objects]]`: a rigid object in the simulator's scene, fixed in the world or free.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Names the object in errors.
    pub name: String,
    pub shape: ObjectShape,
    /// A box's edges along its own x, y and z; a cylinder's diameter (twice) and its length
    /// along its own z, m.
    pub size_m: [f64; 3],
    /// Its centre in the world, m.
    pub position_m: [f64; 3],
    /// Its orientation in the world: roll, pitch, yaw about the fixed axes (the URDF's
    /// convention), rad. Default level.
    #[serde(default)]
    pub rpy_rad: [f64; 3],
    /// 0 (the default): fixed in the world; otherwise a free body of this mass, kg.
    #[serde(default)]
    pub mass_kg: f64,
}

/// The shape of a [`SceneObject`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectShape {
    Box,
    /// Upright along its own z.
    Cylinder,
}

/// The largest edge of a scene object, m.
pub const OBJECT_SIZE_MAX_M: f64 = 10.0;
/// The largest mass of a free scene object, kg.
pub const OBJECT_MASS_MAX_KG: f64 = 1000.0;

impl SceneObject {
    /// Checks one object; `others` are the objects listed before it (names are unique).
    fn validate(&self, others: &[SceneObject]) -> Result<(), ConfigError> {
        let named = |reason: &str| format!("object {:?}: {reason}", self.name);
        if self.name.trim().is_empty() {
            return invalid(
                "sim.objects.name",
                format!("{:?}", self.name),
                "must not be empty",
            );
        }
        if others.iter().any(|o| o.name == self.name) {
            return invalid("sim.objects.name", &self.name, "must be unique");
        }
        let size_ok = |s: f64| s.is_finite() && s > 0.0 && s <= OBJECT_SIZE_MAX_M;
        if !self.size_m.iter().all(|&s| size_ok(s)) {
            return invalid(
                "sim.objects.size_m",
                format!("{:?}", self.size_m),
                named(&format!(
                    "each must be finite, positive and at most {OBJECT_SIZE_MAX_M}"
                )),
            );
        }
        if self.shape == ObjectShape::Cylinder && self.size_m[0] != self.size_m[1] {
            return invalid(
                "sim.objects.size_m",
                format!("{:?}", self.size_m),
                named("a cylinder's is [diameter, diameter, length]"),
            );
        }
        for (key, v) in [
            ("sim.objects.position_m", &self.position_m),
            ("sim.objects.rpy_rad", &self.rpy_rad),
        ] {
            if v.iter().any(|x| !x.is_finite()) {
                return invalid(key, format!("{v:?}"), named("must be finite"));
            }
        }
        if !(self.mass_kg.is_finite() && (0.0..=OBJECT_MASS_MAX_KG).contains(&self.mass_kg)) {
            return invalid(
                "sim.objects.mass_kg",
                self.mass_kg,
                named(&format!(
                    "must be 0 (fixed) or a free body's mass up to {OBJECT_MASS_MAX_KG}"
                )),
            );
        }
        Ok(())
    }
}

impl SimConfig {
    /// Checks the values' ranges and their consistency with the control period `dt_s`.
    pub fn validate(&self, dt_s: f64) -> Result<(), ConfigError> {
        positive("sim.watchdog_timeout_s", self.watchdog_timeout_s)?;
        if self.watchdog_timeout_s < 2.0 * dt_s {
            return invalid(
                "sim.watchdog_timeout_s",
                self.watchdog_timeout_s,
                "must be at least two control periods (2 timing.dt_s): commands come once \
                 per period",
            );
        }
        positive("sim.leg_torque_max_nm", self.leg_torque_max_nm)?;
        positive("sim.wheel_torque_max_nm", self.wheel_torque_max_nm)?;
        positive_all("sim.arm_torque_max_nm", &self.arm_torque_max_nm)?;
        positive("sim.ground_friction", self.ground_friction)?;
        if !(1..=100).contains(&self.solver_substeps) {
            return invalid(
                "sim.solver_substeps",
                self.solver_substeps,
                "must be in 1..=100",
            );
        }
        if !(1..=100).contains(&self.solver_pgs_iterations) {
            return invalid(
                "sim.solver_pgs_iterations",
                self.solver_pgs_iterations,
                "must be in 1..=100",
            );
        }
        if self.ground_friction > 10.0 {
            return invalid(
                "sim.ground_friction",
                self.ground_friction,
                "must be at most 10 (rubber on a dry floor is about 1)",
            );
        }
        non_negative("sim.wheel_damping_nms", self.wheel_damping_nms)?;
        // Measured (the reach, 12 s, defaults otherwise; test `limits_sweep`): at 0.5 N m s/rad
        // the forward-speed error is 0.056 m/s (0.018 at the default 0.02), at 1 the planner
        // relaxes its EE task, at 2 the robot falls.
        if self.wheel_damping_nms > 0.5 {
            return invalid(
                "sim.wheel_damping_nms",
                self.wheel_damping_nms,
                "must be at most 0.5 N m s/rad (at 2 the drag makes the robot fall)",
            );
        }
        non_negative("sim.joint_damping_nms", self.joint_damping_nms)?;
        // At the arm's 3 rad/s, 10 N m s/rad takes all of its 30 N m (measured: at 10 the
        // reach's attitude is 1.5e-3 rad, at 100 it is 0.01 rad).
        if self.joint_damping_nms > 10.0 {
            return invalid(
                "sim.joint_damping_nms",
                self.joint_damping_nms,
                "must be at most 10 N m s/rad (at 3 rad/s that is an arm joint's whole torque)",
            );
        }
        positive("sim.fallen_tilt_rad", self.fallen_tilt_rad)?;
        if self.fallen_tilt_rad >= std::f64::consts::FRAC_PI_2 {
            return invalid(
                "sim.fallen_tilt_rad",
                self.fallen_tilt_rad,
                "must be below pi/2",
            );
        }
        non_negative_all("sim.balance_q", &self.balance_q)?;
        // The COM lean must be weighted, or the LQR may let the pendulum go.
        positive("sim.balance_q", self.balance_q[2])?;
        positive("sim.balance_r", self.balance_r)?;
        // The gains depend on q / r only; r sets the scale of the Riccati solution, kept far
        // from overflow.
        if !(1e-6..=1e6).contains(&self.balance_r) {
            return invalid(
                "sim.balance_r",
                self.balance_r,
                "must be in [1e-6, 1e6] (scale the weights of sim.balance_q with it)",
            );
        }
        // Measured with the reach (test `limits_sweep`): the robot balances with q_i / r up to
        // 4e13 and falls at 4e14; the Riccati iteration has no solution at q_lean / r = 1e-12
        // (at 1e-9 the robot balances, loosely).
        if let Some(q) = self
            .balance_q
            .iter()
            .find(|&&q| q / self.balance_r > BALANCE_WEIGHT_RATIO_MAX)
        {
            return invalid(
                "sim.balance_q",
                q,
                "each weight divided by sim.balance_r must be at most 1e10",
            );
        }
        if self.balance_q[2] / self.balance_r < BALANCE_LEAN_RATIO_MIN {
            return invalid(
                "sim.balance_q",
                self.balance_q[2],
                "the COM lean weight (third) divided by sim.balance_r must be at least 1e-6",
            );
        }
        positive("sim.balance_gain_rate_hz", self.balance_gain_rate_hz)?;
        if self.balance_gain_rate_hz * dt_s > 1.0 {
            return invalid(
                "sim.balance_gain_rate_hz",
                self.balance_gain_rate_hz,
                "must be at most 1 / timing.dt_s (the gains are re-solved at most once per \
                 period)",
            );
        }
        positive(
            "sim.balance_position_error_max_m",
            self.balance_position_error_max_m,
        )?;
        positive("sim.base_accel_max_mps2", self.base_accel_max_mps2)?;
        positive("sim.base_jerk_max_mps3", self.base_jerk_max_mps3)?;
        positive("sim.base_speed_gain_per_s", self.base_speed_gain_per_s)?;
        per_period_gain(
            "sim.base_speed_gain_per_s",
            self.base_speed_gain_per_s,
            dt_s,
        )?;
        positive("sim.hold_decel_mps2", self.hold_decel_mps2)?;
        positive("sim.yaw_bandwidth_hz", self.yaw_bandwidth_hz)?;
        // The yaw-rate loop is a first-order (rate) loop: its gain is 2 pi f.
        per_period_gain("sim.yaw_bandwidth_hz", omega(self.yaw_bandwidth_hz), dt_s)?;
        positive("sim.yaw_accel_max_radps2", self.yaw_accel_max_radps2)?;
        for (bandwidth, ratio) in [
            (
                ("sim.pitch_bandwidth_hz", self.pitch_bandwidth_hz),
                ("sim.pitch_damping_ratio", self.pitch_damping_ratio),
            ),
            (
                ("sim.height_bandwidth_hz", self.height_bandwidth_hz),
                ("sim.height_damping_ratio", self.height_damping_ratio),
            ),
            (
                ("sim.roll_bandwidth_hz", self.roll_bandwidth_hz),
                ("sim.roll_damping_ratio", self.roll_damping_ratio),
            ),
            (
                ("sim.abduction_bandwidth_hz", self.abduction_bandwidth_hz),
                ("sim.abduction_damping_ratio", self.abduction_damping_ratio),
            ),
            (
                ("sim.leg_sync_bandwidth_hz", self.leg_sync_bandwidth_hz),
                ("sim.leg_sync_damping_ratio", self.leg_sync_damping_ratio),
            ),
        ] {
            servo_loop(bandwidth, ratio, dt_s)?;
        }
        positive("sim.height_rate_max_mps", self.height_rate_max_mps)?;
        for &f in &self.arm_bandwidth_hz {
            servo_loop(
                ("sim.arm_bandwidth_hz", f),
                ("sim.arm_damping_ratio", self.arm_damping_ratio),
                dt_s,
            )?;
        }
        positive("sim.gripper_bandwidth_hz", self.gripper_bandwidth_hz)?;
        // Implicit, so stable at any gain; but a loop sampled once per period cannot be faster
        // than half the sampling rate.
        if self.gripper_bandwidth_hz * 2.0 * dt_s > 1.0 {
            return invalid(
                "sim.gripper_bandwidth_hz",
                self.gripper_bandwidth_hz,
                "must be at most 1 / (2 timing.dt_s)",
            );
        }
        positive("sim.gripper_damping_ratio", self.gripper_damping_ratio)?;
        positive("sim.gripper_stall_speed_mps", self.gripper_stall_speed_mps)?;
        if self.gripper_stall_time_s < dt_s {
            return invalid(
                "sim.gripper_stall_time_s",
                self.gripper_stall_time_s,
                "must be at least one control period (timing.dt_s)",
            );
        }
        for (i, object) in self.objects.iter().enumerate() {
            object.validate(&self.objects[..i])?;
        }
        Ok(())
    }
}

/// Largest `sim.balance_q[i] / sim.balance_r` accepted.
pub const BALANCE_WEIGHT_RATIO_MAX: f64 = 1e10;

/// Smallest `sim.balance_q[2] / sim.balance_r` (the COM lean) accepted.
pub const BALANCE_LEAN_RATIO_MIN: f64 = 1e-6;

fn omega(hz: f64) -> f64 {
    2.0 * std::f64::consts::PI * hz
}

/// A loop given by its bandwidth `f` (Hz) and damping ratio `zeta`: stiffness `I w^2`, damping
/// `2 zeta I w` with `w = 2 pi f`, sampled at `dt_s` (see [`super::sampled_loop`]).
fn servo_loop(
    (bandwidth_key, f): (&'static str, f64),
    (ratio_key, zeta): (&'static str, f64),
    dt_s: f64,
) -> Result<(), ConfigError> {
    positive(bandwidth_key, f)?;
    positive(ratio_key, zeta)?;
    let w = omega(f);
    let m = w * w * dt_s * dt_s + 4.0 * zeta * w * dt_s;
    if m <= SAMPLED_LOOP_MAX {
        return Ok(());
    }
    invalid(
        bandwidth_key,
        f,
        format!(
            "with {ratio_key} = {zeta}, too fast for timing.dt_s: (w dt)^2 + 4 zeta w dt with \
             w = 2 pi f must be at most {SAMPLED_LOOP_MAX}, half the sampled loop's stability \
             limit (it is {m:.3})"
        ),
    )
}
