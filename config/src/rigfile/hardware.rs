//! The optional `[hardware]` section: how the real bench is wired to the lab PC.
//!
//! It names the Comedi device and the CAN interface, the booster watchdog timeout,
//! and per sensor (`[hardware.channels.<name>]`, a `[[sensors]]` name) where its signal
//! enters the DAQ card: subdevice, channel, range index, analog reference, and how the
//! card sees it (a 4–20 mA loop as the voltage across a shunt resistor, or a voltage
//! directly), with an optional linear trim (gain, offset) of the electrical value. The
//! SI calibration itself stays in `[[sensors]]` (`min`/`max` over the signal's range),
//! so the sim and hardware backends convert with the same numbers.
//!
//! A rig without the section (a virtual rig, a bench not wired yet) has `hardware =
//! None`; the `hardware` backend refuses to start on it.

use super::sensors::{SensorSpec, Signal};
use crate::error::FileError;
use crate::reader::{Rule, Section};
use crate::units::Kind;
use model::Channel;
use std::path::PathBuf;

/// Keys of `[hardware]`.
pub(crate) const HARDWARE_KEYS: &[&str] = &["comedi_device", "can_interface", "watchdog", "channels"];
const CHANNEL_KEYS: &[&str] = &["subdevice", "channel", "range", "aref", "shunt", "gain", "offset"];

/// Default Comedi device.
pub const DEFAULT_COMEDI_DEVICE: &str = "/dev/comedi0";
/// Default CAN interface.
pub const DEFAULT_CAN_INTERFACE: &str = "can0";
/// Default booster watchdog timeout [s].
pub const DEFAULT_WATCHDOG: f64 = 0.020;

/// Analog reference of an input (Comedi's `AREF_*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Aref {
    /// Single-ended against the card's ground (`AREF_GROUND`).
    Ground,
    /// Single-ended against the common-mode input (`AREF_COMMON`).
    Common,
    /// Differential (`AREF_DIFF`): the usual choice across a shunt.
    Diff,
    /// Board-specific (`AREF_OTHER`).
    Other,
}

impl Aref {
    /// Comedi's numeric value.
    pub fn comedi(self) -> u32 {
        match self {
            Aref::Ground => 0,
            Aref::Common => 1,
            Aref::Diff => 2,
            Aref::Other => 3,
        }
    }
}

/// How the card sees a sensor's signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// A current loop measured as the voltage across a shunt of this resistance [Ω].
    Shunt(f64),
    /// A voltage measured directly.
    Voltage,
}

/// Where one sensor enters the DAQ card.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelMap {
    /// The `[[sensors]]` name (scan channel name).
    pub name: String,
    /// Comedi subdevice (the analog-input subdevice of the card).
    pub subdevice: u32,
    /// Channel on the subdevice.
    pub channel: u32,
    /// Index into the channel's Comedi range table (`comedi_test` / `comedi_board_info` list them).
    pub range: u32,
    /// Analog reference.
    pub aref: Aref,
    /// Shunt or voltage input.
    pub input: Input,
    /// Trim of the electrical value: `value = gain · measured + offset` (default 1).
    pub gain: f64,
    /// Trim offset, SI (A for a shunt input, V for a voltage input; default 0).
    pub offset: f64,
}

impl ChannelMap {
    /// The signal the sensor delivers as the channel map implies it (4–20 mA behind a
    /// shunt, 0–10 V otherwise): fills a sensor whose `signal` the rig file leaves
    /// undocumented (the load cell's amplifier).
    pub fn signal(&self) -> Signal {
        match self.input {
            Input::Shunt(_) => Signal::Current4To20mA,
            Input::Voltage => Signal::Voltage0To10V,
        }
    }

    /// Volts measured by the card → the scan's raw value: mA for a shunt input
    /// (I = U / R), V for a voltage input, trimmed by gain and offset.
    pub fn raw_from_volts(&self, volts: f64) -> f64 {
        match self.input {
            Input::Shunt(r) => (self.gain * volts / r + self.offset) * 1e3,
            Input::Voltage => self.gain * volts + self.offset,
        }
    }
}

/// The `[hardware]` section.
#[derive(Debug, Clone, PartialEq)]
pub struct HardwareMap {
    /// Comedi device file.
    pub comedi_device: PathBuf,
    /// SocketCAN interface of the booster bus.
    pub can_interface: String,
    /// Booster watchdog timeout [s]: outputs off when no valid command arrives for this long.
    pub watchdog: f64,
    /// Analog inputs, in file order (the hardware backend's scan order).
    pub channels: Vec<ChannelMap>,
}

fn whole(s: &Section<'_>, k: &str, default: Option<u32>) -> Result<u32, FileError> {
    let v = match (s.quantity_opt(k, Kind::Dimensionless, Rule::NonNegative)?, default) {
        (Some(v), _) => v,
        (None, Some(d)) => return Ok(d),
        (None, None) => return Err(s.missing(k, "a whole number >= 0")),
    };
    if v.fract() != 0.0 || v > f64::from(u16::MAX) {
        return Err(s.non_physical(k, "a whole number in 0..=65535"));
    }
    Ok(v as u32)
}

