//! The reserved sensor channels of the recording format (FORMAT.md, `deha.Sensors`).
//!
//! A bench may fit transmitters the format does not name (their channels keep the
//! rig file's own name); the ones it does name mean the same on every bench, and code
//! that needs a particular quantity (the rod position, a chamber pressure) names it
//! through [`Channel`], never through a string literal. The spelling in files is
//! [`Channel::name`], the only place it is written.

use std::fmt;

/// What a reserved channel measures (its SI unit follows from it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Quantity {
    /// Pa, gauge (0 = atmosphere).
    Pressure,
    /// m.
    Position,
    /// N.
    Force,
    /// m³/s.
    Flow,
    /// rev/s.
    RotationalSpeed,
}

impl Quantity {
    /// The unit a technician reads this quantity in, and the factor from SI to it
    /// (bar, mm, N, L/min, rev/s): one choice for every report that prints a channel.
    pub const fn reading_unit(self) -> (f64, &'static str) {
        match self {
            Quantity::Pressure => (1e-5, "bar"),
            Quantity::Position => (1e3, "mm"),
            Quantity::Force => (1.0, "N"),
            Quantity::Flow => (60_000.0, "L/min"),
            Quantity::RotationalSpeed => (1.0, "rev/s"),
        }
    }
}

/// A reserved sensor channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Channel {
    /// `p_A`: chamber A pressure.
    ChamberA,
    /// `p_B`: chamber B pressure.
    ChamberB,
    /// `p_C`: chamber C pressure.
    ChamberC,
    /// `p_D`: chamber D pressure.
    ChamberD,
    /// `p_1`: pump 1 outlet pressure.
    PumpOutlet1,
    /// `p_2`: pump 2 outlet pressure.
    PumpOutlet2,
    /// `p_3`: pump 3 outlet pressure.
    PumpOutlet3,
    /// `p_S`: pump line pressure.
    PumpLine,
    /// `p_T`: reservoir pressure.
    Tank,
    /// `p_L1`: load cylinder chamber 1 pressure.
    LoadChamber1,
    /// `p_L2`: load cylinder chamber 2 pressure.
    LoadChamber2,
    /// `x`: rod position (0 = fully retracted, forward positive).
    Position,
    /// `F_L`: load cell force (positive opposes forward motion).
    LoadForce,
    /// `q_m`: flow meter (magnitude).
    FlowMeter,
    /// `p_v1`: pressure at port 1 of a valve under test.
    ValvePort1,
    /// `p_v2`: pressure at port 2 of a valve under test.
    ValvePort2,
    /// `n_p`: pump speed.
    PumpSpeed,
}

impl Channel {
    /// Every reserved channel, in FORMAT.md's order.
    pub const ALL: [Channel; 17] = [
        Channel::ChamberA,
        Channel::ChamberB,
        Channel::ChamberC,
        Channel::ChamberD,
        Channel::PumpOutlet1,
        Channel::PumpOutlet2,
        Channel::PumpOutlet3,
        Channel::PumpLine,
        Channel::Tank,
        Channel::LoadChamber1,
        Channel::LoadChamber2,
        Channel::Position,
        Channel::LoadForce,
        Channel::FlowMeter,
        Channel::ValvePort1,
        Channel::ValvePort2,
        Channel::PumpSpeed,
    ];

    /// The four chamber pressures, A to D.
    pub const CHAMBERS: [Channel; 4] = [Channel::ChamberA, Channel::ChamberB, Channel::ChamberC, Channel::ChamberD];

    /// The three pump outlet pressures, 1 to 3.
    pub const PUMP_OUTLETS: [Channel; 3] = [Channel::PumpOutlet1, Channel::PumpOutlet2, Channel::PumpOutlet3];

