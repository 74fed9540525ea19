//! Requirements files (MODEL.md §9): what an actuator must do, in the rig-file style —
//! unit strings or bare SI numbers, unknown keys are errors, every error names the
//! file, the line and the key. Read with the bench's one file reader
//! ([`config::reader`]), so the rules cannot drift apart.
//!
//! ```toml
//! name = "case-study"
//! [requirements]
//! x_st = "50 mm"      t_s = "1 s"        F_L = "20 kN"      B = "40000 N*s/m"
//! p_W = "20 MPa"      p_T = "1 MPa"      speed = "1200 rpm" alpha = 1.2
//! velocities = 43
//! [target]            # optional: kind = "linear" | "nonlinear" | "file"
//! [bounds]            # optional: area = ["1 cm^2", "100 cm^2"], displacement = [...]
//! ```
//!
//! Requirements no design can meet (p_W ≤ p_T, an equivalent area outside the
//! bounds, a velocity range no pump within the bounds reaches) are rejected here,
//! at the key that causes them, rather than producing a silently bad design.

use crate::error::Result;
use crate::target::TargetSpec;
use config::reader::{quantity_value, read_file, Rule, Section, Source};
use config::units::Kind;
use config::{FileError, Location};
use model::velocity_set::velocity_count;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

const ROOT_KEYS: &[&str] = &["name", "requirements", "target", "bounds"];
const REQ_KEYS: &[&str] = &["x_st", "t_s", "F_L", "B", "p_W", "p_T", "speed", "alpha", "velocities"];
const TARGET_KEYS: &[&str] = &["kind", "exponent", "file"];
const BOUNDS_KEYS: &[&str] = &["area", "displacement"];

/// Number of entries of a four-chamber, three-pump velocity set (6·7 + 1): the only
/// topology this sizing method designs.
pub const VELOCITIES: usize = 43;

/// Search bounds of MODEL.md §9 (SI): every area and every displacement stays inside.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    /// Chamber areas [m²], (min, max); default 1–100 cm².
    pub area: (f64, f64),
    /// Pump displacements [m³/rev], (min, max); default 0.1–30 cm³/rev.
    pub displacement: (f64, f64),
}

impl Default for Bounds {
    fn default() -> Bounds {
        Bounds { area: (1e-4, 100e-4), displacement: (0.1e-6, 30e-6) }
    }
}

/// Where a key was written and how, so a check made after reading still names it.
#[derive(Debug, Clone)]
struct Written {
    at: Box<Location>,
    raw: String,
}

/// What the actuator must do (SI), as read from a requirements file.
#[derive(Debug, Clone)]
pub struct Requirements {
    /// Design name (the `name` key; the file stem if absent).
    pub name: String,
    /// Steady-state displacement x_st [m] (the design step).
    pub x_st: f64,
    /// Settling time t_s [s].
    pub t_s: f64,
    /// Design load F_L [N].
    pub f_load: f64,
    /// Viscous coefficient B [N·s/m].
    pub damping: f64,
    /// Working pressure p_W [Pa].
    pub p_w: f64,
    /// Tank pressure p_T [Pa].
    pub p_t: f64,
    /// Pump shaft speed n [rev/s].
    pub speed: f64,
    /// Area ratio α (A_C = A_B/α, A_A = A_D + A_C·(α² − 1)/(α + 1)).
    pub alpha: f64,
    /// Target distribution from the file (the command line may override it).
    pub target: TargetSpec,
    /// Search bounds.
    pub bounds: Bounds,
    /// The file read.
    pub path: PathBuf,
    written: HashMap<&'static str, Written>,
}

impl Requirements {
    /// Reads and checks a requirements file.
    pub fn load(path: &Path) -> Result<Requirements> {
        let text = read_file(path, "requirements file")?;
        Requirements::parse(&text, path)
    }

