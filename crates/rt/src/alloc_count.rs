//! A counting global allocator, for tests that prove a loop allocates nothing.
//!
//! Install it in a test binary and wrap the code under test:
//!
//! ```ignore
//! #[global_allocator]
//! static ALLOC: pendubot_rt::alloc_count::CountingAllocator =
//!     pendubot_rt::alloc_count::CountingAllocator;
//!
//! let n = pendubot_rt::alloc_count::count_allocations(|| controller.step(y)).unwrap();
//! assert_eq!(n, 0);
//! ```
//!
//! Counts are kept per thread (a `const`-initialised thread-local `Cell`, which itself never
//! allocates), so tests running in parallel threads do not see each other's allocations.
//! Allocations, zeroed allocations and reallocations are counted; frees are not.
//! [`count_allocations`] checks that the allocator is really installed, so a forgotten
//! `#[global_allocator]` is an error rather than a test that passes for the wrong reason.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::fmt;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn bump() {
    // try_with: during thread teardown the slot may be gone; then the allocation is not counted.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get().wrapping_add(1)));
}

/// The system allocator, counting allocations per thread.
#[derive(Debug, Clone, Copy, Default)]
pub struct CountingAllocator;

// SAFETY: every call is forwarded unchanged to `System`; counting touches only a thread-local
// `Cell<u64>` with const initialisation, which never allocates or unwinds.
unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        bump();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        bump();
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: forwarded with the caller's guarantees.
        unsafe { System.dealloc(ptr, layout) }
    }
}

/// Allocations made so far by the calling thread (0 forever if the allocator is not installed).
pub fn allocations_on_this_thread() -> u64 {
    ALLOCATIONS.try_with(Cell::get).unwrap_or(0)
}

/// [`CountingAllocator`] is not the global allocator of this binary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotInstalled;

impl fmt::Display for NotInstalled {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(
            "the counting allocator is not installed: add `#[global_allocator] static A: \
             CountingAllocator = CountingAllocator;` to the test binary",
        )
    }
}

impl std::error::Error for NotInstalled {}

/// Whether [`CountingAllocator`] is this binary's global allocator (probes with one allocation).
pub fn is_installed() -> bool {
    let before = allocations_on_this_thread();
    drop(std::hint::black_box(Box::new(std::hint::black_box(0u64))));
    allocations_on_this_thread() != before
}

/// Runs `f` and returns its result with the number of allocations it made on this thread.
pub fn count_allocations_with<R>(f: impl FnOnce() -> R) -> Result<(R, u64), NotInstalled> {
    if !is_installed() {
        return Err(NotInstalled);
    }
    let before = allocations_on_this_thread();
    let r = f();
    let after = allocations_on_this_thread();
    Ok((r, after.wrapping_sub(before)))
}

/// The number of allocations `f` made on this thread (its result is dropped outside the count).
pub fn count_allocations<R>(f: impl FnOnce() -> R) -> Result<u64, NotInstalled> {
    count_allocations_with(f).map(|(_, n)| n)
}

#[cfg(test)]
mod tests {
    use super::*;

    // The crate's own unit-test binary does not install the allocator: the guard must say so.
    #[test]
    fn counting_without_the_allocator_installed_is_an_error() {
        assert!(!is_installed());
        assert_eq!(count_allocations(|| vec![1u8; 10]), Err(NotInstalled));
    }
}
