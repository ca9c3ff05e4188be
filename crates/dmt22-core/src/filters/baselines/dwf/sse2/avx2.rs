//! The SSE2 kernel's loops again in AVX2 (16 lanes per register: the 40 lanes in 3 registers
//! instead of 5, three-operand instructions), run when the CPU has AVX2 (checked at run time;
//! the wheel itself targets baseline x86-64). Same state, same lanes, same decisions as
//! `sse2.rs`, whose fill phase and bookkeeping it shares; `dwf.rs` tests both paths against the
//! general kernel.

use std::arch::x86_64::{
    __m256i, _mm256_add_epi16, _mm256_and_si256, _mm256_cmpeq_epi16, _mm256_cmpgt_epi16,
    _mm256_extract_epi16, _mm256_max_epi16, _mm256_movemask_epi8, _mm256_packs_epi16,
    _mm256_permute4x64_epi64, _mm256_set1_epi16, _mm256_setr_epi16, _mm256_xor_si256,
};

use super::super::lanes::{EMPTY, L as L8, rot};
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
        // register c holds lanes 16 c .. 16 c + 16: the state's 8-lane rows 2 c and 2 c + 1
        let row = |rows: &[[i16; L8]], r: usize| rows.get(r).copied().unwrap_or([EMPTY; L8]);
        let mut u: [__m256i; REGS] =
            std::array::from_fn(|c| load(row(&self.rings.u, 2 * c), row(&self.rings.u, 2 * c + 1)));
        let mut v: [__m256i; REGS] =
            std::array::from_fn(|c| load(row(&self.rings.v, 2 * c), row(&self.rings.v, 2 * c + 1)));
        self.rings_avx2(&mut u, &mut v, x, y, keep);
        for (r, (ur, vr)) in self.rings.u.iter_mut().zip(self.rings.v.iter_mut()).enumerate() {
            let (c, half) = (r / 2, r % 2);
            (*ur, *vr) = (store(u[c], half), store(v[c], half));
        }
    }

    ring_loops!(rings_avx2, fwf_avx2, dwf_avx2, "avx2");
}

/// Bit `l` set where lane `l` of the first `V` registers does not support; none past `V * L`.
/// `packs` works within 128-bit halves, so `permute4x64` puts the bytes back in lane order.
#[inline]
#[target_feature(enable = "avx2")]
fn far_lanes<const V: usize>(
    u: &[__m256i; REGS],
    v: &[__m256i; REGS],
    ku: __m256i,
    kv: __m256i,
    cbm1: __m256i,
) -> u64 {
    let far: [__m256i; V] = std::array::from_fn(|c| {
        _mm256_cmpgt_epi16(_mm256_max_epi16(_mm256_add_epi16(u[c], ku), _mm256_add_epi16(v[c], kv)), cbm1)
    });
    let mut bits = 0u64;
    let mut c = 0;
    while c < V {
        let hi = if c + 1 < V { far[c + 1] } else { far[c] };
        let packed = _mm256_permute4x64_epi64::<0b11_01_10_00>(_mm256_packs_epi16(far[c], hi));
        bits |= u64::from(_mm256_movemask_epi8(packed) as u32) << (L * c);
        c += 2;
    }
    bits & (u64::MAX >> (64 - V * L))
}

/// `a` in every lane.
#[inline]
#[target_feature(enable = "avx2")]
fn splat(a: i16) -> Reg {
    _mm256_set1_epi16(a)
}

/// `hot[l]`: -1 in lane `l`, 0 elsewhere.
#[inline]
#[target_feature(enable = "avx2")]
fn onehots() -> [__m256i; L] {
    let idx = _mm256_setr_epi16(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
    std::array::from_fn(|l| _mm256_cmpeq_epi16(idx, _mm256_set1_epi16(l as i16)))
}

/// Write `(a, b)` (broadcast) into the lanes of `u`, `v` where `m` is -1.
#[inline]
#[target_feature(enable = "avx2")]
fn blend(u: &mut __m256i, v: &mut __m256i, a: __m256i, b: __m256i, m: __m256i) {
    *u = _mm256_xor_si256(*u, _mm256_and_si256(_mm256_xor_si256(*u, a), m));
    *v = _mm256_xor_si256(*v, _mm256_and_si256(_mm256_xor_si256(*v, b), m));
}

/// One register from two 8-lane rows.
#[inline]
#[target_feature(enable = "avx2")]
fn load(lo: [i16; L8], hi: [i16; L8]) -> __m256i {
    _mm256_setr_epi16(
        lo[0], lo[1], lo[2], lo[3], lo[4], lo[5], lo[6], lo[7], hi[0], hi[1], hi[2], hi[3], hi[4], hi[5],
        hi[6], hi[7],
    )
}

/// The low (`half = 0`) or high 8 lanes of a register.
#[inline]
#[target_feature(enable = "avx2")]
fn store(r: __m256i, half: usize) -> [i16; L8] {
    let all = [
        _mm256_extract_epi16::<0>(r) as i16,
        _mm256_extract_epi16::<1>(r) as i16,
        _mm256_extract_epi16::<2>(r) as i16,
        _mm256_extract_epi16::<3>(r) as i16,
        _mm256_extract_epi16::<4>(r) as i16,
        _mm256_extract_epi16::<5>(r) as i16,
        _mm256_extract_epi16::<6>(r) as i16,
        _mm256_extract_epi16::<7>(r) as i16,
        _mm256_extract_epi16::<8>(r) as i16,
        _mm256_extract_epi16::<9>(r) as i16,
        _mm256_extract_epi16::<10>(r) as i16,
        _mm256_extract_epi16::<11>(r) as i16,
        _mm256_extract_epi16::<12>(r) as i16,
        _mm256_extract_epi16::<13>(r) as i16,
        _mm256_extract_epi16::<14>(r) as i16,
        _mm256_extract_epi16::<15>(r) as i16,
    ];
    std::array::from_fn(|l| all[half * L8 + l])
}
