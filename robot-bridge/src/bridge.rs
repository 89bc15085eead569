//! [`BridgeRobot`]: the real robot as a [`RobotSide`]. Each control period it
//!
//! 1. takes in every CAN frame that arrived (the arm's feedback) and reads the base link's
//!    newest feedback snapshot (both wait-free: no lock, no allocation);
//! 2. asks the robot-side supervisor what is in force (validation, continuity and watchdog are
//!    `robot_side`'s, as in the simulator) and passes it on: the arm's J1..J6 targets and the
//!    gripper's (when the command drives it) to the arm state machine, forward speed, yaw rate
//!    and body height to the base link; a watchdog hold
//!    or any fault sends the base zero twist at the held height and keeps the arm at its last
//!    target;
//! 3. sends the frames the arm state machine asks for (targets at `bridge.arm.command_rate_hz`,
//!    not every period);
//! 4. assembles the `RobotState` ([`crate::assembly`]).
//!
//! Faults: an arm status error latches in the arm state machine (nothing more is sent to the
//! arm), a base fault in the base link's supervision (zero twist); both, and stale feedback,
//! stop the base and freeze the arm until [`BridgeRobot::reset`].
//!
//! The hardware is behind two traits, [`CanTransport`] and [`BaseLink`], and time behind
//! [`BridgeClock`], so the bridge runs unchanged against an in-memory bus, a fake base and a
//! manual clock in tests.

use std::time::{Duration, Instant};

use piper_can::arm::{Arm, ArmSettings, Phase, SettingsError};
use piper_can::codec;
use piper_can::transport::{CanTransport, RecvError, TransportStats};
use robot_side::gripper::{StallRule, StallWatch};
use robot_side::{CommandLimits, CommandRejection, Directive, RobotSide, Supervisor};
use shared_types::config::Config;
use shared_types::contract::GripperTarget;
use shared_types::msg::{CycleMode, RobotState, WholeBodyCommand};
use tita_model::{Legs, RobotModel};
use tita_ros::supervision::CommandError;
use tita_ros::{BaseClient, BaseCommand, BaseFeedback, BasePhase, Stream};

use crate::assembly::{AgeLimits, Aged, ArmReading, Assembler, Feeds};

/// The base's ROS 2 link as the bridge uses it ([`BaseClient`] on the robot).
pub trait BaseLink {
    /// The newest feedback snapshot.
    fn feedback(&mut self) -> &BaseFeedback;
    /// Hands over the newest command, given at `now`.
    fn command(&mut self, cmd: BaseCommand, now: Instant) -> Result<(), CommandError>;
    /// Clears a latched fault (the link waits for fresh feedback and a ready mode again).
    fn reset(&mut self);
}

impl BaseLink for BaseClient {
    fn feedback(&mut self) -> &BaseFeedback {
        BaseClient::feedback(self)
    }
    fn command(&mut self, cmd: BaseCommand, now: Instant) -> Result<(), CommandError> {
        BaseClient::command(self, cmd, now)
    }
    fn reset(&mut self) {
        BaseClient::reset(self)
    }
}

/// The bridge's monotonic clock.
pub trait BridgeClock {
    fn now(&self) -> Instant;
    /// The same clock as the message headers' stamps, ns (`CLOCK_MONOTONIC` in the services):
    /// the latencies from a command's stamp are taken on it.
    fn stamp_ns(&self) -> u64;
}

/// The system clock: `Instant::now()`, and `CLOCK_MONOTONIC` for the stamps.
impl BridgeClock for tita_ipc::SystemClock {
    fn now(&self) -> Instant {
        Instant::now()
    }
    fn stamp_ns(&self) -> u64 {
        tita_ipc::monotonic_ns()
    }
}

/// Latencies through the bridge measured in the last period, ns, each from the stamp of the
/// command whose values went out (the planner's publish): to the CAN frames carrying its
/// J1..J3 targets being handed to the transport, and to the LocomotionCmd carrying its twist
/// being published on DDS (by the base link's thread, at its own rate).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ChainLatency {
    pub command_to_frame_ns: Option<u64>,
    pub command_to_dds_publish_ns: Option<u64>,
}

/// Base commands handed over recently: when, and how old their whole-body command was then.
/// The base link publishes the newest at its own rate; its hand-over instant finds it here.
const HANDED_RING: usize = 64;

