//! `daq simulate`: run one reference experiment of MODEL.md §7 on the simulated bench
//! built from a rig file (model only: no backend, no recording) and report its step
//! response, hold errors, energy and solver work.
//!
//! The human summary goes to stderr; `--json` also prints one JSON object on stdout,
//! every figure in SI units:
//!
//! ```text
//! {"experiment": "position-noload", "rig": "ufsc-deha",
//!  "simulated_time": 70.0, "wall_time": 1.9, "realtime_factor": 36.8,
//!  "steps": [{"t", "from", "to", "start_delay", "settling_time", "overshoot", "final_value"}, …],
//!  "holds": [{"start", "end", "reference", "steady_state_error"}, …],
//!  "energy": {"input", "output", "dissipated", "efficiency"},
//!  "max_line_pressure": 3.2e6, "selection_changes": 120,
//!  "solver": {"steps", "rejected", "rhs_evals", "jacobians", "stop_contacts"}}
//! ```
//!
//! Times in s, positions in m, energies in J, pressure in Pa; `realtime_factor` is
//! simulated time over wall time (above 1 = faster than real time). A step that never
//! started or never settled has `null` there.

use crate::Failure;
use clap::{Args, ValueEnum};
use model::experiment::{self, ClosedLoopConfig, ClosedLoopRun, HoldMetrics, StepMetrics};
use model::Rig;
use serde_json::json;
use std::io::IsTerminal;
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `daq simulate`.
#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// The rig file (TOML).
    #[arg(long)]
    pub rig: PathBuf,
    /// Which reference experiment of MODEL.md §7 to run (70 s each).
    #[arg(long, value_enum, default_value_t = Experiment::PositionNoload)]
    pub experiment: Experiment,
    /// Also print one JSON object (SI units) on stdout.
    #[arg(long)]
    pub json: bool,
}

/// The reference experiments `daq simulate` knows.
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Experiment {
    /// Closed-loop position, no load: K_p 1, K_i 0, dT_min 144 ms, p_T 0 bar.
    PositionNoload,
    /// Closed-loop position against the load cylinder: friction σ2 = 20000 N·s/m,
    /// K_p 1.2, K_i 0.01, dT_min 87 ms, p_T 10 bar, ±7 kN opposing each move.
    PositionLoad,
}

impl Experiment {
    fn name(self) -> &'static str {
        match self {
            Experiment::PositionNoload => "position-noload",
            Experiment::PositionLoad => "position-load",
        }
    }

    /// The rig as the experiment runs it (the load cylinder changes the friction) and
    /// the experiment's configuration.
    fn configure(self, rig: &Rig) -> (Rig, ClosedLoopConfig) {
        match self {
            Experiment::PositionNoload => (rig.clone(), ClosedLoopConfig::reference_noload(rig)),
            Experiment::PositionLoad => {
                let rig = experiment::loaded_friction(rig);
                let cfg = ClosedLoopConfig::reference_load(&rig);
                (rig, cfg)
            }
        }
    }
}

/// Run `daq simulate`.
pub fn run(args: SimulateArgs) -> Result<(), Failure> {
    let rf = config::rigfile::load(&args.rig).map_err(|e| Failure::input(e.to_string()))?;
    let (rig, cfg) = args.experiment.configure(&rf.rig);
    check_reference_within_stroke(&args, &rig, &cfg)?;
    let name = args.experiment.name();

    if std::io::stderr().is_terminal() {
        eprintln!("daq simulate: running {name} on rig \"{}\" ({} s simulated) …", rig.name, cfg.duration);
    }
    let t0 = Instant::now();
    let run = experiment::run_closed_loop(&rig, &cfg)
        .map_err(|e| Failure::failed(format!("{}: {name}: simulation failed: {e}", args.rig.display())))?;
    let wall = t0.elapsed().as_secs_f64();

    let report = Report {
        experiment: name,
        rig: &rig.name,
        simulated: cfg.duration,
        wall,
        steps: run.step_metrics(&cfg.reference),
        holds: run.hold_metrics(&cfg.reference),
        run: &run,
    };
    eprint!("{}", report.human());
    if args.json {
        crate::stdout(&format!("{}\n", report.json()));
    }
    Ok(())
}

