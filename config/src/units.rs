//! Unit strings at the file edges → SI numbers.
//!
//! Rig and experiment files may write quantities the way a researcher reads them
//! (`"15.44 cm^2"`, `"210 bar"`, `"600 rpm"`, `"m^3/(s*Pa^0.5)"`); everything inside
//! the program is SI. This module is the only place where that conversion happens,
//! so the rest of the code never sees a unit.
//!
//! A quantity string is a number followed by a unit expression:
//!
//! ```text
//! quantity := number [unit]            "15.44 cm^2", "1.3e9 Pa", "-1 bar", "0.64"
//! unit     := factor (("*" | "·" | "/") factor)*        left to right: N*s/m = (N*s)/m
//! factor   := atom ["^" exponent | "²" | "³"]           cm^3, Pa^0.5, s^-1, m^(1/2)
//! atom     := [prefix] name | "(" unit ")" | "1"         1/s, m^3/(s*Pa)
//! ```
//!
//! Names: `m g s min h A V N Pa bar L l Hz rev rad deg rpm %`; the SI prefixes
//! `T G M k h d c m u µ n p` apply to every name except `min h rev deg rpm %`
//! (`kg`, `mm`, `ms`, `mA`, `kN`, `MPa`, `mbar`, `mL` are prefix + name).
//!
//! **Angles.** A revolution is a unit of the dimensionless angle: `600 rpm` =
//! `10 rev/s` = `10 1/s` for a shaft speed, and `"2.5 cm^3/rev"` is 2.5e-6 m³ (per
//! revolution). The parser still tracks the angle so that `rad` and `rev` are not
//! confused: `rad` = 1/(2π) rev, `deg` = 1/360 rev, `Hz` = 1 rev/s. Each [`Kind`] has a
//! native angle unit — revolutions for shaft speeds and displacements, radians for
//! natural frequencies ω — and a value written without an angle (`"2000 1/s"`) is taken
//! in that native unit.
//!
//! **Exactness.** Powers of ten (prefixes, `bar`, `L`) are applied to the decimal
//! text, so `"15.44 cm^2"` gives exactly the `f64` of the literal `15.44e-4` and
//! `"125 bar"` exactly `125e5`: a rig file written in practical units compares equal
//! to the SI numbers of MODEL.md.

use std::f64::consts::TAU;
use std::fmt;

/// Number of base dimensions tracked: metre, kilogram, second, ampere, angle.
const N_BASE: usize = 5;
/// Index of the angle exponent (the others are m, kg, s, A in that order).
const ANGLE: usize = 4;
const BASE_NAMES: [&str; N_BASE] = ["m", "kg", "s", "A", "rev"];

/// A physical dimension: exponents of metre, kilogram, second, ampere and angle.
///
/// Exponents are kept in sixths so that square and cube roots (`Pa^0.5` in an
/// orifice coefficient) stay exact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Dim {
    sixths: [i32; N_BASE],
}

impl Dim {
    /// A plain number.
    pub const NONE: Dim = Dim { sixths: [0; N_BASE] };

    /// Dimension from whole exponents of m, kg, s, A and angle (rev).
    pub const fn new(m: i32, kg: i32, s: i32, a: i32, angle: i32) -> Dim {
        Dim { sixths: [6 * m, 6 * kg, 6 * s, 6 * a, 6 * angle] }
    }

    fn mul(self, o: Dim) -> Dim {
        let mut d = self;
        for i in 0..N_BASE {
            d.sixths[i] += o.sixths[i];
        }
        d
    }

    fn div(self, o: Dim) -> Dim {
        let mut d = self;
        for i in 0..N_BASE {
            d.sixths[i] -= o.sixths[i];
        }
        d
    }

    /// Raise to the power p; `None` if an exponent would not be a multiple of 1/6.
    fn pow(self, p: f64) -> Option<Dim> {
        let mut d = self;
        for e in d.sixths.iter_mut() {
            let x = *e as f64 * p;
            let r = x.round();
            if (x - r).abs() > 1e-9 || r.abs() > 1e6 {
                return None;
            }
            *e = r as i32;
        }
        Some(d)
    }

    /// Angle exponent (whole revolutions to the power n; in sixths).
    fn angle_sixths(self) -> i32 {
        self.sixths[ANGLE]
    }

    /// The same dimension with the angle removed (angles are dimensionless).
    pub fn without_angle(self) -> Dim {
        let mut d = self;
        d.sixths[ANGLE] = 0;
        d
    }

    /// True for a plain number (angles count as dimensioned here).
    pub fn is_none(self) -> bool {
        self == Dim::NONE
    }

    /// Human description: the first [`Kind`] with this dimension ("a pressure"), or
    /// the SI base units ("a quantity in kg*m^2").
    pub fn describe(self) -> String {
        if let Some(k) = Kind::ALL.iter().find(|k| k.dim() == self) {
            return k.description().to_string();
        }
        if let Some(k) = Kind::ALL.iter().find(|k| k.dim().without_angle() == self && k.dim() != self) {
            return k.description().to_string();
        }
        format!("a quantity in {self}")
    }
}

impl fmt::Display for Dim {
    /// SI base units, e.g. `m^-1*kg*s^-2` for a pressure, `1` for a plain number.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        for (i, &e) in self.sixths.iter().enumerate() {
            if e == 0 {
                continue;
            }
            let name = BASE_NAMES[i];
            let exp = if e % 6 == 0 {
                (e / 6).to_string()
            } else if e % 3 == 0 {
                format!("{}", e as f64 / 6.0)
            } else {
                let g = gcd(e.unsigned_abs(), 6) as i32;
                format!("({}/{})", e / g, 6 / g)
            };
            if exp == "1" {
                parts.push(name.to_string());
            } else {
                parts.push(format!("{name}^{exp}"));
            }
        }
        if parts.is_empty() {
            write!(f, "1")
        } else {
            write!(f, "{}", parts.join("*"))
        }
    }
}

fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 {
        a
    } else {
        gcd(b, a % b)
    }
}

/// What a field of a rig file measures: fixes the expected dimension, the native
/// angle unit and the example quoted in error messages.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Kind {
    /// Plain number [-] (c_d, f, ζ, α, K_p); `%` allowed.
    Dimensionless,
    /// Pressure, gauge [Pa].
    Pressure,
    /// Length [m].
    Length,
    /// Area [m²].
    Area,
    /// Volume [m³].
    Volume,
    /// Mass [kg].
    Mass,
    /// Density [kg/m³].
    Density,
    /// Force [N].
    Force,
    /// Duration [s].
    Time,
    /// Velocity [m/s].
    Velocity,
    /// Rate or gain per second [1/s] (K_v, K_i).
    Rate,
    /// Natural frequency ω [rad/s].
    AngularFrequency,
    /// Shaft speed [rev/s].
    RotationalSpeed,
    /// Pump displacement [m³/rev].
    Displacement,
    /// Volume flow [m³/s].
    Flow,
    /// Laminar leakage coefficient [m³/(s·Pa)].
    LaminarCoefficient,
    /// Turbulent orifice / check-valve coefficient [m³/(s·Pa^0.5)].
    OrificeCoefficient,
    /// Stiffness [N/m] (LuGre σ0).
    Stiffness,
    /// Viscous damping [N·s/m] (LuGre σ1, σ2).
    Damping,
    /// Voltage [V].
    Voltage,
    /// Electric current [A].
    Current,
    /// Electric resistance [Ω], written `ohm` (shunt resistors of current inputs).
    Resistance,
    /// Rate of change of a force [N/s] (force ramps).
    ForceRate,
}

/// Native angle unit of a kind whose dimension contains an angle.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum AngleUnit {
    Rev,
    Rad,
}

impl Kind {
    /// Every kind, in the order [`Dim::describe`] searches.
    pub const ALL: [Kind; 23] = [
        Kind::Dimensionless,
        Kind::Pressure,
        Kind::Length,
        Kind::Area,
        Kind::Volume,
        Kind::Mass,
        Kind::Density,
        Kind::Force,
        Kind::Time,
        Kind::Velocity,
        Kind::Rate,
        Kind::RotationalSpeed,
        Kind::AngularFrequency,
        Kind::Displacement,
        Kind::Flow,
        Kind::LaminarCoefficient,
        Kind::OrificeCoefficient,
        Kind::Stiffness,
        Kind::Damping,
        Kind::Voltage,
        Kind::Current,
        Kind::Resistance,
        Kind::ForceRate,
    ];

    /// The dimension a value of this kind must have.
    pub fn dim(self) -> Dim {
        match self {
            Kind::Dimensionless => Dim::NONE,
            Kind::Pressure => Dim::new(-1, 1, -2, 0, 0),
            Kind::Length => Dim::new(1, 0, 0, 0, 0),
            Kind::Area => Dim::new(2, 0, 0, 0, 0),
            Kind::Volume => Dim::new(3, 0, 0, 0, 0),
            Kind::Mass => Dim::new(0, 1, 0, 0, 0),
            Kind::Density => Dim::new(-3, 1, 0, 0, 0),
            Kind::Force => Dim::new(1, 1, -2, 0, 0),
            Kind::Time => Dim::new(0, 0, 1, 0, 0),
            Kind::Velocity => Dim::new(1, 0, -1, 0, 0),
            Kind::Rate => Dim::new(0, 0, -1, 0, 0),
            Kind::AngularFrequency | Kind::RotationalSpeed => Dim::new(0, 0, -1, 0, 1),
            Kind::Displacement => Dim::new(3, 0, 0, 0, -1),
            Kind::Flow => Dim::new(3, 0, -1, 0, 0),
            Kind::LaminarCoefficient => Dim::new(4, -1, 1, 0, 0),
            // m³/(s·Pa^0.5) = m^3.5 · kg^-0.5 · s^0
            Kind::OrificeCoefficient => Dim { sixths: [21, -3, 0, 0, 0] },
            Kind::Stiffness => Dim::new(0, 1, -2, 0, 0),
            Kind::Damping => Dim::new(0, 1, -1, 0, 0),
            Kind::Voltage => Dim::new(2, 1, -3, -1, 0),
            Kind::Current => Dim::new(0, 0, 0, 1, 0),
            Kind::Resistance => Dim::new(2, 1, -3, -2, 0),
            Kind::ForceRate => Dim::new(1, 1, -3, 0, 0),
        }
    }

    fn angle_unit(self) -> AngleUnit {
        match self {
            Kind::AngularFrequency => AngleUnit::Rad,
            _ => AngleUnit::Rev,
        }
    }

