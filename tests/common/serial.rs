//! Which tests must not overlap. The end-to-end tests are one binary whose tests run side
//! by side (`RUST_TEST_THREADS`, `.cargo/config.toml`): most of them are realtime loops that
//! sleep between ticks, and their verdicts allow for a busy machine — a timing verdict is
//! judged only when the run's `conditions` say the machine was quiet (they count other
//! processes' CPU time, this suite's included, as disturbance) and is otherwise reported
//! as inconclusive, never passed.
//!
//! Tests of one kind that would judge each other — two conformance batteries, two loops
//! split across network namespaces (six processes, four bridges and their zenoh threads
//! each) — take their kind's turn ([`Kind::one_at_a_time`]). Each kind is one test that
//! runs its parts in turn, so no harness thread idles waiting.

use std::sync::{Mutex, MutexGuard};

/// Tests that must not overlap each other.
pub struct Kind(Mutex<()>);

/// Conformance batteries.
pub static BATTERIES: Kind = Kind(Mutex::new(()));

/// Loops split across network namespaces.
pub static SPLIT_LOOPS: Kind = Kind(Mutex::new(()));

/// Loops with the controller on an emulated target (`tests/pil.rs`): each QEMU's UART is
/// slow enough alone, and two of them on one CPU made each cycle's calls take longer than
/// a period.
pub static EMULATED_TARGETS: Kind = Kind(Mutex::new(()));

/// The turn of a loop with its controller on an emulated target: QEMU takes a third of a
/// CPU at 10 Hz and all of one in lockstep, and beside the batteries and the split loops
/// it made them miss what they judge (the Python battery's patrol over its time limit,
/// a bridged run at load 11 timing out). Taken in this order, the one order every test
/// that holds more than one of them uses.
pub fn emulated_target_turn() -> [MutexGuard<'static, ()>; 3] {
    [SPLIT_LOOPS.one_at_a_time(), BATTERIES.one_at_a_time(), EMULATED_TARGETS.one_at_a_time()]
}

impl Kind {
    /// Waits for this kind's turn.
    pub fn one_at_a_time(&'static self) -> MutexGuard<'static, ()> {
        // A failed test poisons the lock; the next one still runs (and the failure is reported).
        self.0.lock().unwrap_or_else(|e| e.into_inner())
    }
}