/// The reference profile must stay within the rig's stroke (a short-stroke rig cannot
/// run the 50 mm-step profile): bad input, not a simulation failure.
fn check_reference_within_stroke(args: &SimulateArgs, rig: &Rig, cfg: &ClosedLoopConfig) -> Result<(), Failure> {
    let (lo, hi) = daq::session::reference_range(cfg);
    let stroke = rig.cylinder.stroke;
    if lo < 0.0 || hi > stroke {
        return Err(Failure::input(format!(
            "{}: key cylinder.stroke: {:.1} mm; experiment {} moves the rod over {:.1}–{:.1} mm, expected a stroke of at least {:.1} mm",
            args.rig.display(),
            stroke * 1e3,
            args.experiment.name(),
            lo * 1e3,
            hi * 1e3,
            hi * 1e3
        )));
    }
    Ok(())
}

/// Everything the summary and the JSON object show.
struct Report<'a> {
    experiment: &'a str,
    rig: &'a str,
    /// Simulated time [s].
    simulated: f64,
    /// Wall time of the run [s].
    wall: f64,
    steps: Vec<StepMetrics>,
    holds: Vec<HoldMetrics>,
    run: &'a ClosedLoopRun,
}

impl Report<'_> {
    /// Simulated time over wall time.
    fn realtime_factor(&self) -> f64 {
        self.simulated / self.wall
    }

    fn human(&self) -> String {
        let mm = |x: f64| x * 1e3;
        let ms_or = |t: Option<f64>, none: &str| t.map_or(none.to_string(), |t| format!("{:.0} ms", t * 1e3));
        let mut out = format!(
            "{}: rig \"{}\", {} s simulated in {:.2} s wall ({:.1}x real time)\n",
            self.experiment,
            self.rig,
            self.simulated,
            self.wall,
            self.realtime_factor()
        );
        for m in &self.steps {
            out += &format!(
                "  step at {:>4.1} s {:>5.1} -> {:>5.1} mm: start delay {}, settling (2 %) {}, overshoot {:.2} mm, final {:.2} mm\n",
                m.t,
                mm(m.from),
                mm(m.to),
                ms_or(m.start_delay, "never"),
                m.settling_time.map_or("not settled".into(), |t| format!("{t:.2} s")),
                mm(m.overshoot),
                mm(m.final_value),
            );
        }
        for h in &self.holds {
            out += &format!(
                "  hold {:>4.1}-{:>4.1} s at {:>5.1} mm: steady-state error {:+.2} mm\n",
                h.start,
                h.end,
                mm(h.reference),
                mm(h.steady_state_error)
            );
        }
        let e = &self.run.energy;
        out += &format!(
            "  energy: in {:.0} J, out {:.0} J, dissipated {:.0} J, efficiency {:.1} %\n",
            e.e_in,
            e.e_out,
            e.e_diss(),
            100.0 * e.efficiency()
        );
        let st = &self.run.stats;
        out += &format!(
            "  max pump-line pressure {:.1} bar; {} selection changes; solver {} steps ({} rejected, {} Jacobians, {} end-stop contacts)\n",
            self.run.max_line_pressure / 1e5,
            self.run.selection_changes,
            st.steps,
            st.rejected,
            st.jacobians,
            st.stop_contacts
        );
        out
    }

    fn json(&self) -> serde_json::Value {
        let steps: Vec<serde_json::Value> = self
            .steps
            .iter()
            .map(|m| {
                json!({
                    "t": m.t,
                    "from": m.from,
                    "to": m.to,
                    "start_delay": m.start_delay,
                    "settling_time": m.settling_time,
                    "overshoot": m.overshoot,
                    "final_value": m.final_value,
                })
            })
            .collect();
        let holds: Vec<serde_json::Value> = self
            .holds
            .iter()
            .map(|h| {
                json!({
                    "start": h.start,
                    "end": h.end,
                    "reference": h.reference,
                    "steady_state_error": h.steady_state_error,
                })
            })
            .collect();
        let e = &self.run.energy;
        let st = &self.run.stats;
        json!({
            "experiment": self.experiment,
            "rig": self.rig,
            "simulated_time": self.simulated,
            "wall_time": self.wall,
            "realtime_factor": self.realtime_factor(),
            "steps": steps,
            "holds": holds,
            "energy": {
                "input": e.e_in,
                "output": e.e_out,
                "dissipated": e.e_diss(),
                "efficiency": e.efficiency(),
            },
            "max_line_pressure": self.run.max_line_pressure,
            "selection_changes": self.run.selection_changes,
            "solver": {
                "steps": st.steps,
                "rejected": st.rejected,
                "rhs_evals": st.rhs_evals,
                "jacobians": st.jacobians,
                "stop_contacts": st.stop_contacts,
            },
        })
    }
}