    /// "an area", "a pressure": what the field measures, for messages.
    pub fn description(self) -> &'static str {
        match self {
            Kind::Dimensionless => "a plain number",
            Kind::Pressure => "a pressure",
            Kind::Length => "a length",
            Kind::Area => "an area",
            Kind::Volume => "a volume",
            Kind::Mass => "a mass",
            Kind::Density => "a density",
            Kind::Force => "a force",
            Kind::Time => "a duration",
            Kind::Velocity => "a velocity",
            Kind::Rate => "a rate",
            Kind::AngularFrequency => "an angular frequency",
            Kind::RotationalSpeed => "a rotational speed",
            Kind::Displacement => "a displacement per revolution",
            Kind::Flow => "a volume flow",
            Kind::LaminarCoefficient => "a laminar flow coefficient",
            Kind::OrificeCoefficient => "an orifice flow coefficient",
            Kind::Stiffness => "a stiffness",
            Kind::Damping => "a damping coefficient",
            Kind::Voltage => "a voltage",
            Kind::Current => "a current",
            Kind::Resistance => "a resistance",
            Kind::ForceRate => "a force rate",
        }
    }

    /// Example values quoted in error messages (valid input for this kind).
    pub fn example(self) -> &'static str {
        match self {
            Kind::Dimensionless => "0.64 or \"64 %\"",
            Kind::Pressure => "\"210 bar\" or \"2.1e7 Pa\"",
            Kind::Length => "\"200 mm\" or \"0.2 m\"",
            Kind::Area => "\"15.44 cm^2\"",
            Kind::Volume => "\"68 cm^3\" or \"6.8e-5 m^3\"",
            Kind::Mass => "\"27 kg\"",
            Kind::Density => "\"870 kg/m^3\"",
            Kind::Force => "\"50 kN\"",
            Kind::Time => "\"10 ms\"",
            Kind::Velocity => "\"0.05 m/s\"",
            Kind::Rate => "\"2.75 1/s\"",
            Kind::AngularFrequency => "\"2000 rad/s\"",
            Kind::RotationalSpeed => "\"600 rpm\" or \"10 rev/s\"",
            Kind::Displacement => "\"2.5 cm^3/rev\"",
            Kind::Flow => "\"20 L/min\" or \"3.3e-4 m^3/s\"",
            Kind::LaminarCoefficient => "\"1e-16 m^3/(s*Pa)\"",
            Kind::OrificeCoefficient => "\"7.5e-7 m^3/(s*Pa^0.5)\"",
            Kind::Stiffness => "\"5e6 N/m\"",
            Kind::Damping => "\"1743.89 N*s/m\"",
            Kind::Voltage => "\"24 V\"",
            Kind::Current => "\"20 mA\"",
            Kind::Resistance => "\"250 ohm\"",
            Kind::ForceRate => "\"100 N/s\"",
        }
    }

    /// The SI unit the program stores (what a bare TOML number means).
    pub fn si_unit(self) -> &'static str {
        match self {
            Kind::Dimensionless => "1",
            Kind::Pressure => "Pa",
            Kind::Length => "m",
            Kind::Area => "m^2",
            Kind::Volume => "m^3",
            Kind::Mass => "kg",
            Kind::Density => "kg/m^3",
            Kind::Force => "N",
            Kind::Time => "s",
            Kind::Velocity => "m/s",
            Kind::Rate => "1/s",
            Kind::AngularFrequency => "rad/s",
            Kind::RotationalSpeed => "rev/s",
            Kind::Displacement => "m^3/rev",
            Kind::Flow => "m^3/s",
            Kind::LaminarCoefficient => "m^3/(s*Pa)",
            Kind::OrificeCoefficient => "m^3/(s*Pa^0.5)",
            Kind::Stiffness => "N/m",
            Kind::Damping => "N*s/m",
            Kind::Voltage => "V",
            Kind::Current => "A",
            Kind::Resistance => "ohm",
            Kind::ForceRate => "N/s",
        }
    }

    /// `an area (e.g. "15.44 cm^2")`: the phrase error messages use after "expected".
    pub fn expectation(self) -> String {
        format!("{} (e.g. {})", self.description(), self.example())
    }
}

/// Why a quantity string could not be converted.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UnitError {
    /// The text does not start with a number.
    #[error("{input:?} does not start with a number")]
    NoNumber {
        /// The text as given.
        input: String,
    },
    /// Malformed unit expression.
    #[error("cannot read the unit of {input:?}: {reason}")]
    Syntax {
        /// The text as given.
        input: String,
        /// What is wrong, in words.
        reason: String,
    },
    /// A unit name this parser does not know.
    #[error("unknown unit {unit:?} in {input:?}")]
    UnknownUnit {
        /// The text as given.
        input: String,
        /// The unknown name.
        unit: String,
    },
    /// A string with a bare number where the kind needs a unit.
    #[error("{input:?} has no unit; expected {}", expected.expectation())]
    NoUnit {
        /// The text as given.
        input: String,
        /// What the field measures.
        expected: Kind,
    },
    /// The unit has the wrong dimension for the field.
    #[error("{input:?} is {}, expected {}", got.describe(), expected.expectation())]
    Mismatch {
        /// The text as given.
        input: String,
        /// What the field measures.
        expected: Kind,
        /// The dimension found.
        got: Dim,
    },
    /// The value is NaN or infinite (overflow of the number or its prefix).
    #[error("{input:?} is not a finite number")]
    NotFinite {
        /// The text as given.
        input: String,
    },
}

/// A parsed quantity in SI (angles in revolutions) with its dimension.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quantity {
    /// Value in SI base units (angles in revolutions).
    pub value: f64,
    /// Its dimension.
    pub dim: Dim,
}

/// Scale of a unit, kept apart so powers of ten stay exact: 10^dec · other · (2π)^two_pi.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Scale {
    dec: i32,
    other: f64,
    two_pi: f64,
}

impl Scale {
    const ONE: Scale = Scale { dec: 0, other: 1.0, two_pi: 0.0 };

    fn mul(self, o: Scale) -> Scale {
        Scale { dec: self.dec + o.dec, other: self.other * o.other, two_pi: self.two_pi + o.two_pi }
    }

    fn div(self, o: Scale) -> Scale {
        Scale { dec: self.dec - o.dec, other: self.other / o.other, two_pi: self.two_pi - o.two_pi }
    }

    fn pow(self, p: f64) -> Scale {
        let d = self.dec as f64 * p;
        let (dec, rest) = if d == d.round() && d.abs() < 1e4 { (d as i32, 1.0) } else { (0, 10f64.powf(d)) };
        let other = if p == p.round() && p.abs() < 64.0 { self.other.powi(p as i32) } else { self.other.powf(p) };
        Scale { dec, other: other * rest, two_pi: self.two_pi * p }
    }
}

