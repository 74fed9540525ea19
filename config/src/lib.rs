//! # config — the files a lab writes to describe its bench and its runs
//!
//! Every file here follows the same rules, read by one reader ([`rigfile::reader`]):
//! quantities are unit strings ("15.44 cm^2", "210 bar") or bare SI numbers, an
//! unknown key is an error, and every error names `file:line: key`.
//!
//! - [`units`]: unit strings at the file edges → SI.
//! - [`rigfile`]: rig files: parse, validate, convert into [`model::Rig`].
//! - [`virtual_rig`]: virtual rigs (truth rig + sensor models) for the `sim` backend.
//! - [`experiment`]: experiment files; [`file_error`]: their file:line:key errors.
//!
//! The recording format lives in its own crate, `recording`.

pub mod experiment;
pub mod file_error;
pub mod rigfile;
pub mod units;
pub mod virtual_rig;
