//! # bench — the shared vocabulary of the DEHA bench
//!
//! - [`units`]: unit strings at the file edges ("15.44 cm^2", "210 bar") → SI.
//! - [`rigfile`]: rig files: parse, validate, convert into [`model::Rig`].
//! - [`recording`]: the MCAP recording format of `shared/FORMAT.md`.
//! - [`virtual_rig`]: virtual rigs (truth rig + sensor models) for the `sim` backend.
//! - [`experiment`]: experiment files; [`file_error`]: their file:line:key errors.

pub mod experiment;
pub mod file_error;
#[cfg(feature = "plot")]
pub mod plot_axis;
#[cfg(feature = "plot")]
pub mod plot_font;
pub mod recording;
pub mod rigfile;
pub mod units;
pub mod virtual_rig;
