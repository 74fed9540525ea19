//! Raw electrical value → SI value, per channel, from the rig's [`SensorSpec`].
//!
//! Linear maps: 4–20 mA over `min..max` (raw in mA), 0–10 V over `min..max` (raw in
//! V). A current loop below 3.6 mA or above 21 mA is a wiring fault (NAMUR NE 43:
//! a healthy transmitter saturates at 3.8 and 20.5 mA), reported as a [`Fault`],
//! never as a number. A 0–10 V input cannot tell a broken wire from `min`; only a
//! non-finite reading or one outside −0.5..10.5 V is a fault there.

use config::rigfile::{SensorSpec, Signal};

/// A raw value that is not a measurement.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum Fault {
    /// Current below 3.6 mA: open loop (wire break) or dead transmitter.
    #[error("wire break: {raw} mA < 3.6 mA")]
    WireBreak {
        /// The raw value [mA].
        raw: f64,
    },
    /// Current above 21 mA, or voltage outside −0.5..10.5 V: short circuit or wiring.
    #[error("out of range: {raw} (short circuit or wiring fault)")]
    OutOfRange {
        /// The raw value [mA or V].
        raw: f64,
    },
    /// Not a number (the acquisition delivered garbage).
    #[error("not a finite reading")]
    NotFinite,
}

/// Why a channel cannot be calibrated.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("sensor {name:?} has no output signal in the rig file; cannot calibrate it")]
pub struct NoSignal {
    /// The sensor.
    pub name: String,
}

/// The linear calibration of one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Channel name.
    pub name: String,
    /// Output signal.
    pub signal: Signal,
    /// SI value at the low end of the electrical range (4 mA / 0 V).
    pub min: f64,
    /// SI value at the high end (20 mA / 10 V).
    pub max: f64,
    /// [`Calibration::decimal_exponent`] and 10^|exponent|, from `min` and `max` once
    /// (every value of every tick is rounded with them).
    exponent: i32,
    scale: f64,
}

/// Lower wire-break threshold of a current loop [mA].
pub const WIRE_BREAK_MA: f64 = 3.6;
/// Upper fault threshold of a current loop [mA].
pub const OVERRANGE_MA: f64 = 21.0;

impl Calibration {
    /// Calibration from the rig file's sensor entry (needs its `signal`).
    pub fn from_spec(spec: &SensorSpec) -> Result<Calibration, NoSignal> {
        let signal = spec.signal.ok_or_else(|| NoSignal { name: spec.name.clone() })?;
        let exponent = ((spec.max - spec.min) / 65536.0).log10().floor() as i32;
        let scale = 10f64.powi(exponent.abs());
        Ok(Calibration { name: spec.name.clone(), signal, min: spec.min, max: spec.max, exponent, scale })
    }

    /// Raw value (mA or V) → SI value, or the fault the raw value indicates.
    pub fn to_si(&self, raw: f64) -> Result<f64, Fault> {
        if !raw.is_finite() {
            return Err(Fault::NotFinite);
        }
        let (lo, hi) = match self.signal {
            Signal::Current4To20mA => {
                if raw < WIRE_BREAK_MA {
                    return Err(Fault::WireBreak { raw });
                }
                if raw > OVERRANGE_MA {
                    return Err(Fault::OutOfRange { raw });
                }
                (4.0, 20.0)
            }
            Signal::Voltage0To10V => {
                if !(-0.5..=10.5).contains(&raw) {
                    return Err(Fault::OutOfRange { raw });
                }
                (0.0, 10.0)
            }
        };
        Ok(self.min + (raw - lo) / (hi - lo) * (self.max - self.min))
    }

    /// Decimal exponent the value is recorded to: the power of ten just below one step
    /// of a 16-bit converter over the measuring range (250 bar → 100 Pa, 200 mm → 1 µm).
    /// Finer digits are below the resolution: dropping them loses nothing and makes
    /// the recordings compress several times better.
    pub fn decimal_exponent(&self) -> i32 {
        self.exponent
    }

    /// `v` rounded to [`Calibration::decimal_exponent`] (exact decimal, so the
    /// recording prints it short).
    pub fn round(&self, v: f64) -> f64 {
        let k = self.scale;
        if self.exponent < 0 {
            (v * k).round() / k
        } else {
            (v / k).round() * k
        }
    }
}

/// Calibrations of a whole scan, in channel order.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanCalibration {
    /// One per channel.
    pub channels: Vec<Calibration>,
}

