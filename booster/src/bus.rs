//! The CAN bus as the protocol sees it: send a frame, receive one with a timeout.
//!
//! Implementations:
//! - [`socketcan::CanSocket`]: a kernel CAN interface ([`open_interface`]), or one end of
//!   a Unix `SOCK_SEQPACKET` socket pair ([`socket_pair`]) that carries real
//!   `struct can_frame` datagrams through the `socketcan` crate's own read, write and
//!   timeout code: the daemon's CAN code runs unchanged against an emulator without a
//!   kernel CAN driver (receive filters are not available there; nothing here uses them);
//! - [`MemBus`]: an in-process broadcast bus (every endpoint sees every frame sent by
//!   the others), for tests with several parties and no file descriptors.

use socketcan::{CanFrame, EmbeddedFrame, Socket, StandardId};

/// The SocketCAN socket type (re-exported so users need no direct `socketcan` dependency).
pub use socketcan::CanSocket;
use std::collections::VecDeque;
use std::io;
use std::os::fd::{FromRawFd, OwnedFd};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

/// A classic CAN data frame with an 11-bit identifier: what the protocol uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Frame {
    id: u16,
    len: u8,
    data: [u8; 8],
}

impl Frame {
    /// A frame, or `None` if the identifier exceeds 11 bits or the data 8 bytes.
    pub fn new(id: u16, data: &[u8]) -> Option<Frame> {
        if id > 0x7FF || data.len() > 8 {
            return None;
        }
        let mut d = [0u8; 8];
        d[..data.len()].copy_from_slice(data);
        Some(Frame { id, len: data.len() as u8, data: d })
    }

    /// The 11-bit identifier.
    pub fn id(&self) -> u16 {
        self.id
    }

    /// The data bytes.
    pub fn data(&self) -> &[u8] {
        &self.data[..usize::from(self.len)]
    }
}

/// Why a bus operation failed.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The socket failed.
    #[error("CAN socket: {0}")]
    Io(#[from] io::Error),
    /// The peer is gone (the other end of a socket pair was closed, or every other
    /// endpoint of an in-process bus was dropped).
    #[error("CAN bus closed by the peer")]
    Closed,
}

/// What the protocol needs from a CAN bus.
pub trait CanBus {
    /// Queue a frame for transmission (does not wait for other nodes).
    fn send(&self, frame: &Frame) -> Result<(), BusError>;
    /// The next received frame, waiting at most `timeout` (`Ok(None)` on timeout;
    /// `Duration::ZERO` polls). Frames that are not classic data frames with 11-bit
    /// identifiers (error, remote, extended frames) are skipped.
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>, BusError>;
}

