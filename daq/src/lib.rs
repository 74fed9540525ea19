//! `daq` library: the layers of the DEHA bench daemon that the `daq` binary drives.
//!
//! - [`backend`]: the hardware boundary. A [`backend::Backend`] delivers one scan of
//!   raw electrical values per 1 ms tick and takes one valve command; the layers above
//!   (calibration, controller, safety, logger) never know whether the bench is real.
//!   [`backend::sim::SimBackend`] implements it with the model running a virtual rig
//!   ([`config::virtual_rig`]), including fault hooks for the safety tests.

//! - [`program`]: what each experiment kind does per tick (controller, open-loop
//!   velocity test, identification sequences with their phase windows).
//! - [`runner`]: the 1 kHz loop: scan → calibration → safety → program → interlock →
//!   command → log.
//! - [`session`]: one run from a plain [`session::RunSpec`] (rig, experiment, backend,
//!   recording) to a closed recording: what `daq run`, `daq serve` and the benchmark
//!   start runs with.
//! - [`live`]: the live view (`--live`): the recording's topics over the Foxglove
//!   WebSocket protocol, read-only, never in the loop's way.

pub mod backend;
pub mod live;
pub mod program;
pub mod realtime;
pub mod runner;
pub mod session;
pub mod tick_cost;
