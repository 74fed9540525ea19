//! Virtual rigs: the "truth" the `sim` backend simulates in place of a real bench.
//!
//! A virtual rig is two files side by side (rigs/README.md, "Virtual rigs"):
//! - `<name>.toml`: a complete rig file ([`crate::rigfile`] schema) with the *true*
//!   parameters — valve-to-valve scatter, pump leakage, entrained air, lagged check
//!   poppets — read by the ordinary rig parser;
//! - `<name>.sensors.toml`: the sensor models — first-order response, white noise,
//!   mains and inverter interference, ADC resolution — one `[sensors.<name>]` table
//!   per `[[sensors]]` entry of the truth rig, plus an `[interference]` table with the
//!   two frequencies. A sensor may also have a zero `offset` and a `gain` error
//!   (defaults 0 and 1): the transmitter reads `offset + gain·(true value)`.
//!
//! The truth file may have an `[imperfections]` table (entrained air, gear-pump flow
//! ripple, friction drift, valve hysteresis: effects the model does not have), read
//! here and nowhere else; a rig file given as `--rig` with one is rejected.
//!
//! [`load`] reads both and returns a [`VirtualRig`]. The measuring range and the
//! output signal of each sensor come from the truth rig's `[[sensors]]`; the sensor
//! file adds only what the documented rig cannot know. Errors name the file, the line
//! and the dotted key, as rig-file errors do.
//!
//! Electrical ("raw") values are in the units the acquisition hardware reports:
//! **mA** for 4–20 mA transmitters, **V** for 0–10 V ones.

use crate::reader::{read_file, Rule, Section, Source};
use crate::rigfile::{self, RigFile, SensorSpec, Signal};
use crate::units::Kind;
use crate::FileError;
use std::path::{Path, PathBuf};

/// A sinusoidal interference on a sensor signal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tone {
    /// Frequency [Hz].
    pub frequency: f64,
    /// Amplitude, in the sensor's quantity (SI: Pa, m, N, …).
    pub amplitude: f64,
}

/// The model of one transmitter and its ADC channel: what turns a true physical value
/// into the raw electrical value the daemon reads.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorModel {
    /// The transmitter as the truth rig lists it (name, quantity, range).
    pub spec: SensorSpec,
    /// Output signal (from the truth rig; required for a simulated sensor).
    pub signal: Signal,
    /// Time constant of the first-order response [s] (0 = instantaneous): the
    /// sensor file's `response_time`, else the truth rig's, else 0.
    pub response_time: f64,
    /// Standard deviation of the white Gaussian noise, SI.
    pub noise: f64,
    /// Interference at the mains frequency.
    pub mains: Tone,
    /// Interference at the pump-inverter frequency.
    pub inverter: Tone,
    /// ADC resolution [bits] over the transmitter's electrical range.
    pub adc_bits: u32,
    /// Zero offset of the transmitter, in the sensor's quantity (SI): the reading at a
    /// true value of 0 (`offset`, default 0).
    pub offset: f64,
    /// Gain error of the transmitter [-] (`gain`, default 1): the reading is
    /// `offset + gain·(true value)`, before noise, interference, saturation and
    /// quantisation.
    pub gain: f64,
}

impl SensorModel {
    /// Electrical range in raw units for `min` and `max` of the measuring range:
    /// (4, 20) mA or (0, 10) V.
    pub fn raw_range(&self) -> (f64, f64) {
        raw_range(self.signal)
    }

    /// SI value → electrical value in raw units (linear over the measuring range;
    /// not saturated, not quantised).
    pub fn to_raw(&self, si: f64) -> f64 {
        let (lo, hi) = self.raw_range();
        lo + (si - self.spec.min) / (self.spec.max - self.spec.min) * (hi - lo)
    }

    /// Quantisation step of the ADC in raw units: electrical span / 2^bits.
    pub fn quantisation_step(&self) -> f64 {
        let (lo, hi) = self.raw_range();
        (hi - lo) / 2f64.powi(self.adc_bits as i32)
    }

