//! Heap allocations counted, for the tick-path allocation figures (`mrfa bench loop`'s
//! `allocations_per_tick`). Each binary that reports them installs [`CountingAlloc`] as its
//! global allocator: the system allocator plus one relaxed atomic increment per allocation.
//! The count is the whole process's (transport threads included): what a tick costs the
//! machine, not only the tick function. [`thread_allocations`] counts the calling thread's
//! alone (a pure core driven in one thread: `module-agent/tests/tick_allocations.rs`).

use std::{
    alloc::{GlobalAlloc, Layout, System},
    cell::Cell,
    sync::atomic::{AtomicU64, Ordering},
};

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    // Const-initialised: reading it never allocates (the allocator itself bumps it).
    static THREAD_ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    // During thread teardown the slot may be gone: that allocation is the process's only.
    let _ = THREAD_ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

/// The system allocator, counting allocations (`alloc`, `alloc_zeroed`, `realloc`).
pub struct CountingAlloc;

// SAFETY: every call is forwarded unchanged to `System`, which upholds GlobalAlloc's contract;
// the counter has no effect on the memory handed out.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's layout.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        // SAFETY: forwarded with the caller's pointer, layout and size.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded with the caller's pointer and layout.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations of this process so far (0 unless [`CountingAlloc`] is its global allocator).
pub fn allocations() -> u64 {
    ALLOCATIONS.load(Ordering::Relaxed)
}

/// Allocations of the calling thread so far (0 unless [`CountingAlloc`] is the global allocator).
pub fn thread_allocations() -> u64 {
    THREAD_ALLOCATIONS.with(Cell::get)
}

/// Allocations over the ticks of one role after a warm-up.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TickAllocations {
    /// Ticks counted (after the warm-up).
    pub ticks: u64,
    /// Allocations of the process during those ticks.
    pub allocations: u64,
}

impl TickAllocations {
    /// Adds one tick that began when the process had made `before` allocations.
    pub fn add(&mut self, before: u64) {
        self.add_span(before, allocations());
    }

    /// Adds one tick over which the process's count went from `from` to `to`.
    pub fn add_span(&mut self, from: u64, to: u64) {
        self.ticks += 1;
        self.allocations += to.saturating_sub(from);
    }

    /// Allocations per tick (None before any tick).
    pub fn per_tick(&self) -> Option<f64> {
        (self.ticks > 0).then(|| self.allocations as f64 / self.ticks as f64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn per_tick_is_allocations_over_ticks() {
        let mut t = TickAllocations::default();
        assert_eq!(t.per_tick(), None);
        t.ticks = 4;
        t.allocations = 2;
        assert_eq!(t.per_tick(), Some(0.5));
    }
}
