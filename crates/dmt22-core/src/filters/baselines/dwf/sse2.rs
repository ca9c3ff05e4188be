//! The fast DWF kernel on x86-64: the lane test of `lanes.rs` (rotated coordinates, `i16`
//! lanes, far-away empty slots) written with SSE2 intrinsics (SSE2 is part of the x86-64
//! baseline, so every x86-64 CPU runs it), so the hot loop is the instructions chosen here
//! rather than what LLVM makes of portable lane loops; its loops again in AVX2 in `sse2/avx2.rs`
//! where the CPU has AVX2. Same decisions as the general kernel, which `dwf.rs` tests both paths
//! against.
//!
//! What it does differently from `lanes.rs`, each measured (see `docs/denoising.md`):
//! - **A free lane per ring.** Each ring has one lane more than its window; the free lane
//!   holds nothing valid and is left out of the count. An event is written into the free lanes
//!   of *both* rings with fixed one-hot masks, and its decision only moves the free lane of the
//!   ring it joins (the ring's oldest lane becomes the free one). So no vector write waits for
//!   a decision: the decision is scalar bookkeeping (a write whose lane or mask depends on the
//!   last decision was slower: 0.70-0.83x, timing the kernels alone side by side).
//! - **Movemask, not a sum.** The per-lane test gives a bit mask of the lanes that do *not*
//!   support (`packs` + `pmovmskb`, one `u64`); free and evicted lanes are or-ed in as bits, and
//!   `k = 1` (the default) is `mask != all lanes`: no horizontal add, no store of lane masks.
//! - **DWF keeps one event of look-ahead** (as `lanes.rs`): event `i` is tested before event
//!   `i - 1` is written, with the lane `i - 1` evicts left out and `i - 1` tested in scalar, so
//!   the write addresses depend on decisions two events back. FWF needs none: every event joins
//!   its one ring, so its free lane moves on regardless of decisions.
//! - **FWF, `k = 1` and the register count are const parameters**; `k = 1` needs no popcount
//!   (baseline x86-64 has no `popcnt`).
//!
//! The free lanes cost one lane per ring: DWF runs here up to `window_len` 38, FWF up to 39
//! (the general kernel takes longer windows).

use std::arch::x86_64::{
    __m128i, _mm_add_epi16 as add_epi16, _mm_and_si128 as and_si, _mm_cmpeq_epi16,
    _mm_cmpgt_epi16 as cmpgt_epi16, _mm_extract_epi16, _mm_max_epi16 as max_epi16, _mm_movemask_epi8,
    _mm_packs_epi16, _mm_set1_epi16, _mm_set1_epi16 as set1_epi16, _mm_setr_epi16, _mm_xor_si128 as xor_si,
};

#[macro_use]
mod lane_ops;
#[macro_use]
mod ring_loops;
mod avx2;

use super::DwfConfig;
use super::lanes::{EMPTY, L, MAX_LANES, MAX_V, Rings, rot};

// The SAFETY argument of `Lanes::run`: the target enables SSE2 at compile time.
const _: () = assert!(cfg!(target_feature = "sse2"), "x86-64 targets enable SSE2");

/// Set (to anything) in the environment, this keeps DWF on the SSE2 loops even where the CPU
/// has AVX2: what a CPU without AVX2 runs, for benchmarks and tests.
const NO_AVX2: &str = "DMT22_NO_AVX2";

/// Registers held (a power of two, so a masked register index needs no bounds check); the
/// first `V <= MAX_V` are tested, the rest stay empty.
const REGS: usize = 8;

type Lane = [i16; L];

/// One register of 8 lanes.
type Reg = __m128i;

/// The most registers a window shape tests.
const TESTED: usize = MAX_V;

/// Fast DWF state: the rings' rotated addresses (`u = x + y`, `v = x - y`; signal lanes
/// `0..=hs`, noise lanes `hs + 1..=hs + 1 + hn`), the free lane of each ring and the fill count.
#[derive(Clone, Debug)]
pub(super) struct Lanes {
    rings: Rings,
    /// The free lane of the signal and of the noise ring (lane indices).
    fs: usize,
    fn_: usize,
    /// Run the loops in AVX2 (the CPU has it and [`NO_AVX2`] is not set).
    avx2: bool,
}

impl Lanes {
    /// The fast state for `config`, or `None` when the rings (windows plus one free lane each)
    /// exceed [`MAX_LANES`] or `dis_thr_px` is 0 (the general kernel handles those).
    pub(super) fn new(config: &DwfConfig, hs: usize, hn: usize) -> Option<Self> {
        if hs + 1 + if hn > 0 { hn + 1 } else { 0 } > MAX_LANES || config.dis_thr_px == 0 {
            return None;
        }
        Some(Self {
            rings: Rings::new(config, hs, hn),
            fs: hs,
            fn_: hs + 1,
            avx2: std::arch::is_x86_feature_detected!("avx2") && std::env::var_os(NO_AVX2).is_none(),
        })
    }

    pub(super) fn reset(&mut self) {
        self.rings.clear();
        (self.fs, self.fn_) = (self.rings.hs, self.rings.hs + 1);
    }

