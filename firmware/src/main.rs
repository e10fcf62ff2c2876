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
const INTSTATUS: *mut u32 = (UART0 + 0xC) as *mut u32;
const BAUDDIV: *mut u32 = (UART0 + 0x10) as *mut u32;
/// CTRL: transmitter and receiver enabled, the receive interrupt raised.
const CTRL_TX_RX_RXINT: u32 = 0b1011;
/// INTSTATUS: the receive interrupt (write 1 to clear).
const RX_INT: u32 = 1 << 1;
/// The NVIC's set-enable and clear-pending registers of IRQs 0–31; UART0's receive
/// interrupt is IRQ 0 on the MPS2-AN385/386.
const NVIC_ISER0: *mut u32 = 0xE000_E100 as *mut u32;
const NVIC_ICPR0: *mut u32 = 0xE000_E280 as *mut u32;
const UART0_RX_IRQ: u32 = 1 << 0;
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

/// Sleeps until UART0 has received a byte. Interrupts stay masked (PRIMASK), so no
/// handler runs: a pending enabled interrupt only ends the `wfi`. Why not spin on STATE:
/// under QEMU each register read takes the emulator's global lock, and a CPU spinning on
/// one starves the thread that delivers the host's bytes (measured: ~60 µs a byte spinning).
fn wait_for_byte() {
    // SAFETY: UART0's INTSTATUS and the NVIC's clear-pending register, as in `put`: the
    // receive interrupt is cleared at both, then the byte that may have come meanwhile is
    // looked for before sleeping, so none is slept through.
    unsafe {
        write_volatile(INTSTATUS, RX_INT);
        write_volatile(NVIC_ICPR0, UART0_RX_IRQ);
        if read_volatile(STATE) & RX_FULL == 0 {
            // Not `nomem`: it must stay after the register accesses above.
            core::arch::asm!("wfi", options(nostack, preserves_flags));
        }
    }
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

/// SysTick: control and status, reload, current value (ARMv7-M's system control space).
const SYST_CSR: *mut u32 = 0xE000_E010 as *mut u32;
const SYST_RVR: *mut u32 = 0xE000_E014 as *mut u32;
const SYST_CVR: *mut u32 = 0xE000_E018 as *mut u32;
/// SysTick counts down through 24 bits.
const SYST_MASK: u32 = 0x00FF_FFFF;

fn systick() -> u32 {
    // SAFETY: SYST_CVR is the architecture's SysTick current-value register; reading it
    // has no side effect.
    unsafe { read_volatile(SYST_CVR) & SYST_MASK }
}

/// The ticks [`omnifuzz_controller::pil::CALIBRATION_INSTRUCTIONS`] instructions take:
/// a loop of two instructions an iteration (`subs`, a taken `bne`), timed by SysTick.
/// Under QEMU's `-icount` a tick is a fixed number of instructions, and this says how many.
fn calibrate() -> u64 {
    let iterations = (omnifuzz_controller::pil::CALIBRATION_INSTRUCTIONS / 2) as u32;
    let t0 = systick();
    // SAFETY: a register-only countdown loop: touches no memory, clobbers only its own
    // register and the flags (which `asm!` assumes clobbered).
    unsafe {
        core::arch::asm!(
            "2:",
            "subs {n}, {n}, #1",
            "bne 2b",
            n = inout(reg) iterations => _,
            // Not `nomem`: the compiler must keep the SysTick reads on either side of it.
            options(nostack),
        );
    }
    u64::from(t0.wrapping_sub(systick()) & SYST_MASK)
}

#[entry]
fn main() -> ! {
    // SAFETY: as in `put`; enables the transmitter and receiver (QEMU ignores the rate).
    unsafe {
        write_volatile(BAUDDIV, 16);
        write_volatile(CTRL, CTRL_TX_RX_RXINT);
        core::arch::asm!("cpsid i", options(nomem, nostack, preserves_flags));
        write_volatile(NVIC_ISER0, UART0_RX_IRQ);
    }
    // SAFETY: SysTick's registers, as above: the largest reload, counting from the
    // processor clock, no interrupt.
    unsafe {
        write_volatile(SYST_RVR, SYST_MASK);
        write_volatile(SYST_CVR, 0);
        write_volatile(SYST_CSR, 0b101);
    }
    let mut server = Server::with_clock(systick, SYST_MASK, calibrate());
    let mut link = Decoder::new();
    let mut seq = 0u16;
    loop {
        let Some(byte) = get() else {
            wait_for_byte();
            continue;
        };
        // A frame the checksum refuses is dropped here and counted by the decoder; the
        // host, missing its answer, gives up on the target.
        if let Some(Ok(frame)) = link.push(byte) {
            server.handle(frame.kind, frame.payload, &mut |k, p| send(k, &mut seq, p));
        }
    }
}
