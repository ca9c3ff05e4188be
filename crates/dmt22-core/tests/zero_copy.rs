//! Zero copy, proven with a counting global allocator: borrowing columns allocates nothing, and
//! filtering them allocates the one-byte-per-event mask it returns and nothing else sized by
//! the input (a copy of any column would be at least one more byte per event).
//!
//! One test per binary on purpose: the allocator counts every thread of the process.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use dmt22_core::Events;
use dmt22_core::filters::{Columns, FilterChain, FilterConfig, keep_mask};

struct Counting;

static BYTES: AtomicUsize = AtomicUsize::new(0);
static LARGEST: AtomicUsize = AtomicUsize::new(0);

fn counted(size: usize) {
    BYTES.fetch_add(size, Ordering::SeqCst);
    LARGEST.fetch_max(size, Ordering::SeqCst);
}

// SAFETY: every call is passed to the system allocator unchanged; only sizes are recorded.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        counted(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        counted(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        counted(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// (bytes allocated, largest single allocation) while `f` runs.
fn measure<R>(f: impl FnOnce() -> R) -> (usize, usize, R) {
    BYTES.store(0, Ordering::SeqCst);
    LARGEST.store(0, Ordering::SeqCst);
    let r = f();
    (BYTES.load(Ordering::SeqCst), LARGEST.load(Ordering::SeqCst), r)
}

#[test]
fn filtering_borrowed_columns_allocates_only_the_mask() {
    const N: usize = 4_000_000;
    // a seeded stream on the DAVIS240C (xorshift: no dependency, no allocation per event)
    let mut s = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let (mut x, mut y, mut t, mut p) = (vec![0u16; N], vec![0u16; N], vec![0i64; N], vec![false; N]);
    let mut now = 0i64;
    for i in 0..N {
        let r = next();
        x[i] = (r % 240) as u16;
        y[i] = ((r >> 16) % 180) as u16;
        now += ((r >> 32) % 3) as i64;
        t[i] = now;
        p[i] = (r >> 40) & 1 == 1;
    }
    // the slack: fixed-size state (the sensor's cells, packet rows of a 2.7 s stream); any
    // copy of a column (>= N bytes) is far beyond it
    const SLACK: usize = 1 << 20;

    let (bytes, _, events) = measure(|| Events::new(&x, &y, &t, &p, 240, 180).unwrap());
    assert_eq!(bytes, 0, "borrowing and checking the columns allocated {bytes} bytes");

    let (bytes, largest, mask) = measure(|| keep_mask(events, FilterConfig::default(), 1).unwrap());
    assert_eq!(mask.len(), N);
    assert_eq!(largest, N, "the largest allocation should be the mask");
    assert!(bytes < N + SLACK, "keep_mask allocated {bytes} bytes for {N} events");

    let mut chain = FilterChain::new(240, 180, FilterConfig::default()).unwrap();
    let (bytes, largest, mask2) = measure(|| chain.push_mask(Columns::new(&x, &y, &t, &p), 1).unwrap());
    assert_eq!(mask2, mask);
    assert_eq!(largest, N, "the largest allocation should be the mask");
    assert!(bytes < N + SLACK, "push_mask allocated {bytes} bytes for {N} events");

    // a chain without statistics, fed in packets: nothing per event beyond each packet's mask
    let mut chain = FilterChain::new(240, 180, FilterConfig::default()).unwrap().without_stats();
    let packet = 10_000;
    let (bytes, largest, kept) = measure(|| {
        let mut kept = 0usize;
        for a in (0..N).step_by(packet) {
            let b = (a + packet).min(N);
            let m = chain.push_mask(Columns::new(&x[a..b], &y[a..b], &t[a..b], &p[a..b]), 1).unwrap();
            kept += m.iter().filter(|&&k| k).count();
        }
        kept
    });
    assert_eq!(kept, mask.iter().filter(|&&k| k).count());
    assert!(largest <= packet.max(SLACK), "largest allocation {largest} bytes");
    assert!(bytes < N + SLACK, "packets allocated {bytes} bytes in all for {N} events");
}
