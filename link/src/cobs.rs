//! Consistent Overhead Byte Stuffing (Cheshire and Baker, 1999): a byte string rewritten
//! without zero bytes, at most one byte longer per 254, so that a zero can delimit frames.
//! Each group is a code byte `n` (1–255) followed by `n − 1` data bytes; a group with
//! `n < 255` stands for its data and one zero, except the last, whose zero is implied by
//! the end.
//!
//! ```
//! use omnifuzz_link::cobs;
//! let mut enc = [0u8; 8];
//! let n = cobs::encode(&[0x11, 0x00, 0x22], &mut enc).unwrap();
//! assert_eq!(&enc[..n], &[0x02, 0x11, 0x02, 0x22]);
//! let mut dec = [0u8; 8];
//! let m = cobs::decode(&enc[..n], &mut dec).unwrap();
//! assert_eq!(&dec[..m], &[0x11, 0x00, 0x22]);
//! ```

/// The longest encoding of `n` bytes: one code byte per started 254-byte run, plus one.
pub const fn max_encoded_len(n: usize) -> usize {
    n + n / 254 + 1
}

/// Why a COBS string could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// A zero byte inside the string (a zero only ever delimits).
    Zero,
    /// A group's code promises more bytes than the string has: it was cut short.
    Truncated,
    /// The output buffer is too small for the decoded bytes.
    Overflow,
}

/// Encodes `data` into `out`, returning the encoded length, or `None` when `out` is
/// shorter than [`max_encoded_len`]`(data.len())` would need.
pub fn encode(data: &[u8], out: &mut [u8]) -> Option<usize> {
    if out.len() < max_encoded_len(data.len()) {
        return None;
    }
    // `code_at` is where the current group's code byte goes once its length is known.
    let (mut code_at, mut len, mut code) = (0usize, 1usize, 1u8);
    for &b in data {
        if b == 0 {
            out[code_at] = code;
            (code_at, len, code) = (len, len + 1, 1);
        } else {
            out[len] = b;
            len += 1;
            code += 1;
            if code == 0xFF {
                out[code_at] = code;
                (code_at, len, code) = (len, len + 1, 1);
            }
        }
    }
    out[code_at] = code;
    Some(len)
}

/// Decodes the COBS string `enc` (without its delimiter) into `out`, returning the
/// decoded length.
pub fn decode(enc: &[u8], out: &mut [u8]) -> Result<usize, DecodeError> {
    let (mut i, mut len) = (0usize, 0usize);
    while i < enc.len() {
        let code = enc[i] as usize;
        if code == 0 {
            return Err(DecodeError::Zero);
        }
        i += 1;
        let data = enc.get(i..i + code - 1).ok_or(DecodeError::Truncated)?;
        if data.contains(&0) {
            return Err(DecodeError::Zero);
        }
        out.get_mut(len..len + data.len()).ok_or(DecodeError::Overflow)?.copy_from_slice(data);
        len += data.len();
        i += data.len();
        // A short group stands for its data and a zero, unless it ends the string.
        if code < 0xFF && i < enc.len() {
            *out.get_mut(len).ok_or(DecodeError::Overflow)? = 0;
            len += 1;
        }
    }
    Ok(len)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(data: &[u8]) {
        let mut enc = [0u8; 1100];
        let n = encode(data, &mut enc).expect("room");
        assert!(n <= max_encoded_len(data.len()));
        assert!(!enc[..n].contains(&0), "no zero in {:?}", &enc[..n]);
        let mut dec = [0u8; 1100];
        let m = decode(&enc[..n], &mut dec).expect("decodes");
        assert_eq!(&dec[..m], data);
    }

    #[test]
    fn every_length_and_every_placement_of_zeros_round_trips() {
        round_trip(&[]);
        round_trip(&[0]);
        round_trip(&[0, 0]);
        // Runs around the 254-byte group boundary, with and without zeros in them.
        let mut data = [0u8; 1000];
        for n in [1, 253, 254, 255, 256, 508, 509, 1000] {
            for (i, b) in data.iter_mut().enumerate() {
                *b = (i % 251) as u8 + 1;
            }
            round_trip(&data[..n]);
            for zero_every in [1, 2, 7, 254, 255] {
                for (i, b) in data.iter_mut().enumerate() {
                    *b = if i % zero_every == zero_every - 1 { 0 } else { (i % 251) as u8 + 1 };
                }
                round_trip(&data[..n]);
            }
        }
    }

    #[test]
    fn a_cut_a_stray_zero_and_a_small_buffer_are_errors_not_panics() {
        let mut enc = [0u8; 16];
        let n = encode(&[1, 2, 3, 4, 5], &mut enc).unwrap();
        let mut out = [0u8; 16];
        assert_eq!(decode(&enc[..n - 1], &mut out), Err(DecodeError::Truncated));
        let mut zeroed = enc;
        zeroed[2] = 0;
        assert_eq!(decode(&zeroed[..n], &mut out), Err(DecodeError::Zero));
        assert_eq!(decode(&enc[..n], &mut out[..3]), Err(DecodeError::Overflow));
        assert_eq!(encode(&[1, 2, 3], &mut [0u8; 3]), None);
        // Every byte string either decodes or is refused; none panics.
        for a in 0..=255u8 {
            for b in [0u8, 1, 2, 3, 254, 255] {
                let _ = decode(&[a, b, a], &mut out);
                let _ = decode(&[a, b], &mut out[..1]);
            }
        }
    }
}
