//! The per-period path allocates nothing: the arm state machine (frames in, command, poll) and
//! the transports' send and receive, counted by a counting global allocator on this thread
//! after a warm-up.

mod support;

use std::net::UdpSocket;
use std::time::Duration;

use piper_can::arm::{Arm, ArmSettings, Phase};
use piper_can::transport::candump::CandumpWriter;
use piper_can::transport::memory::MemoryBus;
use piper_can::transport::udp::UdpCan;
use piper_can::transport::CanTransport;
use shared_types::config::Config;
use support::FakeArm;

#[global_allocator]
static GLOBAL: tests::alloc::Counting = tests::alloc::Counting;

use tests::alloc::allocations_in as counted;

#[test]
fn arm_periods_do_not_allocate() {
    let mut arm = Arm::new(ArmSettings::from_config(&Config::default()).unwrap()).unwrap();
    let mut fw = FakeArm::new([0, 60_000, -60_000, 0, 0, 0]);
    arm.start(0.0);
    let run = |arm: &mut Arm,
               fw: &mut FakeArm,
               from_ms: u32,
               to_ms: u32,
               frames: &[piper_can::CanFrame]| {
        let mut sent = 0;
        for ms in from_ms..to_ms {
            let now = f64::from(ms) * 1e-3;
            for f in frames {
                arm.on_frame(now, f);
            }
            arm.command([0.01, 1.05, -1.05, 0.0, 0.0, 0.0]).unwrap();
            for f in arm.poll(now).as_slice() {
                fw.on_frame(f);
                sent += 1;
            }
        }
        sent
    };
    // Warm-up through the enable sequence with live feedback.
    for ms in 1..100u32 {
        let fb = fw.feedback();
        fw.step(1e-3);
        run(&mut arm, &mut fw, ms, ms + 1, &fb);
    }
    assert_eq!(arm.phase(), Phase::Running);
    let fb = fw.feedback();
    fw.received.reserve(10_000);
    let (sent, allocs) = counted(|| run(&mut arm, &mut fw, 100, 1100, &fb));
    assert_eq!(arm.phase(), Phase::Running);
    assert_eq!(sent, 600, "1 s of 200 Hz targets");
    assert_eq!(allocs, 0, "allocations in 1000 polls");
}

#[test]
fn transport_send_and_receive_do_not_allocate() {
    let frame = piper_can::CanFrame::standard(0x155, [1; 8]).unwrap();
    // UDP (cannelloni) on loopback.
    let a = UdpSocket::bind("127.0.0.1:0").unwrap();
    let b = UdpSocket::bind("127.0.0.1:0").unwrap();
    let (pa, pb) = (a.local_addr().unwrap(), b.local_addr().unwrap());
    let mut a = UdpCan::with_socket(a, pb).unwrap();
    let mut b = UdpCan::with_socket(b, pa).unwrap();
    a.send(&frame).unwrap();
    assert!(b.recv_timeout(Duration::from_secs(2)).unwrap().is_some());
    let (got, allocs) = counted(|| {
        let mut got = 0;
        for _ in 0..100 {
            a.send(&frame).unwrap();
            if b.recv_timeout(Duration::from_secs(2)).unwrap().is_some() {
                got += 1;
            }
            let _ = b.try_recv().unwrap();
        }
        got
    });
    assert_eq!(got, 100);
    assert_eq!(allocs, 0, "UDP send/receive");

    // In-memory bus.
    let (mut x, mut y) = MemoryBus::pair(16);
    x.send(&frame).unwrap();
    y.try_recv().unwrap();
    let ((), allocs) = counted(|| {
        for _ in 0..100 {
            x.send(&frame).unwrap();
            assert!(y.try_recv().unwrap().is_some());
        }
    });
    assert_eq!(allocs, 0, "memory bus");

    // Candump writer: the caller's side only queues.
    let mut w = CandumpWriter::new(std::io::sink(), "can0", 1024).unwrap();
    w.send(&frame).unwrap();
    let ((), allocs) = counted(|| {
        for _ in 0..100 {
            let _ = w.send(&frame);
        }
    });
    assert_eq!(allocs, 0, "candump writer send");
    let stats = w.finish().unwrap();
    assert_eq!(stats.sent + stats.send_overflow, 101);
}
