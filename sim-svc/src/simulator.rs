//! The façade: a simulated TITA-PiPER with its onboard control, stepped by the caller.
//!
//! ```no_run
//! use shared_types::{config::Config, msg::WholeBodyCommand};
//! use tita_model::BUILTIN_URDF;
//! use sim_svc::Simulator;
//!
//! let cfg = Config::default();
//! let mut sim = Simulator::new(&cfg, BUILTIN_URDF).expect("builds");
//! let cmd = sim.hold_command(); // stand where you are
//! sim.apply_command(&cmd).expect("valid");
//! for _ in 0..1000 {
//!     sim.step();
//! }
//! let state = sim.state();
//! assert!(state.time_s > 0.99);
//! ```

use rapier3d::glamx::DVec3;
use rapier3d::prelude::PhysicsWorld;
use shared_types::config::Config;
use shared_types::msg::{gripper_flags, CycleMode, RobotState, WholeBodyCommand};
use shared_types::N_ARM;

use crate::arm::JointRef;
use crate::error::SimError;
use crate::gripper::{GripperDrive, GripperReading, GripperSettings, GripperTarget};
use crate::legs::LegGeometry;
use crate::onboard::{Diagnostics, Onboard, Torques};
use crate::sensors::{self, Measurement, GRAVITY};
use crate::world::{apply_joint_torque, drive_finger, SimRobot, World};
use robot_side::{
    BaseReference, BaseTarget, CommandLimits, CommandRejection, Directive, RobotSide,
    ShapingLimits, Supervisor,
};
use shared_types::contract::{ArmJointLimits, RobotBounds};

/// Clearance between the wheels and the ground at start, m (settles in the first steps).
const START_CLEARANCE_M: f64 = 0.0005;
/// Fore-aft wheel offset the height range must stay reachable with (lean for acceleration), m.
const LEAN_MARGIN_M: f64 = 0.05;

/// The simulated robot.
pub struct Simulator {
    world: World,
    meas: Measurement,
    onboard: Onboard,
    supervisor: Supervisor,
    shaping: ShapingLimits,
    hold_decel_mps2: f64,
    base_ref: BaseReference,
    arm_ref: [JointRef; N_ARM],
    arm_home_rad: [f64; N_ARM],
    gripper: GripperDrive,
    /// Latched once the torso tilted beyond recovery or touched the ground.
    fallen: bool,
    fallen_tilt_rad: f64,
    dt_s: f64,
    steps: u64,
    push: Option<(DVec3, u64)>,
    prev_torso_velocity: DVec3,
    specific_force: DVec3,
    torques: Torques,
    /// Added to the total wheel torque of the next step (system identification).
    wheel_excitation_nm: f64,
    wheel_torque_max_nm: f64,
}

fn config_error(key: &'static str, reason: impl Into<String>) -> SimError {
    SimError::Config {
        key,
        reason: reason.into(),
    }
}

