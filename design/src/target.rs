//! The desired velocity distribution v_d (MODEL.md §9): linear between the extreme
//! velocities, nonlinear (denser near zero), or a list from a file. The design
//! objective compares it entry by entry with the sorted velocity set.

use crate::error::{DesignError, Result};
use crate::requirements::VELOCITIES;
use config::reader::{self, quantity_value, Rule, Section, Source};
use config::units::Kind;
use config::FileError;
use std::path::{Path, PathBuf};

/// Exponent of the `nonlinear` target unless the requirements give one.
pub const DEFAULT_EXPONENT: f64 = 2.0;

/// How the desired distribution is built.
#[derive(Debug, Clone, PartialEq)]
pub enum TargetSpec {
    /// `VELOCITIES` points evenly spaced from the lowest to the highest velocity.
    Linear,
    /// `v = v_hi·s^e` for s ≥ 0 and `v = −|v_lo|·|s|^e` for s < 0, s evenly spaced in
    /// [−1, 1]: denser near zero, where positioning needs fine steps.
    Nonlinear {
        /// The exponent e (> 1 is denser near zero).
        exponent: f64,
    },
    /// A file `velocities = [...]`: the desired velocities themselves.
    File(PathBuf),
}

impl TargetSpec {
    /// The `[target]` section of a requirements file (a relative `file` is resolved
    /// against the requirements file's directory).
    pub(crate) fn from_section(t: &Section<'_>, req_path: &Path) -> std::result::Result<TargetSpec, FileError> {
        let kind = t.choice_opt("kind", &[("linear", 0), ("nonlinear", 1), ("file", 2)])?.unwrap_or(0);
        let exponent = t.quantity_opt("exponent", Kind::Dimensionless, Rule::Positive)?;
        let file = t.string_opt("file", "the path of a target file")?;
        if exponent.is_some() && kind != 1 {
            return Err(t.non_physical("exponent", "no exponent unless kind = \"nonlinear\""));
        }
        if file.is_some() != (kind == 2) {
            return Err(if kind == 2 {
                t.missing("file", "the path of a target file (velocities = [...])")
            } else {
                t.non_physical("file", "no file unless kind = \"file\"")
            });
        }
        Ok(match kind {
            0 => TargetSpec::Linear,
            1 => TargetSpec::Nonlinear { exponent: exponent.unwrap_or(DEFAULT_EXPONENT) },
            _ => TargetSpec::File(req_path.parent().unwrap_or(Path::new("")).join(file.unwrap_or_default())),
        })
    }

    /// The command line's `--target linear|nonlinear|FILE`.
    pub fn from_arg(arg: &str) -> TargetSpec {
        match arg {
            "linear" => TargetSpec::Linear,
            "nonlinear" => TargetSpec::Nonlinear { exponent: DEFAULT_EXPONENT },
            f => TargetSpec::File(PathBuf::from(f)),
        }
    }

    /// Short description for reports.
    pub fn describe(&self) -> String {
        match self {
            TargetSpec::Linear => "linear".into(),
            TargetSpec::Nonlinear { exponent } => format!("nonlinear (exponent {exponent})"),
            TargetSpec::File(p) => format!("file {}", p.display()),
        }
    }

    /// The `VELOCITIES` desired velocities, sorted, from `v_lo` (< 0) to `v_hi` (> 0)
    /// for the generated kinds; a file's own values otherwise.
    pub fn desired(&self, v_lo: f64, v_hi: f64) -> Result<Vec<f64>> {
        let n = VELOCITIES;
        let s = |i: usize| -1.0 + 2.0 * i as f64 / (n - 1) as f64;
        Ok(match self {
            TargetSpec::Linear => (0..n).map(|i| v_lo + (v_hi - v_lo) * i as f64 / (n - 1) as f64).collect(),
            TargetSpec::Nonlinear { exponent } => (0..n)
                .map(|i| {
                    let s = s(i);
                    if s < 0.0 {
                        v_lo.abs() * -(-s).powf(*exponent)
                    } else {
                        v_hi * s.powf(*exponent)
                    }
                })
                .collect(),
            TargetSpec::File(p) => read_file(p)?,
        })
    }
}

/// Reads a target file: `velocities = [...]`, `VELOCITIES` sorted values (unit
/// strings or m/s), optional `name`.
pub fn read_file(path: &Path) -> Result<Vec<f64>> {
    let text = reader::read_file(path, "target file")?;
    parse_file(&text, path)
}

/// Parses target-file text (`path` for messages).
pub fn parse_file(text: &str, path: &Path) -> Result<Vec<f64>> {
    let src = Source::new(path, text);
    let doc = src.document()?;
    let root = Section::root(&src, doc.as_table(), &["name", "velocities"])?;
    let expected = format!("a list of {VELOCITIES} velocities sorted from slowest backward to fastest forward");
    let a = root.array_opt("velocities", &expected)?.ok_or_else(|| root.missing("velocities", expected.clone()))?;
    if a.len() != VELOCITIES {
        return Err(DesignError::from(root.non_physical("velocities", format!("{expected} (got {})", a.len()))));
    }
    let mut out = Vec::with_capacity(a.len());
    for (i, item) in a.iter().enumerate() {
        let v = quantity_value(&src, root.element_at("velocities", i, item), item, Kind::Velocity, Rule::Any)?;
        if out.last().is_some_and(|&prev| v < prev) {
            return Err(DesignError::from(FileError::NonPhysical {
                at: root.element_at("velocities", i, item),
                requirement: "a velocity not below the previous one (the list must be sorted)".into(),
                got: src.raw(item),
            }));
        }
        out.push(v);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn linear_spans_the_range_with_zero_in_the_middle() {
        let v = TargetSpec::Linear.desired(-0.111, 0.111).unwrap();
        assert_eq!(v.len(), 43);
        assert_eq!((v[0], v[42]), (-0.111, 0.111));
        assert!(v[21].abs() < 1e-15);
        assert!(v.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn nonlinear_is_denser_near_zero() {
        let v = TargetSpec::Nonlinear { exponent: 2.0 }.desired(-0.1, 0.2).unwrap();
        assert_eq!((v[0], v[21], v[42]), (-0.1, 0.0, 0.2));
        assert!(v[22] - v[21] < v[42] - v[41]);
        assert!(v.windows(2).all(|w| w[1] > w[0]));
    }

    #[test]
    fn file_rules() {
        let list: Vec<String> = (0..43i32).map(|i| format!("\"{} mm/s\"", i - 21)).collect();
        let ok = format!("velocities = [{}]", list.join(", "));
        let v = parse_file(&ok, Path::new("t.toml")).unwrap();
        assert_eq!(v[0], -0.021);
        let short = "velocities = [\"1 mm/s\"]";
        let e = parse_file(short, Path::new("t.toml")).unwrap_err().to_string();
        assert!(e.contains("key velocities") && e.contains("got 1"), "{e}");
        let unsorted = ok.replacen("\"-21 mm/s\"", "\"5 mm/s\"", 1);
        let e = parse_file(&unsorted, Path::new("t.toml")).unwrap_err().to_string();
        assert!(e.contains("key velocities[1]") && e.contains("sorted"), "{e}");
        let e = parse_file("velocity = []", Path::new("t.toml")).unwrap_err().to_string();
        assert!(e.contains("unknown key"), "{e}");
    }
}