/// A unit name of the table: its scale, its dimension, and whether prefixes apply.
struct UnitDef {
    name: &'static str,
    scale: Scale,
    dim: Dim,
    prefixable: bool,
}

const fn dec(d: i32) -> Scale {
    Scale { dec: d, other: 1.0, two_pi: 0.0 }
}

const fn by(other: f64) -> Scale {
    Scale { dec: 0, other, two_pi: 0.0 }
}

const UNITS: &[UnitDef] = &[
    UnitDef { name: "m", scale: dec(0), dim: Dim::new(1, 0, 0, 0, 0), prefixable: true },
    UnitDef { name: "g", scale: dec(-3), dim: Dim::new(0, 1, 0, 0, 0), prefixable: true },
    UnitDef { name: "s", scale: dec(0), dim: Dim::new(0, 0, 1, 0, 0), prefixable: true },
    UnitDef { name: "min", scale: by(60.0), dim: Dim::new(0, 0, 1, 0, 0), prefixable: false },
    UnitDef { name: "h", scale: by(3600.0), dim: Dim::new(0, 0, 1, 0, 0), prefixable: false },
    UnitDef { name: "A", scale: dec(0), dim: Dim::new(0, 0, 0, 1, 0), prefixable: true },
    UnitDef { name: "V", scale: dec(0), dim: Dim::new(2, 1, -3, -1, 0), prefixable: true },
    UnitDef { name: "ohm", scale: dec(0), dim: Dim::new(2, 1, -3, -2, 0), prefixable: true },
    UnitDef { name: "N", scale: dec(0), dim: Dim::new(1, 1, -2, 0, 0), prefixable: true },
    UnitDef { name: "Pa", scale: dec(0), dim: Dim::new(-1, 1, -2, 0, 0), prefixable: true },
    UnitDef { name: "bar", scale: dec(5), dim: Dim::new(-1, 1, -2, 0, 0), prefixable: true },
    UnitDef { name: "L", scale: dec(-3), dim: Dim::new(3, 0, 0, 0, 0), prefixable: true },
    UnitDef { name: "l", scale: dec(-3), dim: Dim::new(3, 0, 0, 0, 0), prefixable: true },
    UnitDef { name: "Hz", scale: dec(0), dim: Dim::new(0, 0, -1, 0, 1), prefixable: true },
    UnitDef { name: "rev", scale: dec(0), dim: Dim::new(0, 0, 0, 0, 1), prefixable: false },
    UnitDef {
        name: "rad",
        scale: Scale { dec: 0, other: 1.0, two_pi: -1.0 },
        dim: Dim::new(0, 0, 0, 0, 1),
        prefixable: true,
    },
    UnitDef { name: "deg", scale: by(1.0 / 360.0), dim: Dim::new(0, 0, 0, 0, 1), prefixable: false },
    UnitDef { name: "rpm", scale: by(1.0 / 60.0), dim: Dim::new(0, 0, -1, 0, 1), prefixable: false },
    UnitDef { name: "%", scale: dec(-2), dim: Dim::NONE, prefixable: false },
];

const PREFIXES: &[(&str, i32)] = &[
    ("T", 12),
    ("G", 9),
    ("M", 6),
    ("k", 3),
    ("h", 2),
    ("d", -1),
    ("c", -2),
    ("m", -3),
    ("u", -6),
    ("µ", -6),
    ("μ", -6),
    ("n", -9),
    ("p", -12),
];

/// Scale and dimension of one unit name, with an optional SI prefix.
fn lookup(name: &str) -> Option<(Scale, Dim)> {
    if let Some(u) = UNITS.iter().find(|u| u.name == name) {
        return Some((u.scale, u.dim));
    }
    for &(p, e) in PREFIXES {
        if let Some(rest) = name.strip_prefix(p) {
            if let Some(u) = UNITS.iter().find(|u| u.name == rest && u.prefixable) {
                return Some((u.scale.mul(dec(e)), u.dim));
            }
        }
    }
    None
}

/// Recursive-descent parser of a unit expression.
struct UnitParser<'a> {
    input: &'a str,
    chars: Vec<char>,
    pos: usize,
}

