//! CAN protocol of the DEHA valve booster boards, and an emulator of a board.
//!
//! The eleven on/off valves of the bench are driven by booster boards on a CAN bus
//! (peak-and-hold drivers for the LCU valves, MODEL.md §6). This crate is the one place
//! that knows the wire format, so the daemon's client and the board emulator cannot
//! drift apart; `booster/PROTOCOL.md` documents it for the board firmware.
//!
//! - [`protocol`]: frame identifiers and layouts, encode/decode, the end-to-end CRC and
//!   the bus-load arithmetic; the EDGE and CLOCK frames that stamp output changes and
//!   command receipts in board time, so the master can map the boards' clocks onto
//!   its own and time valve switching without the bus and scheduling delays;
//! - [`emulator`]: a board's side of the protocol (state machine, peak-and-hold timing,
//!   watchdog, fault injection, a board clock with settable offset and drift), driven
//!   by explicit time so tests are deterministic, plus a thread that serves it on a bus
//!   in real time;
//! - [`bus`]: the [`bus::CanBus`] interface with its implementations: a SocketCAN
//!   socket (a kernel interface, or one end of a Unix `SOCK_SEQPACKET` pair carrying
//!   real `can_frame` datagrams through the `socketcan` crate) and an in-process bus.
//!
//! Nothing here panics on bad input: a malformed frame decodes to an error.

pub mod bus;
pub mod crc;
pub mod emulator;
pub mod protocol;

pub use bus::{BusError, CanBus, Frame};
