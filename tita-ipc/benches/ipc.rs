//! IPC round trip through a [`Domain`]: a `RobotState` out, the `WholeBodyCommand` answering
//! it back, between two threads (each with its own iceoryx2 node, as two processes would have).
//!
//! `cargo bench -p shared-types --bench ipc`. Groups:
//! * `ipc/roundtrip_wait`: both ends sleep in [`Inbox::wait`] (event wake-ups), as the services
//!   do by default.
//! * `ipc/roundtrip_busy_poll`: both ends spin in [`Inbox::poll_until_ns`], as `planner-svc
//!   --wake poll` does: the floor of the shared-memory path.
//!
//! One round trip = two one-way deliveries and two wake-ups.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread;
use std::time::{Duration, Instant};

use criterion::measurement::WallTime;
use criterion::{criterion_group, criterion_main, BenchmarkGroup, Criterion};
use shared_types::msg::{RobotState, WholeBodyCommand};
use tita_ipc::{monotonic_ns, Domain, Inbox, Payload, WaitOutcome};

/// How the receiving ends wait.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Waiting {
    Sleep,
    Spin,
}

/// A generous bound for one delivery; exceeding it is a fault of the benchmark set-up.
const DELIVERY_TIMEOUT: Duration = Duration::from_secs(2);

fn receive<T: Payload>(inbox: &mut Inbox<T>, waiting: Waiting) -> Option<T> {
    let outcome = match waiting {
        Waiting::Sleep => inbox.wait(DELIVERY_TIMEOUT),
        Waiting::Spin => inbox.poll_until_ns(monotonic_ns() + DELIVERY_TIMEOUT.as_nanos() as u64),
    }
    .expect("waiting");
    match outcome {
        WaitOutcome::Received(v) => Some(v),
        WaitOutcome::TimedOut | WaitOutcome::Interrupted => None,
    }
}

/// The far end: answers every state with a command until `stop`.
fn echo(domain_name: String, waiting: Waiting, stop: Arc<AtomicBool>, ready: Arc<AtomicBool>) {
    let domain = Domain::open(&domain_name, "echo").expect("echo domain");
    let mut states = domain.inbox::<RobotState>().expect("state inbox");
    let mut commands = domain.outbox::<WholeBodyCommand>().expect("command outbox");
    ready.store(true, Ordering::Release);
    while !stop.load(Ordering::Relaxed) {
        // Short waits, so that the thread notices `stop`.
        let outcome = match waiting {
            Waiting::Sleep => states.wait(Duration::from_millis(50)),
            Waiting::Spin => states.poll_until_ns(monotonic_ns() + 50_000_000),
        }
        .expect("waiting for a state");
        if let WaitOutcome::Received(s) = outcome {
            let cmd = WholeBodyCommand {
                answers_state_seq: s.header.seq,
                ..WholeBodyCommand::default()
            };
            commands.send(&cmd).expect("sending the command");
        }
    }
}

fn roundtrips(g: &mut BenchmarkGroup<'_, WallTime>, name: &str, waiting: Waiting) {
    let domain_name = format!("bench{}_{name}", std::process::id());
    let domain = Domain::open(&domain_name, "bench").expect("bench domain");
    let mut states = domain.outbox::<RobotState>().expect("state outbox");
    let mut commands = domain.inbox::<WholeBodyCommand>().expect("command inbox");
    let stop = Arc::new(AtomicBool::new(false));
    let ready = Arc::new(AtomicBool::new(false));
    let far = {
        let (stop, ready) = (Arc::clone(&stop), Arc::clone(&ready));
        let name = domain_name.clone();
        thread::spawn(move || echo(name, waiting, stop, ready))
    };
    while !ready.load(Ordering::Acquire) {
        thread::sleep(Duration::from_millis(1));
    }
    let state = RobotState::default();
    // One round trip: send, then take commands until the one answering this state.
    let mut round_trip = || -> bool {
        let Ok(h) = states.send(&state) else {
            return false;
        };
        loop {
            match receive(&mut commands, waiting) {
                Some(cmd) if cmd.answers_state_seq == h.seq => return true,
                Some(_) => continue,
                None => return false,
            }
        }
    };
    // The far end's subscriber connects on its own schedule: warm up until answers come.
    let t0 = Instant::now();
    while !round_trip() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "echo never answered"
        );
    }
    g.bench_function(name, |b| {
        b.iter_custom(|iters| {
            let t = Instant::now();
            for _ in 0..iters {
                assert!(round_trip(), "round trip lost");
            }
            t.elapsed()
        })
    });
    stop.store(true, Ordering::Relaxed);
    far.join().expect("echo thread");
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("ipc");
    roundtrips(&mut g, "roundtrip_wait", Waiting::Sleep);
    roundtrips(&mut g, "roundtrip_busy_poll", Waiting::Spin);
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
