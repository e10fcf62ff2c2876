//! The serial link between the host and a controller running on a microcontroller
//! (processor in the loop): frames over a byte stream that a UART may corrupt, drop or
//! cut short.
//!
//! A frame on the wire is `COBS(kind · seq · payload · crc) · 0x00`:
//!
//! - `kind` (1 byte) says what the payload is; the link does not interpret it.
//! - `seq` (2 bytes, little-endian) numbers the frames a side sends, so that a reply can
//!   name the request it answers and a gap shows a lost frame.
//! - `payload` (at most [`MAX_PAYLOAD`] bytes): a message's own bytes (the messages are
//!   fixed-size `repr(C)` structs, so neither side needs a serializer).
//! - `crc` (4 bytes, little-endian): CRC-32/ISO-HDLC ([`crc::crc32`]) of everything before
//!   it. It catches every burst of up to 32 flipped bits, so a corrupted frame is rejected
//!   and counted, never taken for another message.
//! - [`cobs`] removes every zero byte from the frame, so `0x00` can only mean "frame ends":
//!   after garbage, a cut or a lost byte the receiver is back in step at the next zero.
//!
//! Both ends use the same code: [`encode`] into a fixed buffer, [`Decoder`] one byte at a
//! time. Nothing allocates, and nothing depends on `std`, so the firmware and the host
//! driver share this crate.
//!
//! ```
//! use omnifuzz_link::{encode, Decoder, Reject, MAX_FRAME};
//! let mut wire = [0u8; MAX_FRAME];
//! let n = encode(7, 41, b"an estimate's bytes", &mut wire).unwrap();
//! assert_eq!(wire[n - 1], 0, "a frame ends with its delimiter");
//! assert!(wire[..n - 1].iter().all(|&b| b != 0), "and holds no other zero");
//!
//! let mut rx = Decoder::new();
//! let mut got = None;
//! for &b in &wire[..n] {
//!     if let Some(frame) = rx.push(b) {
//!         let f = frame.unwrap();
//!         got = Some((f.kind, f.seq, f.payload.to_vec()));
//!     }
//! }
//! assert_eq!(got, Some((7, 41, b"an estimate's bytes".to_vec())));
//!
//! // One flipped bit: the frame is rejected and counted.
//! wire[5] ^= 0x10;
//! let results: Vec<_> = wire[..n].iter().filter_map(|&b| rx.push(b).map(|r| r.map(|f| f.seq))).collect();
//! assert!(matches!(results[..], [Err(Reject::Crc | Reject::Cobs)]));
//! assert_eq!(rx.counts().rejected(), 1);
//! ```
#![no_std]

pub mod cobs;
pub mod crc;
mod decoder;
mod frame;

pub use decoder::{Counts, Decoder};
pub use frame::{EncodeError, Frame, HEADER, MAX_FRAME, MAX_PAYLOAD, MAX_RAW, Reject, TRAILER, encode};