impl UnitParser<'_> {
    fn syntax(&self, reason: impl Into<String>) -> UnitError {
        UnitError::Syntax { input: self.input.to_string(), reason: reason.into() }
    }

    fn skip_ws(&mut self) {
        while self.pos < self.chars.len() && self.chars[self.pos].is_whitespace() {
            self.pos += 1;
        }
    }

    fn peek(&mut self) -> Option<char> {
        self.skip_ws();
        self.chars.get(self.pos).copied()
    }

    fn expr(&mut self) -> Result<(Scale, Dim), UnitError> {
        let (mut s, mut d) = self.factor()?;
        loop {
            match self.peek() {
                Some('*') | Some('·') | Some('⋅') => {
                    self.pos += 1;
                    let (s2, d2) = self.factor()?;
                    s = s.mul(s2);
                    d = d.mul(d2);
                }
                Some('/') => {
                    self.pos += 1;
                    let (s2, d2) = self.factor()?;
                    s = s.div(s2);
                    d = d.div(d2);
                }
                _ => return Ok((s, d)),
            }
        }
    }

    fn factor(&mut self) -> Result<(Scale, Dim), UnitError> {
        let (s, d) = self.atom()?;
        let p = match self.chars.get(self.pos).copied() {
            Some('²') => {
                self.pos += 1;
                Some(2.0)
            }
            Some('³') => {
                self.pos += 1;
                Some(3.0)
            }
            _ => {
                if self.peek() == Some('^') {
                    self.pos += 1;
                    Some(self.exponent()?)
                } else {
                    None
                }
            }
        };
        match p {
            None => Ok((s, d)),
            Some(p) => {
                let d = d.pow(p).ok_or_else(|| self.syntax(format!("exponent {p} is not a multiple of 1/6")))?;
                Ok((s.pow(p), d))
            }
        }
    }

    /// `2`, `-1`, `0.5`, `(1/2)`, `(-3)`.
    fn exponent(&mut self) -> Result<f64, UnitError> {
        if self.peek() == Some('(') {
            self.pos += 1;
            let a = self.signed_number()?;
            let v = if self.peek() == Some('/') {
                self.pos += 1;
                let b = self.signed_number()?;
                if b == 0.0 {
                    return Err(self.syntax("division by zero in an exponent"));
                }
                a / b
            } else {
                a
            };
            if self.peek() != Some(')') {
                return Err(self.syntax("missing ')' after the exponent"));
            }
            self.pos += 1;
            Ok(v)
        } else {
            self.signed_number()
        }
    }

    fn signed_number(&mut self) -> Result<f64, UnitError> {
        self.skip_ws();
        let start = self.pos;
        if matches!(self.chars.get(self.pos), Some('-') | Some('+')) {
            self.pos += 1;
        }
        while self.pos < self.chars.len() && (self.chars[self.pos].is_ascii_digit() || self.chars[self.pos] == '.') {
            self.pos += 1;
        }
        let text: String = self.chars[start..self.pos].iter().collect();
        text.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| self.syntax(format!("expected an exponent at {:?}", self.rest_from(start))))
    }

    fn rest_from(&self, start: usize) -> String {
        self.chars[start.min(self.chars.len())..].iter().collect()
    }

    fn atom(&mut self) -> Result<(Scale, Dim), UnitError> {
        match self.peek() {
            None => Err(self.syntax("a unit is missing at the end")),
            Some('(') => {
                self.pos += 1;
                let r = self.expr()?;
                if self.peek() != Some(')') {
                    return Err(self.syntax("missing ')'"));
                }
                self.pos += 1;
                Ok(r)
            }
            Some('1') => {
                self.pos += 1;
                if self.chars.get(self.pos).is_some_and(|c| c.is_ascii_digit() || *c == '.') {
                    return Err(self.syntax("only the number 1 may stand for a unit (as in 1/s)"));
                }
                Ok((Scale::ONE, Dim::NONE))
            }
            Some('%') => {
                self.pos += 1;
                Ok(lookup("%").expect("% is in the table"))
            }
            Some('°') => {
                self.pos += 1;
                Ok(lookup("deg").expect("deg is in the table"))
            }
            Some(c) if c.is_alphabetic() => {
                let start = self.pos;
                while self.pos < self.chars.len() && self.chars[self.pos].is_alphabetic() {
                    self.pos += 1;
                }
                let name: String = self.chars[start..self.pos].iter().collect();
                lookup(&name).ok_or_else(|| UnitError::UnknownUnit { input: self.input.to_string(), unit: name })
            }
            Some(c) => Err(self.syntax(format!("unexpected {c:?} at {:?}", self.rest_from(self.pos)))),
        }
    }
}

/// A quantity string split into its number text and its unit scale.
struct Parsed {
    /// Decimal mantissa text without exponent (`"-15.44"`).
    mantissa: String,
    /// Decimal exponent written with the number (`9` in `1.3e9`).
    exp10: i32,
    scale: Scale,
    dim: Dim,
    has_unit: bool,
}

impl Parsed {
    /// Value with extra angle factor: powers of ten applied to the decimal text first.
    fn value(&self, extra_two_pi: f64) -> f64 {
        let e = self.exp10 as i64 + self.scale.dec as i64;
        let base: f64 = format!("{}e{}", self.mantissa, e).parse().unwrap_or(f64::NAN);
        let mut v = base * self.scale.other;
        let tp = self.scale.two_pi + extra_two_pi;
        if tp != 0.0 {
            v *= TAU.powf(tp);
        }
        v
    }
}

fn parse_parts(input: &str) -> Result<Parsed, UnitError> {
    let s = input.trim();
    let b = s.as_bytes();
    let mut i = 0;
    if i < b.len() && (b[i] == b'-' || b[i] == b'+') {
        i += 1;
    }
    let digits_start = i;
    while i < b.len() && b[i].is_ascii_digit() {
        i += 1;
    }
    let mut n_digits = i - digits_start;
    if i < b.len() && b[i] == b'.' {
        i += 1;
        let f = i;
        while i < b.len() && b[i].is_ascii_digit() {
            i += 1;
        }
        n_digits += i - f;
    }
    if n_digits == 0 {
        return Err(UnitError::NoNumber { input: input.to_string() });
    }
    let mantissa = s[..i].to_string();
    let mut exp10: i32 = 0;
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        let mut j = i + 1;
        if j < b.len() && (b[j] == b'-' || b[j] == b'+') {
            j += 1;
        }
        let ds = j;
        while j < b.len() && b[j].is_ascii_digit() {
            j += 1;
        }
        if j > ds {
            exp10 = s[i + 1..j]
                .parse::<i32>()
                .ok()
                .filter(|e| e.abs() < 100_000)
                .ok_or_else(|| UnitError::NotFinite { input: input.to_string() })?;
            i = j;
        }
    }
    let rest = s[i..].trim();
    if rest.is_empty() {
        return Ok(Parsed { mantissa, exp10, scale: Scale::ONE, dim: Dim::NONE, has_unit: false });
    }
    let mut p = UnitParser { input, chars: rest.chars().collect(), pos: 0 };
    let (scale, dim) = p.expr()?;
    p.skip_ws();
    if p.pos < p.chars.len() {
        let tail = p.rest_from(p.pos);
        return Err(p.syntax(format!("unexpected {tail:?} after the unit")));
    }
    Ok(Parsed { mantissa, exp10, scale, dim, has_unit: true })
}