impl Simulator {
    /// Builds the world from `urdf_text` and stands the robot up at the nominal height with the
    /// arm at home, balanced (wheels under the whole-body centre of mass, torso level).
    pub fn new(cfg: &Config, urdf_text: &str) -> Result<Self, SimError> {
        cfg.validate()
            .map_err(|e| config_error("config", e.to_string()))?;
        let mut world = World::build(cfg, urdf_text)?;
        let model = world.model.clone();
        let r = model.wheel_radius_m;
        let body_height_m = cfg.robot.nominal_height_m - r;

        let mut arm_home_rad = [0.0; N_ARM];
        arm_home_rad[..3].copy_from_slice(&cfg.robot.arm_home_rad);
        arm_home_rad[3..].copy_from_slice(&cfg.robot.arm_hold_j456_rad);
        for (i, j) in model.arm.iter().enumerate() {
            if !(j.lower_rad..=j.upper_rad).contains(&arm_home_rad[i]) {
                return Err(config_error(
                    if i < 3 {
                        "robot.arm_home_rad"
                    } else {
                        "robot.arm_hold_j456_rad"
                    },
                    format!("{} outside the range of {}", arm_home_rad[i], j.name),
                ));
            }
        }

        let geometry: [LegGeometry; 2] = std::array::from_fn(|s| LegGeometry {
            thigh: model.legs[s].thigh_xz,
            shank: model.legs[s].shank_xz,
        });
        let mut meas = Measurement::new(&model);
        // Hip axis height in the torso frame (read once from a posture at zero angles).
        world.set_posture(DVec3::new(0.0, 0.0, 1.0), &[])?;
        meas.read(&world);
        let torso0 = meas.bodies[model.torso];
        let hip_z: [f64; 2] = std::array::from_fn(|s| {
            (torso0.rotation.inverse()
                * (meas.bodies[model.legs[s].hip.child].origin - torso0.origin))
                .z
        });

        // The configured height range must be reachable with room to lean.
        let leg_angles = |s: usize, body_h: f64, x: f64| -> Option<(f64, f64)> {
            let leg = &model.legs[s];
            geometry[s]
                .inverse([x, -(body_h + hip_z[s])])
                .filter(|(h, k)| {
                    (leg.hip.lower_rad..=leg.hip.upper_rad).contains(h)
                        && (leg.knee.lower_rad..=leg.knee.upper_rad).contains(k)
                })
        };
        for h in [
            cfg.robot.height_range_m[0] - r,
            cfg.robot.height_range_m[1] - r,
        ] {
            for s in 0..2 {
                for x in [-LEAN_MARGIN_M, LEAN_MARGIN_M] {
                    if leg_angles(s, h, x).is_none() {
                        return Err(config_error(
                            "robot.height_range_m",
                            format!(
                                "body height {h:.3} m (torso {:.3} m) not reachable by the legs",
                                h + r
                            ),
                        ));
                    }
                }
            }
        }

        // Stand up: wheels under the whole-body centre of mass, torso level.
        let mut wheel_x = 0.0;
        for _ in 0..8 {
            let mut angles: Vec<(usize, f64)> = Vec::new();
            for s in 0..2 {
                let (hip, knee) = leg_angles(s, body_height_m, wheel_x).ok_or_else(|| {
                    config_error("robot.nominal_height_m", "not reachable by the legs")
                })?;
                let leg = &model.legs[s];
                angles.extend([
                    (leg.abduction.link_id, 0.0),
                    (leg.hip.link_id, hip),
                    (leg.knee.link_id, knee),
                ]);
            }
            angles.extend(
                model
                    .arm
                    .iter()
                    .zip(arm_home_rad)
                    .map(|(j, q)| (j.link_id, q)),
            );
            world.set_posture(
                DVec3::new(0.0, 0.0, body_height_m + r + START_CLEARANCE_M),
                &angles,
            )?;
            meas.read(&world);
            let axle = (meas.bodies[model.legs[0].wheel.child].com
                + meas.bodies[model.legs[1].wheel.child].com)
                * 0.5;
            let offset = meas.com.x - axle.x;
            wheel_x += offset;
            if offset.abs() < 1e-7 {
                break;
            }
        }
        // Centre the robot on the world origin (axle midpoint at x = y = 0).
        let axle = (meas.bodies[model.legs[0].wheel.child].com
            + meas.bodies[model.legs[1].wheel.child].com)
            * 0.5;
        let torso_pos = meas.bodies[model.torso].origin;
        world.set_posture(
            DVec3::new(torso_pos.x - axle.x, torso_pos.y - axle.y, torso_pos.z),
            &[],
        )?;
        meas.read(&world);

        let onboard = Onboard::new(cfg, &model, &meas)?;
        let arm_limits = model.arm.each_ref().map(|j| ArmJointLimits {
            lower_rad: j.lower_rad,
            upper_rad: j.upper_rad,
            velocity_radps: j.velocity_limit_radps,
        });
        let bounds = RobotBounds {
            arm: arm_limits,
            wheel_radius_m: r,
            gripper_stroke_m: model.fingers.iter().map(|f| f.upper_m).sum(),
        };
        let limits = CommandLimits::new(cfg, &bounds);
        let gripper = GripperDrive::new(
            &model.fingers,
            model
                .fingers
                .each_ref()
                .map(|f| model.bodies[f.child].mass_kg),
            GripperSettings {
                bandwidth_hz: cfg.sim.gripper_bandwidth_hz,
                damping_ratio: cfg.sim.gripper_damping_ratio,
                stall_speed_mps: cfg.sim.gripper_stall_speed_mps,
                stall_time_s: cfg.sim.gripper_stall_time_s,
            },
            meas.finger_q_m,
        );
        let shaping = ShapingLimits {
            accel_max_mps2: cfg.sim.base_accel_max_mps2,
            jerk_max_mps3: cfg.sim.base_jerk_max_mps3,
            speed_gain_per_s: cfg.sim.base_speed_gain_per_s,
            yaw_accel_max_radps2: cfg.sim.yaw_accel_max_radps2,
            height_rate_max_mps: cfg.sim.height_rate_max_mps,
            height_range_m: limits.body_height_m,
        };
        let arm_ref = arm_home_rad.map(|q| JointRef {
            q_rad: q,
            ..JointRef::default()
        });
        let prev_torso_velocity = meas.torso_velocity;
        let standing = WholeBodyCommand {
            body_height_m,
            arm_q_rad: arm_home_rad,
            ..WholeBodyCommand::default()
        };
        let supervisor = Supervisor::new(
            limits,
            cfg.sim.watchdog_timeout_s,
            cfg.timing.dt_s,
            standing,
        );
        Ok(Self {
            world,
            meas,
            onboard,
            supervisor,
            shaping,
            hold_decel_mps2: cfg.sim.hold_decel_mps2,
            base_ref: BaseReference::standing(body_height_m),
            arm_ref,
            arm_home_rad,
            gripper,
            fallen: false,
            fallen_tilt_rad: cfg.sim.fallen_tilt_rad,
            dt_s: cfg.timing.dt_s,
            steps: 0,
            push: None,
            prev_torso_velocity,
            specific_force: -GRAVITY,
            torques: Torques::default(),
            wheel_excitation_nm: 0.0,
            wheel_torque_max_nm: cfg.sim.wheel_torque_max_nm,
        })
    }

