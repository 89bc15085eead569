//! A bridge on simulated time: the in-memory CAN bus with the emulated arm firmware on its other
//! end, a fake base link whose feedback the test writes, and a manual clock.
#![allow(dead_code)]

use std::cell::Cell;
use std::rc::Rc;
use std::time::{Duration, Instant};

use piper_can::codec::{self, Message};
use piper_can::emulated::EmulatedArm;
use piper_can::transport::memory::{MemoryBus, MemoryEndpoint};
use piper_can::transport::CanTransport;
use piper_can::CanFrame;
use robot_bridge::{BaseLink, BridgeClock, BridgeRobot};
use robot_side::RobotSide;
use shared_types::config::Config;
use shared_types::msg::{RobotState, WholeBodyCommand};
use tita_model::BUILTIN_URDF;
use tita_ros::feedback::{ImuSample, JointSample, OdometrySample};
use tita_ros::supervision::CommandError;
use tita_ros::{BaseCommand, BaseFeedback, BasePhase, FsmMode, Stamped};

/// A clock the test moves.
#[derive(Clone)]
pub struct ManualClock(pub Rc<Cell<Instant>>);

impl BridgeClock for ManualClock {
    fn now(&self) -> Instant {
        self.0.get()
    }
    /// Nanoseconds since the test's epoch (the commands' stamps are on it).
    fn stamp_ns(&self) -> u64 {
        epoch_ns(self.0.get())
    }
}

/// `at` on the test's stamp clock, ns.
pub fn epoch_ns(at: Instant) -> u64 {
    at.saturating_duration_since(epoch()).as_nanos() as u64
}

/// The instant the test's stamps count from.
pub fn epoch() -> Instant {
    static EPOCH: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    *EPOCH.get_or_init(Instant::now)
}

/// A base link whose feedback the test writes; it records the commands it is given.
#[derive(Default)]
pub struct FakeBase {
    pub feedback: BaseFeedback,
    pub commands: Vec<(Instant, BaseCommand)>,
    pub resets: u32,
}

impl BaseLink for FakeBase {
    fn feedback(&mut self) -> &BaseFeedback {
        &self.feedback
    }
    fn command(&mut self, cmd: BaseCommand, now: Instant) -> Result<(), CommandError> {
        // Capacity reserved by the tests that count allocations.
        self.commands.push((now, cmd));
        Ok(())
    }
    fn reset(&mut self) {
        self.resets += 1;
    }
}

/// The nominal stance: hip 0.8 rad, knee -1.6 rad.
pub const LEGS: [f64; 8] = [0.0, 0.8, -1.6, 0.0, 0.0, 0.8, -1.6, 0.0];
/// The emulated arm's start (0.001 degree): the model's home posture J1..J3 = (0, 1.2, -1.2).
pub fn home_millideg() -> [i32; 6] {
    let r = |rad: f64| codec::rad_to_millideg(rad).expect("representable");
    [0, r(1.2), r(-1.2), 0, 0, 0]
}

pub type Bridge = BridgeRobot<MemoryEndpoint, FakeBase, ManualClock>;

/// The bridge, the firmware, the base's feedback and the time.
pub struct Rig {
    pub bridge: Bridge,
    pub fw: EmulatedArm,
    pub fw_bus: MemoryEndpoint,
    pub clock: Rc<Cell<Instant>>,
    pub t0: Instant,
    pub ms: u64,
    /// Frames the firmware received, with their time in ms.
    pub to_arm: Vec<(u64, CanFrame)>,
    pub arm_feedback_on: bool,
    /// Per stream: whether the base keeps publishing (joint states, IMU, odometry).
    pub base_streams_on: [bool; 3],
    pub base_phase: BasePhase,
}

impl Rig {
    pub fn new(cfg: &Config) -> Self {
        let (bridge_bus, fw_bus) = MemoryBus::pair(1024);
        let t0 = Instant::now();
        let clock = Rc::new(Cell::new(t0));
        let bridge = BridgeRobot::new(
            cfg,
            BUILTIN_URDF,
            bridge_bus,
            FakeBase::default(),
            ManualClock(clock.clone()),
        )
        .expect("bridge");
        let mut rig = Self {
            bridge,
            fw: EmulatedArm::new(home_millideg()),
            fw_bus,
            clock,
            t0,
            ms: 0,
            to_arm: Vec::with_capacity(100_000),
            arm_feedback_on: true,
            base_streams_on: [true; 3],
            base_phase: BasePhase::WaitingForRobot,
        };
        rig.bridge_base().commands.reserve(100_000);
        rig
    }

