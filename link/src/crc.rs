//! CRC-32/ISO-HDLC (the CRC of Ethernet, zlib and PNG): reflected polynomial 0xEDB88320,
//! initial value and final XOR 0xFFFF_FFFF. Its Hamming distance is at least 4 up to
//! 11 454 bytes of data, far more than a frame holds: every 1-, 2- and 3-bit error and
//! every burst of up to 32 bits is detected.
//!
//! ```
//! // The catalogue's check value: the CRC of the ASCII string "123456789".
//! assert_eq!(omnifuzz_link::crc::crc32(b"123456789"), 0xCBF4_3926);
//! ```

/// The byte-wise table, built at compile time (1 KiB of flash on the target).
const TABLE: [u32; 256] = table();

const fn table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

/// The CRC-32/ISO-HDLC of `data`.
pub fn crc32(data: &[u8]) -> u32 {
    !data.iter().fold(!0u32, |c, &b| TABLE[((c ^ b as u32) & 0xFF) as usize] ^ (c >> 8))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bit-at-a-time definition the table must agree with.
    fn bitwise(data: &[u8]) -> u32 {
        let mut c = !0u32;
        for &b in data {
            c ^= b as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        !c
    }

    #[test]
    fn the_table_is_the_polynomial_and_the_check_values_hold() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        let mut data = [0u8; 300];
        for (i, b) in data.iter_mut().enumerate() {
            *b = (i * 7 + 3) as u8;
        }
        for n in [0, 1, 2, 3, 31, 255, 300] {
            assert_eq!(crc32(&data[..n]), bitwise(&data[..n]), "{n} bytes");
        }
    }
}