    /// The name in rig files and recordings (`"p_A"`, `"x"`, …).
    pub const fn name(self) -> &'static str {
        match self {
            Channel::ChamberA => "p_A",
            Channel::ChamberB => "p_B",
            Channel::ChamberC => "p_C",
            Channel::ChamberD => "p_D",
            Channel::PumpOutlet1 => "p_1",
            Channel::PumpOutlet2 => "p_2",
            Channel::PumpOutlet3 => "p_3",
            Channel::PumpLine => "p_S",
            Channel::Tank => "p_T",
            Channel::LoadChamber1 => "p_L1",
            Channel::LoadChamber2 => "p_L2",
            Channel::Position => "x",
            Channel::LoadForce => "F_L",
            Channel::FlowMeter => "q_m",
            Channel::ValvePort1 => "p_v1",
            Channel::ValvePort2 => "p_v2",
            Channel::PumpSpeed => "n_p",
        }
    }

    /// The reserved channel of that name; `None` for a name the format does not
    /// reserve (a bench's own extra channel).
    pub fn from_name(name: &str) -> Option<Channel> {
        Channel::ALL.into_iter().find(|c| c.name() == name)
    }

    /// What it measures.
    pub const fn quantity(self) -> Quantity {
        match self {
            Channel::Position => Quantity::Position,
            Channel::LoadForce => Quantity::Force,
            Channel::FlowMeter => Quantity::Flow,
            Channel::PumpSpeed => Quantity::RotationalSpeed,
            _ => Quantity::Pressure,
        }
    }

    /// Whether it is a pressure (pressure channels get trip limits and tare).
    pub const fn is_pressure(self) -> bool {
        matches!(self.quantity(), Quantity::Pressure)
    }

    /// Meaning and SI unit, as the recording's JSON schema describes the field.
    pub const fn description(self) -> &'static str {
        match self {
            Channel::ChamberA => "chamber A pressure, Pa (gauge)",
            Channel::ChamberB => "chamber B pressure, Pa (gauge)",
            Channel::ChamberC => "chamber C pressure, Pa (gauge)",
            Channel::ChamberD => "chamber D pressure, Pa (gauge)",
            Channel::PumpOutlet1 => "pump 1 outlet pressure, Pa (gauge)",
            Channel::PumpOutlet2 => "pump 2 outlet pressure, Pa (gauge)",
            Channel::PumpOutlet3 => "pump 3 outlet pressure, Pa (gauge)",
            Channel::PumpLine => "pump line pressure, Pa (gauge)",
            Channel::Tank => "reservoir pressure, Pa (gauge)",
            Channel::LoadChamber1 => "load cylinder chamber 1 pressure, Pa (gauge)",
            Channel::LoadChamber2 => "load cylinder chamber 2 pressure, Pa (gauge)",
            Channel::Position => "rod position, m (0 = fully retracted, forward positive)",
            Channel::LoadForce => "load cell force, N (positive opposes forward motion)",
            Channel::FlowMeter => "flow meter, m^3/s (magnitude, >= 0)",
            Channel::ValvePort1 => "pressure at port 1 of the valve under test, Pa (gauge)",
            Channel::ValvePort2 => "pressure at port 2 of the valve under test, Pa (gauge)",
            Channel::PumpSpeed => "pump speed, rev/s",
        }
    }
}

impl fmt::Display for Channel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl AsRef<str> for Channel {
    fn as_ref(&self) -> &str {
        self.name()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_are_distinct() {
        for c in Channel::ALL {
            assert_eq!(Channel::from_name(c.name()), Some(c));
        }
        let mut names: Vec<_> = Channel::ALL.iter().map(|c| c.name()).collect();
        names.sort();
        names.dedup();
        assert_eq!(names.len(), Channel::ALL.len());
        assert_eq!(Channel::from_name("p_a"), None, "names are case-sensitive");
        assert_eq!(Channel::from_name("T_oil"), None, "a bench's own channel is not reserved");
    }

    #[test]
    fn quantities_follow_the_format() {
        let pressures = Channel::ALL.iter().filter(|c| c.is_pressure()).count();
        assert_eq!(pressures, 13, "p_A..p_D, p_1..p_3, p_S, p_T, p_L1, p_L2, p_v1, p_v2");
        assert_eq!(Channel::Position.quantity(), Quantity::Position);
        assert_eq!(Channel::PumpSpeed.quantity(), Quantity::RotationalSpeed);
        for c in Channel::ALL {
            assert!(c.name().starts_with("p_") == c.is_pressure(), "{c}");
        }
    }
}
