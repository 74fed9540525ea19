//! # config — the files a lab writes to describe its bench and its runs
//!
//! Every file here follows the same rules, read by one reader ([`reader`]):
//! quantities are unit strings ("15.44 cm^2", "210 bar") or bare SI numbers, an
//! unknown key is an error, and every error is one [`FileError`] naming
//! `file:line: key`.
//!
//! - [`units`]: unit strings at the file edges → SI.
//! - [`reader`]: the span-aware TOML reader every format below (and the design
//!   tool's and the validator's files) is read with.
//! - [`rigfile`]: rig files: parse, validate, convert into [`model::Rig`].
//! - [`virtual_rig`]: virtual rigs (truth rig + sensor models) for the `sim` backend.
//! - [`experiment`]: experiment files.
//! - [`rigwrite`]: editing rig files in place (the identification and design tools'
//!   `--write-rig`), checked as rig files before they are written.
//!
//! The recording format lives in its own crate, `recording`.

mod error;
pub mod experiment;
pub mod reader;
pub mod rigfile;
pub mod rigwrite;
pub mod units;
pub mod virtual_rig;

pub use error::{FileError, Location};