/// Why the bridge could not be built.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error("robot model")]
    Model(#[from] tita_model::ModelError),
    #[error("[bridge.arm] settings")]
    Arm(#[from] SettingsError),
    #[error(
        "robot.height_range_m gives body heights {lo_m:.4}..{hi_m:.4} m (less the wheel radius), \
         beyond what the base accepts: bridge.base.body_height_range_m = {base_lo_m}..{base_hi_m} m"
    )]
    BodyHeightRange {
        lo_m: f64,
        hi_m: f64,
        base_lo_m: f64,
        base_hi_m: f64,
    },
}

/// What [`BridgeRobot::new`] would refuse of `cfg`, checked from the configuration and the URDF
/// alone, so that a launcher can refuse before anything starts.
pub fn check_config(cfg: &Config, urdf_text: &str) -> Result<(), SetupError> {
    let model = RobotModel::from_urdf_str(urdf_text)?;
    let limits = CommandLimits::new(cfg, &model.bounds());
    check_body_height_range(&limits, cfg)
}

/// The base refuses body heights outside its own range (`bridge.base.body_height_range_m`). A
/// planner allowed beyond it (`robot.height_range_m` less the wheel radius) would have commands
/// rejected mid-run, so the bridge refuses to start. Within it, a command beyond the range is
/// rejected and counted like any out-of-range value, never clamped on its way to the base, where
/// the planner would not learn of it.
pub fn check_body_height_range(limits: &CommandLimits, cfg: &Config) -> Result<(), SetupError> {
    let [lo, hi] = limits.body_height_m;
    let [base_lo, base_hi] = cfg.bridge.base.body_height_range_m;
    // A rounding of the wheel radius (0.3925 - 0.0925) is no excess.
    if lo < base_lo - 1e-9 || hi > base_hi + 1e-9 {
        return Err(SetupError::BodyHeightRange {
            lo_m: lo,
            hi_m: hi,
            base_lo_m: base_lo,
            base_hi_m: base_hi,
        });
    }
    Ok(())
}

/// A hardware error that ends the bridge.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("receiving CAN frames")]
    CanReceive(#[source] RecvError),
}

/// At most this many frames are taken in per period (the arm sends ~16 per 5 ms); the rest
/// wait for the next period, so a flooded bus cannot stall the loop.
pub const MAX_FRAMES_PER_PERIOD: usize = 256;

/// Counters of the bridge, since start.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BridgeCounters {
    /// Periods advanced.
    pub periods: u64,
    /// CAN frames handed to the transport, and sends that failed (buffer full, bus error).
    pub can_sent: u64,
    pub can_send_failures: u64,
    /// CAN frames taken in.
    pub can_received: u64,
    /// Base commands the base link refused (outside `[bridge.base]`'s ranges).
    pub base_commands_rejected: u64,
    /// J1..J3 targets the arm refused (no bus representation).
    pub arm_targets_rejected: u64,
    /// Periods in which a fault held the base and froze the arm.
    pub fault_periods: u64,
    /// Operator resets.
    pub resets: u64,
}

/// What came in that was not the robot's traffic: counted apart from it, never acted on.
/// Written to `--stats-json` as `bad_traffic`, and read back from there by `tita run`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct BadTraffic {
    /// Datagrams or frames of the arm's link that were no classic CAN data frame (a torn or
    /// garbled cannelloni packet, a DLC beyond 8, remote, error and FD frames).
    pub can_malformed: u64,
    /// Frames with an identifier the PiPER's protocol does not have (another node on the bus).
    pub can_unknown_id: u64,
    /// Frames with a known identifier whose content did not decode.
    pub can_invalid: u64,
    /// Decodable frames that do not belong on the arm's way back (commands to the arm).
    pub can_out_of_place: u64,
    /// ROS 2 samples of the base's feedback that did not decode or held invalid values.
    pub dds_rejected: u64,
}

impl BadTraffic {
    /// Every bad frame and sample.
    pub fn total(&self) -> u64 {
        self.can_malformed
            + self.can_unknown_id
            + self.can_invalid
            + self.can_out_of_place
            + self.dds_rejected
    }
}

