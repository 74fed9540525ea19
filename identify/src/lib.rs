//! Identification of the DEHA bench's component parameters from identification
//! recordings (issue 5; methods MODEL.md §2, §6, §7; layout FORMAT.md).
//!
//! One module per experiment — [`friction`], [`flow`] (valve flow coefficient),
//! [`leakage`] (pump leakage), [`timing`] (valve response times) — each reading the
//! measurement windows its `phase_start` events announce, reducing each to steady
//! levels or edge times ([`stats`]), fitting ([`fit`]) and reporting, plotting
//! ([`plot`]) and writing back into a rig file ([`config::rigwrite`]). Before any of
//! them, [`input::Dataset::open`] measures the transmitters' zero offsets in the
//! recording's tare phase and removes them ([`tare`]); the `identify` binary prints
//! them with every report (a `"tare"` object in `--json`). The tools rely only
//! on what FORMAT.md guarantees (topics, fields, phase events and their `data`),
//! never on window lengths, order or settle times of this project's sequences: the
//! transient at the start of each window is found from the data. Rig constants
//! (areas, valve geometry, fluid) come from `--rig`, else from the recording's
//! `rig.toml` attachment; `virtual-rig.toml` is never read.
//!
//! # Usage
//!
//! ```text
//! identify friction         F.mcap [--rig R.toml] [--json] [--plot OUT.png] [--write-rig R.toml]
//!                                  [--free-alpha] [--sigma0 N/m] [--sigma1 N*s/m]
//! identify flow-coefficient F.mcap [--rig R.toml] [--json] [--plot OUT.png] [--write-rig R.toml]
//! identify pump-leakage     F.mcap [--rig R.toml] [--json] [--plot OUT.png] [--write-rig R.toml] [--table]
//! identify valve-timing     F.mcap [--rig R.toml] [--json] [--plot OUT.png] [--write-rig R.toml]
//! ```
//!
//! `--json` prints exactly one JSON object (SI units) on stdout; the human report,
//! warnings and progress go to stderr. Exit codes: 0 ok, 1 fit failed, 2 bad input
//! (the message names the file and the field or window).
//!
//! ```no_run
//! use identify::{friction, input::Dataset};
//! # fn main() -> identify::error::Result<()> {
//! let ds = Dataset::open("runs/friction.mcap".as_ref(), None)?;
//! let r = friction::identify(&ds, &friction::Options::default())?;
//! if let Some(p) = &r.positive {
//!     println!("F_S = {:.1} ± {:.1} N", p.f_s, p.stderr[0]);
//! }
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

pub mod error;
pub mod fit;
pub mod flow;
pub mod friction;
pub mod friction_dynamic;
pub mod friction_presliding;
pub mod input;
pub mod leakage;
pub mod plot;
pub mod stats;
pub mod tare;
pub mod timing;
pub mod timing_match;

use config::rigwrite::Change;
use std::path::Path;

/// A write-back's progress: `(items done, items in all, item under way)`.
pub type Progress<'a> = dyn FnMut(usize, usize, &str) + 'a;

/// What every identification tool's report offers its callers (the `identify`
/// binary, tests, other programs): the same four things whatever was identified, so a
/// front end handles the four tools alike.
pub trait Report {
    /// The `--json` object (SI units).
    fn to_json(&self) -> serde_json::Value;
    /// The human report (with warnings).
    fn text(&self) -> String;
    /// A PNG of the data, the fit and the residuals.
    fn plot(&self, path: &Path) -> error::Result<()>;
    /// Writes the identified values into the rig file `path` (comments and layout
    /// kept), calling `progress` as it goes; returns what changed.
    fn write_rig_reporting(&self, path: &Path, progress: &mut Progress<'_>) -> error::Result<Vec<Change>>;
    /// [`Report::write_rig_reporting`] without progress.
    fn write_rig(&self, path: &Path) -> error::Result<Vec<Change>> {
        self.write_rig_reporting(path, &mut |_, _, _| {})
    }
}
