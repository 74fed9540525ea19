//! What a designer reads: per entry the desired and obtained velocity, the error, the
//! resolution (gap to the next entry) and the working pressure at the design load;
//! overall e_t, the maximum error and the mean resolution with and without the
//! extreme entries. `--json` prints [`json`]; the text goes to stderr.

use crate::{LoadCase, Sizing, SweepPoint};
use serde_json::{json, Value};
use std::fmt::Write;

/// One entry of the designed velocity set.
#[derive(Debug, Clone, PartialEq)]
pub struct Entry {
    /// Position in the sorted set.
    pub index: usize,
    /// Chamber mode (`F0` … `BC`, `stop`).
    pub mode: &'static str,
    /// Pumps delivering (`P1+P3`).
    pub pumps: String,
    /// Desired velocity v_d [m/s].
    pub desired: f64,
    /// Obtained velocity v_r [m/s].
    pub velocity: f64,
    /// Gap to the next entry [m/s] (`None` for the last).
    pub resolution: Option<f64>,
    /// Working pressure at the design load [Pa] (`None`: stop, or no load case).
    pub working_pressure: Option<f64>,
}

impl Entry {
    /// v_r − v_d [m/s].
    pub fn error(&self) -> f64 {
        self.velocity - self.desired
    }
}

/// Everything reported about one design.
#[derive(Debug, Clone, PartialEq)]
pub struct Report {
    /// The entries, sorted by velocity.
    pub entries: Vec<Entry>,
    /// e_t = Σ|v_r − v_d| [m/s].
    pub e_t: f64,
    /// max |v_r − v_d| [m/s].
    pub max_error: f64,
    /// Mean difference of consecutive velocities [m/s].
    pub mean_resolution: f64,
    /// The same without the two extreme entries (the fastest backward and forward),
    /// whose gaps are usually the widest [m/s].
    pub mean_resolution_inner: f64,
}

/// Steady working pressure of a moving mode (MODEL.md §3), the load opposing the
/// motion: `p = (|v|·B + F_L + A_tank·p_T)/A_e` [Pa].
pub fn working_pressure(load: &LoadCase, velocity: f64, area: f64, tank_area: f64) -> f64 {
    (velocity.abs() * load.damping + load.f_load + tank_area * load.p_t) / area
}

impl Report {
    /// The report of a sizing (of its rounded design).
    pub fn new(s: &Sizing) -> Report {
        let set = s.actuator.velocity_set();
        let n = set.len();
        let entries: Vec<Entry> = set
            .iter()
            .zip(&s.problem.desired)
            .enumerate()
            .map(|(i, (e, &d))| Entry {
                index: e.index,
                mode: e.chamber_mode.name(),
                pumps: e.pump_label(),
                desired: d,
                velocity: e.velocity,
                resolution: (i + 1 < n).then(|| set[i + 1].velocity - e.velocity),
                working_pressure: match (&s.load, e.is_stop()) {
                    (Some(l), false) => {
                        Some(working_pressure(l, e.velocity, e.area, e.chamber_mode.tank_area_of(&s.actuator.areas)))
                    }
                    _ => None,
                },
            })
            .collect();
        let e_t = entries.iter().map(|e| e.error().abs()).sum();
        let max_error = entries.iter().map(|e| e.error().abs()).fold(0.0, f64::max);
        let v = |i: usize| entries[i].velocity;
        Report {
            e_t,
            max_error,
            mean_resolution: (v(n - 1) - v(0)) / (n - 1) as f64,
            mean_resolution_inner: (v(n - 2) - v(1)) / (n - 3) as f64,
            entries,
        }
    }
}

/// The `--json` object of `size` and `pumps`: SI units (m², m³/rev, m/s), the
/// velocities sorted.
pub fn json(s: &Sizing, r: &Report) -> Value {
    let [a_a, a_b, a_c, a_d] = s.actuator.areas;
    let [d1, d2, d3] = s.actuator.displacements;
    json!({
        "areas": {"A_A": a_a, "A_B": a_b, "A_C": a_c, "A_D": a_d},
        "displacements": {"D_1": d1, "D_2": d2, "D_3": d3},
        "e_t": r.e_t,
        "max_error": r.max_error,
        "mean_resolution": r.mean_resolution,
        "velocities": r.entries.iter().map(|e| e.velocity).collect::<Vec<_>>(),
    })
}

/// The `--json` object of `sweep`: one row per load, SI.
pub fn sweep_json(points: &[SweepPoint]) -> Value {
    json!({
        "sweep": points.iter().map(|p| {
            let r = Report::new(&p.sizing);
            let mut row = json(&p.sizing, &r);
            row["F_L"] = json!(p.f_load);
            row["A_e"] = json!(p.a_e);
            row["total_displacement"] = json!(p.total_displacement());
            row
        }).collect::<Vec<_>>()
    })
}

fn cm2(a: f64) -> String {
    format!("{:.3} cm²", a * 1e4)
}

fn cm3(d: f64) -> String {
    format!("{:.3} cm³/rev", d * 1e6)
}

