//! FFI bindings to comedilib (Debian `libcomedi-dev` 0.11) and thin safe wrappers.
//!
//! - [`ffi`] (feature `comedi`): the raw bindings, generated once by bindgen from the
//!   installed `comedilib.h` and committed (`src/bindings.rs`; `regenerate.sh` redoes
//!   it), so building needs no libclang. bindgen's layout assertions are `const`
//!   items: a header whose structs differ from the committed ones fails to compile;
//!   [`layout`] repeats the ones the backend relies on, by hand from the C header.
//! - [`Device`] (feature `comedi`): what the DEHA backend needs: open/close,
//!   subdevice and range queries, a hardware-timed acquisition command
//!   ([`Device::start_acquisition`]), reading scans from the device file, conversion to
//!   physical units with the board's calibration ([`Converter`]), digital and analog
//!   output.
//! - [`cr_pack`] / [`cr_pack_flags`] (always): the `CR_PACK` macros of `comedi.h`,
//!   which bindgen cannot translate.
//!
//! Without the feature the crate links nothing, so a default workspace build needs no
//! C library.

#![cfg_attr(not(feature = "comedi"), allow(dead_code))]

/// `AREF_GROUND` of `comedi.h`: single-ended, referenced to the card's ground.
pub const AREF_GROUND: u32 = 0;
/// `AREF_COMMON`: single-ended, referenced to a common-mode input.
pub const AREF_COMMON: u32 = 1;
/// `AREF_DIFF`: differential.
pub const AREF_DIFF: u32 = 2;
/// `AREF_OTHER`: board-specific.
pub const AREF_OTHER: u32 = 3;
/// `CR_FLAGS_MASK`: the bits of a channel specifier that hold flags (26–31).
pub const CR_FLAGS_MASK: u32 = 0xFC00_0000;

/// `CR_PACK(chan, rng, aref)`: a channel specifier for chanlists and instructions:
/// `((aref & 0x3) << 24) | ((rng & 0xff) << 16) | chan`. As in C, `chan` is not masked
/// (a channel ≥ 2¹⁶ spills into the range bits; callers keep channels below that).
pub const fn cr_pack(chan: u32, range: u32, aref: u32) -> u32 {
    ((aref & 0x3) << 24) | ((range & 0xff) << 16) | chan
}

/// `CR_PACK_FLAGS(chan, range, aref, flags)`: [`cr_pack`] plus flag bits
/// (`CR_ALT_FILTER`, `CR_ALT_SOURCE`, `CR_EDGE`, `CR_INVERT`), masked to
/// [`CR_FLAGS_MASK`].
pub const fn cr_pack_flags(chan: u32, range: u32, aref: u32, flags: u32) -> u32 {
    cr_pack(chan, range, aref) | (flags & CR_FLAGS_MASK)
}

/// `CR_CHAN(a)`: the channel of a specifier.
pub const fn cr_chan(a: u32) -> u32 {
    a & 0xffff
}

/// `CR_RANGE(a)`: the range of a specifier.
pub const fn cr_range(a: u32) -> u32 {
    (a >> 16) & 0xff
}

/// `CR_AREF(a)`: the analog reference of a specifier.
pub const fn cr_aref(a: u32) -> u32 {
    (a >> 24) & 0x03
}

/// The raw bindings (bindgen output, committed).
#[cfg(feature = "comedi")]
#[allow(non_camel_case_types, non_upper_case_globals, non_snake_case, dead_code, missing_docs)]
#[allow(clippy::all)]
pub mod ffi {
    include!("bindings.rs");
}

/// Hand-written layout checks of the structs the backend passes to the library,
/// from the C declarations in `comedi.h` / `comedilib.h` on x86_64 (LP64).
#[cfg(feature = "comedi")]
pub mod layout {
    use super::ffi;
    use core::mem::{align_of, offset_of, size_of};