fn channel(s: &Section<'_>, name: &str, sensor: &SensorSpec) -> Result<ChannelMap, FileError> {
    let aref = s
        .choice_opt(
            "aref",
            &[("ground", Aref::Ground), ("common", Aref::Common), ("diff", Aref::Diff), ("other", Aref::Other)],
        )?
        .unwrap_or(Aref::Ground);
    let input = match s.quantity_opt("shunt", Kind::Resistance, Rule::Positive)? {
        Some(r) => Input::Shunt(r),
        None => Input::Voltage,
    };
    match (sensor.signal, input) {
        (Some(Signal::Current4To20mA), Input::Voltage) => {
            return Err(s.missing("shunt", "the shunt resistor of this 4-20 mA input, e.g. \"250 ohm\""));
        }
        (Some(Signal::Voltage0To10V), Input::Shunt(_)) => {
            return Err(s.non_physical("shunt", "no shunt: the sensor's signal is 0-10 V"));
        }
        _ => {}
    }
    let offset_kind = if matches!(input, Input::Shunt(_)) { Kind::Current } else { Kind::Voltage };
    Ok(ChannelMap {
        name: name.to_string(),
        subdevice: whole(s, "subdevice", Some(0))?,
        channel: whole(s, "channel", None)?,
        range: whole(s, "range", Some(0))?,
        aref,
        input,
        gain: s.quantity_opt("gain", Kind::Dimensionless, Rule::Positive)?.unwrap_or(1.0),
        offset: s.quantity_opt("offset", offset_kind, Rule::Any)?.unwrap_or(0.0),
    })
}

