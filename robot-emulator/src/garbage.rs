//! Junk on the arm's link (`--inject can-garbage@S`): for [`DURATION_S`] the emulated robot
//! sends, besides its feedback, [`PER_PERIOD`] datagrams per control period (5 kHz at 1 kHz)
//! that a faulty CAN-to-UDP gateway, a stray sender or another node on the bus would put there.
//! They cycle through five kinds:
//!
//! | kind | what the bridge must make of it |
//! |---|---|
//! | random bytes (1-64) | a malformed datagram |
//! | a cut cannelloni header (1-4 bytes) | a malformed datagram |
//! | a frame with a DLC of 9-255 | a malformed frame |
//! | a classic frame with an identifier the PiPER does not use (0x7E0-0x7EF) | an unknown identifier |
//! | a joint-target command (0x155), as another controller would send | a frame out of place |
//!
//! Pure: a seeded generator writing into a caller's buffer (no allocation).

use piper_can::codec;
use piper_can::transport::cannelloni;
use piper_can::CanFrame;
use rand::rngs::SmallRng;
use rand::{RngExt, SeedableRng};

/// How long the garbage lasts once injected, s.
pub const DURATION_S: f64 = 1.0;
/// Junk datagrams per control period.
pub const PER_PERIOD: usize = 5;
/// Longest junk datagram, bytes.
pub const DATAGRAM_MAX: usize = 64;

/// Identifiers the PiPER's protocol does not use (the OBD-II diagnostic range).
const FOREIGN_IDS: std::ops::RangeInclusive<u32> = 0x7E0..=0x7EF;

/// The kinds of junk, in the order they are sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JunkKind {
    RandomBytes,
    CutHeader,
    OverlongDlc,
    ForeignId,
    OutOfPlace,
}

impl JunkKind {
    const ALL: [Self; 5] = [
        Self::RandomBytes,
        Self::CutHeader,
        Self::OverlongDlc,
        Self::ForeignId,
        Self::OutOfPlace,
    ];
}

/// The junk's generator: the same seed gives the same datagrams.
#[derive(Debug, Clone)]
pub struct BusGarbage {
    rng: SmallRng,
    sent: u64,
}

impl BusGarbage {
    pub fn new(seed: u64) -> Self {
        Self {
            rng: SmallRng::seed_from_u64(seed),
            sent: 0,
        }
    }

    /// Junk datagrams written so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }

    /// Writes the next junk datagram into `buf`; returns its kind and length.
    pub fn next_datagram(&mut self, buf: &mut [u8; DATAGRAM_MAX]) -> (JunkKind, usize) {
        let kind = JunkKind::ALL[(self.sent % JunkKind::ALL.len() as u64) as usize];
        self.sent += 1;
        let seq = self.rng.random::<u8>();
        let len = match kind {
            JunkKind::RandomBytes => {
                let n = self.rng.random_range(1..=DATAGRAM_MAX);
                self.rng.fill(&mut buf[..n]);
                // Not by chance a valid header (version 2, op DATA).
                if n >= 2 && buf[0] == cannelloni::VERSION && buf[1] == cannelloni::OP_DATA {
                    buf[0] = !cannelloni::VERSION;
                }
                n
            }
            JunkKind::CutHeader => {
                let head = [cannelloni::VERSION, cannelloni::OP_DATA, seq, 0, 1];
                let n = self.rng.random_range(1..cannelloni::HEADER_LEN);
                buf[..n].copy_from_slice(&head[..n]);
                n
            }
            JunkKind::OverlongDlc => {
                buf[..cannelloni::HEADER_LEN].copy_from_slice(&[
                    cannelloni::VERSION,
                    cannelloni::OP_DATA,
                    seq,
                    0,
                    1,
                ]);
                let id = self.rng.random_range(0..0x800u32);
                buf[5..9].copy_from_slice(&id.to_be_bytes());
                buf[9] = self.rng.random_range(9..=255u8);
                let rest = DATAGRAM_MAX - 10;
                self.rng.fill(&mut buf[10..]);
                10 + rest
            }
            JunkKind::ForeignId | JunkKind::OutOfPlace => self
                .frame(kind)
                .and_then(|f| cannelloni::encode_packet(seq, &[f], buf))
                .unwrap_or(0),
        };
        (kind, len)
    }

    /// A well-formed classic frame of `kind` (a foreign identifier, or a command to the arm).
    fn frame(&mut self, kind: JunkKind) -> Option<CanFrame> {
        let mut data = [0u8; 8];
        self.rng.fill(&mut data);
        let id = match kind {
            JunkKind::ForeignId => self.rng.random_range(FOREIGN_IDS),
            _ => u32::from(codec::id::JOINT_TARGET_12),
        };
        // A standard identifier and 8 bytes: always a valid frame.
        CanFrame::new(id, false, &data).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use piper_can::codec::DecodeError;
    use piper_can::transport::cannelloni::PacketError;

    /// Each kind is what it says, as the bridge's decoders see it.
    #[test]
    fn every_kind_is_the_fault_it_names() {
        let mut g = BusGarbage::new(7);
        let mut buf = [0u8; DATAGRAM_MAX];
        let mut seen = [0u32; 5];
        for _ in 0..500 {
            let (kind, n) = g.next_datagram(&mut buf);
            assert!(n > 0 && n <= DATAGRAM_MAX);
            let mut frames = Vec::new();
            let header = cannelloni::decode_packet(&buf[..n], |f| frames.push(f));
            match kind {
                JunkKind::RandomBytes | JunkKind::CutHeader => {
                    assert!(
                        header.is_err() || frames.iter().any(Result::is_err),
                        "{kind:?}"
                    );
                }
                JunkKind::OverlongDlc => assert!(
                    matches!(
                        header,
                        Err(PacketError::Length { .. }) | Err(PacketError::Truncated { .. })
                    ) || matches!(frames.as_slice(), [Err(_)]),
                    "{header:?} {frames:?}"
                ),
                JunkKind::ForeignId => {
                    let f = frames[0].expect("a valid frame");
                    assert!(
                        matches!(codec::decode(&f), Err(DecodeError::UnknownId { .. })),
                        "{f}"
                    );
                }
                JunkKind::OutOfPlace => {
                    let f = frames[0].expect("a valid frame");
                    assert!(
                        matches!(codec::decode(&f), Ok(codec::Message::JointTarget(_))),
                        "{f}"
                    );
                }
            }
            seen[kind as usize] += 1;
        }
        assert_eq!(seen, [100; 5]);
        assert_eq!(g.sent(), 500);
    }

    #[test]
    fn the_same_seed_gives_the_same_junk() {
        let (mut a, mut b) = (BusGarbage::new(3), BusGarbage::new(3));
        let (mut x, mut y) = ([0u8; DATAGRAM_MAX], [0u8; DATAGRAM_MAX]);
        for _ in 0..50 {
            assert_eq!(a.next_datagram(&mut x), b.next_datagram(&mut y));
            assert_eq!(x, y);
        }
    }
}
