//! A counting global allocator for the allocation tests of every crate: a test binary installs
//! it (`#[global_allocator] static GLOBAL: tests::alloc::Counting = tests::alloc::Counting;`)
//! and wraps the work under test in [`counting`]. Counting is per thread and only inside
//! [`counting`], so the test harness and parallel tests do not disturb it.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// The allocator: the system's, counting allocations and reallocations while enabled.
pub struct Counting;

thread_local! {
    static ON: Cell<bool> = const { Cell::new(false) };
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
    static BYTES: Cell<u64> = const { Cell::new(0) };
}

fn note(bytes: usize) {
    // `try_with`: the thread-locals may be gone while a thread exits.
    if ON.try_with(Cell::get).unwrap_or(false) {
        let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
        let _ = BYTES.try_with(|c| c.set(c.get() + bytes as u64));
    }
}

// SAFETY: every call is forwarded unchanged to the system allocator; counting touches only
// const-initialised thread-locals, which never allocate.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: the caller's contract is passed on.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: as above.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// What [`counting`] counted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Counted {
    pub allocations: u64,
    pub bytes: u64,
}

/// Runs `f` on this thread with counting on; its result and what it allocated (meaningful
/// only in a binary that installed [`Counting`]).
pub fn counting<R>(f: impl FnOnce() -> R) -> (R, Counted) {
    let read = || Counted {
        allocations: ALLOCATIONS.with(Cell::get),
        bytes: BYTES.with(Cell::get),
    };
    let before = read();
    ON.with(|c| c.set(true));
    let r = f();
    ON.with(|c| c.set(false));
    let after = read();
    (
        r,
        Counted {
            allocations: after.allocations - before.allocations,
            bytes: after.bytes - before.bytes,
        },
    )
}

/// [`counting`], the number of allocations only.
pub fn allocations_in<R>(f: impl FnOnce() -> R) -> (R, u64) {
    let (r, c) = counting(f);
    (r, c.allocations)
}
