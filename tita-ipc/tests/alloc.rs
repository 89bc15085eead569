//! What the IPC layer's per-cycle calls allocate: a counting global allocator counts this
//! thread's allocations per kind of call (send, wait, try_latest, poll, drain, timed-out
//! wait) after a warm-up. Receiving and sleeping allocate nothing; a send allocates exactly once
//! inside iceoryx2 0.10 (see the assertion below).
//!
//! Run with `--nocapture` to see the counts.

use std::time::Duration;

use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};
use tests::alloc::{allocations_in as counted, Counting};
use tita_ipc::{monotonic_ns, Domain, WaitOutcome};

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn per_cycle_calls_do_not_allocate() {
    let d = Domain::open(&format!("t{}_alloc", std::process::id()), "alloc").unwrap();
    let mut state_out = d.outbox::<RobotState>().unwrap();
    let mut state_in = d.inbox::<RobotState>().unwrap();
    let mut cmd_out = d.outbox::<WholeBodyCommand>().unwrap();
    let mut cmd_in = d.inbox::<WholeBodyCommand>().unwrap();
    let mut status_out = d.outbox::<PlannerStatus>().unwrap();
    let mut status_in = d.inbox::<PlannerStatus>().unwrap();
    let mut task_out = d.outbox::<Task>().unwrap();
    let mut task_in = d.inbox::<Task>().unwrap();

    // Allocations per kind of call, summed over the measured cycles.
    let mut per_call = [0u64; 8];
    let names = [
        "state send",
        "state wait (pending)",
        "command send",
        "command try_latest",
        "status send",
        "status poll_until_ns",
        "task send + drain",
        "wait timing out",
    ];
    let mut cycle = |k: usize, per_call: &mut [u64; 8]| {
        per_call[0] += counted(|| state_out.send(&RobotState::default()).unwrap()).1;
        let (s, n) = counted(|| state_in.wait(Duration::from_millis(100)).unwrap());
        per_call[1] += n;
        assert!(matches!(s, WaitOutcome::Received(_)));
        per_call[2] += counted(|| cmd_out.send(&WholeBodyCommand::default()).unwrap()).1;
        let (c, n) = counted(|| cmd_in.try_latest().unwrap());
        per_call[3] += n;
        assert!(c.is_some());
        per_call[4] += counted(|| status_out.send(&PlannerStatus::default()).unwrap()).1;
        let (s, n) = counted(|| {
            status_in
                .poll_until_ns(monotonic_ns() + 100_000_000)
                .unwrap()
        });
        per_call[5] += n;
        assert!(matches!(s, WaitOutcome::Received(_)));
        per_call[6] += counted(|| {
            if k.is_multiple_of(10) {
                task_out.send(&Task::default()).unwrap();
            }
            task_in.drain(|_| {}).unwrap()
        })
        .1;
        if k.is_multiple_of(50) {
            let (r, n) = counted(|| state_in.wait(Duration::from_micros(200)).unwrap());
            per_call[7] += n;
            assert_eq!(r, WaitOutcome::TimedOut);
        }
    };
    let mut warm_up = [0u64; 8];
    for k in 0..100 {
        cycle(k, &mut warm_up);
    }
    let cycles = 1000;
    for k in 0..cycles {
        cycle(k, &mut per_call);
    }
    for (name, n) in names.iter().zip(&per_call) {
        println!("{name:>24}: {n} allocations in {cycles} cycles");
    }
    // iceoryx2 0.10's `Publisher::loan_uninit` heap-allocates the sample's shared state (a
    // 48-byte `Arc`, freed when the sample is sent): exactly one allocation per send, which no
    // API of 0.10 avoids (`send_copy` loans the same way). It must not grow.
    let sends = cycles as u64;
    assert_eq!(per_call[0], sends, "state send");
    assert_eq!(per_call[2], sends, "command send");
    assert_eq!(per_call[4], sends, "status send");
    assert_eq!(per_call[6], sends / 10, "task send + drain");
    // The receiving and sleeping paths allocate nothing.
    for i in [1, 3, 5, 7] {
        assert_eq!(per_call[i], 0, "{} allocated", names[i]);
    }
}
