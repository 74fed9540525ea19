//! The MCAP recording format of `shared/FORMAT.md` (user documentation:
//! `docs/recording-format.md`): writer, reader, recovery, export.
//!
//! # Writing (the 1 kHz loop)
//!
//! ```no_run
//! use recording::*;
//! # fn main() -> Result<(), RecordingError> {
//! let run = synthetic::run(1.0, 1_700_000_000_000_000_000, 1); // metadata, attachments, channels
//! let mut w = RecordingWriter::create("runs/r1.mcap", &run.metadata, &run.attachments, &run.channels)?;
//! // per tick, on the loop thread: no blocking, no allocation
//! w.push(Sensors::new(0, 0.0, &[1.0e5; 17]));
//! w.push(Command { seq: 0, t: 0.0, valves: [0; 11], mode: Mode::Run, t_sent: None });
//! let summary = w.finish()?; // runs/r1.mcap.active -> runs/r1.mcap
//! # Ok(()) }
//! ```
//!
//! [`RecordingWriter::push`] moves a fixed-size message into a wait-free SPSC ring
//! (`rtrb`); the writer thread serialises it to JSON, compresses chunks with zstd
//! and writes them. A full queue drops the message, counts it, adds the count to the
//! `dropped` field of the next `/bench/health` message and emits a `warning` event
//! `logger_queue_full` (`data`: `topic`, `dropped`, `dropped_total`).
//!
//! Non-finite values are never written (JSON cannot hold them):
//! - a sensor value that is not finite: that field is omitted from that sample, and a
//!   `warning` event `sensor_fault` (`data`: `channel`, `value` = `"NaN"` /
//!   `"Infinity"` / `"-Infinity"`, `seq`) marks the start of the fault; a `note`
//!   `sensor_fault_cleared` (`channel`, `samples`, `seq`) marks its end;
//! - a required number of another topic (controller, health): the whole message is
//!   dropped (a message without a required field would not conform), an optional
//!   set point: the field is omitted; both with a `warning` `non_finite_value`
//!   (`topic`, `field`, `value`, `action`, `seq`) and a `note`
//!   `non_finite_value_cleared`.
//!
//! Tripping the bench on a sensor fault is the safety logic's decision, not the
//! logger's.
//!
//! # Crash safety
//!
//! See [`writer`](RecordingWriter) for the details: chunks hold at most one second
//! of sample time and are written as soon as they close, the file is fsynced every
//! second, a file being written is `F.mcap.active`. [`recover`] rebuilds a complete
//! file from what a crash left; [`recover_leftovers`] does it for every leftover in
//! a directory (daemon start-up); [`Recording::open_partial`] reads a cut file as is.
//!
//! # Reading (analysis)
//!
//! ```no_run
//! use recording::*;
//! # fn main() -> Result<(), RecordingError> {
//! let rec = Recording::open("runs/r1.mcap")?;
//! let x: &[f64] = rec.sensors.require("x")?;           // plain f64 column
//! for phase in rec.phases() {                          // phase_start/phase_end pairs
//!     let window = rec.sensors.in_phase(&phase);
//!     println!("{} {:?} {} samples", phase.name, phase.experiment(), window.len());
//! }
//! let both = rec.sensors.join_seq(&rec.command)?;     // align topics on seq
//! # #[cfg(feature = "polars")]
//! let df = rec.sensors.to_dataframe();                 // polars, feature "polars"
//! # Ok(()) }
//! ```
//!
//! The reader accepts any file that follows FORMAT.md, with or without summary
//! section, written by this writer or by anyone else; it checks schema names and
//! encodings, required fields, types and allowed values, and reports what is wrong
//! as a [`RecordingError`] variant naming the file, topic, field and message index.
//! It uses its own bounds-checked record parser (see `mcap_read.rs` for why), and
//! catches panics of the code it calls as a last resort ([`RecordingError::Internal`]).

#![warn(missing_docs)]

mod error;
#[cfg(feature = "polars")]
mod frame;
mod json;
mod mcap_read;
mod messages;
mod reader;
mod recover;
mod schema;
pub mod sweep;
pub mod synthetic;
mod table;
pub mod tare;
mod writer;

#[cfg(test)]
mod tests;

pub use error::RecordingError;
#[cfg(feature = "polars")]
pub use frame::{events_dataframe, export, phases_dataframe, ExportFormat};
pub use messages::{
    rfc3339_from_unix_ns, unix_ns_from_rfc3339, Attachment, Backend, ChamberMode, Command, Controller, Event,
    EventKind, Health, Message, Mode, Pumps, RunMetadata, Sensors, Setpoint, Software, Spread, TickCost, ValveEdge,
    MAX_CHANNELS, METADATA_NAME, METADATA_REQUIRED, STAGES, VALVES,
};
pub use reader::{ReadOptions, Recording, TopicInfo, Truncation};
pub use recover::{default_output as default_recover_output, recover, recover_leftovers, RecoverReport};
pub use schema::{schema_document, sensor_description, FieldKind, Topic, COST_FIELDS};
pub use table::{phases, Column, ColumnData, ColumnKind, Phase, Table, TextColumn};
pub use writer::{active_path, part_path, Observer, RecordingWriter, WriteSummary, WriterOptions, ACTIVE_SUFFIX};
