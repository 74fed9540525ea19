//! Replay: the recorded inputs through the simulated bench.
//!
//! Per tick `k` (period = the recording's sample period), in the order the daemon's
//! loop uses (`daq/src/runner.rs`), so model and bench see their inputs at the same
//! ticks:
//! 1. the recorded load force and reservoir pressure of tick `k` are applied,
//! 2. the model is integrated to `t_k` (the daemon's scan `k` is the bench at `t_k`),
//! 3. closed loop: [`Controller::step`] with the recorded reference and the
//!    **simulated** position — the same controller code the daemon runs on the bench;
//!    `--mode valves`: the recorded commands of tick `k`,
//! 4. the commands are sent to the model (all valves de-energised while the bench was
//!    not in mode `"run"`, i.e. after a trip, as the daemon does) when the bench's left
//!    for the boosters: at `t_sent` where the recording has it (a late tick sent
//!    late; the virtual rig's plant, too, receives each command at its `t_sent`), so a
//!    changed command takes effect `t_sent − t` after the scan ([`Aligned::send_delay`]).
//!
//! The rig comes from `--rig`; the experiment's settings (friction override,
//! reservoir pressure, controller gains) from the recording's `experiment.toml`
//! attachment. The `virtual-rig.toml` attachment is never read (FORMAT.md).
//! Measured inputs (load cell, reservoir pressure) are conditioned by an
//! [`InputFilter`] first: their noise is not a physical input.
//! Nothing is allocated per tick: the output columns are sized before the loop.

use crate::align::{Aligned, Source};
use crate::{Mode, ValidateError, SIGNALS};
use config::experiment::PositionExperiment;
use config::rigfile::RigFile;
use model::circuits::DehaBench;
use model::controller::{Controller, ControllerOutput};
use model::energy::Energy;
use model::rig::ControllerParams;
use model::solver::{SolverError, SolverOptions, SolverStats};
use model::Channel;
use model::Rig;
use recording::Recording;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// The model as it replays one recording: the rig with the experiment's overrides and
/// the controller settings.
#[derive(Debug, Clone)]
pub struct Setup {
    /// The recording.
    pub file: PathBuf,
    /// The rig file used (`--rig`).
    pub rig_file: PathBuf,
    /// The rig with the experiment's friction override applied.
    pub rig: Rig,
    /// Controller settings: the rig's defaults with the experiment's overrides.
    pub controller: ControllerParams,
    /// Reservoir pressure when the recording has no `p_T` channel [Pa]: the
    /// experiment's, else the rig's.
    pub tank_pressure: f64,
    /// The experiment's name (`None` without a readable `experiment.toml`).
    pub experiment: Option<String>,
    /// Remarks (what was assumed).
    pub notes: Vec<String>,
}

impl Setup {
    /// Reads the experiment settings from the recording's `experiment.toml`. In
    /// closed loop an experiment file that is absent is allowed (the rig's controller
    /// defaults apply, noted) but one that does not parse is bad input; with
    /// `--mode valves` the controller is not used and a bad file is only noted.
    pub fn from_recording(rec: &Recording, rig: &RigFile, mode: Mode) -> Result<Setup, ValidateError> {
        let mut notes = Vec::new();
        let mut experiment = None;
        let mut pos: Option<PositionExperiment> = None;
        match rec.attachment("experiment.toml") {
            None => notes.push("no experiment.toml attachment: the rig's controller defaults and p_T apply".into()),
            Some(a) => {
                let name = PathBuf::from(format!("{}#experiment.toml", rec.path.display()));
                let parsed = std::str::from_utf8(&a.data)
                    .map_err(|e| format!("not UTF-8 text: {e}"))
                    .and_then(|text| config::experiment::parse(text, &name).map_err(|e| e.to_string()));
                match parsed {
                    Ok(exp) => {
                        experiment = Some(exp.name.clone());
                        pos = exp.position().cloned();
                    }
                    Err(msg) if mode == Mode::ClosedLoop => {
                        return Err(ValidateError::input(
                            &rec.path,
                            "attachment experiment.toml",
                            format!("{msg}; closed-loop replay needs the experiment's controller settings"),
                        ))
                    }
                    Err(msg) => notes.push(format!("experiment.toml not used ({msg}); the rig's settings apply")),
                }
            }
        }
        let (rig_model, controller, tank) = match &pos {
            Some(p) => {
                let r = p.rig(&rig.rig);
                let cfg = p.config(&r);
                let tank = cfg.tank_pressure.unwrap_or(r.tank_pressure);
                (r, cfg.controller, tank)
            }
            None => (rig.rig.clone(), rig.rig.controller.clone(), rig.rig.tank_pressure),
        };
        Ok(Setup {
            file: rec.path.clone(),
            rig_file: rig.path.clone(),
            rig: rig_model,
            controller,
            tank_pressure: tank,
            experiment,
            notes,
        })
    }

