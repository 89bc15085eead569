//! Real-time rehearsal of the arm's CAN side: the arm state machine streams MOVE J targets over
//! UDP (cannelloni) to a stand-in firmware on another thread, for a number of seconds, and logs
//! what it sent to a candump log. Prints the commanded frames per second and the compute time of
//! each command period (frames in + command + poll).
//!
//! `cargo run --release -p piper-can --example arm_rehearsal -- SECONDS LOG`
//! then e.g. `tita can decode LOG --json | tail -n 1`.

#[path = "../tests/support/mod.rs"]
mod support;

use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use piper_can::arm::{Arm, ArmSettings, Phase};
use piper_can::transport::candump::CandumpWriter;
use piper_can::transport::udp::UdpCan;
use piper_can::transport::CanTransport;
use shared_types::config::Config;
use support::FakeArm;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let seconds: f64 = args.next().unwrap_or_else(|| "10".into()).parse()?;
    let log_path = args.next().unwrap_or_else(|| "arm_rehearsal.log".into());

    let a = UdpSocket::bind("127.0.0.1:0")?;
    let b = UdpSocket::bind("127.0.0.1:0")?;
    let (pa, pb) = (a.local_addr()?, b.local_addr()?);
    let mut bus = UdpCan::with_socket(a, pb)?;
    let mut fw_bus = UdpCan::with_socket(b, pa)?;
    let stop = Arc::new(AtomicBool::new(false));
    let fw_stop = stop.clone();
    let fw = std::thread::spawn(move || {
        let mut fw = FakeArm::new([0, 60_000, -60_000, 0, 0, 0]);
        let mut last = Instant::now();
        let mut next = last;
        while !fw_stop.load(Ordering::Relaxed) {
            while let Ok(Some(f)) = fw_bus.recv_timeout(Duration::from_millis(1)) {
                fw.on_frame(&f);
            }
            let now = Instant::now();
            fw.step((now - last).as_secs_f64());
            last = now;
            if now >= next {
                for f in fw.feedback() {
                    let _ = fw_bus.send(&f);
                }
                next += Duration::from_millis(5);
            }
        }
    });

    let mut log = CandumpWriter::create(std::path::Path::new(&log_path), "can0", 8192)?;
    let mut arm = Arm::new(ArmSettings::from_config(&Config::default())?)?;
    let t0 = Instant::now();
    arm.start(0.0);
    let mut compute_ns: Vec<u64> = Vec::with_capacity((seconds * 1000.0) as usize + 16);
    let mut pending = Vec::with_capacity(256);
    let mut running_since = None;
    let mut sent_running = 0u64;
    while t0.elapsed().as_secs_f64() < seconds {
        // Wait for the bus (at most 1 ms), then do one cycle's work and time it.
        pending.clear();
        if let Some(f) = bus.recv_timeout(Duration::from_millis(1))? {
            pending.push(f);
        }
        while let Some(f) = bus.try_recv()? {
            pending.push(f);
        }
        let c0 = Instant::now();
        let now = t0.elapsed().as_secs_f64();
        for f in &pending {
            arm.on_frame(now, f);
        }
        if arm.phase() == Phase::Running {
            let s = (now * 0.5).sin() * 0.3;
            arm.command([s, 1.0 + s, -1.0 - s, 0.0, 0.0, 0.0])?;
        }
        let out = arm.poll(now);
        let dt = c0.elapsed().as_nanos() as u64;
        if !out.is_empty() && arm.phase() == Phase::Running {
            compute_ns.push(dt);
            running_since.get_or_insert(now);
            sent_running += out.as_slice().len() as u64;
        }
        for f in out.as_slice() {
            bus.send(f)?;
            let _ = log.send(f);
        }
        if !arm.faults().is_empty() {
            return Err(format!("fault: {}", arm.faults()).into());
        }
    }
    let end = t0.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    fw.join().map_err(|_| "firmware thread panicked")?;
    let stats = log.finish()?;
    compute_ns.sort_unstable();
    let pct = |p: f64| compute_ns[((compute_ns.len() - 1) as f64 * p) as usize] as f64 / 1e3;
    let since = running_since.unwrap_or(end);
    println!(
        "commanded frames while running: {sent_running} in {:.3} s = {:.1} frames/s (log: {} sent, {} dropped)",
        end - since,
        sent_running as f64 / (end - since),
        stats.sent,
        stats.send_overflow
    );
    println!(
        "per-period compute (frames in + command + poll), {} periods: p50 {:.2} us, p99 {:.2} us, max {:.2} us",
        compute_ns.len(),
        pct(0.5),
        pct(0.99),
        pct(1.0)
    );
    println!("arm counters: {:?}; bus: {:?}", arm.counters(), bus.stats());
    Ok(())
}