    /// Simulation time, s.
    pub fn time_s(&self) -> f64 {
        self.steps as f64 * self.dt_s
    }

    /// The robot model as loaded.
    pub fn model(&self) -> &SimRobot {
        &self.world.model
    }

    /// The physics world (read-only: for inspection and benchmarks).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The physics world, to put things in the robot's surroundings (an object to grasp, an
    /// obstacle). The robot's own bodies and joints are the simulator's: leave them be.
    pub fn physics_mut(&mut self) -> &mut PhysicsWorld {
        &mut self.world.physics
    }

    /// The measurement the onboard control used last (read after the last step).
    pub fn measurement(&self) -> &Measurement {
        &self.meas
    }

    /// The command limits in force.
    pub fn command_limits(&self) -> &CommandLimits {
        self.supervisor.limits()
    }

    /// Validation, watchdog and their counters.
    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    /// The onboard controllers (balance gains, model) for inspection.
    pub fn onboard(&self) -> &Onboard {
        &self.onboard
    }

    /// Diagnostics of the onboard control's last step.
    pub fn diagnostics(&self) -> &Diagnostics {
        self.onboard.diagnostics()
    }

    /// The torques applied in the last step.
    pub fn torques(&self) -> &Torques {
        &self.torques
    }

    /// A valid command that holds the robot still at its current references (standing), with
    /// the next sequence number.
    pub fn hold_command(&self) -> WholeBodyCommand {
        let mut cmd = WholeBodyCommand::default();
        cmd.header.seq = self.supervisor.counters().last_command_seq + 1;
        cmd.body_height_m = self.base_ref.height_m;
        cmd.arm_q_rad = self.arm_ref.map(|r| r.q_rad);
        cmd.mode = CycleMode::Idle as u32;
        cmd
    }

    /// Offers a command. An invalid one is counted and rejected (the last valid command stays in
    /// force); a valid one feeds the watchdog.
    pub fn apply_command(&mut self, cmd: &WholeBodyCommand) -> Result<(), CommandRejection> {
        let now_s = self.time_s();
        self.supervisor.offer(cmd, now_s)
    }

    /// Adds `torque_nm` to the total wheel torque of the next step, split equally between the
    /// wheels on top of the onboard control and saturated like it: an input for identifying the
    /// base's dynamics (the applied torques are in [`Self::torques`]).
    pub fn excite_wheels(&mut self, torque_nm: f64) {
        if torque_nm.is_finite() {
            self.wheel_excitation_nm = torque_nm;
        }
    }