    /// A setup for tests and tools that build the model run themselves.
    pub fn new(file: &Path, rig: Rig, controller: ControllerParams) -> Setup {
        Setup {
            file: file.to_path_buf(),
            rig_file: PathBuf::new(),
            tank_pressure: rig.tank_pressure,
            rig,
            controller,
            experiment: None,
            notes: Vec::new(),
        }
    }
}

/// The simulated run, on the same tick grid as the [`Aligned`] recording.
#[derive(Debug, Clone)]
pub struct Simulated {
    /// Model time of each tick (`k·dt`) [s].
    pub t: Vec<f64>,
    /// Simulated signals, in [`SIGNALS`] order (all nine).
    pub signals: Vec<(&'static str, Vec<f64>)>,
    /// Load force applied per tick [N].
    pub f_load: Vec<f64>,
    /// Where the load came from (`None`: no load recorded, 0 N applied).
    pub load_source: Option<Source>,
    /// Reservoir pressure applied per tick [Pa].
    pub p_tank: Vec<f64>,
    /// Valve commands sent to the model per tick.
    pub commands: Vec<[bool; 11]>,
    /// The controller's decisions per tick (closed loop only).
    pub controller: Option<Vec<ControllerOutput>>,
    /// Energy over the run (MODEL.md §5), from the model's quadratures.
    pub energy: Energy,
    /// Solver work.
    pub stats: SolverStats,
    /// Wall time of the replay.
    pub wall: Duration,
    /// Remarks (inputs that fell back).
    pub notes: Vec<String>,
}

impl Simulated {
    /// The simulated signal `name`.
    pub fn signal(&self, name: &str) -> Option<&[f64]> {
        self.signals.iter().find(|(n, _)| *n == name).map(|(_, v)| v.as_slice())
    }
}

/// Conditioning of a measured input before it drives the model: a first-order
/// low-pass (time constant `tau`) followed by a dead band (the applied value moves
/// only when the filtered measurement has moved by more than `deadband`); a sample
/// that differs from the applied value by more than `jump` is a real step (a load
/// step is ≥ 1 kN, far above the noise) and is applied at once, unfiltered.
///
/// Why: a load cell and a reservoir transmitter carry white noise and mains and
/// inverter interference that are not forces or pressures acting on the rod or the
/// oil. Fed raw, every tick changes the model's boundary a little, and the stiff
/// integrator (LuGre bristles, check valves near cracking) restarts with tiny steps
/// at each change: a 70 s replay took minutes instead of seconds. The physical load
/// and reservoir pressure change slowly compared with `tau`, and a dead band of a
/// few noise standard deviations keeps the input piecewise constant between real
/// changes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputFilter {
    /// Low-pass time constant [s].
    pub tau: f64,
    /// Dead band [SI unit of the input].
    pub deadband: f64,
    /// Change taken at once as a real step [SI unit of the input].
    pub jump: f64,
}

impl InputFilter {
    /// For the load force: 10 ms, 50 N, steps above 500 N.
    pub const LOAD: InputFilter = InputFilter { tau: 0.01, deadband: 50.0, jump: 500.0 };
    /// For the reservoir pressure: 50 ms, 0.2 bar, steps above 2 bar.
    pub const TANK: InputFilter = InputFilter { tau: 0.05, deadband: 0.2e5, jump: 2e5 };

