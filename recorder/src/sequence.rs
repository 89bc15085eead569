//! Sequence accounting per service: what a recording holds of what the publishers sent.
//!
//! Every publisher numbers its samples 1, 2, 3, ... ([`shared_types::msg::Header::seq`]). A
//! recorder that attaches to running services starts at whatever sequence number comes first;
//! from then on every number must arrive. A skipped number is a [`SequenceEvent`] written to the
//! recording (`/recorder/gap`), a number that goes backwards is a publisher restart.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use shared_types::service::Service;

/// What broke the sequence of a service.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum SequenceEventKind {
    /// Sequence numbers were skipped: samples the recorder never saw.
    Gap,
    /// The sequence number went backwards: the publisher restarted.
    Restart,
}

/// A break in a service's sequence numbers.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
pub struct SequenceEvent {
    /// Service name inside the domain (`robot_state`, `command`, ...), dimensionless.
    pub service: String,
    /// Gap (samples missing) or restart (sequence went backwards), enum.
    pub kind: SequenceEventKind,
    /// Sequence number of the last sample received before the break, count.
    pub last_seq: u64,
    /// Sequence number of the sample received after the break, count.
    pub next_seq: u64,
    /// Samples missing (`next_seq - last_seq - 1` for a gap, 0 for a restart), count.
    pub missing: u64,
}

/// Counts of one service in a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SequenceCounts {
    /// Samples received.
    pub received: u64,
    /// First sequence number received.
    pub first_seq: Option<u64>,
    /// Last sequence number received.
    pub last_seq: Option<u64>,
    /// Samples missing in gaps.
    pub missing: u64,
    /// Gaps.
    pub gaps: u64,
    /// Publisher restarts.
    pub restarts: u64,
}

impl SequenceCounts {
    /// Sequence numbers the publisher sent from the first to the last received, across
    /// restarts: `received + missing`. Equal to `received` when nothing was lost.
    pub fn sent(&self) -> u64 {
        self.received + self.missing
    }
}

/// Tracks one service's sequence numbers.
#[derive(Debug, Clone)]
pub struct SequenceTracker {
    service: Service,
    counts: SequenceCounts,
}

impl SequenceTracker {
    /// A tracker for `service`.
    pub fn new(service: Service) -> Self {
        Self {
            service,
            counts: SequenceCounts::default(),
        }
    }

    /// Accounts for a sample with sequence number `seq`; returns the break it reveals, if any.
    pub fn observe(&mut self, seq: u64) -> Option<SequenceEvent> {
        let c = &mut self.counts;
        c.received += 1;
        c.first_seq.get_or_insert(seq);
        let event = match c.last_seq {
            Some(last) if seq > last + 1 => {
                c.gaps += 1;
                c.missing += seq - last - 1;
                Some((SequenceEventKind::Gap, last, seq - last - 1))
            }
            Some(last) if seq <= last => {
                c.restarts += 1;
                Some((SequenceEventKind::Restart, last, 0))
            }
            _ => None,
        };
        c.last_seq = Some(seq);
        event.map(|(kind, last_seq, missing)| SequenceEvent {
            service: self.service.leaf().to_owned(),
            kind,
            last_seq,
            next_seq: seq,
            missing,
        })
    }

    /// The counts so far.
    pub fn counts(&self) -> SequenceCounts {
        self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contiguous_sequence_has_no_events() {
        let mut t = SequenceTracker::new(Service::RobotState);
        for seq in 17..=40 {
            assert_eq!(t.observe(seq), None);
        }
        let c = t.counts();
        assert_eq!(
            (c.received, c.first_seq, c.last_seq),
            (24, Some(17), Some(40))
        );
        assert_eq!(c.sent(), 24);
    }

    #[test]
    fn gaps_and_restarts_are_events() {
        let mut t = SequenceTracker::new(Service::Command);
        assert_eq!(t.observe(1), None);
        let gap = t.observe(5).expect("gap");
        assert_eq!(
            (gap.kind, gap.last_seq, gap.next_seq, gap.missing),
            (SequenceEventKind::Gap, 1, 5, 3)
        );
        assert_eq!(gap.service, "command");
        let restart = t.observe(1).expect("restart");
        assert_eq!(restart.kind, SequenceEventKind::Restart);
        assert_eq!(t.observe(2), None);
        let c = t.counts();
        assert_eq!((c.received, c.missing, c.gaps, c.restarts), (4, 3, 1, 1));
        assert_eq!(c.sent(), 7);
    }
}
