//! A counting global allocator: the system allocator, plus a per-thread
//! count of allocations, so the daemon can prove (and report, and the tests
//! assert) that its loop thread allocates nothing after start-up.
//!
//! The count is a `const`-initialised thread-local `Cell` (no lazy
//! initialisation, no destructor), so counting itself never allocates.
//! A binary opts in with
//! `#[global_allocator] static A: CountingAllocator = CountingAllocator;`.
//!
//! Without it [`thread_allocations`] reads 0 whatever a thread does, so a
//! "0 allocations" bar proves nothing by itself. The test-only `probe`
//! (cargo feature `alloc-probe`) makes the daemon's loop thread allocate on
//! purpose; `crates/pm-daemon/tests/alloc_counter.rs` shows that the run's
//! `loop_allocations` then moves, and stays 0 with the probe disarmed.
#![allow(
    unsafe_code,
    reason = "GlobalAlloc is an unsafe trait; every call forwards to the system allocator"
)]

use core::alloc::{GlobalAlloc, Layout};
use core::cell::Cell;
use std::alloc::System;

std::thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

/// The system allocator, counting allocations per thread.
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAllocator;

fn count() {
    // `try_with`: a thread being torn down has no counter left; skip it.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get().wrapping_add(1)));
}

// SAFETY: every method forwards to `System` with the caller's arguments.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded contract.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded contract.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded contract.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded contract.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations (including reallocations) made by the calling thread so
/// far, if the [`CountingAllocator`] is the global allocator; 0 otherwise.
#[must_use]
pub fn thread_allocations() -> u64 {
    ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

/// A test-only hook (cargo feature `alloc-probe`, never in a shipped build):
/// when armed, one heap allocation each time the daemon's loop thread
/// queues a cycle record ([`crate::record::RecordSender::try_send`]), so a
/// test can show that the counting allocator sees the loop thread.
#[cfg(feature = "alloc-probe")]
pub mod probe {
    use core::sync::atomic::{AtomicBool, Ordering};

    /// The environment variable that arms the probe when `1`.
    pub const ENV: &str = "PM_DAEMON_ALLOC_PROBE";

    static ARMED: AtomicBool = AtomicBool::new(false);

    /// Arms the probe if [`ENV`] is `1`. Called once at start-up (reading
    /// the environment allocates), before the loop thread starts.
    pub fn arm_from_env() {
        let armed = std::env::var_os(ENV).is_some_and(|v| v == "1");
        ARMED.store(armed, Ordering::Relaxed);
    }

    /// One heap allocation on purpose if armed (freed at once); nothing
    /// otherwise.
    pub fn allocate() {
        if ARMED.load(Ordering::Relaxed) {
            drop(core::hint::black_box(Box::new(0_u64)));
        }
    }
}