/// Read `[hardware]` (absent → `None`); channel names must be `[[sensors]]` entries,
/// and no two may share a card input.
pub(crate) fn read(section: Option<&Section<'_>>, sensors: &[SensorSpec]) -> Result<Option<HardwareMap>, FileError> {
    let Some(s) = section else { return Ok(None) };
    let comedi_device = s.string_opt("comedi_device", "a device path, e.g. \"/dev/comedi0\"")?;
    let can_interface = s.string_opt("can_interface", "a network interface name, e.g. \"can0\"")?;
    if can_interface.as_deref().is_some_and(|n| n.is_empty() || n.len() > 15 || n.contains(['/', ' '])) {
        return Err(s.non_physical("can_interface", "an interface name of 1 to 15 characters without '/' or spaces"));
    }
    let watchdog = s.quantity_opt("watchdog", Kind::Time, Rule::Positive)?.unwrap_or(DEFAULT_WATCHDOG);
    if !(0.001..=0.255).contains(&watchdog) {
        return Err(s.non_physical("watchdog", "a time from 1 ms to 255 ms (the boards' frame field)"));
    }
    let names: Vec<&str> = Channel::ALL.map(Channel::name).to_vec();
    let mut channels = Vec::new();
    if let Some(cs) = s.section_opt("channels", &names)? {
        let mut found: Vec<(usize, &str)> = names.iter().filter(|n| cs.has(n)).map(|n| (cs.key_line(n), *n)).collect();
        found.sort();
        for (_, name) in found {
            let Some(sensor) = sensors.iter().find(|x| x.name == name) else {
                return Err(
                    cs.non_physical(name, format!("a channel of a [[sensors]] entry (there is no sensor {name:?})"))
                );
            };
            let entry = cs.section(name, CHANNEL_KEYS)?;
            let c = channel(&entry, name, sensor)?;
            if let Some(other) =
                channels.iter().find(|o: &&ChannelMap| (o.subdevice, o.channel) == (c.subdevice, c.channel))
            {
                return Err(entry.non_physical(
                    "channel",
                    format!(
                        "a card input not used by another sensor ({} is on subdevice {} channel {})",
                        other.name, c.subdevice, c.channel
                    ),
                ));
            }
            channels.push(c);
        }
    }
    Ok(Some(HardwareMap {
        comedi_device: PathBuf::from(comedi_device.unwrap_or_else(|| DEFAULT_COMEDI_DEVICE.into())),
        can_interface: can_interface.unwrap_or_else(|| DEFAULT_CAN_INTERFACE.into()),
        watchdog,
        channels,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    fn ufsc() -> String {
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/ufsc-deha.toml")).unwrap()
    }

    /// The UFSC rig file without its `[hardware]` section, plus `extra`.
    fn with(extra: &str) -> String {
        let text = ufsc();
        let base = match text.find("\n[hardware]") {
            Some(i) => &text[..i],
            None => &text[..],
        };
        format!("{base}\n{extra}")
    }

    fn parse(text: &str) -> Result<super::super::RigFile, FileError> {
        super::super::parse(text, Path::new("rig.toml"))
    }

    #[test]
    fn the_ufsc_bench_is_mapped() {
        let rf = parse(&ufsc()).unwrap();
        let hw = rf.hardware.expect("rigs/ufsc-deha.toml has a [hardware] section");
        assert_eq!(hw.comedi_device, PathBuf::from("/dev/comedi0"));
        assert_eq!(hw.can_interface, "can0");
        assert!((hw.watchdog - 0.020).abs() < 1e-12);
        let p_a = hw.channels.iter().find(|c| c.name == "p_A").unwrap();
        assert_eq!(p_a.input, Input::Shunt(250.0));
        assert_eq!(p_a.aref, Aref::Diff);
        let x = hw.channels.iter().find(|c| c.name == "x").unwrap();
        assert_eq!(x.input, Input::Voltage);
        assert!(hw.channels.iter().any(|c| c.name == "F_L"));
        // Every mapped channel is a sensor of the rig.
        assert!(hw.channels.iter().all(|c| rf.sensors.iter().any(|s| s.name == c.name)));
    }

    #[test]
    fn minimal_section_takes_defaults_and_keeps_file_order() {
        let rf = parse(&with(
            "[hardware]\n[hardware.channels.x]\nchannel = 3\n[hardware.channels.p_A]\nchannel = 0\nshunt = \"250 ohm\"\noffset = \"0.01 mA\"\n",
        ))
        .unwrap();
        let hw = rf.hardware.unwrap();
        assert_eq!(hw.comedi_device, PathBuf::from(DEFAULT_COMEDI_DEVICE));
        assert_eq!(hw.watchdog, DEFAULT_WATCHDOG);
        let names: Vec<&str> = hw.channels.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["x", "p_A"]);
        assert_eq!((hw.channels[0].subdevice, hw.channels[0].range, hw.channels[0].aref), (0, 0, Aref::Ground));
        assert!((hw.channels[1].offset - 1e-5).abs() < 1e-15);
        let no_hw = parse(&with("")).unwrap();
        assert_eq!(no_hw.hardware, None);
    }

    #[test]
    fn shunt_volts_to_milliamps_by_hand() {
        let c = ChannelMap {
            name: "p_A".into(),
            subdevice: 0,
            channel: 0,
            range: 0,
            aref: Aref::Diff,
            input: Input::Shunt(250.0),
            gain: 1.0,
            offset: 0.0,
        };
        assert!((c.raw_from_volts(1.0) - 4.0).abs() < 1e-12); // 1 V / 250 Ω = 4 mA
        assert!((c.raw_from_volts(5.0) - 20.0).abs() < 1e-12);
        assert!((c.raw_from_volts(3.0) - 12.0).abs() < 1e-12);
        let trimmed = ChannelMap { gain: 1.01, offset: -0.02e-3, ..c.clone() };
        assert!((trimmed.raw_from_volts(3.0) - (1.01 * 12.0 - 0.02)).abs() < 1e-12);
        let v = ChannelMap { input: Input::Voltage, ..c };
        assert_eq!(v.raw_from_volts(7.5), 7.5);
        assert_eq!(v.signal(), Signal::Voltage0To10V);
    }

    #[test]
    fn errors_name_file_line_and_key() {
        let cases = [
            ("[hardware]\nwatchdog = \"1 s\"\n", "hardware.watchdog"),
            ("[hardware]\ncomedi = \"/dev/comedi0\"\n", "hardware.comedi"),
            ("[hardware]\n[hardware.channels.p_Z]\nchannel = 1\n", "hardware.channels.p_Z"),
            ("[hardware]\n[hardware.channels.p_L1]\nchannel = 1\nshunt = \"250 ohm\"\n", "hardware.channels.p_L1"),
            ("[hardware]\n[hardware.channels.p_A]\nchannel = 1\n", "hardware.channels.p_A.shunt"),
            ("[hardware]\n[hardware.channels.x]\nchannel = 1\nshunt = \"250 ohm\"\n", "hardware.channels.x.shunt"),
            ("[hardware]\n[hardware.channels.x]\nchannel = 1.5\n", "hardware.channels.x.channel"),
            ("[hardware]\n[hardware.channels.x]\nchannel = 1\nshunt = \"250 V\"\n", "hardware.channels.x.shunt"),
            ("[hardware]\n[hardware.channels.x]\nchannel = 1\naref = \"diffy\"\n", "hardware.channels.x.aref"),
            (
                "[hardware]\n[hardware.channels.x]\nchannel = 1\n[hardware.channels.p_A]\nchannel = 1\nshunt = \"250 ohm\"\n",
                "hardware.channels.p_A.channel",
            ),
            ("[hardware]\ncan_interface = \"can/0\"\n", "hardware.can_interface"),
        ];
        let base_lines = with("").lines().count();
        for (extra, key) in cases {
            let e = parse(&with(extra)).unwrap_err();
            let at = e.location().unwrap_or_else(|| panic!("{extra}: {e}"));
            assert_eq!(at.key, key, "{extra}: {e}");
            assert!(at.line > base_lines, "{extra}: line {} in {e}", at.line);
            assert!(e.to_string().contains("rig.toml:"), "{e}");
        }
    }
}