    /// Parses and checks requirements text (`path` names the file in errors and
    /// anchors a relative target file).
    pub fn parse(text: &str, path: &Path) -> Result<Requirements> {
        let src = Source::new(path, text);
        let doc = src.document()?;
        let root = Section::root(&src, doc.as_table(), ROOT_KEYS)?;
        let name = root.string_opt("name", "the design's name, e.g. \"case-study\"")?.unwrap_or_else(|| {
            path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "design".into())
        });
        let req = root.section("requirements", REQ_KEYS)?;
        let mut written = HashMap::new();
        let mut q = |k: &'static str, kind: Kind, rule: Rule| -> std::result::Result<f64, FileError> {
            let v = req.quantity(k, kind, rule)?;
            written.insert(k, Written { at: req.at(k), raw: req.raw(k) });
            Ok(v)
        };
        let x_st = q("x_st", Kind::Length, Rule::Positive)?;
        let t_s = q("t_s", Kind::Time, Rule::Positive)?;
        let f_load = q("F_L", Kind::Force, Rule::NonNegative)?;
        let damping = q("B", Kind::Damping, Rule::NonNegative)?;
        let p_w = q("p_W", Kind::Pressure, Rule::Any)?;
        let p_t = q("p_T", Kind::Pressure, Rule::Any)?;
        let speed = q("speed", Kind::RotationalSpeed, Rule::Positive)?;
        let alpha = q("alpha", Kind::Dimensionless, Rule::Positive)?;
        let n = req.quantity("velocities", Kind::Dimensionless, Rule::Positive)?;
        if n != VELOCITIES as f64 || velocity_count(4, 3) != VELOCITIES as u64 {
            return Err(req
                .non_physical("velocities", format!("{VELOCITIES} (a four-chamber cylinder and three pumps: 6·7 + 1)"))
                .into());
        }
        let target = match root.section_opt("target", TARGET_KEYS)? {
            None => TargetSpec::Linear,
            Some(t) => TargetSpec::from_section(&t, path)?,
        };
        let bounds = match root.section_opt("bounds", BOUNDS_KEYS)? {
            None => Bounds::default(),
            Some(b) => {
                let d = Bounds::default();
                Bounds {
                    area: pair(&b, "area", Kind::Area)?.unwrap_or(d.area),
                    displacement: pair(&b, "displacement", Kind::Displacement)?.unwrap_or(d.displacement),
                }
            }
        };
        let r = Requirements {
            name,
            x_st,
            t_s,
            f_load,
            damping,
            p_w,
            p_t,
            speed,
            alpha,
            target,
            bounds,
            path: path.to_path_buf(),
            written,
        };
        r.check()?;
        Ok(r)
    }

    /// Natural frequency ω_n = 6/t_s [rad/s].
    pub fn omega_n(&self) -> f64 {
        6.0 / self.t_s
    }

    /// Maximum velocity v_max = 0.37·x_st·ω_n [m/s] (0.111 m/s in the case study).
    pub fn v_max(&self) -> f64 {
        0.37 * self.x_st * self.omega_n()
    }

    /// Equivalent area A_e = (v_max·B + F_L)/(p_W − p_T) [m²] (12.86 cm² in the case study).
    pub fn equivalent_area(&self) -> f64 {
        (self.v_max() * self.damping + self.f_load) / (self.p_w - self.p_t)
    }

    /// Velocity gain K_v = v_max/x_st [1/s] the controller uses for this design (the
    /// bench's 2.75 1/s is its maximum velocity over 50 mm).
    pub fn k_v(&self) -> f64 {
        self.v_max() / self.x_st
    }

    /// The same requirements at another load (a sweep point), checked again.
    pub fn with_load(&self, f_load: f64) -> Result<Requirements> {
        let mut r = self.clone();
        r.f_load = f_load;
        if let Some(w) = r.written.get_mut("F_L") {
            w.raw = format!("{} kN (swept)", f_load / 1e3);
        }
        r.check()?;
        Ok(r)
    }

    fn fail(&self, key: &'static str, requirement: String) -> FileError {
        let w = self.written.get(key).cloned().unwrap_or_else(|| Written {
            at: Box::new(Location { file: self.path.clone(), line: 0, key: format!("requirements.{key}") }),
            raw: String::new(),
        });
        FileError::NonPhysical { at: w.at, requirement, got: w.raw }
    }

    /// Checks that some design within the bounds can meet the requirements.
    fn check(&self) -> Result<()> {
        let cm2 = |a: f64| format!("{:.2} cm²", a * 1e4);
        if self.p_w <= self.p_t {
            return Err(self
                .fail("p_W", format!("a working pressure above the tank pressure p_T = {:.1} bar", self.p_t / 1e5))
                .into());
        }
        let (a_min, a_max) = self.bounds.area;
        let a_e = self.equivalent_area();
        if !(a_min..=a_max).contains(&a_e) {
            return Err(self
                .fail(
                    "F_L",
                    format!(
                        "a load giving an equivalent area A_e = (v_max·B + F_L)/(p_W − p_T) within the area bounds \
                         {}..{} (these requirements give {}; change F_L, B or p_W)",
                        cm2(a_min),
                        cm2(a_max),
                        cm2(a_e)
                    ),
                )
                .into());
        }
        if self.sized_geometry().is_none() {
            return Err(self
                .fail(
                    "alpha",
                    format!(
                        "an area ratio for which A_C = A_B/alpha and A_A = A_D + A_C·(alpha − 1) fit the area bounds \
                         {}..{} with A_B = {}",
                        cm2(a_min),
                        cm2(a_max),
                        cm2(a_e)
                    ),
                )
                .into());
        }
        let v = self.v_max();
        if let Err(reach) = self.check_reach(-v, v) {
            return Err(self
                .fail(
                    "t_s",
                    format!("a settling time giving a maximum velocity v_max = 0.37·x_st·6/t_s = {v:.4} m/s {reach}"),
                )
                .into());
        }
        Ok(())
    }

    /// The fixed part of the geometry (MODEL.md §9) and the feasible range of the
    /// free area A_D: `(A_B, A_C, A_A − A_D, (A_D min, A_D max))`, or `None` if no
    /// A_D satisfies the bounds and the four mode constraints.
    pub fn sized_geometry(&self) -> Option<(f64, f64, f64, (f64, f64))> {
        let (a_min, a_max) = self.bounds.area;
        let a_b = self.equivalent_area();
        let a_c = a_b / self.alpha;
        // A_A − A_D = A_C·(α² − 1)/(α + 1).
        let k = a_c * (self.alpha * self.alpha - 1.0) / (self.alpha + 1.0);
        if !(a_min..=a_max).contains(&a_c) || k + a_c <= 0.0 || a_b <= k {
            return None;
        }
        // A_D bounds, A_A bounds, A_A + A_C ≥ A_B, A_B + A_D > A_C (strictly: mode BC must move).
        let lo = a_min.max(a_min - k).max(a_b - a_c - k).max(a_c - a_b + 1e-3 * a_min);
        let hi = a_max.min(a_max - k);
        (lo <= hi).then_some((a_b, a_c, k, (lo, hi)))
    }

    /// Checks that a velocity range `v_lo < 0 < v_hi` is reachable by a design within
    /// the bounds at this speed: `Err(why)` if not.
    pub fn check_reach(&self, v_lo: f64, v_hi: f64) -> std::result::Result<(), String> {
        let Some((a_b, a_c, _, (ad_lo, _))) = self.sized_geometry() else {
            return Err("(no geometry fits the bounds)".into());
        };
        let q_max = 3.0 * self.bounds.displacement.1 * self.speed;
        // Smallest forward areas: FB = A_D, FD = A_B; backward: BA = A_C, BC = A_B + A_D − A_C.
        let fwd = q_max / ad_lo.min(a_b);
        let bwd = q_max / a_c.min(a_b + ad_lo - a_c);
        if v_hi > fwd || -v_lo > bwd {
            return Err(format!(
                "that some design reaches: the fastest within the bounds are +{fwd:.4} m/s and −{bwd:.4} m/s \
                 (three pumps of {:.1} cm³/rev at {:.0} rpm)",
                self.bounds.displacement.1 * 1e6,
                self.speed * 60.0
            ));
        }
        Ok(())
    }
}

