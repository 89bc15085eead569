//! The dry run's CAN transport: what the bridge sends is written to a `candump -l` log instead
//! of a bus, and answered by an emulated arm ([`piper_can::emulated::EmulatedArm`]) so that the
//! bridge runs its whole sequence (enable, MOVE J, targets) without hardware. The emulated arm
//! moves toward the targets at a fixed speed and sends a full feedback set (16 frames) every
//! `feedback_period` (5 ms: the arm's ~200 Hz), on the wall clock.
//!
//! Allocation-free per call: the feedback waits in a queue allocated once.

use std::collections::VecDeque;
use std::path::Path;
use std::time::{Duration, Instant};

use piper_can::emulated::{EmulatedArm, FEEDBACK_FRAMES};
use piper_can::transport::candump::CandumpWriter;
use piper_can::transport::{CanTransport, RecvError, SendError, TransportStats};
use piper_can::CanFrame;

/// Feedback frames that may wait (a few feedback sets; older ones are dropped first).
const PENDING_MAX: usize = 8 * FEEDBACK_FRAMES;

/// Frames the log writer may queue.
pub const LOG_QUEUE_FRAMES: usize = 8192;

/// The dry run's transport.
pub struct DryRunBus {
    log: CandumpWriter,
    arm: EmulatedArm,
    pending: VecDeque<CanFrame>,
    feedback_period: Duration,
    last_step: Instant,
    next_feedback: Instant,
    received: u64,
}

impl DryRunBus {
    /// Logs to `log` and answers as an arm standing at `q_millideg` (the arm's own angles).
    pub fn new(log: CandumpWriter, q_millideg: [i32; 6], feedback_period: Duration) -> Self {
        let now = Instant::now();
        Self {
            log,
            arm: EmulatedArm::new(q_millideg),
            pending: VecDeque::with_capacity(PENDING_MAX),
            feedback_period,
            last_step: now,
            next_feedback: now,
            received: 0,
        }
    }

    /// Logs to a new file at `path` as interface `interface`.
    pub fn create(path: &Path, interface: &str, q_millideg: [i32; 6]) -> std::io::Result<Self> {
        let log = CandumpWriter::create(path, interface, LOG_QUEUE_FRAMES)?;
        Ok(Self::new(log, q_millideg, Duration::from_millis(5)))
    }

    /// The emulated arm (tests inject faults through it).
    pub fn arm_mut(&mut self) -> &mut EmulatedArm {
        &mut self.arm
    }

    /// Writes what is queued, closes the log and returns its counters.
    pub fn finish(self) -> std::io::Result<TransportStats> {
        let received = self.received;
        let mut stats = self.log.finish()?;
        stats.received = received;
        Ok(stats)
    }

    /// Moves the emulated arm to now and queues the feedback that is due.
    fn advance(&mut self) {
        let now = Instant::now();
        self.arm
            .step(now.saturating_duration_since(self.last_step).as_secs_f64());
        self.last_step = now;
        if now >= self.next_feedback {
            for f in self.arm.feedback() {
                if self.pending.len() == PENDING_MAX {
                    self.pending.pop_front();
                }
                self.pending.push_back(f);
            }
            self.next_feedback += self.feedback_period;
            if self.next_feedback < now {
                self.next_feedback = now + self.feedback_period;
            }
        }
    }
}

impl CanTransport for DryRunBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), SendError> {
        self.arm.on_frame(frame);
        self.log.send(frame)
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, RecvError> {
        self.advance();
        let f = self.pending.pop_front();
        if f.is_some() {
            self.received += 1;
        }
        Ok(f)
    }

    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<CanFrame>, RecvError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(f) = self.try_recv()? {
                return Ok(Some(f));
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            std::thread::sleep((self.next_feedback.min(deadline)).saturating_duration_since(now));
        }
    }

    fn stats(&self) -> TransportStats {
        TransportStats {
            received: self.received,
            ..self.log.stats()
        }
    }
}
