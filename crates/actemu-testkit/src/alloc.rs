//! A global allocator that counts, for allocation-freedom tests.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

thread_local! {
    // const-initialised: reading them inside the allocator never allocates.
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static TRACE: Cell<bool> = const { Cell::new(false) };
}

/// The system allocator, counting every allocation and reallocation made by an *armed*
/// thread. Deallocations are not counted (freeing is not what a real-time path must avoid
/// doing late; allocating is).
///
/// Arming is per thread ([`arm`](Self::arm) on the thread under test), so writer threads,
/// the test harness and other helpers may allocate freely; the count is one total over all
/// armed threads, read with [`count`](Self::count) or [`take`](Self::take).
///
/// Install it in a test binary of its own (with `harness = false` where the libtest
/// harness's own threads would run while a thread is armed):
///
/// ```
/// use actemu_testkit::CountingAlloc;
///
/// #[global_allocator]
/// static A: CountingAlloc = CountingAlloc::new();
///
/// A.arm();
/// let v = std::hint::black_box(vec![1u8; 16]);
/// A.disarm();
/// drop(v);
/// assert_eq!(A.take(), 1, "the vec, and nothing else on this thread");
/// ```
///
/// # Real-time
///
/// Counting adds one thread-local read per allocation and a relaxed atomic add when armed;
/// it never locks or allocates itself (except while printing a [`trace_next`] backtrace).
///
/// [`trace_next`]: Self::trace_next
pub struct CountingAlloc {
    count: AtomicU64,
}

impl CountingAlloc {
    /// A counter at 0 with no thread armed.
    pub const fn new() -> Self {
        Self {
            count: AtomicU64::new(0),
        }
    }

    /// Starts counting the calling thread's allocations.
    pub fn arm(&self) {
        let _ = ARMED.try_with(|a| a.set(true));
    }

    /// Stops counting the calling thread's allocations.
    pub fn disarm(&self) {
        let _ = ARMED.try_with(|a| a.set(false));
    }

    /// Allocations counted so far.
    pub fn count(&self) -> u64 {
        self.count.load(Ordering::Relaxed)
    }

    /// Allocations counted so far; resets the count to 0.
    pub fn take(&self) -> u64 {
        self.count.swap(0, Ordering::Relaxed)
    }

    /// Prints the size and a backtrace (on stderr) of the calling thread's next counted
    /// allocation, once: to find what allocates on a path that should not.
    pub fn trace_next(&self) {
        let _ = TRACE.try_with(|t| t.set(true));
    }

    fn counted(&self, size: usize) {
        if !ARMED.try_with(Cell::get).unwrap_or(false) {
            return;
        }
        self.count.fetch_add(1, Ordering::Relaxed);
        if TRACE.try_with(Cell::get).unwrap_or(false) {
            // Cleared first: printing allocates, and those allocations must not trace again.
            let _ = TRACE.try_with(|t| t.set(false));
            eprintln!(
                "alloc {size} B:\n{}",
                std::backtrace::Backtrace::force_capture()
            );
        }
    }
}

impl Default for CountingAlloc {
    fn default() -> Self {
        Self::new()
    }
}

// SAFETY: every call forwards to the system allocator unchanged; counting only reads
// thread-locals and adds to an atomic.
unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        self.counted(layout.size());
        // SAFETY: the caller's contract is passed on unchanged.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's contract is passed on unchanged.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        self.counted(new_size);
        // SAFETY: the caller's contract is passed on unchanged.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}
