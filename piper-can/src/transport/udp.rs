//! CAN frames over UDP in cannelloni's format ([`super::cannelloni`]): between the bridge and
//! an emulated arm on one machine (loopback), or to a CAN-to-UDP gateway on the robot's bus
//! (for example `cannelloni -I can0 -R <host> -r <port> -l <port>` on a machine wired to it).
//!
//! The socket is connected to its peer (datagrams from anyone else are discarded by the kernel)
//! and non-blocking: a send that would block drops the frame and counts it. Each frame goes in
//! its own datagram, for the lowest latency; received datagrams may carry any number of frames.

use std::io::ErrorKind;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use rustix::event::{poll, PollFd, PollFlags, Timespec};

use super::cannelloni;
use super::{CanTransport, RecvError, SendError, TransportStats};
use crate::frame::CanFrame;

/// Largest datagram read (an Ethernet MTU carries 115 classic frames).
const DATAGRAM_MAX: usize = 1500;
/// Frames of one datagram waiting to be received.
const PENDING_MAX: usize = DATAGRAM_MAX / 5;

/// Errors setting up the UDP transport.
#[derive(Debug, thiserror::Error)]
pub enum UdpSetupError {
    #[error("cannot bind UDP socket to {local}")]
    Bind {
        local: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot connect UDP socket to peer {peer}")]
    Connect {
        peer: SocketAddr,
        #[source]
        source: std::io::Error,
    },
    #[error("cannot configure UDP socket")]
    Configure(#[source] std::io::Error),
}

/// A cannelloni-over-UDP endpoint.
pub struct UdpCan {
    socket: UdpSocket,
    seq: u8,
    buf: Box<[u8; DATAGRAM_MAX]>,
    pending: Vec<CanFrame>,
    pending_at: usize,
    stats: TransportStats,
    peer_unreachable: u64,
}

impl UdpCan {
    /// Binds `local` and sends to / receives from `peer` only.
    pub fn connect(local: SocketAddr, peer: SocketAddr) -> Result<Self, UdpSetupError> {
        let socket =
            UdpSocket::bind(local).map_err(|source| UdpSetupError::Bind { local, source })?;
        Self::with_socket(socket, peer)
    }

    /// Uses an already bound `socket` (e.g. bound to port 0, to learn its port before the peer
    /// is known) and sends to / receives from `peer` only.
    pub fn with_socket(socket: UdpSocket, peer: SocketAddr) -> Result<Self, UdpSetupError> {
        socket
            .connect(peer)
            .map_err(|source| UdpSetupError::Connect { peer, source })?;
        socket
            .set_nonblocking(true)
            .map_err(UdpSetupError::Configure)?;
        Ok(Self {
            socket,
            seq: 0,
            buf: Box::new([0; DATAGRAM_MAX]),
            pending: Vec::with_capacity(PENDING_MAX),
            pending_at: 0,
            stats: TransportStats::default(),
            peer_unreachable: 0,
        })
    }

    /// The address the socket is bound to (useful after binding port 0).
    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Datagrams the kernel reported as undeliverable (nobody listening at the peer's port yet):
    /// those frames were lost.
    pub fn peer_unreachable(&self) -> u64 {
        self.peer_unreachable
    }

    fn pop_pending(&mut self) -> Option<CanFrame> {
        let f = self.pending.get(self.pending_at).copied()?;
        self.pending_at += 1;
        self.stats.received += 1;
        Some(f)
    }

    /// Reads one waiting datagram into `pending`; false when none was waiting.
    fn read_datagram(&mut self) -> Result<bool, RecvError> {
        let n = match self.socket.recv(&mut self.buf[..]) {
            Ok(n) => n,
            Err(e) if e.kind() == ErrorKind::WouldBlock => return Ok(false),
            // The kernel's report that an earlier datagram found nobody listening.
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => {
                self.peer_unreachable += 1;
                return Ok(true);
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => return Ok(true),
            Err(e) => return Err(RecvError::Io(e)),
        };
        self.pending.clear();
        self.pending_at = 0;
        let pending = &mut self.pending;
        let mut malformed = 0u64;
        let result = cannelloni::decode_packet(&self.buf[..n], |f| match f {
            Ok(f) if pending.len() < PENDING_MAX => pending.push(f),
            _ => malformed += 1,
        });
        if result.is_err() {
            malformed += 1;
        }
        self.stats.malformed += malformed;
        Ok(true)
    }
}

impl UdpCan {
    /// Sends `bytes` as one datagram as they are, not a cannelloni packet of frames: what a
    /// faulty gateway or a stray sender puts on the link (the emulated robot's bus garbage).
    pub fn send_raw(&mut self, bytes: &[u8]) -> Result<(), SendError> {
        match self.socket.send(bytes) {
            Ok(_) => Ok(()),
            Err(e) if e.kind() == ErrorKind::WouldBlock => Err(SendError::Full),
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => {
                self.peer_unreachable += 1;
                Ok(())
            }
            Err(e) => Err(SendError::Io(e)),
        }
    }
}

impl CanTransport for UdpCan {
    fn send(&mut self, frame: &CanFrame) -> Result<(), SendError> {
        let mut packet = [0u8; cannelloni::HEADER_LEN + cannelloni::FRAME_LEN_MAX];
        let n = cannelloni::encode_packet(self.seq, std::slice::from_ref(frame), &mut packet)
            .expect("one classic frame fits its buffer");
        match self.socket.send(&packet[..n]) {
            Ok(_) => {
                self.seq = self.seq.wrapping_add(1);
                self.stats.sent += 1;
                Ok(())
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                self.stats.send_overflow += 1;
                Err(SendError::Full)
            }
            // An earlier datagram found nobody listening; this one is lost too.
            Err(e) if e.kind() == ErrorKind::ConnectionRefused => {
                self.peer_unreachable += 1;
                Ok(())
            }
            Err(e) => Err(SendError::Io(e)),
        }
    }

    fn try_recv(&mut self) -> Result<Option<CanFrame>, RecvError> {
        loop {
            if let Some(f) = self.pop_pending() {
                return Ok(Some(f));
            }
            if !self.read_datagram()? {
                return Ok(None);
            }
        }
    }

    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<CanFrame>, RecvError> {
        if let Some(f) = self.try_recv()? {
            return Ok(Some(f));
        }
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                return Ok(None);
            }
            let ts = Timespec {
                tv_sec: left.as_secs() as _,
                tv_nsec: left.subsec_nanos() as _,
            };
            let mut fds = [PollFd::new(&self.socket, PollFlags::IN)];
            match poll(&mut fds, Some(&ts)) {
                Ok(_) | Err(rustix::io::Errno::INTR) => {}
                Err(e) => return Err(RecvError::Io(e.into())),
            }
            if let Some(f) = self.try_recv()? {
                return Ok(Some(f));
            }
        }
    }

    fn stats(&self) -> TransportStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pair() -> (UdpCan, UdpCan) {
        // Bind both first (port 0), then connect each to the other.
        let a = UdpSocket::bind("127.0.0.1:0").unwrap();
        let b = UdpSocket::bind("127.0.0.1:0").unwrap();
        let (pa, pb) = (a.local_addr().unwrap(), b.local_addr().unwrap());
        (
            UdpCan::with_socket(a, pb).unwrap(),
            UdpCan::with_socket(b, pa).unwrap(),
        )
    }

    #[test]
    fn frames_cross_loopback_both_ways() {
        let (mut a, mut b) = pair();
        let f = CanFrame::standard(0x155, [1, 2, 3, 4, 5, 6, 7, 8]).unwrap();
        let g = CanFrame::standard(0x2A5, [8, 7, 6, 5, 4, 3, 2, 1]).unwrap();
        a.send(&f).unwrap();
        a.send(&g).unwrap();
        assert_eq!(b.recv_timeout(Duration::from_secs(2)).unwrap(), Some(f));
        assert_eq!(b.recv_timeout(Duration::from_secs(2)).unwrap(), Some(g));
        assert_eq!(b.try_recv().unwrap(), None);
        b.send(&g).unwrap();
        assert_eq!(a.recv_timeout(Duration::from_secs(2)).unwrap(), Some(g));
        assert_eq!(a.stats().sent, 2);
        assert_eq!(b.stats().received, 2);
        assert_eq!(a.recv_timeout(Duration::from_millis(5)).unwrap(), None);
    }

    #[test]
    fn a_datagram_with_many_frames_and_garbage() {
        let (a, mut b) = pair();
        let frames: Vec<CanFrame> = (0..20u16)
            .map(|i| CanFrame::standard(0x250 + i, [i as u8; 8]).unwrap())
            .collect();
        let mut buf = [0u8; 512];
        let n = cannelloni::encode_packet(3, &frames, &mut buf).unwrap();
        a.socket.send(&buf[..n]).unwrap();
        a.socket.send(&[9, 9, 9]).unwrap();
        let mut got = Vec::new();
        while let Some(f) = b.recv_timeout(Duration::from_millis(500)).unwrap() {
            got.push(f);
        }
        assert_eq!(got, frames);
        assert_eq!(b.stats().malformed, 1);
    }

    #[test]
    fn setup_errors_name_the_address() {
        let taken = UdpSocket::bind("127.0.0.1:0").unwrap();
        let addr = taken.local_addr().unwrap();
        let err = UdpCan::connect(addr, addr).err().unwrap();
        assert!(err.to_string().contains(&addr.to_string()), "{err}");
    }
}
