//! The SSE2 kernel's loops again in AVX2 (16 lanes per register: the 40 lanes in 3 registers
//! instead of 5, three-operand instructions), run when the CPU has AVX2 (checked at run time;
//! the wheel itself targets baseline x86-64). Same state, same lanes, same decisions as
//! `sse2.rs`, whose fill phase and bookkeeping it shares; `dwf.rs` tests both paths against the
//! general kernel.

use std::arch::x86_64::{
    __m256i, _mm256_add_epi16 as add_epi16, _mm256_and_si256 as and_si, _mm256_castsi256_si128,
    _mm256_cmpeq_epi16, _mm256_cmpgt_epi16 as cmpgt_epi16, _mm256_extracti128_si256,
    _mm256_max_epi16 as max_epi16, _mm256_movemask_epi8, _mm256_packs_epi16, _mm256_permute4x64_epi64,
    _mm256_set_m128i, _mm256_set1_epi16, _mm256_set1_epi16 as set1_epi16, _mm256_setr_epi16,
    _mm256_xor_si256 as xor_si,
};

use super::super::lanes::{EMPTY, L as L8, Rings, rot};
use super::Lanes;

/// Addresses per AVX2 register (`i16`).
const L: usize = 16;
/// Registers held (a power of two for branch-free indexing).
const REGS: usize = 4;

/// One register of 16 lanes.
type Reg = __m256i;

/// The most registers a window shape tests (48 lanes).
const TESTED: usize = 3;

impl Lanes {
    /// The kernel after the fill phase (`x` not empty, equal lengths), in AVX2. The caller
    /// checks that the CPU has AVX2.
    #[target_feature(enable = "avx2")]
    pub(super) fn run_avx2(&mut self, x: &[u16], y: &[u16], keep: &mut [bool]) {
        debug_assert!(self.rings.filled == self.rings.window_len && !x.is_empty());
        self.rings_avx2(x, y, keep);
    }

    ring_loops!(rings_avx2, fwf_avx2, dwf_avx2, "avx2");
}

lane_ops!("avx2");

/// Bits `0..2 L` set where the lanes of `lo`, then `hi`, are -1 (lanes 0 or -1). `packs` works
/// within 128-bit halves, so `permute4x64` puts the bytes back in lane order.
#[inline]
#[target_feature(enable = "avx2")]
fn pair_bits(lo: __m256i, hi: __m256i) -> u64 {
    let packed = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packs_epi16(lo, hi));
    u64::from(_mm256_movemask_epi8(packed) as u32)
}

/// `hot[l]`: -1 in lane `l`, 0 elsewhere.
#[inline]
#[target_feature(enable = "avx2")]
fn onehots() -> [__m256i; L] {
    let idx = _mm256_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    std::array::from_fn(|l| _mm256_cmpeq_epi16(idx, _mm256_set1_epi16(l as i16)))
}

/// The state's rows as registers (`u`, `v`): register `c` holds lanes `16 c .. 16 c + 16`, the
/// rows `2 c` and `2 c + 1`; lanes past the rows are empty.
#[inline]
#[target_feature(enable = "avx2")]
fn load_regs(rings: &Rings) -> ([Reg; REGS], [Reg; REGS]) {
    let row = |rows: &[[i16; L8]], r: usize| rows.get(r).copied().unwrap_or([EMPTY; L8]);
    let regs = |rows: &[[i16; L8]]| std::array::from_fn(|c| load(row(rows, 2 * c), row(rows, 2 * c + 1)));
    (regs(&rings.u), regs(&rings.v))
}

/// The registers back into the state's rows.
#[inline]
#[target_feature(enable = "avx2")]
fn store_regs(rings: &mut Rings, u: &[Reg; REGS], v: &[Reg; REGS]) {
    for (r, (ur, vr)) in rings.u.iter_mut().zip(rings.v.iter_mut()).enumerate() {
        let (c, half) = (r / 2, r % 2);
        (*ur, *vr) = (store(u[c], half), store(v[c], half));
    }
}

/// One register from two 8-lane rows (the SSE2 kernel's `load` of each).
#[inline]
#[target_feature(enable = "avx2")]
fn load(lo: [i16; L8], hi: [i16; L8]) -> __m256i {
    _mm256_set_m128i(super::load(&hi), super::load(&lo))
}

/// The low (`half = 0`) or high 8 lanes of a register (the SSE2 kernel's `store` of that half).
#[inline]
#[target_feature(enable = "avx2")]
fn store(r: __m256i, half: usize) -> [i16; L8] {
    if half == 0 {
        super::store(_mm256_castsi256_si128(r))
    } else {
        super::store(_mm256_extracti128_si256::<1>(r))
    }
}
