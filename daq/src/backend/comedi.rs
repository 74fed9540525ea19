//! The Comedi analog input of the hardware backend (feature `comedi`).
//!
//! All mapped channels are acquired by one hardware-timed command on their analog
//! input subdevice: one scan of every channel per scan-clock tick (1 kHz), read from
//! the device file as the samples arrive. [`ComediInput::read_volts`] blocks until a
//! whole scan is there, which is what paces the loop. Codes are converted with the
//! board's calibration ([`comedi_sys::Converter`]: the soft-calibration file or the
//! hardware calibration, else the range's nominal line); a code at either end of the
//! converter's scale means the input is clipped and reads as NaN (a fault upstream,
//! never a plausible number).

use super::analog::{AnalogInput, ScanInfo};
use comedi_sys::{cr_pack, Converter, Device};
use config::rigfile::HardwareMap;
use std::path::PathBuf;

/// The card refused something (open, subdevice, range, command).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("DAQ card {}: {message}", device.display())]
pub struct ComediError {
    /// The device path.
    pub device: PathBuf,
    /// What the card or comedilib said.
    pub message: String,
}

/// One channel's decoding.
struct Channel {
    converter: Converter,
    maxdata: u32,
}

/// The card's analog-input subdevice running the scan command.
pub struct ComediInput {
    dev: Device,
    device: PathBuf,
    subdevice: u32,
    chanlist: Vec<u32>,
    channels: Vec<Channel>,
    sample_size: usize,
    period_ns: u32,
    buf: Vec<u8>,
    filled: usize,
    codes: Vec<u32>,
    started: bool,
}

impl ComediInput {
    /// Open the card of the channel map and check every channel (subdevice, channel,
    /// range) against it; the acquisition starts at the first read.
    pub fn open(map: &HardwareMap, period: f64) -> Result<ComediInput, ComediError> {
        let device = map.comedi_device.clone();
        let err = |message: String| ComediError { device: device.clone(), message };
        let dev = Device::open(&device).map_err(|e| err(e.to_string()))?;
        let Some(first) = map.channels.first() else {
            return Err(err("the channel map is empty".into()));
        };
        let subdevice = first.subdevice;
        if let Some(c) = map.channels.iter().find(|c| c.subdevice != subdevice) {
            return Err(err(format!(
                "channel {} is on subdevice {}, {} on {}: one acquisition command covers one subdevice",
                c.name, c.subdevice, first.name, subdevice
            )));
        }
        let flags = dev.subdevice_flags(subdevice).map_err(|e| err(e.to_string()))?;
        if flags & comedi_sys::ffi::SDF_CMD_READ == 0 {
            return Err(err(format!("subdevice {subdevice} does not support hardware-timed acquisition commands")));
        }
        let n = dev.n_channels(subdevice).map_err(|e| err(e.to_string()))?;
        let mut chanlist = Vec::with_capacity(map.channels.len());
        let mut channels = Vec::with_capacity(map.channels.len());
        for c in &map.channels {
            if c.channel >= n {
                return Err(err(format!("{}: channel {} beyond the subdevice's {n} channels", c.name, c.channel)));
            }
            let ranges = dev.n_ranges(subdevice, c.channel).map_err(|e| err(e.to_string()))?;
            if c.range >= ranges {
                return Err(err(format!("{}: range {} beyond the channel's {ranges} ranges", c.name, c.range)));
            }
            let r = dev.range(subdevice, c.channel, c.range).map_err(|e| err(e.to_string()))?;
            if r.unit != comedi_sys::ffi::UNIT_volt {
                return Err(err(format!("{}: range {} is not a voltage range", c.name, c.range)));
            }
            chanlist.push(cr_pack(c.channel, c.range, c.aref.comedi()));
            channels.push(Channel {
                converter: dev.converter(subdevice, c.channel, c.range).map_err(|e| err(e.to_string()))?,
                maxdata: dev.maxdata(subdevice, c.channel).map_err(|e| err(e.to_string()))?,
            });
        }
        let sample_size = dev.sample_size(subdevice).map_err(|e| err(e.to_string()))?;
        let period_ns = (period * 1e9).round();
        if !(1.0..=f64::from(u32::MAX)).contains(&period_ns) {
            return Err(err(format!("scan period {period} s out of range")));
        }
        let scan_bytes = sample_size * chanlist.len();
        Ok(ComediInput {
            dev,
            device,
            subdevice,
            codes: vec![0; chanlist.len()],
            chanlist,
            channels,
            sample_size,
            period_ns: period_ns as u32,
            buf: vec![0; scan_bytes],
            filled: 0,
            started: false,
        })
    }

