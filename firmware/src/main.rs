//! omnifuzz's controller node on QEMU's MPS2-AN386 (a Cortex-M4F): the
//! [`omnifuzz_controller::pil::Server`] answering the host's calls over UART0, one
//! [`omnifuzz_link`] frame each way. No allocator, no OS: the node, its fuzzy systems and
//! the link's buffers are fixed-size, on the stack of `main`.

#![no_std]
#![no_main]

use core::ptr::{read_volatile, write_volatile};

use cortex_m_rt::entry;
use omnifuzz_controller::pil::{Server, kind};
use omnifuzz_link::{Decoder, MAX_FRAME, encode};

/// The CMSDK APB UART0 of the MPS2 boards (ARM's CMSDK reference: DATA, STATE, CTRL,
/// BAUDDIV at these offsets).
const UART0: usize = 0x4000_4000;
const DATA: *mut u32 = UART0 as *mut u32;
const STATE: *const u32 = (UART0 + 0x4) as *const u32;
const CTRL: *mut u32 = (UART0 + 0x8) as *mut u32;
const BAUDDIV: *mut u32 = (UART0 + 0x10) as *mut u32;
/// STATE: the transmitter is full / a byte has been received.
const TX_FULL: u32 = 1 << 0;
const RX_FULL: u32 = 1 << 1;

fn put(byte: u8) {
    // SAFETY: UART0's registers are memory-mapped at these addresses on the MPS2 boards,
    // and nothing else in this program touches them concurrently (no interrupts).
    unsafe {
        while read_volatile(STATE) & TX_FULL != 0 {}
        write_volatile(DATA, u32::from(byte));
    }
}

fn get() -> Option<u8> {
    // SAFETY: as in `put`.
    unsafe { (read_volatile(STATE) & RX_FULL != 0).then(|| read_volatile(DATA) as u8) }
}

/// Sends one frame of `kind`; a payload too long for a frame is not sent (none is).
fn send(kind: u8, seq: &mut u16, payload: &[u8]) {
    let mut out = [0u8; MAX_FRAME];
    if let Ok(n) = encode(kind, *seq, payload, &mut out) {
        *seq = seq.wrapping_add(1);
        out[..n].iter().copied().for_each(put);
    }
}

#[panic_handler]
fn panic(_: &core::panic::PanicInfo) -> ! {
    // Said on the link, so the host's driver reports it instead of timing out.
    let mut seq = 0;
    send(kind::READY, &mut seq, b"the target panicked");
    loop {
        core::hint::spin_loop();
    }
}

#[entry]
fn main() -> ! {
    // SAFETY: as in `put`; enables the transmitter and receiver (QEMU ignores the rate).
    unsafe {
        write_volatile(BAUDDIV, 16);
        write_volatile(CTRL, 0b11);
    }
    let mut server = Server::new();
    let mut link = Decoder::new();
    let mut seq = 0u16;
    loop {
        let Some(byte) = get() else { continue };
        // A frame the checksum refuses is dropped here and counted by the decoder; the
        // host, missing its answer, gives up on the target.
        if let Some(Ok(frame)) = link.push(byte) {
            server.handle(frame.kind, frame.payload, &mut |k, p| send(k, &mut seq, p));
        }
    }
}
