//! `Fis::evaluate` must not touch the heap: it runs inside the control loop's cycle.
//! This test binary counts every allocation made while the shipped systems are evaluated.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

struct Counting;

thread_local! {
    // Per thread, so the test harness's own threads cannot disturb the count.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn count() -> usize {
    ALLOCATIONS.with(|c| c.get())
}

fn bump() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards every call unchanged to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System.alloc` with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: same contract as the caller's.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn evaluating_the_shipped_systems_allocates_nothing() {
    let mut r = crate::common::rng(8);
    for name in crate::common::SHIPPED {
        let fis = crate::common::shipped(name);
        let rows: Vec<Vec<f64>> = (0..2000).map(|_| crate::common::random_inputs(&fis, &mut r)).collect();
        let mut y = [0.0];
        let before = count();
        for x in &rows {
            fis.evaluate(x, &mut y).unwrap();
        }
        let after = count();
        assert_eq!(after - before, 0, "{name}: evaluate allocated");
    }
}
