//! Safe thin wrappers over the comedilib calls the DEHA backend uses.
//!
//! Every call checks comedilib's return value and turns a failure into an [`Error`]
//! carrying the call's name and `comedi_strerror`'s message, so the daemon can say
//! what the card refused. Nothing here panics.

use crate::ffi;
use std::ffi::{c_char, c_int, c_uint, CStr, CString};
use std::fmt;
use std::io;
use std::path::Path;
use std::ptr::NonNull;

/// A failed comedilib call.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Error {
    /// The comedilib function (or what the wrapper checked).
    pub call: &'static str,
    /// `comedi_errno()` at the time (0 when the wrapper itself refused).
    pub code: i32,
    /// The library's message.
    pub message: String,
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.call, self.message)
    }
}

impl std::error::Error for Error {}

fn last_error(call: &'static str) -> Error {
    // SAFETY: comedi_errno reads a thread-local; comedi_strerror returns a static string
    // (or NULL), never freed by the caller.
    let code = unsafe { ffi::comedi_errno() };
    let msg = unsafe { ffi::comedi_strerror(code) };
    let message = if msg.is_null() {
        format!("error {code}")
    } else {
        // SAFETY: non-null, NUL-terminated static string from comedilib.
        unsafe { CStr::from_ptr(msg) }.to_string_lossy().into_owned()
    };
    Error { call, code, message }
}

fn refused(call: &'static str, message: impl Into<String>) -> Error {
    Error { call, code: 0, message: message.into() }
}

fn check(call: &'static str, r: c_int) -> Result<c_uint, Error> {
    if r < 0 {
        Err(last_error(call))
    } else {
        Ok(r as c_uint)
    }
}

/// Kinds of subdevice the backend looks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubdeviceKind {
    /// Analog input.
    AnalogInput,
    /// Analog output.
    AnalogOutput,
    /// Digital output.
    DigitalOutput,
    /// Digital input/output (configurable per channel).
    DigitalIo,
}

impl SubdeviceKind {
    fn code(self) -> c_int {
        (match self {
            SubdeviceKind::AnalogInput => ffi::COMEDI_SUBD_AI,
            SubdeviceKind::AnalogOutput => ffi::COMEDI_SUBD_AO,
            SubdeviceKind::DigitalOutput => ffi::COMEDI_SUBD_DO,
            SubdeviceKind::DigitalIo => ffi::COMEDI_SUBD_DIO,
        }) as c_int
    }
}

/// One range of a channel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Physical value at code 0.
    pub min: f64,
    /// Physical value at `maxdata`.
    pub max: f64,
    /// Unit: `UNIT_volt` (0), `UNIT_mA` (1), `UNIT_none` (2).
    pub unit: u32,
}

/// Raw code → physical value for one channel and range: the board's calibration
/// polynomial (software calibration file or hardware calibration), or the nominal
/// linear map of the range when the board offers none.
#[derive(Debug, Clone, Copy)]
pub enum Converter {
    /// A calibration polynomial (`comedi_to_physical`).
    Polynomial(ffi::comedi_polynomial_t),
    /// The range's nominal line: `min + code / maxdata · (max − min)`.
    Linear {
        /// The range.
        range: Range,
        /// The channel's largest code.
        maxdata: u32,
    },
}

impl Converter {
    /// The physical value of a raw code (NaN for an out-of-range code on the nominal line).
    pub fn to_physical(&self, code: u32) -> f64 {
        match self {
            // SAFETY: the polynomial is a plain value owned by self.
            Converter::Polynomial(p) => unsafe { ffi::comedi_to_physical(code, p) },
            Converter::Linear { range, maxdata } => {
                if *maxdata == 0 || code > *maxdata {
                    return f64::NAN;
                }
                range.min + f64::from(code) / f64::from(*maxdata) * (range.max - range.min)
            }
        }
    }

    /// True if this is the board's calibration rather than the nominal line.
    pub fn is_calibrated(&self) -> bool {
        matches!(self, Converter::Polynomial(_))
    }
}

/// An open comedi device (`/dev/comediN`); closed on drop.
#[derive(Debug)]
pub struct Device {
    it: NonNull<ffi::comedi_t>,
    path: String,
}

// SAFETY: a comedi_t handle may be used from any one thread at a time; `Device` is not
// Sync, so moving it to the loop thread is the only sharing allowed.
unsafe impl Send for Device {}

