//! `ClockFit` and `Unwrap32` run inside the 1 kHz loop: after `new`, nothing allocates.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

use timebase::{ClockFit, Unwrap32};

/// The system allocator, counting the allocations of threads that asked for it.
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
}

fn note() {
    if COUNTING.with(Cell::get) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: every call is passed on to `System` unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn nothing_allocates_after_new() {
    let mut fit = ClockFit::new(0.5);
    let mut unwrap = Unwrap32::new();
    // A sanity check that the counter counts.
    COUNTING.with(|counting| counting.set(true));
    drop(std::hint::black_box(vec![1u8; 16]));
    COUNTING.with(|counting| counting.set(false));
    assert_eq!(ALLOCATIONS.swap(0, Ordering::Relaxed), 1);

    COUNTING.with(|counting| counting.set(true));
    let mut state = 1u64;
    let mut sum = 0.0;
    for k in 0..60_000u32 {
        // 60 s at 1 kHz of a board 12.3 s ahead, 200 ppm fast, with some jitter.
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let jitter = (state >> 40) as f64 * 1e-12;
        let local = f64::from(k) * 1e-3;
        let board = unwrap.seconds((12_300_000.0 + local * 1.0002e6 + 80.0 + jitter * 1e6) as u32);
        fit.observe(local, board);
        sum += fit.to_local(board).unwrap() + fit.to_remote(local).unwrap() + fit.skew();
    }
    COUNTING.with(|counting| counting.set(false));
    assert_eq!(ALLOCATIONS.load(Ordering::Relaxed), 0);
    assert_eq!(fit.observations(), 60_000);
    assert!(sum.is_finite());
}
