//! Noise-free reference recordings made by the model itself: a closed-loop experiment
//! run by [`model::experiment::run_closed_loop`] (the model's own experiment runner,
//! not the replay code) and written with [`RecordingWriter`] in the recording format.
//!
//! Why: the validator must agree with itself. Replaying such a recording with the
//! rig it was made with must reproduce it almost exactly, and with a wrong rig it must
//! not — the tests of this crate and of its command line use these files, and a lab
//! member can make one to check a rig file or a model change without the daemon.

use crate::{ValidateError, SIGNALS};
use config::rigfile::RigFile;
use model::Channel;
use recording::{
    self as rec, Attachment, Command, Controller, RecordingWriter, RunMetadata, Sensors, Setpoint, Software,
};
use std::path::Path;

/// What to leave out or change in a generated recording (to make bad input on
/// purpose in tests).
#[derive(Debug, Clone, Default)]
pub struct Variant {
    /// Sensor channels not written.
    pub omit_channels: Vec<String>,
    /// Write no `experiment.toml` attachment.
    pub omit_experiment: bool,
}

/// Runs the position experiment `experiment_text` (an experiment file's text) on
/// `rig` with the model and writes it to `out` with noise-free sensors `x`, `p_A..p_D`,
/// `p_1..p_3`, `p_S`, `p_T`, `F_L`.
pub fn model_recording(
    out: &Path,
    rig: &RigFile,
    experiment_text: &str,
    variant: &Variant,
) -> Result<(), ValidateError> {
    let exp_path = Path::new("experiment.toml");
    let exp = config::experiment::parse(experiment_text, exp_path)
        .map_err(|e| ValidateError::input(exp_path, "experiment", e.to_string()))?;
    let pos = exp.position().ok_or_else(|| ValidateError::input(exp_path, "kind", "expected a position experiment"))?;
    let r = pos.rig(&rig.rig);
    let cfg = pos.config(&r);
    let run = model::experiment::run_closed_loop(&r, &cfg).map_err(|e| ValidateError::Replay {
        file: out.to_path_buf(),
        t: f64::NAN,
        message: e.to_string(),
    })?;
    let fail = |e: rec::RecordingError| ValidateError::Export { file: out.to_path_buf(), message: e.to_string() };
    let metadata = RunMetadata {
        operator: "validate".into(),
        started_utc: rec::rfc3339_from_unix_ns(1_700_000_000_000_000_000),
        host: "model".into(),
        software: Software {
            name: "validate".into(),
            version: env!("CARGO_PKG_VERSION").into(),
            git: "unknown".into(),
        },
        backend: rec::Backend::Sim,
        seed: None,
        experiment: exp.name.clone(),
        rig: rig.rig.name.clone(),
        extra: Default::default(),
    };
    let mut attachments = vec![Attachment::toml("rig.toml", rig.text.clone())];
    if !variant.omit_experiment {
        attachments.push(Attachment::toml("experiment.toml", experiment_text));
    }
    let channels: Vec<Channel> = SIGNALS
        .into_iter()
        .chain([Channel::Tank, Channel::LoadForce])
        .filter(|c| !variant.omit_channels.iter().any(|o| o == c.name()))
        .collect();
    let names: Vec<String> = channels.iter().map(|c| c.name().to_string()).collect();
    let mut w = RecordingWriter::create(out, &metadata, &attachments, &names).map_err(fail)?;
    let mut values = vec![0.0; channels.len()];
    for (k, s) in run.samples.iter().enumerate() {
        let (seq, t) = (k as u64, k as f64 * cfg.controller.period);
        for (v, c) in values.iter_mut().zip(&channels) {
            *v = s.state.channel(*c).expect("every channel written is a DEHA sensor");
        }
        // The load cell's sample at t_k reads the force that acted up to t_k: in
        // `run_closed_loop` that is the previous tick's load (it sets load(t_k) for
        // [t_k, t_k+1)), as on the daemon, whose scan k follows the load of tick k.
        if let Some(i) = channels.iter().position(|&c| c == Channel::LoadForce) {
            values[i] = run.samples[k.saturating_sub(1)].state.f_load;
        }
        w.push_waiting(Sensors::new(seq, t, &values));
        w.push_waiting(Command {
            seq,
            t,
            valves: s.ctrl.commands.map(u8::from),
            mode: rec::Mode::Run,
            t_sent: Some(t),
        });
        w.push_waiting(Controller { seq, t, ..(&s.ctrl).into() });
        w.push_waiting(Setpoint {
            seq,
            t,
            x_ref: Some(s.ctrl.x_ref),
            f_l_set: Some(s.state.f_load),
            ..Default::default()
        });
    }
    w.finish().map_err(fail)?;
    Ok(())
}

/// A short position experiment (6 s: 1 s hold, +50 mm step, 2.5 s hold, step back,
/// 2.5 s hold) with a 3 kN load during the first move, for tests and quick checks.
pub const SHORT_EXPERIMENT: &str = r#"
kind = "position"
name = "short-steps"
duration = "6 s"
tank_pressure = "0 bar"
[initial]
x = "50 mm"
[[reference]]
hold = { duration = "1 s" }
[[reference]]
step = { to = "100 mm" }
[[reference]]
hold = { duration = "2.5 s" }
[[reference]]
step = { to = "50 mm" }
[[reference]]
hold = { duration = "2.5 s" }
[[load]]
hold = { duration = "1 s" }
[[load]]
step = { to = "3 kN" }
[[load]]
hold = { duration = "2.5 s" }
[[load]]
step = { to = "0 kN" }
[[load]]
hold = { duration = "2.5 s" }
[controller]
K_p = 1
K_i = "0 1/s"
dT_min = "144 ms"
"#;
