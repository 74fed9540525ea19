//! # design — sizing a digital electro-hydrostatic actuator (MODEL.md §9)
//!
//! From requirements (stroke step, settling time, load, pressures, pump speed, area
//! ratio, desired velocity distribution) to the four cylinder areas and three pump
//! displacements whose velocity set best matches the distribution; pumps only for an
//! existing cylinder; sizes against load. The velocity set is the model's
//! ([`model::velocity_set`]): the designed actuator's table is the one the bench's
//! controller will select from.
//!
//! - [`requirements`]: the requirements file (rig-file rules, impossible requirements
//!   rejected at their key); [`target`]: the desired distribution.
//! - [`problem`]: free variables → actuator, the objective e_t, the constraints.
//! - [`search`]: multi-start Nelder–Mead + polish, and the source's single local start.
//! - [`report`]: the numbers a designer reads (JSON, text); [`plot`]: the figures.
//! - [`rigwrite`]: the design as a rig file; [`verify`]: the 70 s position profile
//!   run on the designed actuator.

pub mod compare;
pub mod error;
pub mod plot;
pub mod problem;
pub mod report;
pub mod requirements;
pub mod rigwrite;
pub mod search;
pub mod target;
pub mod verify;

pub use error::{DesignError, Result};
pub use problem::{Actuator, Geometry, Problem};
pub use requirements::Requirements;
pub use search::SearchOptions;
pub use target::TargetSpec;

use search::Found;
use std::time::Instant;

/// The load case the working pressures of a design are computed for (MODEL.md §3).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadCase {
    /// Load F_L opposing the motion [N].
    pub f_load: f64,
    /// Viscous coefficient B [N·s/m].
    pub damping: f64,
    /// Tank pressure p_T [Pa].
    pub p_t: f64,
}

/// One run of a search, with what it cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Run {
    /// The search's best point and work.
    pub found: Found,
    /// The actuator there (unrounded).
    pub actuator: Actuator,
    /// Wall time [s].
    pub seconds: f64,
}

/// A finished sizing: the design, how it was found, and the baseline it beat.
#[derive(Debug, Clone, PartialEq)]
pub struct Sizing {
    /// The problem solved (target included).
    pub problem: Problem,
    /// Description of the target, for reports.
    pub target: String,
    /// The design, rounded to what is machined and written ([`Actuator::rounded`]).
    pub actuator: Actuator,
    /// e_t of the rounded design [m/s].
    pub e_t: f64,
    /// The global search.
    pub global: Run,
    /// One local start from the source's starting point, same solver and budget.
    pub baseline: Run,
    /// Working-pressure load case (`None` for pumps only, where no load is given).
    pub load: Option<LoadCase>,
    /// Velocity gain for the controller, v_max/x_st [1/s] (`None`: keep the rig's).
    pub k_v: Option<f64>,
    /// Tank pressure of the requirements [Pa] (`None`: keep the rig's).
    pub p_t: Option<f64>,
    /// Design name.
    pub name: String,
    /// Pumps only: the rig's own displacements and their e_t on the same target [m/s].
    pub current: Option<(Actuator, f64)>,
}

fn timed(problem: &Problem, f: impl FnOnce() -> Result<Found>) -> Result<Run> {
    let t0 = Instant::now();
    let found = f()?;
    Ok(Run { actuator: problem.actuator(&found.u), found, seconds: t0.elapsed().as_secs_f64() })
}

/// Searches a problem globally and from the source's start, and rounds the result.
pub fn solve(problem: Problem, opts: &SearchOptions) -> Result<(Actuator, f64, Run, Run)> {
    let global = timed(&problem, || search::global(&problem, opts))?;
    let baseline = timed(&problem, || search::baseline(&problem, opts.iterations))?;
    let actuator = global.actuator.rounded();
    let e_t = problem.total_error(&actuator, &mut Vec::new());
    Ok((actuator, e_t, global, baseline))
}

/// `design size`: areas and displacements for requirements and a target.
pub fn size(req: &Requirements, target: &TargetSpec, opts: &SearchOptions) -> Result<Sizing> {
    let v = req.v_max();
    let desired = target.desired(-v, v)?;
    if let (TargetSpec::File(_), (Some(lo), Some(hi))) = (target, (desired.first(), desired.last())) {
        req.check_reach(*lo, *hi).map_err(|why| {
            DesignError::argument("--target", format!("the target's range {lo:.4}..{hi:.4} m/s is not reachable {why}"))
        })?;
    }
    let problem = Problem::sizing(req, desired);
    let (actuator, e_t, global, baseline) = solve(problem.clone(), opts)?;
    Ok(Sizing {
        problem,
        target: target.describe(),
        actuator,
        e_t,
        global,
        baseline,
        load: Some(LoadCase { f_load: req.f_load, damping: req.damping, p_t: req.p_t }),
        k_v: Some(req.k_v()),
        p_t: Some(req.p_t),
        name: req.name.clone(),
        current: None,
    })
}