    /// Pushes the torso's centre of mass with `world_force_n` for `duration_s` (from now).
    pub fn apply_push(&mut self, world_force_n: [f64; 3], duration_s: f64) {
        let steps = (duration_s / self.dt_s).round().max(0.0) as u64;
        let force = DVec3::from_array(world_force_n);
        self.push = (force.is_finite() && steps > 0).then_some((force, self.steps + steps));
    }

    /// Advances the simulation by one period: supervision, reference shaping, onboard control,
    /// physics.
    pub fn step(&mut self) {
        let now_s = self.time_s();
        let (target, accel_max) = match self.supervisor.update(now_s) {
            Directive::Track(cmd) => {
                if let Some(target) = GripperTarget::of(cmd) {
                    self.gripper.set_target(target);
                }
                for i in 0..N_ARM {
                    self.arm_ref[i] = JointRef {
                        q_rad: cmd.arm_q_rad[i],
                        qd_radps: cmd.arm_qd_radps[i],
                        qdd_radps2: cmd.arm_qdd_radps2[i],
                    };
                }
                (
                    BaseTarget {
                        speed_mps: cmd.forward_speed_mps,
                        accel_mps2: cmd.forward_accel_mps2,
                        yaw_rate_radps: cmd.yaw_rate_radps,
                        yaw_accel_radps2: cmd.yaw_accel_radps2,
                        height_m: cmd.body_height_m,
                        height_rate_mps: cmd.body_height_rate_mps,
                    },
                    self.shaping.accel_max_mps2,
                )
            }
            Directive::Standby => (
                BaseTarget {
                    height_m: self.base_ref.height_m,
                    ..BaseTarget::default()
                },
                self.shaping.accel_max_mps2,
            ),
            Directive::Hold(_) => {
                // The arm stays at its last position reference, the gripper at its target.
                for r in &mut self.arm_ref {
                    r.qd_radps = 0.0;
                    r.qdd_radps2 = 0.0;
                }
                (
                    BaseTarget {
                        height_m: self.base_ref.height_m,
                        ..BaseTarget::default()
                    },
                    self.hold_decel_mps2,
                )
            }
        };
        self.advance(&target, accel_max);
    }

    /// One period driven by references given directly instead of by the supervised command:
    /// what the emulated robot's firmware does with the commands of the robot's own interfaces
    /// (the base's twist and height, the arm's interpolated joint targets). No validation and
    /// no watchdog here: the firmware's rules apply before. `accel_max_mps2` bounds the shaped
    /// forward acceleration ([`Self::base_accel_max_mps2`] driving, [`Self::hold_decel_mps2`]
    /// stopping).
    pub fn step_with(&mut self, target: &BaseTarget, accel_max_mps2: f64, arm: &[JointRef; N_ARM]) {
        self.arm_ref = *arm;
        self.advance(target, accel_max_mps2);
    }

    /// A target for the gripper, as a robot's own gripper interface gives it (the emulated
    /// PiPER's 0x159): no validation here.
    pub fn set_gripper_target(&mut self, target: GripperTarget) {
        self.gripper.set_target(target);
    }

    /// The gripper's target and what it measured after the last step.
    pub fn gripper(&self) -> (&GripperTarget, &GripperReading) {
        (self.gripper.target(), self.gripper.reading())
    }

    /// The shaped forward acceleration bound while driving, m/s².
    pub fn base_accel_max_mps2(&self) -> f64 {
        self.shaping.accel_max_mps2
    }

    /// The deceleration of a hold (watchdog, stop), m/s².
    pub fn hold_decel_mps2(&self) -> f64 {
        self.hold_decel_mps2
    }