impl Device {
    /// Open a device file.
    pub fn open(path: &Path) -> Result<Device, Error> {
        let s = path.to_string_lossy().into_owned();
        let c = CString::new(s.clone()).map_err(|_| refused("comedi_open", "path contains a NUL byte"))?;
        // SAFETY: `c` is a valid NUL-terminated string for the duration of the call.
        let it = unsafe { ffi::comedi_open(c.as_ptr()) };
        let it = NonNull::new(it).ok_or_else(|| last_error("comedi_open"))?;
        Ok(Device { it, path: s })
    }

    fn raw(&self) -> *mut ffi::comedi_t {
        self.it.as_ptr()
    }

    /// The device file this was opened from.
    pub fn path(&self) -> &str {
        &self.path
    }

    /// The driver's and the board's names (for the recording's metadata).
    pub fn names(&self) -> (String, String) {
        let s = |p: *const c_char| {
            if p.is_null() {
                String::new()
            } else {
                // SAFETY: comedilib returns strings owned by the handle, valid while it is open.
                unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned()
            }
        };
        // SAFETY: valid handle.
        unsafe { (s(ffi::comedi_get_driver_name(self.raw())), s(ffi::comedi_get_board_name(self.raw()))) }
    }

    /// The first subdevice of a kind.
    pub fn find_subdevice(&self, kind: SubdeviceKind) -> Result<u32, Error> {
        // SAFETY: valid handle.
        check("comedi_find_subdevice_by_type", unsafe {
            ffi::comedi_find_subdevice_by_type(self.raw(), kind.code(), 0)
        })
    }

    /// Number of subdevices.
    pub fn n_subdevices(&self) -> Result<u32, Error> {
        // SAFETY: valid handle.
        check("comedi_get_n_subdevices", unsafe { ffi::comedi_get_n_subdevices(self.raw()) })
    }

    /// Subdevice flags (`SDF_*`).
    pub fn subdevice_flags(&self, subdevice: u32) -> Result<u32, Error> {
        // SAFETY: valid handle.
        check("comedi_get_subdevice_flags", unsafe { ffi::comedi_get_subdevice_flags(self.raw(), subdevice) })
    }

    /// Number of channels of a subdevice.
    pub fn n_channels(&self, subdevice: u32) -> Result<u32, Error> {
        // SAFETY: valid handle.
        check("comedi_get_n_channels", unsafe { ffi::comedi_get_n_channels(self.raw(), subdevice) })
    }

    /// Number of ranges of a channel.
    pub fn n_ranges(&self, subdevice: u32, channel: u32) -> Result<u32, Error> {
        // SAFETY: valid handle.
        check("comedi_get_n_ranges", unsafe { ffi::comedi_get_n_ranges(self.raw(), subdevice, channel) })
    }

    /// Largest raw code of a channel.
    pub fn maxdata(&self, subdevice: u32, channel: u32) -> Result<u32, Error> {
        // SAFETY: valid handle.
        let m = unsafe { ffi::comedi_get_maxdata(self.raw(), subdevice, channel) };
        if m == 0 {
            return Err(last_error("comedi_get_maxdata"));
        }
        Ok(m)
    }

    /// A range of a channel.
    pub fn range(&self, subdevice: u32, channel: u32, range: u32) -> Result<Range, Error> {
        // SAFETY: valid handle; the returned pointer is owned by comedilib and read at once.
        let r = unsafe { ffi::comedi_get_range(self.raw(), subdevice, channel, range) };
        if r.is_null() {
            return Err(last_error("comedi_get_range"));
        }
        // SAFETY: non-null pointer to a comedi_range owned by the handle.
        let r = unsafe { *r };
        Ok(Range { min: r.min, max: r.max, unit: r.unit })
    }

    /// Bytes per sample in the subdevice's read buffer (2, or 4 with `SDF_LSAMPL`).
    pub fn sample_size(&self, subdevice: u32) -> Result<usize, Error> {
        let f = self.subdevice_flags(subdevice)?;
        Ok(if f & ffi::SDF_LSAMPL != 0 { 4 } else { 2 })
    }

