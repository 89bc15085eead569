//! [`EmulatedRobot`]: the simulator with the robot's firmware in front of it, one control
//! period at a time. Its caller moves the frames and messages (CAN over a transport, the base's
//! topics over DDS) and keeps the time; this type holds what the robot does with them.
//!
//! Each period:
//! 1. the CAN frames that came in go to the arm's firmware ([`EmulatedRobot::on_frame`]);
//! 2. [`EmulatedRobot::step`]: injected faults due now fire; the base's firmware turns the
//!    command in force into the base target; the arm's firmware advances its MOVE J setpoints;
//!    the simulator steps (onboard control and physics);
//! 3. the arm's feedback frames due this period ([`EmulatedRobot::arm_feedback`]) and the
//!    base's feedback ([`EmulatedRobot::base_feedback`], published by the DDS side at the
//!    robot's rates) report the simulated robot.
//!
//! What the robot's interfaces report, from the simulation: the leg joints (positions,
//! velocities, the applied torques as efforts), the IMU (torso orientation, body rates, the
//! specific force), the odometry (the torso's position and heading and its body-frame
//! velocity), the arm's joint angles and speeds (quantised by the frames); between the
//! simulator's ground truth and the interfaces, the robot's imperfections
//! ([`crate::imperfections`]: odometry drift and wheel slip, sensor noise, a lossy, delaying
//! bus).

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use shared_types::config::Config;
use shared_types::msg::{robot_flags, RobotState};
use sim_svc::Simulator;
use tita_ros::attitude::quaternion_from_roll_pitch_yaw;
use tita_ros::feedback::{ImuSample, JointSample, OdometrySample};
use tita_ros::{FsmMode, ReceivedCommand, RobotFeedback, Stream};

use crate::arm::{
    ArmFirmware, ArmFirmwareError, ArmFirmwareSettings, FeedbackBatch, FirmwareCounters,
    GripperMeasured,
};
use crate::base::{BaseCounters, BaseFirmware};
use crate::imperfections::{ImperfectionError, ImperfectionReport, Imperfections};
use crate::injection::{FaultKind, Injection, Schedule};

