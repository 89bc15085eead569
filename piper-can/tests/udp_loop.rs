//! The arm state machine driving a stand-in firmware over real UDP sockets on loopback
//! (cannelloni format), in real time: the firmware runs on its own thread with its own
//! transport, as an emulated arm in another process would. Enable, MOVE J streaming, the arm
//! reaching the commanded J1..J3, and a candump log of what the bridge side sent.

mod support;

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use piper_can::arm::{Arm, ArmSettings, Phase};
use piper_can::codec::{self, Message};
use piper_can::transport::candump::{self, CandumpWriter};
use piper_can::transport::udp::UdpCan;
use piper_can::transport::CanTransport;
use shared_types::config::Config;
use support::FakeArm;

/// Generous bound for the whole exchange on a loaded machine; the test ends as soon as the arm
/// is where it was sent.
const DEADLINE: Duration = Duration::from_secs(20);

fn firmware(mut bus: UdpCan, stop: Arc<AtomicBool>) -> FakeArm {
    let mut fw = FakeArm::new([5_000, 50_000, -50_000, 0, 0, 0]);
    let start = Instant::now();
    let mut last = start;
    let mut next_feedback = start;
    while !stop.load(Ordering::Relaxed) && start.elapsed() < DEADLINE {
        while let Some(f) = bus.recv_timeout(Duration::from_millis(1)).expect("receive") {
            fw.on_frame(&f);
        }
        let now = Instant::now();
        fw.step((now - last).as_secs_f64());
        last = now;
        if now >= next_feedback {
            for f in fw.feedback() {
                let _ = bus.send(&f);
            }
            next_feedback += Duration::from_millis(5);
        }
    }
    fw
}

#[test]
fn bridge_side_drives_an_arm_over_udp() {
    let a = UdpSocket::bind("127.0.0.1:0").unwrap();
    let b = UdpSocket::bind("127.0.0.1:0").unwrap();
    let (pa, pb) = (a.local_addr().unwrap(), b.local_addr().unwrap());
    let mut bus = UdpCan::with_socket(a, pb).unwrap();
    let arm_bus = UdpCan::with_socket(b, pa).unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let fw_thread = {
        let stop = stop.clone();
        std::thread::spawn(move || firmware(arm_bus, stop))
    };
    let log_path = std::env::temp_dir().join(format!("piper-udp-{}.log", std::process::id()));
    let mut log = CandumpWriter::create(&log_path, "can0", 4096).unwrap();

    let mut arm = Arm::new(ArmSettings::from_config(&Config::default()).unwrap()).unwrap();
    let target = [0.3, 1.0, -1.0, 0.0, 0.0, 0.0];
    let t0 = Instant::now();
    arm.start(0.0);
    let mut reached = false;
    while t0.elapsed() < DEADLINE {
        while let Some(f) = bus.recv_timeout(Duration::from_micros(500)).unwrap() {
            arm.on_frame(t0.elapsed().as_secs_f64(), &f);
        }
        if arm.phase() == Phase::Running {
            arm.command(target).unwrap();
        }
        for f in arm.poll(t0.elapsed().as_secs_f64()).as_slice() {
            bus.send(f).unwrap();
            let _ = log.send(f);
        }
        assert!(
            arm.faults().is_empty(),
            "fault {} in phase {:?}",
            arm.faults(),
            arm.phase()
        );
        let q = arm.feedback().q_rad;
        if arm.phase() == Phase::Running && (0..3).all(|j| (q[j] - target[j]).abs() < 1e-4) {
            reached = true;
            break;
        }
    }
    let out = arm.stop(false);
    assert!(out.is_empty());
    stop.store(true, Ordering::Relaxed);
    let fw = fw_thread.join().unwrap();
    let stats = log.finish().unwrap();
    assert!(
        reached,
        "arm at {:?}, phase {:?}",
        arm.feedback().q_rad,
        arm.phase()
    );
    assert!(fw.enabled.iter().all(|&e| e), "motors left enabled (hold)");
    // The firmware saw the vendor's sequence: enable, MOVE J, then targets.
    let first = |pred: fn(&Message) -> bool| fw.received.iter().position(pred);
    let enable = first(|m| matches!(m, Message::MotorEnable(e) if e.enable)).unwrap();
    let mode = first(|m| matches!(m, Message::MotionMode(_))).unwrap();
    let target_at = first(|m| matches!(m, Message::JointTarget(_))).unwrap();
    assert!(enable < mode && mode < target_at);
    // The log holds what was sent, in candump format.
    let text = std::fs::read_to_string(&log_path).unwrap();
    let lines: Vec<_> = text
        .lines()
        .map(|l| candump::parse_line(l).unwrap())
        .collect();
    assert_eq!(lines.len() as u64, stats.sent);
    assert!(lines.iter().any(|e| e.frame
        == codec::encode(
            &codec::joint_targets([
                codec::rad_to_millideg(0.3).unwrap(),
                codec::rad_to_millideg(1.0).unwrap(),
                codec::rad_to_millideg(-1.0).unwrap(),
                0,
                0,
                0
            ])[0]
        )));
    std::fs::remove_file(&log_path).ok();
}