impl<B: CanBus + ?Sized> CanBus for &B {
    fn send(&self, frame: &Frame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>, BusError> {
        (**self).recv_timeout(timeout)
    }
}

impl<B: CanBus + ?Sized> CanBus for Box<B> {
    fn send(&self, frame: &Frame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>, BusError> {
        (**self).recv_timeout(timeout)
    }
}

fn to_socketcan(frame: &Frame) -> Result<CanFrame, BusError> {
    let bad = || BusError::Io(io::Error::new(io::ErrorKind::InvalidInput, "not a classic CAN frame"));
    let id = StandardId::new(frame.id()).ok_or_else(bad)?;
    CanFrame::new(id, frame.data()).ok_or_else(bad)
}

fn from_socketcan(frame: &CanFrame) -> Option<Frame> {
    match frame {
        CanFrame::Data(d) => match d.id() {
            socketcan::Id::Standard(id) => Frame::new(id.as_raw(), d.data()),
            socketcan::Id::Extended(_) => None,
        },
        _ => None,
    }
}

fn is_timeout(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::TimedOut | io::ErrorKind::WouldBlock | io::ErrorKind::Interrupted)
}

/// The peer of a socket pair is gone: it closed its end (`EPIPE` on send, end of file
/// on receive) or it closed it with frames it never read, as a killed process does
/// (`ECONNRESET`, reported once and ahead of the frames it sent before, which can still
/// be read; end of file after them).
fn is_closed(e: &io::Error) -> bool {
    matches!(e.kind(), io::ErrorKind::BrokenPipe | io::ErrorKind::ConnectionReset | io::ErrorKind::UnexpectedEof)
}

impl CanBus for socketcan::CanSocket {
    fn send(&self, frame: &Frame) -> Result<(), BusError> {
        let f = to_socketcan(frame)?;
        match self.write_frame(&f) {
            Ok(()) => Ok(()),
            Err(e) if is_closed(&e) => Err(BusError::Closed),
            Err(e) => Err(BusError::Io(e)),
        }
    }

    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>, BusError> {
        let deadline = Instant::now() + timeout;
        let mut reset = false;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.read_frame_timeout(left) {
                Ok(f) => {
                    if let Some(f) = from_socketcan(&f) {
                        return Ok(Some(f));
                    }
                }
                Err(e) if is_timeout(&e) => return Ok(None),
                // The peer closed with frames unread: what it sent before is still queued
                // (read on: those frames, then end of file).
                Err(e) if e.kind() == io::ErrorKind::ConnectionReset && !reset => {
                    reset = true;
                    continue;
                }
                // A closed socket pair reads as an empty (short) datagram, or as a reset.
                Err(e) if is_closed(&e) => return Err(BusError::Closed),
                Err(e) => return Err(BusError::Io(e)),
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
        }
    }
}

/// Open a kernel CAN interface (`can0`, `vcan0`, …). An interface that does not exist
/// is an `io::ErrorKind::NotFound` error.
pub fn open_interface(name: &str) -> io::Result<socketcan::CanSocket> {
    if !interface_exists(name) {
        return Err(io::Error::new(io::ErrorKind::NotFound, format!("no network interface {name:?}")));
    }
    socketcan::CanSocket::open(name)
}

/// True if the kernel has a network interface of that name (`/sys/class/net/NAME`).
pub fn interface_exists(name: &str) -> bool {
    !name.is_empty() && !name.contains('/') && std::path::Path::new("/sys/class/net").join(name).exists()
}

/// Two connected CAN sockets over a Unix `SOCK_SEQPACKET` socket pair: what one end
/// writes (a `struct can_frame` datagram) the other reads, through the `socketcan`
/// crate's own code. Stands in for a CAN bus with two nodes (the daemon and an
/// emulator hosting all boards).
pub fn socket_pair() -> io::Result<(socketcan::CanSocket, socketcan::CanSocket)> {
    let mut fds = [0 as libc::c_int; 2];
    // SAFETY: `fds` is a valid array of two ints for socketpair to fill.
    let r = unsafe { libc::socketpair(libc::AF_UNIX, libc::SOCK_SEQPACKET | libc::SOCK_CLOEXEC, 0, fds.as_mut_ptr()) };
    if r != 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: socketpair succeeded, so both descriptors are open and owned by nobody else.
    let (a, b) = unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) };
    Ok((socketcan::CanSocket::from(a), socketcan::CanSocket::from(b)))
}

#[derive(Debug, Default)]
struct BusState {
    queues: Vec<Option<VecDeque<Frame>>>,
}

/// An in-process broadcast CAN bus: create endpoints with [`MemBus::endpoint`]; a frame
/// sent by one endpoint is delivered to every other endpoint (not to itself), in order.
///
/// A frame sent while no other node has attached yet is lost, as on a cable with
/// nobody else on it, and the send succeeds: a node may start (and the boards may
/// report their power-up status) before its peer is there. Only once every other
/// node that attached has gone is the bus [`BusError::Closed`] to the one left.
#[derive(Debug, Clone, Default)]
pub struct MemBus {
    inner: Arc<(Mutex<BusState>, Condvar)>,
}

