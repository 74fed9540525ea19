//! `daq rig check|velocities`: validate a rig file and show what the actuator can do,
//! before a run is started with it.

use crate::Failure;
use clap::{Args, Subcommand};
use config::rigfile::{self, RigFile};
use config::units::{to_unit, Kind};
use model::velocity_set::{VelocityEntry, VelocitySet};
use std::path::{Path, PathBuf};

/// Arguments of `daq rig`.
#[derive(Args, Debug)]
pub struct RigArgs {
    /// What to do with the rig file.
    #[command(subcommand)]
    pub command: RigCommand,
}

/// Subcommands of `daq rig`.
#[derive(Subcommand, Debug)]
pub enum RigCommand {
    /// Parse and validate a rig file; print a short summary (exit 2 with the file,
    /// line and key on error).
    Check {
        /// The rig file (TOML).
        rig: PathBuf,
    },
    /// List the velocity set (43 entries for the UFSC bench), sorted by velocity.
    Velocities {
        /// The rig file (TOML).
        rig: PathBuf,
        /// Print one JSON object (SI units) on stdout instead of the table.
        #[arg(long)]
        json: bool,
    },
}

/// Run `daq rig …`.
pub fn run(args: RigArgs) -> Result<(), Failure> {
    match args.command {
        RigCommand::Check { rig } => {
            let rf = load(&rig)?;
            crate::stdout(&summary(&rf));
            Ok(())
        }
        RigCommand::Velocities { rig, json } => {
            let rf = load(&rig)?;
            let set = VelocitySet::from_rig(&rf.rig);
            if json {
                crate::stdout(&format!("{}\n", velocities_json(&set)));
            } else {
                crate::stdout(&velocities_table(&set));
            }
            Ok(())
        }
    }
}

fn load(path: &Path) -> Result<RigFile, Failure> {
    rigfile::load(path).map_err(|e| Failure::input(e.to_string()))
}

/// A value in a report unit; the conversions are fixed, so failure is a bug.
fn shown(si: f64, kind: Kind, unit: &str) -> f64 {
    to_unit(si, kind, unit).expect("report unit matches its kind")
}

/// Up to four decimals, trailing zeros dropped (`15.44`, `4`, `0.1378`).
fn num(x: f64) -> String {
    let s = format!("{x:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" {
        "0".into()
    } else {
        s.to_string()
    }
}

fn summary(rf: &RigFile) -> String {
    let r = &rf.rig;
    let c = &r.cylinder;
    let cm2 = |a: f64| num(shown(a, Kind::Area, "cm^2"));
    let set = VelocitySet::from_rig(r);
    let mut out = format!("{}: ok, rig \"{}\"\n", rf.path.display(), r.name);
    out += &format!(
        "  cylinder:   A_A {}, A_B {}, A_C {}, A_D {} cm^2 (forward {}, backward {} cm^2), stroke {} mm\n",
        cm2(c.areas[0]),
        cm2(c.areas[1]),
        cm2(c.areas[2]),
        cm2(c.areas[3]),
        cm2(r.area_forward()),
        cm2(r.area_backward()),
        num(shown(c.stroke, Kind::Length, "mm")),
    );
    let disp: Vec<String> = r
        .pump
        .pumps
        .iter()
        .enumerate()
        .map(|(i, p)| format!("P{} {}", i + 1, num(shown(p.displacement, Kind::Displacement, "cm^3/rev"))))
        .collect();
    let suction = match r.pump.suction {
        model::rig::PumpSuction::Tank => "tank",
        model::rig::PumpSuction::Atmosphere => "atmosphere",
    };
    out += &format!(
        "  pumps:      {} at {} rpm: {} cm^3/rev, suction {suction}\n",
        r.pump.pumps.len(),
        num(shown(r.pump.speed, Kind::RotationalSpeed, "rpm")),
        disp.join(", "),
    );
    let stop = set.stop_index();
    out += &format!(
        "  velocities: {} ({} backward, stop, {} forward), {} to {} m/s\n",
        set.len(),
        stop,
        set.len() - stop - 1,
        describe_entry(set.entries.first()),
        describe_entry(set.entries.last()),
    );
    let names: Vec<&str> = rf.sensors.iter().map(|s| s.name.as_str()).collect();
    out += &format!("  sensors:    {}: {}\n", rf.sensors.len(), names.join(" "));
    if let Some(t) = &rf.virtual_twin {
        let note = if t.is_file() { "" } else { " (not found: daq run --backend sim needs --virtual-rig)" };
        out += &format!("  virtual twin: {}{note}\n", t.display());
    }
    out
}

fn describe_entry(e: Option<&VelocityEntry>) -> String {
    match e {
        Some(e) => format!("{:+.4} ({} {})", e.velocity, e.chamber_mode.name(), e.pump_label()),
        None => "-".into(),
    }
}

fn velocities_table(set: &VelocitySet) -> String {
    let mut out = format!(
        "{:>5}  {:>14}  {:<4}  {:<8}  {:>11}  {:>12}\n",
        "index", "velocity [m/s]", "mode", "pumps", "area [cm^2]", "flow [L/min]"
    );
    for e in &set.entries {
        let pumps = if e.pumps == 0 { "-".to_string() } else { e.pump_label() };
        out += &format!(
            "{:>5}  {:>14.6}  {:<4}  {:<8}  {:>11.2}  {:>12.2}\n",
            e.index,
            e.velocity,
            e.chamber_mode.name(),
            pumps,
            shown(e.area, Kind::Area, "cm^2"),
            shown(e.flow, Kind::Flow, "L/min"),
        );
    }
    out
}

fn velocities_json(set: &VelocitySet) -> serde_json::Value {
    let entries: Vec<serde_json::Value> = set
        .entries
        .iter()
        .map(|e| {
            serde_json::json!({
                "index": e.index,
                "velocity": e.velocity,
                "chamber_mode": e.chamber_mode.name(),
                "pumps": e.pump_label(),
                "area": e.area,
                "flow": e.flow,
            })
        })
        .collect();
    serde_json::json!({ "velocities": entries })
}
