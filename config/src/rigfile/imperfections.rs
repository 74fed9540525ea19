//! The `[imperfections]` table: effects a real bench has and the model does not
//! (entrained air, gear-pump flow ripple, friction drift as the oil warms, valve
//! hysteresis), read **only** from a virtual rig's truth file
//! ([`crate::virtual_rig::load`]). A rig file read for identification, validation
//! or a run (`--rig`) that has one is rejected ([`rejected`]): the model those tools
//! use never has these effects. The equations are in the model's components
//! (`model::components::{entrained_air, flow_ripple, friction_drift, valve_hysteresis}`);
//! rigs/README.md ("Virtual rigs") documents the keys.

use crate::error::FileError;
use crate::reader::{Rule, Section};
use crate::units::Kind;
use model::rig::{EntrainedAir, FrictionDrift, Imperfections, PumpRipple, SeatValveParams};
use model::Valve;

/// The sections of `[imperfections]`.
pub(crate) const SECTIONS: &[&str] = &["entrained_air", "pump_ripple", "friction_drift", "valve_hysteresis"];
const AIR_KEYS: &[&str] = &["free_air_fraction", "polytropic_exponent", "atmospheric_pressure"];
const RIPPLE_KEYS: &[&str] = &["amplitude", "teeth", "phases"];
const DRIFT_KEYS: &[&str] = &["F_C", "F_S", "sigma2", "tau"];

/// Standard atmosphere [Pa], the default of `atmospheric_pressure`.
const STANDARD_ATMOSPHERE: f64 = 101_325.0;

/// The error for an `[imperfections]` table in a rig file that is not read as a
/// virtual rig.
pub(crate) fn rejected(root: &Section<'_>) -> FileError {
    FileError::Invalid {
        at: root.at("imperfections"),
        expected: "no [imperfections] table in a rig file: entrained air, pump ripple, friction drift and valve \
                   hysteresis are effects of a virtual rig only, which the model never has (rigs/README.md, \
                   \"Virtual rigs\"); give a virtual rig with --virtual-rig, not --rig"
            .into(),
        got: "an [imperfections] table".into(),
        note: None,
    }
}

/// Read `[imperfections]` (present) of a virtual rig's truth file; `valves` and
/// `n_pumps` are the rig's, for the checks that involve them.
pub(crate) fn read(
    s: &Section<'_>,
    valves: &[SeatValveParams; 11],
    n_pumps: usize,
) -> Result<Imperfections, FileError> {
    let mut imp = Imperfections::default();
    if let Some(a) = s.section_opt("entrained_air", AIR_KEYS)? {
        let fraction = a.quantity("free_air_fraction", Kind::Dimensionless, Rule::Positive)?;
        if fraction >= 0.5 {
            return Err(a.non_physical("free_air_fraction", "a free-air volume fraction below 0.5 (e.g. \"0.5 %\")"));
        }
        let n = a.quantity("polytropic_exponent", Kind::Dimensionless, Rule::Positive)?;
        if !(1.0..=1.4).contains(&n) {
            return Err(a.non_physical("polytropic_exponent", "an exponent from 1 (isothermal) to 1.4 (adiabatic)"));
        }
        let atmospheric_pressure =
            a.quantity_opt("atmospheric_pressure", Kind::Pressure, Rule::Positive)?.unwrap_or(STANDARD_ATMOSPHERE);
        imp.entrained_air = Some(EntrainedAir { fraction, polytropic_exponent: n, atmospheric_pressure });
    }
    if let Some(r) = s.section_opt("pump_ripple", RIPPLE_KEYS)? {
        let amplitude = r.quantity("amplitude", Kind::Dimensionless, Rule::NonNegative)?;
        if amplitude >= 1.0 {
            return Err(r.non_physical("amplitude", "a relative amplitude below 1 (e.g. 0.04)"));
        }
        let teeth = r.integer("teeth", 3..=100, "the number of gear teeth, a whole number 3..=100 (e.g. 11)")? as u32;
        let phases = r.quantities_opt("phases", Kind::Dimensionless, Rule::Any)?.unwrap_or_default();
        if phases.len() > n_pumps {
            return Err(r.non_physical("phases", format!("at most one phase [rad] per pump ({n_pumps})")));
        }
        imp.pump_ripple = Some(PumpRipple { amplitude, teeth, phases });
    }
    if let Some(d) = s.section_opt("friction_drift", DRIFT_KEYS)? {
        let change = |k: &str| -> Result<f64, FileError> {
            let v = d.quantity(k, Kind::Dimensionless, Rule::Any)?;
            if v <= -1.0 {
                return Err(d.non_physical(k, "a relative change above -1 (e.g. -0.06: 6 % lower when warm)"));
            }
            Ok(v)
        };
        imp.friction_drift = Some(FrictionDrift {
            f_c: change("F_C")?,
            f_s: change("F_S")?,
            sigma2: change("sigma2")?,
            tau: d.quantity("tau", Kind::Time, Rule::Positive)?,
            elapsed_at_start: 0.0,
        });
    }
    let names: Vec<&str> = Valve::ALL.iter().map(|v| v.name()).collect();
    if let Some(h) = s.section_opt("valve_hysteresis", &names)? {
        for v in Valve::ALL {
            if let Some(b) = h.quantity_opt(v.name(), Kind::Length, Rule::NonNegative)? {
                let x_vmax = valves[v.index()].x_vmax;
                if b >= x_vmax {
                    return Err(h.non_physical(
                        v.name(),
                        format!("a backlash below the valve's stroke x_vmax = {} mm", x_vmax * 1e3),
                    ));
                }
                imp.valve_hysteresis[v.index()] = b;
            }
        }
    }
    Ok(imp)
}