    /// Round an electrical value to the ADC grid (anchored at the lower end of the
    /// electrical range).
    pub fn quantise(&self, raw: f64) -> f64 {
        let (lo, _) = self.raw_range();
        let q = self.quantisation_step();
        lo + ((raw - lo) / q).round() * q
    }

    /// Range the transmitter output saturates to while the wiring is intact, raw
    /// units: NAMUR NE 43 for current loops (3.8–20.5 mA, so a reading below 3.6 mA
    /// or above 21 mA is a wiring fault), 0–10.5 V for voltage outputs.
    pub fn saturation(&self) -> (f64, f64) {
        match self.signal {
            Signal::Current4To20mA => (3.8, 20.5),
            Signal::Voltage0To10V => (0.0, 10.5),
        }
    }
}

/// Electrical range of a signal in raw units: (4, 20) mA or (0, 10) V.
pub fn raw_range(signal: Signal) -> (f64, f64) {
    match signal {
        Signal::Current4To20mA => (4.0, 20.0),
        Signal::Voltage0To10V => (0.0, 10.0),
    }
}

/// A virtual rig: the truth rig file and the models of its sensors.
#[derive(Debug, Clone, PartialEq)]
pub struct VirtualRig {
    /// The truth: a complete rig file with the parameters the simulation uses.
    pub truth: RigFile,
    /// One model per sensor of the truth rig, in the truth rig's `[[sensors]]` order.
    pub sensors: Vec<SensorModel>,
    /// The plant's imperfections (the truth file's `[imperfections]`; none when absent):
    /// the sim backend builds its circuits with them, the model never sees them.
    pub imperfections: model::rig::Imperfections,
}

impl VirtualRig {
    /// The model of a sensor by name.
    pub fn sensor(&self, name: &str) -> Option<&SensorModel> {
        self.sensors.iter().find(|s| s.spec.name == name)
    }
}

/// The sensor-model file belonging to a truth rig file: `<name>.toml` →
/// `<name>.sensors.toml` in the same directory.
pub fn sensors_path(truth: &Path) -> PathBuf {
    let stem = truth.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default();
    truth.with_file_name(format!("{stem}.sensors.toml"))
}

/// Read a virtual rig: the truth rig file at `path` and its sensor models at
/// [`sensors_path`]`(path)`.
pub fn load(path: &Path) -> Result<VirtualRig, FileError> {
    let (truth, imperfections) = rigfile::load_truth(path)?;
    let spath = sensors_path(path);
    let text = read_file(&spath, "sensor-model file")?;
    let sensors = parse_sensors(&text, &spath, &truth)?;
    Ok(VirtualRig { truth, sensors, imperfections })
}

/// The keys of one `[sensors.<name>]` table.
const SENSOR_KEYS: [&str; 7] = ["noise", "mains", "inverter", "adc_bits", "response_time", "offset", "gain"];

/// What `adc_bits` holds.
const ADC_BITS: &str = "ADC resolution in bits, an integer 1..=32 (e.g. 16)";