/// `design pumps`: displacements for an existing cylinder at a speed [rev/s], for a
/// target between the rig's own extreme velocities at that speed (or a file's). The
/// displacement bounds are those of MODEL.md §9.
pub fn pumps(rig: &model::Rig, speed: f64, target: &TargetSpec, opts: &SearchOptions) -> Result<Sizing> {
    if rig.pump.pumps.len() != problem::PUMPS {
        return Err(DesignError::argument(
            "--rig",
            format!("the rig has {} pumps; this method sizes three", rig.pump.pumps.len()),
        ));
    }
    let current = current_actuator(rig, speed);
    let set = current.velocity_set();
    let (lo, hi) = (set[0].velocity, set[set.len() - 1].velocity);
    let desired = target.desired(lo, hi)?;
    let bounds = requirements::Bounds::default();
    let problem = Problem::new(Geometry::Fixed(rig.cylinder.areas), speed, bounds.displacement, desired);
    let (actuator, e_t, global, baseline) = solve(problem.clone(), opts)?;
    let current_e_t = problem.total_error(&current, &mut Vec::new());
    Ok(Sizing {
        problem,
        target: format!("{} between the rig's extremes {lo:.4}..{hi:.4} m/s", target.describe()),
        actuator,
        e_t,
        global,
        baseline,
        load: None,
        k_v: None,
        p_t: None,
        name: rig.name.clone(),
        current: Some((current, current_e_t)),
    })
}

/// The rig's own cylinder and pumps at a speed.
pub fn current_actuator(rig: &model::Rig, speed: f64) -> Actuator {
    let mut d = [0.0; problem::PUMPS];
    for (d, p) in d.iter_mut().zip(&rig.pump.pumps) {
        *d = p.displacement;
    }
    Actuator { areas: rig.cylinder.areas, displacements: d, speed }
}

/// One point of a sweep against load.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPoint {
    /// Load F_L [N].
    pub f_load: f64,
    /// Equivalent area A_e [m²].
    pub a_e: f64,
    /// The sizing at that load.
    pub sizing: Sizing,
}

impl SweepPoint {
    /// D_1 + D_2 + D_3 [m³/rev].
    pub fn total_displacement(&self) -> f64 {
        self.sizing.actuator.displacements.iter().sum()
    }
}

/// `design sweep`: a sizing at every load (each checked like the file's own load).
pub fn sweep(req: &Requirements, target: &TargetSpec, loads: &[f64], opts: &SearchOptions) -> Result<Vec<SweepPoint>> {
    loads
        .iter()
        .map(|&f| {
            let r =
                req.with_load(f).map_err(|e| DesignError::argument("--load", format!("at {:.3} kN: {e}", f / 1e3)))?;
            Ok(SweepPoint { f_load: f, a_e: r.equivalent_area(), sizing: size(&r, target, opts)? })
        })
        .collect()
}

/// Parses `--load FROM:TO:STEP` (unit strings, e.g. `5kN:40kN:5kN`) into the loads,
/// both ends included.
pub fn parse_load_range(s: &str) -> Result<Vec<f64>> {
    let bad = |m: String| DesignError::argument("--load", m);
    let parts: Vec<&str> = s.split(':').collect();
    if parts.len() != 3 {
        return Err(bad(format!("expected FROM:TO:STEP, e.g. 5kN:40kN:5kN, got {s:?}")));
    }
    let mut v = [0.0; 3];
    for (x, p) in v.iter_mut().zip(&parts) {
        *x = config::units::parse_as(p.trim(), config::units::Kind::Force).map_err(|e| bad(e.to_string()))?;
    }
    let [from, to, step] = v;
    if !(step > 0.0 && to >= from && from >= 0.0) {
        return Err(bad(format!("expected 0 ≤ FROM ≤ TO and STEP > 0, got {s:?}")));
    }
    let n = ((to - from) / step + 1e-9).floor() as usize;
    if n > 1000 {
        return Err(bad(format!("{} loads; at most 1000", n + 1)));
    }
    Ok((0..=n).map(|i| from + step * i as f64).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn load_ranges() {
        let v = parse_load_range("5kN:40kN:5kN").unwrap();
        assert_eq!(v.len(), 8);
        assert_eq!((v[0], v[7]), (5e3, 40e3));
        assert!(parse_load_range("5kN:40kN").is_err());
        assert!(parse_load_range("5kN:40bar:5kN").unwrap_err().to_string().contains("--load"));
        assert!(parse_load_range("40kN:5kN:5kN").is_err());
    }
}