/// The plan's base references led by the base's response time (`bridge.base.reference_lead_s`):
/// a base that follows its command like `ẋ = (u - x) / τ` follows the plan `x_p` exactly when
/// sent `u = x_p + τ ẋ_p`. The paper's planner (eq. 7-10) commands accelerations the
/// robot's twist interface cannot carry; this is how they reach the base. Clamped into what the
/// base accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceLead {
    pub lead_s: f64,
    pub max_forward_speed_mps: f64,
    pub max_yaw_rate_radps: f64,
    pub body_height_range_m: [f64; 2],
}

impl ReferenceLead {
    pub fn from_config(cfg: &Config) -> Self {
        let b = &cfg.bridge.base;
        Self {
            lead_s: b.reference_lead_s,
            max_forward_speed_mps: b.max_forward_speed_mps,
            max_yaw_rate_radps: b.max_yaw_rate_radps,
            body_height_range_m: b.body_height_range_m,
        }
    }

    /// The base command for a validated whole-body command.
    pub fn base_command(&self, cmd: &WholeBodyCommand) -> BaseCommand {
        let t = self.lead_s;
        let v = self.max_forward_speed_mps;
        let r = self.max_yaw_rate_radps;
        let [h0, h1] = self.body_height_range_m;
        BaseCommand {
            forward_speed_mps: (cmd.forward_speed_mps + t * cmd.forward_accel_mps2).clamp(-v, v),
            yaw_rate_radps: (cmd.yaw_rate_radps + t * cmd.yaw_accel_radps2).clamp(-r, r),
            // Validation rejected heights beyond the base's range (`BridgeRobot::new`); the
            // clamp bounds the lead and the validation's relative tolerance.
            body_height_m: (cmd.body_height_m + t * cmd.body_height_rate_mps).clamp(h0, h1),
        }
    }
}

/// Where the start-up stands ([`BridgeRobot::startup_step`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Readiness {
    pub arm: Phase,
    pub base: BasePhase,
}

impl Readiness {
    pub fn ready(&self) -> bool {
        self.arm == Phase::Running && self.base == BasePhase::Ready
    }
}

/// The real robot as a robot side.
pub struct BridgeRobot<T: CanTransport, B: BaseLink, C: BridgeClock> {
    can: T,
    base: B,
    clock: C,
    arm: Arm,
    assembler: Assembler,
    supervisor: Supervisor,
    limits: CommandLimits,
    watchdog_timeout_s: f64,
    dt_s: f64,
    started: Instant,
    now: Instant,
    state: RobotState,
    /// The base command in force while a fault holds the robot (zero twist at the height of
    /// the fault's onset).
    fault_hold: Option<BaseCommand>,
    /// Compute time of the last `advance`, ns.
    last_compute_ns: u64,
    lead: ReferenceLead,
    /// The stamp of the command in force, ns.
    in_force_stamp_ns: Option<u64>,
    handed: [(Option<Instant>, u64); HANDED_RING],
    handed_next: usize,
    last_publish_seen: Option<Instant>,
    latency: ChainLatency,
    counters: BridgeCounters,
    gripper_stall: StallWatch,
}

impl<T: CanTransport, B: BaseLink, C: BridgeClock> BridgeRobot<T, B, C> {
    /// A bridge over `can` and `base` for a validated configuration and URDF text. Nothing is
    /// sent before [`Self::startup_step`].
    pub fn new(
        cfg: &Config,
        urdf_text: &str,
        can: T,
        base: B,
        clock: C,
    ) -> Result<Self, SetupError> {
        let model = RobotModel::from_urdf_str(urdf_text)?;
        let legs = Legs::from_urdf_str(urdf_text)?;
        let arm = Arm::new(ArmSettings::from_config(cfg)?)?;
        let limits = CommandLimits::new(cfg, &model.bounds());
        check_body_height_range(&limits, cfg)?;
        let assembler = Assembler::new(
            model,
            legs,
            AgeLimits {
                arm_s: cfg.bridge.arm.feedback_timeout_s,
                base_s: cfg.bridge.base.feedback_stale_s,
            },
        );
        let now = clock.now();
        let watchdog_timeout_s = cfg.bridge.watchdog_timeout_s;
        let dt_s = cfg.timing.dt_s;
        let supervisor = Supervisor::new(
            limits.clone(),
            watchdog_timeout_s,
            dt_s,
            WholeBodyCommand::default(),
        );
        Ok(Self {
            can,
            base,
            clock,
            arm,
            assembler,
            supervisor,
            limits,
            watchdog_timeout_s,
            dt_s,
            started: now,
            now,
            state: RobotState::default(),
            fault_hold: None,
            last_compute_ns: 0,
            lead: ReferenceLead::from_config(cfg),
            in_force_stamp_ns: None,
            handed: [(None, 0); HANDED_RING],
            handed_next: 0,
            last_publish_seen: None,
            latency: ChainLatency::default(),
            counters: BridgeCounters::default(),
            gripper_stall: StallWatch::new(StallRule {
                speed_mps: cfg.bridge.arm.gripper_stall_speed_mps,
                time_s: cfg.bridge.arm.gripper_stall_time_s,
                tolerance_m: cfg.task.gripper_tolerance_m,
            }),
        })
    }

    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    pub fn supervisor(&self) -> &Supervisor {
        &self.supervisor
    }