    /// The board's driver and name, for the recording's metadata.
    pub fn names(&self) -> (String, String) {
        self.dev.names()
    }

    /// The device file.
    pub fn device(&self) -> &PathBuf {
        &self.device
    }
}

/// Little-endian samples of one scan → codes (`sample_size` 2 or 4 bytes).
pub fn decode_scan(bytes: &[u8], sample_size: usize, codes: &mut [u32]) {
    for (c, s) in codes.iter_mut().zip(bytes.chunks_exact(sample_size.max(1))) {
        *c = match *s {
            [a, b] => u32::from(u16::from_le_bytes([a, b])),
            [a, b, c2, d] => u32::from_le_bytes([a, b, c2, d]),
            _ => 0,
        };
    }
}

/// A code through a channel's converter; clipped codes (0 or maxdata) read as NaN.
fn to_volts(code: u32, converter: &Converter, maxdata: u32) -> f64 {
    if code == 0 || code >= maxdata {
        return f64::NAN;
    }
    converter.to_physical(code)
}

impl AnalogInput for ComediInput {
    fn read_volts(&mut self, volts: &mut [f64]) -> Result<ScanInfo, String> {
        if !self.started {
            self.dev
                .start_acquisition(self.subdevice, &mut self.chanlist, self.period_ns)
                .map_err(|e| e.to_string())?;
            self.started = true;
        }
        while self.filled < self.buf.len() {
            match self.dev.read(&mut self.buf[self.filled..]) {
                Ok(0) => return Err("the acquisition stopped (end of data)".into()),
                Ok(n) => self.filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => {
                    return Err("buffer overflow: the loop fell behind the scan clock and samples were lost".into())
                }
                Err(e) => return Err(format!("read: {e}")),
            }
        }
        self.filled = 0;
        decode_scan(&self.buf, self.sample_size, &mut self.codes);
        for ((v, &code), ch) in volts.iter_mut().zip(&self.codes).zip(&self.channels) {
            *v = to_volts(code, &ch.converter, ch.maxdata);
        }
        let pending = self.dev.buffer_contents(self.subdevice).unwrap_or(0) as usize;
        Ok(ScanInfo { backlog: (pending / self.buf.len().max(1)) as u32 })
    }
}

impl Drop for ComediInput {
    fn drop(&mut self) {
        if self.started {
            let _ = self.dev.cancel(self.subdevice);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use comedi_sys::Range;

    #[test]
    fn decode_16_and_32_bit_samples() {
        let mut codes = [0u32; 3];
        decode_scan(&[0x34, 0x12, 0xFF, 0xFF, 0x00, 0x80], 2, &mut codes);
        assert_eq!(codes, [0x1234, 0xFFFF, 0x8000]);
        let mut codes = [0u32; 2];
        decode_scan(&[1, 0, 0, 0, 0x78, 0x56, 0x34, 0x12], 4, &mut codes);
        assert_eq!(codes, [1, 0x1234_5678]);
    }

    #[test]
    fn clipped_codes_are_not_numbers() {
        // ±10 V over 16 bits: the code of 3 V (12 mA over 250 Ω) is 0.65 · 65535.
        let conv = Converter::Linear { range: Range { min: -10.0, max: 10.0, unit: 0 }, maxdata: 65535 };
        let code = (13.0 / 20.0 * 65535.0_f64).round() as u32;
        assert!((to_volts(code, &conv, 65535) - 3.0).abs() < 20.0 / 65535.0);
        assert!(to_volts(0, &conv, 65535).is_nan());
        assert!(to_volts(65535, &conv, 65535).is_nan());
    }

    #[test]
    fn a_missing_card_is_an_error() {
        let rf =
            config::rigfile::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../rigs/ufsc-deha.toml"))
                .unwrap();
        let mut hw = rf.hardware.unwrap();
        hw.comedi_device = PathBuf::from("/nonexistent/comedi0");
        let e = ComediInput::open(&hw, 1e-3).err().unwrap().to_string();
        assert!(e.contains("/nonexistent/comedi0") && e.contains("comedi_open"), "{e}");
    }
}