/// One node on a [`MemBus`].
#[derive(Debug)]
pub struct MemEndpoint {
    bus: MemBus,
    index: usize,
}

impl MemBus {
    /// A bus with no nodes.
    pub fn new() -> MemBus {
        MemBus::default()
    }

    /// Attach a node.
    pub fn endpoint(&self) -> MemEndpoint {
        let mut s = self.inner.0.lock().unwrap_or_else(|p| p.into_inner());
        s.queues.push(Some(VecDeque::new()));
        MemEndpoint { bus: self.clone(), index: s.queues.len() - 1 }
    }
}

impl Drop for MemEndpoint {
    fn drop(&mut self) {
        let mut s = self.bus.inner.0.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(q) = s.queues.get_mut(self.index) {
            *q = None;
        }
        self.bus.inner.1.notify_all();
    }
}

impl CanBus for MemEndpoint {
    fn send(&self, frame: &Frame) -> Result<(), BusError> {
        let mut s = self.bus.inner.0.lock().unwrap_or_else(|p| p.into_inner());
        let (mut delivered, mut others) = (false, false);
        for (i, q) in s.queues.iter_mut().enumerate() {
            if i != self.index {
                others = true;
                if let Some(q) = q {
                    q.push_back(*frame);
                    delivered = true;
                }
            }
        }
        self.bus.inner.1.notify_all();
        if delivered || !others {
            Ok(())
        } else {
            Err(BusError::Closed)
        }
    }

