//! The IPC layer in one process: round trips of every payload, latest-value and in-order
//! semantics, timeouts, history for late joiners, domain isolation, overflow accounting.
//!
//! Every test opens its own domain (pid + test name), so the tests run in parallel and beside
//! other runs on the host.

use std::time::{Duration, Instant};

use shared_types::msg::{PlannerStatus, RobotState, Task, WholeBodyCommand};
use shared_types::PROTOCOL_VERSION;
use tita_ipc::{monotonic_ns, Domain, Inbox, Payload, WaitOutcome};

fn domain(test: &str) -> Domain {
    let name = format!("t{}_{test}", std::process::id());
    Domain::open(&name, test).expect("open domain")
}

fn received<T: Payload>(inbox: &mut Inbox<T>) -> T {
    match inbox.wait(Duration::from_secs(2)).expect("wait") {
        WaitOutcome::Received(v) => v,
        other => panic!("expected a sample, got {other:?}"),
    }
}

#[test]
fn every_payload_round_trips_with_a_stamped_header() {
    let d = domain("roundtrip");
    let before = monotonic_ns();

    let mut state_in = d.inbox::<RobotState>().unwrap();
    let mut state_out = d.outbox::<RobotState>().unwrap();
    let state = RobotState {
        time_s: 1.25,
        torso_position_m: [1.0, 2.0, 0.371],
        arm_q_rad: [0.1, 1.2, -1.2, 0.0, 0.0, 0.0],
        ..RobotState::default()
    };
    let h = state_out.send(&state).unwrap();
    assert_eq!(h.seq, 1);
    let got = received(&mut state_in);
    assert_eq!(got.header, h);
    assert_eq!(got.header.protocol, PROTOCOL_VERSION);
    assert!(got.header.stamp_ns >= before && got.header.stamp_ns <= monotonic_ns());
    assert_eq!(RobotState { header: h, ..state }, got);

    let mut cmd_in = d.inbox::<WholeBodyCommand>().unwrap();
    let mut cmd_out = d.outbox::<WholeBodyCommand>().unwrap();
    let cmd = WholeBodyCommand {
        answers_state_seq: 41,
        qdd: [1.0, -2.0, 3.0, -4.0, 5.0, -6.0, 7.0],
        forward_speed_mps: 0.3,
        ..WholeBodyCommand::default()
    };
    let h = cmd_out.send(&cmd).unwrap();
    assert_eq!(WholeBodyCommand { header: h, ..cmd }, received(&mut cmd_in));

    let mut task_in = d.inbox::<Task>().unwrap();
    let mut task_out = d.outbox::<Task>().unwrap();
    let task = Task {
        task_id: 7,
        target_m: [1.5, 0.2, 0.9],
        kind: 1,
        ..Task::default()
    };
    let h = task_out.send(&task).unwrap();
    assert_eq!(Task { header: h, ..task }, received(&mut task_in));

    let mut st_in = d.inbox::<PlannerStatus>().unwrap();
    let mut st_out = d.outbox::<PlannerStatus>().unwrap();
    let st = PlannerStatus {
        compute_ns: 42_000,
        ee_position_m: [0.5, 0.0, 0.93],
        progress: 0.5,
        ..PlannerStatus::default()
    };
    let h = st_out.send(&st).unwrap();
    assert_eq!(PlannerStatus { header: h, ..st }, received(&mut st_in));
    assert_eq!(st_out.stats().sent, 1);
    assert_eq!(st_out.stats().last_recipients, 1);
}

#[test]
fn state_inbox_returns_the_latest_sample() {
    let d = domain("latest");
    let mut inbox = d.inbox::<RobotState>().unwrap();
    let mut outbox = d.outbox::<RobotState>().unwrap();
    for k in 0..5 {
        let s = RobotState {
            time_s: k as f64,
            ..RobotState::default()
        };
        outbox.send(&s).unwrap();
    }
    let got = received(&mut inbox);
    assert_eq!(got.time_s, 4.0);
    assert_eq!(got.header.seq, 5);
    // Nothing older is left behind.
    assert_eq!(inbox.try_latest().unwrap(), None);
    // The four overwritten states are visible as a gap, not lost silently.
    let stats = inbox.stats();
    assert_eq!(stats.received, 1);
    assert_eq!(stats.seq_gaps, 0, "the first sample seen sets the baseline");
    outbox.send(&RobotState::default()).unwrap();
    outbox.send(&RobotState::default()).unwrap();
    assert_eq!(inbox.try_latest().unwrap().map(|s| s.header.seq), Some(7));
    assert_eq!(inbox.stats().seq_gaps, 1);
}