    /// The converter of a channel and range: from the software calibration file if
    /// the subdevice is soft-calibrated (`comedi_soft_calibrate` writes it), else the
    /// hardware calibration; the nominal line of the range if neither is available.
    pub fn converter(&self, subdevice: u32, channel: u32, range: u32) -> Result<Converter, Error> {
        let flags = self.subdevice_flags(subdevice)?;
        let mut poly = ffi::comedi_polynomial_t { coefficients: [0.0; 4], expansion_origin: 0.0, order: 0 };
        if flags & ffi::SDF_SOFT_CALIBRATED != 0 {
            // SAFETY: valid handle; the path is malloc'd by comedilib and freed here.
            let path = unsafe { ffi::comedi_get_default_calibration_path(self.raw()) };
            if !path.is_null() {
                // SAFETY: path is a NUL-terminated string; the calibration is freed below.
                let cal = unsafe { ffi::comedi_parse_calibration_file(path) };
                unsafe { libc::free(path.cast()) };
                if !cal.is_null() {
                    // SAFETY: cal is a valid parsed calibration, poly a valid out-pointer.
                    let r = unsafe {
                        ffi::comedi_get_softcal_converter(
                            subdevice,
                            channel,
                            range,
                            ffi::COMEDI_TO_PHYSICAL,
                            cal,
                            &mut poly,
                        )
                    };
                    unsafe { ffi::comedi_cleanup_calibration(cal) };
                    if r >= 0 {
                        return Ok(Converter::Polynomial(poly));
                    }
                }
            }
        } else {
            // SAFETY: valid handle and out-pointer.
            let r = unsafe {
                ffi::comedi_get_hardcal_converter(
                    self.raw(),
                    subdevice,
                    channel,
                    range,
                    ffi::COMEDI_TO_PHYSICAL,
                    &mut poly,
                )
            };
            if r >= 0 {
                return Ok(Converter::Polynomial(poly));
            }
        }
        Ok(Converter::Linear {
            range: self.range(subdevice, channel, range)?,
            maxdata: self.maxdata(subdevice, channel)?,
        })
    }

    /// Start hardware-timed buffered acquisition on `subdevice`: one scan of
    /// `chanlist` (channel specifiers from [`crate::cr_pack`]) every `period_ns`,
    /// paced by the card's scan clock, running until [`Device::cancel`]. The command is
    /// tested (and adjusted by the driver) up to three times; a driver that cannot
    /// keep the scan period exactly is refused rather than silently run slower.
    pub fn start_acquisition(&self, subdevice: u32, chanlist: &mut [u32], period_ns: u32) -> Result<(), Error> {
        if chanlist.is_empty() {
            return Err(refused("comedi_command", "empty channel list"));
        }
        let n = chanlist.len() as c_uint;
        // SAFETY: zeroed comedi_cmd is a valid value (integers and null pointers).
        let mut cmd: ffi::comedi_cmd = unsafe { std::mem::zeroed() };
        // SAFETY: valid handle and out-pointer.
        check("comedi_get_cmd_generic_timed", unsafe {
            ffi::comedi_get_cmd_generic_timed(self.raw(), subdevice, &mut cmd, n, period_ns)
        })?;
        cmd.chanlist = chanlist.as_mut_ptr();
        cmd.chanlist_len = n;
        cmd.scan_end_arg = n;
        cmd.stop_src = ffi::TRIG_NONE;
        cmd.stop_arg = 0;
        for _ in 0..3 {
            // SAFETY: cmd points to chanlist, which outlives the call.
            let r = unsafe { ffi::comedi_command_test(self.raw(), &mut cmd) };
            if r < 0 {
                return Err(last_error("comedi_command_test"));
            }
            if r == 0 {
                break;
            }
        }
        if cmd.scan_begin_src != ffi::TRIG_TIMER || cmd.scan_begin_arg != period_ns {
            return Err(refused(
                "comedi_command_test",
                format!(
                    "the card cannot scan {n} channels every {period_ns} ns (it offers scan_begin_src {}, arg {} ns)",
                    cmd.scan_begin_src, cmd.scan_begin_arg
                ),
            ));
        }
        // SAFETY: as above; comedilib copies the chanlist into the kernel.
        check("comedi_command", unsafe { ffi::comedi_command(self.raw(), &mut cmd) })?;
        Ok(())
    }

    /// Stop a running command.
    pub fn cancel(&self, subdevice: u32) -> Result<(), Error> {
        // SAFETY: valid handle.
        check("comedi_cancel", unsafe { ffi::comedi_cancel(self.raw(), subdevice) }).map(|_| ())
    }

    /// Bytes acquired and not yet read (overrun detection: more than a few scans
    /// waiting means the loop is behind the scan clock).
    pub fn buffer_contents(&self, subdevice: u32) -> Result<u32, Error> {
        // SAFETY: valid handle.
        check("comedi_get_buffer_contents", unsafe { ffi::comedi_get_buffer_contents(self.raw(), subdevice) })
    }