impl ScanCalibration {
    /// Calibrations for the named channels from the rig's sensors (a channel the rig
    /// does not list, or one without signal, is an error naming it).
    pub fn new(channels: &[String], sensors: &[SensorSpec]) -> Result<ScanCalibration, NoSignal> {
        let channels = channels
            .iter()
            .map(|c| match sensors.iter().find(|s| &s.name == c) {
                Some(s) => Calibration::from_spec(s),
                None => Err(NoSignal { name: c.clone() }),
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(ScanCalibration { channels })
    }

    /// Convert a scan's raw values (channel order) into SI values (rounded to the
    /// resolution, [`Calibration::round`]) or faults.
    pub fn apply(&self, raw: &[f64], out: &mut Vec<Result<f64, Fault>>) {
        out.clear();
        out.extend(self.channels.iter().zip(raw).map(|(c, &r)| c.to_si(r).map(|v| c.round(v))));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use config::units::Kind;

    #[test]
    fn values_are_rounded_just_below_the_16_bit_step() {
        let p = Calibration::from_spec(&spec("p_A", Kind::Pressure, 0.0, 250e5, Some(Signal::Current4To20mA))).unwrap();
        assert_eq!(p.decimal_exponent(), 2, "381 Pa step -> 100 Pa");
        assert_eq!(p.round(1_234_567.89), 1_234_600.0);
        let x = Calibration::from_spec(&spec("x", Kind::Length, 0.0, 0.2, Some(Signal::Voltage0To10V))).unwrap();
        assert_eq!(x.decimal_exponent(), -6, "3.05 µm step -> 1 µm");
        assert_eq!(x.round(0.123_456_789), 0.123457);
        assert_eq!(format!("{}", x.round(0.123_456_789)), "0.123457");
        // The rounding error stays below half a converter step.
        let step = 0.2 / 65536.0;
        for k in 0..1000 {
            let v = k as f64 * 1.7e-4;
            assert!((x.round(v) - v).abs() <= 0.5e-6 + 1e-15 && 0.5e-6 < step / 2.0);
        }
    }

    fn spec(name: &str, quantity: Kind, min: f64, max: f64, signal: Option<Signal>) -> SensorSpec {
        SensorSpec { name: name.into(), quantity, transmitter: "t".into(), min, max, signal, response_time: None }
    }

    fn pressure() -> Calibration {
        Calibration::from_spec(&spec("p_A", Kind::Pressure, 0.0, 250e5, Some(Signal::Current4To20mA))).unwrap()
    }

    #[test]
    fn current_loop_by_hand() {
        let c = pressure();
        assert_eq!(c.to_si(12.0), Ok(125e5)); // mid-range
        assert_eq!(c.to_si(4.0), Ok(0.0));
        assert_eq!(c.to_si(20.0), Ok(250e5));
        assert!((c.to_si(8.0).unwrap() - 62.5e5).abs() < 1e-6);
        // Slightly beyond the range is still a (saturated) measurement.
        assert!((c.to_si(3.8).unwrap() + 3.125e5).abs() < 1e-6);
    }

    #[test]
    fn wire_break_and_short_are_faults() {
        let c = pressure();
        assert_eq!(c.to_si(0.0), Err(Fault::WireBreak { raw: 0.0 }));
        assert_eq!(c.to_si(3.59), Err(Fault::WireBreak { raw: 3.59 }));
        assert!(c.to_si(3.6).is_ok());
        assert!(c.to_si(21.0).is_ok());
        assert_eq!(c.to_si(21.5), Err(Fault::OutOfRange { raw: 21.5 }));
        assert_eq!(c.to_si(f64::NAN), Err(Fault::NotFinite));
    }

    #[test]
    fn voltage_position_by_hand() {
        let c = Calibration::from_spec(&spec("x", Kind::Length, 0.0, 0.2, Some(Signal::Voltage0To10V))).unwrap();
        assert_eq!(c.to_si(0.0), Ok(0.0));
        assert_eq!(c.to_si(5.0), Ok(0.1));
        assert!((c.to_si(2.5).unwrap() - 0.05).abs() < 1e-15);
        assert_eq!(c.to_si(10.0), Ok(0.2));
        assert_eq!(c.to_si(11.0), Err(Fault::OutOfRange { raw: 11.0 }));
        // Bipolar range on a 0-10 V output: the load cell, 5 V = 0 N.
        let f = Calibration::from_spec(&spec("F_L", Kind::Force, -50e3, 50e3, Some(Signal::Voltage0To10V))).unwrap();
        assert_eq!(f.to_si(5.0), Ok(0.0));
        assert_eq!(f.to_si(7.5), Ok(25e3));
    }

    #[test]
    fn no_signal_is_an_error() {
        let e = Calibration::from_spec(&spec("F_L", Kind::Force, -50e3, 50e3, None)).unwrap_err();
        assert_eq!(e.name, "F_L");
        let s = [spec("p_A", Kind::Pressure, 0.0, 250e5, Some(Signal::Current4To20mA))];
        let sc = ScanCalibration::new(&["p_A".into()], &s).unwrap();
        let mut out = Vec::new();
        sc.apply(&[12.0], &mut out);
        assert_eq!(out, vec![Ok(125e5)]);
        assert!(ScanCalibration::new(&["x".into()], &s).is_err());
    }
}