#[test]
fn wait_times_out_when_nothing_arrives() {
    let d = domain("timeout");
    let mut inbox = d.inbox::<RobotState>().unwrap();
    let t0 = Instant::now();
    let r = inbox.wait(Duration::from_millis(50)).unwrap();
    let dt = t0.elapsed();
    assert_eq!(r, WaitOutcome::TimedOut);
    assert!(dt >= Duration::from_millis(50), "{dt:?}");
    assert!(dt < Duration::from_millis(500), "{dt:?}");
    // Busy polling honours its deadline too.
    let r = inbox.poll_until_ns(monotonic_ns() + 5_000_000).unwrap();
    assert_eq!(r, WaitOutcome::TimedOut);
}

#[test]
fn wait_wakes_when_another_node_publishes() {
    let name = format!("t{}_wake", std::process::id());
    let d = Domain::open(&name, "receiver").unwrap();
    let mut inbox = d.inbox::<RobotState>().unwrap();
    // The receiver says when it is about to sleep in `wait`, and when it has read; the sender
    // publishes after the first and stays alive until the second (its node owns the sample).
    let (waiting_tx, waiting_rx) = std::sync::mpsc::channel::<()>();
    let (read_tx, read_rx) = std::sync::mpsc::channel::<()>();
    let publisher = std::thread::spawn(move || {
        let d = Domain::open(&name, "sender").unwrap();
        let mut outbox = d.outbox::<RobotState>().unwrap();
        waiting_rx.recv().unwrap();
        let sent = monotonic_ns();
        outbox.send(&RobotState::default()).unwrap();
        read_rx.recv().unwrap();
        sent
    });
    let t0 = Instant::now();
    waiting_tx.send(()).unwrap();
    let got = received(&mut inbox);
    let woke = monotonic_ns();
    read_tx.send(()).unwrap();
    let sent = publisher.join().unwrap();
    assert!(t0.elapsed() < Duration::from_secs(1));
    assert!(woke >= sent);
    assert_eq!(got.header.seq, 1);
}

#[test]
fn tasks_drain_in_order() {
    let d = domain("tasks");
    let mut inbox = d.inbox::<Task>().unwrap();
    let mut outbox = d.outbox::<Task>().unwrap();
    for id in 1..=5 {
        outbox
            .send(&Task {
                task_id: id,
                ..Task::default()
            })
            .unwrap();
    }
    let mut ids = Vec::new();
    assert_eq!(inbox.drain(|t| ids.push(t.task_id)).unwrap(), 5);
    assert_eq!(ids, [1, 2, 3, 4, 5]);
    assert_eq!(inbox.drain(|_| panic!("nothing left")).unwrap(), 0);
}

#[test]
fn late_joiner_gets_the_last_state() {
    let d = domain("history");
    let mut outbox = d.outbox::<RobotState>().unwrap();
    outbox
        .send(&RobotState {
            time_s: 3.0,
            ..RobotState::default()
        })
        .unwrap();
    let mut inbox = d.inbox::<RobotState>().unwrap();
    outbox.update_connections().unwrap();
    let got = inbox.try_latest().unwrap().expect("history sample");
    assert_eq!(got.time_s, 3.0);
}

#[test]
fn domains_are_isolated() {
    let a = domain("iso_a");
    let b = domain("iso_b");
    let mut inbox_b = b.inbox::<RobotState>().unwrap();
    let mut outbox_a = a.outbox::<RobotState>().unwrap();
    outbox_a.send(&RobotState::default()).unwrap();
    assert_eq!(
        inbox_b.wait(Duration::from_millis(20)).unwrap(),
        WaitOutcome::TimedOut
    );
    assert_eq!(outbox_a.stats().undelivered, 1);
}

#[test]
fn command_overflow_is_visible_not_silent() {
    let d = domain("overflow");
    let mut inbox = d.inbox::<WholeBodyCommand>().unwrap();
    let mut outbox = d.outbox::<WholeBodyCommand>().unwrap();
    // The buffer holds 16; the publisher neither blocks nor overwrites.
    for _ in 0..20 {
        outbox.send(&WholeBodyCommand::default()).unwrap();
    }
    assert_eq!(outbox.stats().undelivered, 4);
    let mut seqs = Vec::new();
    inbox.drain(|c| seqs.push(c.header.seq)).unwrap();
    assert_eq!(seqs, (1..=16).collect::<Vec<_>>());
    outbox.send(&WholeBodyCommand::default()).unwrap();
    inbox.drain(|c| seqs.push(c.header.seq)).unwrap();
    assert_eq!(seqs.last(), Some(&21));
    assert_eq!(inbox.stats().seq_gaps, 4);
}