    pub fn counters(&self) -> BridgeCounters {
        self.counters
    }

    pub fn can_stats(&self) -> TransportStats {
        self.can.stats()
    }

    /// What came in that was not the robot's traffic, since start.
    pub fn bad_traffic(&mut self) -> BadTraffic {
        let a = self.arm.counters();
        BadTraffic {
            can_malformed: self.can.stats().malformed,
            can_unknown_id: a.unknown_frames,
            can_invalid: a.invalid_frames,
            can_out_of_place: a.out_of_place_frames,
            dds_rejected: self.base.feedback().stats.rejected.iter().sum(),
        }
    }

    /// The base link (tests write a fake one's feedback through it).
    pub fn base_mut(&mut self) -> &mut B {
        &mut self.base
    }

    pub fn base_feedback(&mut self) -> BaseFeedback {
        *self.base.feedback()
    }

    /// The assembled state of the last period.
    pub fn state(&self) -> &RobotState {
        &self.state
    }

    /// What the state of the last period was assembled from.
    pub fn last_feeds(&mut self) -> Feeds {
        self.feeds(self.now)
    }

    /// Compute time of the last [`RobotSide::advance`], ns (the bridge's clock).
    pub fn last_compute_ns(&self) -> u64 {
        self.last_compute_ns
    }

    /// The latencies through the bridge measured in the last period.
    pub fn last_latency(&self) -> ChainLatency {
        self.latency
    }

    /// Notes a base command handed over at `now` for the whole-body command stamped
    /// `stamp_ns`, and measures the command-to-publish latency of a new publication.
    fn note_base_latency(&mut self, handed: Option<(Instant, u64)>) {
        if let Some((at, stamp_ns)) = handed {
            let age_ns = self.clock.stamp_ns().saturating_sub(stamp_ns);
            self.handed[self.handed_next] = (Some(at), age_ns);
            self.handed_next = (self.handed_next + 1) % HANDED_RING;
        }
        let fb = self.base.feedback();
        let (Some(published), Some(handed_at)) = (fb.last_published, fb.last_published_command_at)
        else {
            return;
        };
        if self.last_publish_seen == Some(published.at) {
            return;
        }
        self.last_publish_seen = Some(published.at);
        if let Some((_, age_ns)) = self.handed.iter().find(|(at, _)| *at == Some(handed_at)) {
            let wait = published.at.saturating_duration_since(handed_at).as_nanos() as u64;
            self.latency.command_to_dds_publish_ns = Some(age_ns + wait);
        }
    }

    /// The transport, for closing it after [`Self::shutdown`].
    pub fn into_parts(self) -> (T, B) {
        (self.can, self.base)
    }

    fn secs(&self, at: Instant) -> f64 {
        at.saturating_duration_since(self.started).as_secs_f64()
    }

    /// Takes in the CAN frames that arrived.
    fn receive(&mut self, t_s: f64) -> Result<(), BridgeError> {
        for _ in 0..MAX_FRAMES_PER_PERIOD {
            match self.can.try_recv().map_err(BridgeError::CanReceive)? {
                Some(f) => {
                    self.counters.can_received += 1;
                    self.arm.on_frame(t_s, &f);
                }
                None => break,
            }
        }
        Ok(())
    }

