//! Handing solved cycles from the real-time loop to a writer, without allocating or blocking.
//!
//! [`dump_queue`] allocates a fixed pool of [`CycleProblems`] once. The loop takes a free copy,
//! fills it from the planner (`Planner::copy_last_problems`) and queues it
//! ([`DumpSender::capture`]); a writer thread turns queued copies into [`QpRecord`]s and hands
//! them back ([`DumpReceiver::take`]). When the writer falls behind, the pool runs dry and the
//! loop drops the copy and counts it: the control cycle never waits for the dump.
//!
//! The writer polls ([`DumpReceiver::take`] never blocks): a receiver that slept in the channel
//! would make the loop's `try_send` wake it, which takes the channel's internal lock.

use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError, TrySendError};

use shared_types::config::SolverBackend;
use shared_types::msg::SolverOutcome;
use shared_types::NQ;

use super::problem::DenseQp;
use super::record::{QpKind, QpRecord};
use super::{Formulation, N_DIR};

/// One of a cycle's two problems as solved.
#[derive(Debug, Clone, PartialEq)]
pub struct SolvedProblem {
    pub qp: DenseQp,
    /// `None`: the cycle did not solve this problem.
    pub outcome: Option<SolverOutcome>,
    pub solver: SolverBackend,
    /// The solution, one entry per variable (allocated with the problem).
    pub x: Vec<f64>,
}

/// The problems one planner cycle solved (hard, then soft), allocated once and overwritten.
#[derive(Debug, Clone, PartialEq)]
pub struct CycleProblems {
    /// The planner node's cycle count of the copied cycle.
    pub cycle: u64,
    pub hard: SolvedProblem,
    pub soft: SolvedProblem,
}

impl CycleProblems {
    /// Zero problems of the paper's shapes.
    pub fn new() -> Self {
        Self::of::<NQ, N_DIR>()
    }

    /// Zero problems of the shapes of [`Formulation<N, D>`].
    pub fn of<const N: usize, const D: usize>() -> Self {
        let empty = |qp: DenseQp| SolvedProblem {
            x: vec![0.0; qp.n()],
            qp,
            outcome: None,
            solver: SolverBackend::ActiveSet,
        };
        Self {
            cycle: 0,
            hard: empty(Formulation::<N, D>::hard_structure().0),
            soft: empty(Formulation::<N, D>::soft_structure().0),
        }
    }

    /// Records of the problems solved (a hard cycle has one, a relaxed cycle both).
    pub fn records(&self) -> impl Iterator<Item = QpRecord> + '_ {
        [(QpKind::Hard, &self.hard), (QpKind::Soft, &self.soft)]
            .into_iter()
            .filter_map(|(kind, p)| {
                p.outcome
                    .map(|o| QpRecord::new(self.cycle, kind, &p.qp, p.solver, o, &p.x))
            })
    }
}

impl Default for CycleProblems {
    fn default() -> Self {
        Self::new()
    }
}

/// The real-time side of the dump.
#[derive(Debug)]
pub struct DumpSender {
    free: Receiver<Box<CycleProblems>>,
    full: SyncSender<Box<CycleProblems>>,
    captured: u64,
    dropped: u64,
}

/// The writer's side of the dump.
#[derive(Debug)]
pub struct DumpReceiver {
    free: SyncSender<Box<CycleProblems>>,
    full: Receiver<Box<CycleProblems>>,
}

/// A pool of `capacity` (at least 1) preallocated cycle copies between a sender and a receiver.
pub fn dump_queue(capacity: usize) -> (DumpSender, DumpReceiver) {
    dump_queue_of::<NQ, N_DIR>(capacity)
}

/// [`dump_queue`] for the problems of [`Formulation<N, D>`].
pub fn dump_queue_of<const N: usize, const D: usize>(
    capacity: usize,
) -> (DumpSender, DumpReceiver) {
    let capacity = capacity.max(1);
    let (free_tx, free_rx) = sync_channel(capacity);
    let (full_tx, full_rx) = sync_channel(capacity);
    for _ in 0..capacity {
        // Cannot fail: the channel has room for the whole pool and its receiver is alive.
        let _ = free_tx.try_send(Box::new(CycleProblems::of::<N, D>()));
    }
    (
        DumpSender {
            free: free_rx,
            full: full_tx,
            captured: 0,
            dropped: 0,
        },
        DumpReceiver {
            free: free_tx,
            full: full_rx,
        },
    )
}

impl DumpSender {
    /// Queues a copy of a cycle's problems for the writer, filled by `fill` (the planner's
    /// `copy_last_problems`). Returns `false` (and counts a drop) when no free copy is left or
    /// the writer is gone. Allocates nothing.
    pub fn capture(&mut self, fill: impl FnOnce(&mut CycleProblems)) -> bool {
        let Ok(mut slot) = self.free.try_recv() else {
            self.dropped += 1;
            return false;
        };
        fill(&mut slot);
        match self.full.try_send(slot) {
            Ok(()) => {
                self.captured += 1;
                true
            }
            Err(TrySendError::Full(_) | TrySendError::Disconnected(_)) => {
                self.dropped += 1;
                false
            }
        }
    }

    /// Cycles queued for the writer.
    pub fn captured(&self) -> u64 {
        self.captured
    }

    /// Cycles not dumped because the writer was behind (or gone).
    pub fn dropped(&self) -> u64 {
        self.dropped
    }
}

/// What [`DumpReceiver::take`] found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Take {
    /// A queued cycle was handed to the closure.
    Taken,
    /// Nothing queued now.
    Empty,
    /// Nothing queued and the sender is gone: the dump is complete.
    Finished,
}

impl DumpReceiver {
    /// Hands the oldest queued cycle to `write` and returns its copy to the pool. Never blocks.
    pub fn take<E>(
        &mut self,
        write: impl FnOnce(&CycleProblems) -> Result<(), E>,
    ) -> Result<Take, E> {
        match self.full.try_recv() {
            Ok(slot) => {
                let written = write(&slot);
                // The sender may be gone already; the copy is then simply freed.
                let _ = self.free.try_send(slot);
                written.map(|()| Take::Taken)
            }
            Err(TryRecvError::Empty) => Ok(Take::Empty),
            Err(TryRecvError::Disconnected) => Ok(Take::Finished),
        }
    }
}