/// Parse a quantity string into SI (angles in revolutions) and its dimension.
///
/// Use [`parse_as`] for a field of known kind: it also checks the dimension.
pub fn parse(input: &str) -> Result<Quantity, UnitError> {
    let p = parse_parts(input)?;
    let value = p.value(0.0);
    if !value.is_finite() {
        return Err(UnitError::NotFinite { input: input.to_string() });
    }
    Ok(Quantity { value, dim: p.dim })
}

/// Parse a quantity string for a field of `kind` and return its value in the kind's
/// SI unit ([`Kind::si_unit`]).
///
/// A string without a unit is accepted only for [`Kind::Dimensionless`] (a bare
/// number in SI is a TOML number, not a string). A value without an angle where the
/// kind has one (`"10 1/s"` for a shaft speed) is taken in the kind's native angle
/// unit.
pub fn parse_as(input: &str, kind: Kind) -> Result<f64, UnitError> {
    let p = parse_parts(input)?;
    let want = kind.dim();
    if !p.has_unit && kind != Kind::Dimensionless {
        return Err(UnitError::NoUnit { input: input.to_string(), expected: kind });
    }
    let extra_two_pi = if p.dim == want {
        match kind.angle_unit() {
            // Native unit rad = rev/(2π): a value in rev^a is (2π)^a times larger in rad^a.
            AngleUnit::Rad => want.angle_sixths() as f64 / 6.0,
            AngleUnit::Rev => 0.0,
        }
    } else if want.angle_sixths() != 0 && p.dim == want.without_angle() {
        0.0
    } else {
        return Err(UnitError::Mismatch { input: input.to_string(), expected: kind, got: p.dim });
    };
    let v = p.value(extra_two_pi);
    if !v.is_finite() {
        return Err(UnitError::NotFinite { input: input.to_string() });
    }
    Ok(v)
}