/// Parse sensor-model text for a truth rig; `path` names the file in errors.
pub fn parse_sensors(text: &str, path: &Path, truth: &RigFile) -> Result<Vec<SensorModel>, FileError> {
    let src = Source::new(path, text);
    let doc = src.document()?;
    let root = Section::root(&src, doc.as_table(), &["interference", "sensors"])?;

    let inter = root.section("interference", &["mains", "inverter"])?;
    let frequency = |k: &str| {
        inter
            .quantity(k, Kind::RotationalSpeed, Rule::NonNegative)
            .map_err(|e| e.expecting("a frequency (e.g. \"50 Hz\")"))
    };
    let f_mains = frequency("mains")?;
    let f_inv = frequency("inverter")?;

    let names: Vec<&str> = truth.sensors.iter().map(|s| s.name.as_str()).collect();
    let all = root.section("sensors", &names)?;
    let mut out = Vec::new();
    for spec in &truth.sensors {
        let t = all.section_opt(&spec.name, &SENSOR_KEYS)?.ok_or_else(|| {
            all.missing(
                &spec.name,
                format!(
                    "a table [{}] with keys {} (every sensor of the truth rig needs a model)",
                    all.key(&spec.name),
                    SENSOR_KEYS.join(", ")
                ),
            )
        })?;
        let signal = spec.signal.ok_or_else(|| FileError::Invalid {
            at: all.at(&spec.name),
            expected: format!(
                "a sensor whose signal is given in the truth rig {} (a simulated sensor needs \"4-20 mA\" or \"0-10 V\")",
                truth.path.display()
            ),
            got: format!("sensor {:?} without signal", spec.name),
            note: None,
        })?;
        let q = |k: &str| t.quantity(k, spec.quantity, Rule::NonNegative);
        let (noise, mains, inverter) = (q("noise")?, q("mains")?, q("inverter")?);
        let response_time = match t.quantity_opt("response_time", Kind::Time, Rule::NonNegative)? {
            Some(r) => r,
            None => spec.response_time.unwrap_or(0.0),
        };
        out.push(SensorModel {
            spec: spec.clone(),
            signal,
            response_time,
            noise,
            mains: Tone { frequency: f_mains, amplitude: mains },
            inverter: Tone { frequency: f_inv, amplitude: inverter },
            adc_bits: t.integer("adc_bits", 1..=32, ADC_BITS)? as u32,
            offset: t.quantity_opt("offset", spec.quantity, Rule::Any)?.unwrap_or(0.0),
            gain: match t.quantity_opt("gain", Kind::Dimensionless, Rule::Positive)? {
                None => 1.0,
                Some(g) if (0.5..=2.0).contains(&g) => g,
                Some(_) => return Err(t.non_physical("gain", "a gain error between 0.5 and 2 (e.g. 1.012)")),
            },
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn repo_file(rel: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(rel)
    }

    const SENSORS: &str = include_str!("../../rigs/virtual/ufsc-deha.sensors.toml");

    fn truth() -> RigFile {
        rigfile::load(&repo_file("rigs/virtual/ufsc-deha.toml")).unwrap()
    }

    fn err(text: &str) -> FileError {
        parse_sensors(text, Path::new("v.sensors.toml"), &truth()).expect_err("must be rejected")
    }

    fn line_of(text: &str, needle: &str) -> usize {
        text[..text.find(needle).unwrap()].matches('\n').count() + 1
    }

    #[test]
    fn sensors_path_is_next_to_the_truth() {
        assert_eq!(
            sensors_path(Path::new("rigs/virtual/ufsc-deha.toml")),
            Path::new("rigs/virtual/ufsc-deha.sensors.toml")
        );
    }

    #[test]
    fn the_ufsc_twin_loads_with_its_truth() {
        let vr = load(&repo_file("rigs/virtual/ufsc-deha.toml")).unwrap();
        let r = &vr.truth.rig;
        assert_eq!(r.fluid.bulk_modulus, 1.0e9);
        assert_eq!(r.pump_check.dynamic, Some((314.15, 0.7)));
        assert_eq!(r.pump.pumps[0].leakage, model::rig::PumpLeakage::Laminar(2.5e-13));
        // Scatter: the valves differ from each other and from the documented table,
        // by at most 8 %.
        let doc = model::rig::reference::lcu_valve();
        assert_ne!(r.valves[0].t_sod, r.valves[1].t_sod);
        for v in &r.valves[..8] {
            for (t, d) in [(v.t_sod, doc.t_sod), (v.t_scd, doc.t_scd), (v.c_d12, doc.c_d12), (v.omega_on, doc.omega_on)]
            {
                assert!((t / d - 1.0).abs() <= 0.0801, "{t} vs {d}");
            }
        }
        assert_eq!(vr.sensors.len(), vr.truth.sensors.len());
        let pa = vr.sensor("p_A").unwrap();
        assert_eq!(pa.signal, Signal::Current4To20mA);
        assert_eq!(pa.response_time, 0.001);
        assert!((pa.noise - 5e3).abs() < 1e-9);
        assert_eq!((pa.mains.frequency, pa.inverter.frequency), (50.0, 20.0));
        assert_eq!(pa.adc_bits, 16);
        let x = vr.sensor("x").unwrap();
        assert_eq!(x.signal, Signal::Voltage0To10V);
        assert!((x.noise - 5e-6).abs() < 1e-15);
    }

    #[test]
    fn electrical_scaling_and_quantisation() {
        let vr = load(&repo_file("rigs/virtual/ufsc-deha.toml")).unwrap();
        let pa = vr.sensor("p_A").unwrap();
        assert!((pa.to_raw(125e5) - 12.0).abs() < 1e-12);
        assert!((pa.to_raw(0.0) - 4.0).abs() < 1e-12);
        assert!((pa.quantisation_step() - 16.0 / 65536.0).abs() < 1e-15);
        let q = pa.quantise(12.0001);
        assert!(((q - 4.0) / pa.quantisation_step()).fract().abs() < 1e-6);
        assert!((q - 12.0001).abs() <= pa.quantisation_step() / 2.0);
        let x = vr.sensor("x").unwrap();
        assert!((x.to_raw(0.05) - 2.5).abs() < 1e-12);
        assert!((x.quantisation_step() - 10.0 / 65536.0).abs() < 1e-15);
    }

    #[test]
    fn errors_name_file_line_and_key() {
        let t = SENSORS.replacen("noise = \"0.05 bar\"", "noise = \"0.05 mm\"", 1);
        let e = err(&t);
        let loc = e.location().unwrap();
        assert_eq!((loc.line, loc.key.as_str()), (line_of(&t, "noise = \"0.05 mm\""), "sensors.p_A.noise"));
        assert!(e.to_string().starts_with("v.sensors.toml:"), "{e}");

        let t = SENSORS.replacen("adc_bits = 16", "adc_bitz = 16", 1);
        let e = err(&t);
        assert!(matches!(e, FileError::Unknown { .. }), "{e}");
        assert_eq!(e.location().unwrap().key, "sensors.p_A.adc_bitz");

        let t = SENSORS.replacen("[sensors.p_B]", "[sensors.p_L1]", 1);
        let e = err(&t);
        assert_eq!(e.location().unwrap().key, "sensors.p_L1");

        let t = SENSORS.replacen("noise = \"0.05 bar\"\n", "", 1);
        let e = err(&t);
        assert!(matches!(e, FileError::Missing { .. }), "{e}");
        assert_eq!(e.location().unwrap().key, "sensors.p_A.noise");

        let t = SENSORS.replacen("adc_bits = 16", "adc_bits = 0", 1);
        assert_eq!(err(&t).location().unwrap().key, "sensors.p_A.adc_bits");

        let t = SENSORS.replacen("mains = \"50 Hz\"", "mains = \"50 bar\"", 1);
        let e = err(&t);
        assert_eq!(e.location().unwrap().key, "interference.mains");
        assert!(e.to_string().contains("a frequency"), "{e}");

        let e = err("[interference\n");
        assert!(matches!(e, FileError::Syntax { .. }), "{e}");
    }

    #[test]
    fn a_truth_sensor_without_signal_is_an_error() {
        let mut tr = truth();
        tr.sensors[0].signal = None;
        let e = parse_sensors(SENSORS, Path::new("v.sensors.toml"), &tr).unwrap_err();
        assert_eq!(e.location().unwrap().key, "sensors.p_A");
    }

    #[test]
    fn missing_sensor_file_is_an_io_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.toml");
        std::fs::copy(repo_file("rigs/virtual/ufsc-deha.toml"), &p).unwrap();
        let e = load(&p).unwrap_err();
        assert!(matches!(e, FileError::Io { .. }), "{e}");
        assert!(e.to_string().contains("t.sensors.toml"), "{e}");
    }
}