/// An optional `[lo, hi]` pair of quantities, lo < hi, both > 0.
fn pair(s: &Section<'_>, k: &str, kind: Kind) -> std::result::Result<Option<(f64, f64)>, FileError> {
    let expected = format!("two values [min, max], each {}", kind.expectation());
    let Some(a) = s.array_opt(k, &expected)? else { return Ok(None) };
    if a.len() != 2 {
        return Err(s.non_physical(k, expected));
    }
    let mut v = [0.0; 2];
    for (i, item) in a.iter().enumerate() {
        v[i] = quantity_value(s.src(), s.element_at(k, i, item), item, kind, Rule::Positive)?;
    }
    if v[0] >= v[1] {
        return Err(s.non_physical(k, "min < max"));
    }
    Ok(Some((v[0], v[1])))
}

#[cfg(test)]
mod tests {
    use super::*;

    const CASE: &str = include_str!("../examples/case-study.toml");

    fn parse(text: &str) -> Result<Requirements> {
        Requirements::parse(text, Path::new("req.toml"))
    }

    #[test]
    fn case_study_matches_model_md() {
        let r = parse(CASE).unwrap();
        assert_eq!(r.name, "case-study");
        assert!((r.v_max() - 0.111).abs() < 1e-12);
        assert!((r.equivalent_area() - 12.86e-4).abs() < 0.01e-4, "{}", r.equivalent_area());
        assert_eq!(r.speed, 20.0);
        assert_eq!(r.bounds, Bounds::default());
        let (a_b, a_c, k, (lo, hi)) = r.sized_geometry().unwrap();
        assert!((a_c - a_b / 1.2).abs() < 1e-15);
        assert!((k - a_c * 0.2).abs() < 1e-15);
        assert!(lo >= 1e-4 && hi <= 100e-4 - k + 1e-15);
    }