    /// Sends what the arm state machine asks for at `t_s`.
    fn send_arm_frames(&mut self, t_s: f64) {
        let out = self.arm.poll(t_s);
        let mut targets_sent = false;
        for f in out.as_slice() {
            match self.can.send(f) {
                Ok(()) => {
                    self.counters.can_sent += 1;
                    targets_sent |= (codec::id::JOINT_TARGET_12..=codec::id::JOINT_TARGET_12 + 2)
                        .contains(&(f.id() as u16));
                }
                Err(_) => self.counters.can_send_failures += 1,
            }
        }
        if let (true, Some(stamp_ns)) = (targets_sent, self.in_force_stamp_ns) {
            self.latency.command_to_frame_ns = Some(self.clock.stamp_ns().saturating_sub(stamp_ns));
        }
    }

    /// The feeds of the assembly at `now`.
    fn feeds(&mut self, now: Instant) -> Feeds {
        let t_s = self.secs(now);
        let since_start = t_s;
        let fb = *self.base.feedback();
        let age = |s: Stream| {
            fb.age(s, now)
                .map_or(since_start, |d: Duration| d.as_secs_f64())
        };
        let a = self.arm.feedback();
        let arm_age = a.q_oldest_s().map_or(since_start, |t| (t_s - t).max(0.0));
        let gripper_target = self.arm.gripper_target().map(|g| GripperTarget {
            width_m: g.width_m(),
            effort_nm: g.effort_nm(),
        });
        let gripper_stalled = match (a.gripper, gripper_target) {
            (Some((g, at_s)), Some(target)) => {
                self.gripper_stall
                    .update(at_s, g.width_m(), g.effort_nm(), &target)
            }
            _ => false,
        };
        Feeds {
            time_s: t_s,
            arm: Aged {
                value: ArmReading {
                    q_rad: a.q_rad,
                    qd_radps: a.motor_speed_radps,
                    faults: self.arm.faults(),
                    gripper: a.gripper.map(|(g, _)| g),
                    gripper_target_width_m: gripper_target.map(|g| g.width_m),
                    gripper_stalled,
                },
                age_s: arm_age,
            },
            base_joints: Aged {
                value: fb.joints.map(|s| s.value).unwrap_or_default(),
                age_s: age(Stream::JointStates),
            },
            imu: Aged {
                value: fb.imu.map(|s| s.value).unwrap_or_default(),
                age_s: age(Stream::Imu),
            },
            odometry: Aged {
                value: fb.odometry.map(|s| s.value).unwrap_or_default(),
                age_s: age(Stream::Odometry),
            },
            base_fault: matches!(fb.phase, BasePhase::Fault(_)),
        }
    }

    /// One start-up exchange: the arm's enable sequence (begun on the first call) and the base
    /// link's wait for its feedback. Call every period until [`Readiness::ready`], then
    /// [`Self::finish_startup`]; the caller owns the time-outs' reporting (the arm's enable
    /// timeout latches a fault; the base link's start-up timeout too).
    pub fn startup_step(&mut self) -> Result<Readiness, BridgeError> {
        let now = self.clock.now();
        self.now = now;
        let t_s = self.secs(now);
        if self.arm.phase() == Phase::Idle {
            self.arm.start(t_s);
        }
        self.receive(t_s)?;
        self.send_arm_frames(t_s);
        let feeds = self.feeds(now);
        self.assembler.assemble(&feeds, &mut self.state);
        Ok(Readiness {
            arm: self.arm.phase(),
            base: self.base.feedback().phase,
        })
    }

    /// The robot as it stands now, as the supervisor's standing command (the first command is
    /// checked for continuity against it): body height from the legs, arm where it is.
    fn standing_command(&self) -> WholeBodyCommand {
        let s = &self.state;
        let body_height_m = s.torso_position_m[2] - self.assembler.model().wheel_radius_m;
        WholeBodyCommand {
            body_height_m,
            arm_q_rad: s.arm_q_rad,
            mode: CycleMode::Idle as u32,
            ..WholeBodyCommand::default()
        }
    }

    /// Ends the start-up: the measured pose becomes the standing command (the first command
    /// must be continuous with it).
    pub fn finish_startup(&mut self) {
        self.supervisor = Supervisor::new(
            self.limits.clone(),
            self.watchdog_timeout_s,
            self.dt_s,
            self.standing_command(),
        );
    }