/// Express an SI value of `kind` in another unit, for reports (`to_unit(3.3e-4,
/// Kind::Flow, "L/min")` ≈ 20).
pub fn to_unit(si: f64, kind: Kind, unit: &str) -> Result<f64, UnitError> {
    let one = parse_as(&format!("1 {unit}"), kind)?;
    Ok(si / one)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn q(s: &str, k: Kind) -> f64 {
        parse_as(s, k).unwrap_or_else(|e| panic!("{s}: {e}"))
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
    }

    #[test]
    fn rig_file_units_are_exact_where_decimal() {
        assert_eq!(q("15.44 cm^2", Kind::Area), 15.44e-4);
        assert_eq!(q("7.07 cm^2", Kind::Area), 7.07e-4);
        assert_eq!(q("68 cm^3", Kind::Volume), 6.8e-5);
        assert_eq!(q("6.8e-5 m^3", Kind::Volume), 6.8e-5);
        assert_eq!(q("200 mm", Kind::Length), 0.2);
        assert_eq!(q("0.2 m", Kind::Length), 0.2);
        assert_eq!(q("6.3 mm", Kind::Length), 0.0063);
        assert_eq!(q("0.45 mm", Kind::Length), 0.00045);
        assert_eq!(q("1.3e9 Pa", Kind::Pressure), 1.3e9);
        assert_eq!(q("13000 bar", Kind::Pressure), 1.3e9);
        assert_eq!(q("125 bar", Kind::Pressure), 125e5);
        assert_eq!(q("0.2 bar", Kind::Pressure), 0.2e5);
        assert_eq!(q("0.02 bar", Kind::Pressure), 2000.0);
        assert_eq!(q("-1 bar", Kind::Pressure), -1e5);
        assert_eq!(q("2 bar", Kind::Pressure), 2e5);
        assert_eq!(q("250 kPa", Kind::Pressure), 2.5e5);
        assert_eq!(q("25 MPa", Kind::Pressure), 2.5e7);
        assert_eq!(q("100 mbar", Kind::Pressure), 1e4);
        assert_eq!(q("870 kg/m^3", Kind::Density), 870.0);
        assert_eq!(q("27 kg", Kind::Mass), 27.0);
        assert_eq!(q("500 g", Kind::Mass), 0.5);
        assert_eq!(q("50 kN", Kind::Force), 5e4);
        assert_eq!(q("-50 kN", Kind::Force), -5e4);
        assert_eq!(q("798.96 N", Kind::Force), 798.96);
        assert_eq!(q("10 ms", Kind::Time), 0.010);
        assert_eq!(q("1.5 ms", Kind::Time), 0.0015);
        assert_eq!(q("67 ms", Kind::Time), 0.067);
        assert_eq!(q("1 s", Kind::Time), 1.0);
        assert_eq!(q("0.05 m/s", Kind::Velocity), 0.05);
        assert_eq!(q("2.75 1/s", Kind::Rate), 2.75);
        assert_eq!(q("2.75 s^-1", Kind::Rate), 2.75);
        assert_eq!(q("5e6 N/m", Kind::Stiffness), 5e6);
        assert_eq!(q("1743.89 N*s/m", Kind::Damping), 1743.89);
        assert_eq!(q("0.1 N·s/m", Kind::Damping), 0.1);
        assert_eq!(q("1e-16 m^3/(s*Pa)", Kind::LaminarCoefficient), 1e-16);
        assert_eq!(q("1e-9 m^3/(s*Pa)", Kind::LaminarCoefficient), 1e-9);
        assert_eq!(q("7.5e-7 m^3/(s*Pa^0.5)", Kind::OrificeCoefficient), 7.5e-7);
        assert_eq!(q("2.970e-7 m^3/(s*Pa^(1/2))", Kind::OrificeCoefficient), 2.970e-7);
        assert_eq!(q("2.5 cm^3/rev", Kind::Displacement), 2.5e-6);
        assert_eq!(q("2.5 cm³/rev", Kind::Displacement), 2.5e-6);
        assert_eq!(q("2.5 cm^3", Kind::Displacement), 2.5e-6);
        assert_eq!(q("20 mA", Kind::Current), 0.02);
        assert_eq!(q("250 ohm", Kind::Resistance), 250.0);
        assert_eq!(q("1.5 kohm", Kind::Resistance), 1500.0);
        assert_eq!(q("24 V", Kind::Voltage), 24.0);
        assert_eq!(q("10 V", Kind::Voltage), 10.0);
        assert_eq!(q("0.64", Kind::Dimensionless), 0.64);
        assert_eq!(q("64 %", Kind::Dimensionless), 0.64);
        assert_eq!(q("1", Kind::Dimensionless), 1.0);
    }

    #[test]
    fn rotation_and_frequency() {
        assert_eq!(q("600 rpm", Kind::RotationalSpeed), 10.0);
        assert_eq!(q("10 rev/s", Kind::RotationalSpeed), 10.0);
        assert_eq!(q("10 1/s", Kind::RotationalSpeed), 10.0);
        assert_eq!(q("10 Hz", Kind::RotationalSpeed), 10.0);
        assert!(close(q("62.83185307179586 rad/s", Kind::RotationalSpeed), 10.0));
        assert_eq!(q("2000 rad/s", Kind::AngularFrequency), 2000.0);
        assert_eq!(q("206.9 rad/s", Kind::AngularFrequency), 206.9);
        assert_eq!(q("2000 1/s", Kind::AngularFrequency), 2000.0);
        assert!(close(q("50 Hz", Kind::AngularFrequency), 100.0 * std::f64::consts::PI));
        assert!(close(q("360 deg/s", Kind::AngularFrequency), TAU));
        assert!(close(q("1 cm^3/rad", Kind::Displacement), 1e-6 * TAU));
        assert_eq!(parse("600 rpm").unwrap().value, 10.0);
    }

    #[test]
    fn flows() {
        assert!(close(q("20 L/min", Kind::Flow), 20e-3 / 60.0));
        assert!(close(q("0.1 l/min", Kind::Flow), 0.1e-3 / 60.0));
        assert_eq!(q("6.3e-4 m^3/s", Kind::Flow), 6.3e-4);
        assert_eq!(q("1 L/s", Kind::Flow), 1e-3);
        assert!(close(q("1 mL/min", Kind::Flow), 1e-6 / 60.0));
        assert!(close(q("3.6 m^3/h", Kind::Flow), 1e-3));
    }

    #[test]
    fn whitespace_and_forms() {
        assert_eq!(q("  15.44cm^2 ", Kind::Area), 15.44e-4);
        assert_eq!(q("1e-16 m^3 / ( s * Pa )", Kind::LaminarCoefficient), 1e-16);
        assert_eq!(q("+3 bar", Kind::Pressure), 3e5);
        assert_eq!(q(".5 bar", Kind::Pressure), 0.5e5);
        assert_eq!(q("5. bar", Kind::Pressure), 5e5);
        assert_eq!(q("1E3 Pa", Kind::Pressure), 1e3);
        assert_eq!(q("1 m²", Kind::Area), 1.0);
        assert_eq!(q("1 µm", Kind::Length), 1e-6);
        assert_eq!(q("1 um", Kind::Length), 1e-6);
    }

    #[test]
    fn dimension_mismatch_names_both_sides() {
        let e = parse_as("15 cm^2", Kind::Pressure).unwrap_err();
        let msg = e.to_string();
        assert!(matches!(e, UnitError::Mismatch { expected: Kind::Pressure, .. }), "{msg}");
        assert!(msg.contains("an area") && msg.contains("a pressure") && msg.contains("bar"), "{msg}");
        let e = parse_as("210 bar", Kind::Area).unwrap_err();
        assert!(e.to_string().contains("\"15.44 cm^2\""), "{e}");
        assert!(parse_as("2.75 Hz", Kind::Rate).is_err());
        assert!(parse_as("10 rad", Kind::Time).is_err());
        assert!(parse_as("1 m^3/(s*Pa)", Kind::OrificeCoefficient).is_err());
    }

    #[test]
    fn malformed_inputs_are_errors() {
        assert!(matches!(parse_as("bar", Kind::Pressure), Err(UnitError::NoNumber { .. })));
        assert!(matches!(parse_as("", Kind::Pressure), Err(UnitError::NoNumber { .. })));
        assert!(matches!(parse_as("nan bar", Kind::Pressure), Err(UnitError::NoNumber { .. })));
        assert!(matches!(parse_as("inf", Kind::Dimensionless), Err(UnitError::NoNumber { .. })));
        assert!(matches!(parse_as("125", Kind::Pressure), Err(UnitError::NoUnit { .. })));
        assert!(matches!(parse_as("12 furlong", Kind::Length), Err(UnitError::UnknownUnit { .. })));
        assert!(matches!(parse_as("12 kmin", Kind::Time), Err(UnitError::UnknownUnit { .. })));
        assert!(matches!(parse_as("12 krpm", Kind::RotationalSpeed), Err(UnitError::UnknownUnit { .. })));
        assert!(matches!(parse_as("1 m^", Kind::Length), Err(UnitError::Syntax { .. })));
        assert!(matches!(parse_as("1 cm^^2", Kind::Area), Err(UnitError::Syntax { .. })));
        assert!(matches!(parse_as("1 m^3/(s*Pa", Kind::LaminarCoefficient), Err(UnitError::Syntax { .. })));
        assert!(matches!(parse_as("1 m m", Kind::Area), Err(UnitError::Syntax { .. })));
        assert!(matches!(parse_as("1 m^0.1", Kind::Length), Err(UnitError::Syntax { .. })));
        assert!(matches!(parse_as("1e999 Pa", Kind::Pressure), Err(UnitError::NotFinite { .. })));
        assert!(parse_as("1e300 TPa^2", Kind::Pressure).is_err());
        assert!(matches!(parse_as("12 /s", Kind::Rate), Err(UnitError::Syntax { .. })));
        assert!(matches!(parse_as("1 2/s", Kind::Rate), Err(UnitError::Syntax { .. })));
    }

    #[test]
    fn dim_display_and_describe() {
        assert_eq!(Kind::Pressure.dim().to_string(), "m^-1*kg*s^-2");
        assert_eq!(Kind::OrificeCoefficient.dim().to_string(), "m^3.5*kg^-0.5");
        assert_eq!(Dim::NONE.to_string(), "1");
        assert_eq!(Kind::Area.dim().describe(), "an area");
        assert_eq!(Dim::new(0, 0, -1, 0, 1).describe(), "a rotational speed");
        assert_eq!(Dim::new(5, 0, 0, 0, 0).describe(), "a quantity in m^5");
        assert_eq!(parse("1 m^(1/3)").unwrap().dim.to_string(), "m^(1/3)");
    }

    #[test]
    fn every_si_unit_parses_as_its_kind() {
        for k in Kind::ALL {
            assert_eq!(q(&format!("1 {}", k.si_unit()), k), 1.0, "{k:?}");
        }
    }

    #[test]
    fn to_unit_for_reports() {
        assert!(close(to_unit(20e-3 / 60.0, Kind::Flow, "L/min").unwrap(), 20.0));
        assert!(close(to_unit(9.07e-4, Kind::Area, "cm^2").unwrap(), 9.07));
        assert!(close(to_unit(10.0, Kind::RotationalSpeed, "rpm").unwrap(), 600.0));
        assert!(close(to_unit(2000.0, Kind::AngularFrequency, "rad/s").unwrap(), 2000.0));
        assert!(to_unit(1.0, Kind::Flow, "bar").is_err());
    }

    const PREFIX_CASES: &[(&str, i32)] = &[
        ("", 0),
        ("G", 9),
        ("M", 6),
        ("k", 3),
        ("h", 2),
        ("d", -1),
        ("c", -2),
        ("m", -3),
        ("u", -6),
        ("µ", -6),
        ("n", -9),
    ];
    const UNIT_CASES: &[(&str, Kind, i32)] = &[
        ("m", Kind::Length, 0),
        ("Pa", Kind::Pressure, 0),
        ("bar", Kind::Pressure, 5),
        ("N", Kind::Force, 0),
        ("g", Kind::Mass, -3),
        ("s", Kind::Time, 0),
        ("V", Kind::Voltage, 0),
        ("A", Kind::Current, 0),
        ("L", Kind::Volume, -3),
    ];

    proptest! {
        /// value·prefix: "{m}e{x} {prefix}{unit}" is exactly the literal with the
        /// exponents added, for every prefixable unit.
        #[test]
        fn prefix_is_exact_power_of_ten(
            m in -1.0e6f64..1.0e6,
            x in -30i32..30,
            pi in 0..PREFIX_CASES.len(),
            ui in 0..UNIT_CASES.len(),
        ) {
            let (p, pe) = PREFIX_CASES[pi];
            let (u, kind, ue) = UNIT_CASES[ui];
            let text = format!("{m}e{x} {p}{u}");
            let want: f64 = format!("{m}e{}", x + pe + ue).parse().unwrap();
            prop_assert_eq!(parse_as(&text, kind).unwrap(), want);
        }

        /// Converting to a unit and parsing back returns the value.
        #[test]
        fn to_unit_round_trips(
            v in -1.0e9f64..1.0e9,
            ui in 0..6usize,
        ) {
            let cases = [
                ("L/min", Kind::Flow),
                ("cm^2", Kind::Area),
                ("bar", Kind::Pressure),
                ("rpm", Kind::RotationalSpeed),
                ("cm^3/rev", Kind::Displacement),
                ("N*s/m", Kind::Damping),
            ];
            let (u, kind) = cases[ui];
            let shown = to_unit(v, kind, u).unwrap();
            let back = parse_as(&format!("{shown:e} {u}"), kind).unwrap();
            prop_assert!((back - v).abs() <= 1e-12 * v.abs().max(1e-300), "{} -> {} -> {}", v, shown, back);
        }

        /// The SI unit of a kind after any finite number gives back that number exactly.
        #[test]
        fn si_unit_is_identity(v in proptest::num::f64::NORMAL, ki in 0..Kind::ALL.len()) {
            let kind = Kind::ALL[ki];
            let text = format!("{v:e} {}", kind.si_unit());
            prop_assert_eq!(parse_as(&text, kind).unwrap(), v);
        }

        /// Powers multiply dimensions: "1 m^n" is a length to the n.
        #[test]
        fn powers_scale_dimensions(n in -4i32..5, p in 0..PREFIX_CASES.len()) {
            let (pre, pe) = PREFIX_CASES[p];
            let got = parse(&format!("1 {pre}m^{n}")).unwrap();
            prop_assert_eq!(got.dim, Dim::new(n, 0, 0, 0, 0));
            let want: f64 = format!("1e{}", pe * n).parse().unwrap();
            prop_assert_eq!(got.value, want);
        }

        /// Arbitrary text never panics.
        #[test]
        fn never_panics(s in "\\PC{0,24}") {
            let _ = parse(&s);
            let _ = parse_as(&s, Kind::Pressure);
            let _ = parse_as(&s, Kind::AngularFrequency);
        }

        /// Arbitrary unit-like text never panics either.
        #[test]
        fn never_panics_unitlike(s in "[0-9.e+-]{0,6} ?[a-zA-Z%()^*/.0-9 -]{0,16}") {
            let _ = parse_as(&s, Kind::OrificeCoefficient);
        }
    }
}
