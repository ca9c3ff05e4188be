//! Large fresh vectors on huge pages: a zeroed `Vec` that no one has written yet is marked
//! `MADV_HUGEPAGE`, so that its first writes fault in 2 MiB pages instead of 4 KiB ones, as numpy
//! does for its large arrays; `limits::try_filled` and `limits::try_copied` make large state
//! vectors the same way, fallibly
//! (a filter grid read at random misses the TLB less on huge pages). The kernel still zeroes every page it maps; what it saves is 511
//! of every 512 page faults (`apply` from Rust, 1 thread: 117.5 Mev/s on 4 KiB pages against
//! 283.2 with the advice, docs/performance.md). Linux only, and only where transparent huge pages are
//! enabled for advised memory (`/sys/kernel/mm/transparent_hugepage/enabled` = `madvise` or
//! `always`); elsewhere, and for vectors under 8 MiB, nothing is done.
//!
//! `unsafe` is allowed in this module alone: `madvise` is a system call on raw addresses. It is
//! given only whole pages inside the vector's own allocation, and `MADV_HUGEPAGE` changes how
//! pages are mapped, never what they hold.
#![allow(unsafe_code)]

/// Below this many bytes the advice is not worth a system call.
const MIN_BYTES: usize = 8 << 20;

/// `v` (fresh from `vec![0; n]`, not written yet) advised onto huge pages where it is large.
pub(crate) fn fresh<T>(v: Vec<T>) -> Vec<T> {
    #[cfg(target_os = "linux")]
    advise(v.as_ptr().cast::<u8>(), v.capacity() * std::mem::size_of::<T>());
    v
}

/// `n` zeros (`vec![0; n]`: fresh pages from `alloc_zeroed`, never written, advised onto huge
/// pages where large), or `None` when the allocator refuses or `n` items overflow a layout,
/// instead of aborting as `vec!` does.
pub(crate) fn try_zeroed<T: crate::limits::Zero>(n: usize) -> Option<Vec<T>> {
    let layout = std::alloc::Layout::array::<T>(n).ok()?;
    if layout.size() == 0 {
        return Some(Vec::new());
    }
    // SAFETY: the layout has a non-zero size; the pointer, when not null, is a fresh zeroed
    // allocation of the global allocator for exactly `n` items of `T` (the layout `Vec` frees
    // with), and all-zero bytes are a valid `T` ([`crate::limits::Zero`]), so all `n` items are initialised.
    let v = unsafe {
        let ptr = std::alloc::alloc_zeroed(layout).cast::<T>();
        if ptr.is_null() {
            return None;
        }
        Vec::from_raw_parts(ptr, n, n)
    };
    Some(fresh(v))
}

#[cfg(target_os = "linux")]
fn advise(start: *const u8, bytes: usize) {
    if bytes < MIN_BYTES {
        return;
    }
    // SAFETY: sysconf reads a constant of the system and touches no memory of ours.
    let page = usize::try_from(unsafe { libc::sysconf(libc::_SC_PAGESIZE) }).unwrap_or(4096).max(1);
    let (first, end) = ((start as usize).next_multiple_of(page), start as usize + bytes);
    let len = end.saturating_sub(first) / page * page;
    if len > 0 {
        // SAFETY: `first..first + len` is whole pages inside the allocation of `bytes` bytes at
        // `start`, which the caller owns; MADV_HUGEPAGE only changes how those pages will be
        // mapped. Its result is ignored: where the kernel refuses, the pages stay 4 KiB ones.
        unsafe { libc::madvise(first as *mut libc::c_void, len, libc::MADV_HUGEPAGE) };
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn an_advised_vector_is_the_same_vector() {
        let n = 3 * super::MIN_BYTES + 12_345;
        let mut v = super::fresh(vec![0u8; n]);
        assert_eq!(v.len(), n);
        assert!(v.iter().all(|&b| b == 0));
        v[n - 1] = 7;
        v[0] = 1;
        assert_eq!((v[0], v[n / 2], v[n - 1]), (1, 0, 7));
        assert_eq!(super::try_zeroed::<i64>(3), Some(vec![0, 0, 0]));
        assert_eq!(super::try_zeroed::<u8>(0), Some(vec![]));
        assert_eq!(super::try_zeroed::<u64>(usize::MAX / 4), None);
        let big = super::try_zeroed::<u8>(16 << 20).unwrap();
        assert!(big.iter().all(|&b| b == 0));
        let small = super::fresh(vec![1u16; 10]);
        assert_eq!(small, vec![1u16; 10]);
        let filled = crate::limits::try_filled(n / 4, 0x5au32, String::new).unwrap();
        assert_eq!((filled.len(), filled.iter().all(|&w| w == 0x5a)), (n / 4, true));
        assert_eq!(crate::limits::try_copied(&filled, String::new).unwrap(), filled);
        assert_eq!(crate::limits::try_copied(&[3u8, 4], String::new).unwrap(), vec![3, 4]);
    }
}
