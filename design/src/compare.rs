//! `design compare`: the DEHA, the EHA and the SHA (MODEL.md §8) on one position
//! experiment — energy in, out and dissipated, efficiency, tracking, and the losses by
//! where they happen. The DEHA is the documented rig through the model's own
//! closed-loop runner ([`model::experiment::run_closed_loop`]: its E_in, E_out and
//! trajectory) with its books from the same stepping ([`model::circuits::comparison::run_deha`]);
//! the EHA and the SHA are their rig files with the experiment's reference, load,
//! reservoir pressure and friction override, and their own controllers.

use crate::error::{DesignError, Result};
use model::circuits::comparison::{run_deha, ActuatorRun};
use model::circuits::eha::run_eha;
use model::circuits::sha::run_sha;
use model::experiment::{run_closed_loop, ClosedLoopConfig, HoldMetrics, StepMetrics};
use serde_json::{json, Value};
use std::fmt::Write;
use std::path::Path;

/// The actuators `design compare` knows, in report order.
pub const ACTUATORS: [&str; 3] = ["deha", "eha", "sha"];

/// One actuator's results.
#[derive(Debug, Clone)]
pub struct Compared {
    /// The run (samples and books).
    pub run: ActuatorRun,
    /// Step responses.
    pub steps: Vec<StepMetrics>,
    /// Steady-state error per hold.
    pub holds: Vec<HoldMetrics>,
}

/// Parses `--actuators deha,eha,sha`.
pub fn parse_actuators(arg: &str) -> Result<Vec<&'static str>> {
    let mut out = Vec::new();
    for a in arg.split(',').map(str::trim).filter(|a| !a.is_empty()) {
        let Some(k) = ACTUATORS.iter().find(|k| **k == a) else {
            return Err(DesignError::argument(
                "--actuators",
                format!("unknown actuator {a:?}: expected deha, eha, sha"),
            ));
        };
        if !out.contains(k) {
            out.push(*k);
        }
    }
    if out.is_empty() {
        return Err(DesignError::argument("--actuators", "expected a list such as deha,eha,sha"));
    }
    Ok(out)
}

/// Runs the experiment on each actuator: rigs `deha`, `sha`, `eha` (paths).
pub fn compare(
    experiment: &Path,
    actuators: &[&str],
    deha: &Path,
    eha: &Path,
    sha: &Path,
) -> Result<(String, Vec<Compared>)> {
    let exp = config::experiment::load(experiment).map_err(|e| DesignError::argument("--experiment", e.to_string()))?;
    let pos = exp.position().ok_or_else(|| {
        DesignError::argument("--experiment", format!("{}: a position experiment is needed", experiment.display()))
    })?;
    let fail = |a: &str, e: model::solver::SolverError| DesignError::Failed(format!("{a}: {e}"));
    let mut out = Vec::new();
    for &a in actuators {
        let run = match a {
            "deha" => {
                let rf = config::rigfile::load(deha)?;
                let rig = pos.rig(&rf.rig);
                let cfg = pos.config(&rig);
                let base = run_closed_loop(&rig, &cfg).map_err(|e| fail(a, e))?;
                let run = run_deha(&rig, &cfg).map_err(|e| fail(a, e))?;
                if base.energy.e_in != run.books.e_in || base.energy.e_out != run.books.e_out {
                    return Err(DesignError::Failed("deha: the books' run differs from run_closed_loop".into()));
                }
                run
            }
            "eha" => {
                let mut r = config::rigfile::comparison::load_eha(eha)?;
                if let Some(s2) = pos.friction_sigma2 {
                    r.friction.positive.sigma2 = s2;
                    r.friction.negative.sigma2 = s2;
                }
                run_eha(&r, &config(pos), true).map_err(|e| fail(a, e))?
            }
            _ => {
                let mut r = config::rigfile::comparison::load_sha(sha)?;
                if let Some(s2) = pos.friction_sigma2 {
                    r.friction.positive.sigma2 = s2;
                    r.friction.negative.sigma2 = s2;
                }
                run_sha(&r, &config(pos), true).map_err(|e| fail(a, e))?
            }
        };
        let steps = run.step_metrics(&pos.reference);
        let holds = run.hold_metrics(&pos.reference);
        out.push(Compared { run, steps, holds });
    }
    Ok((exp.name.clone(), out))
}

fn config(pos: &config::experiment::PositionExperiment) -> ClosedLoopConfig {
    ClosedLoopConfig {
        reference: pos.reference.clone(),
        load: pos.load.clone(),
        tank_pressure: pos.tank_pressure,
        controller: model::rig::reference::ufsc().controller,
        solver: Default::default(),
        duration: pos.duration,
    }
}

/// The `--json` object (SI: J, m).
pub fn json(experiment: &str, c: &[Compared]) -> Value {
    let mut acts = serde_json::Map::new();
    for a in c {
        let b = &a.run.books;
        let l = &b.losses;
        acts.insert(
            a.run.name.to_string(),
            json!({
                "E_in": b.e_in, "E_out": b.e_out, "E_diss": b.e_diss(), "eta": b.efficiency(), "x_rmse": a.run.x_rmse(),
                "losses": {
                    "servo_valve_leakage": l.servo_valve_leakage, "pump_leakage": l.pump_leakage,
                    "valve_throttling": l.valve_throttling, "relief": l.relief, "check_valves": l.check_valves,
                    "cylinder_leakage": l.cylinder_leakage, "stored_compression": b.stored_compression,
                    "stored_kinetic": b.stored_kinetic, "reservoir_work": b.reservoir_work, "residual": b.residual(),
                },
            }),
        );
    }
    json!({ "experiment": experiment, "actuators": acts })
}

/// Human text for stderr.
pub fn text(experiment: &str, c: &[Compared]) -> String {
    let mut o = format!("comparison on {experiment} (MODEL.md §8)\n");
    for a in c {
        let b = &a.run.books;
        let l = &b.losses;
        let _ = writeln!(
            o,
            "  {}: E_in {:.0} J, E_out {:.0} J, E_diss {:.0} J, efficiency {:.1} %; x RMSE {:.2} mm",
            a.run.name.to_uppercase(),
            b.e_in,
            b.e_out,
            b.e_diss(),
            100.0 * b.efficiency(),
            a.run.x_rmse() * 1e3
        );
        let _ = writeln!(
            o,
            "    losses: servo-valve leakage {:.0} J, pump leakage {:.0} J, throttling in valves {:.0} J, relief {:.0} J, \
             check valves {:.0} J, cylinder leakage {:.1} J; stored: compression {:+.1} J, kinetic {:+.2} J; \
             reservoir work {:+.1} J; books residual {:+.2e} J",
            l.servo_valve_leakage,
            l.pump_leakage,
            l.valve_throttling,
            l.relief,
            l.check_valves,
            l.cylinder_leakage,
            b.stored_compression,
            b.stored_kinetic,
            b.reservoir_work,
            b.residual()
        );
        for s in &a.steps {
            let _ = writeln!(o, "    {s}");
        }
        for h in &a.holds {
            let _ = writeln!(o, "    {h}");
        }
    }
    o
}
