//! The `[[sensors]]` list: which transmitters the bench has, what they measure and
//! over which range. Kept deliberately simple: the channel map (ADC channel,
//! calibration) is a separate, later concern that refers to these names.

use crate::error::FileError;
use crate::reader::{Rule, Section};
use crate::units::Kind;
use model::channel::{Channel, Quantity};
use std::collections::HashMap;

/// What a reserved channel's values are, as a unit-string kind (its `min` and `max`
/// are read as that kind).
pub fn channel_kind(channel: Channel) -> Kind {
    match channel.quantity() {
        Quantity::Pressure => Kind::Pressure,
        Quantity::Position => Kind::Length,
        Quantity::Force => Kind::Force,
        Quantity::Flow => Kind::Flow,
        Quantity::RotationalSpeed => Kind::RotationalSpeed,
    }
}

/// Electrical output of a transmitter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal {
    /// Current loop, 4 mA at `min`, 20 mA at `max` (`"4-20 mA"`).
    Current4To20mA,
    /// Voltage, 0 V at `min`, 10 V at `max` (`"0-10 V"`).
    Voltage0To10V,
}

impl Signal {
    /// The spelling in rig files.
    pub fn name(self) -> &'static str {
        match self {
            Signal::Current4To20mA => "4-20 mA",
            Signal::Voltage0To10V => "0-10 V",
        }
    }

    /// Electrical value at `min` and at `max` of the measuring range, SI (A or V).
    pub fn electrical_range(self) -> (f64, f64) {
        match self {
            Signal::Current4To20mA => (0.004, 0.020),
            Signal::Voltage0To10V => (0.0, 10.0),
        }
    }
}

/// One transmitter of the bench.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorSpec {
    /// Reserved channel name ([`Channel::name`]): the field name in recordings.
    pub name: String,
    /// What it measures (follows from the name; fixes the unit of `min`/`max`).
    pub quantity: Kind,
    /// Manufacturer and model, free text (`"IFM PU5401"`).
    pub transmitter: String,
    /// Lower end of the measuring range, SI (gauge Pa, m, N, m³/s, rev/s).
    pub min: f64,
    /// Upper end of the measuring range, SI.
    pub max: f64,
    /// Output signal; `None` when the source does not document it.
    pub signal: Option<Signal>,
    /// Response time [s] (first-order, as the data sheet gives it); `None` when not
    /// documented.
    pub response_time: Option<f64>,
}

/// Keys of one `[[sensors]]` entry.
pub(crate) const SENSOR_KEYS: &[&str] = &["name", "transmitter", "min", "max", "signal", "response_time"];

/// Read the `[[sensors]]` entries (already opened with [`SENSOR_KEYS`]).
pub(crate) fn read(entries: &[Section<'_>]) -> Result<Vec<SensorSpec>, FileError> {
    let names: Vec<String> = Channel::ALL.iter().map(|c| format!("\"{c}\"")).collect();
    let name_choices: Vec<(&str, Kind)> = Channel::ALL.iter().map(|&c| (c.name(), channel_kind(c))).collect();
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut out = Vec::new();
    for e in entries {
        let quantity = e
            .choice_opt("name", &name_choices)?
            .ok_or_else(|| e.missing("name", format!("a reserved sensor name (one of {})", names.join(", "))))?;
        let name = e.string("name", "a sensor name")?;
        if let Some(&first_line) = seen.get(&name) {
            return Err(FileError::DuplicateSensor { at: e.at("name"), name, first_line });
        }
        seen.insert(name.clone(), e.key_line("name"));
        let transmitter = e.string("transmitter", "the transmitter's make and model, e.g. \"IFM PU5401\"")?;
        let min = e.quantity("min", quantity, Rule::Any)?;
        let max = e.quantity("max", quantity, Rule::Any)?;
        if max <= min {
            return Err(e.non_physical("max", format!("{} above min = {}", quantity.description(), e.raw("min"))));
        }
        let signal =
            e.choice_opt("signal", &[("4-20 mA", Signal::Current4To20mA), ("0-10 V", Signal::Voltage0To10V)])?;
        let response_time = e.quantity_opt("response_time", Kind::Time, Rule::NonNegative)?;
        out.push(SensorSpec { name, quantity, transmitter, min, max, signal, response_time });
    }
    Ok(out)
}