    /// The same state on the SSE2 loops only (to test them where the CPU has AVX2).
    #[cfg(test)]
    pub(super) fn without_avx2(mut self) -> Self {
        self.avx2 = false;
        self
    }

    /// Decide `x`, `y` (coordinates < 8192) into `keep`, updating the windows.
    #[allow(unsafe_code)]
    pub(super) fn run(&mut self, x: &[u16], y: &[u16], keep: &mut [bool]) {
        let n = x.len().min(y.len()).min(keep.len());
        let (x, y, keep) = (&x[..n], &y[..n], &mut keep[..n]);
        // the fill phase, and everything without AVX2, on the SSE2 loops
        let split =
            if self.avx2 { self.rings.window_len.saturating_sub(self.rings.filled).min(n) } else { n };
        if split > 0 {
            // SAFETY: `run_sse2` only needs SSE2, which every x86-64 target enables at compile
            // time (asserted above), so the CPU running this code has it.
            unsafe { self.run_sse2(&x[..split], &y[..split], &mut keep[..split]) }
        }
        if split < n {
            // SAFETY: `avx2` is set only where `is_x86_feature_detected!("avx2")` found AVX2,
            // the one feature `run_avx2` enables.
            unsafe { self.run_avx2(&x[split..], &y[split..], &mut keep[split..]) }
        }
    }

    /// The fill phase, then the kernel for this window shape.
    #[target_feature(enable = "sse2")]
    fn run_sse2(&mut self, x: &[u16], y: &[u16], keep: &mut [bool]) {
        let n = x.len().min(y.len()).min(keep.len());
        let mut i = 0;
        // fill phase: removed; the first `hs` addresses seed signal lanes `0..hs` (lane `hs`
        // stays free, and lane 0 is the oldest)
        while self.rings.filled < self.rings.window_len && i < n {
            let lane = self.rings.filled;
            if lane < self.rings.hs {
                let (a, b) = rot(x[i], y[i]);
                (self.rings.u[lane / L][lane % L], self.rings.v[lane / L][lane % L]) = (a, b);
            }
            keep[i] = false;
            self.rings.filled += 1;
            i += 1;
        }
        if i < n {
            self.run_rings(&x[i..n], &y[i..n], &mut keep[i..n]);
        }
    }

    /// The next lane of each ring (signal `0..=hs`, noise `hs + 1..=hs + 1 + hn`).
    #[inline]
    fn next_lanes(&self) -> [u8; 64] {
        let (hs, hn) = (self.rings.hs, self.rings.hn);
        std::array::from_fn(|l| {
            let n = l + 1;
            let n = if l <= hs {
                if n == hs + 1 { 0 } else { n }
            } else if n >= hs + hn + 2 {
                hs + 1
            } else {
                n
            };
            n as u8 // < MAX_LANES
        })
    }

    ring_loops!(run_rings, run_fwf, run_dwf, "sse2");
}

lane_ops!("sse2");

/// Bits `0..2 L` set where the lanes of `lo`, then `hi`, are -1 (lanes 0 or -1).
#[inline]
#[target_feature(enable = "sse2")]
fn pair_bits(lo: __m128i, hi: __m128i) -> u64 {
    u64::from(_mm_movemask_epi8(_mm_packs_epi16(lo, hi)) as u16)
}

/// `hot[l]`: -1 in lane `l`, 0 elsewhere.
#[inline]
#[target_feature(enable = "sse2")]
fn onehots() -> [__m128i; L] {
    let idx = _mm_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7);
    std::array::from_fn(|l| _mm_cmpeq_epi16(idx, _mm_set1_epi16(l as i16)))
}

/// The state's rows as registers (`u`, `v`); the registers past the rows are empty.
#[inline]
#[target_feature(enable = "sse2")]
fn load_regs(rings: &Rings) -> ([Reg; REGS], [Reg; REGS]) {
    let empty = splat(EMPTY);
    let regs = |rows: &[Lane; MAX_V]| std::array::from_fn(|c| rows.get(c).map_or(empty, |a| load(a)));
    (regs(&rings.u), regs(&rings.v))
}

/// The registers back into the state's rows.
#[inline]
#[target_feature(enable = "sse2")]
fn store_regs(rings: &mut Rings, u: &[Reg; REGS], v: &[Reg; REGS]) {
    for c in 0..MAX_V {
        (rings.u[c], rings.v[c]) = (store(u[c]), store(v[c]));
    }
}

/// One register from a row of 8 lanes.
#[inline]
#[target_feature(enable = "sse2")]
fn load(a: &Lane) -> __m128i {
    _mm_setr_epi16(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7])
}

/// The 8 lanes of a register.
#[inline]
#[target_feature(enable = "sse2")]
fn store(r: __m128i) -> Lane {
    [
        _mm_extract_epi16::<0>(r) as i16,
        _mm_extract_epi16::<1>(r) as i16,
        _mm_extract_epi16::<2>(r) as i16,
        _mm_extract_epi16::<3>(r) as i16,
        _mm_extract_epi16::<4>(r) as i16,
        _mm_extract_epi16::<5>(r) as i16,
        _mm_extract_epi16::<6>(r) as i16,
        _mm_extract_epi16::<7>(r) as i16,
    ]
}
