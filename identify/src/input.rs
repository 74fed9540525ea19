//! Reading an identification run: the recording, the rig constants it needs (from
//! `--rig`, else the recording's `rig.toml` attachment — never `virtual-rig.toml`,
//! which holds the truth a virtual run was simulated with), the transmitter zero
//! offsets measured in its tare phase and removed ([`crate::tare`]), and the
//! measurement windows of one experiment with the channels they need, checked for
//! finiteness.

use crate::error::{IdentifyError, Result};
use crate::tare::TareReport;
use config::rigfile::RigFile;
use recording::{Phase, Recording, Table};
use std::path::{Path, PathBuf};

/// A recording together with the rig file that supplies areas, geometry and fluid.
#[derive(Debug)]
pub struct Dataset {
    /// The recording, its sensor channels corrected by the tare's zero offsets
    /// ([`Dataset::tare`]).
    pub rec: Recording,
    /// The rig file used for constants.
    pub rig: RigFile,
    /// Where the rig came from (`--rig` path or `<recording>#rig.toml`), for reports.
    pub rig_source: String,
    /// The zero offsets the tare phase measured, and which were removed from `rec`
    /// (empty, with [`TareReport::phase`] `None`, for a recording without one).
    pub tare: TareReport,
}

impl Dataset {
    /// Opens `path`, resolves the rig and removes the zero offsets the tare phase
    /// measures ([`crate::tare`]): every tool fits on corrected channels. `rig` wins
    /// over the `rig.toml` attachment, because a user who names a rig file means it
    /// (e.g. a corrected one).
    pub fn open(path: &Path, rig: Option<&Path>) -> Result<Dataset> {
        Self::open_with(path, rig, true)
    }

    /// [`Dataset::open`], removing the measured offsets only if `remove_offsets`
    /// (they are measured and reported either way): for comparing a fit with and
    /// without the correction.
    pub fn open_with(path: &Path, rig: Option<&Path>, remove_offsets: bool) -> Result<Dataset> {
        let mut rec = Recording::open(path)?;
        let (rig, rig_source) = match rig {
            Some(r) => (config::rigfile::load(r)?, r.display().to_string()),
            None => {
                let att = rec.attachment("rig.toml").ok_or_else(|| {
                    IdentifyError::input(
                        path,
                        "attachment rig.toml",
                        "the recording has no rig.toml attachment, so the rig constants (areas, geometry, fluid) \
                         are unknown: pass --rig R.toml",
                    )
                })?;
                let text = String::from_utf8_lossy(&att.data).into_owned();
                let name = PathBuf::from(format!("{}#rig.toml", path.display()));
                (config::rigfile::parse(&text, &name)?, name.display().to_string())
            }
        };
        let mut tare = TareReport::measure(&rec, &rig)?;
        if remove_offsets {
            tare.apply(&mut rec);
            tare.measure_span(&rec)?;
            tare.apply_span(&mut rec);
        }
        Ok(Dataset { rec, rig, rig_source, tare })
    }

    /// The file name of the recording (for messages).
    pub fn file(&self) -> &Path {
        &self.rec.path
    }

    /// Phases whose `data.experiment` is `experiment`, in time order. An error when
    /// there are none, naming what the file does contain, so a position run given to
    /// `identify friction` says so rather than fitting nothing.
    pub fn phases(&self, experiment: &str) -> Result<Vec<Phase>> {
        let all = self.rec.phases();
        let mine: Vec<Phase> = all.iter().filter(|p| p.experiment() == Some(experiment)).cloned().collect();
        if mine.is_empty() {
            let mut kinds: Vec<String> =
                all.iter().map(|p| p.experiment().unwrap_or("(no experiment)").to_string()).collect();
            kinds.sort();
            kinds.dedup();
            let found = if all.is_empty() {
                "the file has no phase_start/phase_end events at all".to_string()
            } else {
                format!("it has {} phases of: {}", all.len(), kinds.join(", "))
            };
            return Err(IdentifyError::input(
                self.file(),
                "/bench/events phase_start.data.experiment",
                format!(
                    "no measurement window of experiment \"{experiment}\" ({found}; experiment of the run: \"{}\")",
                    self.rec.metadata.experiment
                ),
            ));
        }
        Ok(mine)
    }
}

/// The samples of one window: time and the requested channels, rows with a missing
/// (non-finite) value in any of them removed.
#[derive(Debug, Clone)]
pub struct Window {
    /// Phase name.
    pub name: String,
    /// Sample times [s].
    pub t: Vec<f64>,
    /// One vector per requested channel, same length as `t`.
    pub cols: Vec<Vec<f64>>,
    /// Rows dropped because a value was missing (sensor fault).
    pub dropped: usize,
}

/// Fewest finite samples a window must have ([`window`]; [`crate::stats::steady_part`]
/// asks as many of its steady part).
pub const MIN_SAMPLES: usize = 20;

/// Extracts `channels` of `table` inside `phase`. Errors name the file, the channel
/// and the window; a window with fewer than [`MIN_SAMPLES`] finite samples is an
/// error too (a fit on three samples is nonsense reported as success).
pub fn window(table: &Table, phase: &Phase, channels: &[&str]) -> Result<Window> {
    let w = table.in_phase(phase);
    let mut cols = Vec::with_capacity(channels.len());
    for c in channels {
        table.require(c)?;
        cols.push(w.f64(c).map(<[f64]>::to_vec).unwrap_or_else(|| vec![f64::NAN; w.len()]));
    }
    let n = w.len();
    let keep: Vec<usize> = (0..n).filter(|&i| w.t()[i].is_finite() && cols.iter().all(|c| c[i].is_finite())).collect();
    let dropped = n - keep.len();
    if keep.len() < MIN_SAMPLES {
        return Err(IdentifyError::input(
            table.file(),
            format!("window {}", label(phase)),
            format!(
                "{} usable samples of {} in t = {:.3}..{} s (need at least {MIN_SAMPLES}; {dropped} rows lack one of {})",
                keep.len(),
                n,
                phase.t_start,
                phase.t_end.map(|e| format!("{e:.3}")).unwrap_or_else(|| "end".into()),
                channels.join(", ")
            ),
        ));
    }
    let t = keep.iter().map(|&i| w.t()[i]).collect();
    let cols = cols.into_iter().map(|c| keep.iter().map(|&i| c[i]).collect()).collect();
    Ok(Window { name: phase.name.clone(), t, cols, dropped })
}

/// How a window is named in messages: its phase name and start time (the daemon
/// gives every window of one experiment the same name).
pub fn label(phase: &Phase) -> String {
    format!("\"{}\" at t = {:.3} s", phase.name, phase.t_start)
}

/// The valve a window measures (its `data.valve`), or an error naming the window.
pub fn phase_valve(file: &Path, phase: &Phase) -> Result<model::rig::Valve> {
    let name = phase.str("valve").unwrap_or("");
    model::rig::Valve::from_name(name).ok_or_else(|| {
        IdentifyError::input(
            file,
            format!("window {} data.valve", label(phase)),
            format!("\"{name}\" is not a valve name (V_PA..V_RD, 1V1..1V3)"),
        )
    })
}
