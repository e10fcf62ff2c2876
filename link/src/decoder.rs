//! The receiving end: bytes in, one at a time, frames (or refusals) out.

use crate::cobs;
use crate::frame::{Frame, MAX_FRAME, MAX_RAW, Reject, parse};

/// What a [`Decoder`] has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Counts {
    /// Frames whose checksum held.
    pub frames: u64,
    /// Refused: not a COBS string.
    pub cobs: u64,
    /// Refused: longer than any frame before a delimiter.
    pub too_long: u64,
    /// Refused: shorter than a header and a CRC.
    pub too_short: u64,
    /// Refused: the CRC did not match.
    pub crc: u64,
}

impl Counts {
    /// Every refusal, whatever its cause.
    pub fn rejected(&self) -> u64 {
        self.cobs + self.too_long + self.too_short + self.crc
    }
}

/// A streaming frame decoder with fixed buffers. Bytes up to a `0x00` are one frame;
/// an empty one (two zeros in a row, or a zero sent to resynchronize) is skipped silently.
#[derive(Debug, Clone)]
pub struct Decoder {
    wire: [u8; MAX_FRAME],
    len: usize,
    /// More than a frame's worth arrived since the last delimiter: drop to the next one.
    overflowed: bool,
    raw: [u8; MAX_RAW],
    counts: Counts,
}

impl Default for Decoder {
    fn default() -> Self {
        Decoder::new()
    }
}

impl Decoder {
    /// A decoder that has seen nothing.
    pub const fn new() -> Decoder {
        Decoder {
            wire: [0; MAX_FRAME],
            len: 0,
            overflowed: false,
            raw: [0; MAX_RAW],
            counts: Counts { frames: 0, cobs: 0, too_long: 0, too_short: 0, crc: 0 },
        }
    }

    /// What it has decoded and refused so far.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// Takes one byte: a frame (or why the bytes before it were refused) when `byte`
    /// is a delimiter ending a non-empty frame, `None` otherwise. The frame borrows the
    /// decoder until it is dropped.
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame<'_>, Reject>> {
        if byte != 0 {
            if self.len < self.wire.len() {
                self.wire[self.len] = byte;
                self.len += 1;
            } else {
                self.overflowed = true;
            }
            return None;
        }
        let (len, overflowed) = (self.len, self.overflowed);
        (self.len, self.overflowed) = (0, false);
        if overflowed {
            self.counts.too_long += 1;
            return Some(Err(Reject::TooLong));
        }
        if len == 0 {
            return None;
        }
        let result = match cobs::decode(&self.wire[..len], &mut self.raw) {
            Err(cobs::DecodeError::Overflow) => Err(Reject::TooLong),
            Err(_) => Err(Reject::Cobs),
            Ok(n) => parse(&self.raw[..n]),
        };
        match result {
            Ok(_) => self.counts.frames += 1,
            Err(Reject::Cobs) => self.counts.cobs += 1,
            Err(Reject::TooLong) => self.counts.too_long += 1,
            Err(Reject::TooShort) => self.counts.too_short += 1,
            Err(Reject::Crc) => self.counts.crc += 1,
        }
        Some(result)
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::frame::{MAX_PAYLOAD, encode};
    use std::vec::Vec;

    /// A frame as an owned value: kind, sequence number, payload.
    type Owned = (u8, u16, Vec<u8>);

    /// Every frame and refusal `bytes` make, as owned values.
    fn feed(rx: &mut Decoder, bytes: &[u8]) -> Vec<Result<Owned, Reject>> {
        bytes
            .iter()
            .filter_map(|&b| rx.push(b).map(|r| r.map(|f| (f.kind, f.seq, f.payload.to_vec()))))
            .collect()
    }

    fn wire(kind: u8, seq: u16, payload: &[u8]) -> Vec<u8> {
        let mut out = [0u8; MAX_FRAME];
        let n = encode(kind, seq, payload, &mut out).unwrap();
        out[..n].to_vec()
    }

    /// A payload of every byte value, zeros included.
    fn payload(n: usize) -> Vec<u8> {
        (0..n).map(|i| (i * 37 % 256) as u8).collect()
    }

    #[test]
    fn frames_of_every_length_arrive_whole_and_in_order() {
        let mut rx = Decoder::new();
        let mut stream = Vec::new();
        for n in 0..=MAX_PAYLOAD {
            stream.extend(wire(n as u8, n as u16 * 257, &payload(n)));
        }
        let got = feed(&mut rx, &stream);
        assert_eq!(got.len(), MAX_PAYLOAD + 1);
        for (n, g) in got.into_iter().enumerate() {
            assert_eq!(g, Ok((n as u8, n as u16 * 257, payload(n))));
        }
        assert_eq!(rx.counts().frames, MAX_PAYLOAD as u64 + 1);
        assert_eq!(rx.counts().rejected(), 0);
    }

    #[test]
    fn every_single_bit_flip_is_refused_and_the_next_frame_still_arrives() {
        let good = wire(3, 9, &payload(224));
        let next = wire(4, 10, b"next");
        let mut refused = 0;
        for byte in 0..good.len() {
            for bit in 0..8 {
                let mut bad = good.clone();
                bad[byte] ^= 1 << bit;
                let mut rx = Decoder::new();
                let mut stream = bad;
                stream.extend(&next);
                let got = feed(&mut rx, &stream);
                // A flipped bit never yields a frame other than the ones sent.
                for f in got.iter().flatten() {
                    assert_eq!(f, &(4, 10, b"next".to_vec()), "byte {byte} bit {bit}");
                }
                assert!(rx.counts().rejected() >= 1, "byte {byte} bit {bit}: {:?}", rx.counts());
                if byte + 1 < good.len() {
                    assert_eq!(got.last(), Some(&Ok((4, 10, b"next".to_vec()))), "byte {byte} bit {bit}");
                } else {
                    // The delimiter itself: the two frames run together and both are lost.
                    assert_eq!(rx.counts().frames, 0, "bit {bit}");
                }
                refused += 1;
            }
        }
        assert_eq!(refused, good.len() * 8);
    }

    #[test]
    fn garbage_a_cut_frame_and_a_lost_delimiter_cost_only_the_frames_they_touch() {
        let a = wire(1, 1, &payload(100));
        let b = wire(2, 2, &payload(50));
        let mut rx = Decoder::new();
        // Noise before a frame, then a frame cut short (its delimiter is the next frame's).
        let mut stream: Vec<u8> = std::vec![0x55, 0x13, 0x00, 0x00];
        stream.extend(&a[..a.len() / 2]);
        stream.push(0);
        stream.extend(&b);
        let got = feed(&mut rx, &stream);
        assert_eq!(got.last(), Some(&Ok((2, 2, payload(50)))));
        assert_eq!(rx.counts().frames, 1);
        assert_eq!(rx.counts().rejected(), 2, "{:?}", rx.counts());
        // Lost delimiters: bytes run on past any frame's length, then one frame is good.
        let mut rx = Decoder::new();
        let mut stream = Vec::new();
        for _ in 0..3 {
            stream.extend(&a[..a.len() - 1]);
        }
        stream.push(0);
        stream.extend(&b);
        let got = feed(&mut rx, &stream);
        assert_eq!(got, std::vec![Err(Reject::TooLong), Ok((2, 2, payload(50)))]);
        assert_eq!(rx.counts(), Counts { frames: 1, too_long: 1, ..Counts::default() });
    }
}