    /// Shaping, onboard control, physics, measurement.
    fn advance(&mut self, target: &BaseTarget, accel_max: f64) {
        self.base_ref
            .step(target, &self.shaping, accel_max, self.dt_s);

        self.torques =
            self.onboard
                .step(&self.world.model, &self.meas, &self.base_ref, &self.arm_ref);
        if self.wheel_excitation_nm != 0.0 {
            let max = self.wheel_torque_max_nm;
            for w in [3, 7] {
                let t = self.torques.leg_nm[w] + 0.5 * self.wheel_excitation_nm;
                self.torques.leg_nm[w] = t.clamp(-max, max);
            }
            self.wheel_excitation_nm = 0.0;
        }
        self.actuate();
        self.world.physics.step();
        self.steps += 1;

        self.meas.read(&self.world);
        self.gripper
            .observe(self.meas.finger_q_m, self.meas.finger_qd_mps, self.dt_s);
        let v = self.meas.torso_velocity;
        let accel = (v - self.prev_torso_velocity) / self.dt_s;
        self.prev_torso_velocity = v;
        let torso = &self.meas.bodies[self.world.model.torso];
        self.specific_force = torso.rotation.inverse() * (accel - GRAVITY);
        let [roll, pitch, _] = self.meas.torso_rpy_rad;
        if roll.abs() > self.fallen_tilt_rad
            || pitch.abs() > self.fallen_tilt_rad
            || self.meas.torso_contact
        {
            self.fallen = true;
        }
    }

    /// Applies the joint torques (equal and opposite on child and parent about the joint axis)
    /// and the push. User forces persist in Rapier, so all are reset first.
    fn actuate(&mut self) {
        self.world.clear_forces();
        let model = &self.world.model;
        let bodies = &mut self.world.physics.bodies;
        for (side, leg) in model.legs.iter().enumerate() {
            for (k, j) in [&leg.abduction, &leg.hip, &leg.knee, &leg.wheel]
                .into_iter()
                .enumerate()
            {
                apply_joint_torque(bodies, model, j, self.torques.leg_nm[side * 4 + k]);
            }
        }
        for (i, j) in model.arm.iter().enumerate() {
            apply_joint_torque(bodies, model, j, self.torques.arm_nm[i]);
        }
        let motors = self.gripper.motors(self.dt_s);
        if let Some(mb) = self
            .world
            .physics
            .multibody_joints
            .get_multibody_mut(model.multibody)
        {
            for (f, m) in model.fingers.iter().zip(&motors) {
                drive_finger(mb, f, m);
            }
        }
        let bodies = &mut self.world.physics.bodies;
        if let Some((force, until)) = self.push {
            if self.steps < until {
                if let Some(rb) = bodies.get_mut(model.bodies[model.torso].handle) {
                    rb.add_force(force.as_vec3(), false);
                }
            } else {
                self.push = None;
            }
        }
    }

    /// The robot state after the last step (everything but the header, which the service loop
    /// sets).
    pub fn state(&self) -> RobotState {
        let mut s = RobotState::default();
        self.fill_state(&mut s);
        s
    }

    /// Fills `out` in place (no copy of the whole struct), header untouched.
    pub fn fill_state(&self, out: &mut RobotState) {
        sensors::fill_state(
            out,
            &self.meas,
            &self.world.model,
            self.time_s(),
            self.specific_force,
            self.fallen,
        );
        let g = self.gripper.reading();
        out.gripper_width_m = g.width_m;
        out.gripper_effort_nm = g.effort_nm;
        out.gripper_target_width_m = self.gripper.target().width_m;
        out.gripper_status = gripper_flags::ENABLED;
        if g.stalled {
            out.gripper_status |= gripper_flags::STALLED;
        }
        self.supervisor.fill(out);
    }

    /// The arm's home posture J1..J6, rad.
    pub fn arm_home_rad(&self) -> [f64; N_ARM] {
        self.arm_home_rad
    }

    /// The current shaped base reference.
    pub fn base_reference(&self) -> &BaseReference {
        &self.base_ref
    }
}

impl RobotSide for Simulator {
    type Error = std::convert::Infallible;

    fn time_s(&self) -> f64 {
        Simulator::time_s(self)
    }

    fn offer(&mut self, cmd: &WholeBodyCommand) -> Result<(), CommandRejection> {
        self.apply_command(cmd)
    }

    fn advance(&mut self) -> Result<(), Self::Error> {
        self.step();
        Ok(())
    }

    fn fill_state(&self, out: &mut RobotState) {
        Simulator::fill_state(self, out);
    }

    fn note_unanswered(&mut self) {
        self.supervisor.note_unanswered();
    }
}