    fn recv_timeout(&self, timeout: Duration) -> Result<Option<Frame>, BusError> {
        let deadline = Instant::now() + timeout;
        let (lock, cv) = &*self.bus.inner;
        let mut s = lock.lock().unwrap_or_else(|p| p.into_inner());
        loop {
            if let Some(Some(q)) = s.queues.get_mut(self.index) {
                if let Some(f) = q.pop_front() {
                    return Ok(Some(f));
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Ok(None);
            }
            s = cv.wait_timeout(s, deadline - now).unwrap_or_else(|p| p.into_inner()).0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_limits() {
        assert!(Frame::new(0x7FF, &[0; 8]).is_some());
        assert!(Frame::new(0x800, &[]).is_none());
        assert!(Frame::new(1, &[0; 9]).is_none());
        assert_eq!(Frame::new(5, &[1, 2]).unwrap().data(), &[1, 2]);
    }

    #[test]
    fn socket_pair_carries_can_frames_both_ways() {
        let (a, b) = socket_pair().unwrap();
        let f = Frame::new(0x123, &[1, 2, 3, 4, 5]).unwrap();
        a.send(&f).unwrap();
        assert_eq!(b.recv_timeout(Duration::from_millis(100)).unwrap(), Some(f));
        let g = Frame::new(0x010, &[]).unwrap();
        b.send(&g).unwrap();
        assert_eq!(a.recv_timeout(Duration::from_millis(100)).unwrap(), Some(g));
        // Nothing pending: the crate's poll-based timeout returns.
        let t = Instant::now();
        assert_eq!(a.recv_timeout(Duration::from_millis(20)).unwrap(), None);
        assert!(t.elapsed() >= Duration::from_millis(19));
        assert_eq!(a.recv_timeout(Duration::ZERO).unwrap(), None);
    }

    #[test]
    fn closed_pair_is_reported() {
        let (a, b) = socket_pair().unwrap();
        drop(b);
        assert!(a.send(&Frame::new(1, &[]).unwrap()).is_err());
        assert!(a.recv_timeout(Duration::from_millis(10)).is_err());
    }

    #[test]
    fn peer_closed_with_unread_frames_delivers_what_it_sent_then_is_closed() {
        // A killed process closes its socket with frames it never read: the kernel then
        // resets the connection: ECONNRESET once, ahead of the frames it had sent, then
        // end of file.
        let (a, b) = socket_pair().unwrap();
        let f = Frame::new(0x123, &[1]).unwrap();
        a.send(&f).unwrap();
        let g = Frame::new(0x124, &[2]).unwrap();
        b.send(&g).unwrap();
        drop(b);
        // What the peer sent before it went is still delivered, then the end.
        assert_eq!(a.recv_timeout(Duration::from_millis(10)).unwrap(), Some(g));
        for _ in 0..3 {
            let r = a.recv_timeout(Duration::from_millis(10));
            assert!(matches!(r, Err(BusError::Closed)), "{r:?}");
        }
        assert!(matches!(a.send(&f), Err(BusError::Closed)));
    }

    #[test]
    fn emulator_thread_survives_a_peer_that_dies_with_unread_frames() {
        use crate::emulator::{Emulator, EmulatorThread};
        let (daemon, boards) = socket_pair().unwrap();
        let emu = EmulatorThread::spawn(boards, Emulator::bench()).unwrap();
        // The boards report status from power-up; the "daemon" never reads it.
        let t = Instant::now();
        while daemon.recv_timeout(Duration::ZERO).is_ok_and(|f| f.is_none()) {
            assert!(t.elapsed() < Duration::from_secs(5), "no status frame from the emulator");
            std::thread::sleep(Duration::from_millis(1));
        }
        std::thread::sleep(Duration::from_millis(30));
        drop(daemon);
        std::thread::sleep(Duration::from_millis(30));
        // The thread is still serving (it returns only when stopped), without an error.
        emu.stop().unwrap();
    }

    #[test]
    fn missing_interface_is_not_found() {
        let e = open_interface("nocan42").unwrap_err();
        assert_eq!(e.kind(), io::ErrorKind::NotFound);
        assert!(!interface_exists("../x"));
    }

    #[test]
    fn mem_bus_broadcasts_to_the_others() {
        let bus = MemBus::new();
        let (a, b, c) = (bus.endpoint(), bus.endpoint(), bus.endpoint());
        let f = Frame::new(0x10, &[9]).unwrap();
        a.send(&f).unwrap();
        assert_eq!(b.recv_timeout(Duration::ZERO).unwrap(), Some(f));
        assert_eq!(c.recv_timeout(Duration::ZERO).unwrap(), Some(f));
        assert_eq!(a.recv_timeout(Duration::ZERO).unwrap(), None, "not to itself");
        drop(b);
        drop(c);
        assert!(matches!(a.send(&f), Err(BusError::Closed)));
    }

    #[test]
    fn mem_bus_alone_loses_frames_until_a_peer_attaches() {
        let bus = MemBus::new();
        let a = bus.endpoint();
        let f = Frame::new(0x10, &[9]).unwrap();
        a.send(&f).expect("nobody listening yet is not a closed bus");
        let b = bus.endpoint();
        assert_eq!(b.recv_timeout(Duration::ZERO).unwrap(), None, "sent before b attached: lost");
        a.send(&f).unwrap();
        assert_eq!(b.recv_timeout(Duration::ZERO).unwrap(), Some(f));
    }

    #[test]
    fn emulator_started_before_the_daemon_attaches_still_answers() {
        use crate::emulator::{Emulator, EmulatorThread};
        use crate::protocol::{decode, Message, BOARDS};
        let bus = MemBus::new();
        let emu = EmulatorThread::spawn(bus.endpoint(), Emulator::bench()).unwrap();
        // Let the boards report their power-up status to an empty bus.
        std::thread::sleep(Duration::from_millis(20));
        let daemon = bus.endpoint();
        let deadline = Instant::now() + Duration::from_secs(10);
        let mut seen = [false; BOARDS];
        while !seen.iter().all(|&s| s) {
            assert!(Instant::now() < deadline, "no status from boards {seen:?} after the daemon attached");
            if let Some(f) = daemon.recv_timeout(Duration::from_millis(10)).unwrap() {
                if let Ok(Message::Status(st)) = decode(&f) {
                    seen[usize::from(st.board)] = true;
                }
            }
        }
        emu.stop().unwrap();
    }
}