    /// The operator's reset: clears the arm's latched faults (resume, then the enable sequence
    /// again) and the base link's.
    pub fn reset(&mut self) {
        let t_s = self.secs(self.clock.now());
        self.arm.reset(t_s);
        self.base.reset();
        // The robot is where the fault left it: the next command must continue the measured
        // arm and a stopped base, not the plan that ran on meanwhile.
        self.supervisor.reseat(&self.state.arm_q_rad, t_s);
        self.counters.resets += 1;
    }

    /// Stops commanding: the base gets zero twist at the held height; the arm holds its last
    /// target, or with `disable_arm` its motors are disabled (the arm drops).
    pub fn shutdown(&mut self, disable_arm: bool) {
        let now = self.clock.now();
        let hold = self.hold_command();
        if self.base.command(hold, now).is_err() {
            self.counters.base_commands_rejected += 1;
        }
        let out = self.arm.stop(disable_arm);
        for f in out.as_slice() {
            match self.can.send(f) {
                Ok(()) => self.counters.can_sent += 1,
                Err(_) => self.counters.can_send_failures += 1,
            }
        }
    }

    /// Zero twist at the last commanded (or standing) body height.
    fn hold_command(&self) -> BaseCommand {
        BaseCommand {
            forward_speed_mps: 0.0,
            yaw_rate_radps: 0.0,
            body_height_m: self.supervisor.last_command().body_height_m,
        }
    }

    fn step(&mut self) -> Result<(), BridgeError> {
        let now = self.clock.now();
        self.now = now;
        self.latency = ChainLatency::default();
        let t_s = self.secs(now);
        self.receive(t_s)?;

        let feeds = self.feeds(now);
        let faulted = !feeds.arm.value.faults.is_empty()
            || feeds.base_fault
            || self.assembler.stale_mask(&feeds) != 0
            || self.arm.phase() != Phase::Running;
        let hold = self.hold_command();
        if !faulted {
            self.fault_hold = None;
        }
        let base_cmd = match self.supervisor.update(t_s) {
            _ if faulted => {
                self.counters.fault_periods += 1;
                Some(*self.fault_hold.get_or_insert(hold))
            }
            Directive::Standby => {
                self.in_force_stamp_ns = None;
                None
            }
            Directive::Hold(_) => {
                self.in_force_stamp_ns = None;
                Some(hold)
            }
            Directive::Track(cmd) => {
                self.in_force_stamp_ns = Some(cmd.header.stamp_ns);
                let base = self.lead.base_command(cmd);
                if self.arm.command(cmd.arm_q_rad).is_err() {
                    self.counters.arm_targets_rejected += 1;
                }
                if let Some(g) = GripperTarget::of(cmd) {
                    if self.arm.command_gripper(g.width_m, g.effort_nm).is_err() {
                        self.counters.arm_targets_rejected += 1;
                    }
                }
                Some(base)
            }
        };
        let mut handed = None;
        if let Some(c) = base_cmd {
            if self.base.command(c, now).is_err() {
                self.counters.base_commands_rejected += 1;
            } else if let (false, Some(stamp_ns)) = (faulted, self.in_force_stamp_ns) {
                handed = Some((now, stamp_ns));
            }
        }
        if faulted {
            self.in_force_stamp_ns = None;
        }
        self.note_base_latency(handed);
        self.send_arm_frames(t_s);
        self.assembler.assemble(&feeds, &mut self.state);
        self.counters.periods += 1;
        Ok(())
    }
}

impl<T: CanTransport, B: BaseLink, C: BridgeClock> RobotSide for BridgeRobot<T, B, C> {
    type Error = BridgeError;

    /// Seconds since the bridge was built (the bridge's monotonic clock; the arm state machine
    /// and the supervisor run on it).
    fn time_s(&self) -> f64 {
        self.secs(self.now)
    }

    fn offer(&mut self, cmd: &WholeBodyCommand) -> Result<(), CommandRejection> {
        let t_s = self.secs(self.clock.now());
        self.supervisor.offer(cmd, t_s)
    }

    fn advance(&mut self) -> Result<(), BridgeError> {
        let t0 = self.clock.now();
        let r = self.step();
        self.last_compute_ns = self.clock.now().saturating_duration_since(t0).as_nanos() as u64;
        r
    }

    fn fill_state(&self, out: &mut RobotState) {
        let header = out.header;
        *out = self.state;
        out.header = header;
        self.supervisor.fill(out);
    }

    fn note_unanswered(&mut self) {
        self.supervisor.note_unanswered();
    }
}
