//! Export: the simulated run written in the recording format (FORMAT.md), so any tool
//! that opens bench recordings (Foxglove, Python's `mcap`, `daq export`) can overlay
//! model and bench.
//!
//! The file has the recording's tick grid (`seq` and `t` of the bench), the simulated
//! sensors (the nine compared signals plus the `p_T` and `F_L` inputs that drove the
//! model), the commands the model received, the controller's decisions (closed loop)
//! and the set points. Metadata: the recording's, with `software` = validate and
//! `validate_source`, `validate_mode`, `validate_rig` added; attachments: the
//! `--rig` file as `rig.toml` and the recording's `experiment.toml`.

use crate::align::Aligned;
use crate::replay::Simulated;
use crate::{Mode, ValidateError, SIGNALS};
use model::Channel;
use recording::{
    self as rec, Attachment, Command, Controller, RecordingWriter, RunMetadata, Sensors, Setpoint, Software,
};
use std::path::Path;

/// What the export needs besides the signals.
pub struct ExportContext<'a> {
    /// The recording's metadata.
    pub metadata: &'a RunMetadata,
    /// The recording's `experiment.toml`, if any.
    pub experiment: Option<&'a Attachment>,
    /// The `--rig` file's text.
    pub rig_text: &'a str,
    /// The `--rig` file's path (for the metadata).
    pub rig_path: &'a Path,
    /// The replay mode.
    pub mode: Mode,
}

/// Writes the simulated run to `out`.
pub fn write(out: &Path, data: &Aligned, sim: &Simulated, ctx: &ExportContext<'_>) -> Result<(), ValidateError> {
    let fail = |e: rec::RecordingError| ValidateError::Export { file: out.to_path_buf(), message: e.to_string() };
    let mut metadata = ctx.metadata.clone();
    metadata.software =
        Software { name: "validate".into(), version: env!("CARGO_PKG_VERSION").into(), git: "unknown".into() };
    metadata.extra.insert("validate_source".into(), data.file.display().to_string());
    metadata.extra.insert("validate_mode".into(), ctx.mode.as_str().into());
    metadata.extra.insert("validate_rig".into(), ctx.rig_path.display().to_string());
    let mut attachments = vec![Attachment::toml("rig.toml", ctx.rig_text)];
    if let Some(e) = ctx.experiment {
        attachments.push(e.clone());
    }
    let channels: Vec<String> =
        SIGNALS.iter().chain(&[Channel::Tank, Channel::LoadForce]).map(|c| c.name().to_string()).collect();
    let mut w = RecordingWriter::create(out, &metadata, &attachments, &channels).map_err(fail)?;
    let mut values = vec![0.0; channels.len()];
    for k in 0..data.len() {
        let seq = data.seq0 + k as u64;
        let t = data.t[k];
        for (v, (_, col)) in values.iter_mut().zip(&sim.signals) {
            *v = col[k];
        }
        values[SIGNALS.len()] = sim.p_tank[k];
        values[SIGNALS.len() + 1] = sim.f_load[k];
        w.push_waiting(Sensors::new(seq, t, &values));
        let mode = if data.run[k] { rec::Mode::Run } else { rec::Mode::Safe };
        w.push_waiting(Command {
            seq,
            t,
            valves: sim.commands[k].map(u8::from),
            mode,
            t_sent: Some(t + data.send_delay[k]),
        });
        if let Some(outs) = &sim.controller {
            let o = &outs[k];
            w.push_waiting(Controller { seq, t, ..o.into() });
        }
        let x_ref = data.x_ref.as_ref().map(|r| r[k]);
        w.push_waiting(Setpoint { seq, t, x_ref, f_l_set: Some(sim.f_load[k]), ..Default::default() });
    }
    w.finish().map_err(fail)?;
    Ok(())
}