    /// The conditioned series (same length), sampled every `dt`.
    pub fn apply(&self, v: &[f64], dt: f64) -> Vec<f64> {
        let a = if self.tau > 0.0 { (-dt / self.tau).exp() } else { 0.0 };
        let mut out = Vec::with_capacity(v.len());
        let Some(&first) = v.first() else { return out };
        let (mut lp, mut held) = (first, first);
        for &x in v {
            if (x - held).abs() > self.jump {
                lp = x;
                held = x;
            } else {
                lp = x + a * (lp - x);
                if (lp - held).abs() > self.deadband {
                    held = lp;
                }
            }
            out.push(held);
        }
        out
    }
}

/// Replays a recording (see the module documentation for the tick order).
/// `progress(done, total)` is called every 1000 ticks.
pub fn replay(
    setup: &Setup,
    data: &Aligned,
    mode: Mode,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Simulated, ValidateError> {
    let start = Instant::now();
    let n = data.len();
    let dt = data.dt;
    let mut notes = Vec::new();
    let period = setup.controller.period;
    if mode == Mode::ClosedLoop && (dt / period - 1.0).abs() > 1e-3 {
        return Err(ValidateError::input(
            &data.file,
            "/bench/sensors.t",
            format!(
                "sample period {:.6} s, but the controller period of {} is {:.6} s; the replay ticks the \
                 controller once per recorded sample",
                dt,
                setup.rig_file.display(),
                period
            ),
        ));
    }
    let (f_load, load_source) = match &data.f_load {
        Some((v, Source::Sensor)) => (InputFilter::LOAD.apply(v, dt), Some(Source::Sensor)),
        Some((v, s)) => (v.clone(), Some(*s)),
        None => {
            notes.push("load: neither F_L nor F_L_set recorded; 0 N applied".into());
            (vec![0.0; n], None)
        }
    };
    let p_tank = match &data.p_tank {
        Some(v) => InputFilter::TANK.apply(v, dt),
        None => {
            notes.push(format!(
                "p_T: not recorded; {:.2} bar from the experiment or rig applied",
                setup.tank_pressure / 1e5
            ));
            vec![setup.tank_pressure; n]
        }
    };
    let x0 =
        data.signal(Channel::Position.name()).and_then(|x| x.iter().copied().find(|v| v.is_finite())).unwrap_or(0.0);
    let mut rig = setup.rig.clone();
    rig.tank_pressure = p_tank[0];
    let mut bench = DehaBench::new(&rig, x0, f_load[0], SolverOptions::default());

    let mut ctrl = match mode {
        Mode::ClosedLoop => Some(Controller::new(&rig, &setup.controller)),
        Mode::Valves => None,
    };
    let x_ref = data.x_ref.as_deref();
    let recorded = data.commands.as_deref();
    let mut signals: Vec<(&'static str, Vec<f64>)> =
        SIGNALS.iter().map(|s| (s.name(), Vec::with_capacity(n))).collect();
    let mut commands = Vec::with_capacity(n);
    let mut outputs = ctrl.as_ref().map(|_| Vec::with_capacity(n));
    let fail = |e: SolverError, t: f64| ValidateError::Replay { file: data.file.clone(), t, message: e.to_string() };

    for k in 0..n {
        let t = k as f64 * dt;
        bench.set_load(f_load[k]);
        bench.set_tank_pressure(p_tank[k]);
        if k > 0 {
            bench.advance(t).map_err(|e| fail(e, t))?;
        }
        let s = bench.state();
        for (i, (_, col)) in signals.iter_mut().enumerate() {
            col.push(s.channel(SIGNALS[i]).expect("SIGNALS are DEHA sensors"));
        }
        let mut cmd = match (&mut ctrl, x_ref, recorded) {
            (Some(c), Some(r), _) => {
                let out = c.step(t, r[k], s.x);
                if let Some(o) = outputs.as_mut() {
                    o.push(out);
                }
                out.commands
            }
            (None, _, Some(rc)) => rc[k],
            // align() guarantees the input the mode needs.
            _ => [false; 11],
        };
        if !data.run[k] {
            cmd = [false; 11];
        }
        // Only a change needs the solver stopped where the command left.
        let delay = data.send_delay[k];
        if k > 0 && delay > 0.0 && commands.last() != Some(&cmd) {
            bench.advance(t + delay).map_err(|e| fail(e, t + delay))?;
        }
        bench.command(&cmd);
        commands.push(cmd);
        if k % 1000 == 999 {
            progress(k + 1, n);
        }
    }
    progress(n, n);
    Ok(Simulated {
        t: (0..n).map(|k| k as f64 * dt).collect(),
        signals,
        f_load,
        load_source,
        p_tank,
        commands,
        controller: outputs,
        energy: bench.energy(),
        stats: bench.integ.stats,
        wall: start.elapsed(),
        notes,
    })
}

#[cfg(test)]
mod tests {
    use crate::simulate::{model_recording, Variant, SHORT_EXPERIMENT};
    use crate::thresholds::Thresholds;
    use crate::{validate_file, Mode, Options};
    use config::rigfile::RigFile;
    use std::path::{Path, PathBuf};
    use std::sync::OnceLock;

    fn rig() -> RigFile {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        config::rigfile::load(&root.join("rigs/ufsc-deha.toml")).unwrap()
    }

    /// A noise-free recording of the short experiment, made by the model's own
    /// experiment runner with the documented rig (once per test binary).
    fn recording() -> &'static Path {
        static REC: OnceLock<(tempfile::TempDir, PathBuf)> = OnceLock::new();
        &REC.get_or_init(|| {
            let dir = tempfile::tempdir().unwrap();
            let p = dir.path().join("model.mcap");
            model_recording(&p, &rig(), SHORT_EXPERIMENT, &Variant::default()).unwrap();
            (dir, p)
        })
        .1
    }

    fn wrong_displacement(factor: f64) -> RigFile {
        let mut r = rig();
        for p in &mut r.rig.pump.pumps {
            p.displacement *= factor;
        }
        r
    }

    fn run(rig: &RigFile, mode: Mode) -> crate::metrics::FileResult {
        let opts = Options { mode, thresholds: Thresholds::default() };
        validate_file(recording(), rig, &opts, &mut |_, _| {}).unwrap().result
    }

    fn fit(r: &crate::metrics::FileResult, s: &str) -> f64 {
        r.signals.get(s).and_then(|m| m.fit).unwrap_or(f64::NAN)
    }

    #[test]
    fn closed_loop_replay_with_the_recording_rig_agrees_and_a_wrong_rig_scores_clearly_worse() {
        let good = run(&rig(), Mode::ClosedLoop);
        let bad = run(&wrong_displacement(1.3), Mode::ClosedLoop);
        for s in ["x", "p_A", "p_B", "p_C", "p_D", "p_S"] {
            eprintln!(
                "{s}: fit {:.3} % with the recording's rig, {:.3} % with pump displacement ×1.3",
                fit(&good, s),
                fit(&bad, s)
            );
        }
        let x = good.signals.get("x").unwrap();
        assert!(fit(&good, "x") > 99.0, "x fit {:.3}", fit(&good, "x"));
        assert!(x.rmse < 1e-5, "x rmse {}", x.rmse);
        for s in ["p_A", "p_B", "p_C", "p_D", "p_S"] {
            assert!(fit(&good, s) > 99.0, "{s} fit {:.3}", fit(&good, s));
        }
        assert!(good.command_match.unwrap() > 0.99, "{:?}", good.command_match);
        // The wrong rig moves 30 % faster: the position and pressures must say so.
        assert!(fit(&bad, "x") < fit(&good, "x") - 1.0, "x fit {:.3} vs {:.3}", fit(&bad, "x"), fit(&good, "x"));
        assert!(bad.signals.get("x").unwrap().rmse > 10.0 * x.rmse);
        assert!(fit(&bad, "p_S") < 95.0, "p_S fit {:.3}", fit(&bad, "p_S"));
        // Steps: the generating rig reproduces the recorded step figures.
        assert_eq!(good.steps.len(), 2);
        for st in &good.steps {
            let (m, b) = (st.model, st.bench);
            assert!((m.start_delay.unwrap() - b.start_delay.unwrap()).abs() <= 2e-3, "{st:?}");
            assert!((m.settling_time.unwrap() - b.settling_time.unwrap()).abs() <= 0.01, "{st:?}");
        }
        let (em, eb) = (good.energy.model, good.energy.bench.unwrap());
        assert!((em.e_in - eb.e_in).abs() < 0.02 * eb.e_in, "{em:?} {eb:?}");
        assert!((em.e_out - eb.e_out).abs() < 0.02 * eb.e_out.abs().max(1.0), "{em:?} {eb:?}");
    }

    /// The recording's commands marked as sent 0.6 ms after their ticks (`t_sent`):
    /// the replay then applies each change 0.6 ms later, so its position is the
    /// on-time replay's shifted by 0.6 ms (time invariance; the load, applied at the
    /// ticks in both, is the only input not shifted).
    #[test]
    fn a_command_sent_late_takes_effect_late_in_the_replay() {
        let rec = recording::Recording::open(recording()).unwrap();
        let opts = Options { mode: Mode::Valves, thresholds: Thresholds::default() };
        let on_time = crate::validate_recording(&rec, &rig(), &opts, &mut |_, _| {}).unwrap();
        let delay = 0.6e-3;
        let mut late = rec.clone();
        let t: Vec<f64> = late.command.t().to_vec();
        for (s, t) in late.command.f64_mut("t_sent").expect("t_sent recorded").iter_mut().zip(&t) {
            *s = t + delay;
        }
        let late = crate::validate_recording(&late, &rig(), &opts, &mut |_, _| {}).unwrap();
        assert!(late.aligned.send_delay.iter().all(|&d| (d - delay).abs() < 1e-12));
        let x = |v: &crate::FileValidation| v.sim.signals.iter().find(|(n, _)| *n == "x").unwrap().1.clone();
        let (a, b) = (x(&on_time), x(&late));
        let dt = on_time.aligned.dt;
        // a at t_k − delay, by linear interpolation.
        let shifted: Vec<f64> = (1..a.len()).map(|k| a[k] - (a[k] - a[k - 1]) * delay / dt).collect();
        let rms = |d: &mut dyn Iterator<Item = f64>| {
            let (s, n) = d.fold((0.0, 0usize), |(s, n), e| (s + e * e, n + 1));
            (s / n as f64).sqrt()
        };
        let moved = rms(&mut (1..a.len()).map(|k| b[k] - a[k]));
        let off = rms(&mut (1..a.len()).map(|k| b[k] - shifted[k - 1]));
        eprintln!(
            "late commands: x moved {moved:.3e} m RMS from the on-time replay, {off:.3e} m from it shifted 0.6 ms"
        );
        assert!(moved > 1e-6, "the delay changes the replay: {moved}");
        assert!(off < 0.2 * moved, "the replay is the on-time one 0.6 ms later: {off} against {moved}");
    }

    #[test]
    fn valves_replay_reproduces_the_position_within_0_1_mm_rms_and_a_wrong_rig_does_not() {
        let good = run(&rig(), Mode::Valves);
        let bad = run(&wrong_displacement(1.3), Mode::Valves);
        let (g, b) = (good.signals.get("x").unwrap().rmse, bad.signals.get("x").unwrap().rmse);
        eprintln!("valves mode: x RMSE {g:.3e} m with the recording's rig, {b:.3e} m with displacement ×1.3");
        assert!(g < 1e-4, "{g}");
        assert!(b > 1e-3, "{b}");
        assert_eq!(good.command_match, Some(1.0));
    }
}

#[cfg(test)]
mod filter_tests {
    use super::InputFilter;

    #[test]
    fn filter_holds_through_noise_and_follows_a_real_step() {
        // ±10 N alternating noise around 0, then a 3 kN step at tick 100.
        let v: Vec<f64> =
            (0..300).map(|k| if k >= 100 { 3000.0 } else { 0.0 } + if k % 2 == 0 { 10.0 } else { -10.0 }).collect();
        let f = InputFilter::LOAD.apply(&v, 1e-3);
        assert!(f[..100].iter().all(|&x| x == f[0]), "noise moved the held value");
        // The step is far above the noise: applied at once.
        assert_eq!(f[100], 3000.0 + 10.0);
        assert!(f[100..].iter().all(|&x| x == f[100]), "noise after the step moved the held value");
        // A slow drift of 200 N over 100 ms is followed within the dead band.
        let d: Vec<f64> = (0..200).map(|k| 2.0 * k.min(100) as f64).collect();
        let g = InputFilter::LOAD.apply(&d, 1e-3);
        assert!((g[199] - 200.0).abs() <= 50.0, "{}", g[199]);
        assert!(g[199] > 100.0, "{}", g[199]);
    }
}