    /// Read raw bytes of acquired samples from the device file (blocks until data
    /// arrive: this is what paces the loop). `Ok(0)` means the acquisition ended; an
    /// `EPIPE` error is a buffer overflow (the loop fell too far behind).
    pub fn read(&self, buf: &mut [u8]) -> io::Result<usize> {
        // SAFETY: valid handle.
        let fd = unsafe { ffi::comedi_fileno(self.raw()) };
        if fd < 0 {
            return Err(io::Error::other("comedi_fileno failed"));
        }
        loop {
            // SAFETY: fd is the handle's open descriptor; buf is valid for its length.
            let r = unsafe { libc::read(fd, buf.as_mut_ptr().cast(), buf.len()) };
            if r >= 0 {
                return Ok(r as usize);
            }
            let e = io::Error::last_os_error();
            if e.kind() != io::ErrorKind::Interrupted {
                return Err(e);
            }
        }
    }

    /// Configure a DIO channel as output.
    pub fn dio_config_output(&self, subdevice: u32, channel: u32) -> Result<(), Error> {
        // SAFETY: valid handle.
        check("comedi_dio_config", unsafe {
            ffi::comedi_dio_config(self.raw(), subdevice, channel, ffi::COMEDI_OUTPUT)
        })
        .map(|_| ())
    }

    /// Set a digital output.
    pub fn dio_write(&self, subdevice: u32, channel: u32, on: bool) -> Result<(), Error> {
        // SAFETY: valid handle.
        check("comedi_dio_write", unsafe { ffi::comedi_dio_write(self.raw(), subdevice, channel, c_uint::from(on)) })
            .map(|_| ())
    }

    /// Write a raw code to an analog output.
    pub fn data_write(&self, subdevice: u32, channel: u32, range: u32, aref: u32, code: u32) -> Result<(), Error> {
        // SAFETY: valid handle.
        check("comedi_data_write", unsafe { ffi::comedi_data_write(self.raw(), subdevice, channel, range, aref, code) })
            .map(|_| ())
    }

    /// Write a physical value (in the range's unit) to an analog output, through the
    /// nominal line of the range (clamped to it).
    pub fn analog_write(&self, subdevice: u32, channel: u32, range: u32, aref: u32, value: f64) -> Result<(), Error> {
        let r = self.range(subdevice, channel, range)?;
        let maxdata = self.maxdata(subdevice, channel)?;
        if !value.is_finite() || r.max <= r.min {
            return Err(refused("comedi_data_write", format!("cannot write {value} to range {}..{}", r.min, r.max)));
        }
        let code = ((value - r.min) / (r.max - r.min) * f64::from(maxdata)).round().clamp(0.0, f64::from(maxdata));
        self.data_write(subdevice, channel, range, aref, code as u32)
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: the handle is valid and closed exactly once.
        unsafe {
            ffi::comedi_close(self.raw());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn opening_a_missing_device_is_an_error_not_a_crash() {
        let e = Device::open(Path::new("/dev/comedi-does-not-exist")).unwrap_err();
        assert_eq!(e.call, "comedi_open");
        assert!(!e.message.is_empty());
    }

    #[test]
    fn nominal_line_by_hand() {
        let c = Converter::Linear { range: Range { min: -10.0, max: 10.0, unit: ffi::UNIT_volt }, maxdata: 65535 };
        assert_eq!(c.to_physical(0), -10.0);
        assert_eq!(c.to_physical(65535), 10.0);
        assert!((c.to_physical(32768) - 20.0 * 32768.0 / 65535.0 + 10.0).abs() < 1e-12);
        assert!(c.to_physical(70000).is_nan());
        assert!(!c.is_calibrated());
    }

    #[test]
    fn polynomial_goes_through_libcomedi() {
        // volts = 0.5 + 2e-3 · (code − 100): order 1 around the expansion origin 100.
        let p = ffi::comedi_polynomial_t { coefficients: [0.5, 2e-3, 0.0, 0.0], expansion_origin: 100.0, order: 1 };
        let c = Converter::Polynomial(p);
        assert!((c.to_physical(100) - 0.5).abs() < 1e-12);
        assert!((c.to_physical(600) - 1.5).abs() < 1e-12);
        assert!(c.is_calibrated());
    }
}
