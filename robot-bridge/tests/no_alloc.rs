//! The bridge's per-period path allocates nothing: offering a command, advancing (CAN frames
//! in, arm state machine, base command, CAN frames out, state assembly with the URDF
//! kinematics) and filling the state, counted by a counting global allocator on this thread
//! after a warm-up. Over the in-memory bus with the emulated firmware on its other end, and
//! over the dry run's transport (candump log writer and emulated arm).

mod support;

use std::time::{Duration, Instant};

use robot_bridge::dry_run::DryRunBus;
use robot_bridge::BridgeRobot;
use robot_side::RobotSide;
use shared_types::config::Config;
use shared_types::msg::{robot_flags, RobotState};
use support::{command, home_millideg, FakeBase, Rig};
use tita_ipc::SystemClock;
use tita_model::BUILTIN_URDF;
use tita_ros::feedback::{ImuSample, JointSample, OdometrySample};
use tita_ros::{BasePhase, Stamped};

#[global_allocator]
static GLOBAL: tests::alloc::Counting = tests::alloc::Counting;

use tests::alloc::allocations_in as counted;

#[test]
fn bridge_periods_do_not_allocate() {
    // The counter counts.
    let (v, n) = counted(|| Vec::<u8>::with_capacity(16));
    assert_eq!((v.capacity() >= 16, n), (true, 1));
    let mut rig = Rig::new(&Config::default());
    rig.start();
    let h = rig.bridge.state().torso_position_m[2] - 0.0925;
    let mut state = RobotState::default();
    let mut allocs = 0;
    for k in 1..=2000u64 {
        rig.tick_world();
        let t = k as f64 * 1e-3;
        let cmd = command(k, 0.2 * t.min(1.0), 0.1, h);
        let ((), n) = counted(|| {
            rig.bridge.offer(&cmd).expect("accepted");
            rig.bridge.advance().expect("advance");
            rig.bridge.fill_state(&mut state);
        });
        // The first periods warm up (nothing is expected there, but it is not asserted).
        if k > 100 {
            allocs += n;
        }
    }
    assert_eq!(state.flags & robot_flags::FAULTS, 0);
    assert!(rig.targets_since(0).len() > 300, "the arm was driven");
    assert_eq!(allocs, 0, "allocations in 1900 bridge periods");
}

#[test]
fn dry_run_periods_do_not_allocate() {
    let cfg = Config::default();
    let log = piper_can::transport::candump::CandumpWriter::new(std::io::sink(), "can0", 8192)
        .expect("log writer");
    let bus = DryRunBus::new(log, home_millideg(), Duration::from_millis(5));
    let mut base = FakeBase::default();
    base.commands.reserve(100_000);
    let mut bridge = BridgeRobot::new(&cfg, BUILTIN_URDF, bus, base, SystemClock).expect("bridge");
    let fresh_base = |b: &mut FakeBase, now: Instant| {
        let fb = &mut b.feedback;
        fb.joints = Some(Stamped {
            value: JointSample {
                position_rad: support::LEGS,
                ..JointSample::default()
            },
            at: now,
        });
        fb.imu = Some(Stamped {
            value: ImuSample::default(),
            at: now,
        });
        fb.odometry = Some(Stamped {
            value: OdometrySample::default(),
            at: now,
        });
        fb.phase = BasePhase::Ready;
    };
    let started = Instant::now();
    loop {
        fresh_base(bridge.base_mut(), Instant::now());
        if bridge.startup_step().expect("startup").ready() {
            break;
        }
        assert!(started.elapsed() < Duration::from_secs(60), "start-up");
        std::thread::sleep(Duration::from_millis(1));
    }
    bridge.finish_startup();
    let h = bridge.state().torso_position_m[2] - 0.0925;
    let mut state = RobotState::default();
    let mut allocs = 0;
    for k in 1..=1000u64 {
        fresh_base(bridge.base_mut(), Instant::now());
        let cmd = command(k, 0.0, 0.0, h);
        let ((), n) = counted(|| {
            bridge.offer(&cmd).expect("accepted");
            bridge.advance().expect("advance");
            bridge.fill_state(&mut state);
        });
        if k > 50 {
            allocs += n;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    assert!(bridge.counters().can_sent > 100, "frames were sent");
    assert_eq!(allocs, 0, "allocations in 950 dry-run periods");
}