    pub fn bridge_base(&mut self) -> &mut FakeBase {
        // Through the BaseLink seam only: the bridge owns it.
        self.bridge.base_mut()
    }

    pub fn now(&self) -> Instant {
        self.clock.get()
    }

    /// One millisecond of the world: the firmware moves and answers, the base publishes.
    pub fn tick_world(&mut self) {
        self.ms += 1;
        self.clock.set(self.t0 + Duration::from_millis(self.ms));
        while let Some(f) = self.fw_bus.try_recv().expect("bus") {
            self.fw.on_frame(&f);
            self.to_arm.push((self.ms, f));
        }
        self.fw.step(1e-3);
        if self.arm_feedback_on && self.ms.is_multiple_of(5) {
            for f in self.fw.feedback() {
                self.fw_bus.send(&f).expect("bus");
            }
        }
        let now = self.now();
        let on = self.base_streams_on;
        let phase = self.base_phase;
        let fb = &mut self.bridge.base_mut().feedback;
        if on[0] && self.ms.is_multiple_of(2) {
            fb.joints = Some(Stamped {
                value: JointSample {
                    position_rad: LEGS,
                    ..JointSample::default()
                },
                at: now,
            });
        }
        if on[1] && self.ms.is_multiple_of(2) {
            fb.imu = Some(Stamped {
                value: ImuSample::default(),
                at: now,
            });
        }
        if on[2] && self.ms.is_multiple_of(10) {
            fb.odometry = Some(Stamped {
                value: OdometrySample::default(),
                at: now,
            });
        }
        if fb.fsm_mode.is_none() {
            fb.fsm_mode = Some(Stamped {
                value: FsmMode::new("transform_up").expect("mode"),
                at: now,
            });
        }
        fb.phase = phase;
    }

    /// Runs the start-up until ready (the base becomes ready at once).
    pub fn start(&mut self) {
        self.base_phase = BasePhase::Ready;
        for _ in 0..2000 {
            self.tick_world();
            if self.bridge.startup_step().expect("startup").ready() {
                self.bridge.finish_startup();
                return;
            }
        }
        panic!("start-up did not finish: {:?}", self.bridge.arm().faults());
    }

    /// One control period: the world moves 1 ms, the command (if any) is offered, the bridge
    /// advances. Returns the state it then reports.
    pub fn period(&mut self, cmd: Option<&WholeBodyCommand>) -> RobotState {
        self.tick_world();
        if let Some(c) = cmd {
            self.bridge.offer(c).expect("command accepted");
        }
        self.bridge.advance().expect("advance");
        let mut s = RobotState::default();
        self.bridge.fill_state(&mut s);
        s
    }

    /// The joint targets (0.001 degree) the arm received since `since_ms`, with their times.
    pub fn targets_since(&self, since_ms: u64) -> Vec<(u64, [i32; 6])> {
        let mut out = Vec::new();
        let mut cur = [i32::MIN; 6];
        for (ms, f) in self.to_arm.iter().filter(|(ms, _)| *ms > since_ms) {
            if let Ok(Message::JointTarget(j)) = codec::decode(f) {
                let i = j.pair.first_index();
                cur[i] = j.millideg[0];
                cur[i + 1] = j.millideg[1];
                if i == 4 {
                    out.push((*ms, cur));
                }
            }
        }
        out
    }
}

/// A command holding the robot at its standing pose with J1 at `j1_rad`, forward speed `v`.
pub fn command(seq: u64, j1_rad: f64, v_mps: f64, body_height_m: f64) -> WholeBodyCommand {
    let mut c = WholeBodyCommand {
        forward_speed_mps: v_mps,
        body_height_m,
        arm_q_rad: [j1_rad, 1.2, -1.2, 0.0, 0.0, 0.0],
        ..WholeBodyCommand::default()
    };
    c.header.seq = seq;
    c
}
