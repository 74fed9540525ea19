//! CRC-8/AUTOSAR (polynomial 0x2F, init 0xFF, final XOR 0xFF), the end-to-end checksum
//! of the command, control, status, edge and clock frames.
//!
//! CAN's own CRC-15 protects a frame on the wire; this one protects it end to end
//! (a stale transmit buffer, a firmware bug that copies the wrong bytes, a frame
//! written under a wrong identifier), which is why the identifier is part of the
//! checksummed data. 0x2F is AUTOSAR E2E profile 2's polynomial: Hamming distance 4
//! up to 119 data bits, enough for our ≤ 9 bytes.

const POLY: u8 = 0x2F;

/// Lookup table, built at compile time.
const TABLE: [u8; 256] = {
    let mut t = [0u8; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u8;
        let mut b = 0;
        while b < 8 {
            c = if c & 0x80 != 0 { (c << 1) ^ POLY } else { c << 1 };
            b += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
};

/// CRC-8/AUTOSAR of `data`.
pub fn crc8(data: &[u8]) -> u8 {
    crc8_update(0xFF, data) ^ 0xFF
}

/// Continue a CRC over more bytes (`state` starts at 0xFF; XOR the result with 0xFF).
fn crc8_update(mut state: u8, data: &[u8]) -> u8 {
    for &b in data {
        state = TABLE[(state ^ b) as usize];
    }
    state
}

/// The frame checksum: CRC-8/AUTOSAR over the 11-bit identifier (two bytes, little
/// endian) followed by the payload bytes before the CRC byte.
pub fn frame_crc(id: u16, payload: &[u8]) -> u8 {
    crc8_update(crc8_update(0xFF, &id.to_le_bytes()), payload) ^ 0xFF
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_value_of_the_catalogue() {
        // The CRC catalogue's check value for CRC-8/AUTOSAR over "123456789".
        assert_eq!(crc8(b"123456789"), 0xDF);
        assert_eq!(crc8(&[]), 0x00);
    }

    #[test]
    fn bitwise_and_table_agree() {
        fn slow(data: &[u8]) -> u8 {
            let mut c = 0xFFu8;
            for &b in data {
                c ^= b;
                for _ in 0..8 {
                    c = if c & 0x80 != 0 { (c << 1) ^ POLY } else { c << 1 };
                }
            }
            c ^ 0xFF
        }
        for data in [&b"a"[..], b"\x00\x00", b"\xff\x10\x20\x30", b"booster"] {
            assert_eq!(crc8(data), slow(data));
        }
    }

    #[test]
    fn frame_crc_covers_the_identifier() {
        assert_eq!(frame_crc(0x010, &[1, 2, 3]), crc8(&[0x10, 0x00, 1, 2, 3]));
        assert_ne!(frame_crc(0x010, &[1, 2, 3]), frame_crc(0x011, &[1, 2, 3]));
    }
}