/// The human report (stderr): design, comparison with the baseline, the table.
pub fn text(s: &Sizing, r: &Report) -> String {
    let mut o = String::new();
    let a = &s.actuator;
    let _ = writeln!(
        o,
        "design {}: target {}, {} velocities, pump speed {:.0} rpm",
        s.name,
        s.target,
        r.entries.len(),
        a.speed * 60.0
    );
    let _ = writeln!(
        o,
        "areas: A_A = {}, A_B = {}, A_C = {}, A_D = {}   (forward A_A+A_C = {}, backward A_B+A_D = {})",
        cm2(a.areas[0]),
        cm2(a.areas[1]),
        cm2(a.areas[2]),
        cm2(a.areas[3]),
        cm2(a.areas[0] + a.areas[2]),
        cm2(a.areas[1] + a.areas[3])
    );
    let _ = writeln!(
        o,
        "displacements: D_1 = {}, D_2 = {}, D_3 = {}   (rounded to 0.001 cm² / 0.001 cm³/rev; figures below are of the rounded design)",
        cm3(a.displacements[0]),
        cm3(a.displacements[1]),
        cm3(a.displacements[2])
    );
    let _ = writeln!(
        o,
        "e_t = {:.3} mm/s (Σ|v_r − v_d|), max error {:.3} mm/s, mean resolution {:.3} mm/s ({:.3} mm/s without the two extreme entries)",
        r.e_t * 1e3,
        r.max_error * 1e3,
        r.mean_resolution * 1e3,
        r.mean_resolution_inner * 1e3
    );
    let g = &s.global;
    let b = &s.baseline;
    let bd = b.actuator.displacements;
    let _ = writeln!(
        o,
        "global search: e_t = {:.3} mm/s (unrounded), {} Nelder–Mead runs, {} evaluations, {:.3} s",
        g.found.cost * 1e3,
        g.found.runs,
        g.found.evaluations,
        g.seconds
    );
    let _ = writeln!(
        o,
        "baseline (one local start from {}D = 1, 2, 3 cm³/rev): e_t = {:.3} mm/s, A_D = {}, D = {:.3}/{:.3}/{:.3} cm³/rev, {} evaluations, {:.3} s",
        match s.problem.geometry {
            crate::Geometry::Sized { a_d, .. } => format!("A_D = {}, ", cm2(a_d.0)),
            crate::Geometry::Fixed(_) => String::new(),
        },
        b.found.cost * 1e3,
        cm2(b.actuator.areas[3]),
        bd[0] * 1e6,
        bd[1] * 1e6,
        bd[2] * 1e6,
        b.found.evaluations,
        b.seconds
    );
    let _ = writeln!(o, "global / baseline e_t = {:.3}", s.e_t / b.found.cost);
    if let Some((c, e)) = &s.current {
        let d = c.displacements;
        let _ = writeln!(
            o,
            "the rig's own pumps D = {:.3}/{:.3}/{:.3} cm³/rev: e_t = {:.3} mm/s on the same target ({:.2}× the optimum's)",
            d[0] * 1e6,
            d[1] * 1e6,
            d[2] * 1e6,
            e * 1e3,
            e / s.e_t
        );
    }
    let _ = writeln!(
        o,
        "{:>3} {:>5} {:>9} {:>10} {:>10} {:>9} {:>10} {:>9}",
        "#", "mode", "pumps", "v_d mm/s", "v_r mm/s", "err mm/s", "gap mm/s", "p_W bar"
    );
    for e in &r.entries {
        let _ = writeln!(
            o,
            "{:>3} {:>5} {:>9} {:>10.3} {:>10.3} {:>+9.3} {:>10} {:>9}",
            e.index,
            e.mode,
            if e.pumps.is_empty() { "-" } else { &e.pumps },
            e.desired * 1e3,
            e.velocity * 1e3,
            e.error() * 1e3,
            e.resolution.map_or("-".into(), |g| format!("{:.3}", g * 1e3)),
            e.working_pressure.map_or("-".into(), |p| format!("{:.1}", p / 1e5)),
        );
    }
    o
}

/// The human sweep table (stderr).
pub fn sweep_text(points: &[SweepPoint]) -> String {
    let mut o = String::new();
    let _ = writeln!(
        o,
        "{:>7} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8} {:>8} {:>8} {:>9} {:>9}",
        "F_L kN", "A_e cm²", "A_A", "A_B", "A_C", "A_D", "D_1", "D_2", "D_3", "ΣD cm³", "e_t mm/s"
    );
    for p in points {
        let a = &p.sizing.actuator;
        let _ = writeln!(
            o,
            "{:>7.2} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>8.3} {:>8.3} {:>8.3} {:>9.3} {:>9.3}",
            p.f_load / 1e3,
            p.a_e * 1e4,
            a.areas[0] * 1e4,
            a.areas[1] * 1e4,
            a.areas[2] * 1e4,
            a.areas[3] * 1e4,
            a.displacements[0] * 1e6,
            a.displacements[1] * 1e6,
            a.displacements[2] * 1e6,
            p.total_displacement() * 1e6,
            p.sizing.e_t * 1e3
        );
    }
    o
}