    // struct comedi_cmd: 12 unsigned ints (48 bytes), unsigned int *chanlist at 48,
    // chanlist_len at 56, sampl_t *data at 64, data_len at 72, padded to 80.
    const _: () = assert!(size_of::<ffi::comedi_cmd>() == 80);
    const _: () = assert!(align_of::<ffi::comedi_cmd>() == 8);
    const _: () = assert!(offset_of!(ffi::comedi_cmd, chanlist) == 48);
    const _: () = assert!(offset_of!(ffi::comedi_cmd, chanlist_len) == 56);
    const _: () = assert!(offset_of!(ffi::comedi_cmd, data_len) == 72);
    // comedi_range: double min, double max, unsigned int unit → 24.
    const _: () = assert!(size_of::<ffi::comedi_range>() == 24);
    // comedi_polynomial_t: double coefficients[4], double expansion_origin, unsigned order → 48.
    const _: () = assert!(size_of::<ffi::comedi_polynomial_t>() == 48);
    const _: () = assert!(offset_of!(ffi::comedi_polynomial_t, order) == 40);
    // comedi_insn: insn, n, data*, subdev, chanspec, unused[3] → 40.
    const _: () = assert!(size_of::<ffi::comedi_insn>() == 40);
    // Sample types.
    const _: () = assert!(size_of::<ffi::sampl_t>() == 2);
    const _: () = assert!(size_of::<ffi::lsampl_t>() == 4);
    // The constants repeated at the crate root agree with the header.
    const _: () = assert!(super::AREF_GROUND == ffi::AREF_GROUND);
    const _: () = assert!(super::AREF_COMMON == ffi::AREF_COMMON);
    const _: () = assert!(super::AREF_DIFF == ffi::AREF_DIFF);
    const _: () = assert!(super::AREF_OTHER == ffi::AREF_OTHER);
    const _: () = assert!(super::CR_FLAGS_MASK == ffi::CR_FLAGS_MASK);
}

#[cfg(feature = "comedi")]
mod device;
#[cfg(feature = "comedi")]
pub use device::{Converter, Device, Error, Range, SubdeviceKind};

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cr_pack_by_hand() {
        assert_eq!(cr_pack(0, 0, AREF_GROUND), 0);
        // chan 5, range 2, differential: 0x02 << 24 | 0x02 << 16 | 5.
        assert_eq!(cr_pack(5, 2, AREF_DIFF), 0x0202_0005);
        assert_eq!(cr_pack(15, 0, AREF_COMMON), 0x0100_000F);
        // Range and aref are masked as in the macro.
        assert_eq!(cr_pack(1, 0x1FF, 7), 0x03FF_0001);
        assert_eq!(cr_pack(0xFFFF, 0xFF, AREF_OTHER), 0x03FF_FFFF);
    }

    #[test]
    fn cr_pack_flags_by_hand() {
        const CR_ALT_FILTER: u32 = 1 << 26;
        const CR_INVERT: u32 = 1 << 31;
        assert_eq!(cr_pack_flags(3, 1, AREF_GROUND, CR_ALT_FILTER), 0x0401_0003);
        assert_eq!(cr_pack_flags(3, 1, AREF_GROUND, CR_INVERT | CR_ALT_FILTER), 0x8401_0003);
        // Non-flag bits of `flags` are dropped.
        assert_eq!(cr_pack_flags(3, 1, AREF_GROUND, 0x00FF_FFFF), cr_pack(3, 1, AREF_GROUND));
    }

    #[test]
    fn unpack_inverts_pack() {
        for (c, r, a) in [(0, 0, 0), (7, 3, 2), (0xFFFF, 0xFF, 3), (31, 1, 1)] {
            let p = cr_pack(c, r, a);
            assert_eq!((cr_chan(p), cr_range(p), cr_aref(p)), (c, r, a));
        }
    }

    #[cfg(feature = "comedi")]
    #[test]
    fn macros_agree_with_the_header_constants() {
        assert_eq!(cr_pack_flags(2, 1, ffi::AREF_DIFF, ffi::CR_ALT_FILTER), 0x0601_0002);
        assert_eq!(ffi::CR_ALT_FILTER, 1 << 26);
        assert_eq!(ffi::CR_INVERT, 1 << 31);
    }
}