/// Why the emulated robot cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum EmulatorError {
    #[error("the simulation")]
    Simulator(#[from] sim_svc::SimError),
    #[error("the arm's firmware")]
    Arm(#[from] ArmFirmwareError),
    #[error("bridge.base.ready_fsm_modes")]
    FsmMode(#[from] tita_ros::fsm_mode::FsmModeError),
    #[error("bridge.base.ready_fsm_modes is empty: the emulated base has no mode to report")]
    NoReadyMode,
    #[error("[emulator]")]
    Imperfections(#[from] ImperfectionError),
    #[error("the robot's model")]
    Model(#[from] tita_model::ModelError),
}

/// The simulated robot behind its native interfaces.
pub struct EmulatedRobot {
    sim: Simulator,
    arm: ArmFirmware,
    base: BaseFirmware,
    schedule: Schedule,
    /// Between the simulation's truth and what the interfaces report (`[emulator]`).
    imperfect: Imperfections,
    /// The robot's model (the arm's forward kinematics of its end-pose frames).
    model: tita_model::RobotModel,
    /// Per base stream (by [`Stream::index`]): still published.
    publishing: [bool; 4],
    arm_feedback_on: bool,
    /// Until when the arm's link carries junk (`can-garbage`), s on the robot's clock.
    garbage_until_s: f64,
    dt_s: f64,
    fallen_at_s: Option<f64>,
    state: RobotState,
}

impl EmulatedRobot {
    /// The robot standing at the configured start (as `sim-svc` starts it), motors of the arm
    /// disabled until the bridge enables them.
    pub fn new(
        cfg: &Config,
        urdf_text: &str,
        injections: Vec<Injection>,
    ) -> Result<Self, EmulatorError> {
        let sim = Simulator::new(cfg, urdf_text)?;
        let arm = ArmFirmware::new(ArmFirmwareSettings::from_config(cfg)?, sim.arm_home_rad())?;
        let ready = cfg
            .bridge
            .base
            .ready_fsm_modes
            .first()
            .ok_or(EmulatorError::NoReadyMode)?;
        let base = BaseFirmware::new(
            FsmMode::new(ready)?,
            sim.base_reference().height_m,
            sim.base_accel_max_mps2(),
            sim.hold_decel_mps2(),
        )?;
        let state = sim.state();
        Ok(Self {
            sim,
            arm,
            base,
            schedule: Schedule::new(injections),
            imperfect: Imperfections::new(&cfg.emulator, cfg.timing.dt_s)?,
            model: tita_model::RobotModel::from_urdf_str(urdf_text)?,
            publishing: [true; 4],
            arm_feedback_on: true,
            garbage_until_s: f64::NEG_INFINITY,
            dt_s: cfg.timing.dt_s,
            fallen_at_s: None,
            state,
        })
    }

    /// The robot's clock (simulated time), s.
    pub fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }

    pub fn arm(&self) -> &ArmFirmware {
        &self.arm
    }

    pub fn arm_counters(&self) -> FirmwareCounters {
        self.arm.counters()
    }

    pub fn base_counters(&self) -> BaseCounters {
        self.base.counters()
    }

    /// Whether a command drives the base.
    pub fn base_driving(&self) -> bool {
        self.base.driving()
    }

    /// When the simulated robot fell, s.
    pub fn fallen_at_s(&self) -> Option<f64> {
        self.fallen_at_s
    }

    /// The injections fired so far.
    pub fn injected(&self) -> &[Injection] {
        self.schedule.fired()
    }

    /// The simulated robot's state after the last period (ground truth, for reports).
    pub fn state(&self) -> &RobotState {
        &self.state
    }

    /// A CAN frame sent to the arm.
    pub fn on_frame(&mut self, frame: &piper_can::frame::CanFrame) {
        self.arm.on_frame(frame);
    }

    /// One control period with `command` in force on the base (`None`: the base's silence
    /// rule stopped it). Returns the injections that fired in it (at most one per call; call
    /// [`Self::injected`] for all).
    pub fn step(&mut self, command: Option<&ReceivedCommand>) -> Option<Injection> {
        let t_s = self.time_s();
        let fired = self.schedule.next_due(t_s);
        if let Some(i) = fired {
            match i.kind {
                FaultKind::ArmOverLimit { joint } => self.arm.inject_over_limit(joint),
                FaultKind::ArmFeedbackSilence => self.arm_feedback_on = false,
                FaultKind::BaseSilence(s) => self.publishing[s.index()] = false,
                FaultKind::CanGarbage => self.garbage_until_s = t_s + crate::garbage::DURATION_S,
            }
        }
        let drive = self.base.update(command);
        let arm = self.arm.step(self.dt_s);
        if let Some(g) = self.arm.gripper_target() {
            if self.sim.gripper().0 != &g {
                self.sim.set_gripper_target(g);
            }
        }
        self.sim
            .step_with(&drive.target, drive.accel_max_mps2, &arm);
        self.sim.fill_state(&mut self.state);
        self.imperfect.advance(&self.state, self.dt_s);
        if self.fallen_at_s.is_none() && self.state.flags & robot_flags::FALLEN != 0 {
            self.fallen_at_s = Some(self.time_s());
            self.base.set_fallen();
        }
        fired
    }

    /// Whether the arm's link carries junk this period (an injected `can-garbage`: the caller
    /// sends [`crate::garbage::PER_PERIOD`] junk datagrams besides the feedback).
    pub fn bus_garbage_due(&self) -> bool {
        self.time_s() < self.garbage_until_s
    }

    /// The arm's feedback frames due this period (none once its feedback was silenced).
    pub fn arm_feedback(&mut self) -> Option<FeedbackBatch> {
        let s = &self.state;
        let flange = self
            .model
            .flange_in_arm_base(&s.arm_q_rad)
            .unwrap_or_else(Isometry3::identity);
        let gripper = GripperMeasured {
            width_m: s.gripper_width_m,
            effort_nm: s.gripper_effort_nm,
        };
        let batch = self
            .arm
            .feedback(&s.arm_q_rad, &s.arm_qd_radps, &flange, &gripper);
        let imperfect = &mut self.imperfect;
        self.arm_feedback_on
            .then(|| batch.passed_through(|sent, out| imperfect.bus(sent, out)))
    }

    /// What the imperfections (`[emulator]`) did so far.
    pub fn imperfections(&self) -> ImperfectionReport {
        self.imperfect.report()
    }

    /// What the base's topics report now: the simulation's truth as the imperfect robot sees
    /// it (drifting odometry, noisy sensors; `[emulator]`).
    pub fn base_feedback(&mut self) -> RobotFeedback {
        let s = &self.state;
        let [roll, pitch, yaw] = s.torso_rpy_rad;
        let orientation = quaternion_from_roll_pitch_yaw(roll, pitch, yaw);
        // The body-frame velocity, Rᵀ v, with R composed from roll, pitch and yaw as the
        // bridge composes it.
        let attitude = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        let body = |v: [f64; 3]| -> [f64; 3] { (attitude.inverse() * Vector3::from(v)).into() };
        let mut fb = RobotFeedback {
            joints: JointSample {
                position_rad: s.leg_q_rad,
                velocity_radps: s.leg_qd_radps,
                effort_nm: self.sim.torques().leg_nm,
                ..JointSample::default()
            },
            imu: ImuSample {
                orientation_xyzw: orientation,
                angular_velocity_radps: s.imu_angular_velocity_radps,
                linear_acceleration_mps2: s.imu_linear_acceleration_mps2,
                roll_rad: roll,
                pitch_rad: pitch,
                ..ImuSample::default()
            },
            odometry: OdometrySample {
                position_m: s.torso_position_m,
                orientation_xyzw: quaternion_from_roll_pitch_yaw(0.0, 0.0, yaw),
                yaw_rad: yaw,
                linear_velocity_mps: body(s.torso_velocity_mps),
                angular_velocity_radps: s.imu_angular_velocity_radps,
                ..OdometrySample::default()
            },
            fsm_mode: self.base.fsm_mode(),
            publishing: self.publishing,
        };
        self.imperfect.sensors(&mut fb);
        fb
    }

    /// Whether base stream `s` is still published.
    pub fn publishing(&self, s: Stream) -> bool {
        self.publishing[s.index()]
    }
}
