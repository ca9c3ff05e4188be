//! A cache-line prefetch hint: ask for the line holding `values[i]` ahead of its use.
//!
//! On x86-64 this is `prefetcht0`, which every x86-64 CPU has: it never faults, changes no
//! architectural state and does not hold up the instructions after it. A plain load used as a
//! "touch" does: it cannot retire until its line arrives, so a run of them fills the reorder
//! buffer and stalls the work it was meant to overlap (TBR ran 0.72-0.78x as fast with the load
//! touch as with this hint; docs/performance.md). Elsewhere it does nothing and the
//! hardware prefetchers are left to it.
//!
//! `unsafe` is allowed in this module alone: the intrinsic takes a raw pointer. The pointer is
//! made from an in-bounds element, and a prefetch reads nothing architecturally either way.
#![allow(unsafe_code)]

/// Hint that the cache line holding `values[i]` will be read soon; nothing if `i` is out of
/// bounds.
#[inline(always)]
pub(crate) fn line<T>(values: &[T], i: usize) {
    #[cfg(target_arch = "x86_64")]
    if let Some(v) = values.get(i) {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        // SAFETY: `v` is a live element of `values`; prefetching its address reads or writes
        // nothing that the program can observe and cannot fault (SSE, part of x86-64).
        unsafe { _mm_prefetch::<_MM_HINT_T0>(std::ptr::from_ref(v).cast::<i8>()) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (values, i);
}