    #[test]
    fn working_pressure_not_above_tank_is_named() {
        let e = parse(&CASE.replace("p_W = \"20 MPa\"", "p_W = \"1 MPa\"")).unwrap_err().to_string();
        assert!(e.starts_with("req.toml:14: key requirements.p_W: expected a working pressure above"), "{e}");
    }

    #[test]
    fn impossible_velocity_range_is_named() {
        let e = parse(&CASE.replace("t_s = \"1 s\"", "t_s = \"1 ms\"").replace("40000 N*s/m", "0 N*s/m"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("key requirements.t_s") && e.contains("fastest within the bounds"), "{e}");
    }

    #[test]
    fn equivalent_area_outside_bounds_is_named() {
        let e = parse(&CASE.replace("F_L = \"20 kN\"", "F_L = \"500 kN\"")).unwrap_err().to_string();
        assert!(e.contains("key requirements.F_L") && e.contains("equivalent area"), "{e}");
        let r = parse(CASE).unwrap();
        assert!(r.with_load(5e5).is_err());
        assert!(r.with_load(40e3).is_ok());
    }

    #[test]
    fn unknown_keys_units_and_counts_are_errors() {
        let e = parse(&CASE.replace("alpha = 1.2", "alpah = 1.2")).unwrap_err().to_string();
        assert!(e.contains("key requirements.alpah: unknown key"), "{e}");
        let e = parse(&CASE.replace("\"20 kN\"", "\"20 bar\"")).unwrap_err().to_string();
        assert!(e.contains("key requirements.F_L: expected a force"), "{e}");
        let e = parse(&CASE.replace("velocities = 43", "velocities = 42")).unwrap_err().to_string();
        assert!(e.contains("key requirements.velocities") && e.contains("43"), "{e}");
        let e = parse(&CASE.replace("\"100 cm^2\"]", "\"0.5 cm^2\"]")).unwrap_err().to_string();
        assert!(e.contains("key bounds.area") && e.contains("min < max"), "{e}");
        let e = parse("name = \"x\"\n").unwrap_err().to_string();
        assert!(e.contains("key requirements: missing"), "{e}");
    }
}
