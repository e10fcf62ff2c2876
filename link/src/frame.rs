//! One frame: its layout, its encoding, and why a received one is refused.

use crate::{cobs, crc};

/// The most payload a frame carries, bytes: the largest message (224) with room to spare.
pub const MAX_PAYLOAD: usize = 256;
/// Bytes before the payload: the kind and the sequence number.
pub const HEADER: usize = 3;
/// Bytes after the payload: the CRC.
pub const TRAILER: usize = 4;
/// The longest frame before COBS.
pub const MAX_RAW: usize = HEADER + MAX_PAYLOAD + TRAILER;
/// The longest frame on the wire: COBS-encoded, with its delimiter.
pub const MAX_FRAME: usize = cobs::max_encoded_len(MAX_RAW) + 1;

/// A received frame whose checksum held.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Frame<'a> {
    /// What the payload is (the link's user decides).
    pub kind: u8,
    /// The sender's sequence number.
    pub seq: u16,
    /// The payload's bytes.
    pub payload: &'a [u8],
}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EncodeError {
    /// The payload is longer than [`MAX_PAYLOAD`].
    PayloadTooLong(usize),
    /// The output buffer is shorter than [`MAX_FRAME`] would guarantee for this payload.
    BufferTooShort,
}

/// Why a received frame was refused; each is counted ([`crate::Counts`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// The bytes between two delimiters are not a COBS string (a cut, a lost byte).
    Cobs,
    /// More bytes than the longest frame arrived before a delimiter (a lost delimiter,
    /// noise): dropped up to the next one.
    TooLong,
    /// Fewer bytes than a header and a CRC.
    TooShort,
    /// The CRC does not match: some bit of the frame changed on the way.
    Crc,
}

/// Writes the frame `kind`, `seq`, `payload` into `out` as it goes on the wire (COBS, then
/// the `0x00` delimiter) and returns its length.
pub fn encode(kind: u8, seq: u16, payload: &[u8], out: &mut [u8]) -> Result<usize, EncodeError> {
    if payload.len() > MAX_PAYLOAD {
        return Err(EncodeError::PayloadTooLong(payload.len()));
    }
    let mut raw = [0u8; MAX_RAW];
    let n = HEADER + payload.len();
    raw[0] = kind;
    raw[1..HEADER].copy_from_slice(&seq.to_le_bytes());
    raw[HEADER..n].copy_from_slice(payload);
    let crc = crc::crc32(&raw[..n]);
    raw[n..n + TRAILER].copy_from_slice(&crc.to_le_bytes());
    let m = cobs::encode(&raw[..n + TRAILER], out).ok_or(EncodeError::BufferTooShort)?;
    *out.get_mut(m).ok_or(EncodeError::BufferTooShort)? = 0;
    Ok(m + 1)
}

/// Checks a decoded (un-stuffed) frame and splits it.
pub(crate) fn parse(raw: &[u8]) -> Result<Frame<'_>, Reject> {
    if raw.len() < HEADER + TRAILER {
        return Err(Reject::TooShort);
    }
    let (body, tail) = raw.split_at(raw.len() - TRAILER);
    let sent = u32::from_le_bytes([tail[0], tail[1], tail[2], tail[3]]);
    if crc::crc32(body) != sent {
        return Err(Reject::Crc);
    }
    Ok(Frame { kind: body[0], seq: u16::from_le_bytes([body[1], body[2]]), payload: &body[HEADER..] })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_payload_too_long_or_a_short_buffer_is_refused() {
        let big = [1u8; MAX_PAYLOAD + 1];
        assert_eq!(
            encode(0, 0, &big, &mut [0u8; 2 * MAX_FRAME]),
            Err(EncodeError::PayloadTooLong(MAX_PAYLOAD + 1))
        );
        assert_eq!(encode(0, 0, &[1, 2, 3], &mut [0u8; 8]), Err(EncodeError::BufferTooShort));
        // The longest payload of the worst kind (no zeros: the most groups) fits MAX_FRAME.
        let mut out = [0u8; MAX_FRAME];
        let n = encode(0xFF, 0xFFFF, &[0xAB; MAX_PAYLOAD], &mut out).unwrap();
        assert!(n <= MAX_FRAME);
    }

    #[test]
    fn a_frame_too_short_for_its_header_and_crc_is_refused() {
        assert_eq!(parse(&[1, 2, 3, 4, 5, 6]), Err(Reject::TooShort));
        assert_eq!(parse(&[]), Err(Reject::TooShort));
    }
}
