//! `--verify`: a design is judged by how it moves, not only by its velocity table.
//! The loaded 70 s position experiment of MODEL.md §7 (model
//! [`ClosedLoopConfig::reference_load`]: steps at 10, 20, 55, 65 s, the ramp from 35
//! to 45 s, ±7 kN opposing each move, p_T = 10 bar, σ2 = 20000 N·s/m) runs on the
//! designed actuator — the template rig with the design's areas, displacements,
//! speed, K_v and tank pressure — and on the template itself, for comparison.

use crate::error::{DesignError, Result};
use crate::Sizing;
use model::experiment::{loaded_friction, run_closed_loop, ClosedLoopConfig, HoldMetrics, StepMetrics};
use model::Rig;
use serde_json::{json, Value};
use std::fmt::Write;

/// How one actuator did on the profile.
#[derive(Debug, Clone)]
pub struct Verification {
    /// `"design"` or `"template"`.
    pub label: &'static str,
    /// RMS of x_ref − x over the run [m].
    pub rms_error: f64,
    /// max |x_ref − x| [m].
    pub max_error: f64,
    /// Step responses.
    pub steps: Vec<StepMetrics>,
    /// Steady-state errors of the holds.
    pub holds: Vec<HoldMetrics>,
    /// Hydraulic energy in [J].
    pub e_in: f64,
    /// Mechanical energy out [J].
    pub e_out: f64,
    /// η = E_out/E_in.
    pub efficiency: f64,
    /// Highest pump-line pressure [Pa].
    pub max_line_pressure: f64,
    /// Valve-selection changes.
    pub selection_changes: usize,
}

/// The template rig with the design put in (what `--write-rig` writes, in memory).
pub fn designed_rig(s: &Sizing, template: &Rig) -> Rig {
    let mut r = template.clone();
    r.name = s.name.clone();
    r.cylinder.areas = s.actuator.areas;
    for (p, d) in r.pump.pumps.iter_mut().zip(s.actuator.displacements) {
        p.displacement = d;
    }
    r.pump.speed = s.actuator.speed;
    if let Some(k_v) = s.k_v {
        r.controller.k_v = k_v;
    }
    if let Some(p_t) = s.p_t {
        r.tank_pressure = p_t;
    }
    r
}

/// Runs the loaded position experiment on a rig.
pub fn run(label: &'static str, rig: &Rig) -> Result<Verification> {
    let rig = loaded_friction(rig);
    let cfg = ClosedLoopConfig::reference_load(&rig);
    let out =
        run_closed_loop(&rig, &cfg).map_err(|e| DesignError::Failed(format!("verification run ({label}): {e}")))?;
    let n = out.samples.len().max(1) as f64;
    let errs = out.samples.iter().map(|s| s.ctrl.x_ref - s.state.x);
    let rms_error = (errs.clone().map(|e| e * e).sum::<f64>() / n).sqrt();
    let max_error = errs.map(f64::abs).fold(0.0, f64::max);
    Ok(Verification {
        label,
        rms_error,
        max_error,
        steps: out.step_metrics(&cfg.reference),
        holds: out.hold_metrics(&cfg.reference),
        e_in: out.energy.e_in,
        e_out: out.energy.e_out,
        efficiency: out.energy.efficiency(),
        max_line_pressure: out.max_line_pressure,
        selection_changes: out.selection_changes,
    })
}

/// Verifies a design against its template: `[design, template]`.
pub fn verify(s: &Sizing, template: &Rig) -> Result<Vec<Verification>> {
    Ok(vec![run("design", &designed_rig(s, template))?, run("template", template)?])
}

/// Text for stderr.
pub fn text(v: &[Verification]) -> String {
    let mut o = String::from("verification: loaded 70 s position experiment (MODEL.md §7)\n");
    for r in v {
        let settled = r.steps.iter().filter(|s| s.settling_time.is_some()).count();
        let worst_settle = r.steps.iter().filter_map(|s| s.settling_time).fold(0.0, f64::max);
        let sse = r.holds.iter().map(|h| h.steady_state_error.abs()).fold(0.0, f64::max);
        let _ = writeln!(
            o,
            "  {:<8} RMS error {:.2} mm, max {:.1} mm; {}/{} steps settled (slowest {:.2} s); worst steady-state error {:.2} mm; \
             E_in {:.0} J, E_out {:.0} J, efficiency {:.1} %; max line pressure {:.1} bar; {} selection changes",
            r.label,
            r.rms_error * 1e3,
            r.max_error * 1e3,
            settled,
            r.steps.len(),
            worst_settle,
            sse * 1e3,
            r.e_in,
            r.e_out,
            r.efficiency * 100.0,
            r.max_line_pressure / 1e5,
            r.selection_changes
        );
        for s in &r.steps {
            let _ = writeln!(o, "    {s}");
        }
    }
    o
}

/// JSON of the verification (for tests and tools; not part of `--json`'s fixed object).
pub fn json(v: &[Verification]) -> Value {
    json!(v
        .iter()
        .map(|r| json!({
            "label": r.label, "rms_error": r.rms_error, "max_error": r.max_error, "efficiency": r.efficiency,
            "e_in": r.e_in, "e_out": r.e_out, "max_line_pressure": r.max_line_pressure,
            "settled_steps": r.steps.iter().filter(|s| s.settling_time.is_some()).count(), "steps": r.steps.len(),
        }))
        .collect::<Vec<_>>())
}
